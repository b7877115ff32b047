"""Discrete adjoint (reverse mode) of the compiled RK4 plant and of the fixed-T saccade cost.

:func:`cost_terms_grad` returns the raw terms of ``lambda_A J_A + lambda_E J_E + lambda_F
J_F`` of a command sequence ``U`` (K, 6) (the fixed-T inner cost of the SQP controllers,
:mod:`eye_gym.agents.sqp_common`; J_A with its torsion weight, J_F the fixation-force cost on
the window's cable tensions, :mod:`eye_gym.cost`) and its exact gradient ``dJ/dU`` (K, 6): one
forward pass that stores every physics step's RK4 stages, then one backward pass that pulls the
adjoint through them. Cost: about 2-3 forward rollouts, independent of the number of commands.

One source of truth for the dynamics: without the gradient the forward pass calls
:func:`eye_gym.plant.kernels.step` itself (the env's trajectory bit for bit); with it, each
step's four RK4 stages are evaluated by the kernels' own ``_deriv`` in ``step_rk4``'s
combination and kept for the backward pass (equal to the env's states to ~1e-16, a test checks
it; keeping them makes the gradient ~25 % cheaper than re-evaluating). The backward pass
differentiates the same formulas
(``rotation_matrix``, ``cable_geometry``, ``cable_tension``, ``total_torque``, ``_euler_acc``,
the quaternion kinematics and the renormalisation after each substep).

Timing convention (:mod:`eye_gym.cost`, :mod:`eye_gym.envs.step_kernel`): command ``u_k`` is
held for ``n_ms`` physics steps from state ``x_k``; sample ``n = k + 1`` is the state at the end
of that control period. ``J_A = sum_{n=T+1..min(T+W, K)} |x_G - x_n|^2`` with ``x = (q_vec /
q_w, omega_scale * omega)`` (r_x^2 weighted by ``torsion_weight``; with the ``"gaze"``
accuracy the position part is the line-of-sight error :func:`eye_gym.cost.gaze_error`, pulled
back by :func:`eye_gym.cost.gaze_error_grad`), ``J_E = sum_{k=0..K-1} |u_k - u_{k-1}|^2``
(``u_{-1}`` the command held before the sequence) and ``J_F = sum_n [sum_m (f_m(x_n, u_{n-1})
- f_0)^2 + w_tau |tau(x_n, u_{n-1})|^2]`` over the same samples as J_A (tau the elastic
torque). :func:`cost_grad` is the 3-D cost without J_F (its earlier interface).
:func:`omega_vjp` is the gradient of a linear functional of the sampled angular velocities (for
penalties on the speeds, e.g. the saccade-end rule's).

Kinks and their one-sided derivatives (the gradient is that of the branch the forward pass took):

* Slack cables: tension ``f = k max(0, stretch) / l0``. For ``stretch <= 0`` (slack, and the
  boundary ``stretch == 0`` itself, as :func:`~eye_gym.plant.kernels.cable_tension` returns 0
  there) the cable contributes nothing and its derivative is 0: the left derivative. A plan whose
  stretch sits exactly at 0 has measure zero; elsewhere the derivative is exact.
* Dead zone (static friction): where every |omega_i| < omega_dz and every |tau_i| < tau_dz the
  torque is set to 0, so the derivative of the torque w.r.t. state and command is 0 there (the
  inside branch; the set is open, so its boundary belongs to the outside branch, whose
  derivative is the plain elastic-minus-viscous one). The jump of the torque across the
  boundary is not differentiable; finite differences across it disagree with any gradient.

Only the ``"rk4"`` integrator is differentiated (the ``"reference"`` semi-implicit Euler carries
the torque in the state; its adjoint is not implemented and :func:`cost_grad` refuses it).
"""

from __future__ import annotations

import math

import numpy as np

from eye_gym._jit import njit
from eye_gym.cost import (
    ACC_GAZE,
    C_ACC,
    C_F0,
    C_LA,
    C_LE,
    C_LF,
    C_OS,
    C_TW,
    C_W,
    C_WT,
    N_KERNEL,
    fixation_sample,
    gaze_error_grad,
    window_accuracy,
)
from eye_gym.plant.kernels import (
    _A,
    _D,
    _DL,
    _DT,
    _DZON,
    _DZT,
    _DZW,
    _E,
    _H,
    _I,
    _IINV,
    _K,
    _L0,
    _RS,
    _WRAP,
    FASTMATH,
    _deriv,
    cable_geometry,
    cable_tension,
    elastic_torque,
    rotation_matrix,
    step,
    tensions,
    wrapped_geometry,
)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _torque_vjp(P, qw, qx, qy, qz, u, cx, cy, cz, gy, gu):
    """Vector-Jacobian product of the torque before the dead zone, ``elastic(q, u) - D omega``:
    adds (cx, cy, cz)^T d(torque)/d(q, omega) to gy (7,) and (cx, cy, cz)^T d(torque)/du to gu
    (6,). Slack cables (stretch <= 0) contribute nothing (the left derivative)."""
    gy[4] -= P[_D] * cx
    gy[5] -= P[_D + 1] * cy
    gy[6] -= P[_D + 2] * cz
    _elastic_torque_vjp(P, qw, qx, qy, qz, u, cx, cy, cz, gy, gu)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _elastic_torque_vjp(P, qw, qx, qy, qz, u, cx, cy, cz, gq, gu):
    """Adds c^T d tau / d q to gq[0:4] and c^T d tau / d u to gu (6,) for the elastic torque
    tau(q, u) of :func:`~eye_gym.plant.kernels.elastic_torque` (N m) and a cotangent
    c = (cx, cy, cz) (1/(N m) of whatever is differentiated)."""
    if P[_WRAP] != 0.0:
        _elastic_torque_wrapped_vjp(P, qw, qx, qy, qz, u, cx, cy, cz, gq, gu)
        return
    # elastic torque: sum over taut cables of e_m x F_m, F_m = (f_m / l_m) d_m
    R = rotation_matrix(qw, qx, qy, qz)
    g00 = g01 = g02 = g10 = g11 = g12 = g20 = g21 = g22 = 0.0
    for m in range(6):
        dx, dy, dz, ln = cable_geometry(P, R, m)
        l0 = P[_L0 + m]
        stretch = ln + P[_DL + m] + P[_RS] * u[m] - l0
        if stretch <= 0.0:
            continue  # slack (and stretch == 0): no tension, derivative 0 (left derivative)
        f = P[_K] * stretch / l0
        s = f / ln
        ex, ey, ez = P[_E + 3 * m], P[_E + 3 * m + 1], P[_E + 3 * m + 2]
        # torque = e x F  ->  dL/dF = g_tau x e
        gFx = cy * ez - cz * ey
        gFy = cz * ex - cx * ez
        gFz = cx * ey - cy * ex
        gs = gFx * dx + gFy * dy + gFz * dz
        gln = -gs * f / (ln * ln)
        gstretch = gs / ln * P[_K] / l0
        gln += gstretch
        gu[m] += gstretch * P[_RS]
        il = gln / ln
        gdx = s * gFx + il * dx
        gdy = s * gFy + il * dy
        gdz = s * gFz + il * dz
        # d = R^T h_head - e: d_i = sum_j R[j, i] H_j
        hx, hy, hz = P[_H + 3 * m], P[_H + 3 * m + 1], P[_H + 3 * m + 2]
        g00 += gdx * hx
        g10 += gdx * hy
        g20 += gdx * hz
        g01 += gdy * hx
        g11 += gdy * hy
        g21 += gdy * hz
        g02 += gdz * hx
        g12 += gdz * hy
        g22 += gdz * hz
    _rotation_vjp(qw, qx, qy, qz, g00, g01, g02, g10, g11, g12, g20, g21, g22, gq)


