"""Public plant API: :class:`EyePlant`, :class:`PlantState`, :class:`Trajectory`.

Inputs are validated by :mod:`eye_gym.plant.inputs` (:func:`check_quat`, :func:`check_commands`,
:func:`check_state`, :func:`check_vector` and the limits they enforce)."""

from __future__ import annotations

import operator
from dataclasses import dataclass

import numpy as np

from eye_gym import rotations as rot
from eye_gym.checks import real_arg
from eye_gym.params import DEFAULT_PARAMS, PlantParams
from eye_gym.plant import kernels as K
from eye_gym.plant.inputs import (
    OMEGA_LIMIT_RAD_S,
    TORQUE_LIMIT_NM,
    as_float_array,
    check_commands,
    check_quat,
    check_state,
    check_vector,
)
from eye_gym.plant.pretension import pretension as _pretension

DEFAULT_INTEGRATOR = "rk4"
"""Default integrator: RK4, one substep per 1-ms command (README: accuracy and speed)."""


@dataclass(frozen=True)
class PlantState:
    """Plant state: orientation ``quat`` (w, x, y, z; eye->head), ``omega`` (rad/s, eye frame)
    and ``tau`` (N m), the torque the reference integrator carries to its next step."""

    quat: np.ndarray
    omega: np.ndarray
    tau: np.ndarray

    @classmethod
    def at_rest(cls, quat=(1.0, 0.0, 0.0, 0.0)) -> PlantState:
        """At rest at ``quat`` (any finite non-zero 4-vector, normalised, w >= 0).

        Raises:
            TypeError, ValueError: as :func:`check_quat`.
        """
        return cls(rot.quat_canonical(check_quat(quat)), np.zeros(3), np.zeros(3))

    @classmethod
    def from_vector(cls, s: np.ndarray) -> PlantState:
        s = np.asarray(s, float)
        return cls(s[0:4].copy(), s[4:7].copy(), s[7:10].copy())

    def to_vector(self) -> np.ndarray:
        return K.initial_state(self.quat, self.omega, self.tau)

    @property
    def rotvec(self) -> np.ndarray:
        return rot.quat_to_rotvec(self.quat)


@dataclass(frozen=True)
class Trajectory:
    """Result of :meth:`EyePlant.rollout`; row t is the state after command row t.

    | attribute | shape | unit |
    |---|---|---|
    | ``quat`` | (T, 4) | unit quaternion w, x, y, z (w >= 0) |
    | ``omega`` | (T, 3) | rad/s, eye frame |
    | ``tension`` | (T, 6) | N, cables IR..SO, with command row t |
    | ``commands`` | (T, 6) | rad, the motor angles applied |
    | ``dt`` | scalar | s per row |
    """

    quat: np.ndarray
    omega: np.ndarray
    tension: np.ndarray
    commands: np.ndarray
    dt: float
    final_state: PlantState

    @property
    def rotvec(self) -> np.ndarray:
        """Rotation vectors tan(rho/2) n (rad/2), the paper's orientation state."""
        return self.quat[:, 1:] / self.quat[:, :1]

    @property
    def slack(self) -> np.ndarray:
        """(T, 6) bool: cable carries no tension."""
        return self.tension <= 0.0

    @property
    def gaze(self) -> np.ndarray:
        return rot.gaze_direction(self.quat)

    @property
    def time(self) -> np.ndarray:
        """Time (s) at the end of each row."""
        return self.dt * np.arange(1, len(self.quat) + 1)

    @property
    def speed(self) -> np.ndarray:
        """Eye angular speed |omega| (rad/s)."""
        return np.linalg.norm(self.omega, axis=1)

    def __len__(self) -> int:
        return len(self.quat)


class IntegrationDivergedError(ValueError):
    """The explicit integration of the plant diverges: a non-finite state (a rollout, a step,
    an env step), or, caught before any step, an integrator that is linearly unstable at the
    physics step ``dt`` for these plant parameters (:meth:`EyePlant.check_integration_stable`).
    A ``ValueError``: the parameters (or the state) are too stiff or fast for ``dt``."""


