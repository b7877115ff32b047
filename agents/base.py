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


class CallablePolicy(SaccadePolicy):
    """Any callable ``obs -> action`` as a closed-loop :class:`SaccadePolicy`: a policy of
    another library (a CleanRL or TorchRL actor behind a numpy function, a hand-written
    controller) played through the same env and runner as every other policy.

    Args:
        fn: called with each observation (float32, shape (21,): the layout of
            :mod:`eye_gym.envs.layout`); returns the normalised action, 6 numbers in [-1, 1]
            (array-like: numpy, a list, or a CPU tensor without gradient).
        name: the name in the records.

    Raises:
        TypeError: ``fn`` is not callable.
        ValueError: at ``act``, an action that is not 6 numbers.
    """

    def __init__(self, fn, name: str = "policy") -> None:
        if not callable(fn):
            raise TypeError(f"fn must be a callable obs -> action, got {type(fn).__name__}")
        self.fn = fn
        self.name = str(name)

    def reset(self, env, obs, info) -> None:
        pass

    def act(self, obs) -> np.ndarray:
        out = self.fn(np.array(obs, np.float32))
        a = np.asarray(out, np.float32)
        if a.shape != (6,):
            raise ValueError(f"policy {self.name!r} returned an action of shape {a.shape}; "
                             "expected 6 numbers in [-1, 1], shape (6,) (drop a batch axis: "
                             "action[0])")
        return a