# --- wrapped cables (PlantParams.cable_path = "wrapped"; kernels.wrapped_geometry) ---------------

@njit(cache=True, inline="always", fastmath=FASTMATH)
def _wrapped_length_grad(P, m, ln, mx, my, mz, hx, hy, hz, arc):
    """Gradient (3,) of cable m's wrapped path length with respect to h = R^T H_m (eye frame),
    from the outputs of :func:`~eye_gym.plant.kernels.wrapped_geometry`: on the globe
    L = t_e + sqrt(|h|^2 - a^2) + a (theta - alpha_e - alpha_h) gives
    (sqrt(|h|^2 - a^2) h + M x h) / |h|^2 (M = a n the moment arm), the unit vector along the
    free segment towards h; straight, (h - e) / |h - e|."""
    if arc > 0.0:
        a = P[_A]
        nh2 = hx * hx + hy * hy + hz * hz
        th = math.sqrt(max(nh2 - a * a, 0.0))
        return ((th * hx + my * hz - mz * hy) / nh2, (th * hy + mz * hx - mx * hz) / nh2,
                (th * hz + mx * hy - my * hx) / nh2)
    return ((hx - P[_E + 3 * m]) / ln, (hy - P[_E + 3 * m + 1]) / ln,
            (hz - P[_E + 3 * m + 2]) / ln)


@njit(cache=True, fastmath=FASTMATH)
def _elastic_torque_wrapped_vjp(P, qw, qx, qy, qz, u, cx, cy, cz, gq, gu):
    """:func:`_elastic_torque_vjp` of wrapped cables: tau = sum_m f_m M_m(h_m).

    On the globe M = a n, n = (e x h) / |e x h|: d(c . M)/dh = (a / |e x h|) (c - n (n . c))
    x e, and d f / dh = (k / l0) dL/dh (:func:`_wrapped_length_grad`). A straight cable,
    M = (e x h) / |h - e|: d(c . M)/dh = ((c x e) - (c . M) dL/dh) / |h - e|. Where e x h = 0
    on the globe (M = 0) the first term is taken as 0."""
    R = rotation_matrix(qw, qx, qy, qz)
    a = P[_A]
    g00 = g01 = g02 = g10 = g11 = g12 = g20 = g21 = g22 = 0.0
    for m in range(6):
        ln, mx, my, mz, hx, hy, hz, arc = wrapped_geometry(P, R, m)
        l0 = P[_L0 + m]
        stretch = ln + P[_DL + m] + P[_RS] * u[m] - l0
        if stretch <= 0.0:
            continue  # slack (and stretch == 0): no tension, derivative 0 (left derivative)
        f = P[_K] * stretch / l0
        ex, ey, ez = P[_E + 3 * m], P[_E + 3 * m + 1], P[_E + 3 * m + 2]
        cm = cx * mx + cy * my + cz * mz  # c . M = d(c . tau)/df
        gstretch = cm * P[_K] / l0
        gu[m] += gstretch * P[_RS]
        lx, ly, lz = _wrapped_length_grad(P, m, ln, mx, my, mz, hx, hy, hz, arc)
        ghx, ghy, ghz = gstretch * lx, gstretch * ly, gstretch * lz
        if arc > 0.0:
            vx = ey * hz - ez * hy
            vy = ez * hx - ex * hz
            vz = ex * hy - ey * hx
            sn = math.sqrt(vx * vx + vy * vy + vz * vz)
            if sn > 0.0:
                w = f * a / sn
                p = cm / (a * a)
                px, py, pz = w * (cx - p * mx), w * (cy - p * my), w * (cz - p * mz)
                ghx += py * ez - pz * ey
                ghy += pz * ex - px * ez
                ghz += px * ey - py * ex
        else:
            ghx += f * ((cy * ez - cz * ey) - cm * lx) / ln
            ghy += f * ((cz * ex - cx * ez) - cm * ly) / ln
            ghz += f * ((cx * ey - cy * ex) - cm * lz) / ln
        Hx, Hy, Hz = P[_H + 3 * m], P[_H + 3 * m + 1], P[_H + 3 * m + 2]
        g00 += ghx * Hx
        g10 += ghx * Hy
        g20 += ghx * Hz
        g01 += ghy * Hx
        g11 += ghy * Hy
        g21 += ghy * Hz
        g02 += ghz * Hx
        g12 += ghz * Hy
        g22 += ghz * Hz
    _rotation_vjp(qw, qx, qy, qz, g00, g01, g02, g10, g11, g12, g20, g21, g22, gq)