def divergence_hint(params: PlantParams) -> str:
    """The cause and the remedy of a diverged integration, naming the plant parameters that
    set the stiffest modes (for error messages)."""
    return (f"the state or the plant parameters (PlantParams(inertia={params.inertia.tolist()} "
            f"kg m^2, damping={params.damping.tolist()} N m s/rad, cable_k={params.cable_k:g} N, "
            f"dt={params.dt:g} s)) are too fast or stiff for the physics step dt: use a smaller "
            f"PlantParams.dt or softer parameters")


def state_diverged(*arrays: np.ndarray) -> bool:
    """The divergence rule of the plant (one rule for rollouts, steps and the envs' compiled
    step, which applies it to the state it returns): a non-finite state or output."""
    return not all(bool(np.all(np.isfinite(a))) for a in arrays)


def _check_finite_result(arrays, what: str, params: PlantParams) -> None:
    """Safety net: a diverged integration is an error, never NaN handed to the caller."""
    if state_diverged(*arrays):
        raise IntegrationDivergedError(
            f"{what}: the integration diverged (non-finite state); {divergence_hint(params)}")


@dataclass(frozen=True)
class LinearStability:
    """The explicit integrator's linear stability at rest (:meth:`EyePlant.linear_stability`).

    Attributes:
        eigenvalues: (6,) eigenvalues (1/s) of the plant linearised at rest (orientation and
            angular velocity, 3 + 3).
        growth: spectral radius of the integrator's linearised physics step (one ``dt``):
            > 1 amplifies some mode.
        exact_growth: ``exp(dt max Re eigenvalue)``, the exact flow's growth per ``dt``.
        unstable: ``growth`` exceeds ``max(1, exact_growth)`` by more than
            :data:`STABILITY_MARGIN`: the integration, not the plant, amplifies a mode.
    """

    eigenvalues: np.ndarray
    growth: float
    exact_growth: float
    unstable: bool


STABILITY_MARGIN = 1e-3
"""Relative growth per physics step beyond the exact flow (and beyond 1) that counts as an
unstable integration: at least e (x2.7) per 1000 steps. A resolved mode (|dt lambda| << 1) is
off by O((dt lambda)^2) for the reference (first-order) integrator and O((dt lambda)^5) for
RK4, and a decaying one never grows, so only an unresolved stiff mode exceeds it."""


def _step_matrix(J: np.ndarray, h: float, n_sub: int, integ_id: int) -> np.ndarray:
    """The linear map of one physics step (``n_sub`` substeps of ``h``) of ``x' = J x`` with
    x = (orientation, omega): RK4's polynomial, or the reference semi-implicit Euler with its
    torque lag (omega += h alpha(x_n), then the orientation with the new omega)."""
    n = J.shape[0]
    eye = np.eye(n)
    if integ_id == K.INTEGRATORS["reference"]:
        m = n // 2
        A = -J[m:, :m]  # theta'' = -A theta - B omega
        B = -J[m:, m:]
        I3 = np.eye(m)
        return np.block([[I3 - h * h * A, h * (I3 - h * B)], [-h * A, I3 - h * B]])
    Z = h * J
    R = eye + Z @ (eye + Z @ (eye / 2 + Z @ (eye / 6 + Z / 24)))
    return np.linalg.matrix_power(R, n_sub)


