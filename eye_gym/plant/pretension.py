"""Pretension: the paper's Eq. (22) at any orientation.

    min_u |u|^2   s.t.  f(x, u) >= margin,  tau_k(x, u) = 0,  u_ag + u_ant >= 2 theta (3 pairs),
                        0 <= u <= u_max.

At a fixed orientation every tension is affine in u while the cable is taut
(f_m = k (len_m + d_m + r u_m - l0_m) / l0_m) and the elastic torque is linear in the tensions
(tau_k = A(q) f, A the moment arms), so with f >= margin > 0 this is a small strictly convex QP.
That holds for either cable path (:attr:`eye_gym.params.PlantParams.cable_path`): the path
length and the moment arms depend on the orientation only.

It is solved exactly by a few equality-constrained solves on a working set of active constraints
(start: the three pair constraints, active at primary position; then drop the most negative
multiplier or add the most violated constraint), and the result is accepted only with a KKT
certificate: every constraint met, every active constraint's multiplier >= 0. For a strictly
convex QP that certificate proves the point is the unique optimum, so no guess can change the
answer. Where no certificate is found within a few working sets (for example an infeasible
orientation) the solve falls back to SLSQP, then polished exactly on its active set; that path
also decides infeasibility (:class:`NoEquilibriumError`). The fast path takes about 1/40 of the
SLSQP path's time (benchmarks/bench_pretension.py).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from eye_gym.params import ANTAGONIST_PAIRS, MOTOR_MAX
from eye_gym.plant.inputs import check_quat

METHODS = ("active-set", "slsqp")
"""The ``method`` values of :func:`pretension`."""

_START_SET = (6, 7, 8)
"""Initial working set of :func:`_certified_solve`: the three pair constraints (rows 6-8 of
Gi u >= hi), the active set at primary position with the default theta = 2 rad."""
_DIAG = np.arange(6)
_G_TEMPLATE = np.zeros((21, 6))
for _j, (_a, _b) in enumerate(ANTAGONIST_PAIRS):
    _G_TEMPLATE[6 + _j, [_a, _b]] = 1.0
_G_TEMPLATE[9:15] = np.eye(6)
_G_TEMPLATE[15:] = -np.eye(6)
_G_TEMPLATE.setflags(write=False)
"""Constant rows of the inequality matrix (see :func:`pretension`); rows 0-5 get the tension
slopes on their diagonal per call."""


class NoEquilibriumError(ValueError):
    """No tensioned equilibrium exists at the requested orientation."""


def _geometry(plant, quat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tension f = c + g * u (N) valid while taut, and the (3, 6) moment arms A (m), at the unit
    quaternion ``quat``: one rotation matrix for both (the plant's own helpers build it twice;
    the formula is that of :func:`eye_gym.rotations.quat_to_matrix`, written out for one
    quaternion because its broadcasting costs more than the whole solve). A wrapped plant's
    lengths and moment arms come from the compiled path geometry
    (:func:`eye_gym.plant.kernels.path_geometry`)."""
    p = plant.params
    if p.cable_path != "straight":
        free, A, _, _ = plant.cable_paths(quat)
        l0 = p.rest_length
        return p.cable_k * (free + p.extra_length - l0) / l0, p.cable_k * p.spindle_radius / l0, A
    w, x, y, z = (float(v) for v in quat)
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    d = p.head_points @ R - p.eye_points
    free = np.sqrt(np.einsum("ij,ij->i", d, d))
    l0 = p.rest_length
    c = p.cable_k * (free + p.extra_length - l0) / l0
    g = p.cable_k * p.spindle_radius / l0
    e, v = p.eye_points, d / free[:, None]
    A = np.array([e[:, 1] * v[:, 2] - e[:, 2] * v[:, 1],
                  e[:, 2] * v[:, 0] - e[:, 0] * v[:, 2],
                  e[:, 0] * v[:, 1] - e[:, 1] * v[:, 0]])  # rows of e x v
    return c, g, A