@njit(cache=True, fastmath=FASTMATH)
def _fixation_wrapped_vjp(P, x, u, f0, c, gq, gu):
    """:func:`_fixation_vjp` of wrapped cables (the path-length gradient of
    :func:`_wrapped_length_grad`)."""
    qw, qx, qy, qz = x[0], x[1], x[2], x[3]
    R = rotation_matrix(qw, qx, qy, qz)
    g00 = g01 = g02 = g10 = g11 = g12 = g20 = g21 = g22 = 0.0
    for m in range(6):
        ln, mx, my, mz, hx, hy, hz, arc = wrapped_geometry(P, R, m)
        f = cable_tension(P, ln, u[m], m)
        if f <= 0.0:
            continue
        gstretch = c * 2.0 * (f - f0) * P[_K] / P[_L0 + m]
        gu[m] += gstretch * P[_RS]
        lx, ly, lz = _wrapped_length_grad(P, m, ln, mx, my, mz, hx, hy, hz, arc)
        ghx, ghy, ghz = gstretch * lx, gstretch * ly, gstretch * lz
        Hx, Hy, Hz = P[_H + 3 * m], P[_H + 3 * m + 1], P[_H + 3 * m + 2]
        g00 += ghx * Hx
        g10 += ghx * Hy
        g20 += ghx * Hz
        g01 += ghy * Hx
        g11 += ghy * Hy
        g21 += ghy * Hz
        g02 += ghz * Hx
        g12 += ghz * Hy
        g22 += ghz * Hz
    _rotation_vjp(qw, qx, qy, qz, g00, g01, g02, g10, g11, g12, g20, g21, g22, gq)


@njit(cache=True, fastmath=FASTMATH)
def _deriv_vjp(P, y, u, g, gy, gu):
    """Vector-Jacobian product of the state derivative ``_deriv`` at y = (q, omega) (7,) with
    command u (6,): adds g^T d(_deriv)/dy to gy (7,) and g^T d(_deriv)/du to gu (6,)."""
    qw, qx, qy, qz, wx, wy, wz = y[0], y[1], y[2], y[3], y[4], y[5], y[6]
    gqw, gqx, gqy, gqz, gax, gay, gaz = g[0], g[1], g[2], g[3], g[4], g[5], g[6]
    # quaternion kinematics dq = q * (0, omega) / 2 (bilinear)
    gy[0] += 0.5 * (gqx * wx + gqy * wy + gqz * wz)
    gy[1] += 0.5 * (-gqw * wx - gqy * wz + gqz * wy)
    gy[2] += 0.5 * (-gqw * wy + gqx * wz - gqz * wx)
    gy[3] += 0.5 * (-gqw * wz - gqx * wy + gqy * wx)
    gy[4] += 0.5 * (-gqw * qx + gqx * qw + gqy * qz - gqz * qy)
    gy[5] += 0.5 * (-gqw * qy - gqx * qz + gqy * qw + gqz * qx)
    gy[6] += 0.5 * (-gqw * qz + gqx * qy - gqy * qx + gqz * qw)
    # Euler: a = Iinv (tau - omega x I omega)
    Ix, Iy, Iz = P[_I], P[_I + 1], P[_I + 2]
    cx, cy, cz = P[_IINV] * gax, P[_IINV + 1] * gay, P[_IINV + 2] * gaz
    # gyroscopic term g = ((Iz-Iy) wy wz, (Ix-Iz) wz wx, (Iy-Ix) wx wy), enters with a minus
    gy[4] -= cy * (Ix - Iz) * wz + cz * (Iy - Ix) * wy
    gy[5] -= cx * (Iz - Iy) * wz + cz * (Iy - Ix) * wx
    gy[6] -= cx * (Iz - Iy) * wy + cy * (Ix - Iz) * wx
    # torque: elastic(q, u) - D omega, then the dead zone (zero torque: zero derivative)
    dzw = P[_DZW]
    # the dead zone needs every |omega_i| below dzw: test that first (cheap), the torque only then
    if P[_DZON] > 0.0 and abs(wx) < dzw and abs(wy) < dzw and abs(wz) < dzw:
        tx, ty, tz = elastic_torque(P, qw, qx, qy, qz, u)
        tx -= P[_D] * wx
        ty -= P[_D + 1] * wy
        tz -= P[_D + 2] * wz
        dzt = P[_DZT]
        if abs(tx) < dzt and abs(ty) < dzt and abs(tz) < dzt:
            return
    _torque_vjp(P, qw, qx, qy, qz, u, cx, cy, cz, gy, gu)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _rotation_vjp(qw, qx, qy, qz, g00, g01, g02, g10, g11, g12, g20, g21, g22, gy):
    """Adds to gy[0:4] the pull-back of gRC = dL/dR[R, C] through the entries of
    :func:`~eye_gym.plant.kernels.rotation_matrix` (q -> R(q), unit-quaternion form)."""
    gy[0] += 2.0 * (-g01 * qz + g02 * qy + g10 * qz - g12 * qx - g20 * qy + g21 * qx)
    gy[1] += 2.0 * (g01 * qy + g02 * qz + g10 * qy - 2.0 * g11 * qx - g12 * qw + g20 * qz
                    + g21 * qw - 2.0 * g22 * qx)
    gy[2] += 2.0 * (-2.0 * g00 * qy + g01 * qx + g02 * qw + g10 * qx + g12 * qz - g20 * qw
                    + g21 * qz - 2.0 * g22 * qy)
    gy[3] += 2.0 * (-2.0 * g00 * qz - g01 * qw + g02 * qx + g10 * qw - 2.0 * g11 * qz
                    + g12 * qy + g20 * qx + g21 * qy)


@njit(cache=True, fastmath=FASTMATH)
def _fixation_vjp(P, x, u, f0, c, gq, gu):
    """Adds c * d/dx and c * d/du of ``fixation_sample(f(x, u), f0)`` (J_F of one sample,
    :mod:`eye_gym.cost`) to gq[0:4] (the quaternion entries of the state's adjoint) and gu (6,).

    f_m = k max(0, L_m + d_m + r u_m - l0_m) / l0_m (:func:`~eye_gym.plant.kernels.cable_tension`)
    with L_m = |R(q)^T H_m - E_m|: d f_m / d u_m = k r / l0_m, d f_m / d L_m = k / l0_m,
    dL_m / d(R^T H_m) = (R^T H_m - E_m) / L_m, then through R(q). A slack cable (stretch <= 0,
    f = 0) has derivative 0, the left derivative as for the torque. A wrapped plant: L_m its path
    length, with the gradient of :func:`_wrapped_length_grad`."""
    if P[_WRAP] != 0.0:
        _fixation_wrapped_vjp(P, x, u, f0, c, gq, gu)
        return
    qw, qx, qy, qz = x[0], x[1], x[2], x[3]
    R = rotation_matrix(qw, qx, qy, qz)
    g00 = g01 = g02 = g10 = g11 = g12 = g20 = g21 = g22 = 0.0
    for m in range(6):
        dx, dy, dz, ln = cable_geometry(P, R, m)
        f = cable_tension(P, ln, u[m], m)
        if f <= 0.0:
            continue
        gstretch = c * 2.0 * (f - f0) * P[_K] / P[_L0 + m]
        gu[m] += gstretch * P[_RS]
        il = gstretch / ln
        gdx, gdy, gdz = il * dx, il * dy, il * dz
        hx, hy, hz = P[_H + 3 * m], P[_H + 3 * m + 1], P[_H + 3 * m + 2]
        g00 += gdx * hx
        g10 += gdx * hy
        g20 += gdx * hz
        g01 += gdy * hx
        g11 += gdy * hy
        g21 += gdy * hz
        g02 += gdz * hx
        g12 += gdz * hy
        g22 += gdz * hz
    _rotation_vjp(qw, qx, qy, qz, g00, g01, g02, g10, g11, g12, g20, g21, g22, gq)