class EyePlant:
    """The nonlinear cable-driven eye (paper Eqs. (1)-(5)) with the reference simulator's
    parameters.

    Args:
        params: plant parameters; ``None`` for the reference simulator's (:data:`DEFAULT_PARAMS`).
        integrator: ``"rk4"`` (default; classical RK4 over each 1-ms command, ``substeps`` stages
            of 4 torque evaluations) or ``"reference"`` (the authors' semi-implicit Euler at 1 ms,
            in their order of operations: a command acts from the next step on).
        substeps: RK4 substeps per physics step (ignored by ``"reference"``).

    Example::

        plant = EyePlant()
        u0 = plant.pretension()                      # (6,) rad, holds the eye at primary
        traj = plant.rollout(np.tile(u0, (300, 1)))  # 300 ms
        traj.rotvec[-1]                              # ~0
    """

    def __init__(self, params: PlantParams | None = None, integrator: str = DEFAULT_INTEGRATOR,
                 substeps: int = 1) -> None:
        self.params = DEFAULT_PARAMS if params is None else params
        if not isinstance(self.params, PlantParams):
            raise TypeError(f"params must be a PlantParams, got {type(self.params).__name__}")
        if integrator not in K.INTEGRATORS:
            raise ValueError(
                f"integrator must be one of {sorted(K.INTEGRATORS)}, got {integrator!r}")
        try:
            n_sub = operator.index(substeps)
        except TypeError:
            raise TypeError(f"substeps must be an integer in [1, 1000], got {substeps!r}") from None
        if not 1 <= n_sub <= 1000:  # 1000 RK4 stages per ms is already a 1-us step
            raise ValueError(f"substeps must be an integer in [1, 1000], got {substeps!r}")
        self.integrator = integrator
        self.substeps = n_sub
        self.integ_id = K.INTEGRATORS[integrator]
        self.P = K.pack_params(self.params)

    @property
    def dt(self) -> float:
        return self.params.dt

    def physics_steps(self, period_ms, name: str = "period_ms", max_steps: int = 1000,
                      max_ms: float | None = None) -> int:
        """The whole number of physics steps (``params.dt``) in ``period_ms`` ms.

        Raises:
            TypeError: ``period_ms`` is not a real number.
            ValueError: not a positive whole multiple of ``dt`` (relative 1e-9), more than
                ``max_steps`` steps or more than ``max_ms``; the message names ``name``.
        """
        dt_ms = self.dt * 1000.0
        top = max_steps * dt_ms if max_ms is None else min(max_ms, max_steps * dt_ms)
        allowed = (f"a whole number of physics steps (PlantParams.dt = {dt_ms:g} ms) in "
                   f"[{dt_ms:g}, {top:g}] ms")

        def ok(v: float) -> bool:
            n = round(v / dt_ms)
            return 1 <= n <= max_steps and v <= top * (1 + 1e-12) \
                and abs(v - n * dt_ms) <= 1e-9 * v

        v = real_arg(name, period_ms, allowed, ok)
        return int(round(v / dt_ms))

    def linear_stability(self, command, quat=(1.0, 0.0, 0.0, 0.0),
                         dt: float | None = None) -> LinearStability:
        """Linear stability of this plant's integrator at rest at ``quat`` holding ``command``
        (rad), e.g. the pretension: the plant is linearised there (central differences of the
        torque, 1e-6 rad and rad/s, dead zone off), and the integrator's step map at ``dt``
        (default ``params.dt``; RK4 with its substeps, or the reference semi-implicit Euler)
        is compared with the exact flow.

        Raises:
            TypeError, ValueError: as :func:`check_quat` and :func:`check_commands`.
        """
        q0 = check_quat(quat)
        u = check_commands(command, 1, "command")
        P = K.pack_params(self.params.replace(deadzone=False))
        eps = 1e-6
        dtau = np.zeros((3, 6))
        for j in range(3):
            e = np.zeros(3)
            e[j] = 1.0
            for sgn in (1.0, -1.0):
                # rotation: q0 (x) exp(eps e / 2), the eye-frame angle eps about axis j
                q = rot.quat_mul(q0, rot.axis_angle_to_quat(e, sgn * eps))
                dtau[:, j] += sgn * np.array(K.total_torque(P, *q, 0.0, 0.0, 0.0, u))
                w = sgn * eps * e
                dtau[:, 3 + j] += sgn * np.array(K.total_torque(P, *q0, *w, u))
        dtau /= 2.0 * eps
        J = np.zeros((6, 6))
        J[:3, 3:] = np.eye(3)  # orientation' = omega at rest
        J[3:] = dtau / self.params.inertia[:, None]  # Euler's equation (no gyroscopic term)
        lam = np.linalg.eigvals(J)
        h = self.dt if dt is None else float(dt)
        n_sub = 1 if self.integ_id == K.INTEGRATORS["reference"] else self.substeps
        M = _step_matrix(J, h / n_sub, n_sub, self.integ_id)
        with np.errstate(over="ignore", invalid="ignore"):
            growth = float(np.abs(np.linalg.eigvals(M)).max()) if np.all(np.isfinite(M)) \
                else np.inf
        exact = float(np.exp(h * lam.real.max()))
        return LinearStability(lam, growth, exact,
                               bool(growth > max(1.0, exact) * (1.0 + STABILITY_MARGIN)))

    def check_integration_stable(self, command, quat=(1.0, 0.0, 0.0, 0.0),
                                 what: str = "plant_params") -> None:
        """Raise :class:`IntegrationDivergedError` if the integrator is linearly unstable at
        rest at ``quat`` holding ``command`` (:meth:`linear_stability`): every step would
        amplify the stiffest mode until the state overflows to NaN. The message names the
        parameters, the stiffest mode and the largest stable ``dt`` (bisected).
        """
        st = self.linear_stability(command, quat)
        if not st.unstable:
            return
        lo, hi = self.dt * 1e-15, self.dt  # stable at lo: a few |dt lambda| << 1
        for _ in range(60):
            mid = float(np.sqrt(lo * hi))
            if self.linear_stability(command, quat, dt=mid).unstable:
                hi = mid
            else:
                lo = mid
        stiff = st.eigenvalues[np.argmax(np.abs(st.eigenvalues))]
        p = self.params
        raise IntegrationDivergedError(
            f"{what}: PlantParams(inertia={p.inertia.tolist()} kg m^2, damping="
            f"{p.damping.tolist()} N m s/rad, cable_k={p.cable_k:g} N, dt={p.dt:g} s) are too "
            f"stiff for the {self.integrator} integration at dt: its stiffest mode at rest "
            f"(eigenvalue {stiff:.3g} 1/s, |dt lambda| = {abs(stiff) * p.dt:.3g}) grows by a "
            f"factor {st.growth:.3g} per physics step, so the state would overflow to NaN; use "
            f"a smaller PlantParams.dt (the linearised step is stable below ~{lo:.2g} s) or "
            f"softer parameters")

    # -- simulation ---------------------------------------------------------------------------
    def _state_vector(self, state) -> np.ndarray:
        """A validated state vector (10,) copy from None, a PlantState, a quaternion or a vector."""
        if state is None:
            return K.initial_state()
        if isinstance(state, PlantState):
            s = np.empty(K.STATE_SIZE)
            s[0:4] = check_quat(state.quat, "state.quat")
            s[4:7] = check_vector(state.omega, "state.omega", OMEGA_LIMIT_RAD_S, "rad/s")
            s[7:10] = check_vector(state.tau, "state.tau", TORQUE_LIMIT_NM, "N m")
            return s
        s = as_float_array(state, "state")
        if s.shape == (4,):
            return K.initial_state(check_quat(s, "state"))
        if s.shape != (K.STATE_SIZE,):
            raise ValueError(
                "state must be a PlantState, a quaternion (4,) or a state vector (10,), got shape "
                f"{s.shape}")
        return check_state(s)

    def rollout(self, commands, state: PlantState | np.ndarray | None = None) -> Trajectory:
        """Simulate motor commands, one row per physics step.

        Args:
            commands: (T, 6) motor angles (rad; IR, MR, SR, LR, IO, SO), each within
                +/-:data:`~eye_gym.plant.inputs.COMMAND_LIMIT_RAD`.
            state: start; a :class:`PlantState`, a quaternion (4,) at rest, a state vector (10,)
                or ``None`` (at rest at primary position).

        Returns:
            The :class:`Trajectory`; the caller's ``state`` is not modified.

        Raises:
            TypeError: for complex, string or object input.
            ValueError: for a wrong shape, NaN/inf or out-of-range values (see
                :func:`check_state`), or if the integration diverges.
        """
        U = check_commands(commands)
        s = self._state_vector(state)
        T = U.shape[0]
        q = np.empty((T, 4))
        w = np.empty((T, 3))
        f = np.empty((T, 6))
        K.rollout_kernel(self.P, self.integ_id, self.substeps, s, U, q, w, f)
        _check_finite_result((s, q, w, f), "rollout", self.params)
        return Trajectory(q, w, f, U, self.dt, PlantState.from_vector(s))

    def step(self, state: np.ndarray, command, n_steps: int = 1) -> np.ndarray:
        """Advance a state vector in place by ``n_steps`` physics steps with ``command`` held.

        Args:
            state: writable float64 state vector (10,) (quat, omega rad/s, tau N m); updated in
                place (its quaternion is normalised). Validated as in :func:`check_state`.
            command: (6,) motor angles (rad) within +/-:data:`COMMAND_LIMIT_RAD`.
            n_steps: number of physics steps, an integer >= 0.

        Returns:
            ``state``, advanced.

        Raises:
            TypeError: if ``state`` is not a float64 numpy array or ``n_steps`` not an integer.
            ValueError: for a wrong shape, NaN/inf, a zero quaternion, out-of-range values or a
                read-only ``state``; ``state`` is then left unchanged.
        """
        if not isinstance(state, np.ndarray) or state.dtype != np.float64:
            got = state.dtype if isinstance(state, np.ndarray) else type(state).__name__
            raise TypeError(
                f"state must be a float64 numpy array of shape ({K.STATE_SIZE},) (it is updated "
                f"in place), got {got}")
        if not state.flags.writeable:
            raise ValueError("state must be writable: step() updates it in place")
        s = check_state(state)
        u = check_commands(command, ndim=1, name="command")
        if isinstance(n_steps, bool):
            raise TypeError(f"n_steps must be an integer >= 0, got {n_steps!r}")
        try:
            n = operator.index(n_steps)
        except TypeError:
            raise TypeError(f"n_steps must be an integer >= 0, got {n_steps!r}") from None
        if n < 0:
            raise ValueError(f"n_steps must be an integer >= 0, got {n}")
        # integrate a private contiguous copy: the kernel never sees the caller's memory layout
        S = s.reshape(1, K.STATE_SIZE)
        K.batch_hold_kernel(self.P, self.integ_id, self.substeps, S, u.reshape(1, 6), n)
        _check_finite_result((S,), "step", self.params)
        state[...] = S[0]
        return state

    # -- static quantities --------------------------------------------------------------------
    def tension(self, quat, command) -> np.ndarray:
        """Cable tensions (N) at orientation ``quat`` (w, x, y, z) with motor angles ``command``
        (6,) rad.

        Raises:
            TypeError, ValueError: as :func:`check_quat` and :func:`check_commands`.
        """
        out = np.empty(6)
        K.tensions(self.P, K.initial_state(check_quat(quat)),
                   check_commands(command, 1, "command"), out)
        return out

    def elastic_torque(self, quat, command) -> np.ndarray:
        """Elastic torque of the cables (N m, eye frame) at ``quat`` with ``command`` (rad).

        Raises:
            TypeError, ValueError: as :func:`check_quat` and :func:`check_commands`.
        """
        q = check_quat(quat)
        return np.array(K.elastic_torque(self.P, q[0], q[1], q[2], q[3],
                                         check_commands(command, 1, "command")))

    def elastic_torques(self, quat, commands) -> np.ndarray:
        """Elastic torques (N m, eye frame) of n samples, (n, 3): row t at ``quat[t]`` (n, 4),
        unit quaternions as a :class:`Trajectory` or the env's ``info["quat"]`` hold them (not
        renormalised), with ``commands[t]`` (n, 6) rad. The hold part of the fixation cost J_F
        (:func:`eye_gym.cost.episode_cost`'s ``torque``).

        Raises:
            ValueError: shapes other than (n, 4) and (n, 6), or values that are not finite.
        """
        Q = np.ascontiguousarray(quat, dtype=float)
        U = np.ascontiguousarray(commands, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != 4 or U.shape != (len(Q), 6):
            raise ValueError(f"elastic_torques: quat must be (n, 4) and commands (n, 6), got "
                             f"{Q.shape} and {U.shape}")
        if not (np.all(np.isfinite(Q)) and np.all(np.isfinite(U))):
            raise ValueError("elastic_torques: quat and commands must be finite")
        out = np.empty((len(Q), 3))
        K.elastic_torques(self.P, Q, U, out)
        return out

    def total_torque(self, quat, omega, command) -> np.ndarray:
        """Elastic - viscous torque after the dead zone (N m, eye frame) at ``quat`` and angular
        velocity ``omega`` (rad/s) with ``command`` (rad).

        Raises:
            TypeError, ValueError: as :func:`check_quat`, :func:`check_vector` and
                :func:`check_commands`.
        """
        q = check_quat(quat)
        w = check_vector(omega, "omega", OMEGA_LIMIT_RAD_S, "rad/s")
        return np.array(K.total_torque(self.P, q[0], q[1], q[2], q[3], w[0], w[1], w[2],
                                       check_commands(command, 1, "command")))

    def cable_paths(self, quat) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The cable paths at orientation ``quat`` (w, x, y, z) in one call
        (:func:`eye_gym.plant.kernels.path_geometry`): lengths (6,) m (:meth:`cable_lengths`),
        moment arms (3, 6) m (:meth:`moment_arms`), directions (6, 3) (:meth:`cable_directions`)
        and arc angles (6,) rad (> 0: a wrapped cable lies on the globe over that angle).

        Raises:
            TypeError, ValueError: as :func:`check_quat`.
        """
        q = check_quat(quat)
        L, A, D, W = np.empty(6), np.empty((3, 6)), np.empty((6, 3)), np.empty(6)
        K.path_geometry(self.P, q, L, A, D, W)
        return L, A, D, W

    def cable_lengths(self, quat) -> np.ndarray:
        """(6,) path lengths (m) from each insertion point E to its routing point H at
        orientation ``quat`` (w, x, y, z), for the plant's ``cable_path``: ``|R^T H - E|``
        straight; tangent + great-circle arc + tangent where a wrapped cable meets the globe
        (:attr:`eye_gym.params.PlantParams.cable_path`). The spindle side (d and the motor's
        winding r u) is not included: the cable's length is this + d + r u, its rest length
        :attr:`~eye_gym.params.PlantParams.rest_length`.

        Raises:
            TypeError, ValueError: as :func:`check_quat`.
        """
        return self.cable_paths(quat)[0]

    def cable_directions(self, quat) -> np.ndarray:
        """(6, 3) unit vectors, eye frame, in which each cable leaves its insertion point:
        towards its head point (straight), or towards its tangent point on the globe (a wrapped
        cable that meets it), so that ``moment_arms(quat)[:, m] = E_m x cable_directions[m]``."""
        return self.cable_paths(quat)[2]

    def moment_arms(self, quat) -> np.ndarray:
        """(3, 6) torque per newton of each cable's tension (m), eye frame, for the plant's
        ``cable_path`` (a wrapped cable on the globe: ``eye_radius`` times the unit normal of
        the plane through the centre, E and H); the elastic torque is ``moment_arms @ tension``.

        Raises:
            TypeError, ValueError: as :func:`check_quat`.
        """
        return self.cable_paths(quat)[1]

    def energy(self, quat, omega, command) -> float:
        """Kinetic + elastic energy (J): 1/2 w^T I w + sum_m 1/2 (k / l0_m) stretch_m^2."""
        p = self.params
        w = check_vector(omega, "omega", OMEGA_LIMIT_RAD_S, "rad/s")
        f = self.tension(quat, command)
        l0 = p.rest_length
        stretch = f * l0 / p.cable_k
        return float(0.5 * np.sum(p.inertia * w * w) + np.sum(0.5 * p.cable_k / l0 * stretch**2))

    def pretension(self, quat=(1.0, 0.0, 0.0, 0.0), **kwargs) -> np.ndarray:
        """Eq. (22) pretension (rad) holding the eye still at ``quat``; see
        :func:`eye_gym.plant.pretension.pretension`."""
        return _pretension(self, quat, **kwargs)
