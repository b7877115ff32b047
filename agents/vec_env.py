"""Alias of :mod:`eye_gym.agents.rl.vec_env`, the batched SB3 VecEnv.

Kept for the zoo run folders and hyperparameter files written before the RL package was split
(their ``config.yml`` names ``vec_env_wrapper: eye_gym.agents.vec_env.batched``, which the zoo's
``enjoy`` and ``record_video`` import). New files name ``eye_gym.agents.rl.vec_env.batched``.
"""

from eye_gym.agents.rl.vec_env import BioEyeBatchedVecEnv, batched

__all__ = ["BioEyeBatchedVecEnv", "batched"]
