"""An SB3 ``VecEnv`` over the native batched env (:class:`eye_gym.envs.vector.BioEyeVectorEnv`):
N eyes stepped in one compiled call instead of N Python ``step`` calls. The same class batches
BioEyePlan-v0 (:class:`eye_gym.envs.plan_vector.BioEyePlanVectorEnv`, one plan per step).

It behaves like ``DummyVecEnv`` of N ``Monitor``-wrapped ``BioEye-v0`` envs with the same seeds,
bit for bit (``tests/test_rl.py`` checks it across autoresets): same-step autoreset with the
finished episode's last observation in ``infos[i]["terminal_observation"]``, rewards as float32,
``infos[i]["TimeLimit.truncated"]``, Monitor-style ``infos[i]["episode"] = {"r", "l", "t", ...}``
at the end of each episode (plus ``gaze_error_deg``, ``saccade_end_ms`` and ``is_success`` when
the vector env reports them), the ``reward_<term>`` cost terms of every step, and a Monitor CSV
(``batched.monitor.csv``) that the zoo's ``plots`` read.

Select it with ``train.py --vec-env batched`` or, in a hyperparameter file (which also works
under ``python -m rl_zoo3.train``), with ``vec_env_wrapper: eye_gym.agents.rl.vec_env.batched``
(:data:`BATCHED_WRAPPER`). It replaces the zoo's ``DummyVecEnv``, so it cannot run under
``--vec-env subproc`` (``train.py`` refuses the combination before anything runs).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.monitor import Monitor, ResultsWriter
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from eye_gym import ENV_ID, PLAN_ENV_ID
from eye_gym.agents.rl import action_maps as maps
from eye_gym.agents.rl.action_maps import PREV_ACTION_SLICE, ActionMap, HeldActionMap
from eye_gym.agents.rl.wrappers import PotentialShaping
from eye_gym.cost import REWARD_TERMS

BATCHED_ENV_IDS: tuple[str, ...] = (ENV_ID, PLAN_ENV_ID)
"""The env ids with a native batched env (their ``vector_entry_point``) that this VecEnv runs."""
INFO_KEYWORDS: tuple[str, ...] = ("gaze_error_deg", "saccade_end_ms", "is_success")
COST_TERMS: tuple[str, ...] = REWARD_TERMS  # the env's info["reward_<term>"] keys
BATCHED_WRAPPER = "eye_gym.agents.rl.vec_env.batched"
"""The dotted path of :func:`batched` for a hyperparameter file's ``vec_env_wrapper``."""


