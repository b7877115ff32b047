"""BioEye-v0: saccades of the 6-cable biomimetic eye, rewarded by the paper's negative cost."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from eye_gym import rotations as rot
from eye_gym.cost import CostParams, get_cost
from eye_gym.envs import kernel as EK
from eye_gym.envs.episode import (
    PRIMARY_QUAT,
    START_MODES,
    PretensionCache,
    check_in_range,
    eccentricity_deg,
    resolve_start,
    sample_goal,
)
from eye_gym.params import MOTOR_MAX, PlantParams
from eye_gym.plant import EyePlant, PlantState
from eye_gym.plant.plant import DEFAULT_INTEGRATOR


def build_cost(cost, overrides: dict[str, float | None]) -> CostParams:
    c = get_cost(cost)
    changes = {k: v for k, v in overrides.items() if v is not None}
    return c.replace(**changes) if changes else c


class BioEyeEnv(gym.Env, EzPickle):
    """
    ## Description
    The ORIENT biomimetic eye (Javanmard Alitappeh, John, Dias, van Opstal & Bernardino,
    arXiv 2203.00488): a globe rotating about its centre, pulled by six elastic cables (IR, MR,
    SR, LR, IO, SO) wound by six motors. Each episode is one saccade from a start orientation to a
    goal direction; the reward is the negative of the paper's cost (duration, accuracy, energy;
    :mod:`eye_gym.cost`), so the return of an episode equals ``-J`` exactly. Physics at 1 ms
    (:class:`eye_gym.plant.EyePlant`), control every ``control_dt_ms``.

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
    ``Box(float32, (21,))`` with finite bounds:

    | index | observation | unit / scaling | bounds |
    |---|---|---|---|
    | 0-2 | rotation vector r = tan(rho/2) n | rad/2 | +/-1.5 |
    | 3-5 | angular velocity omega (eye frame) | 0.05 * rad/s | +/-3 |
    | 6-7 | goal (G_y, G_z) of x_G = (0, G_y, G_z) | rad/2 | +/-1 |
    | 8-13 | previous action (the held command) | normalised | +/-1 |
    | 14 | saccade ended (10%-of-peak rule) | 0/1 | [0, 1] |
    | 15 | accuracy-window samples left / W | | [0, 1] |
    | 16 | peak speed so far | 0.05 * rad/s | [0, 3] |
    | 17 | samples elapsed / T_max | | [0, 2] |
    | 18-20 | start rotation vector | rad/2 | +/-1.5 |

    Entries 14-17 make the reward Markov (the duration term depends on elapsed time, the
    accuracy term on the end sample); 18-20 fix the action mapping (pretension of the start).

    ## Rewards
    ``reward = reward_duration + reward_accuracy + reward_energy`` (each in ``info``):

    - ``reward_energy = -lambda_energy |u_k - u_{k-1}|^2`` every step (u_{-1} = u_hold);
    - ``reward_duration = -lambda_duration (J_D(n dt) - J_D((n-1) dt))`` for samples n <= T,
      ``J_D(t) = 1 - 1/(1 + beta t)``;
    - ``reward_accuracy = -lambda_accuracy |x_G - x_n|^2`` for the W samples after T,
      ``x = (r, omega_scale * omega)``.

    The sum over an episode is ``-episode_cost(...).J``. Weights default to the calibrated
    ``CostParams()``; ``cost="paper-linear"`` or ``"paper-nonlinear"`` select Table II's rows.

    ## Starting State
    At rest at the start orientation with the pretension of Eq. (22) solved there:
    ``"zero"`` primary position; ``"random"`` a resting orientation in Listing's plane up to
    ``random_start_max_deg`` from primary; ``"continuous"`` where the last episode ended (at rest,
    pretension re-solved there); ``"chain"`` the paper's NARX sequence: the whole plant state
    (velocity included) and the last command carry over, no pretension is re-solved (action 0
    then holds the last command). ``options={"start": ...}`` overrides ``start_mode`` and also
    takes ``(azimuth_deg, elevation_deg)`` or a quaternion. The goal is drawn from
    ``self.np_random``: amplitude uniform in ``goal_amplitude_deg`` from the start gaze, direction
    uniform; ``options={"goal": (azimuth_deg, elevation_deg)}`` fixes it. A goal or start beyond
    ``oculomotor_range_deg`` from primary is a ``ValueError``.

    ## Episode End
    Terminates W samples after the saccade end T (the 10%-of-peak rule, or T_max = 210 ms when it
    never fires), i.e. after at most T_max + W samples; there is no truncation.

    ## Arguments
    | argument | default | description |
    |---|---|---|
    | ``control_dt_ms`` | 3 | control period (ms), a whole number of 1-ms physics steps |
    | ``integrator`` | "rk4" | plant integrator, "rk4" or "reference" |
    | ``plant_params`` | None | a ``PlantParams`` (None: the authors' simulator) |
    | ``cost`` | "default" | ``CostParams``, preset name or dict |
    | ``lambda_accuracy`` | None | override of the cost weight (None: from ``cost``) |
    | ``lambda_duration`` | None | override of the cost weight |
    | ``lambda_energy`` | None | override of the cost weight |
    | ``beta`` | None | override of J_D's rate (1/ms) |
    | ``omega_scale`` | None | override of the velocity weight in J_A (s) |
    | ``start_mode`` | "zero" | "zero", "random", "continuous" or "chain" |
    | ``random_start_max_deg`` | 20 | eccentricity limit of random starts (deg) |
    | ``goal_amplitude_deg`` | (5, 33) | amplitude range of random goals (deg) |
    | ``oculomotor_range_deg`` | 40 | largest allowed gaze eccentricity (deg) |
    | ``pretension_theta`` | 2 | theta of Eq. (22) (rad) |
    | ``u_max`` | 4 | largest motor angle (rad) |
    | ``render_mode`` | None | "rgb_array" or "human" |

    ## Version History
    - v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(
        self,
        control_dt_ms: int = 3,
        integrator: str = DEFAULT_INTEGRATOR,
        plant_params: PlantParams | None = None,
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
    ) -> None:
        EzPickle.__init__(self, control_dt_ms, integrator, plant_params, cost, lambda_accuracy,
                          lambda_duration, lambda_energy, beta, omega_scale, start_mode,
                          random_start_max_deg, goal_amplitude_deg, oculomotor_range_deg,
                          pretension_theta, u_max, render_mode)
        n_ms = int(round(float(control_dt_ms)))
        if n_ms < 1 or abs(n_ms - float(control_dt_ms)) > 1e-9:
            raise ValueError(
                f"control_dt_ms must be a positive whole number of ms, got {control_dt_ms}")
        if start_mode not in START_MODES:
            raise ValueError(f"start_mode must be one of {START_MODES}, got {start_mode!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        lo, hi = (float(x) for x in goal_amplitude_deg)
        if not 0 < lo <= hi:
            raise ValueError(
                f"goal_amplitude_deg must satisfy 0 < low <= high, got {goal_amplitude_deg}")
        self.plant = EyePlant(plant_params, integrator=integrator)
        self.n_ms = n_ms
        self.control_dt_ms = float(n_ms * self.plant.dt * 1000.0)
        self.cost = build_cost(cost, dict(lambda_accuracy=lambda_accuracy,
                                          lambda_duration=lambda_duration,
                                          lambda_energy=lambda_energy, beta=beta,
                                          omega_scale=omega_scale))
        self.start_mode = start_mode
        self.random_start_max_deg = float(random_start_max_deg)
        self.goal_amplitude_deg = (lo, hi)
        self.oculomotor_range_deg = float(oculomotor_range_deg)
        self.u_max = float(u_max)
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=int(round(1000.0 / self.control_dt_ms)))
        self._pretension = PretensionCache(self.plant, float(pretension_theta), self.u_max)
        self._C = EK.cost_vector(self.cost, self.control_dt_ms)

        self.action_space = spaces.Box(-1.0, 1.0, (6,), np.float32)
        hi_obs = np.array([EK.ROTVEC_BOUND] * 3 + [EK.OMEGA_BOUND] * 3 + [1.0] * 2 + [1.0] * 6
                          + [1.0, 1.0, EK.OMEGA_BOUND, 2.0] + [EK.ROTVEC_BOUND] * 3, np.float32)
        lo_obs = -hi_obs
        lo_obs[14:18] = 0.0
        self.observation_space = spaces.Box(lo_obs, hi_obs, dtype=np.float32)

        # one workspace row and observation row for the shared (batched) kernel
        self._WS = np.zeros((1, EK.W_SIZE))
        self._A = np.zeros((1, 6))
        self._OBS = np.zeros((1, EK.OBS_SIZE), np.float32)
        self._DONE = np.zeros(1, np.bool_)
        self._SKIP = np.zeros(1, np.bool_)
        self._last_quat: np.ndarray | None = None
        self._last_state: np.ndarray | None = None
        self._last_command: np.ndarray | None = None
        self._needs_reset = True
        self.goal_azel = np.zeros(2)
        self.goal_rotvec = np.zeros(3)
        self.start_state = PlantState.at_rest()
        self._renderer = None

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
        """Inverse of :meth:`action_to_command` for commands in [0, u_max] (clipped)."""
        u = np.clip(np.asarray(command, float), 0.0, self.u_max)
        uh = self._WS[0, EK.W_UH:EK.W_UH + 6]
        scale = np.where(u >= uh, self.u_max - uh, uh)
        return np.clip((u - uh) / scale, -1.0, 1.0).astype(np.float32)

    @property
    def state_vector(self) -> np.ndarray:
        return self._WS[0, EK.W_S:EK.W_S + 10].copy()

    # -- Gymnasium API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"goal", "start"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; use 'goal' and 'start'")
        start = options.get("start", self.start_mode)
        chain = isinstance(start, str) and start == "chain" and self._last_state is not None
        primary = isinstance(start, str) and (start == "zero" or (start == "chain" and not chain))
        if chain:  # the full plant state and the last command carry over: no new pretension
            q0 = rot.quat_canonical(self._last_state[:4])
        elif primary:  # the common case, kept cheap (RL resets every ~20-75 steps)
            q0 = PRIMARY_QUAT.copy()
        else:
            q0 = resolve_start(start, self.np_random, self._last_quat, self.random_start_max_deg)
        if not primary and \
                eccentricity_deg(rot.gaze_direction(q0)) > self.oculomotor_range_deg + 1e-9:
            raise ValueError(
                f"start orientation is {eccentricity_deg(rot.gaze_direction(q0)):.1f} deg from "
                f"primary, outside the oculomotor range of {self.oculomotor_range_deg:g} deg")
        if "goal" in options and options["goal"] is not None:
            goal = check_in_range(options["goal"], self.oculomotor_range_deg, "goal")
        else:
            goal = sample_goal(self.np_random, q0, self.goal_amplitude_deg,
                               self.oculomotor_range_deg)
        self.goal_azel = goal
        self.goal_rotvec = rot.listing_rotvec(goal[0], goal[1])
        if chain:
            self.start_state = PlantState(q0, self._last_state[4:7].copy(),
                                          self._last_state[7:10].copy())
            u_hold = self._last_command.copy()
        elif primary:
            self.start_state = PlantState(q0, np.zeros(3), np.zeros(3))
            u_hold = self._pretension.primary
        else:
            self.start_state = PlantState.at_rest(q0)
            u_hold = self._pretension(q0)
        EK.reset_row(self.plant.P, self._WS[0], self.start_state.quat, u_hold,
                     self.goal_rotvec[1:].copy(), q0[1:] / q0[0], self._C, self._OBS[0])
        if chain:
            w = self._WS[0]
            w[EK.W_S + 4:EK.W_S + 10] = self._last_state[4:10]
            EK.write_outputs(w, w[EK.W_INFO + EK.I_U:EK.W_INFO + EK.I_U + 6], self._C,
                             self._OBS[0])
        self._needs_reset = False
        if self.render_mode == "human":
            self.render()
        return self._OBS[0].copy(), self._info(0.0, 0.0, 0.0)

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (the episode has terminated)")
        if np.shape(action) != (6,):
            raise ValueError(f"action must have shape (6,), got {np.shape(action)}")
        self._A[0] = action
        bad = EK.env_step_kernel(self.plant.P, self.plant.integ_id, self.plant.substeps,
                                 self.n_ms, self.u_max, self._C, self._A, self._WS, self._OBS,
                                 self._DONE, self._SKIP)
        if bad >= 0:
            raise ValueError(f"action contains NaN or inf: {np.asarray(action).tolist()}")
        r_d, r_a, r_e = self._WS[0, EK.W_REW:EK.W_REW + 3].tolist()
        reward = r_d + r_a + r_e
        terminated = bool(self._DONE[0])
        if terminated:
            self._needs_reset = True
            self._last_quat = self._WS[0, EK.W_S:EK.W_S + 4].copy()
            self._last_state = self._WS[0, EK.W_S:EK.W_S + 10].copy()
            self._last_command = self._WS[0, EK.W_INFO + EK.I_U:EK.W_INFO + EK.I_U + 6].copy()
        if self.render_mode == "human":
            self.render()
        return self._OBS[0].copy(), reward, terminated, False, \
            self._info(r_d, r_a, r_e, terminated)

    def _info(self, r_d: float, r_a: float, r_e: float, terminated: bool = False) -> dict:
        w = self._WS[0]
        ended = bool(w[EK.W_ENDED])
        buf = w[EK.W_INFO:].copy()  # one copy; the arrays below are views of it
        info = {
            "reward_duration": r_d,
            "reward_accuracy": r_a,
            "reward_energy": r_e,
            "rotvec": buf[0:3],
            "quat": buf[3:7],
            "omega": buf[7:10],
            "motor_angles": buf[10:16],
            "tension": buf[16:22],
            "slack": buf[16:22] <= 0.0,
            "saccade_ended": ended,
            "saccade_end_ms": float(w[EK.W_T] * self.control_dt_ms) if ended else None,
        }
        if terminated:
            err = float(rot.angle_between_deg(rot.gaze_direction(buf[3:7]),
                                              rot.azel_to_gaze(*self.goal_azel)))
            amp = float(rot.angle_between_deg(rot.gaze_direction(self.start_state.quat),
                                              rot.azel_to_gaze(*self.goal_azel)))
            info["gaze_error_deg"] = err
            # success: within 15% of the amplitude (humans undershoot by ~10%) or 1 deg
            info["is_success"] = bool(err <= max(1.0, 0.15 * amp))
        return info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from eye_gym.envs.render import EyeRenderer

        if self._renderer is None:
            self._renderer = EyeRenderer(self.plant, human=self.render_mode == "human")
        buf = self._WS[0, EK.W_INFO:]
        frame = self._renderer.draw(buf[3:7], buf[16:22], self.goal_azel)
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
