"""The interface every controller implements, and the two floor baselines."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


class SaccadePolicy(ABC):
    """A controller driven through :class:`eye_gym.envs.BioEyeEnv`.

    ``reset`` is called after ``env.reset`` with the unwrapped env (so a planner can read
    ``env.plant``, ``env.cost``, ``env.control_dt_ms``, ``env.start_state``, ``env.goal_rotvec``,
    ``env.u_hold``) and the first observation; ``act`` returns the next action in [-1, 1]^6.
    Open-loop planners compute their whole command sequence in ``reset`` and convert it with
    ``env.command_to_action``.
    """

    name: str = "policy"

    @abstractmethod
    def reset(self, env, obs: np.ndarray, info: dict) -> None: ...

    @abstractmethod
    def act(self, obs: np.ndarray) -> np.ndarray: ...


class OpenLoopPolicy(SaccadePolicy):
    """Plays a planned motor-command sequence (rad, one row per control step); after the plan
    it holds the last command."""

    def __init__(self) -> None:
        self._actions: np.ndarray = np.zeros((1, 6), np.float32)
        self._k = 0
        self.plan_info: dict = {}

    @abstractmethod
    def plan(self, env) -> np.ndarray:
        """Motor commands (n, 6) rad at the env's control period for the current episode."""

    def reset(self, env, obs, info) -> None:
        commands = np.asarray(self.plan(env), float)
        self._actions = np.asarray([env.command_to_action(u) for u in commands], np.float32)
        self._k = 0

    def act(self, obs) -> np.ndarray:
        a = self._actions[min(self._k, len(self._actions) - 1)]
        self._k += 1
        return a


class ZeroPolicy(SaccadePolicy):
    """Floor baseline: action 0 holds the pretension (the eye never moves)."""

    name = "zero"

    def reset(self, env, obs, info) -> None:
        pass

    def act(self, obs) -> np.ndarray:
        return np.zeros(6, np.float32)


class RandomPolicy(SaccadePolicy):
    """Floor baseline: uniform random actions from a seeded generator."""

    name = "random"

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, env, obs, info) -> None:
        pass

    def act(self, obs) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, 6).astype(np.float32)
