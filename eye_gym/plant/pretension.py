"""Pretension: the paper's Eq. (22) at any orientation.

    min_u |u|^2   s.t.  f(x, u) >= margin,  tau_k(x, u) = 0,  u_ag + u_ant >= 2 theta (3 pairs),
                        0 <= u <= u_max.

At a fixed orientation every tension is affine in u while the cable is taut
(f_m = k (len_m + d_m + r u_m - l0_m) / l0_m) and the elastic torque is linear in the tensions
(tau_k = A(q) f, A the moment arms), so with f >= margin > 0 this is a small convex QP. It is solved
with SLSQP and then polished exactly on its active set (KKT system), so the answer is accurate
to machine precision.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from eye_gym import rotations as rot
from eye_gym.params import ANTAGONIST_PAIRS, MOTOR_MAX


class NoEquilibriumError(ValueError):
    """No tensioned equilibrium exists at the requested orientation."""


def _affine_tension(plant, quat):
    """Tension f = c + g * u (N) valid while taut, at the unit quaternion ``quat``."""
    p = plant.params
    R = rot.quat_to_matrix(quat)
    free = np.linalg.norm(p.head_points @ R - p.eye_points, axis=1)
    l0 = p.rest_length
    c = p.cable_k * (free + p.extra_length - l0) / l0
    g = p.cable_k * p.spindle_radius / l0
    return c, g


def pretension(plant, quat=(1.0, 0.0, 0.0, 0.0), theta: float = 2.0, margin: float = 0.1,
               u_max: float = MOTOR_MAX) -> np.ndarray:
    """Motor angles (rad, IR..SO) that hold the eye still at ``quat`` with all cables taut.

    Args:
        plant: an :class:`~eye_gym.plant.EyePlant` (its parameters are used).
        quat: orientation (w, x, y, z).
        theta: minimum mean motor angle of each antagonist pair (rad); the paper: about 2.
        margin: minimum tension of every cable (N).
        u_max: upper motor bound (rad); the paper's Eq. (22) has none, we keep the env's range.

    Raises:
        TypeError: if ``quat`` is complex, a string or an object array.
        ValueError: if ``quat`` is not a finite non-zero (4,) quaternion, or ``theta``,
            ``margin`` or ``u_max`` is not finite and positive (``theta`` >= 0).
        NoEquilibriumError: if no command in [0, u_max] satisfies the constraints there.
    """
    from eye_gym.plant.plant import check_quat

    quat = check_quat(quat)
    for name, v, lo_ok in (("theta", theta, True), ("margin", margin, False),
                           ("u_max", u_max, False)):
        try:
            fv = float(v)
        except (TypeError, ValueError):
            raise TypeError(f"{name} must be a real number, got {v!r}") from None
        if not np.isfinite(fv) or fv < 0 or (fv == 0 and not lo_ok):
            raise ValueError(
                f"{name} must be finite and {'>= 0' if lo_ok else '> 0'} "
                f"(rad for theta and u_max, N for margin), got {v!r}")
    theta, margin, u_max = float(theta), float(margin), float(u_max)
    c, g = _affine_tension(plant, quat)
    A = plant.moment_arms(quat)  # (3, 6)
    Aeq = A * g  # torque = A (c + g u) = A c + (A g) u
    beq = -A @ c
    # inequalities G u >= h
    rows = [np.diag(g)]
    rhs = [margin - c]
    for a, b in ANTAGONIST_PAIRS:
        r = np.zeros(6)
        r[a] = r[b] = 1.0
        rows.append(r[None])
        rhs.append(np.array([2.0 * theta]))
    G = np.vstack(rows)
    h = np.concatenate(rhs)

    u0 = np.full(6, theta)
    res = minimize(
        lambda u: u @ u, u0, jac=lambda u: 2 * u, method="SLSQP",
        bounds=[(0.0, u_max)] * 6,
        constraints=[{"type": "eq", "fun": lambda u: Aeq @ u - beq, "jac": lambda u: Aeq},
                     {"type": "ineq", "fun": lambda u: G @ u - h, "jac": lambda u: G}],
        options={"ftol": 1e-12, "maxiter": 500},
    )
    u = res.x
    viol = max(np.max(np.abs(Aeq @ u - beq)) / max(1.0, np.abs(beq).max()),
               np.max(h - G @ u, initial=0.0), np.max(-u, initial=0.0),
               np.max(u - u_max, initial=0.0))
    # judged on feasibility: SLSQP may stop on its line search at an already optimal point
    if viol > 1e-6:
        raise NoEquilibriumError(
            f"no tensioned equilibrium at orientation {np.round(quat, 4).tolist()}: "
            f"motor angles in [0, {u_max}] rad cannot cancel the elastic torque with every "
            f"tension >= {margin} N (solver: {res.message}; constraint violation {viol:.2e})")
    return _polish(u, Aeq, beq, G, h, u_max)


def _polish(u, Aeq, beq, G, h, u_max):
    """Re-solve min |u|^2 exactly on the active set found by SLSQP (KKT linear system)."""
    tol = 1e-7
    act_rows = [Aeq]
    act_rhs = [beq]
    ineq_act = np.abs(G @ u - h) < tol
    if ineq_act.any():
        act_rows.append(G[ineq_act])
        act_rhs.append(h[ineq_act])
    eye = np.eye(6)
    lo = u < tol
    hi = u > u_max - tol
    if lo.any():
        act_rows.append(eye[lo])
        act_rhs.append(np.zeros(lo.sum()))
    if hi.any():
        act_rows.append(eye[hi])
        act_rhs.append(np.full(hi.sum(), u_max))
    C = np.vstack(act_rows)
    d = np.concatenate(act_rhs)
    n = C.shape[0]
    kkt = np.block([[2 * np.eye(6), C.T], [C, np.zeros((n, n))]])
    try:
        sol = np.linalg.lstsq(kkt, np.concatenate([np.zeros(6), d]), rcond=None)[0]
    except np.linalg.LinAlgError:
        return u
    up = sol[:6]
    # keep the polished point only if it is feasible and no worse
    if (np.all(G @ up - h > -1e-9) and np.max(np.abs(Aeq @ up - beq)) < 1e-12
            and up @ up <= u @ u + 1e-9):
        return up
    return u
