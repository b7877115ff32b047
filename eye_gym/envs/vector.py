"""Native batched BioEye-v0: N eyes stepped in one compiled call (the same kernel as the single
env), with Gymnasium's next-step (default) or same-step autoreset."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from eye_gym.checks import holds_bool, integer_arg, real_array
from eye_gym.envs import layout as L
from eye_gym.envs import step_kernel as EK
from eye_gym.envs.bioeye import BioEyeEnv
from eye_gym.envs.episode import check_in_range

AUTORESET_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
"""The autoreset modes of the native batched envs (this one and BioEyePlan-v0's)."""


def check_vector_args(num_envs: Any, autoreset_mode: Any, max_episode_steps: Any = None
                      ) -> tuple[int, AutoresetMode, int | None]:
    """Validated ``(num_envs, autoreset_mode, max_episode_steps)`` of a native batched env.

    Raises:
        ValueError: ``num_envs`` not an int >= 1, an autoreset mode other than
            :data:`AUTORESET_MODES`, or ``max_episode_steps`` not None or a whole number >= 1.
        TypeError: ``max_episode_steps`` not a number.
    """
    if isinstance(num_envs, (bool, np.bool_)) or not isinstance(num_envs, (int, np.integer)) \
            or num_envs < 1:
        raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
    try:
        mode = AutoresetMode(autoreset_mode)
    except ValueError:
        mode = None
    if mode not in AUTORESET_MODES:
        raise ValueError(
            f"autoreset_mode must be one of {[m.value for m in AUTORESET_MODES]} "
            f"(AutoresetMode.NEXT_STEP or SAME_STEP), got {autoreset_mode!r}")
    if max_episode_steps is not None:
        max_episode_steps = integer_arg("max_episode_steps", max_episode_steps,
                                        ">= 1 (steps; or None: no truncation)", lambda n: n >= 1)
    return int(num_envs), mode, max_episode_steps


def vector_seeds(seed: Any, n: int) -> list[int | None]:
    """The per-eye seeds of ``reset(seed=...)``: an int s gives s, s + 1, ..., s + n - 1 (as
    ``SyncVectorEnv`` of single envs); a list gives one seed (or None) per eye.

    Raises:
        TypeError / ValueError: anything else, or a seed that is not an int >= 0.
    """
    allowed = f"an int >= 0, a list of {n} ints >= 0 or Nones, or None"
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
        seeds = [int(seed) + i for i in range(n)]
    elif isinstance(seed, (list, tuple, np.ndarray)):
        seeds = list(seed)
        if len(seeds) != n:
            raise ValueError(f"seed must be {allowed}; got {len(seeds)} seeds")
    else:
        raise TypeError(f"seed must be {allowed}; got {seed!r}")
    for s in seeds:
        if s is not None and (isinstance(s, (bool, np.bool_))
                              or not isinstance(s, (int, np.integer)) or s < 0):
            raise ValueError(f"seed must be {allowed}; got {seed!r}")
    return [None if s is None else int(s) for s in seeds]


def per_eye_goals(rows, opts: dict, n: int) -> list | None:
    """One validated goal per eye from ``opts["goals"]`` (popped), else ``opts["goal"]`` for
    every eye, else None (each eye draws its own).

    Raises:
        TypeError: ``goals`` not real numbers.
        ValueError: ``goals`` not of shape (n, 2) (one (azimuth_deg, elevation_deg) per eye),
            a goal outside the oculomotor range, or both ``goal`` and ``goals``.
    """
    goals = opts.pop("goals", None)
    if goals is None:
        return None if opts.get("goal") is None else [opts["goal"]] * n
    if opts.get("goal") is not None:
        raise ValueError("options take 'goal' (every eye) or 'goals' (one per eye), not both")
    allowed = f"one (azimuth_deg, elevation_deg) per eye, shape ({n}, 2)"
    g = real_array(goals, "options['goals']", allowed)
    if g.shape != (n, 2):
        raise ValueError(f"options['goals'] must be {allowed}; got shape {g.shape}: {goals!r}")
    return [check_in_range(gi, rows.oculomotor_range_deg, f"options['goals'][{i}]")
            for i, gi in enumerate(g)]


class BioEyeVectorEnv(VectorEnv):
    """``num_envs`` independent BioEye-v0 eyes; accepts every :class:`BioEyeEnv` argument.

    Sub-env ``i`` draws from its own generator seeded ``seed + i`` (as ``SyncVectorEnv`` of
    single envs does), so the batch reproduces N single envs exactly.

    ``autoreset_mode`` (``metadata["autoreset_mode"]``) follows ``SyncVectorEnv``:

    - ``AutoresetMode.NEXT_STEP`` (default): the step after a termination (or truncation)
      resets that eye and returns its first observation with reward 0 (the action is ignored).
    - ``AutoresetMode.SAME_STEP``: an eye that terminates (or is truncated) is reset in the same
      call; ``step`` returns ``terminated=True`` (``truncated=True``), the finished episode's
      last reward and the new episode's first observation, with ``infos["final_obs"]``
      ((N, 21) float32, valid where ``infos["_final_obs"]``) and ``infos["final_info"]`` (the
      finished episodes' per-eye info arrays, masked by ``infos["_final_info"]``); the eye's
      other infos are the reset's.

    ``reset(seed=...)`` takes an int (eye ``i`` gets ``seed + i``), a list of N ints or Nones,
    or None (the generators go on). ``reset(options=...)`` takes the single env's options
    (validated alike), applied to every eye, or ``{"goals": [(az, el), ...]}`` with one goal per
    eye (shape (N, 2); not together with ``"goal"``); they apply to that reset only: autoresets
    draw new goals and use ``start_mode``, as ``SyncVectorEnv`` of single envs does. Every start
    mode, "chain" included, and the fallback of invalid drawn or carried starts are the single
    env's (:class:`eye_gym.envs.episode.EyeRows`, the one reset path).

    ``max_episode_steps`` (None: no truncation) truncates an eye's episode after that many
    steps as Gymnasium's ``TimeLimit`` does on each sub-env of ``SyncVectorEnv`` (what
    ``gymnasium.make_vec(..., vectorization_mode="sync", max_episode_steps=n)`` builds; with
    ``"vector_entry_point"`` make_vec passes it here): ``truncated`` is True at the n-th step
    of an episode (``terminated`` too if it also ends there), and the eye is autoreset as after
    a termination (a "continuous"/"chain" start then begins where the eye was truncated).

    A step whose integration diverges (a non-finite state, which the constructor's stability
    check of the plant parameters did not foresee) raises the plant's
    :class:`~eye_gym.plant.plant.IntegrationDivergedError` naming the eye; ``reset()`` then
    starts over.

    ``infos`` holds the single env's keys as per-eye arrays, each with its ``_key`` mask:
    ``saccade_end_ms`` (NaN where the saccade has not ended, masked by ``saccade_ended``),
    ``gaze_error_deg`` and ``is_success`` where an episode finished this step (in same-step mode
    inside ``final_info``), ``start_fallback`` where an eye was reset, and with
    ``plant_randomization`` ``plant_draw`` where an eye was reset (a dict of per-eye arrays,
    every eye's current draw, :data:`eye_gym.randomization.DRAW_INFO_FIELDS`).

    ``plant_randomization``: each eye draws its own plant, latency and sensor at each of its
    resets from its own generator, as the single env does (:class:`eye_gym.envs.BioEyeEnv`,
    Domain Randomisation); ``plants[i]`` is eye ``i``'s plant, ``plant`` (and
    ``nominal_plant``) the nominal one.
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
        render_mode = kwargs.pop("render_mode", None)
        if render_mode is not None:
            raise ValueError(f"render_mode must be None for the batched env (render a single "
                             f"BioEyeEnv instead), got {render_mode!r}")
        self.num_envs = N = int(num_envs)
        t = BioEyeEnv(**kwargs)  # validates the arguments; its configuration is shared
        self.nominal_plant, self.cost, self.cost_vector = t.nominal_plant, t.cost, t.cost_vector
        self.plant = self.nominal_plant
        self.plant_randomization = t.plant_randomization
        self.n_ms, self.u_max, self.control_dt_ms = t.n_ms, t.u_max, t.control_dt_ms
        self.start_mode = t.start_mode
        self.motor_noise = t.motor_noise
        self.single_observation_space = t.observation_space
        self.single_action_space = t.action_space
        self.observation_structure = t.observation_structure
        self.observation_space = batch_space(t.observation_space, N)
        self.action_space = batch_space(t.action_space, N)
        self.rows = t.rows.with_rows(N)
        self._WS, self._OBS = self.rows.WS, self.rows.OBS
        self._kernel, self._P, self._sense_noise = t._kernel, self.rows.P, t._sense_noise
        self._A = np.zeros((N, 12 if self.motor_noise > 0 else 6))  # actions, noise draws
        self._DONE = np.zeros(N, np.bool_)
        self._needs_reset = np.zeros(N, np.bool_)
        self._no_skip = np.zeros(N, np.bool_)
        self._rngs = [seeding.np_random(None)[0] for _ in range(N)]

    @property
    def goal_azel(self) -> np.ndarray:
        """(N, 2) goals (azimuth, elevation) deg of the current episodes."""
        return self.rows.goal_azel

    @property
    def plants(self) -> list:
        """Eye ``i``'s plant of its current episode (``plant_randomization``: drawn at its
        last reset; else every entry is ``plant``, the nominal one)."""
        return list(self.rows.plants)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        N = self.num_envs
        if seed is not None:
            seeds = vector_seeds(seed, N)
            super().reset(seed=seeds[0])
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        opts = self.rows.check_options(options, extra=("goals",))
        goals = per_eye_goals(self.rows, opts, N)
        for i in range(N):
            self.rows.reset(i, self._rngs[i], opts.get("start"),
                            None if goals is None else goals[i])
        self._needs_reset[:] = False
        return self._OBS.copy(), self._infos(np.zeros((N, 4)), reset=np.ones(N, np.bool_))

    def step(self, actions):
        a = np.asarray(actions)
        if a.shape != (self.num_envs, 6):
            raise ValueError(f"actions must have shape ({self.num_envs}, 6), got {a.shape}")
        if a.dtype.kind not in "iuf" or (a is not actions and holds_bool(actions)):
            raise TypeError(f"actions must be real numbers (float32 in [-1, 1], not bools), "
                            f"got dtype {a.dtype}")
        self._A[:, :6] = a
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        # next-step: eyes that terminated last step are reset now instead of stepped
        resetting = self._no_skip if same_step else self._needs_reset.copy()
        if self.motor_noise > 0 or self._sense_noise:
            # stepped eyes only, motors then sensor, so that eye i replays a single env
            for i in np.flatnonzero(~resetting):
                rng = self._rngs[i]
                if self.motor_noise > 0:
                    self._A[i, 6:] = self.motor_noise * rng.standard_normal(6)
                if self._sense_noise:
                    self._WS[i, EK.R_EPS:EK.R_EPS + 6] = rng.standard_normal(6)
        bad = self._kernel(self._P, self.plant.integ_id, self.plant.substeps, self.n_ms,
                           self.u_max, self.cost_vector, self._A, self._WS, self._OBS,
                           self._DONE, resetting)
        if bad != -1:
            raise EK.step_error(bad, self.rows.plants, a, batched=True)
        rew = self._WS[:, EK.W_REW:EK.W_REW + 4].copy()
        terminated = self._DONE.copy()
        if not same_step:
            terminated[resetting] = False
        if self.max_episode_steps is None:
            truncated = np.zeros(self.num_envs, np.bool_)
            over = terminated
        else:  # TimeLimit: the elapsed steps of the episode are the kernel's sample count
            truncated = self._WS[:, EK.W_N] >= self.max_episode_steps
            if not same_step:
                truncated[resetting] = False
            over = terminated | truncated
        rewards = rew[:, 0] + rew[:, 1] + rew[:, 2] + rew[:, 3]
        ended = None
        if terminated.any():
            err, ok = np.zeros(self.num_envs), np.zeros(self.num_envs, np.bool_)
            err[terminated], ok[terminated] = self.rows.end_episodes(terminated)
            ended = (terminated.copy(), err, ok)
        final = None
        if same_step:
            if over.any():
                final_obs = np.zeros_like(self._OBS)
                final_obs[over] = self._OBS[over]
                final = (final_obs, self._infos(rew.copy(), mask=over, ended=ended))
                ended = None
            resetting = over
        for i in np.flatnonzero(resetting):  # autoreset: no options, as SyncVectorEnv
            self.rows.reset(i, self._rngs[i])
            rew[i] = 0.0
            self._DONE[i] = False
        if not same_step:
            rewards[resetting] = 0.0
            self._needs_reset = over.copy()
        infos = self._infos(rew, ended=ended, reset=resetting)
        if final is not None:
            infos["final_obs"], infos["_final_obs"] = final[0], over.copy()
            infos["final_info"], infos["_final_info"] = final[1], over.copy()
        return self._OBS.copy(), rewards, terminated, truncated, infos

    def _infos(self, rew: np.ndarray, mask: np.ndarray | None = None, ended: tuple | None = None,
               reset: np.ndarray | None = None) -> dict:
        N = self.num_envs
        buf = self._WS[:, EK.W_INFO:].copy()
        ones = np.ones(N, np.bool_) if mask is None else mask.copy()
        sacc = self._WS[:, EK.W_ENDED] > 0.0
        info = {"reward_duration": rew[:, 0], "reward_accuracy": rew[:, 1],
                "reward_energy": rew[:, 2], "reward_fixation": rew[:, 3], **L.info_arrays(buf),
                "saccade_ended": sacc}
        for k in list(info):
            info["_" + k] = ones
        info["saccade_end_ms"] = np.where(sacc, self._WS[:, EK.W_T] * self.control_dt_ms, np.nan)
        info["_saccade_end_ms"] = sacc & ones
        if ended is not None:
            m, err, ok = ended
            info["gaze_error_deg"], info["_gaze_error_deg"] = err, m
            info["is_success"], info["_is_success"] = ok, m.copy()
        if reset is not None and reset.any():
            info["start_fallback"] = np.where(reset, self.rows.start_fallback, "")  # strings
            info["_start_fallback"] = reset.copy()
            if self.plant_randomization is not None:  # every eye's current draw
                info["plant_draw"] = {k: v.copy() for k, v in self.rows.draw_info.items()}
                info["_plant_draw"] = reset.copy()
        return info