# --- the parameters (system identification, eye_gym.sysid) -------------------------------------

N_PARAM_SLOTS = 11
"""The packed parameters whose derivatives :func:`_deriv_param_vjp` gives: ``P[0:11]`` = the
inertia I (3), its inverse 1/I (3, a separate entry of the packed vector: the chain rule to I
is the caller's, d/dI = g[I] - g[1/I] / I^2), the damping D (3), the cable constant k and the
spindle radius r. The dead-zone thresholds are not among them: the torque is piecewise constant
in them (derivative 0 wherever it exists)."""
assert (_I, _IINV, _D, _K, _RS) == (0, 3, 6, 9, 10)  # the slots above are P[0:11]


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _elastic_param_vjp(P, qw, qx, qy, qz, u, cx, cy, cz, gP):
    """Adds c^T d tau / d(k, r) to gP[_K], gP[_RS] for the elastic torque tau(q, u) and a
    cotangent c = (cx, cy, cz): per taut cable, tension f = k s / l0 with stretch
    s = L + d + r u - l0, so df/dk = s / l0 and df/dr = k u / l0, times d(c . tau)/df = c . M
    (M the moment arm, (e x (h - e)) / |h - e| straight, a n on the globe). Slack cables
    contribute nothing (the left derivative, as :func:`_elastic_torque_vjp`)."""
    R = rotation_matrix(qw, qx, qy, qz)
    wrapped = P[_WRAP] != 0.0
    for m in range(6):
        if wrapped:
            ln, mx, my, mz, _, _, _, _ = wrapped_geometry(P, R, m)
            gf = cx * mx + cy * my + cz * mz
        else:
            dx, dy, dz, ln = cable_geometry(P, R, m)
            ex, ey, ez = P[_E + 3 * m], P[_E + 3 * m + 1], P[_E + 3 * m + 2]
            # c . (e x F) = F . (c x e), F = (f / ln) d
            gf = ((cy * ez - cz * ey) * dx + (cz * ex - cx * ez) * dy
                  + (cx * ey - cy * ex) * dz) / ln
        l0 = P[_L0 + m]
        stretch = ln + P[_DL + m] + P[_RS] * u[m] - l0
        if stretch <= 0.0:
            continue
        gP[_K] += gf * stretch / l0
        gP[_RS] += gf * P[_K] * u[m] / l0


@njit(cache=True, fastmath=FASTMATH)
def _deriv_param_vjp(P, y, u, g, gP):
    """Vector-Jacobian product of the state derivative ``_deriv`` at y = (q, omega) (7,) with
    command u (6,) with respect to the packed parameters: adds g^T d(_deriv)/dP[0:11] to gP
    (:data:`N_PARAM_SLOTS`).

    alpha = (1/I) (tau - omega x I omega): d/d(1/I_i) = tau_i - (omega x I omega)_i, and the
    gyroscopic term gives d/dI; tau = elastic(q, u; k, r) - D omega, then the dead zone: where
    it holds the torque is 0 and so are its derivatives (the branch the forward pass took, as
    :func:`_deriv_vjp`). The quaternion kinematics hold no parameter."""
    qw, qx, qy, qz, wx, wy, wz = y[0], y[1], y[2], y[3], y[4], y[5], y[6]
    Ix, Iy, Iz = P[_I], P[_I + 1], P[_I + 2]
    tx, ty, tz = elastic_torque(P, qw, qx, qy, qz, u)
    tx -= P[_D] * wx
    ty -= P[_D + 1] * wy
    tz -= P[_D + 2] * wz
    stuck = False
    if P[_DZON] > 0.0:
        dzw = P[_DZW]
        dzt = P[_DZT]
        if (abs(wx) < dzw and abs(wy) < dzw and abs(wz) < dzw
                and abs(tx) < dzt and abs(ty) < dzt and abs(tz) < dzt):
            stuck = True
            tx = 0.0
            ty = 0.0
            tz = 0.0
    gax, gay, gaz = g[4], g[5], g[6]
    # the gyroscopic term of kernels._euler_acc
    gx = wy * Iz * wz - wz * Iy * wy
    gy = wz * Ix * wx - wx * Iz * wz
    gz = wx * Iy * wy - wy * Ix * wx
    gP[_IINV] += gax * (tx - gx)
    gP[_IINV + 1] += gay * (ty - gy)
    gP[_IINV + 2] += gaz * (tz - gz)
    cx, cy, cz = P[_IINV] * gax, P[_IINV + 1] * gay, P[_IINV + 2] * gaz
    gP[_I] += cz * wy * wx - cy * wz * wx
    gP[_I + 1] += cx * wz * wy - cz * wx * wy
    gP[_I + 2] += cy * wx * wz - cx * wy * wz
    if stuck:
        return
    gP[_D] -= cx * wx
    gP[_D + 1] -= cy * wy
    gP[_D + 2] -= cz * wz
    _elastic_param_vjp(P, qw, qx, qy, qz, u, cx, cy, cz, gP)


