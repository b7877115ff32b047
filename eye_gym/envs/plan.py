"""BioEyePlan-v0: one saccade decision per episode, a whole open-loop plan chosen at once and
played on the true plant through BioEye-v0's compiled step, rewarded by the exact -J."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from eye_gym import rotations as rot
from eye_gym.checks import check_seed, holds_bool, real_arg
from eye_gym.cost import REWARD_TERMS
from eye_gym.envs import step_kernel as EK
from eye_gym.envs.bioeye import BioEyeEnv, command_to_action
from eye_gym.envs.episode import check_start_mixture
from eye_gym.envs.layout import Entry, chain_entries

PLAN_START_MODES = ("zero", "random", "continuous", "mixture")
"""Start modes of the plan env: BioEye's "zero", "random", "continuous" and "mixture" (a draw
per episode with the weights ``start_mixture``, by BioEye's own draw in
:class:`eye_gym.envs.episode.EyeRows`). BioEye's "chain" (velocity carried over) is not one: the
plan observation describes a start at rest."""
MIXTURE_MODES = ("zero", "random", "continuous")
"""The modes a plan env's ``start_mixture`` may name."""
RENAMED_ARGUMENTS = {"start_mix": "start_mixture"}
RENAMED_START_MODES = {"mix": "mixture"}
"""Names of the plan env before issue 19 (its own words for BioEye's start mixture) -> BioEye's,
which it uses now; the old ones are refused with a message naming the new ones
(:func:`check_renamed`)."""


def check_renamed(start_mode: Any, kwargs: dict) -> None:
    """Refuse the plan env's old names for the start mixture, naming the new ones.

    Raises:
        TypeError: a ``start_mix`` keyword.
        ValueError: ``start_mode="mix"``.
    """
    how = ('start_mode="mixture" with start_mixture, a dict mode -> weight of BioEye\'s '
           'starts (e.g. {"zero": 1, "random": 1, "continuous": 1}, the old default; None: '
           "BioEye's default mixture)")
    for old, new in RENAMED_ARGUMENTS.items():
        if old in kwargs:
            raise TypeError(f"{old} was renamed {new} (issue 19): use {how}; got "
                            f"{old}={kwargs[old]!r}")
    if isinstance(start_mode, str) and start_mode in RENAMED_START_MODES:
        raise ValueError(f"start_mode {start_mode!r} was renamed "
                         f"{RENAMED_START_MODES[start_mode]!r} (issue 19): use {how}")


PLAN_OBS_ENTRIES: tuple[Entry, ...] = chain_entries([
    ("start_listing", 2, "rad/2", -1.0, 1.0,
     "start orientation (r_y, r_z) of its rotation vector r = tan(rho/2) n"),
    ("goal", 2, "rad/2", -1.0, 1.0, "goal (G_y, G_z) of x_G = (0, G_y, G_z)"),
])
"""The plan observation entries in order (the table of :class:`BioEyePlanEnv`'s docstring)."""
PLAN_OBS: dict[str, slice] = {e.name: e.slice for e in PLAN_OBS_ENTRIES}
"""Plan observation slice by name."""
PLAN_OBS_SIZE: int = PLAN_OBS_ENTRIES[-1].stop
PLAN_OBSERVATION_STRUCTURE: dict[str, int] = {e.name: e.size for e in PLAN_OBS_ENTRIES}


def listing_coordinates(quat: np.ndarray) -> np.ndarray:
    """(r_y, r_z) (..., 2) rad/2 of the rotation vectors r = q_vec / q_w of quaternions
    (..., 4) (w, x, y, z): an orientation's two Listing coordinates (r_x, its torsion, left
    out)."""
    q = np.asarray(quat, float)
    return q[..., 2:4] / q[..., 0:1]


def plan_observation(start_yz: np.ndarray, goal_yz: np.ndarray) -> np.ndarray:
    """Plan observations (N, 4) float32 ``(r_y, r_z, G_y, G_z)`` of start Listing coordinates
    (N, 2) (:func:`listing_coordinates`) and goals (N, 2) (G_y, G_z), rad/2, clipped to +/-1.

    The start's torsion r_x is left out: it is 0 for "zero" and "random" starts and ~1e-4
    after a real saccade, a near-constant entry that observation normalisation would blow up.
    Elementwise, so one row gives the same bits as a batch."""
    s = np.asarray(start_yz, float).reshape(-1, 2)
    g = np.asarray(goal_yz, float).reshape(-1, 2)
    out = np.empty((s.shape[0], PLAN_OBS_SIZE))
    out[:, PLAN_OBS["start_listing"]] = s
    out[:, PLAN_OBS["goal"]] = g
    return np.clip(out, -1.0, 1.0).astype(np.float32)


