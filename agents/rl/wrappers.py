"""Training and evaluation wrappers of BioEye-v0 (besides the action maps,
:mod:`eye_gym.agents.rl.action_maps`): the fixed goal cycle of every run's evaluation, a fixed
goal for tests, and the optional potential-based reward shaping."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from eye_gym.envs.layout import OBS


def paper_goals() -> list[tuple[float, float]]:
    """Goals (azimuth, elevation) deg of the fixed 24-target zero-initial evaluation set."""
    from eye_gym.saccade_sets import paper_set

    return [tuple(float(x) for x in s.goal_azel) for s in paper_set()]


class GoalCycleWrapper(gym.Wrapper):
    """Cycles deterministically through fixed goals: reset ``i`` (without an explicit
    ``options["goal"]``) uses ``goals[i % len(goals)]`` from ``start``.

    Used for the EvalCallback: any ``len(goals)`` consecutive episodes cover the set exactly
    once, so the mean return over ``n_eval_episodes = len(goals)`` is the set's mean ``-J``
    whatever the phase of the cycle (SB3's DummyVecEnv auto-resets once more after each
    evaluation round).
    """

    def __init__(self, env: gym.Env, goals: Sequence[Sequence[float]] | None = None,
                 start: Any = "zero") -> None:
        super().__init__(env)
        goals = paper_goals() if goals is None else [tuple(map(float, g)) for g in goals]
        if len(goals) == 0 or any(len(g) != 2 for g in goals):
            raise ValueError("goals must be a non-empty list of (azimuth_deg, elevation_deg)")
        self.goals = goals
        self.start = start
        self._i = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        if options.get("goal") is None:
            options["goal"] = self.goals[self._i % len(self.goals)]
            self._i += 1
        options.setdefault("start", self.start)
        return self.env.reset(seed=seed, options=options)


class FixedGoalWrapper(GoalCycleWrapper):
    """Every episode has the same goal (and start): the easy task of the tests."""

    def __init__(self, env: gym.Env, goal: Sequence[float] = (15.0, 0.0),
                 start: Any = "zero") -> None:
        super().__init__(env, [tuple(goal)], start)


class PotentialShaping(gym.Wrapper):
    """Potential-based reward shaping (Ng, Harada & Russell 1999), a training-only option.

    ``r' = r + gamma * Phi(s') - Phi(s)`` with ``Phi(s) = -scale * |x_G - r(s)|^2``, the squared
    distance (rad/2)^2 between the eye's rotation vector and the goal (0, G_y, G_z), and
    ``Phi = 0`` at termination. The shaping terms of an episode then sum (discounted by
    ``gamma``) to ``-Phi(s_0)``, which no action changes, so the optimal policy of the exact
    cost is kept. ``info["reward_shaping"]`` holds the added term; the env's own
    ``reward_*`` terms still sum to the exact ``-J``, which evaluation always scores.

    ``scale`` None (default) is ``lambda_accuracy * W`` of the env's cost: ``-Phi`` is then the
    accuracy cost the episode would get if the eye stopped where it is, so the shaped value
    of a state near the saccade end is close to zero (the potential approximates the value
    there). ``gamma`` must equal the algorithm's discount for the invariance to hold exactly.
    """

    def __init__(self, env: gym.Env, scale: float | None = None, gamma: float = 0.99) -> None:
        super().__init__(env)
        if scale is None:
            cost = env.unwrapped.cost
            scale = cost.lambda_accuracy * cost.window
        if not np.isfinite(scale) or scale < 0:
            raise ValueError(f"scale must be finite and >= 0, got {scale}")
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma}")
        self.scale = float(scale)
        self.gamma = float(gamma)
        self._phi = 0.0

    def _potential(self, obs: np.ndarray) -> float:
        # |x_G - r|^2 with x_G = (0, G_y, G_z), both rad/2 (eye_gym.envs.layout)
        o = np.asarray(obs, float)
        r, g = o[OBS["rotvec"]], o[OBS["goal"]]
        d2 = r[0] ** 2 + (r[1] - g[0]) ** 2 + (r[2] - g[1]) ** 2
        return -self.scale * float(d2)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._phi = self._potential(obs)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        # a truncated episode would bootstrap from s', so Phi(s') stays; only termination is 0
        phi_next = 0.0 if terminated else self._potential(obs)
        shaping = self.gamma * phi_next - self._phi
        self._phi = phi_next
        info = dict(info, reward_shaping=float(shaping))
        return obs, float(reward + shaping), terminated, truncated, info