@njit(cache=True, fastmath=FASTMATH)
def _rk4_stages(P, s, u, nsub, Y, A):
    """One RK4 physics step from ``s`` (its first 7 entries are replaced by the new state) in
    the expressions of :func:`eye_gym.plant.kernels.step_rk4`, storing the stage states
    Y (nsub, 4, 7) and derivatives A (nsub, 4, 7) for :func:`_rk4_backward`. A test asserts that
    the states equal the env's bit for bit."""
    h = P[_DT] / nsub
    hh = 0.5 * h
    k6 = h / 6.0
    y = s
    # forward, storing the stages (the same expressions as kernels.step_rk4)
    for i in range(nsub):
        for j in range(7):
            Y[i, 0, j] = y[j]
        a = _deriv(P, y[0], y[1], y[2], y[3], y[4], y[5], y[6], u)
        for j in range(7):
            A[i, 0, j] = a[j]
            Y[i, 1, j] = y[j] + hh * a[j]
        b = _deriv(P, Y[i, 1, 0], Y[i, 1, 1], Y[i, 1, 2], Y[i, 1, 3], Y[i, 1, 4], Y[i, 1, 5],
                   Y[i, 1, 6], u)
        for j in range(7):
            A[i, 1, j] = b[j]
            Y[i, 2, j] = y[j] + hh * b[j]
        c = _deriv(P, Y[i, 2, 0], Y[i, 2, 1], Y[i, 2, 2], Y[i, 2, 3], Y[i, 2, 4], Y[i, 2, 5],
                   Y[i, 2, 6], u)
        for j in range(7):
            A[i, 2, j] = c[j]
            Y[i, 3, j] = y[j] + h * c[j]
        d = _deriv(P, Y[i, 3, 0], Y[i, 3, 1], Y[i, 3, 2], Y[i, 3, 3], Y[i, 3, 4], Y[i, 3, 5],
                   Y[i, 3, 6], u)
        for j in range(7):
            A[i, 3, j] = d[j]
            y[j] = y[j] + k6 * (A[i, 0, j] + 2.0 * (A[i, 1, j] + A[i, 2, j]) + A[i, 3, j])
        inv = 1.0 / math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2] + y[3] * y[3])
        for j in range(4):
            y[j] *= inv


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _rk4_backward_of(P, u, nsub, lam, gu, Y, A, G, tmp, E, seeded, gP, want_p):
    """:func:`_rk4_backward`, and with ``want_p`` also the parameters' share added to ``gP``
    (:data:`N_PARAM_SLOTS`,) by :func:`_deriv_param_vjp` at every stage, with that stage's
    cotangent (the parameters enter one step only through its four ``_deriv`` calls; ``dt`` is
    not among them). Without ``want_p``, ``gP`` is not touched."""
    h = P[_DT] / nsub
    hh = 0.5 * h
    k6 = h / 6.0
    # backward through the substeps
    for i in range(nsub - 1, -1, -1):
        # renormalisation q = p / |p|: dL/dp = (lam_q - q (q . lam_q)) / |p|
        for j in range(4):
            tmp[j] = Y[i, 0, j] + k6 * (A[i, 0, j] + 2.0 * (A[i, 1, j] + A[i, 2, j])
                                        + A[i, 3, j])
        pw, px, py, pz = tmp[0], tmp[1], tmp[2], tmp[3]
        nrm = math.sqrt(pw * pw + px * px + py * py + pz * pz)
        qw_, qx_, qy_, qz_ = pw / nrm, px / nrm, py / nrm, pz / nrm
        dot = qw_ * lam[0] + qx_ * lam[1] + qy_ * lam[2] + qz_ * lam[3]
        lam[0] = (lam[0] - qw_ * dot) / nrm
        lam[1] = (lam[1] - qx_ * dot) / nrm
        lam[2] = (lam[2] - qy_ * dot) / nrm
        lam[3] = (lam[3] - qz_ * dot) / nrm
        # y' = y + k6 (a + 2 b + 2 c + d)
        for j in range(7):
            G[0, j] = k6 * lam[j]
            G[1, j] = 2.0 * k6 * lam[j]
            G[2, j] = 2.0 * k6 * lam[j]
            G[3, j] = k6 * lam[j]
        # d = f(y + h c)
        for j in range(7):
            tmp[j] = 0.0
        _deriv_vjp(P, Y[i, 3], u, G[3], tmp, gu)
        if want_p:
            _deriv_param_vjp(P, Y[i, 3], u, G[3], gP)
        if seeded:
            for j in range(7):
                tmp[j] += E[i, 3, j]
        for j in range(7):
            lam[j] += tmp[j]
            G[2, j] += h * tmp[j]
        # c = f(y + hh b)
        for j in range(7):
            tmp[j] = 0.0
        _deriv_vjp(P, Y[i, 2], u, G[2], tmp, gu)
        if want_p:
            _deriv_param_vjp(P, Y[i, 2], u, G[2], gP)
        if seeded:
            for j in range(7):
                tmp[j] += E[i, 2, j]
        for j in range(7):
            lam[j] += tmp[j]
            G[1, j] += hh * tmp[j]
        # b = f(y + hh a)
        for j in range(7):
            tmp[j] = 0.0
        _deriv_vjp(P, Y[i, 1], u, G[1], tmp, gu)
        if want_p:
            _deriv_param_vjp(P, Y[i, 1], u, G[1], gP)
        if seeded:
            for j in range(7):
                tmp[j] += E[i, 1, j]
        for j in range(7):
            lam[j] += tmp[j]
            G[0, j] += hh * tmp[j]
        # a = f(y)
        _deriv_vjp(P, Y[i, 0], u, G[0], lam, gu)
        if want_p:
            _deriv_param_vjp(P, Y[i, 0], u, G[0], gP)
        if seeded:
            for j in range(7):
                lam[j] += E[i, 0, j]


@njit(cache=True, fastmath=FASTMATH)
def _rk4_backward(P, u, nsub, lam, gu, Y, A, G, tmp, E, seeded):
    """Pull the adjoint ``lam`` (7,) of the state after one RK4 physics step back to the state
    before it (in place) and add the command's share to ``gu`` (6,), from the stages that
    :func:`_rk4_stages` stored; G (4, 7) and tmp (7,) are work arrays. With ``seeded``, E
    (nsub, 4, 7) is a further adjoint of each stage's input state Y[i, j] (a function of the
    stage states, :func:`dead_zone_barrier_grad`); otherwise E is not read."""
    _rk4_backward_of(P, u, nsub, lam, gu, Y, A, G, tmp, E, seeded, tmp, False)


@njit(cache=True, fastmath=FASTMATH)
def cost_grad(P, integ, nsub, n_ms, s0, U, u_prev, gy, gz, T, W, lam_a, lam_e, omega_scale,
              want_grad):
    """:func:`cost_terms_grad` of the 3-D accuracy without the fixation cost (torsion weight 1,
    lambda_F 0; the same numbers as before those terms existed): returns (J_A, J_E, S, G)."""
    C = np.zeros(N_KERNEL)
    C[C_LA], C[C_LE], C[C_OS], C[C_W], C[C_TW] = lam_a, lam_e, omega_scale, W, 1.0
    ja, je, _, S, G = cost_terms_grad(P, integ, nsub, n_ms, s0, U, u_prev, gy, gz, T, C,
                                      want_grad)
    return ja, je, S, G


@njit(cache=True, inline="always")
def _set_row(S, n, s):
    """S[n, :] = s, element by element."""
    for i in range(s.shape[0]):
        S[n, i] = s[i]


