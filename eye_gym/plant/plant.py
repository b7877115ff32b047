"""Public plant API: :class:`EyePlant`, :class:`PlantState`, :class:`Trajectory`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from eye_gym import rotations as rot
from eye_gym.params import DEFAULT_PARAMS, PlantParams
from eye_gym.plant import kernels as K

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
        return cls(rot.quat_canonical(np.asarray(quat, float)), np.zeros(3), np.zeros(3))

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


def check_commands(commands, ndim: int = 2) -> np.ndarray:
    """Validate motor commands (rad): float64, last axis 6, all finite."""
    u = np.asarray(commands, dtype=np.float64)
    if u.ndim != ndim or u.shape[-1] != 6:
        want = "(T, 6)" if ndim == 2 else "(6,)"
        raise ValueError(f"motor commands must have shape {want}, got {u.shape}")
    if not np.all(np.isfinite(u)):
        raise ValueError("motor commands contain NaN or inf")
    return np.ascontiguousarray(u)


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
        if int(substeps) < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.integrator = integrator
        self.substeps = int(substeps)
        self.integ_id = K.INTEGRATORS[integrator]
        self.P = K.pack_params(self.params)

    @property
    def dt(self) -> float:
        return self.params.dt

    # -- simulation ---------------------------------------------------------------------------
    def _state_vector(self, state) -> np.ndarray:
        if state is None:
            return K.initial_state()
        if isinstance(state, PlantState):
            return state.to_vector()
        s = np.asarray(state, float)
        if s.shape == (4,):
            return K.initial_state(s)
        if s.shape != (K.STATE_SIZE,):
            raise ValueError(
                "state must be a PlantState, a quaternion (4,) or a state vector (10,)")
        if not np.all(np.isfinite(s)):
            raise ValueError("state contains NaN or inf")
        return s.copy()

    def rollout(self, commands, state: PlantState | np.ndarray | None = None) -> Trajectory:
        """Simulate motor commands ``(T, 6)`` rad (IR, MR, SR, LR, IO, SO), one row per
        physics step, from ``state`` (default: at rest at primary position)."""
        U = check_commands(commands)
        s = self._state_vector(state)
        T = U.shape[0]
        q = np.empty((T, 4))
        w = np.empty((T, 3))
        f = np.empty((T, 6))
        K.rollout_kernel(self.P, self.integ_id, self.substeps, s, U, q, w, f)
        return Trajectory(q, w, f, U, self.dt, PlantState.from_vector(s))

    def step(self, state: np.ndarray, command, n_steps: int = 1) -> np.ndarray:
        """Advance a state vector (10,) in place by ``n_steps`` physics steps with ``command``
        (6,) held; returns it."""
        u = check_commands(command, ndim=1)
        K.batch_hold_kernel(self.P, self.integ_id, self.substeps, state.reshape(1, -1),
                            u.reshape(1, 6), int(n_steps))
        return state

    # -- static quantities --------------------------------------------------------------------
    def tension(self, quat, command) -> np.ndarray:
        """Cable tensions (N) at orientation ``quat`` with motor angles ``command`` (rad)."""
        out = np.empty(6)
        K.tensions(self.P, K.initial_state(quat), check_commands(command, 1), out)
        return out

    def elastic_torque(self, quat, command) -> np.ndarray:
        """Elastic torque of the cables (N m, eye frame)."""
        q = rot.quat_normalize(np.asarray(quat, float))
        return np.array(K.elastic_torque(self.P, q[0], q[1], q[2], q[3],
                                         check_commands(command, 1)))

    def total_torque(self, quat, omega, command) -> np.ndarray:
        """Elastic - viscous torque after the dead zone (N m, eye frame)."""
        q = rot.quat_normalize(np.asarray(quat, float))
        w = np.asarray(omega, float)
        return np.array(K.total_torque(self.P, q[0], q[1], q[2], q[3], w[0], w[1], w[2],
                                       check_commands(command, 1)))

    def cable_directions(self, quat) -> np.ndarray:
        """(6, 3) unit vectors from each insertion point towards its head point, eye frame."""
        q = rot.quat_normalize(np.asarray(quat, float))
        R = rot.quat_to_matrix(q)
        d = self.params.head_points @ R - self.params.eye_points
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def moment_arms(self, quat) -> np.ndarray:
        """(3, 6) torque per newton of each cable's tension (m), eye frame."""
        return np.cross(self.params.eye_points, self.cable_directions(quat)).T

    def energy(self, quat, omega, command) -> float:
        """Kinetic + elastic energy (J): 1/2 w^T I w + sum_m 1/2 (k / l0_m) stretch_m^2."""
        p = self.params
        w = np.asarray(omega, float)
        f = self.tension(quat, command)
        l0 = p.rest_length
        stretch = f * l0 / p.cable_k
        return float(0.5 * np.sum(p.inertia * w * w) + np.sum(0.5 * p.cable_k / l0 * stretch**2))

    def pretension(self, quat=(1.0, 0.0, 0.0, 0.0), **kwargs) -> np.ndarray:
        """Eq. (22) pretension (rad) holding the eye still at ``quat``; see
        :func:`eye_gym.plant.pretension.pretension`."""
        from eye_gym.plant.pretension import pretension

        return pretension(self, quat, **kwargs)
