"""Stable-Baselines3 callbacks for runs of the rl-baselines3-zoo trainer on BioEye-v0 (and
BioEyePlan-v0, whose episodes are one plan each).

:class:`BioEyeRunCallback` is named in ``hyperparams/<algo>.yml`` (``callback:``), so both
``python train.py`` and ``python -m rl_zoo3.train`` build it. At the start of training it

* makes the zoo's ``EvalCallback`` score the exact cost on the fixed 24-target zero-initial set:
  its eval env is rebuilt from the zoo's eval env kwargs (``--eval-env-kwargs``, default the
  training ones) without reward shaping but with the training's action map
  (:mod:`eye_gym.agents.rl.action_maps`), cycling the fixed goals, with ``n_eval_episodes`` a
  multiple of 24 (:func:`make_eval_vec_env`);
* saves the VecNormalize statistics with every checkpoint and with the best model
  (``best_vecnormalize.pkl``), and keeps only the latest checkpoint's replay buffer;
* writes ``metadata.json`` in the run folder (plant digest, cost, the task conditions the
  loader checks, versions, seed, command), updated at the end with the step count, wall time
  and best evaluation;

and during training it logs the cost terms of the finished episodes.
"""

from __future__ import annotations

import json
import math
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CallbackList,
    CheckpointCallback,
    EvalCallback,
)
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecNormalize

from eye_gym import ENV_ID
from eye_gym.agents.rl import action_maps as maps
from eye_gym.agents.rl.action_maps import ActionMap
from eye_gym.agents.rl.wrappers import GoalCycleWrapper, PotentialShaping
from eye_gym.cost import REWARD_TERMS

COST_TERMS: tuple[str, ...] = REWARD_TERMS  # the env's info["reward_<term>"] keys
N_GOALS = 24  # the fixed zero-initial evaluation set (eye_gym.saccade_sets.paper_set)


def _flatten(cb: BaseCallback) -> list[BaseCallback]:
    if isinstance(cb, CallbackList):
        return [c for sub in cb.callbacks for c in _flatten(sub)]
    return [cb]


def _base_venv(venv: VecEnv) -> VecEnv:
    while isinstance(venv, VecEnvWrapper):
        venv = venv.venv
    return venv


def monitor_folder(venv: VecEnv) -> Path | None:
    """The folder of the training env's Monitor CSV (the zoo's run folder), if it writes one."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from eye_gym.agents.rl.vec_env import BioEyeBatchedVecEnv

    base = _base_venv(venv)
    writer = None
    if isinstance(base, BioEyeBatchedVecEnv):
        writer = base._writer
    elif isinstance(base, DummyVecEnv):
        env = base.envs[0]
        while env is not None and not isinstance(env, Monitor):
            env = getattr(env, "env", None)
        writer = None if env is None else env.results_writer
    if writer is None:
        return None
    return Path(writer.file_handler.name).parent


class SaveBestVecNormalize(BaseCallback):
    """``callback_on_new_best``: saves the training env's VecNormalize as
    ``best_vecnormalize.pkl`` and the best step and return in ``best_model.json`` next to
    ``best_model.zip``, then runs the zoo's own ``callback_on_new_best`` (if any)."""

    def __init__(self, save_path: str | Path, then: BaseCallback | None = None) -> None:
        super().__init__(0)
        self.save_path = Path(save_path)
        self.then = then

    def _on_step(self) -> bool:
        vn = self.model.get_vec_normalize_env()
        if vn is not None:
            vn.save(str(self.save_path / "best_vecnormalize.pkl"))
        best = {"num_timesteps": int(self.num_timesteps),
                "best_mean_reward": float(getattr(self.parent, "best_mean_reward", np.nan))}
        (self.save_path / "best_model.json").write_text(json.dumps(best) + "\n")
        if self.then is not None:
            self.then.parent = self.parent
            return self.then.on_step()
        return True


class LatestReplayCheckpoint(CheckpointCallback):
    """SB3's CheckpointCallback with the VecNormalize statistics of every checkpoint and, for
    off-policy algorithms, the replay buffer of the latest one only (each is megabytes)."""

    def _on_step(self) -> bool:
        result = super()._on_step()
        if self.save_replay_buffer and self.n_calls % self.save_freq == 0:
            latest = Path(self._checkpoint_path("replay_buffer_", extension="pkl"))
            for f in Path(self.save_path).glob(f"{self.name_prefix}_replay_buffer_*_steps.pkl"):
                if f != latest:
                    f.unlink(missing_ok=True)
        return result


