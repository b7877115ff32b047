"""The action maps an agent can be trained through: the one table that every reader uses.

An action map re-parametrises the network's output relative to the held action ``a_prev`` of
the observation (``OBS["prev_action"]`` of :mod:`eye_gym.envs.layout`; the observation holds
that state, so the problem stays Markov). Reward and cost are untouched (the exact ``-J``).
Without one the network's output is the env's action (absolute, clipped to [-1, 1]).

:data:`ACTION_MAPS` lists each map once, with everything the rest of the package needs to
know of it, so that the pieces that meet an action map all read it from here:

* training: the ``gym.Wrapper`` (``env_wrapper`` of a hyperparameter file or of ``-params``,
  by its dotted :attr:`ActionMapKind.path`, e.g. ``eye_gym.agents.rl.LowPassAction``);
* the batched VecEnv (:mod:`eye_gym.agents.rl.vec_env`), which finds the wrapper on the zoo's
  sub-envs (:func:`find`) and applies the same map to every eye;
* the run's ``metadata.json`` (:func:`metadata_of`, written by
  :mod:`eye_gym.agents.rl.callbacks`: one key per map, None for those not used);
* the loaded agent (:class:`eye_gym.agents.rl.SB3Policy`, :func:`from_metadata`), which maps
  its network's output as in training, and the evaluation env of the run's callback.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from eye_gym.envs.layout import OBS

PREV_ACTION_SLICE = OBS["prev_action"]  # BioEyeEnv observation: the previous (held) action


def apply_delta(prev: np.ndarray, delta: np.ndarray, scale: float) -> np.ndarray:
    """``clip(prev + scale * clip(delta, -1, 1), -1, 1)`` as float32 (see :class:`DeltaAction`)."""
    d = np.clip(np.asarray(delta, np.float64), -1.0, 1.0)
    return np.clip(np.asarray(prev, np.float64) + scale * d, -1.0, 1.0).astype(np.float32)


def apply_lowpass(prev: np.ndarray, target: np.ndarray, alpha: float) -> np.ndarray:
    """``prev + alpha (clip(target, -1, 1) - prev)`` as float32 (see :class:`LowPassAction`)."""
    t = np.clip(np.asarray(target, np.float64), -1.0, 1.0)
    p = np.asarray(prev, np.float64)
    return np.clip(p + alpha * (t - p), -1.0, 1.0).astype(np.float32)


def apply_absolute(action: np.ndarray) -> np.ndarray:
    """The network's output as the env's action: clipped to [-1, 1], float32."""
    return np.clip(np.asarray(action, np.float32), -1.0, 1.0)


class HeldActionMap(gym.Wrapper):
    """Base of the action-map wrappers: the env receives ``map(a_prev, action)``, with
    ``a_prev`` the held action of the last observation."""

    kind: ActionMapKind  # set for each subclass by the table below

    def __init__(self, env: gym.Env, value: float) -> None:
        super().__init__(env)
        self._value = self.kind.check(value)
        self._prev = np.zeros(6, np.float32)

    @property
    def action_map(self) -> ActionMap:
        """The map this wrapper applies (its table entry and value)."""
        return ActionMap(self.kind, self._value)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._prev = np.asarray(obs[PREV_ACTION_SLICE], np.float32)
        return obs, info

    def step(self, action):
        env_action = self.kind.apply(self._prev, action, self._value)
        obs, reward, terminated, truncated, info = self.env.step(env_action)
        self._prev = np.asarray(obs[PREV_ACTION_SLICE], np.float32)
        return obs, reward, terminated, truncated, info


class DeltaAction(HeldActionMap):
    """Incremental actions: the agent outputs a change ``d`` in [-1, 1]^6 and the env receives
    ``clip(a_prev + scale * d, -1, 1)``, with ``a_prev`` the held action of the observation.
    Only the action is re-parametrised, so that ``d = 0`` means "hold the last command" and
    costs no energy, the natural default of a pulse-step controller. With ``scale >= 1`` every
    absolute action sequence stays reachable within two steps of the previous one.
    """

    def __init__(self, env: gym.Env, scale: float = 1.0) -> None:
        super().__init__(env, scale)

    @property
    def scale(self) -> float:
        return self._value


class LowPassAction(HeldActionMap):
    """Low-pass actions: the agent outputs a target ``t`` in [-1, 1]^6 and the env receives
    ``a_prev + alpha (t - a_prev)``, a first-order filter of the targets whose state is the
    held action of the observation. Why: the energy term bills ``|u_k - u_{k-1}|^2``, so one
    jump of size d costs d^2 while the filter spreads it over steps for
    ``alpha / (2 - alpha) d^2`` (1/3 at alpha 0.5); unlike :class:`DeltaAction` the filter is
    stable, so exploration noise does not walk the command away. Every command sequence whose
    steps stay within ``alpha`` of the distance to the action bounds is reachable.
    """

    def __init__(self, env: gym.Env, alpha: float = 0.5) -> None:
        super().__init__(env, alpha)

    @property
    def alpha(self) -> float:
        return self._value


def _positive(name: str) -> Callable[[float], float]:
    def check(v: float) -> float:
        v = float(v)
        if not np.isfinite(v) or v <= 0:
            raise ValueError(f"{name} must be finite and > 0, got {v}")
        return v

    return check


def _unit_interval(name: str) -> Callable[[float], float]:
    def check(v: float) -> float:
        v = float(v)
        if not (np.isfinite(v) and 0.0 < v <= 1.0):
            raise ValueError(f"{name} must be in (0, 1], got {v}")
        return v

    return check


@dataclass(frozen=True)
class ActionMapKind:
    """One action map of :data:`ACTION_MAPS`.

    Attributes:
        name: short name (``"delta"``, ``"lowpass"``).
        wrapper: the training wrapper; its keyword :attr:`parameter` sets the map's value.
        parameter: the wrapper's argument (and attribute): ``"scale"``, ``"alpha"``.
        metadata_key: the key of the value in a run's ``metadata.json``.
        apply: ``(a_prev, network output, value) -> env action`` (float32, in [-1, 1]).
        check: validates a value (ValueError naming the parameter and what is allowed).
    """

    name: str
    wrapper: type[HeldActionMap]
    parameter: str
    metadata_key: str
    apply: Callable[[np.ndarray, np.ndarray, float], np.ndarray]
    check: Callable[[float], float]

    @property
    def path(self) -> str:
        """The dotted path of the wrapper for a hyperparameter file's ``env_wrapper``."""
        return f"eye_gym.agents.rl.{self.wrapper.__name__}"


