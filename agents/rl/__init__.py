"""The RL agents of BioEye-v0 (PPO and SAC, Stable-Baselines3, trained with
rl-baselines3-zoo), split by concern:

=============================  ===================================================================
module                         what it holds
=============================  ===================================================================
:mod:`.action_maps`            the one table of action maps (delta, low-pass): training
                               wrappers, the batched env's map, the metadata keys, the policy's
:mod:`.wrappers`               the evaluation's goal cycle, a fixed goal, the reward shaping
:mod:`.policy`                 :class:`SB3Policy`: a trained model as a ``SaccadePolicy``
:mod:`.artifacts`              the zoo's run-folder layout; locating, checking, loading and
                               shipping trained agents (:func:`load_policy`, :func:`ship_agent`)
:mod:`.conditions`             the task conditions an agent was trained under, checked at reset
:mod:`.curves`                 learning curves of runs (``train.py curves``)
:mod:`.vec_env`                the batched SB3 VecEnv (``vec_env_wrapper`` of the ymls)
:mod:`.callbacks`              the run callback of the ymls: exact-cost evaluation, checkpoints,
                               ``metadata.json``
:mod:`.zoo`                    the trainer: rl-baselines3-zoo's ExperimentManager, subclassed
:mod:`.bc`                     behaviour cloning into the zoo's PPO (``ppo-bc``)
:mod:`.plan`                   ``ppo-plan``: an agent of BioEyePlan-v0 played on BioEye-v0
=============================  ===================================================================

The names below are importable from this package (``eye_gym.agents.rl.load_policy``,
``eye_gym.agents.rl.LowPassAction`` as a hyperparameter file's ``env_wrapper``, ...); importing
it does not import torch. The modules that need Stable-Baselines3 at import time
(:mod:`.vec_env`, :mod:`.callbacks`, :mod:`.zoo`) are imported by their own paths.
"""

from eye_gym import ENV_ID
from eye_gym.agents.rl.action_maps import (
    ACTION_MAPS,
    DELTA,
    LOWPASS,
    PREV_ACTION_SLICE,
    ActionMap,
    ActionMapKind,
    DeltaAction,
    LowPassAction,
    apply_delta,
    apply_lowpass,
    map_action,
)
from eye_gym.agents.rl.artifacts import (
    AGENT_ALGOS,
    METADATA_FILE,
    SHIPPED_DIR,
    WHICH,
    agent_metadata,
    check_model_zip,
    load_artifacts,
    load_policy,
    read_metadata,
    read_obs_rms,
    read_zoo_config,
    resolve_artifacts,
    run_env_id,
    run_models,
    ship_agent,
    shipped_name,
)
from eye_gym.agents.rl.curves import learning_curves, plot_learning_curves
from eye_gym.agents.rl.policy import ALGO_NAMES, SB3Policy, algo_class
from eye_gym.agents.rl.wrappers import (
    FixedGoalWrapper,
    GoalCycleWrapper,
    PotentialShaping,
    paper_goals,
)

__all__ = [
    "ACTION_MAPS", "AGENT_ALGOS", "ALGO_NAMES", "DELTA", "ENV_ID", "LOWPASS", "METADATA_FILE",
    "PREV_ACTION_SLICE", "SHIPPED_DIR", "WHICH", "ActionMap", "ActionMapKind", "DeltaAction",
    "FixedGoalWrapper", "GoalCycleWrapper", "LowPassAction", "PotentialShaping", "SB3Policy",
    "agent_metadata", "algo_class", "apply_delta", "apply_lowpass", "check_model_zip",
    "learning_curves", "load_artifacts", "load_policy", "map_action", "paper_goals",
    "plot_learning_curves", "read_metadata", "read_obs_rms", "read_zoo_config",
    "resolve_artifacts", "run_env_id", "run_models", "ship_agent", "shipped_name",
]