class BioEyeRunCallback(BaseCallback):
    """The run's evaluation, checkpoints, metadata and cost-term logs (see the module doc).

    Args:
        save_replay_buffer: save the replay buffer with the checkpoints of off-policy
            algorithms (only the latest is kept).
        verbose: 1 prints what it changed in the zoo's callbacks.
    """

    def __init__(self, save_replay_buffer: bool = True, verbose: int = 1) -> None:
        super().__init__(verbose)
        self.save_replay_buffer = bool(save_replay_buffer)
        self.run_dir: Path | None = None
        self.t0 = time.time()

    # --- setup ------------------------------------------------------------------------------

    def _on_training_start(self) -> None:
        self.t0 = time.time()
        self._acc = np.zeros((self.training_env.num_envs, len(COST_TERMS)))
        # told by train.py's manager (eye_gym.agents.rl.zoo), else the Monitor CSV's folder
        self.run_dir = self.run_dir or monitor_folder(self.training_env)
        root = self.locals.get("callback")
        siblings = _flatten(root) if isinstance(root, BaseCallback) else []
        for cb in siblings:
            if isinstance(cb, EvalCallback):
                self._fix_eval(cb)
                if self.run_dir is None and cb.log_path is not None:
                    self.run_dir = Path(cb.log_path).parent  # log_path is <run>/evaluations
            elif isinstance(cb, CheckpointCallback) and self.run_dir is None:
                self.run_dir = Path(cb.save_path)  # e.g. SubprocVecEnv: no Monitor to ask
        if isinstance(root, CallbackList):
            self._replace_checkpoints(root)
        if self.run_dir is not None:
            self.write_metadata()

    def _fix_eval(self, cb: EvalCallback) -> None:
        old = cb.eval_env
        spec = old.get_attr("spec")[0]
        action_map, _ = training_wrappers(self.training_env)  # the action map, never the shaping
        new = make_eval_vec_env(dict(spec.kwargs), old if isinstance(old, VecNormalize) else None,
                                spec.id, action_map)
        old.close()
        cb.eval_env = new
        n = max(N_GOALS, int(math.ceil(cb.n_eval_episodes / N_GOALS)) * N_GOALS)
        if self.verbose and n != cb.n_eval_episodes:
            print(f"BioEyeRunCallback: evaluation on the fixed {N_GOALS}-target set, "
                  f"n_eval_episodes {cb.n_eval_episodes} -> {n}")
        cb.n_eval_episodes = n
        cb.deterministic = True
        if cb.best_model_save_path is not None:
            best = SaveBestVecNormalize(cb.best_model_save_path, cb.callback_on_new_best)
            best.init_callback(self.model)
            best.parent = cb
            cb.callback_on_new_best = best

    def _replace_checkpoints(self, root: CallbackList) -> None:
        for i, cb in enumerate(root.callbacks):
            if isinstance(cb, CallbackList):
                self._replace_checkpoints(cb)
            elif type(cb) is CheckpointCallback:
                off_policy = hasattr(self.model, "replay_buffer")
                new = LatestReplayCheckpoint(
                    cb.save_freq, cb.save_path, cb.name_prefix,
                    save_replay_buffer=self.save_replay_buffer and off_policy,
                    save_vecnormalize=True, verbose=cb.verbose)
                new.init_callback(self.model)
                root.callbacks[i] = new

    # --- metadata ---------------------------------------------------------------------------

    def metadata(self) -> dict[str, Any]:
        import gymnasium
        import rl_zoo3
        import stable_baselines3 as sb3
        import torch

        import eye_gym
        from eye_gym.agents.rl.conditions import env_conditions

        env = _base_venv(self.training_env)
        spec = env.get_attr("spec")[0]
        env_kwargs = {k: v for k, v in (spec.kwargs or {}).items() if k != "render_mode"}
        # the env's own class (BioEye-v0, BioEyePlan-v0): its plant and cost
        e = gymnasium.make(spec.id, disable_env_checker=True, **env_kwargs).unwrapped
        vn = self.model.get_vec_normalize_env()
        action_map, shaping = training_wrappers(self.training_env)
        best_file = None if self.run_dir is None else self.run_dir / "best_model.json"
        return {
            "algo": type(self.model).__name__.lower(), "env": spec.id,
            "command": " ".join(["python", *map(shlex.quote, sys.argv)]),
            "seed": self.model.seed, "n_envs": int(self.training_env.num_envs),
            "vec_env": type(env).__name__, "env_kwargs": env_kwargs,
            "normalize": vn is not None,
            "normalize_kwargs": None if vn is None else {
                "norm_obs": vn.norm_obs, "norm_reward": vn.norm_reward,
                "clip_obs": vn.clip_obs, "epsilon": vn.epsilon, "gamma": vn.gamma},
            **maps.metadata_of(action_map),
            "reward_shaping": None if shaping is None else shaping_record(shaping),
            "plant_digest": e.nominal_plant.params.digest(), "cost_params": e.cost.to_dict(),
            # the resolved task conditions the loader checks envs against (defaults included,
            # so a later change of a default does not change what this agent was trained on)
            "task_conditions": {k: v for k, v in env_conditions(getattr(e, "eye", e)).items()
                                if k not in ("plant", "cost")},
            "num_timesteps": int(self.model.num_timesteps),
            "wall_time_s": round(time.time() - self.t0, 1),
            "best": json.loads(best_file.read_text()) if best_file and best_file.is_file()
            else None,
            "eye_gym_version": eye_gym.__version__, "rl_zoo3_version": rl_zoo3.__version__,
            "stable_baselines3_version": sb3.__version__, "torch_version": torch.__version__,
            "gymnasium_version": gymnasium.__version__,
            "python_version": sys.version.split()[0],
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }

    def write_metadata(self) -> None:
        assert self.run_dir is not None
        path = self.run_dir / "metadata.json"
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(self.metadata(), indent=2, default=str) + "\n")
        tmp.replace(path)  # atomic: a killed run never leaves half a file

    # --- per step ---------------------------------------------------------------------------

    def _on_step(self) -> bool:
        """Log per finished episode the weighted cost terms (``cost/J_<term>`` = -sum of
        ``reward_<term>``), ``cost/J``, the gaze error (deg), the saccade end (ms) and the
        success flag, averaged over the episodes since the last dump."""
        infos = self.locals.get("infos", [])
        dones = self.locals.get("dones", np.zeros(len(infos), bool))
        for i, info in enumerate(infos):
            for j, k in enumerate(COST_TERMS):
                self._acc[i, j] += info.get(f"reward_{k}", 0.0)
            if dones[i]:
                terms = -self._acc[i]
                for j, k in enumerate(COST_TERMS):
                    self.logger.record_mean(f"cost/J_{k}", float(terms[j]))
                self.logger.record_mean("cost/J", float(terms.sum()))
                if info.get("gaze_error_deg") is not None:
                    self.logger.record_mean("eye/gaze_error_deg", float(info["gaze_error_deg"]))
                if info.get("is_success") is not None:
                    self.logger.record_mean("eye/success", float(info["is_success"]))
                if info.get("saccade_end_ms") is not None:
                    self.logger.record_mean("eye/saccade_end_ms", float(info["saccade_end_ms"]))
                self._acc[i] = 0.0
        return True

    def _on_training_end(self) -> None:
        if self.run_dir is not None:
            self.write_metadata()