@njit(cache=True, fastmath=FASTMATH)
def cost_terms_grad(P, integ, nsub, n_ms, s0, U, u_prev, gy, gz, T, C, want_grad):
    """Fixed-T cost of a command sequence on the plant and its exact gradient.

    Args:
        P, integ, nsub: packed parameters, integrator id (must be 1, RK4) and substeps.
        n_ms: physics steps (``PlantParams.dt``) per command, the env's ``n_ms``.
        s0: start state (10,) (quaternion, omega rad/s, tau).
        U: commands (K, 6) rad, one row per control period.
        u_prev: the command held before U (6,) rad (``u_{-1}``).
        gy, gz: goal rotation vector components (rad/2).
        T: planning end (samples).
        C: the packed cost, :meth:`eye_gym.cost.CostParams.kernel_array`: the window W, the
            weights of J_A and J_E, omega_scale (s), the accuracy mode and the torsion weight of
            r_x^2 in the ``"rotvec"`` J_A (1: the paper's 3-D goal), and lambda_F (1/N^2), f_0
            (N) and w_tau (1/m^2) of J_F, the fixation cost on the window samples' cable
            tensions f(x_n, u_{n-1}) and elastic torque tau(x_n, u_{n-1})
            (:func:`eye_gym.cost.fixation_sample`); lambda_F = 0 skips it (J_F returned as 0).
            Its duration entries are not read (T is fixed).
        want_grad: False skips the backward pass.

    Returns:
        (J_A, J_E, J_F, S, G): raw terms, the states S (K + 1, 10) at the end of every control
        period (row 0 = s0) and G = d(lam_a J_A + lam_e J_E + lam_f J_F)/dU (K, 6) (zeros
        without want_grad).
    """
    W = int(C[C_W])
    lam_a, lam_e, omega_scale, torsion_weight = C[C_LA], C[C_LE], C[C_OS], C[C_TW]
    lam_f, f0, w_tau = C[C_LF], C[C_F0], C[C_WT]
    gaze = C[C_ACC] == ACC_GAZE
    K = U.shape[0]
    n_hi = min(T + W, K)
    nphys = n_hi * n_ms
    S = np.empty((K + 1, s0.shape[0]))
    s = s0.copy()
    # rows copied element by element: a row assignment S[n] = s compiles numba's shape-mismatch
    # error path (string formatting), 2-5 s of every cold start for nothing
    _set_row(S, 0, s)
    if want_grad and integ != 1:
        raise ValueError("cost_grad: the gradient needs the rk4 integrator (id 1)")
    YS = np.empty((nphys if want_grad else 0, nsub, 4, 7))
    AS = np.empty((nphys if want_grad else 0, nsub, 4, 7))
    for k in range(n_hi):
        for j in range(n_ms):
            if want_grad:  # the same step, its stages kept for the backward pass
                _rk4_stages(P, s, U[k], nsub, YS[k * n_ms + j], AS[k * n_ms + j])
            else:
                step(P, integ, nsub, s, U[k])
        _set_row(S, k + 1, s)
    for k in range(n_hi, K):  # states past the window do not enter the cost
        for _ in range(n_ms):
            step(P, integ, nsub, s, U[k])
        _set_row(S, k + 1, s)
    ja = 0.0
    jf = 0.0
    ten = np.empty(6)
    for n in range(T + 1, n_hi + 1):
        x = S[n]
        ja += window_accuracy(x[1] / x[0], x[2] / x[0], x[3] / x[0], x[4], x[5], x[6], gy, gz,
                              C)
        if lam_f > 0.0:  # the env's tensions and torque of sample n: state x_n, command u_{n-1}
            tensions(P, x, U[n - 1], ten)
            tx = ty = tz = 0.0
            if w_tau > 0.0:
                tx, ty, tz = elastic_torque(P, x[0], x[1], x[2], x[3], U[n - 1])
            jf += fixation_sample(ten, f0, tx, ty, tz, w_tau)
    je = 0.0
    for k in range(K):
        for c in range(6):
            d = U[k, c] - (u_prev[c] if k == 0 else U[k - 1, c])
            je += d * d
    G = np.zeros((K, 6))
    if not want_grad:
        return ja, je, jf, S, G
    for k in range(K):
        for c in range(6):
            prev = u_prev[c] if k == 0 else U[k - 1, c]
            g = 2.0 * lam_e * (U[k, c] - prev)
            if k + 1 < K:
                g -= 2.0 * lam_e * (U[k + 1, c] - U[k, c])
            G[k, c] = g
    lam = np.zeros(7)
    Gs = np.empty((4, 7))
    tmp = np.empty(7)
    gu = np.zeros(6)
    s2 = omega_scale * omega_scale
    for k in range(n_hi - 1, -1, -1):
        n = k + 1
        if n >= T + 1:  # d J_A / d x_n, through r = q_vec / q_w
            x = S[n]
            qw = x[0]
            if gaze:  # the line-of-sight term (eye_gym.cost.gaze_error_grad), d/dr then / qw
                d0, d1, d2 = gaze_error_grad(x[1] / qw, x[2] / qw, x[3] / qw, gy, gz)
                g0, g1, g2 = lam_a * d0 / qw, lam_a * d1 / qw, lam_a * d2 / qw
            else:
                er0 = x[1] / qw
                er1 = x[2] / qw - gy
                er2 = x[3] / qw - gz
                g0 = 2.0 * lam_a * torsion_weight * er0 / qw
                g1, g2 = 2.0 * lam_a * er1 / qw, 2.0 * lam_a * er2 / qw
            lam[0] -= g0 * x[1] / qw + g1 * x[2] / qw + g2 * x[3] / qw
            lam[1] += g0
            lam[2] += g1
            lam[3] += g2
            for j in range(3):
                lam[4 + j] += 2.0 * lam_a * s2 * x[4 + j]
        for c in range(6):
            gu[c] = 0.0
        if n >= T + 1 and lam_f > 0.0:  # d J_F / d x_n (into lam) and / d u_{n-1} (into gu)
            x = S[n]
            _fixation_vjp(P, x, U[k], f0, lam_f, lam, gu)
            if w_tau > 0.0:  # the hold part: d (w_tau |tau|^2) = 2 w_tau tau . d tau
                tx, ty, tz = elastic_torque(P, x[0], x[1], x[2], x[3], U[k])
                c2 = 2.0 * lam_f * w_tau
                _elastic_torque_vjp(P, x[0], x[1], x[2], x[3], U[k], c2 * tx, c2 * ty, c2 * tz,
                                    lam, gu)
        for j in range(n_ms - 1, -1, -1):
            _rk4_backward(P, U[k], nsub, lam, gu, YS[k * n_ms + j], AS[k * n_ms + j], Gs, tmp,
                          YS[0], False)
        for c in range(6):
            G[k, c] += gu[c]
    return ja, je, jf, S, G


