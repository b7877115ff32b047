"""Native batched BioEye-v0: N eyes stepped in one compiled call (the same kernel as the single
env), with Gymnasium's next-step (default) or same-step autoreset."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from eye_gym import rotations as rot
from eye_gym.envs import kernel as EK
from eye_gym.envs.bioeye import BioEyeEnv
from eye_gym.envs.episode import PRIMARY_QUAT, check_in_range, resolve_start, sample_goal

_ZERO3 = np.zeros(3)


class BioEyeVectorEnv(VectorEnv):
    """``num_envs`` independent BioEye-v0 eyes; accepts every :class:`BioEyeEnv` argument.

    Sub-env ``i`` draws from its own generator seeded ``seed + i`` (as ``SyncVectorEnv`` of
    single envs does), so the batch reproduces N single envs exactly.

    ``autoreset_mode`` (``metadata["autoreset_mode"]``) follows ``SyncVectorEnv``:

    - ``AutoresetMode.NEXT_STEP`` (default): the step after a termination resets that eye and
      returns its first observation with reward 0 (the action is ignored).
    - ``AutoresetMode.SAME_STEP``: an eye that terminates is reset in the same call; ``step``
      returns ``terminated=True``, the finished episode's last reward and the new episode's
      first observation, with ``infos["final_obs"]`` ((N, 21) float32, valid where
      ``infos["_final_obs"]``) and ``infos["final_info"]`` (the finished episodes' per-eye info
      arrays, masked by ``infos["_final_info"]``); the eye's other infos are the reset's.

    ``reset(options=...)`` takes the single env's options, applied to every eye, or
    ``{"goals": [(az, el), ...]}`` with one goal per eye.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}
    AUTORESET_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)

    def __init__(self, num_envs: int = 1,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 **kwargs: Any) -> None:
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            mode = None
        if mode not in self.AUTORESET_MODES:
            raise ValueError(
                f"autoreset_mode must be one of {[m.value for m in self.AUTORESET_MODES]} "
                f"(AutoresetMode.NEXT_STEP or SAME_STEP), got {autoreset_mode!r}")
        self.autoreset_mode = mode
        self.metadata = dict(type(self).metadata, autoreset_mode=mode)
        kwargs.pop("render_mode", None)  # rendering is per single env
        self.num_envs = int(num_envs)
        self._template = BioEyeEnv(**kwargs)
        t = self._template
        self.plant, self.cost, self._C = t.plant, t.cost, t._C
        self.n_ms, self.u_max, self.control_dt_ms = t.n_ms, t.u_max, t.control_dt_ms
        self.single_observation_space = t.observation_space
        self.single_action_space = t.action_space
        self.observation_space = batch_space(t.observation_space, self.num_envs)
        self.action_space = batch_space(t.action_space, self.num_envs)
        N = self.num_envs
        self._WS = np.zeros((N, EK.W_SIZE))
        self._A = np.zeros((N, 6))
        self._OBS = np.zeros((N, EK.OBS_SIZE), np.float32)
        self._DONE = np.zeros(N, np.bool_)
        self._needs_reset = np.zeros(N, np.bool_)
        self._no_skip = np.zeros(N, np.bool_)
        self._rngs = [seeding.np_random(None)[0] for _ in range(N)]
        self._last_quat: list[np.ndarray | None] = [None] * N
        self._options: dict = {}
        self.goal_azel = np.zeros((N, 2))

    def _reset_eye(self, i: int, options: dict, goal=None) -> None:
        t = self._template
        start = options.get("start", t.start_mode)
        primary = isinstance(start, str) and start == "zero"
        q0 = PRIMARY_QUAT if primary else resolve_start(
            start, self._rngs[i], self._last_quat[i], t.random_start_max_deg)
        if goal is None:
            goal = options.get("goal")
        if goal is not None:
            goal = check_in_range(goal, t.oculomotor_range_deg, "goal")
        else:
            goal = sample_goal(self._rngs[i], q0, t.goal_amplitude_deg, t.oculomotor_range_deg)
        if not primary:
            q0 = rot.quat_canonical(q0)
        self.goal_azel[i] = goal
        g = rot.listing_rotvec(goal[0], goal[1])
        u_hold = t._pretension.primary if primary else t._pretension(q0)
        EK.reset_row(self.plant.P, self._WS[i], q0, u_hold, g[1:],
                     _ZERO3 if primary else q0[1:] / q0[0], self._C, self._OBS[i])
        self._needs_reset[i] = False

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        super().reset(seed=seed)
        N = self.num_envs
        if seed is not None:
            seeds = [seed + i for i in range(N)] if isinstance(seed, int) else list(seed)
            if len(seeds) != N:
                raise ValueError(f"expected {N} seeds, got {len(seeds)}")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        options = dict(options or {})
        goals = options.pop("goals", None)
        if goals is not None and len(goals) != N:
            raise ValueError(f"options['goals'] needs one goal per eye ({N}), got {len(goals)}")
        self._options = options
        for i in range(N):
            self._reset_eye(i, options, None if goals is None else goals[i])
        return self._OBS.copy(), self._infos(np.zeros((N, 3)))

    def step(self, actions):
        a = np.asarray(actions)
        if a.shape != (self.num_envs, 6):
            raise ValueError(f"actions must have shape ({self.num_envs}, 6), got {a.shape}")
        self._A[:] = a
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        # next-step: eyes that terminated last step are reset now instead of stepped
        resetting = self._no_skip if same_step else self._needs_reset.copy()
        bad = EK.env_step_kernel(self.plant.P, self.plant.integ_id, self.plant.substeps,
                                 self.n_ms, self.u_max, self._C, self._A, self._WS, self._OBS,
                                 self._DONE, resetting)
        if bad >= 0:
            raise ValueError(f"actions of eye {bad} contain NaN or inf: {a[bad].tolist()}")
        rew = self._WS[:, EK.W_REW:EK.W_REW + 3].copy()
        terminated = self._DONE.copy()
        rewards = rew[:, 0] + rew[:, 1] + rew[:, 2]
        final = None
        if same_step:
            if terminated.any():
                final_obs = np.zeros_like(self._OBS)
                final_obs[terminated] = self._OBS[terminated]
                final = (final_obs, self._infos(rew.copy(), terminated))
            resetting = terminated
        for i in np.flatnonzero(resetting):
            self._last_quat[i] = self._WS[i, EK.W_S:EK.W_S + 4].copy()
            self._reset_eye(i, self._options)
            rew[i] = 0.0
            self._DONE[i] = False
        if not same_step:
            rewards[resetting] = 0.0
            terminated[resetting] = False
            self._needs_reset = terminated.copy()
        infos = self._infos(rew)
        if final is not None:
            infos["final_obs"], infos["_final_obs"] = final[0], terminated.copy()
            infos["final_info"], infos["_final_info"] = final[1], terminated.copy()
        return (self._OBS.copy(), rewards, terminated, np.zeros(self.num_envs, np.bool_),
                infos)

    def _infos(self, rew: np.ndarray, mask: np.ndarray | None = None) -> dict:
        buf = self._WS[:, EK.W_INFO:].copy()
        ones = np.ones(self.num_envs, np.bool_) if mask is None else mask.copy()
        info = {
            "reward_duration": rew[:, 0], "reward_accuracy": rew[:, 1],
            "reward_energy": rew[:, 2], "rotvec": buf[:, 0:3], "quat": buf[:, 3:7],
            "omega": buf[:, 7:10], "motor_angles": buf[:, 10:16], "tension": buf[:, 16:22],
            "slack": buf[:, 16:22] <= 0.0,
            "saccade_ended": self._WS[:, EK.W_ENDED] > 0.0,
        }
        for k in list(info):
            info["_" + k] = ones
        return info