class BioEyeBatchedVecEnv(VecEnv):
    """``n_envs`` BioEye-v0 eyes as one SB3 ``VecEnv`` (same-step autoreset).

    Args:
        n_envs: number of eyes (>= 1).
        env_kwargs: :class:`eye_gym.envs.BioEyeEnv` keyword arguments, shared by every eye.
        monitor_dir: folder of the Monitor CSV (``batched.monitor.csv``); None: no file.
        info_keywords: finished-episode info keys copied into ``episode`` and the CSV (as
            ``Monitor(info_keywords=...)``); keys the vector env does not report are skipped.
        shaping: a :class:`eye_gym.agents.rl.wrappers.PotentialShaping` template (its
            ``scale``, ``gamma`` and ``_potential``) applied to every eye, or None.
        action_map: the training action map
            (:class:`eye_gym.agents.rl.action_maps.ActionMap`) applied to every eye's action,
            or None (absolute actions).
        env_id: one of :data:`BATCHED_ENV_IDS`; shaping and action maps are BioEye-v0's only.

    Raises:
        ValueError: ``n_envs`` < 1, an env id without a native batched env, shaping or an
            action map for another env than BioEye-v0, or bad env kwargs (from the env).
    """

    def __init__(self, n_envs: int, env_kwargs: dict | None = None,
                 monitor_dir: str | Path | None = None,
                 info_keywords: Sequence[str] = INFO_KEYWORDS,
                 shaping: PotentialShaping | None = None,
                 action_map: ActionMap | None = None, env_id: str = ENV_ID) -> None:
        from gymnasium.envs.registration import load_env_creator

        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ValueError(f"n_envs must be an integer >= 1, got {n_envs!r}")
        if env_id not in BATCHED_ENV_IDS:
            raise ValueError(f"env_id must be one of {BATCHED_ENV_IDS}, got {env_id!r}")
        if action_map is not None and not isinstance(action_map, ActionMap):
            raise TypeError(f"action_map must be an eye_gym.agents.rl.action_maps.ActionMap or "
                            f"None, got {type(action_map).__name__}")
        if env_id != ENV_ID and (shaping is not None or action_map is not None):
            raise ValueError(f"reward shaping and action maps are {ENV_ID} wrappers; {env_id} "
                             "takes neither")
        self.env_kwargs = dict(env_kwargs or {})
        vector_class = load_env_creator(gym.spec(env_id).vector_entry_point)
        self.vec = vector_class(int(n_envs), autoreset_mode=AutoresetMode.SAME_STEP,
                                **self.env_kwargs)
        super().__init__(int(n_envs), self.vec.single_observation_space,
                         self.vec.single_action_space)
        self.metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}
        # the registered spec with these env kwargs, as gym.make gives a single env: the
        # callbacks' metadata and evaluation read the run's env kwargs from it
        base_spec = gym.spec(env_id)
        self.spec = dataclasses.replace(base_spec, kwargs={**base_spec.kwargs,
                                                           **self.env_kwargs})
        self.info_keywords = tuple(info_keywords)
        self.shaping = shaping
        self.action_map = action_map
        N = self.num_envs
        self._ep_ret = np.zeros(N)
        self._ep_len = np.zeros(N, np.int64)
        self._phi = np.zeros(N)
        self._obs = np.zeros((N, *self.observation_space.shape), np.float32)
        self._actions = np.zeros((N, *self.action_space.shape), np.float32)
        self.t_start = time.time()
        self._writer = None
        if monitor_dir is not None:
            self._writer = ResultsWriter(str(Path(monitor_dir) / "batched"),
                                         header={"t_start": self.t_start, "env_id": env_id},
                                         extra_keys=self.info_keywords)

    # --- VecEnv API -------------------------------------------------------------------------

    def reset(self):
        seeds, options = self._seeds, self._options
        if all(s is None for s in seeds):
            seed = None
        elif all(s is not None for s in seeds) and all(
                s == seeds[0] + i for i, s in enumerate(seeds)):
            seed = int(seeds[0])  # eye i draws from seed + i, as DummyVecEnv.seed gives
        else:
            raise ValueError(f"seeds must be all None or consecutive integers, got {seeds}")
        opts = self._batched_options(options)
        obs, infos = self.vec.reset(seed=seed, options=opts)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [self._row(infos, i) for i in range(self.num_envs)]
        self._ep_ret[:] = 0.0
        self._ep_len[:] = 0
        self._obs = obs
        if self.shaping is not None:
            self._phi = self._potentials(obs)
        return obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions, np.float32).reshape(self.num_envs, -1)
        if self.action_map is not None:
            a = self.action_map(self._obs[:, PREV_ACTION_SLICE], a)
        self._actions = a

    def step_wait(self):
        obs, rew, term, trunc, infos = self.vec.step(self._actions)
        rew = np.asarray(rew, np.float64)
        dones = np.logical_or(term, trunc)
        exact = rew.copy()
        if self.shaping is not None:
            last = np.where(dones[:, None], infos.get("final_obs", obs), obs)
            phi_next = np.where(term, 0.0, self._potentials(last))
            shaping = self.shaping.gamma * phi_next - self._phi
            rew = rew + shaping
            self._phi = np.where(dones, self._potentials(obs), phi_next)
        # Monitor's episode return is the exact (unshaped) one: the Monitor sits inside the
        # training wrappers in the single-env stack too
        self._ep_ret += exact
        self._ep_len += 1
        terms = {k: np.asarray(infos[f"reward_{k}"], np.float64) for k in COST_TERMS}
        if dones.any():  # an eye reset this step: its finished step's terms are in final_info
            for k in COST_TERMS:
                t = terms[k].copy()
                t[dones] = np.asarray(infos["final_info"][f"reward_{k}"])[dones]
                terms[k] = t
        out_infos: list[dict[str, Any]] = [
            {f"reward_{k}": v for k, v in zip(COST_TERMS, row, strict=True)}
            for row in zip(*(terms[k].tolist() for k in COST_TERMS), strict=True)]
        if self.shaping is not None:
            for i, s in enumerate(shaping.tolist()):
                out_infos[i]["reward_shaping"] = s
        for i in np.flatnonzero(dones):
            info = out_infos[i]
            info.update(self._row(infos["final_info"], i))
            info["terminal_observation"] = infos["final_obs"][i]
            info["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            ep = {"r": round(float(self._ep_ret[i]), 6), "l": int(self._ep_len[i]),
                  "t": round(time.time() - self.t_start, 6)}
            for k in self.info_keywords:
                if k in info:
                    ep[k] = info[k]
            info["episode"] = ep
            if self._writer is not None:
                self._writer.write_row(dict(ep))
            self.reset_infos[i] = self._row(infos, i)
            self._ep_ret[i] = 0.0
            self._ep_len[i] = 0
        for i in np.flatnonzero(~dones):
            out_infos[i]["TimeLimit.truncated"] = False
        self._obs = obs
        return obs.copy(), rew.astype(np.float32), dones, out_infos

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        self.vec.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """The attribute of the eyes' template env (``spec``, ``render_mode``, ``cost``, ...):
        every eye shares the env kwargs."""
        n = len(list(self._get_indices(indices)))
        if attr_name == "spec":
            return [self.spec] * n
        if attr_name == "render_mode":
            return [None] * n
        if hasattr(self.vec, attr_name):
            return [getattr(self.vec, attr_name)] * n
        raise AttributeError(f"the batched BioEye VecEnv has no attribute {attr_name!r}")

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(f"the batched BioEye VecEnv cannot set {attr_name!r} per eye")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        raise AttributeError(f"the batched BioEye VecEnv has no per-eye method {method_name!r}")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        n = len(list(self._get_indices(indices)))
        return [wrapper_class is Monitor] * n  # it keeps Monitor's episode statistics itself

    def get_images(self):
        return [None] * self.num_envs

    # --- helpers ----------------------------------------------------------------------------

    def _potentials(self, obs: np.ndarray) -> np.ndarray:
        return np.array([self.shaping._potential(o) for o in obs])

    def _batched_options(self, options: list[dict]) -> dict | None:
        """DummyVecEnv's per-env reset options as the vector env's: shared options, and
        per-eye goals as ``{"goals": [...]}``."""
        if not any(options):
            return None
        shared = [{k: v for k, v in o.items() if k != "goal"} for o in options]
        if any(s != shared[0] for s in shared):
            raise ValueError("the batched VecEnv takes the same reset options for every eye "
                             f"(except 'goal'), got {options}")
        out = dict(shared[0])
        goals = [o.get("goal") for o in options]
        if any(g is not None for g in goals):
            if any(g is None for g in goals):
                raise ValueError("give a 'goal' for every eye or none")
            out["goals"] = goals
        return out

    @staticmethod
    def _row(infos: dict, i: int) -> dict[str, Any]:
        """Eye ``i``'s entries of a vector info dict (the masked ones), as a plain dict."""
        row: dict[str, Any] = {}
        for k, v in infos.items():
            if k.startswith("_") or k in ("final_obs", "final_info"):
                continue
            mask = infos.get("_" + k)
            if mask is not None and not mask[i]:
                continue
            if isinstance(v, dict):  # a nested info (the randomised eye's "plant_draw")
                row[k] = BioEyeBatchedVecEnv._row(v, i)
                continue
            x = v[i]
            row[k] = x.item() if isinstance(x, np.generic) else x
        return row


