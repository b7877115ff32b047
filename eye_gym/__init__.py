"""eye_gym: the ORIENT cable-driven biomimetic eye (arXiv 2203.00488) as a research instrument.

Importing the package registers ``BioEye-v0`` (:data:`ENV_ID`) and ``BioEyePlan-v0``
(:data:`PLAN_ENV_ID`) with Gymnasium::

    import gymnasium as gym
    import eye_gym  # noqa: F401

    env = gym.make("BioEye-v0")
"""

import gymnasium as _gym

from eye_gym.params import CABLES, DEFAULT_PARAMS, PlantParams
from eye_gym.plant import EyePlant

__version__ = "0.1.0"
__all__ = ["EyePlant", "PlantParams", "DEFAULT_PARAMS", "CABLES", "ENV_ID", "PLAN_ENV_ID",
           "__version__"]

ENV_ID = "BioEye-v0"
"""The saccade env (:class:`eye_gym.envs.bioeye.BioEyeEnv`): one control step per period; the
only ``BioEye-v*`` id (the design card's)."""
if ENV_ID not in _gym.registry:
    _gym.register(
        id=ENV_ID,
        entry_point="eye_gym.envs.bioeye:BioEyeEnv",
        vector_entry_point="eye_gym.envs.vector:BioEyeVectorEnv",
        # episodes always terminate (at most T_max + W control steps); no TimeLimit needed
        max_episode_steps=None,
    )

PLAN_ENV_ID = "BioEyePlan-v0"
"""RL over whole open-loop plans (:class:`eye_gym.envs.plan.BioEyePlanEnv`): one step per
saccade."""
if PLAN_ENV_ID not in _gym.registry:
    _gym.register(
        id=PLAN_ENV_ID,
        entry_point="eye_gym.envs.plan:BioEyePlanEnv",
        vector_entry_point="eye_gym.envs.plan_vector:BioEyePlanVectorEnv",
        max_episode_steps=None,  # every episode is one step
    )
