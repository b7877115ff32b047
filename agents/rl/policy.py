"""A trained Stable-Baselines3 model as a :class:`~eye_gym.agents.base.SaccadePolicy`: the
frozen observation normalisation of ``VecNormalize``, the training action map
(:mod:`eye_gym.agents.rl.action_maps`) and the training-conditions check at every ``reset``
(:mod:`eye_gym.agents.rl.conditions`), so that a policy acts on the raw observations of a plain
``BioEyeEnv`` like every other :class:`SaccadePolicy`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from eye_gym.agents.base import SaccadePolicy
from eye_gym.agents.rl import action_maps as maps
from eye_gym.agents.rl.action_maps import PREV_ACTION_SLICE
from eye_gym.agents.rl.conditions import (
    allowed_conditions,
    training_conditions,
    training_distribution,
)
from eye_gym.agents.rl.conditions import check as check_conditions

ALGO_NAMES: tuple[str, ...] = ("ppo", "sac")
"""The Stable-Baselines3 algorithms of the agents."""


def algo_class(algo: str):
    """The SB3 class of ``algo`` ("ppo" or "sac"); imported lazily (torch is slow to import)."""
    algo = str(algo).lower()
    if algo not in ALGO_NAMES:
        raise ValueError(f"unknown algo {algo!r}; choose from {ALGO_NAMES}")
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}[algo]


class SB3Policy(SaccadePolicy):
    """A trained SB3 model as a :class:`SaccadePolicy` (closed loop: acts on every observation).

    Args:
        model: a loaded ``PPO`` or ``SAC``.
        obs_rms: ``(mean, var)`` of ``VecNormalize``'s observation statistics, or None.
        clip_obs: ``VecNormalize.clip_obs``.
        epsilon: ``VecNormalize.epsilon``.
        deterministic: act with the mean action (True) or sample.
        metadata: the training metadata (command, seed, cost, plant digest, env kwargs, ...);
            its action map (:func:`eye_gym.agents.rl.action_maps.from_metadata`: e.g.
            ``lowpass_alpha``, set when trained through
            :class:`~eye_gym.agents.rl.action_maps.LowPassAction`) makes ``act`` map the
            network's output to the env's action the same way, and its training conditions
            (:func:`eye_gym.agents.rl.conditions.training_conditions`) are checked against the
            env's at every ``reset``. None: a model without a record (one built in this
            process; the loaders refuse a model without ``metadata.json`` unless told): nothing
            is checked, absolute actions, and every ``plan_info`` says so.
        allow_mismatch: task conditions the env may differ in (names of
            :data:`eye_gym.agents.rl.conditions.CONDITION_NAMES`, or ``"all"``); the allowed
            differences met are in ``plan_info["training_mismatch"]`` after each ``reset``.

    Raises:
        ValueError: as :func:`eye_gym.agents.rl.conditions.training_conditions`; at ``reset``, a
            :class:`eye_gym.agents.rl.conditions.ConditionMismatch`.
    """

    def __init__(self, model, algo: str, obs_rms: tuple[np.ndarray, np.ndarray] | None = None,
                 clip_obs: float = 10.0, epsilon: float = 1e-8, deterministic: bool = True,
                 metadata: dict | None = None,
                 allow_mismatch: str | Sequence[str] | None = None) -> None:
        self.model = model
        self.name = str(algo).lower()
        self.deterministic = bool(deterministic)
        self.allow_mismatch = allowed_conditions(allow_mismatch)
        self._trained = None if metadata is None else training_conditions(metadata)
        # trained under a plant_randomization: the plants inside it are accepted (conditions)
        self._distribution = None if metadata is None else training_distribution(metadata)
        self.metadata = dict(metadata or {})
        self.plan_info: dict = {}
        self.action_map = maps.from_metadata(self.metadata)
        """The training action map (None: absolute actions)."""
        self.clip_obs = float(clip_obs)
        self.epsilon = float(epsilon)
        if obs_rms is None:
            self._mean = self._std = None
        else:
            mean, var = (np.asarray(x, np.float64) for x in obs_rms)
            if mean.shape != model.observation_space.shape or var.shape != mean.shape:
                raise ValueError(f"normalisation statistics have shape {mean.shape}, the model's "
                                 f"observation space {model.observation_space.shape}")
            self._mean, self._std = mean, np.sqrt(var + self.epsilon)

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        """The observation as the network saw it in training (VecNormalize, frozen)."""
        o = np.asarray(obs, np.float64)
        if self._mean is None:
            return o.astype(np.float32)
        return np.clip((o - self._mean) / self._std, -self.clip_obs, self.clip_obs).astype(
            np.float32)

    def check_env(self, env) -> dict[str, dict]:
        """The allowed differences between the env's task conditions and the training ones
        (``{key: {"trained": ..., "env": ...}}``, empty when none).

        Raises:
            ConditionMismatch: a difference ``allow_mismatch`` does not allow.
        """
        return check_conditions(self.name, self._trained, env, self.allow_mismatch,
                                self._distribution)

    def reset(self, env, obs, info) -> None:
        mismatch = self.check_env(env)
        self.plan_info = {"training_mismatch": mismatch} if mismatch else {}

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs)
        if o.shape != self.model.observation_space.shape:
            raise ValueError(f"observation shape {o.shape}, the policy expects "
                             f"{self.model.observation_space.shape}")
        a, _ = self.model.predict(self.normalize_obs(o), deterministic=self.deterministic)
        return maps.apply(self.action_map, o[PREV_ACTION_SLICE], a)
