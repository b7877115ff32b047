"""The linearised eye plant in local Lie-group coordinates (paper Section V-A, Eqs. (7)-(16)).

Equilibrium: orientation ``R_bar`` (quaternion ``quat_bar``) held by its pretension ``u_bar``
(Eq. (22), :meth:`eye_gym.plant.EyePlant.pretension`) with ``omega_bar = 0``. Local state

    xi = (eta, delta_omega),   R = R_bar exp(eta^),   omega = omega_bar + delta_omega,

eta in rad (a rotation vector in the exponential map, *not* the paper's tan(rho/2) vector),
delta_omega in rad/s (eye frame). The nonlinear dynamics in these coordinates are

    d eta / dt   = J_r(eta)^-1 omega                   (= -omega_bar^ eta + delta_omega, Eq. (13),
                                                          to first order with omega_bar = 0)
    d omega / dt = I^-1 (tau_k(R_bar exp(eta^), u) - D omega - omega x I omega),

and their linearisation at (eta, delta_omega, u) = (0, 0, u_bar) is

    d xi / dt = A xi + B (u - u_bar) + c,
    A = [[0, I3], [I^-1 K_eta, -I^-1 D]],   B = [[0], [I^-1 K_u]],
    K_eta = d tau_k / d eta,   K_u = d tau_k / d u,

with c = (0, I^-1 tau_k(R_bar, u_bar)) (zero at an exact equilibrium; kept so that a slightly
off-equilibrium u_bar is still modelled consistently). The gyroscopic term omega x I omega is
quadratic in omega and so has zero Jacobian at omega = 0; the damping gives -I^-1 D.

The static-friction dead zone of the plant is *ignored* (the smooth torque is linearised): at the
equilibrium itself the dead zone is active (|tau| = 0 < 0.005 N m, omega = 0), so its Jacobian
there would be zero and the model would have no stiffness and no input at all.

Two Jacobian methods: ``"analytic"`` (closed form of the cable geometry, the default) and
``"fd"`` (central finite differences of the compiled plant's torque function,
:meth:`EyePlant.total_torque` with the dead zone switched off, on the tangent space, through the
full nonlinear vector field above). ``tests/test_linear.py`` checks they agree to 1e-6.

Discretisation: exact zero-order hold at the control period ``dt`` (the env holds each command
for ``control_dt_ms``): ``expm([[A, B, c], [0, 0, 0]] dt)`` gives ``Ad, Bd, cd`` with
``xi_{k+1} = Ad xi_k + Bd (u_k - u_bar) + cd``.

Orientation output for the cost: the cost measures the Euler-Rodrigues vector r = tan(rho/2) n
(rad/2). Around R_bar it is linearised as ``r ~ r_bar + J_r_eta eta`` with ``J_r_eta = dr/deta``
at eta = 0 (:func:`rotvec_jacobian`; at primary position ``r ~ eta / 2``). The exact map back to
global coordinates is :meth:`LinearModel.to_quat` / :meth:`LinearModel.to_rotvec`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from eye_gym import rotations as rot
from eye_gym.plant import EyePlant

__all__ = [
    "LinearModel", "linearize", "hat", "exp_quat", "log_quat", "right_jacobian_inv",
    "torque_jacobians", "tension_jacobian", "continuous_matrices", "discretise",
    "rotvec_jacobian",
    "free_response_error", "max_perturbation", "table1", "PAPER_TABLE1",
]

PAPER_TABLE1 = {"orientation_primary_deg": 7.85, "orientation_ecc30_deg": 5.89,
                "velocity_primary": "no max", "velocity_ecc30": "no max"}
"""The paper's Table I: largest perturbation with < 5% accuracy error."""

METHODS = ("analytic", "fd")


# --- SO(3) helpers ------------------------------------------------------------------------------