@njit(cache=True, fastmath=FASTMATH)
def omega_vjp(P, nsub, n_ms, s0, U, C):
    """The gradient of a linear functional of the sampled angular velocities,
    ``d(sum_n C[n] . omega_n) / dU`` (K, 6), by one forward and one backward pass.

    ``omega_n`` (rad/s, eye frame) is the state's omega at sample n (the end of control period
    n - 1, as :func:`cost_terms_grad`'s ``S[n, 4:7]``), ``C`` (K + 1, 3) its cotangent (row 0,
    the start, does not depend on U). Rows past the last non-zero one are not rolled out. The
    SQP controllers chain a penalty on the speeds |omega_n| (the saccade-end rule's
    conditions, :mod:`eye_gym.agents.plant_sqp`) through it.
    """
    K = U.shape[0]
    n_hi = 0
    for n in range(1, K + 1):
        if C[n, 0] != 0.0 or C[n, 1] != 0.0 or C[n, 2] != 0.0:
            n_hi = n
    G = np.zeros((K, 6))
    if n_hi == 0:
        return G
    nphys = n_hi * n_ms
    YS = np.empty((nphys, nsub, 4, 7))
    AS = np.empty((nphys, nsub, 4, 7))
    s = s0.copy()
    for k in range(n_hi):
        for j in range(n_ms):
            _rk4_stages(P, s, U[k], nsub, YS[k * n_ms + j], AS[k * n_ms + j])
    lam = np.zeros(7)
    Gs = np.empty((4, 7))
    tmp = np.empty(7)
    gu = np.zeros(6)
    for k in range(n_hi - 1, -1, -1):
        for j in range(3):
            lam[4 + j] += C[k + 1, j]
        for c in range(6):
            gu[c] = 0.0
        for j in range(n_ms - 1, -1, -1):
            _rk4_backward(P, U[k], nsub, lam, gu, YS[k * n_ms + j], AS[k * n_ms + j], Gs, tmp,
                          YS[0], False)
        for c in range(6):
            G[k, c] += gu[c]
    return G