def shaping_record(shaping: PotentialShaping) -> dict[str, Any]:
    """The metadata of a :class:`~eye_gym.agents.rl.wrappers.PotentialShaping` (wrapper or
    template)."""
    return {"type": "potential", "scale": shaping.scale, "gamma": shaping.gamma}


def training_wrappers(venv: VecEnv) -> tuple[ActionMap | None, PotentialShaping | None]:
    """What a loader and the evaluation must know of the training wrappers: the action map
    (:func:`eye_gym.agents.rl.action_maps.find`) and the shaping (wrapper or template)."""
    from eye_gym.agents.rl.vec_env import BioEyeBatchedVecEnv

    base = _base_venv(venv)
    if isinstance(base, BioEyeBatchedVecEnv):
        return base.action_map, base.shaping
    env = getattr(base, "envs", [None])[0]
    if env is None:  # e.g. SubprocVecEnv: the sub-envs live in other processes
        return None, None
    shaping = None
    w = env
    while isinstance(w, gym.Wrapper):
        if isinstance(w, PotentialShaping):
            shaping = w
        w = w.env
    return maps.find(env), shaping


def make_eval_vec_env(env_kwargs: dict | None = None, like: Any = None, env_id: str = ENV_ID,
                      action_map: ActionMap | None = None):
    """The evaluation VecEnv of every run: one ``Monitor``-wrapped ``env_id`` (BioEye-v0 or
    BioEyePlan-v0) with the exact cost (no shaping), cycling the fixed 24-target zero-initial
    set (:class:`~eye_gym.agents.rl.wrappers.GoalCycleWrapper`), with the training's action map
    (the network's outputs mean nothing without it), normalised like ``like`` (a training-side
    ``VecNormalize``, frozen: ``training=False, norm_reward=False``) when given."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    kwargs = {k: v for k, v in (env_kwargs or {}).items() if k != "render_mode"}

    def make() -> gym.Env:
        env: gym.Env = GoalCycleWrapper(gym.make(env_id, **kwargs))
        if action_map is not None:
            env = action_map.wrap(env)
        return Monitor(env)

    venv = DummyVecEnv([make])
    if like is None:
        return venv
    out = VecNormalize(venv, training=False, norm_obs=like.norm_obs, norm_reward=False,
                       clip_obs=like.clip_obs, epsilon=like.epsilon, gamma=like.gamma)
    out.obs_rms = like.obs_rms.copy() if hasattr(like.obs_rms, "copy") else like.obs_rms
    return out