DELTA = ActionMapKind("delta", DeltaAction, "scale", "delta_action_scale", apply_delta,
                      _positive("scale"))
LOWPASS = ActionMapKind("lowpass", LowPassAction, "alpha", "lowpass_alpha", apply_lowpass,
                        _unit_interval("alpha"))
ACTION_MAPS: tuple[ActionMapKind, ...] = (DELTA, LOWPASS)
"""Every action map, once (module docstring). A run trains through at most one."""
DeltaAction.kind = DELTA
LowPassAction.kind = LOWPASS


@dataclass(frozen=True)
class ActionMap:
    """An action map with its value (``None`` in its place means absolute actions)."""

    kind: ActionMapKind
    value: float

    def __call__(self, prev: np.ndarray, action: np.ndarray) -> np.ndarray:
        return self.kind.apply(prev, action, self.value)

    def wrap(self, env: gym.Env) -> HeldActionMap:
        """``env`` wrapped in the training wrapper of this map."""
        return self.kind.wrapper(env, **{self.kind.parameter: self.value})

    def __str__(self) -> str:
        return f"{self.kind.name} ({self.kind.parameter} {self.value:g})"


def named(name: str, value: float) -> ActionMap:
    """The map ``name`` (a :attr:`ActionMapKind.name`) with ``value``, checked."""
    for kind in ACTION_MAPS:
        if kind.name == name:
            return ActionMap(kind, kind.check(value))
    raise ValueError(f"unknown action map {name!r}; known: "
                     f"{', '.join(k.name for k in ACTION_MAPS)}")


def apply(action_map: ActionMap | None, prev: np.ndarray, action: np.ndarray) -> np.ndarray:
    """The env action of a network output under ``action_map`` (None: absolute)."""
    return apply_absolute(action) if action_map is None else action_map(prev, action)


def map_action(prev: np.ndarray, action: np.ndarray, delta_scale: float | None = None,
               lowpass_alpha: float | None = None) -> np.ndarray:
    """The env action of a network output under the map given by its metadata values:
    delta (:class:`DeltaAction`), low-pass (:class:`LowPassAction`) or absolute (clipped)."""
    return apply(from_metadata({DELTA.metadata_key: delta_scale,
                                LOWPASS.metadata_key: lowpass_alpha}), prev, action)


def from_metadata(metadata: Mapping[str, Any] | None) -> ActionMap | None:
    """The map a run's ``metadata.json`` records (None: absolute actions).

    Raises:
        ValueError: more than one map recorded, or a value its map rejects.
    """
    found = [(kind, metadata[kind.metadata_key]) for kind in ACTION_MAPS
             if (metadata or {}).get(kind.metadata_key) is not None]
    if len(found) > 1:
        keys = " and ".join(k.metadata_key for k, _ in found)
        raise ValueError(f"metadata records {'both ' if len(found) == 2 else ''}{keys}; a run "
                         "trains with one action map")
    if not found:
        return None
    kind, value = found[0]
    return ActionMap(kind, kind.check(value))


def metadata_of(action_map: ActionMap | None) -> dict[str, float | None]:
    """The metadata record of ``action_map``: every map's key, None but the one used."""
    return {kind.metadata_key: (action_map.value if action_map is not None
                                and action_map.kind is kind else None)
            for kind in ACTION_MAPS}


def find(env: gym.Env) -> ActionMap | None:
    """The action map of a wrapped env (the outermost action-map wrapper), or None.

    Raises:
        ValueError: ``env`` carries two action maps.
    """
    found = []
    while isinstance(env, gym.Wrapper):
        if isinstance(env, HeldActionMap):
            found.append(env.action_map)
        env = env.env
    if len(found) > 1:
        raise ValueError(f"the env carries {len(found)} action maps "
                         f"({', '.join(map(str, found))}); a run trains with one")
    return found[0] if found else None
