"""Native batched BioEyePlan-v0: N plans played in one compiled loop (BioEye-v0's step kernel
over N workspace rows, each row stepped until its saccade's episode ends)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from eye_gym.checks import holds_bool
from eye_gym.cost import REWARD_TERMS
from eye_gym.envs import step_kernel as EK
from eye_gym.envs.bioeye import command_to_action
from eye_gym.envs.plan import (
    BioEyePlanEnv,
    check_plan_start,
    listing_coordinates,
    plan_observation,
)
from eye_gym.envs.vector import AUTORESET_MODES, check_vector_args, per_eye_goals, vector_seeds


class BioEyePlanVectorEnv(VectorEnv):
    """``num_envs`` independent BioEyePlan-v0 eyes; accepts every :class:`BioEyePlanEnv`
    argument.

    Eye ``i`` draws from its own generator seeded ``seed + i`` (as ``SyncVectorEnv`` of single
    envs does), so the batch reproduces N single envs bit for bit, infos included. A step plays
    every eye's plan in one loop over the control samples: each call of the compiled BioEye
    step advances all eyes whose episode has not ended (the others are skipped).

    ``autoreset_mode`` follows :class:`~eye_gym.envs.vector.BioEyeVectorEnv`: with
    ``AutoresetMode.NEXT_STEP`` (default) the step after a plan resets every eye and returns
    the first observations with reward 0 (the actions are ignored); with
    ``AutoresetMode.SAME_STEP`` every eye is reset in the same call, ``step`` returns the new
    observations, ``terminated=True``, the plans' rewards, ``infos["final_obs"]`` and
    ``infos["final_info"]`` (the plans' infos, masked by ``infos["_final_info"]``), and the
    resets' infos (``start_fallback``, ``start_mode``, reward terms 0).

    ``reset(seed=...)`` takes an int, a list of N ints or Nones, or None; ``reset(options=...)``
    the single env's options applied to every eye, or ``{"goals": [(az, el), ...]}``, one goal
    per eye, for that reset only.

    ``max_episode_steps`` (None, or a whole number >= 1) is Gymnasium's ``TimeLimit`` of each
    sub-env, as ``make_vec(..., max_episode_steps=n)`` passes it: every plan episode is one
    step, so with ``n = 1`` every step is also ``truncated`` (as ``TimeLimit`` reports it on an
    episode that terminates at its limit), with ``n > 1`` none.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}
    AUTORESET_MODES = AUTORESET_MODES

    def __init__(self, num_envs: int = 1,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 max_episode_steps: int | None = None, **kwargs: Any) -> None:
        num_envs, mode, self.max_episode_steps = check_vector_args(num_envs, autoreset_mode,
                                                                   max_episode_steps)
        self.autoreset_mode = mode
        self.metadata = dict(type(self).metadata, autoreset_mode=mode)
        self.num_envs = N = int(num_envs)
        t = BioEyePlanEnv(**kwargs)  # validates the arguments; its configuration is shared
        self.template = t
        self.plant, self.cost, self.u_max = t.plant, t.cost, t.u_max
        self.n_ms, self.control_dt_ms, self.basis = t.n_ms, t.control_dt_ms, t.basis
        self.start_mode, self.start_mixture = t.start_mode, t.start_mixture
        self.motor_noise = t.eye.motor_noise
        self.cost_vector = t.eye.cost_vector
        self.single_observation_space = t.observation_space
        self.single_action_space = t.action_space
        self.observation_structure = t.observation_structure
        self.observation_space = batch_space(t.observation_space, N)
        self.action_space = batch_space(t.action_space, N)
        self.rows = t.eye.rows.with_rows(N)
        self._A = np.zeros((N, 12 if self.motor_noise > 0 else 6))
        self._DONE = np.zeros(N, np.bool_)
        self._rngs = [seeding.np_random(None)[0] for _ in range(N)]
        self._obs = np.zeros(self.observation_space.shape, np.float32)
        self._needs_reset = False

    @property
    def goal_azel(self) -> np.ndarray:
        """(N, 2) goals (azimuth, elevation) deg of the current episodes."""
        return self.rows.goal_azel

    def _reset_rows(self, start=None, goals=None) -> None:
        """Start every eye's next episode (the single env's draws, in the same order: no start
        is ``start_mode``, a ``"mixture"`` drawn by the rows)."""
        for i in range(self.num_envs):
            self.rows.reset(i, self._rngs[i], start, None if goals is None else goals[i])
        self._obs = plan_observation(listing_coordinates(self.rows.start_quat),
                                     self.rows.WS[:, EK.W_GOAL:EK.W_GOAL + 2])
        self._needs_reset = False

    def _reset_infos(self) -> dict:
        N = self.num_envs
        ones = np.ones(N, np.bool_)
        info = {f"reward_{t}": np.zeros(N) for t in REWARD_TERMS}
        info["start_fallback"] = self.rows.start_fallback
        info["start_mode"] = self.rows.episode_start_mode.copy()
        for k in list(info):
            info["_" + k] = ones
        return info

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        N = self.num_envs
        if seed is not None:
            seeds = vector_seeds(seed, N)
            super().reset(seed=seeds[0])
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        opts = self.rows.check_options(options, extra=("goals",))
        check_plan_start(opts.get("start"))
        self._reset_rows(opts.get("start"), per_eye_goals(self.rows, opts, N))
        return self._obs.copy(), self._reset_infos()

    def step(self, actions):
        N = self.num_envs
        a = np.asarray(actions)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {a.shape}")
        if a.dtype.kind not in "iuf" or (a is not actions and holds_bool(actions)):
            raise TypeError(f"actions must be real numbers (float32 in [-1, 1], not bools), "
                            f"got dtype {a.dtype}")
        if self.autoreset_mode == AutoresetMode.NEXT_STEP and self._needs_reset:
            self._reset_rows()
            return (self._obs.copy(), np.zeros(N), np.zeros(N, np.bool_), np.zeros(N, np.bool_),
                    self._reset_infos())
        bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1))
        if bad.size:
            raise ValueError(f"actions of eye {bad[0]} contain NaN or inf: {a[bad[0]].tolist()}")
        info = self._play(a)
        final_obs = plan_observation(self.rows.WS[:, EK.W_INFO + EK.I_ROTVEC + 1:
                                                  EK.W_INFO + EK.I_ROTVEC + 3],
                                     self.rows.WS[:, EK.W_GOAL:EK.W_GOAL + 2])
        rewards = -info["J"]
        terminated = np.ones(N, np.bool_)
        # TimeLimit after the one step of every episode: truncated only at a limit of 1
        truncated = np.full(N, self.max_episode_steps == 1)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._needs_reset = True
            self._obs = final_obs
            return final_obs.copy(), rewards, terminated, truncated, info
        self._reset_rows()
        infos = self._reset_infos()
        infos["final_obs"], infos["_final_obs"] = final_obs, terminated.copy()
        infos["final_info"], infos["_final_info"] = info, terminated.copy()
        return self._obs.copy(), rewards, terminated, truncated, infos

    def _play(self, a: np.ndarray) -> dict:
        """Play every eye's plan to its episode end; the info arrays of the N plans."""
        N, rows = self.num_envs, self.rows
        WS = rows.WS
        uh = WS[:, EK.W_UH:EK.W_UH + 6].copy()
        obs = self._obs  # the plans' observations (the main-sequence prior reads them)
        acts = command_to_action(self.basis.commands(a, uh, self.u_max, obs), uh[:, None, :],
                                 self.u_max)
        total = np.zeros(N)
        terms = np.zeros((N, len(REWARD_TERMS)))
        n_steps = np.zeros(N, np.int64)
        done = np.zeros(N, np.bool_)
        err, ok = np.zeros(N), np.zeros(N, np.bool_)
        for k in range(acts.shape[1]):
            self._A[:, :6] = acts[:, k]
            if self.motor_noise > 0:  # stepped eyes only, as each single env draws
                for i in np.flatnonzero(~done):
                    self._A[i, 6:] = self.motor_noise * self._rngs[i].standard_normal(6)
            bad = EK.env_step_kernel(self.plant.P, self.plant.integ_id, self.plant.substeps,
                                     self.n_ms, self.u_max, self.cost_vector, self._A, WS,
                                     rows.OBS, self._DONE, done)
            if bad != -1:  # the actions are finite (checked): the integration diverged
                self._DONE[:] = False  # the rows stay non-finite: every step raises until reset()
                raise EK.step_error(bad, self.plant, acts[:, k], batched=True)
            live = ~done
            r = WS[:, EK.W_REW:EK.W_REW + len(REWARD_TERMS)]
            # added in term order, as BioEye's step adds them (bit-identical to the single env)
            total[live] += r[live, 0] + r[live, 1] + r[live, 2] + r[live, 3]
            terms[live] += r[live]
            n_steps[live] = k + 1
            ended = live & self._DONE
            if ended.any():
                err[ended], ok[ended] = rows.end_episodes(ended)
                done |= ended
            if done.all():
                break
        else:  # pragma: no cover - K = T_max + W samples always reach the episode end
            raise RuntimeError("a BioEye episode did not terminate within the plan")
        self._DONE[:] = False
        sacc_end = WS[:, EK.W_T] * self.control_dt_ms
        info = {"J": -total, **{f"J_{t}": -terms[:, j] + 0.0 for j, t in enumerate(REWARD_TERMS)},
                **{f"reward_{t}": terms[:, j] for j, t in enumerate(REWARD_TERMS)},
                "gaze_error_deg": err, "is_success": ok, "saccade_end_ms": sacc_end,
                "saccade_ended": np.ones(N, np.bool_),
                "planned_duration_ms": self.basis.planned_duration_ms(a, obs),
                "n_steps": n_steps, "start_fallback": self.rows.start_fallback,
                "start_mode": self.rows.episode_start_mode.copy()}
        ones = np.ones(N, np.bool_)
        for k in list(info):
            info["_" + k] = ones
        return info