def pretension(plant, quat=(1.0, 0.0, 0.0, 0.0), theta: float = 2.0, margin: float = 0.1,
               u_max: float = MOTOR_MAX, method: str = "active-set") -> np.ndarray:
    """Motor angles (rad, IR..SO) that hold the eye still at ``quat`` with all cables taut.

    Args:
        plant: an :class:`~eye_gym.plant.EyePlant` (its parameters are used).
        quat: orientation (w, x, y, z).
        theta: minimum mean motor angle of each antagonist pair (rad); the paper: about 2.
        margin: minimum tension of every cable (N).
        u_max: upper motor bound (rad); the paper's Eq. (22) has none, we keep the env's range.
        method: ``"active-set"`` (default): the certified working-set solve, SLSQP only where
            it finds no certificate; ``"slsqp"``: always SLSQP + polish (the reference path,
            kept for tests and benchmarks). Both give the same optimum.

    Raises:
        TypeError: if ``quat`` is complex, a string or an object array.
        ValueError: if ``quat`` is not a finite non-zero (4,) quaternion, or ``theta``,
            ``margin`` or ``u_max`` is not finite and positive (``theta`` >= 0), or
            ``method`` is not one of the two above.
        NoEquilibriumError: if no command in [0, u_max] satisfies the constraints there.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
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
    c, g, A = _geometry(plant, quat)
    Aeq = A * g  # torque = A (c + g u) = A c + (A g) u
    beq = -A @ c
    # every inequality as a row of Gi u >= hi: tension margins (6), pair sums (3), u >= 0 (6),
    # -u >= -u_max (6); SLSQP takes the first 9 rows and the bounds separately
    Gi = _G_TEMPLATE.copy()
    Gi[_DIAG, _DIAG] = g
    hi = np.empty(len(Gi))
    hi[:6] = margin - c
    hi[6:9] = 2.0 * theta
    hi[9:15] = 0.0
    hi[15:] = -u_max
    G, h = Gi[:9], hi[:9]

    if method == "active-set":
        u = _certified_solve(Aeq, beq, Gi, hi)
        if u is not None:
            return u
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


def _certified_solve(Aeq: np.ndarray, beq: np.ndarray, Gi: np.ndarray,
                     hi: np.ndarray, start: tuple[int, ...] = _START_SET) -> np.ndarray | None:
    """min |u|^2 s.t. Aeq u = beq, Gi u >= hi, exactly, or None.

    First the working set ``start`` (default :data:`_START_SET`: one small solve, the answer at
    most orientations), else the active set found by :func:`_dual_active_set`. On a working set
    W the equality-constrained problem min |u|^2 s.t. C u = d has u = C^T y with (C C^T) y = d
    and multipliers 2 y; the point is returned only when it meets every constraint (to 1e-12,
    relative) with every inequality multiplier of W >= 0. These are the KKT conditions,
    sufficient for this strictly convex QP, so a returned point is its unique optimum.

    Args:
        Aeq, beq: (3, 6) and (3,) zero-torque equalities.
        Gi, hi: (21, 6) and (21,) inequalities (tension margins, pair sums, both motor bounds),
            or any other (k, 6) and (k,) (:func:`fixation_hold`'s bounds).
        start: the first working set tried (rows of ``Gi``).

    Returns:
        The (6,) optimum (rad), or None where no certificate was found (SLSQP decides then).
    """
    tol = 1e-12 * max(1.0, float(np.abs(hi).max()), float(np.abs(beq).max()))
    u = _kkt_point(Aeq, beq, Gi, hi, list(start), tol)
    if u is None:
        work = _dual_active_set(Aeq, beq, Gi, hi, tol)
        if work is not None:
            u = _kkt_point(Aeq, beq, Gi, hi, work, tol)
    return u


def _kkt_point(Aeq, beq, Gi, hi, work: list[int], tol: float) -> np.ndarray | None:
    """The minimiser of |u|^2 on the working set ``work`` (rows of Gi u >= hi held as
    equalities, with Aeq u = beq), if it is certified optimal (see :func:`_certified_solve`)."""
    C = np.concatenate((Aeq, Gi[work]))
    d = np.concatenate((beq, hi[work]))
    try:
        y = np.linalg.solve(C @ C.T, d)
    except np.linalg.LinAlgError:
        return None
    u = C.T @ y
    if np.abs(C @ u - d).max() > tol:
        return None  # dependent or ill-conditioned set: no certificate
    lam = y[Aeq.shape[0]:]
    if lam.size and lam.min() < -1e-12 * max(1.0, float(np.abs(y).max())):
        return None
    slack = Gi @ u - hi
    slack[work] = 0.0
    return u if slack.min() >= -tol else None


def _dual_active_set(Aeq, beq, Gi, hi, tol: float) -> list[int] | None:
    """Active set of min 1/2 |u|^2 s.t. Aeq u = beq, Gi u >= hi by the dual method of
    Goldfarb and Idnani (Math. Programming 27, 1983), here with the identity Hessian.

    From the unconstrained minimum u = 0 it adds one violated constraint at a time (the
    equalities first), moving u along the projected normal and dropping an active inequality
    whose multiplier reaches zero; every iterate is the optimum of the constraints added so far,
    so it ends after finitely many steps. Dense small solves replace the method's factor updates.

    Returns:
        The active rows of ``Gi`` (indices), or None where it detects infeasibility or
        degeneracy within its step budget (the caller then falls back to SLSQP).
    """
    u = np.zeros(6)
    rows: list[np.ndarray] = []  # active normals (equalities sign-flipped so that s < 0)
    ids: list[int] = []  # -1 for an equality, else the row of Gi
    lam: list[float] = []
    n_eq = Aeq.shape[0]
    for step in range(60):
        if step < n_eq:
            n_p, b_p, p = Aeq[step], float(beq[step]), -1
            if n_p @ u - b_p > 0.0:
                n_p, b_p = -n_p, -b_p
        else:
            s = Gi @ u - hi
            s[[i for i in ids if i >= 0]] = np.inf
            p = int(np.argmin(s))
            if s[p] >= -tol:
                return [i for i in ids if i >= 0]
            n_p, b_p = Gi[p], float(hi[p])
        lam_p = 0.0
        while True:
            if rows:
                N = np.array(rows)
                try:
                    r = np.linalg.solve(N @ N.T, N @ n_p)
                except np.linalg.LinAlgError:
                    return None
                z = n_p - N.T @ r
            else:
                r = np.zeros(0)
                z = n_p.copy()
            t1, drop = np.inf, -1
            for j, i in enumerate(ids):
                if i >= 0 and r[j] > 1e-14 and lam[j] / r[j] < t1:
                    t1, drop = lam[j] / r[j], j
            zn = float(z @ n_p)
            t2 = -(float(n_p @ u) - b_p) / zn if zn > 1e-14 * float(n_p @ n_p) else np.inf
            if not np.isfinite(min(t1, t2)):
                return None  # no step improves the dual: infeasible (or degenerate)
            t = min(t1, t2)
            if np.isfinite(t2):
                u = u + t * z
            lam = [lj - t * rj for lj, rj in zip(lam, r, strict=True)]
            lam_p += t
            if t2 <= t1:
                rows.append(n_p)
                ids.append(p)
                lam.append(lam_p)
                break
            del rows[drop], ids[drop], lam[drop]
    return None


# --- the pretension chosen by the fixation-force cost (issue 12; docs/fixation.md) -------------

_FIX_G = np.vstack([np.eye(6), -np.eye(6)])
_FIX_G.setflags(write=False)


def fixation_hold(plant, quat, fixation_tension: float | np.ndarray = 6.5, margin: float = 0.1,
                  u_max: float = MOTOR_MAX) -> tuple[np.ndarray, np.ndarray, float]:
    """The holding command at ``quat`` chosen by the fixation-force cost instead of Eq. (22).

        min_u sum_m (f_m(x, u) - f_0)^2   s.t.  tau_k(x, u) = 0,  f(x, u) >= margin,
                                                0 <= u <= u_max,

    the eye at rest at ``quat`` (J_F of one window sample, :mod:`eye_gym.cost`, at equilibrium).
    With w = f - f_0 (f = c + g u while taut) it is min |w|^2 s.t. A w = -f_0 A 1 and bounds on
    w: the same strictly convex QP form as Eq. (22), solved by the same certified working-set
    solve (start: no active inequality, i.e. the projection of f_0 1 onto the zero-torque
    tensions), SLSQP where no certificate is found.

    Args:
        plant: an :class:`~eye_gym.plant.EyePlant`.
        quat: orientation (w, x, y, z).
        fixation_tension: f_0 (N), :attr:`eye_gym.cost.CostParams.fixation_tension`; a (6,)
            array of per-cable levels (N) is accepted too (e.g. Eq. (22)'s tensions at primary,
            a comparison in docs/fixation.md).
        margin: minimum tension of every cable (N).
        u_max: upper motor bound (rad).

    Returns:
        ``(u, f, J)``: the command (6,) rad, its tensions (6,) N and sum (f - f_0)^2 (N^2).

    Raises:
        ValueError: ``fixation_tension`` (every entry), ``margin`` or ``u_max`` not finite and
            positive, or a bad ``quat`` (:func:`eye_gym.plant.inputs.check_quat`).
        NoEquilibriumError: no command in [0, u_max] holds the eye there with taut cables.
    """
    quat = check_quat(quat)
    f0 = np.broadcast_to(np.asarray(fixation_tension, float), (6,)).copy()
    if not np.all(np.isfinite(f0) & (f0 > 0)):
        raise ValueError(f"fixation_tension must be finite and > 0 N (a number or 6 of them), "
                         f"got {fixation_tension!r}")
    vals = []
    for name, v in (("margin", margin), ("u_max", u_max)):
        fv = float(v)
        if not (np.isfinite(fv) and fv > 0):
            raise ValueError(f"{name} must be finite and > 0 (N for margin, rad for u_max), "
                             f"got {v!r}")
        vals.append(fv)
    margin, u_max = vals
    c, g, A = _geometry(plant, quat)
    beq = -A @ f0
    hi = np.concatenate([np.maximum(margin, c) - f0, f0 - c - g * u_max])
    w = _certified_solve(A, beq, _FIX_G, hi, start=())
    if w is None:
        res = minimize(lambda w: w @ w, np.zeros(6), jac=lambda w: 2 * w, method="SLSQP",
                       constraints=[{"type": "eq", "fun": lambda w: A @ w - beq,
                                     "jac": lambda w: A},
                                    {"type": "ineq", "fun": lambda w: _FIX_G @ w - hi,
                                     "jac": lambda w: _FIX_G}],
                       options={"ftol": 1e-14, "maxiter": 500})
        w = res.x
        viol = max(np.abs(A @ w - beq).max() / max(1.0, np.abs(beq).max()),
                   np.max(hi - _FIX_G @ w, initial=0.0))
        if viol > 1e-6:
            raise NoEquilibriumError(
                f"no tensioned equilibrium at orientation {np.round(quat, 4).tolist()} with "
                f"motor angles in [0, {u_max}] rad and tensions >= {margin} N (fixation hold; "
                f"solver: {res.message}; constraint violation {viol:.2e})")
    f = w + f0
    u = np.clip((f - c) / g, 0.0, u_max)
    return u, f, float(w @ w)


def fixation_pretension(plant, az_deg: float, el_deg: float,
                        fixation_tension: float | np.ndarray = 6.5,
                        margin: float = 0.1, u_max: float = MOTOR_MAX,
                        torsion_range_deg: float = 30.0) -> dict:
    """Orientation and holding command of a 2-D (torsion-free) goal chosen by the fixation cost:
    :func:`fixation_hold`'s optimum over the torsion psi about the line of sight,

        q(psi) = q_L(az, el) * (cos psi/2, sin psi/2, 0, 0),

    q_L the Listing orientation of the gaze (zero torsion); the gaze direction does not depend on
    psi. A bounded scalar search in +/- ``torsion_range_deg`` (xatol 1e-7 rad).

    Returns:
        dict: ``quat`` (4,), ``rotvec`` (3,) rad/2, ``torsion_deg`` (psi), ``u`` (6,) rad,
        ``tension`` (6,) N, ``J`` (N^2, sum (f - f_0)^2) and ``J_listing`` (the same at psi = 0).
    """
    from scipy.optimize import minimize_scalar

    from eye_gym import rotations as rot

    qL = rot.listing_quat(float(az_deg), float(el_deg))

    def q_of(psi: float) -> np.ndarray:
        return rot.quat_mul(qL, np.array([np.cos(0.5 * psi), np.sin(0.5 * psi), 0.0, 0.0]))

    def val(psi: float) -> float:
        return fixation_hold(plant, q_of(psi), fixation_tension, margin, u_max)[2]

    b = np.radians(float(torsion_range_deg))
    res = minimize_scalar(val, bounds=(-b, b), method="bounded", options={"xatol": 1e-7})
    psi = float(res.x)
    q = q_of(psi)
    u, f, J = fixation_hold(plant, q, fixation_tension, margin, u_max)
    return {"quat": q, "rotvec": rot.quat_to_rotvec(q), "torsion_deg": float(np.degrees(psi)),
            "u": u, "tension": f, "J": J, "J_listing": val(0.0)}