DURATION_PRIORS = ("range", "main-sequence")
"""How action 0 sets the planned duration T_p (:class:`PlanBasis`)."""

MAIN_SEQUENCE_MS = (2.2, 21.0)
"""(a ms/deg, b ms) of the human main sequence D = a A + b (Carpenter 1988, the value the
paper's introduction and :data:`eye_gym.analysis.tables.PAPER` quote): the centre of T_p under
the ``"main-sequence"`` duration prior. A physiological prior, not an optimal controller's fit."""


def plan_amplitude_deg(obs: np.ndarray) -> np.ndarray:
    """Saccade amplitudes (N,) deg of plan observations (N, 4): the angle between the gaze of
    the start (0, r_y, r_z) and of the goal (0, G_y, G_z) (rotation vectors, rad/2)."""
    o = np.asarray(obs, float).reshape(-1, PLAN_OBS_SIZE)
    zero = np.zeros((o.shape[0], 1))
    qs = rot.rotvec_to_quat(np.concatenate([zero, o[:, PLAN_OBS["start_listing"]]], axis=1))
    qg = rot.rotvec_to_quat(np.concatenate([zero, o[:, PLAN_OBS["goal"]]], axis=1))
    return np.asarray(rot.angle_between_deg(rot.gaze_direction(qs), rot.gaze_direction(qg)),
                      float).reshape(-1)