def hat(v: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix v^ with v^ w = v x w (paper Eq. (8))."""
    x, y, z = np.asarray(v, float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def exp_quat(eta: np.ndarray) -> np.ndarray:
    """Quaternion of exp(eta^) for rotation vectors eta (rad), (..., 3) -> (..., 4)."""
    eta = np.asarray(eta, float)
    th = np.linalg.norm(eta, axis=-1, keepdims=True)
    # sin(th/2)/th without the 0/0: its Taylor series below 1e-4 rad
    small = th < 1e-4
    s = np.where(small, 0.5 - th * th / 48.0, np.sin(0.5 * th) / np.where(small, 1.0, th))
    return np.concatenate([np.cos(0.5 * th), s * eta], axis=-1)


def log_quat(q: np.ndarray) -> np.ndarray:
    """Rotation vector eta (rad, |eta| <= pi) of a unit quaternion, (..., 4) -> (..., 3)."""
    n, rho = rot.quat_to_axis_angle(q)
    return n * rho[..., None]


def right_jacobian_inv(eta: np.ndarray) -> np.ndarray:
    """J_r(eta)^-1 of SO(3): d eta / dt = J_r^-1 omega for R = R_bar exp(eta^), omega body rate."""
    eta = np.asarray(eta, float)
    th = float(np.linalg.norm(eta))
    E = hat(eta)
    if th < 1e-5:
        coef = 1.0 / 12.0 + th * th / 720.0
    else:
        coef = 1.0 / th**2 - (1.0 + np.cos(th)) / (2.0 * th * np.sin(th))
    return np.eye(3) + 0.5 * E + coef * (E @ E)


# --- Jacobians of the elastic torque ------------------------------------------------------------

def torque_jacobians(plant: EyePlant, quat, u) -> tuple[np.ndarray, np.ndarray]:
    """Analytic d tau_k / d eta (3, 3) (N m/rad) and d tau_k / d u (3, 6) (N m/rad) at
    orientation ``quat`` with motor angles ``u``; eta perturbs the orientation on the right,
    R = R(quat) exp(eta^). Slack cables contribute nothing; the dead zone is ignored. A wrapped
    plant (:attr:`eye_gym.params.PlantParams.cable_path`): :func:`_wrapped_jacobians`."""
    p = plant.params
    if p.cable_path != "straight":
        return _wrapped_jacobians(plant, quat, u)[3:]
    q = rot.quat_normalize(np.asarray(quat, float))
    u = np.asarray(u, float)
    R = rot.quat_to_matrix(q)
    h = p.head_points @ R  # rows R^T H_m: head points in the eye frame
    d = h - p.eye_points
    L = np.linalg.norm(d, axis=1)
    n = d / L[:, None]
    l0 = p.rest_length
    stretch = L + p.extra_length + p.spindle_radius * u - l0
    K_eta = np.zeros((3, 3))
    K_u = np.zeros((3, 6))
    for m in range(6):
        if stretch[m] <= 0.0:
            continue
        f = p.cable_k * stretch[m] / l0[m]
        nn = np.outer(n[m], n[m])
        dF_dd = (p.cable_k / l0[m]) * nn + (f / L[m]) * (np.eye(3) - nn)
        Em = hat(p.eye_points[m])
        # h(eta) = exp(-eta^) h_bar  ->  dh/deta = h_bar^
        K_eta += Em @ dF_dd @ hat(h[m])
        K_u[:, m] = Em @ n[m] * (p.cable_k * p.spindle_radius / l0[m])
    return K_eta, K_u


def tension_jacobian(plant: EyePlant, quat, u) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cable tensions and their first-order model at orientation ``quat`` with motor angles ``u``:
    ``f(R(quat) exp(eta^), u + du) ~ f + F_eta eta + f_u * du``.

    f_m = k max(0, L_m + d_m + r u_m - l0_m) / l0_m with L_m = |R^T H_m - E_m|; the head point
    in the eye frame moves as h(eta) = exp(-eta^) h_bar, so dL_m/deta = n_m^T h_bar_m^ (n_m the
    unit cable direction). A slack cable (stretch <= 0) has zero derivatives (the left
    derivative, as in :mod:`eye_gym.plant.adjoint`).

    A wrapped plant: L_m its path length (:func:`_wrapped_jacobians`).

    Returns:
        ``f`` (6,) N, ``F_eta`` (6, 3) N/rad, ``f_u`` (6,) N/rad (the diagonal of df/du).
    """
    p = plant.params
    if p.cable_path != "straight":
        return _wrapped_jacobians(plant, quat, u)[:3]
    q = rot.quat_normalize(np.asarray(quat, float))
    u = np.asarray(u, float)
    h = p.head_points @ rot.quat_to_matrix(q)  # rows R^T H_m
    d = h - p.eye_points
    L = np.linalg.norm(d, axis=1)
    n = d / L[:, None]
    l0 = p.rest_length
    stretch = L + p.extra_length + p.spindle_radius * u - l0
    taut = stretch > 0.0
    f = np.where(taut, p.cable_k * stretch / l0, 0.0)
    F_eta = np.zeros((6, 3))
    for m in np.flatnonzero(taut):
        F_eta[m] = (p.cable_k / l0[m]) * (n[m] @ hat(h[m]))
    f_u = np.where(taut, p.cable_k * p.spindle_radius / l0, 0.0)
    return f, F_eta, f_u


def _wrapped_jacobians(plant: EyePlant, quat, u):
    """(f, F_eta, f_u, K_eta, K_u) of :func:`tension_jacobian` and :func:`torque_jacobians` for
    wrapped cables, from the compiled path geometry (:meth:`EyePlant.cable_paths`).

    With h = R^T H_m and M_m the moment arm, tau_k = sum_m f_m M_m and dh/deta = h^:
    dL/dh is the unit vector along the free segment at h (on the globe
    (sqrt(|h|^2 - a^2) h + M x h) / |h|^2; straight (h - e) / |h - e|), and dM/dh is
    (a / |e x h|) (1 - n n^T) e^ on the globe (M = a n, n = e x h / |e x h|), (e^ - M dL/dh^T)
    / |h - e| straight. A wrapping cable with e x h = 0 (no plane) has dM/dh taken as 0.
    """
    p = plant.params
    q = rot.quat_normalize(np.asarray(quat, float))
    u = np.asarray(u, float)
    Lc, M, _, arc = plant.cable_paths(q)
    h = p.head_points @ rot.quat_to_matrix(q)  # rows R^T H_m
    l0 = p.rest_length
    a = p.eye_radius
    stretch = Lc + p.extra_length + p.spindle_radius * u - l0
    taut = stretch > 0.0
    f = np.where(taut, p.cable_k * stretch / l0, 0.0)
    f_u = np.where(taut, p.cable_k * p.spindle_radius / l0, 0.0)
    F_eta = np.zeros((6, 3))
    K_eta = np.zeros((3, 3))
    K_u = np.zeros((3, 6))
    for m in np.flatnonzero(taut):
        e, hm, Mm = p.eye_points[m], h[m], M[:, m]
        Em = hat(e)
        if arc[m] > 0.0:
            nh2 = hm @ hm
            gL = (np.sqrt(max(nh2 - a * a, 0.0)) * hm + np.cross(Mm, hm)) / nh2
            sn = np.linalg.norm(np.cross(e, hm))
            n = Mm / a
            dM = (a / sn) * (np.eye(3) - np.outer(n, n)) @ Em if sn > 0.0 else np.zeros((3, 3))
        else:
            gL = (hm - e) / Lc[m]
            dM = (Em - np.outer(Mm, gL)) / Lc[m]
        kl = p.cable_k / l0[m]
        F_eta[m] = kl * (gL @ hat(hm))
        K_eta += (kl * np.outer(Mm, gL) + f[m] * dM) @ hat(hm)
        K_u[:, m] = Mm * (p.cable_k * p.spindle_radius / l0[m])
    return f, F_eta, f_u, K_eta, K_u


def _smooth_plant(plant: EyePlant) -> EyePlant:
    """The same plant without the dead zone (the linearisation ignores it)."""
    if not plant.params.deadzone:
        return plant
    return EyePlant(plant.params.replace(deadzone=False), integrator=plant.integrator,
                    substeps=plant.substeps)


def local_vector_field(smooth: EyePlant, quat_bar, xi: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Nonlinear d xi / dt in local coordinates (no dead zone): the function the ``"fd"``
    method differentiates, built on the compiled :meth:`EyePlant.total_torque`."""
    eta, w = xi[:3], xi[3:]
    q = rot.quat_mul(np.asarray(quat_bar, float), exp_quat(eta))
    tau = smooth.total_torque(q, w, u)  # elastic - D omega
    Iv = smooth.params.inertia
    wdot = (tau - np.cross(w, Iv * w)) / Iv
    return np.concatenate([right_jacobian_inv(eta) @ w, wdot])


def continuous_matrices(plant: EyePlant, quat_bar, u_bar, method: str = "analytic",
                        eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous-time (A (6, 6), B (6, 6), c (6,)) of the linearisation (module docstring)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    u_bar = np.asarray(u_bar, float)
    if u_bar.shape != (6,) or not np.all(np.isfinite(u_bar)):
        raise ValueError(f"u_bar must be a finite (6,) motor-angle vector, got {u_bar!r}")
    quat_bar = rot.quat_canonical(np.asarray(quat_bar, float))
    Iv = plant.params.inertia
    tau0 = plant.elastic_torque(quat_bar, u_bar)
    c = np.concatenate([np.zeros(3), tau0 / Iv])
    if method == "analytic":
        K_eta, K_u = torque_jacobians(plant, quat_bar, u_bar)
        A = np.zeros((6, 6))
        A[:3, 3:] = np.eye(3)
        A[3:, :3] = K_eta / Iv[:, None]
        A[3:, 3:] = -np.diag(plant.params.damping / Iv)
        B = np.zeros((6, 6))
        B[3:] = K_u / Iv[:, None]
        return A, B, c
    smooth = _smooth_plant(plant)
    A = np.empty((6, 6))
    B = np.empty((6, 6))
    x0 = np.zeros(6)
    for j in range(6):
        e = np.zeros(6)
        e[j] = eps
        A[:, j] = (local_vector_field(smooth, quat_bar, x0 + e, u_bar)
                   - local_vector_field(smooth, quat_bar, x0 - e, u_bar)) / (2 * eps)
        B[:, j] = (local_vector_field(smooth, quat_bar, x0, u_bar + e)
                   - local_vector_field(smooth, quat_bar, x0, u_bar - e)) / (2 * eps)
    return A, B, c


def discretise(A: np.ndarray, B: np.ndarray, c: np.ndarray, dt_s: float):
    """Exact zero-order-hold discretisation: ``(Ad, Bd, cd)`` from the matrix exponential of the
    augmented matrix [[A, B, c], [0, 0, 0]] dt."""
    if not dt_s > 0:
        raise ValueError(f"dt_s must be positive, got {dt_s}")
    n, m = B.shape
    M = np.zeros((n + m + 1, n + m + 1))
    M[:n, :n] = A
    M[:n, n:n + m] = B
    M[:n, -1] = c
    E = expm(M * dt_s)
    return E[:n, :n], E[:n, n:n + m], E[:n, -1]


def rotvec_jacobian(quat_bar) -> np.ndarray:
    """dr/deta (3, 3) at eta = 0 of r = tan(rho/2) n of R_bar exp(eta^) (rad/2 per rad)."""
    qb = rot.quat_canonical(np.asarray(quat_bar, float))
    w, v = qb[0], qb[1:]
    J = np.empty((3, 3))
    for i in range(3):
        e = np.zeros(4)
        e[1 + i] = 0.5
        dq = rot.quat_mul(qb, e)  # d/deta_i of q_bar * (1, eta/2)
        J[:, i] = dq[1:] / w - v * dq[0] / w**2
    return J


# --- the model object ---------------------------------------------------------------------------

@dataclass(frozen=True)
class LinearModel:
    """Linearisation of the plant about (quat_bar, u_bar, omega = 0), discretised at ``dt_s``.

    Attributes: ``A, B, c`` continuous; ``Ad, Bd, cd`` zero-order hold at ``dt_s``; ``r_bar``
    (3,) the equilibrium's rotation vector (rad/2) and ``dr_deta`` (3, 3) its Jacobian;
    ``tension_bar`` (6,) N, ``tension_eta`` (6, 3) N/rad and ``tension_u`` (6,) N/rad the
    first-order tension model of :func:`tension_jacobian` at the equilibrium, and
    ``torque_bar`` (3,) N m, ``torque_eta`` (3, 3) N m/rad and ``torque_u`` (3, 6) N m/rad the
    elastic torque's, ``tau ~ torque_bar + torque_eta eta + torque_u du``
    (:func:`torque_jacobians`; the fixation cost of linear-qp, its force and hold parts); None
    in a model built without them.
    """

    quat_bar: np.ndarray
    u_bar: np.ndarray
    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    dt_s: float
    Ad: np.ndarray
    Bd: np.ndarray
    cd: np.ndarray
    r_bar: np.ndarray
    dr_deta: np.ndarray
    method: str = "analytic"
    tension_bar: np.ndarray | None = None
    tension_eta: np.ndarray | None = None
    tension_u: np.ndarray | None = None
    torque_bar: np.ndarray | None = None
    torque_eta: np.ndarray | None = None
    torque_u: np.ndarray | None = None

    def simulate(self, commands: np.ndarray, xi0: np.ndarray | None = None) -> np.ndarray:
        """Local states (n, 6) after each command row of ``commands`` (n, 6) rad (held ``dt_s``
        each); row k is the state after command k, as in :meth:`EyePlant.rollout`."""
        U = np.asarray(commands, float)
        if U.ndim != 2 or U.shape[1] != 6:
            raise ValueError(f"commands must have shape (n, 6), got {U.shape}")
        xi = np.zeros(6) if xi0 is None else np.asarray(xi0, float).copy()
        out = np.empty((len(U), 6))
        dU = U - self.u_bar
        for k in range(len(U)):
            xi = self.Ad @ xi + self.Bd @ dU[k] + self.cd
            out[k] = xi
        return out

    def local_state(self, quat, omega=(0.0, 0.0, 0.0)) -> np.ndarray:
        """xi = (log(R_bar^T R), omega) of global states; broadcasts over leading axes."""
        q = rot.quat_mul(rot.quat_conj(self.quat_bar), np.asarray(quat, float))
        eta = log_quat(q)
        w = np.broadcast_to(np.asarray(omega, float), eta.shape)
        return np.concatenate([eta, w], axis=-1)

    def to_quat(self, eta: np.ndarray) -> np.ndarray:
        """Global orientation R_bar exp(eta^) (quaternion, w >= 0) of local eta (..., 3) rad."""
        return rot.quat_canonical(rot.quat_mul(self.quat_bar, exp_quat(eta)))

    def to_rotvec(self, eta: np.ndarray) -> np.ndarray:
        """Exact global rotation vector tan(rho/2) n (rad/2) of local eta (..., 3)."""
        return rot.quat_to_rotvec(self.to_quat(eta))

    def rotvec_linear(self, eta: np.ndarray) -> np.ndarray:
        """The linear map the QP uses: r ~ r_bar + dr/deta eta (rad/2)."""
        return self.r_bar + np.asarray(eta, float) @ self.dr_deta.T


def linearize(plant: EyePlant | None = None, quat=(1.0, 0.0, 0.0, 0.0), u_bar=None,
              dt_ms: float = 3.0, method: str = "analytic", theta: float = 2.0) -> LinearModel:
    """Linearise ``plant`` about the equilibrium at ``quat`` (w, x, y, z).

    Args:
        plant: the nonlinear plant (default: the reference simulator's parameters).
        quat: equilibrium orientation.
        u_bar: its holding command (rad); ``None`` solves the pretension (Eq. (22)) there.
        dt_ms: zero-order-hold period (ms), the env's ``control_dt_ms``.
        method: ``"analytic"`` or ``"fd"`` Jacobians (module docstring).
        theta: pretension parameter of Eq. (22) when ``u_bar`` is None.
    """
    plant = EyePlant() if plant is None else plant
    qb = rot.quat_canonical(np.asarray(quat, float))
    if qb.shape != (4,) or not np.all(np.isfinite(qb)):
        raise ValueError(f"quat must be a finite (4,) quaternion, got {quat!r}")
    ub = plant.pretension(qb, theta=theta) if u_bar is None else np.asarray(u_bar, float)
    A, B, c = continuous_matrices(plant, qb, ub, method)
    dt_s = float(dt_ms) * 1e-3
    Ad, Bd, cd = discretise(A, B, c, dt_s)
    f, F_eta, f_u = tension_jacobian(plant, qb, ub)
    K_eta, K_u = torque_jacobians(plant, qb, ub)
    return LinearModel(qb, ub.copy(), A, B, c, dt_s, Ad, Bd, cd, rot.quat_to_rotvec(qb),
                       rotvec_jacobian(qb), method, f, F_eta, f_u,
                       plant.elastic_torque(qb, ub), K_eta, K_u)


# --- Table I: validity range of the linearisation -----------------------------------------------

def free_response_error(plant: EyePlant, model: LinearModel, eta0=(0.0, 0.0, 0.0),
                        omega0=(0.0, 0.0, 0.0), horizon_ms: int = 200) -> float:
    """Relative accuracy error of the linear prediction of a free response.

    The eye starts at rest-free state R_bar exp(eta0^) with angular velocity omega0 (rad/s) and
    the command is held at u_bar for ``horizon_ms``; both models are sampled every
    ``model.dt_s`` (use a 1-ms model). Error = max_t |eta_lin(t) - eta_nonlin(t)| /
    max_t |eta_nonlin(t)| (t = 0 included), eta the local orientation in rad.
    ``plant`` is simulated as given (pass the dead-zone-free plant to isolate linearisation).
    """
    # physics steps (plant.dt, not necessarily 1 ms) per model sample
    n_phys = plant.physics_steps(model.dt_s * 1000.0, "model.dt_s (in ms)", max_steps=10**6)
    n = int(np.floor(float(horizon_ms) / (model.dt_s * 1000.0) + 1e-9))  # whole samples
    eta0 = np.asarray(eta0, float)
    omega0 = np.asarray(omega0, float)
    q0 = model.to_quat(eta0)
    state = np.concatenate([q0, omega0, np.zeros(3)])
    U = np.tile(model.u_bar, (n * n_phys, 1))
    traj = plant.rollout(U, state)
    eta_nl = model.local_state(traj.quat[n_phys - 1::n_phys])[:, :3]
    xi0 = np.concatenate([eta0, omega0])
    eta_lin = model.simulate(np.tile(model.u_bar, (n, 1)), xi0)[:, :3]
    err = np.max(np.linalg.norm(eta_lin - eta_nl, axis=1))
    scale = max(np.linalg.norm(eta0), np.max(np.linalg.norm(eta_nl, axis=1)))
    return float(err / scale)


def _directions(n_per_axis: str = "cube26") -> np.ndarray:
    """26 unit directions: the faces, edges and corners of a cube."""
    d = [np.array([i, j, k], float) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
         if (i, j, k) != (0, 0, 0)]
    return np.array([v / np.linalg.norm(v) for v in d])


def max_perturbation(plant: EyePlant, model: LinearModel, direction: np.ndarray,
                     kind: str = "orientation", threshold: float = 0.05, max_value: float = 60.0,
                     coarse_step: float = 1.0, horizon_ms: int = 200, tol: float = 1e-3) -> float:
    """Largest perturbation magnitude (deg for ``"orientation"``, deg/s for ``"velocity"``)
    along unit ``direction`` whose :func:`free_response_error` stays below ``threshold``: the
    first crossing on a grid of ``coarse_step``, refined by bisection to ``tol``; ``inf`` if it
    never crosses up to ``max_value``."""
    if kind not in ("orientation", "velocity"):
        raise ValueError(f"kind must be 'orientation' or 'velocity', got {kind!r}")
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)

    def err(mag: float) -> float:
        v = np.radians(mag) * d
        if kind == "orientation":
            return free_response_error(plant, model, eta0=v, horizon_ms=horizon_ms)
        return free_response_error(plant, model, omega0=v, horizon_ms=horizon_ms)

    lo = 0.0
    hi = None
    for mag in np.arange(coarse_step, max_value + 1e-9, coarse_step):
        if err(mag) > threshold:
            hi = mag
            break
        lo = mag
    if hi is None:
        return float("inf")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if err(mid) > threshold:
            hi = mid
        else:
            lo = mid
    return float(0.5 * (lo + hi))


def table1(plant: EyePlant | None = None, eccentric_azel=(30.0, 0.0), horizon_ms: int = 200,
           threshold: float = 0.05, max_velocity_dps: float = 1000.0,
           deadzone: bool = False) -> dict:
    """The paper's Table I on our plant, our numbers beside the paper's.

    Definition (documented in docs/calibration.md): linearise at primary position and at
    ``eccentric_azel`` (a Listing orientation 30 deg rightward by default) with a 1-ms zero-order
    hold; for each of 26 directions (cube faces, edges and corners) find the largest orientation
    perturbation |eta0| (deg) whose free response over ``horizon_ms`` with u held at u_bar stays
    within ``threshold`` (:func:`free_response_error`); report the worst direction (the table
    value), the median over directions, how many never exceed it up to 60 deg, and the per-axis
    values (worse sign of each axis). Velocity perturbations (from
    R_bar at rest position, omega0 along the same directions) are searched up to
    ``max_velocity_dps``; ``inf`` means no maximum. ``deadzone=False`` compares with the smooth
    plant (the dead zone is not part of what is linearised).
    """
    plant = EyePlant() if plant is None else plant
    nl = plant if deadzone else _smooth_plant(plant)
    dirs = _directions()
    out: dict = {"definition": {"horizon_ms": horizon_ms, "threshold": threshold,
                                "n_directions": len(dirs), "deadzone": deadzone,
                                "eccentric_azel": list(eccentric_azel)},
                 "paper": dict(PAPER_TABLE1)}
    sites = {"primary": (1.0, 0.0, 0.0, 0.0), "ecc30": rot.listing_quat(*eccentric_azel)}
    for name, q in sites.items():
        model = linearize(plant, q, dt_ms=1.0)
        ori = np.array([max_perturbation(nl, model, d, "orientation", threshold,
                                         horizon_ms=horizon_ms) for d in dirs])
        axes = {ax: min(max_perturbation(nl, model, s * np.eye(3)[i], "orientation", threshold,
                                         horizon_ms=horizon_ms) for s in (1, -1))
                for i, ax in enumerate(("torsional_x", "vertical_y", "horizontal_z"))}
        vel = np.array([max_perturbation(nl, model, d, "velocity", threshold,
                                         max_value=max_velocity_dps, coarse_step=50.0,
                                         horizon_ms=horizon_ms) for d in dirs])
        out[name] = {"orientation_worst_deg": float(ori.min()),
                     "orientation_median_deg": float(np.median(ori)),
                     "orientation_n_no_max": int(np.sum(~np.isfinite(ori))),
                     "orientation_per_axis_deg": {k: float(v) for k, v in axes.items()},
                     "velocity_worst_dps": float(vel.min())}
    return out


if __name__ == "__main__":  # python -m eye_gym.models.linear  -> prints Table I
    import json

    print(json.dumps(table1(), indent=2))
