"""BioEye-v0: saccades of the 6-cable biomimetic eye, rewarded by the paper's negative cost."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from eye_gym import rotations as rot
from eye_gym.checks import check_seed, holds_bool, real_arg
from eye_gym.cost import CostParams, get_cost
from eye_gym.envs import layout as L
from eye_gym.envs import step_kernel as EK
from eye_gym.envs.episode import START_FALLBACKS, START_MODES, EyeRows, PretensionCache
from eye_gym.noise import motor_noise_coefficient
from eye_gym.params import MOTOR_MAX, PlantParams
from eye_gym.plant import EyePlant, NoEquilibriumError, PlantState
from eye_gym.plant.plant import DEFAULT_INTEGRATOR

# info block slices (the layout's; bound once: the single env builds an info dict per step)
_I_ROT, _I_QUAT, _I_OMEGA, _I_U, _I_TEN, _I_TAU = (
    L.INFO[k] for k in ("rotvec", "quat", "omega", "motor_angles", "tension", "elastic_torque"))

DEFAULT_CONTROL_DT_MS = 3
"""The default control period (ms): the paper's 3-ms command period."""
MAX_CONTROL_DT_MS = 1000
"""Largest control period (ms): with the default 1-ms physics step one env step then
integrates 1000 physics steps (about 1 ms of compute); longer periods would make a single step
hang for no use (T_max is 210 ms)."""
MAX_PHYSICS_STEPS_PER_CONTROL = 1000
"""Largest number of physics steps (``PlantParams.dt``) in one control period, for the same
reason with a finer physics step."""
MAX_U_MAX = 100.0
"""Largest ``u_max`` (rad, 16 turns of the spindle; the paper's motors use [0, 3] rad)."""
MAX_OCULOMOTOR_RANGE_DEG = 90.0
"""Largest oculomotor range (deg): keeps the goal entries tan(rho/2) inside +/-1."""


def build_cost(cost, overrides: dict[str, float | None]) -> CostParams:
    """The env's :class:`CostParams`: ``cost`` (instance, preset name or dict of fields) with the
    non-None ``overrides`` applied (validated by :class:`CostParams`, which names the field)."""
    try:
        c = get_cost(cost)
    except (TypeError, ValueError) as e:
        raise type(e)(f"cost: {e}") from None
    changes = {k: v for k, v in overrides.items() if v is not None}
    return c.replace(**changes) if changes else c


def command_to_action(command, u_hold, u_max: float) -> np.ndarray:
    """Normalised actions (float32) of motor commands (rad), the inverse of the env's action
    map for commands in [0, u_max] (clipped); broadcasts, e.g. (N, K, 6) commands against
    (N, 1, 6) pretensions, elementwise, so every shape gives the same bits per entry.

    Where the pretension sits at a bound (``u_hold = u_max`` or 0, e.g. a "chain" start
    that carries a saturated command) that half of the map is a single point: the command
    ``u_hold`` itself, whose action is 0."""
    u = np.clip(np.asarray(command, float), 0.0, u_max)
    uh = np.asarray(u_hold, float)
    scale = np.where(u >= uh, u_max - uh, uh)
    safe = np.where(scale > 0.0, scale, 1.0)  # scale 0 only where u == uh
    return np.clip(np.where(scale > 0.0, (u - uh) / safe, 0.0), -1.0, 1.0).astype(np.float32)


