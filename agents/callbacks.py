"""Stable-Baselines3 callbacks of ``train.py``: cost terms in TensorBoard, VecNormalize saved with
the best model, checkpoints that keep only the latest replay buffer, and the run's progress
record."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

COST_TERMS: tuple[str, ...] = ("duration", "accuracy", "energy")


class CostTermsCallback(BaseCallback):
    """Logs per finished training episode the weighted cost terms (``cost/J_duration`` etc.,
    each ``-sum reward_<term>``), the total ``cost/J``, the gaze error ``eye/gaze_error_deg``
    (deg), the saccade end ``eye/saccade_end_ms`` (ms) and ``eye/success``, averaged over
    the episodes finished since the last log dump (SB3 ``record_mean``)."""

    def _on_training_start(self) -> None:
        self._acc = np.zeros((self.training_env.num_envs, len(COST_TERMS)))

    def _on_step(self) -> bool:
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
                if "gaze_error_deg" in info:
                    self.logger.record_mean("eye/gaze_error_deg", float(info["gaze_error_deg"]))
                    self.logger.record_mean("eye/success", float(info["is_success"]))
                if info.get("saccade_end_ms") is not None:
                    self.logger.record_mean("eye/saccade_end_ms", float(info["saccade_end_ms"]))
                self._acc[i] = 0.0
        return True


class SaveVecNormalizeCallback(BaseCallback):
    """``callback_on_new_best`` of the EvalCallback: saves the training env's VecNormalize
    statistics next to ``best_model.zip`` (as ``best_vecnormalize.pkl``), so the best model is
    always evaluated with the statistics it was selected with."""

    def __init__(self, save_path: str | Path, name: str = "best_vecnormalize.pkl",
                 verbose: int = 0) -> None:
        super().__init__(verbose)
        self.save_path = Path(save_path)
        self.name = name

    def _on_step(self) -> bool:
        vn = self.model.get_vec_normalize_env()
        if vn is not None:
            vn.save(str(self.save_path / self.name))
        best = {"num_timesteps": int(self.num_timesteps),
                "best_mean_reward": float(getattr(self.parent, "best_mean_reward", np.nan))}
        (self.save_path / "best_model.json").write_text(json.dumps(best) + "\n")
        return True


class LatestReplayCheckpoint(CheckpointCallback):
    """SB3's CheckpointCallback (model, VecNormalize and, for off-policy algorithms, the
    replay buffer at every ``save_freq`` calls) that deletes the replay buffers of older
    checkpoints: resuming needs only the latest, and each one is megabytes."""

    def _on_step(self) -> bool:
        result = super()._on_step()
        if self.save_replay_buffer and self.n_calls % self.save_freq == 0:
            latest = Path(self._checkpoint_path("replay_buffer_", extension="pkl"))
            for f in Path(self.save_path).glob(f"{self.name_prefix}_replay_buffer_*_steps.pkl"):
                if f != latest:
                    f.unlink(missing_ok=True)
        return result


class ProgressRecordCallback(BaseCallback):
    """Writes ``progress.json`` (timesteps, wall time s, env steps/s) every ``every`` calls
    and at the end, so a killed run says how far it got."""

    def __init__(self, path: str | Path, every: int = 1000, t0: float | None = None) -> None:
        super().__init__(0)
        self.path = Path(path)
        self.every = max(1, int(every))
        self.t0 = time.time() if t0 is None else t0

    def _write(self) -> None:
        wall = time.time() - self.t0
        rec = {"num_timesteps": int(self.num_timesteps), "wall_time_s": round(wall, 2),
               "steps_per_s": round(self.num_timesteps / max(wall, 1e-9), 1)}
        self.path.write_text(json.dumps(rec) + "\n")

    def _on_step(self) -> bool:
        if self.n_calls % self.every == 0:
            self._write()
        return True

    def _on_training_end(self) -> None:
        self._write()