@njit(cache=True, fastmath=FASTMATH)
def dead_zone_stage_values(P, nsub, n_ms, s0, U, n_steps):
    """The quantities of the dead-zone test at every RK4 stage of the first ``n_steps`` physics
    steps of a command sequence.

    The dead zone (:func:`~eye_gym.plant.kernels.total_torque`) zeroes the torque of a stage
    whose input state has every ``|omega_i| < omega_dz`` and every ``|tau_i| < tau_dz`` (tau =
    elastic(q, u) - D omega); the cost jumps where a plan moves a stage across that boundary.

    Returns:
        V (n_steps, 4 nsub, 6): omega (rad/s) then tau before the dead zone (N m) at the input
        state of stage j of substep i (index 4 i + j) of step p (command ``U[p // n_ms]``).
    """
    V = np.empty((n_steps, 4 * nsub, 6))
    Y = np.empty((nsub, 4, 7))
    A = np.empty((nsub, 4, 7))
    s = s0.copy()
    for p in range(n_steps):
        u = U[p // n_ms]
        _rk4_stages(P, s, u, nsub, Y, A)
        for i in range(nsub):
            for j in range(4):
                y = Y[i, j]
                tx, ty, tz = elastic_torque(P, y[0], y[1], y[2], y[3], u)
                r = V[p, 4 * i + j]
                r[0], r[1], r[2] = y[4], y[5], y[6]
                r[3] = tx - P[_D] * y[4]
                r[4] = ty - P[_D + 1] * y[5]
                r[5] = tz - P[_D + 2] * y[6]
    return V


@njit(cache=True, fastmath=FASTMATH)
def dead_zone_barrier_grad(P, nsub, n_ms, s0, U, steps, stages, comps, a, b, mu, want_grad):
    """Log barrier ``B = -mu sum_r log(m_r)`` that keeps a plan's dead-zone branches, and its
    exact gradient with respect to the commands (one forward and one backward pass).

    Row r is the quantity ``v_r`` = component ``comps[r]`` (0-2 omega, 3-5 tau before the dead
    zone, as :func:`dead_zone_stage_values`) at stage ``stages[r]`` (4 i + j) of physics step
    ``steps[r]``, with margin ``m_r = a_r |v_r| + b_r`` (a = -1, b = threshold (1 - delta):
    the stage stays in the dead zone; a = +1, b = -threshold (1 + delta): it stays out).

    Returns:
        (B, m_min, G): the barrier (inf where a margin is <= 0), the smallest margin and
        dB/dU (K, 6) (zeros without want_grad or where B is inf).
    """
    K = U.shape[0]
    R = steps.shape[0]
    n_steps = 0
    for r in range(R):
        n_steps = max(n_steps, steps[r] + 1)
    G = np.zeros((K, 6))
    YS = np.empty((n_steps, nsub, 4, 7))
    AS = np.empty((n_steps, nsub, 4, 7))
    s = s0.copy()
    for p in range(n_steps):
        _rk4_stages(P, s, U[p // n_ms], nsub, YS[p], AS[p])
    V = np.empty(R)
    B = 0.0
    m_min = np.inf
    for r in range(R):
        y = YS[steps[r], stages[r] // 4, stages[r] % 4]
        c = comps[r]
        if c < 3:
            v = y[4 + c]
        else:
            tq = elastic_torque(P, y[0], y[1], y[2], y[3], U[steps[r] // n_ms])
            v = tq[c - 3] - P[_D + c - 3] * y[1 + c]
        V[r] = v
        m = a[r] * abs(v) + b[r]
        m_min = min(m_min, m)
        if m <= 0.0:
            B = np.inf
        else:
            B -= mu * math.log(m)
    if not want_grad or not np.isfinite(B) or R == 0:
        return B, m_min, G
    # seeds dB/dv_r on the stage states, pulled back in one backward pass
    E = np.zeros((n_steps, nsub, 4, 7))
    EU = np.zeros((n_steps, 6))
    for r in range(R):
        y = YS[steps[r], stages[r] // 4, stages[r] % 4]
        c = comps[r]
        m = a[r] * abs(V[r]) + b[r]
        w = -mu / m * a[r] * (1.0 if V[r] >= 0.0 else -1.0)
        e = E[steps[r], stages[r] // 4, stages[r] % 4]
        if c < 3:
            e[4 + c] += w
        else:
            _torque_vjp(P, y[0], y[1], y[2], y[3], U[steps[r] // n_ms],
                        w if c == 3 else 0.0, w if c == 4 else 0.0, w if c == 5 else 0.0,
                        e, EU[steps[r]])
    lam = np.zeros(7)
    gu = np.zeros(6)
    Gs = np.empty((4, 7))
    tmp = np.empty(7)
    for p in range(n_steps - 1, -1, -1):
        k = p // n_ms
        for j in range(6):
            gu[j] = EU[p, j]
        _rk4_backward(P, U[k], nsub, lam, gu, YS[p], AS[p], Gs, tmp, E[p], True)
        for j in range(6):
            G[k, j] += gu[j]
    return B, m_min, G


@njit(cache=True, fastmath=FASTMATH)
def param_vjp(P, nsub, s0, U, C):
    """The gradient of a linear functional of an RK4 rollout's states with respect to the
    parameters and the start, by one forward and one backward pass (the discrete adjoint).

    Args:
        P, nsub: packed parameters and RK4 substeps (the ``"rk4"`` integrator).
        s0: start state (10,); its first 7 entries (q, omega) are differentiated.
        U: commands (T, 6) rad, one row per physics step (``P[dt]``).
        C: (T + 1, 7) cotangents of the states y_n = (q_n, omega_n), n = 0 (the start) .. T.

    Returns:
        (g0, gP): d(sum_n C[n] . y_n)/d s0[0:7] (7,) and /d P[0:11] (:data:`N_PARAM_SLOTS`;
        1/I a separate slot).
    """
    T = U.shape[0]
    YS = np.empty((T, nsub, 4, 7))
    AS = np.empty((T, nsub, 4, 7))
    s = s0.copy()
    for p in range(T):
        _rk4_stages(P, s, U[p], nsub, YS[p], AS[p])
    lam = C[T].copy()
    gP = np.zeros(N_PARAM_SLOTS)
    gu = np.zeros(6)
    G = np.empty((4, 7))
    tmp = np.empty(7)
    for p in range(T - 1, -1, -1):
        _rk4_backward_of(P, U[p], nsub, lam, gu, YS[p], AS[p], G, tmp, YS[p], False, gP, True)
        for j in range(7):
            lam[j] += C[p, j]
    return lam, gP


@njit(cache=True, fastmath=FASTMATH)
def rollout_jacobian(P, nsub, s0, U):
    """An RK4 rollout and the Jacobian of every state with respect to the parameters and the
    start, from the discrete adjoint: each step's Jacobian (7 x (7 + 11)) is assembled row by
    row, one :func:`_rk4_backward_of` pull-back per state component (7 per step), and the
    sensitivities are carried forward, ``S_{p+1} = (dy'/dy) S_p + [dy'/dP, 0]``.

    The Gauss-Newton fit of :mod:`eye_gym.sysid` needs the whole Jacobian (T x 7 x 18) rather
    than one gradient; with 18 columns this costs about 7 backward steps per step, and every
    entry is the exact derivative of the branch the forward pass took (slack cables, the dead
    zone), the one :func:`param_vjp` gives for any cotangent (a test checks both against
    central differences).

    Args:
        P, nsub, s0, U: as :func:`param_vjp`.

    Returns:
        (Y, S): states Y (T + 1, 7) (q, omega; row 0 = s0) and S (T + 1, 7, 11 + 7), S[n, i, j]
        = dY[n, i] / d theta_j with theta = (P[0:11], s0[0:7]).
    """
    T = U.shape[0]
    NP = N_PARAM_SLOTS
    NC = NP + 7
    Y = np.empty((T + 1, 7))
    S = np.zeros((T + 1, 7, NC))
    s = s0.copy()
    for j in range(7):
        Y[0, j] = s[j]
        S[0, j, NP + j] = 1.0
    YS = np.empty((nsub, 4, 7))
    AS = np.empty((nsub, 4, 7))
    G = np.empty((4, 7))
    tmp = np.empty(7)
    lam = np.empty(7)
    gu = np.empty(6)
    gP = np.empty(NP)
    Phi = np.empty((7, 7))
    Psi = np.empty((7, NP))
    for p in range(T):
        u = U[p]
        _rk4_stages(P, s, u, nsub, YS, AS)
        for r in range(7):
            for j in range(7):
                lam[j] = 0.0
            lam[r] = 1.0
            for j in range(NP):
                gP[j] = 0.0
            _rk4_backward_of(P, u, nsub, lam, gu, YS, AS, G, tmp, YS, False, gP, True)
            for j in range(7):
                Phi[r, j] = lam[j]
            for j in range(NP):
                Psi[r, j] = gP[j]
        for j in range(7):
            Y[p + 1, j] = s[j]
        for r in range(7):
            for c in range(NC):
                acc = Psi[r, c] if c < NP else 0.0
                for j in range(7):
                    acc += Phi[r, j] * S[p, j, c]
                S[p + 1, r, c] = acc
    return Y, S


def check_integrator(integ: int) -> None:
    """Raise unless ``integ`` is the RK4 id (the only integrator with an adjoint)."""
    if int(integ) != 1:
        raise ValueError(f"the plant adjoint differentiates the 'rk4' integrator (id 1) only, "
                         f"got integrator id {integ}")


def plan_cost_grad(plant, s0: np.ndarray, U: np.ndarray, u_prev: np.ndarray, goal_yz, T: int,
                   n_ms: int, cost, want_grad: bool = True):
    """:func:`cost_terms_grad` for an :class:`~eye_gym.plant.EyePlant` and a
    :class:`~eye_gym.cost.CostParams` (its torsion weight and fixation cost included); returns
    (lam_A J_A + lam_E J_E + lam_F J_F, dJ/dU (K, 6))."""
    check_integrator(plant.integ_id)
    ja, je, jf, _, G = cost_terms_grad(
        plant.P, plant.integ_id, plant.substeps, int(n_ms), np.ascontiguousarray(s0, float),
        np.ascontiguousarray(U, float), np.ascontiguousarray(u_prev, float), float(goal_yz[0]),
        float(goal_yz[1]), int(T), cost.kernel_array(n_ms * plant.dt * 1e3), bool(want_grad))
    J = cost.lambda_accuracy * ja + cost.lambda_energy * je
    if cost.lambda_fixation > 0:
        J = J + cost.lambda_fixation * jf
    return J, G