@dataclass(frozen=True)
class PlanBasis:
    """The plan parametrisation: action in [-1, 1]^(1 + 6 n) -> motor commands (rad).

    Action layout: index 0 the planned duration, then ``n`` blocks of 6 weights (IR, MR, SR,
    LR, IO, SO), block j for Gaussian j (the last one is the step the eye holds after the
    saccade).

    - ``T_p = T_lo + (a_0 + 1) / 2 (T_hi - T_lo)`` ms (duration prior ``"range"``), or
      ``T_p = clip((a A + b) 2^a_0, T_lo, T_hi)`` ms (``"main-sequence"``: A the saccade
      amplitude of the plan observation, (a, b) = :data:`MAIN_SEQUENCE_MS`, so action 0 = 0
      plans the human main-sequence duration and +/-1 twice or half of it); in samples
      ``tau = T_p / dt``;
    - centres ``c_j = -1 + j (tau + 1) / n`` samples (j = 0..n): ``c_0 = -1`` is an anchor at
      the held command u_{-1} (weight 0, so the plan starts smoothly from the pretension),
      ``c_n = tau`` the end of the planned movement; width ``h = width (tau + 1) / n``;
    - ``phi_j(k) = exp(-((k - c_j) / h)^2) / sum_{i=0..n} exp(-((k - c_i) / h)^2)``, the
      paper's normalised Gaussians (Eq. 21) on a grid that scales with T_p;
    - ``w_{j,m} = weight_max_rad a_{1 + 6 (j - 1) + m}`` rad;
    - ``u_{k,m} = clip(u_hold_m + sum_{j=1..n} w_{j,m} phi_j(k), 0, u_max)`` for the control
      samples k = 0 .. K - 1 (K = T_max + W, every sample an episode can play). Past ``c_n``
      the last Gaussian takes over: the plan ends on the step ``u_hold + w_n``.

    Attributes:
        n_basis: Gaussians per motor (n).
        width: width h over the centre spacing.
        duration_ms: (T_lo, T_hi) ms, the range of T_p.
        duration_prior: :data:`DURATION_PRIORS` (``"range"``: T_p linear in a_0 over the
            range; ``"main-sequence"``: relative to the amplitude's main-sequence duration).
        weight_max_rad: weight of action +/-1 (rad).
        dt_ms: control period (ms).
        n_samples: K, commands per plan.
    """

    n_basis: int = 3
    width: float = 0.7
    duration_ms: tuple[float, float] = (15.0, 180.0)
    weight_max_rad: float = 4.0
    dt_ms: float = 3.0
    n_samples: int = 75
    duration_prior: str = "range"

    @property
    def action_dim(self) -> int:
        return 1 + 6 * self.n_basis

    def _centre_ms(self, obs: np.ndarray | None, n: int) -> np.ndarray:
        if obs is None:
            raise ValueError("the 'main-sequence' duration prior needs the plan observations "
                             "(obs=) to read the saccade amplitude")
        A = plan_amplitude_deg(obs)
        if A.shape[0] != n:
            raise ValueError(f"obs must have one row per action ({n}), got {A.shape[0]}")
        a, b = MAIN_SEQUENCE_MS
        return a * A + b

    def planned_duration_ms(self, actions: np.ndarray, obs: np.ndarray | None = None
                            ) -> np.ndarray:
        """T_p (ms) of actions (N, d) (or (d,)); ``obs`` (N, 4): the plan observations, which
        the ``"main-sequence"`` prior needs."""
        a0 = np.clip(np.asarray(actions, float)[..., 0], -1.0, 1.0)
        lo, hi = self.duration_ms
        if self.duration_prior == "range":
            return lo + 0.5 * (a0 + 1.0) * (hi - lo)
        c = self._centre_ms(obs, int(np.size(a0)))
        return np.clip(c.reshape(np.shape(a0)) * np.exp2(a0), lo, hi)

    def basis(self, duration_ms: np.ndarray) -> np.ndarray:
        """phi_j(k) (N, n, K) for j = 1..n of planned durations (N,) ms."""
        tau = np.asarray(duration_ms, float).reshape(-1) / self.dt_ms
        n = self.n_basis
        spacing = (tau + 1.0) / n
        h = self.width * spacing
        k = np.arange(self.n_samples, dtype=float)
        logits = np.empty((tau.shape[0], n + 1, self.n_samples))
        for j in range(n + 1):
            c = -1.0 + j * spacing
            logits[:, j] = -(((k[None, :] - c[:, None]) / h[:, None]) ** 2)
        peak = logits[:, 0].copy()
        for j in range(1, n + 1):  # explicit loops: the same bits for any batch size
            peak = np.maximum(peak, logits[:, j])
        e = np.exp(logits - peak[:, None, :])
        total = e[:, 0].copy()
        for j in range(1, n + 1):
            total = total + e[:, j]
        return e[:, 1:] / total[:, None, :]

    def commands(self, actions: np.ndarray, u_hold: np.ndarray, u_max: float,
                 obs: np.ndarray | None = None) -> np.ndarray:
        """Motor commands (N, K, 6) rad of actions (N, d) from pretensions (N, 6) rad (``obs``:
        the plan observations (N, 4), needed by the ``"main-sequence"`` prior)."""
        a = np.clip(np.asarray(actions, float).reshape(-1, self.action_dim), -1.0, 1.0)
        uh = np.asarray(u_hold, float).reshape(-1, 6)
        phi = self.basis(self.planned_duration_ms(a, obs))
        w = self.weight_max_rad * a[:, 1:].reshape(-1, self.n_basis, 6)
        u = np.repeat(uh[:, None, :], self.n_samples, axis=1)
        for j in range(self.n_basis):
            u = u + phi[:, j, :, None] * w[:, j, None, :]
        return np.clip(u, 0.0, u_max)

    def actions_of_weights(self, duration_ms: float, weights_rad: np.ndarray,
                           obs: np.ndarray | None = None) -> np.ndarray:
        """The action (d,) of a planned duration (ms) and weights (n, 6) rad (clipped; ``obs``
        (4,): the plan observation, for the ``"main-sequence"`` prior)."""
        lo, hi = self.duration_ms
        if self.duration_prior == "range":
            a0 = 2.0 * (float(duration_ms) - lo) / (hi - lo) - 1.0
        else:
            a0 = float(np.log2(float(duration_ms) / self._centre_ms(obs, 1)[0]))
        w = np.asarray(weights_rad, float).reshape(self.n_basis * 6) / self.weight_max_rad
        return np.clip(np.r_[a0, w], -1.0, 1.0).astype(np.float32)


def check_plan_start(start: Any) -> None:
    """Raises ValueError for a start the plan env cannot describe (BioEye's "chain")."""
    if isinstance(start, str) and start == "chain":
        raise ValueError("options['start'] 'chain' is not a plan-env start (the velocity would "
                         f"carry over, which the plan observation does not show); allowed: "
                         f"{MIXTURE_MODES}, (azimuth_deg, elevation_deg) or a quaternion")