REPRODUCED_ELSEWHERE: tuple[type, ...] = (Monitor, PotentialShaping, HeldActionMap)
"""Sub-env wrappers :func:`batched` reproduces: the Monitor (its CSV and episode statistics),
the shaping and the action maps of :data:`eye_gym.agents.rl.action_maps.ACTION_MAPS`."""


def _make_wrappers() -> tuple[type, ...]:
    """The wrappers ``gym.make`` puts around every env (checks that change no result)."""
    from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker

    return (OrderEnforcing, PassiveEnvChecker)


def batched(venv: VecEnv, **_: Any) -> BioEyeBatchedVecEnv:
    """``vec_env_wrapper`` of the zoo: replace the ``DummyVecEnv`` that the zoo built with a
    :class:`BioEyeBatchedVecEnv` of the same number of eyes, env kwargs, seeds, Monitor folder
    and training wrappers (:class:`~eye_gym.agents.rl.wrappers.PotentialShaping`, the action
    maps of :data:`eye_gym.agents.rl.action_maps.ACTION_MAPS`).

    Raises:
        ValueError: ``venv`` is not a DummyVecEnv of BioEye-v0 (or BioEyePlan-v0) envs, or its
            sub-envs carry a wrapper the batched env cannot reproduce (any other than the
            Monitor, the shaping, an action map and the checks of ``gym.make``: it would be
            dropped silently).
    """
    if isinstance(venv, BioEyeBatchedVecEnv):
        return venv
    if not isinstance(venv, DummyVecEnv):
        raise ValueError(f"vec_env_wrapper {BATCHED_WRAPPER} needs the zoo's DummyVecEnv "
                         f"(--vec-env dummy), got {type(venv).__name__}")
    first = venv.envs[0]
    spec = first.unwrapped.spec
    if spec is None or spec.id not in BATCHED_ENV_IDS:
        raise ValueError(f"{BATCHED_WRAPPER} only batches {BATCHED_ENV_IDS}, got "
                         f"{getattr(spec, 'id', None)}")
    shaping, monitor_file, info_keywords = None, None, INFO_KEYWORDS
    harmless = _make_wrappers()
    env = first
    while isinstance(env, gym.Wrapper):
        if isinstance(env, PotentialShaping):
            shaping = env
        elif isinstance(env, Monitor):
            info_keywords = env.info_keywords
            if env.results_writer is not None:
                monitor_file = Path(env.results_writer.file_handler.name)
        elif not isinstance(env, (*REPRODUCED_ELSEWHERE, *harmless)):
            raise ValueError(f"{BATCHED_WRAPPER} cannot reproduce the wrapper "
                             f"{type(env).__module__}.{type(env).__qualname__} of the zoo's "
                             "sub-envs (it reproduces the Monitor, "
                             "eye_gym.agents.rl.PotentialShaping and the action maps "
                             f"{', '.join(k.path for k in maps.ACTION_MAPS)}); drop the "
                             "wrapper or train without the batched VecEnv (-params "
                             "vec_env_wrapper:None)")
        env = env.env
    action_map = maps.find(first)
    seeds = list(venv._seeds)
    kwargs = {k: v for k, v in spec.kwargs.items() if k != "render_mode"}
    venv.close()
    monitor_dir = None
    if monitor_file is not None:  # the zoo's per-env CSVs stay empty: remove them
        monitor_dir = monitor_file.parent
        for e in venv.envs:
            w = e
            while isinstance(w, gym.Wrapper) and not isinstance(w, Monitor):
                w = w.env
            if isinstance(w, Monitor) and w.results_writer is not None:
                Path(w.results_writer.file_handler.name).unlink(missing_ok=True)
    out = BioEyeBatchedVecEnv(venv.num_envs, kwargs, monitor_dir, info_keywords, shaping,
                              action_map, env_id=spec.id)
    out._seeds = seeds
    return out