class BioEyeEnv(gym.Env, EzPickle):
    """
    ## Description
    The ORIENT biomimetic eye (Javanmard Alitappeh, John, Dias, van Opstal & Bernardino,
    arXiv 2203.00488): a globe rotating about its centre, pulled by six elastic cables (IR, MR,
    SR, LR, IO, SO) wound by six motors. Each episode is one saccade from a start orientation to a
    goal direction; the reward is the negative of the paper's cost (duration, accuracy, energy;
    :mod:`eye_gym.cost`), so the return of an episode equals ``-J`` exactly. Physics every
    ``PlantParams.dt`` (1 ms by default; :class:`eye_gym.plant.EyePlant`), control every
    ``control_dt_ms`` ms, a whole number of physics steps.

    ## Action Space
    ``Box(-1, 1, (6,), float32)``, one entry per motor (IR, MR, SR, LR, IO, SO), mapped piecewise
    linearly to a motor angle: ``a = 0`` holds the episode's pretension ``u_hold`` (the eye stays
    still at its start), ``a = -1`` is 0 rad, ``a = +1`` is ``u_max`` (4 rad; the paper's data
range [0, 3] rad lies inside, and the headroom keeps Eq. (22)'s pretension feasible across the
oculomotor range, see :data:`eye_gym.params.MOTOR_MAX`). Out-of-range
    actions are clipped; NaN/inf or a wrong shape raise ``ValueError``. Planners use
    ``env.unwrapped.command_to_action`` / ``action_to_command``.

    | index | motor | 0 rad at | u_hold at | u_max at |
    |---|---|---|---|---|
    | 0-5 | IR, MR, SR, LR, IO, SO | -1 | 0 | +1 |

    ## Observation Space
    ``Box(float32, (21,))`` with finite bounds, laid out by :mod:`eye_gym.envs.layout`
    (``OBS[name]`` is the slice; ``env.observation_structure`` the sizes):

    | index | name | observation | unit / scaling | bounds |
    |---|---|---|---|---|
    | 0-2 | rotvec | rotation vector r = tan(rho/2) n | rad/2 | +/-1.5 |
    | 3-5 | omega | angular velocity omega (eye frame) | 0.05 * rad/s | +/-3 |
    | 6-7 | goal | goal (G_y, G_z) of x_G = (0, G_y, G_z) | rad/2 | +/-1 |
    | 8-13 | prev_action | previous action (the held command) | normalised | +/-1 |
    | 14 | saccade_ended | saccade ended (10%-of-peak rule) | 0/1 | [0, 1] |
    | 15 | window_left | accuracy-window samples left / W | | [0, 1] |
    | 16 | peak_speed | peak speed so far | 0.05 * rad/s | [0, 3] |
    | 17 | speed_to_peak | speed / peak speed so far (ends below 0.1) | | [0, 1] |
    | 18 | elapsed | samples elapsed / T_max | | [0, 2] |
    | 19-20 | start_yz | start Listing coordinates (r_y, r_z) | rad/2 | +/-1.5 |

    Entries 14-18 make the reward Markov (the duration term depends on elapsed time, the
    accuracy term on the end sample); 17 shows how near the speed is to the end rule's
    threshold (``end_fraction`` of the peak); 19-20 fix the action mapping (pretension of the
    start). The start is given by its two Listing coordinates, not its rotation vector: the
    start torsion is 0 in every drawn start and ~1e-4 after a saccade, a near-constant entry
    that observation normalisation would blow up (v0's failure in continuous sequences).

    ## Rewards
    ``reward = reward_duration + reward_accuracy + reward_energy + reward_fixation`` (each in
    ``info``):

    - ``reward_energy = -lambda_energy |u_k - u_{k-1}|^2`` every step (u_{-1} = u_hold);
    - ``reward_duration = -lambda_duration (J_D(n dt) - J_D((n-1) dt))`` for samples n <= T,
      ``J_D(t) = 1 - 1/(1 + beta t)``;
    - ``reward_accuracy = -lambda_accuracy |x_G - x_n|^2`` for the W samples after T,
      ``x = (r, omega_scale * omega)``;
    - ``reward_fixation = -lambda_fixation [sum_m (f_m - fixation_tension)^2 +
      fixation_torque_weight |tau|^2]`` for the same W samples, f the cable tensions of
      ``info["tension"]`` (N) and tau the net elastic torque of ``info["elastic_torque"]``
      (N m); 0 unless the cost's ``lambda_fixation`` > 0 (preset ``"gaze-2d-fixation"``,
      :mod:`eye_gym.cost`, docs/fixation.md).

    The sum over an episode is ``-episode_cost(...).J``. Weights default to the calibrated
    ``CostParams()``; ``cost="paper-linear"`` or ``"paper-nonlinear"`` select Table II's rows.

    ## Starting State
    At rest at the start orientation with the pretension of Eq. (22) solved there:
    ``"zero"`` primary position; ``"random"`` a resting orientation in Listing's plane up to
    ``random_start_max_deg`` from primary; ``"continuous"`` where the eye is when ``reset`` is
    called (at rest, pretension re-solved there): where the last episode ended, whether it
    terminated, was truncated (``TimeLimit``, ``max_episode_steps``: the env does not see the
    truncation, so it reads the eye's state at the reset) or was cut short by ``reset()``;
    primary position before the first episode; ``"chain"`` the paper's NARX sequence from the
    same place: the whole plant state (velocity included) and the last command carry over, no
    pretension is re-solved (action 0 then holds the last command); ``"mixture"`` draws one of
    these per episode from
    ``self.np_random`` with the weights of ``start_mixture`` (the training distribution that
    covers the evaluation's starts). ``options={"start": ...}`` overrides ``start_mode`` and also
    takes ``(azimuth_deg, elevation_deg)`` or a quaternion. The goal is drawn from
    ``self.np_random``: amplitude uniform in ``goal_amplitude_deg`` from the start gaze, direction
    uniform; ``options={"goal": (azimuth_deg, elevation_deg)}`` fixes it. A goal or an explicit
    start beyond ``oculomotor_range_deg`` from primary, a start rotated more than 90 deg (torsion
    included) or one without a tensioned equilibrium is a ``ValueError``. A drawn or carried
    start ("random", "continuous", "chain") that is invalid in the same way is replaced by the
    nearest feasible resting orientation on its gaze direction, else primary, and
    ``info["start_fallback"]`` says so ("nearest" or "primary"; "" when the start is as asked;
    see :class:`eye_gym.envs.episode.EyeRows`). The same path serves the batched env.

    ## Episode End
    Terminates W samples after the saccade end T (the 10%-of-peak rule, or T_max = 210 ms when it
    never fires), i.e. after at most T_max + W samples; the env does not truncate (a
    ``TimeLimit`` wrapper, ``gymnasium.make(..., max_episode_steps=n)``, may; the next
    "continuous"/"chain" start then begins where the eye was truncated). A step whose
    integration diverges (a non-finite plant state) raises
    :class:`eye_gym.plant.plant.IntegrationDivergedError` (a ``ValueError`` naming the plant
    parameters) instead of returning NaN; ``reset()`` starts over. ``render()`` before the
    first ``reset()`` raises ``gymnasium.error.ResetNeeded``, as Gymnasium's ``OrderEnforcing``
    wrapper does.

    ## Rendering
    ``render_mode="rgb_array"``: ``render()`` returns a 480 x 480 uint8 RGB frame of the eye in
    3-D through MuJoCo's renderer (:mod:`eye_gym.envs.render_mujoco`; optional ``mujoco``
    package): the globe at the current orientation, the six cables along the plant's paths
    (wrapped over the globe where they wrap) coloured by tension, slack ones thin grey dashed,
    the gaze line and the target. Without ``mujoco`` or an OpenGL context (headless, MuJoCo's
    backend is ``MUJOCO_GL``: eye_gym picks egl, then osmesa, where it is unset, see
    :mod:`eye_gym._mujoco`) it draws the same in 2-D with matplotlib
    (:class:`eye_gym.envs.render.EyeRenderer`), with one warning per env saying why.
    ``render_mode="human"``: MuJoCo's passive viewer (the matplotlib window without
    ``mujoco``), updated at ``reset()`` and every step; without a display it shows nothing and
    warns once (not an error: Gymnasium's ``check_env`` makes every declared render mode).
    ``close()`` frees the GL context or closes the window.

    ## Arguments
    Each is validated here; a bad value is a ``ValueError`` (``TypeError`` for a wrong type,
    e.g. a bool or a string for a number) naming the argument, the value and what is allowed.
    Goals, starts, actions and seeds are numbers too: bools there are a ``TypeError``.

    | argument | default | description |
    |---|---|---|
    | ``control_dt_ms`` | 3 | control period (ms), a whole number of physics steps (``dt`` of |
    |  |  | ``plant_params``, 1 ms by default), <= 1000 ms and <= 1000 steps |
    | ``integrator`` | "rk4" | plant integrator, "rk4" or "reference" |
    | ``plant_params`` | None | a ``PlantParams`` (None: the authors' simulator), or a dict of |
    |  |  | its fields, the others the defaults (``{"cable_path": "wrapped"}``: the wrapped |
    |  |  | cables; what a command line's ``--env-kwargs`` can pass); parameters for |
    |  |  | which the integrator is unstable at their ``dt`` (linearised at rest at primary |
    |  |  | with the pretension, :meth:`EyePlant.check_integration_stable`) are a ``ValueError`` |
    | ``cost`` | "default" | ``CostParams``, preset name or dict |
    | ``lambda_accuracy`` | None | override of the cost weight (None: from ``cost``) |
    | ``lambda_duration`` | None | override of the cost weight |
    | ``lambda_energy`` | None | override of the cost weight |
    | ``beta`` | None | override of J_D's rate (1/ms) |
    | ``omega_scale`` | None | override of the velocity weight in J_A (s) |
    | ``start_mode`` | "zero" | "zero", "random", "continuous", "chain" or "mixture" |
    | ``random_start_max_deg`` | 20 | eccentricity limit of random starts (deg), <= range |
    | ``goal_amplitude_deg`` | (5, 33) | amplitude range of random goals (deg), low < range |
    | ``oculomotor_range_deg`` | 40 | largest allowed gaze eccentricity (deg), in (0, 90] |
    | ``pretension_theta`` | 2 | theta of Eq. (22) (rad), in (0, u_max], feasible at primary |
    | ``u_max`` | 4 | largest motor angle (rad), in (0, 100] |
    | ``render_mode`` | None | "rgb_array" or "human" (see Rendering) |
    | ``motor_noise`` | 0 | signal-dependent motor noise (:mod:`eye_gym.noise`): coefficient >= 0 |
    |  |  | or "human"; drawn from ``self.np_random``; the plant plays the noisy command |
    | ``start_mixture`` | None | mode -> weight of ``start_mode="mixture"`` (None: zero 0.25, |
    |  |  | random 0.25, continuous 0.5; ``eye_gym.envs.episode.DEFAULT_START_MIXTURE``) |

    ## Version History
    - v0: initial release. Before the first release the observation changed: entries 17
      ``speed_to_peak`` (new) and 19-20 ``start_yz`` (the start's Listing coordinates) replaced
      the first layout's 18-20 ``start_rotvec``, and ``start_mode="mixture"`` was added. That
      development layout was registered as ``BioEye-v1`` for a while; no release carried
      another id, so the env kept v0 (issue 18).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(
        self,
        control_dt_ms: int = DEFAULT_CONTROL_DT_MS,
        integrator: str = DEFAULT_INTEGRATOR,
        plant_params: PlantParams | Mapping[str, Any] | None = None,
        cost: CostParams | str | dict = "default",
        lambda_accuracy: float | None = None,
        lambda_duration: float | None = None,
        lambda_energy: float | None = None,
        beta: float | None = None,
        omega_scale: float | None = None,
        start_mode: str = "zero",
        random_start_max_deg: float = 20.0,
        goal_amplitude_deg: tuple[float, float] = (5.0, 33.0),
        oculomotor_range_deg: float = 40.0,
        pretension_theta: float = 2.0,
        u_max: float = MOTOR_MAX,
        render_mode: str | None = None,
        motor_noise: float | str = 0.0,
        start_mixture: dict[str, float] | None = None,
    ) -> None:
        EzPickle.__init__(self, control_dt_ms, integrator, plant_params, cost, lambda_accuracy,
                          lambda_duration, lambda_energy, beta, omega_scale, start_mode,
                          random_start_max_deg, goal_amplitude_deg, oculomotor_range_deg,
                          pretension_theta, u_max, render_mode, motor_noise, start_mixture)
        if not isinstance(start_mode, str) or start_mode not in START_MODES:
            raise ValueError(f"start_mode must be one of {START_MODES}, got {start_mode!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or "
                             f"None, got {render_mode!r}")
        if isinstance(plant_params, Mapping):
            # a dict of fields (the others the defaults), so that a command line's literal
            # --env-kwargs "plant_params:{'cable_path': 'wrapped'}" can name a plant
            try:
                plant_params = PlantParams.from_dict(plant_params)
            except TypeError as e:
                raise TypeError(f"plant_params: {e}") from None
            except ValueError as e:
                raise ValueError(f"plant_params: {e}") from None
        if plant_params is not None and not isinstance(plant_params, PlantParams):
            raise TypeError(f"plant_params must be a PlantParams, a dict of its fields or None, "
                            f"got {type(plant_params).__name__}")
        rng_deg = real_arg("oculomotor_range_deg", oculomotor_range_deg,
                           f"in (0, {MAX_OCULOMOTOR_RANGE_DEG:g}] deg",
                           lambda v: 0 < v <= MAX_OCULOMOTOR_RANGE_DEG)
        try:
            lo, hi = goal_amplitude_deg
        except (TypeError, ValueError):
            raise TypeError(f"goal_amplitude_deg must be a pair (low, high) of degrees, got "
                            f"{goal_amplitude_deg!r}") from None
        allowed = f"(low, high) deg with 0 < low <= high <= 180 and low < oculomotor_range_deg " \
                  f"({rng_deg:g})"
        lo = real_arg("goal_amplitude_deg low", lo, allowed, lambda v: 0 < v < rng_deg)
        hi = real_arg("goal_amplitude_deg high", hi, allowed, lambda v: lo <= v <= 180)
        max_start = real_arg("random_start_max_deg", random_start_max_deg,
                             f"in [0, oculomotor_range_deg = {rng_deg:g}] deg",
                             lambda v: 0 <= v <= rng_deg)
        u_max = real_arg("u_max", u_max, f"in (0, {MAX_U_MAX:g}] rad", lambda v: 0 < v <= MAX_U_MAX)
        theta = real_arg("pretension_theta", pretension_theta, f"in (0, u_max = {u_max:g}] rad",
                         lambda v: 0 < v <= u_max)
        # coefficient s of the signal-dependent motor noise (eye_gym.noise); 0: none
        self.motor_noise = motor_noise_coefficient(motor_noise)
        self.plant = EyePlant(plant_params, integrator=integrator)
        # physics steps per control period: control_dt_ms is in ms whatever PlantParams.dt is
        self.n_ms = self.plant.physics_steps(control_dt_ms, "control_dt_ms",
                                             MAX_PHYSICS_STEPS_PER_CONTROL, MAX_CONTROL_DT_MS)
        self.control_dt_ms = float(control_dt_ms)
        self.cost = build_cost(cost, dict(lambda_accuracy=lambda_accuracy,
                                          lambda_duration=lambda_duration,
                                          lambda_energy=lambda_energy, beta=beta,
                                          omega_scale=omega_scale))
        self.start_mode = start_mode
        self.random_start_max_deg = max_start
        self.goal_amplitude_deg = (lo, hi)
        self.oculomotor_range_deg = rng_deg
        self.u_max = u_max
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=int(round(1000.0 / self.control_dt_ms)))
        try:
            pretension = PretensionCache(self.plant, theta, self.u_max)
        except NoEquilibriumError:
            raise ValueError(
                f"pretension_theta={pretension_theta!r} with u_max={u_max!r} has no tensioned "
                "equilibrium at primary position (Eq. 22: no motor angles in [0, u_max] keep "
                "every cable taut with each antagonist pair summing to >= 2 pretension_theta); "
                "allowed: a pretension_theta below u_max by a margin, e.g. the defaults 2 and 4"
            ) from None
        # stiff plant parameters: an error now, not NaN after a few steps (the runtime check
        # of the step kernel remains the safety net for what this linear estimate misses)
        self.plant.check_integration_stable(pretension.primary)
        # the cost constants as the step kernel reads them (public: the batched env shares it)
        self.cost_vector = EK.cost_vector(self.cost, self.control_dt_ms)

        self.action_space = spaces.Box(-1.0, 1.0, (6,), np.float32)
        self.observation_space = spaces.Box(*L.observation_bounds(), dtype=np.float32)
        self.observation_structure = dict(L.OBSERVATION_STRUCTURE)

        # one workspace row and observation row of the shared (batched) kernel and reset path
        self.rows = EyeRows(self.plant, self.cost_vector, 1, pretension, start_mode, max_start,
                            (lo, hi), rng_deg, start_mixture)
        self.start_mixture = self.rows.start_mixture
        self._WS = self.rows.WS
        self._OBS = self.rows.OBS
        self._A = np.zeros((1, 12 if self.motor_noise > 0 else 6))  # action, noise draws
        self._DONE = np.zeros(1, np.bool_)
        self._SKIP = np.zeros(1, np.bool_)
        self._needs_reset = True
        self.goal_azel = np.zeros(2)
        self.goal_rotvec = np.zeros(3)
        self.start_state = PlantState.at_rest()
        self._renderer = None  # made by the first render() (eye_gym.envs.render_mujoco)
        self._render_note_given = False

    # -- public helpers for planners ---------------------------------------------------------
    @property
    def u_hold(self) -> np.ndarray:
        """Pretension (rad) of the current episode's start: the command of action 0."""
        return self._WS[0, EK.W_UH:EK.W_UH + 6].copy()

    def action_to_command(self, action) -> np.ndarray:
        out = np.empty(6)
        EK.action_to_command(np.asarray(action, float), self._WS[0, EK.W_UH:EK.W_UH + 6],
                             self.u_max, out)
        return out

    def command_to_action(self, command) -> np.ndarray:
        """Inverse of :meth:`action_to_command` for commands in [0, u_max] (clipped):
        :func:`command_to_action` with this episode's pretension."""
        return command_to_action(command, self._WS[0, EK.W_UH:EK.W_UH + 6], self.u_max)

    def carried_start_problem(self, start: str | None = None) -> str | None:
        """Why the next ``start`` ("continuous" or "chain"; None: ``start_mode``) would not
        start where the last episode ended but fall back (``info["start_fallback"]``), or None.
        """
        return self.rows.carried_start_problem(0, self.start_mode if start is None else start)

    @property
    def state_vector(self) -> np.ndarray:
        """The plant state (10,): quaternion, omega (rad/s, eye frame), torque (N m)."""
        return self._WS[0, EK.W_S:EK.W_S + 10].copy()

    def episode_status(self) -> dict[str, Any]:
        """Where the current episode stands, for planners that replan from the current state
        (receding horizon, DAgger teachers): ``state`` (10,) the plant state, ``u_held`` (6,)
        the command of the last step (rad), ``elapsed`` the control samples played, ``peak_speed``
        the peak eye speed so far (rad/s) and ``ended`` whether the saccade end is declared."""
        w = self._WS[0]
        return {"state": w[EK.W_S:EK.W_S + 10].copy(),
                "u_held": w[EK.W_INFO + EK.I_U:EK.W_INFO + EK.I_U + 6].copy(),
                "elapsed": int(w[EK.W_N]), "peak_speed": float(w[EK.W_PEAK]),
                "ended": bool(w[EK.W_ENDED])}

    # -- Gymnasium API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        check_seed(seed)
        super().reset(seed=seed)
        opts = self.rows.check_options(options)
        self.rows.reset(0, self.np_random, opts.get("start"), opts.get("goal"))
        goal = self.rows.goal_azel[0]
        self.goal_azel = goal.copy()
        self.goal_rotvec = rot.listing_rotvec(goal[0], goal[1])
        self.start_state = PlantState.from_vector(self._WS[0, EK.W_S:EK.W_S + 10])
        self._needs_reset = False
        if self.render_mode == "human":
            self.render()
        info = self._info(0.0, 0.0, 0.0, 0.0)
        info["start_fallback"] = START_FALLBACKS[self.rows.fallback_code[0]]
        return self._OBS[0].copy(), info

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (the episode has terminated)")
        a = np.asarray(action)
        if a.shape != (6,):
            raise ValueError(f"action must have shape (6,), got {a.shape}")
        if a.dtype.kind not in "iuf" or (a is not action and holds_bool(action)):
            raise TypeError(f"action must be real numbers (float32 in [-1, 1], not bools), got "
                            f"dtype {a.dtype}: {a.tolist()}")
        self._A[0, :6] = a
        if self.motor_noise > 0:
            self._A[0, 6:] = self.motor_noise * self.np_random.standard_normal(6)
        bad = EK.env_step_kernel(self.plant.P, self.plant.integ_id, self.plant.substeps,
                                 self.n_ms, self.u_max, self.cost_vector, self._A, self._WS,
                                 self._OBS, self._DONE, self._SKIP)
        if bad != -1:
            if bad < -1:  # diverged: the state is NaN, no episode to go on with
                self._needs_reset = True
            raise EK.step_error(bad, self.plant, a, batched=False)
        r_d, r_a, r_e, r_f = self._WS[0, EK.W_REW:EK.W_REW + 4].tolist()
        reward = r_d + r_a + r_e + r_f
        terminated = bool(self._DONE[0])
        info = self._info(r_d, r_a, r_e, r_f)
        if terminated:
            self._needs_reset = True
            err, ok = self.rows.end_episodes(0)
            info["gaze_error_deg"], info["is_success"] = float(err[0]), bool(ok[0])
        if self.render_mode == "human":
            self.render()
        return self._OBS[0].copy(), reward, terminated, False, info

    # -- pickling (also copy.deepcopy): the episode in progress carries over ------------------
    def __getstate__(self) -> dict:
        state = EzPickle.__getstate__(self)
        state["_episode"] = {
            "WS": self._WS.copy(), "OBS": self._OBS.copy(), "needs_reset": self._needs_reset,
            "has_eye": self.rows.has_eye.copy(),  # the carried state is the WS row itself
            "rows": (self.rows.goal_azel.copy(), self.rows.start_quat.copy(),
                     self.rows.fallback_code.copy()),
            "goal_azel": self.goal_azel.copy(), "goal_rotvec": self.goal_rotvec.copy(),
            "start_state": self.start_state,
            "np_random": None if self._np_random is None else self._np_random.bit_generator.state,
            "np_random_seed": self._np_random_seed,
        }
        return state

    def __setstate__(self, state: dict) -> None:
        ep = state.pop("_episode", None)
        EzPickle.__setstate__(self, state)
        if ep is None:
            return
        self._WS[:] = ep["WS"]
        self._OBS[:] = ep["OBS"]
        self._needs_reset = ep["needs_reset"]
        r = self.rows
        r.has_eye[:] = ep["has_eye"]
        r.goal_azel[:], r.start_quat[:], r.fallback_code[:] = ep["rows"]
        self.goal_azel, self.goal_rotvec = ep["goal_azel"], ep["goal_rotvec"]
        self.start_state = ep["start_state"]
        if ep["np_random"] is not None:
            rng = np.random.Generator(np.random.PCG64())
            rng.bit_generator.state = ep["np_random"]
            self._np_random, self._np_random_seed = rng, ep["np_random_seed"]

    def _info(self, r_d: float, r_a: float, r_e: float, r_f: float) -> dict:
        w = self._WS[0]
        ended = bool(w[EK.W_ENDED])
        buf = w[EK.W_INFO:].copy()  # one copy; the arrays below are views of it
        ten = buf[_I_TEN]
        info = {"reward_duration": r_d, "reward_accuracy": r_a, "reward_energy": r_e,
                "reward_fixation": r_f,
                "rotvec": buf[_I_ROT], "quat": buf[_I_QUAT], "omega": buf[_I_OMEGA],
                "motor_angles": buf[_I_U], "tension": ten, "slack": ten <= 0.0,
                "elastic_torque": buf[_I_TAU], "saccade_ended": ended,
                "saccade_end_ms": float(w[EK.W_T] * self.control_dt_ms) if ended else None}
        return info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if not self.rows.has_eye[0]:  # Gymnasium's OrderEnforcing raises the same
            raise gym.error.ResetNeeded("Cannot call render() before reset(): there is no eye "
                                        "state to draw yet")
        if self._renderer is None:
            from eye_gym.envs.render_mujoco import make_renderer

            self._renderer, note = make_renderer(self.plant, self.render_mode)
            if note is not None and not self._render_note_given:
                gym.logger.warn(note)  # one line, once per env
                self._render_note_given = True
        buf = self._WS[0, EK.W_INFO:]
        frame = self._renderer.draw(buf[L.INFO["quat"]], buf[L.INFO["tension"]], self.goal_azel)
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        """Closes the renderer: frees MuJoCo's GL context, or closes its viewer or the
        matplotlib window (a later ``render()`` makes a new one)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