class BioEyePlanEnv(gym.Env, EzPickle):
    """
    ## Description
    RL over plan parameters on the ORIENT biomimetic eye (arXiv 2203.00488): one episode is one
    saccade decision. The agent observes the start orientation and the goal, chooses a whole
    open-loop plan (the paper's normalised Gaussian basis of Section V-B, on a time grid scaled
    by a planned duration: :class:`PlanBasis`), the plan is played on the true plant by
    :class:`~eye_gym.envs.BioEyeEnv`'s compiled step with its cost, and the episode ends with
    ``reward = -J`` of that saccade (one step, ``terminated=True``). A policy is then an
    amortised optimiser that plans in one forward pass. The plant, the cost, the starts and the
    goals are BioEye-v0's: every BioEye argument is accepted and passed on, and ``-reward``
    equals the J that :func:`eye_gym.evaluation.run_saccade` gives for the same commands.

    ## Action Space
    ``Box(-1, 1, (1 + 6 n,), float32)`` (n = ``n_basis``, default 3: 19 entries), mapped to
    motor commands by :class:`PlanBasis` (``env.basis.commands``); NaN/inf or a wrong shape
    raise ``ValueError``, out-of-range entries are clipped.

    | index | meaning | mapping | unit |
    |---|---|---|---|
    | 0 | planned duration T_p | ``T_lo + (a + 1) / 2 (T_hi - T_lo)``, default 15-180 (*) | ms |
    | 1-6 | weights of Gaussian 1 (pulse), IR..SO | ``weight_max_rad * a``, default +/-4 | rad |
    | 7-12 | weights of Gaussian 2 (brake) | as above | rad |
    | 13-18 | weights of Gaussian 3 (step, held at the end) | as above | rad |

    (*) With ``plan_duration_prior="main-sequence"``: ``clip((2.2 A + 21) 2^a, T_lo, T_hi)``,
    A the saccade amplitude (deg) read from the observation.

    Command ``u_k = clip(u_hold + sum_j w_j phi_j(k), 0, u_max)`` for the T_max + W control
    samples of the episode (``u_hold`` the start's pretension, Eq. 22); they are played as
    BioEye actions ``env.unwrapped.eye.command_to_action(u_k)``.

    ## Observation Space
    ``Box(-1, 1, (4,), float32)``, laid out by :data:`PLAN_OBS_ENTRIES` (``PLAN_OBS[name]``
    is the slice; ``env.observation_structure`` the sizes):

    | index | name | observation | unit | bounds |
    |---|---|---|---|---|
    | 0-1 | start_listing | start (r_y, r_z), r = tan(rho/2) n its rotation vector | rad/2 | +/-1 |
    | 2-3 | goal | goal (G_y, G_z) of x_G = (0, G_y, G_z) | rad/2 | +/-1 |

    Every start of this env is at rest with the pretension of Eq. (22) solved there, so the
    orientation fixes the plant state and ``u_hold``; the start torsion r_x (0 for "zero" and
    "random" starts, ~1e-4 after a saccade) is left out. The observation returned by ``step``
    is the same layout at the end of the saccade (where a "continuous" start would begin).

    ## Rewards
    ``reward = -J``, J the paper's cost (:mod:`eye_gym.cost`) of the played saccade: the sum of
    BioEye's per-step rewards, i.e. ``-episode_cost(...).J``. ``info`` holds the weighted
    terms ``J_duration``, ``J_accuracy``, ``J_energy`` (lambda included; they sum to ``J``),
    ``reward_duration``, ``reward_accuracy``, ``reward_energy`` (their negatives, as BioEye's
    info names them), ``gaze_error_deg``, ``is_success``, ``saccade_end_ms``,
    ``saccade_ended``, ``planned_duration_ms`` (T_p) and ``n_steps`` (control steps played).

    ## Starting State
    BioEye-v0's, at rest with Eq. (22)'s pretension: ``"zero"`` primary position, ``"random"``
    a resting orientation in Listing's plane up to ``random_start_max_deg``, ``"continuous"``
    where the eye is, i.e. where the last saccade of this env ended (pretension re-solved
    there; the carry-over rule of :class:`eye_gym.envs.episode.EyeRows`; the same fallback of
    invalid carried starts, ``info["start_fallback"]``), or ``"mixture"``: each episode draws
    one of those three with the weights ``start_mixture`` from ``self.np_random``, by BioEye's
    own draw (``info["start_mode"]`` says which). The goal is drawn as in BioEye (amplitude in
    ``goal_amplitude_deg`` from the start, direction uniform); ``options={"goal": (az, el),
    "start": ...}`` as in BioEye, except ``"chain"``. The whole episode draws from
    ``self.np_random`` (shared with the inner BioEye env), so the batched env with the same
    seeds reproduces it.

    ## Episode End
    Every episode terminates after its one step; the env does not truncate (a ``TimeLimit`` of 1
    step, or ``make_vec(..., max_episode_steps=1)``, also reports it truncated).

    ## Arguments
    The plan arguments below; every other keyword is a :class:`~eye_gym.envs.BioEyeEnv`
    argument (``cost``, ``control_dt_ms``, ``random_start_max_deg``, ``goal_amplitude_deg``,
    ``motor_noise``, ...) and is validated there.

    | argument | default | description |
    |---|---|---|
    | ``start_mode`` | "zero" | "zero", "random", "continuous" or "mixture" |
    | ``start_mixture`` | None | "mixture": mode -> weight of "zero", "random", "continuous" |
    |  |  | (None: BioEye's, zero 0.25, random 0.25, continuous 0.5) |
    | ``n_basis`` | 3 | Gaussians per motor, in [1, 10] |
    | ``basis_width`` | 0.7 | Gaussian width over the centre spacing, in (0, 5] |
    | ``plan_duration_ms`` | (15, 180) | range of T_p (ms), 0 < low < high <= T_max |
    | ``weight_max_rad`` | 4 | weight of action +/-1 (rad), in (0, 100] |
    | ``render_mode`` | None | must be None (render a BioEyeEnv instead) |
    | ``plan_duration_prior`` | "range" | action 0's T_p mapping, :data:`DURATION_PRIORS` (*) |

    A pickled or deep-copied plan env is rebuilt from these arguments (``EzPickle``): the
    carried end of a "continuous" start and the generator state do not travel with it.

    ## Version History
    - v0: initial release (``plan_duration_prior`` added later, default unchanged; the start
      mixture's ``"mix"`` / ``start_mix``, the plan env's own words, became BioEye's
      ``"mixture"`` / ``start_mixture`` in issue 19: the old names are refused, naming the new
      ones).
    """

    metadata = {"render_modes": []}

    def __init__(self, start_mode: str = "zero",
                 start_mixture: dict[str, float] | None = None,
                 n_basis: int = 3, basis_width: float = 0.7,
                 plan_duration_ms: tuple[float, float] = (15.0, 180.0),
                 weight_max_rad: float = 4.0, render_mode: str | None = None,
                 plan_duration_prior: str = "range", **kwargs: Any) -> None:
        EzPickle.__init__(self, start_mode, start_mixture, n_basis, basis_width,
                          plan_duration_ms, weight_max_rad, render_mode, plan_duration_prior,
                          **kwargs)
        check_renamed(start_mode, kwargs)
        if not isinstance(plan_duration_prior, str) or plan_duration_prior not in DURATION_PRIORS:
            raise ValueError(f"plan_duration_prior must be one of {DURATION_PRIORS}, got "
                             f"{plan_duration_prior!r}")
        if not isinstance(start_mode, str) or start_mode not in PLAN_START_MODES:
            raise ValueError(f"start_mode must be one of {PLAN_START_MODES}, got {start_mode!r}")
        if render_mode is not None:
            raise ValueError(f"render_mode must be None for the plan env (render a BioEyeEnv "
                             f"instead), got {render_mode!r}")
        self.render_mode = None
        self.start_mode = start_mode
        if isinstance(n_basis, (bool, np.bool_)) or not isinstance(n_basis, (int, np.integer)) \
                or not 1 <= n_basis <= 10:
            raise ValueError(f"n_basis must be an int in [1, 10], got {n_basis!r}")
        width = real_arg("basis_width", basis_width, "in (0, 5]", lambda v: 0 < v <= 5)
        w_max = real_arg("weight_max_rad", weight_max_rad, "in (0, 100] rad",
                         lambda v: 0 < v <= 100)
        if start_mixture is not None:  # BioEye's check, without "chain"
            check_start_mixture(start_mixture, MIXTURE_MODES)
        self.eye = BioEyeEnv(start_mode=start_mode, start_mixture=start_mixture, **kwargs)
        e = self.eye
        self.start_mixture = e.start_mixture
        self.plant, self.cost, self.u_max = e.plant, e.cost, e.u_max
        self.n_ms, self.control_dt_ms = e.n_ms, e.control_dt_ms
        t_max_ms = self.cost.t_max_steps(self.control_dt_ms) * self.control_dt_ms
        try:
            lo, hi = plan_duration_ms
        except (TypeError, ValueError):
            raise TypeError(f"plan_duration_ms must be a pair (low, high) of ms, got "
                            f"{plan_duration_ms!r}") from None
        allowed = f"(low, high) ms with 0 < low < high <= T_max = {t_max_ms:g} ms"
        lo = real_arg("plan_duration_ms low", lo, allowed, lambda v: 0 < v < t_max_ms)
        hi = real_arg("plan_duration_ms high", hi, allowed, lambda v: lo < v <= t_max_ms)
        self.basis = PlanBasis(int(n_basis), width, (lo, hi), w_max, self.control_dt_ms,
                               self.cost.t_max_steps(self.control_dt_ms) + self.cost.window,
                               plan_duration_prior)
        self.action_space = spaces.Box(-1.0, 1.0, (self.basis.action_dim,), np.float32)
        lows = np.concatenate([np.full(en.size, en.low) for en in PLAN_OBS_ENTRIES])
        highs = np.concatenate([np.full(en.size, en.high) for en in PLAN_OBS_ENTRIES])
        self.observation_space = spaces.Box(lows.astype(np.float32), highs.astype(np.float32),
                                            dtype=np.float32)
        self.observation_structure = dict(PLAN_OBSERVATION_STRUCTURE)
        self._obs = np.zeros(PLAN_OBS_SIZE, np.float32)
        self._needs_reset = True
        self._reset_info: dict = {}

    # -- helpers shared with the batched env and the ppo-plan agent ----------------------------
    @property
    def goal_azel(self) -> np.ndarray:
        """Goal (azimuth, elevation) deg of the current episode."""
        return self.eye.goal_azel

    def plan_actions(self, action: np.ndarray) -> np.ndarray:
        """The BioEye actions (K, 6) float32 that play ``action``'s plan from this episode's
        start (K = T_max + W control samples)."""
        uh = self.eye.u_hold
        u = self.basis.commands(action, uh, self.u_max, self._obs)[0]
        return command_to_action(u, uh, self.u_max)

    # -- Gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        check_seed(seed)
        super().reset(seed=seed)
        opts = {} if options is None else dict(options) if isinstance(options, dict) else options
        if isinstance(opts, dict):  # anything else: BioEye's reset raises the TypeError
            check_plan_start(opts.get("start"))
        self.eye.np_random = self.np_random  # one generator for the whole episode
        _, info = self.eye.reset(options=opts)  # no start: start_mode, "mixture" drawn there
        rows = self.eye.rows
        self._obs = plan_observation(listing_coordinates(rows.start_quat[0]),
                                     rows.WS[0, EK.W_GOAL:EK.W_GOAL + 2])[0]
        self._needs_reset = False
        self._reset_info = {"start_fallback": info["start_fallback"],
                            "start_mode": str(rows.episode_start_mode[0])}
        return self._obs.copy(), dict(self._reset_info)

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (the episode has terminated)")
        a = np.asarray(action)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if a.dtype.kind not in "iuf" or (a is not action and holds_bool(action)):
            raise TypeError(f"action must be real numbers in [-1, 1] (not bools), got dtype "
                            f"{a.dtype}: {a.tolist()}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite real numbers in [-1, 1], got {a.tolist()}")
        actions = self.plan_actions(a)
        T_p = float(self.basis.planned_duration_ms(a, self._obs))
        terms = dict.fromkeys(REWARD_TERMS, 0.0)
        total = 0.0
        info: dict = {}
        n = 0
        self._needs_reset = True  # also if the plant's integration diverges on the way
        for n in range(1, actions.shape[0] + 1):
            _, r, terminated, _, info = self.eye.step(actions[n - 1])
            total += r
            for t in REWARD_TERMS:
                terms[t] += info[f"reward_{t}"]
            if terminated:
                break
        else:  # pragma: no cover - K = T_max + W samples always reach the episode end
            raise RuntimeError("the BioEye episode did not terminate within the plan")
        self._needs_reset = True
        self._obs = plan_observation(info["rotvec"][1:3],
                                     self.eye.rows.WS[0, EK.W_GOAL:EK.W_GOAL + 2])[0]
        out = {"J": -total, **{f"J_{t}": -v + 0.0 for t, v in terms.items()},
               **{f"reward_{t}": v for t, v in terms.items()},
               "gaze_error_deg": info["gaze_error_deg"],
               "is_success": info["is_success"], "saccade_end_ms": info["saccade_end_ms"],
               "saccade_ended": info["saccade_ended"],
               "planned_duration_ms": T_p,
               "n_steps": n, **self._reset_info}
        return self._obs.copy(), float(total), True, False, out

    def close(self):
        self.eye.close()
