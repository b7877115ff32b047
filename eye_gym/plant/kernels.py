"""Compiled (numba) kernels of the eye plant: one step function shared by rollouts, the single
env and the batched env.

State vector ``s`` (float64, length 10): quaternion ``(w, x, y, z)`` eye->head, angular velocity
``omega`` (rad/s, eye frame) and the total torque ``tau`` (N m) that the reference integrator
carries from one step to the next (the other integrators ignore it on input and refresh it).

Parameters travel as one flat float64 array (see :func:`pack_params`) so that every kernel has the
same small signature and numba compiles each once.

Cable path (:attr:`eye_gym.params.PlantParams.cable_path`): the packed flag ``P[_WRAP]`` selects
it. Each path has its own compiled functions (``*_straight``, ``*_wrapped``: the integrator
templates ``*_of``, inlined with that path's torque), and every entry point (:func:`step`,
:func:`rollout_kernel`, :func:`batch_hold_kernel`, the env's step kernel, ...) branches once,
outside its loops. The straight functions compile to the code of before the flag existed
(tests/test_wrap.py checks their bits), so the default is as fast as it was.
"""

from __future__ import annotations

import math

import numpy as np

from eye_gym._jit import njit
from eye_gym.params import PRIMARY_PATH_LENGTH, PlantParams

# offsets into the packed parameter vector
_I, _IINV, _D, _K, _RS, _DZW, _DZT, _DZON = 0, 3, 6, 9, 10, 11, 12, 13
_E, _H, _DL, _L0, _DT = 14, 32, 50, 56, 62
# wrapped cables: flag (1.0 = wrapped), eye radius a (m), the tangent length t_e =
# sqrt(|E|^2 - a^2) (m) from each insertion to the sphere, and the cosine a / |E| and sine
# t_e / |E| of its angle alpha_e at the centre
_WRAP, _A, _TE, _CE, _SE = 63, 64, 65, 71, 77
N_PARAMS = 83

INTEGRATORS = {"reference": 0, "rk4": 1}
"""Integrator ids: 0 = the simulator's semi-implicit Euler, 1 = classical RK4 (substeps)."""

STATE_SIZE = 10

# Fused multiply-add and reassociation only: no finite-math assumptions, so NaN/inf checks and
# slack (max(0, .)) branches keep their meaning. Results stay deterministic run to run.
FASTMATH = {"contract", "reassoc", "nsz", "arcp"}


def pack_params(p: PlantParams) -> np.ndarray:
    """Flatten a :class:`PlantParams` into the kernels' parameter vector."""
    P = np.zeros(N_PARAMS)
    P[_I:_I + 3] = p.inertia
    P[_IINV:_IINV + 3] = 1.0 / p.inertia
    P[_D:_D + 3] = p.damping
    P[_K] = p.cable_k
    P[_RS] = p.spindle_radius
    P[_DZW] = p.deadzone_omega
    P[_DZT] = p.deadzone_torque
    P[_DZON] = 1.0 if p.deadzone else 0.0
    P[_E:_E + 18] = p.eye_points.ravel()
    P[_H:_H + 18] = p.head_points.ravel()
    P[_DL:_DL + 6] = p.extra_length
    P[_L0:_L0 + 6] = p.rest_length
    P[_DT] = p.dt
    _pack_path(P, p)
    return P


def _pack_path(P: np.ndarray, p: PlantParams) -> None:
    """The wrapped-cable entries of the parameter vector (zero flag for the straight path)."""
    a = p.eye_radius
    te = np.sqrt(np.maximum(np.einsum("ij,ij->i", p.eye_points, p.eye_points) - a * a, 0.0))
    P[_WRAP] = 1.0 if p.cable_path == "wrapped" else 0.0
    P[_A] = a
    ne = np.linalg.norm(p.eye_points, axis=1)
    P[_TE:_TE + 6] = te
    P[_CE:_CE + 6] = a / ne
    P[_SE:_SE + 6] = te / ne


def primary_path_length(p: PlantParams) -> np.ndarray:
    """(6,) path lengths E -> H (m) at primary position (R = I) for ``p.cable_path``
    (:func:`path_geometry`; the rest length less d)."""
    P = np.zeros(N_PARAMS)
    P[_E:_E + 18] = p.eye_points.ravel()
    P[_H:_H + 18] = p.head_points.ravel()
    _pack_path(P, p)
    L = np.empty(6)
    path_geometry(P, np.array([1.0, 0.0, 0.0, 0.0]), L, np.empty((3, 6)), np.empty((6, 3)),
                  np.empty(6))
    return L


PRIMARY_PATH_LENGTH["wrapped"] = primary_path_length


@njit(cache=True, inline="always", fastmath=FASTMATH)
def rotation_matrix(qw, qx, qy, qz):
    """Entries of R(q), row major."""
    return (1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy),
            2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx),
            2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy))


@njit(cache=True, inline="always", fastmath=FASTMATH)
def cable_geometry(P, R, m):
    """Head point of cable m in the eye frame (h = R^T H) minus its insertion point:
    (dx, dy, dz, length)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    hx, hy, hz = P[_H + 3 * m], P[_H + 3 * m + 1], P[_H + 3 * m + 2]
    dx = r00 * hx + r10 * hy + r20 * hz - P[_E + 3 * m]
    dy = r01 * hx + r11 * hy + r21 * hz - P[_E + 3 * m + 1]
    dz = r02 * hx + r12 * hy + r22 * hz - P[_E + 3 * m + 2]
    return dx, dy, dz, math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _wrap_terms(P, R, m):
    """h = R^T H_m, v = e x h and the arc angle's (sine, cosine) up to one positive factor
    (see :func:`wrapped_geometry`): (hx, hy, hz, vx, vy, vz, |v|, t_h, y, x)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    Hx, Hy, Hz = P[_H + 3 * m], P[_H + 3 * m + 1], P[_H + 3 * m + 2]
    hx = r00 * Hx + r10 * Hy + r20 * Hz
    hy = r01 * Hx + r11 * Hy + r21 * Hz
    hz = r02 * Hx + r12 * Hy + r22 * Hz
    ex, ey, ez = P[_E + 3 * m], P[_E + 3 * m + 1], P[_E + 3 * m + 2]
    vx = ey * hz - ez * hy
    vy = ez * hx - ex * hz
    vz = ex * hy - ey * hx
    sn = math.sqrt(vx * vx + vy * vy + vz * vz)
    a = P[_A]
    th = math.sqrt(max(hx * hx + hy * hy + hz * hz - a * a, 0.0))
    # theta - alpha_h from (sn, c) = |e||h| (sin, cos) theta and (th, a) = |h| (sin, cos)
    # alpha_h, then - alpha_e with its (sine, cosine) from P
    c = ex * hx + ey * hy + ez * hz
    y1 = sn * a - c * th
    x1 = c * a + sn * th
    ce, se = P[_CE + m], P[_SE + m]
    return hx, hy, hz, vx, vy, vz, sn, th, y1 * ce - x1 * se, x1 * ce + y1 * se


@njit(cache=True, inline="always", fastmath=FASTMATH)
def wrapped_geometry(P, R, m):
    """The wrapped path of cable m (:attr:`eye_gym.params.PlantParams.cable_path`), eye frame.

    With e = E_m, h = R^T H_m, a the eye radius and theta the angle between e and h, the
    straight segment e -> h enters the ball exactly when the arc angle
    ``theta - alpha_e - alpha_h`` is positive (alpha_x = atan2(sqrt(|x|^2 - a^2), a), the angle
    at the centre between x and its tangent point; the sign is that of the angle difference's
    sine, so a cable that clears the globe costs no arctangent). Then the path is the tangent
    from e, the arc a * (that angle) and the tangent sqrt(|h|^2 - a^2) to h, and its moment arm
    (torque per unit tension) is a * n, n = (e x h) / |e x h|: minus the gradient of the length
    with respect to the eye's rotation. Otherwise it is the straight segment with moment arm
    (e x h) / |h - e|. Both agree where the arc angle is 0 (the segment touches the sphere), so
    the length is C1 and the moment arm continuous in the orientation. Where e x h = 0 with the
    arc angle positive (e, centre and h collinear) the moment arm is 0.

    Returns:
        (length, mx, my, mz, hx, hy, hz, arc): path length (m), moment arm (m), h (m) and the
        arc angle on the globe (rad; 0 for a cable that runs straight).
    """
    hx, hy, hz, vx, vy, vz, sn, th, y, x = _wrap_terms(P, R, m)
    if y > 0.0:
        a = P[_A]
        arc = math.atan2(y, x)
        s = a / sn if sn > 0.0 else 0.0
        return (P[_TE + m] + th + a * arc, s * vx, s * vy, s * vz, hx, hy, hz, arc)
    dx = hx - P[_E + 3 * m]
    dy = hy - P[_E + 3 * m + 1]
    dz = hz - P[_E + 3 * m + 2]
    ln = math.sqrt(dx * dx + dy * dy + dz * dz)
    return ln, vx / ln, vy / ln, vz / ln, hx, hy, hz, 0.0


@njit(cache=True, inline="always", fastmath=FASTMATH)
def cable_tension(P, length, u, m):
    """Tension (N) of cable m for free length ``length`` (m) and motor angle ``u`` (rad)."""
    l0 = P[_L0 + m]
    stretch = length + P[_DL + m] + P[_RS] * u - l0
    if stretch <= 0.0:
        return 0.0  # slack: cables only pull
    return P[_K] * stretch / l0


@njit(cache=True, fastmath=FASTMATH)
def elastic_torque_straight(P, qw, qx, qy, qz, u):
    """:func:`elastic_torque` of straight cables (N m, eye frame)."""
    tx = 0.0
    ty = 0.0
    tz = 0.0
    R = rotation_matrix(qw, qx, qy, qz)
    for m in range(6):
        dx, dy, dz, ln = cable_geometry(P, R, m)
        f = cable_tension(P, ln, u[m], m)
        if f > 0.0:
            s = f / ln
            fx, fy, fz = s * dx, s * dy, s * dz
            ex, ey, ez = P[_E + 3 * m], P[_E + 3 * m + 1], P[_E + 3 * m + 2]
            tx += ey * fz - ez * fy
            ty += ez * fx - ex * fz
            tz += ex * fy - ey * fx
    return tx, ty, tz


@njit(cache=True, fastmath=FASTMATH)
def elastic_torque_wrapped(P, qw, qx, qy, qz, u):
    """:func:`elastic_torque` of wrapped cables: the sum of tension x moment arm."""
    tx = 0.0
    ty = 0.0
    tz = 0.0
    R = rotation_matrix(qw, qx, qy, qz)
    for m in range(6):
        ln, mx, my, mz, _, _, _, _ = wrapped_geometry(P, R, m)
        f = cable_tension(P, ln, u[m], m)
        if f > 0.0:
            tx += f * mx
            ty += f * my
            tz += f * mz
    return tx, ty, tz


@njit(cache=True, fastmath=FASTMATH)
def elastic_torque(P, qw, qx, qy, qz, u):
    """Elastic torque of the six cables, eye frame (N m), for the packed cable path."""
    if P[_WRAP] != 0.0:
        return elastic_torque_wrapped(P, qw, qx, qy, qz, u)
    return elastic_torque_straight(P, qw, qx, qy, qz, u)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def total_torque_of(et, P, qw, qx, qy, qz, wx, wy, wz, u):
    """Elastic (``et``: :func:`elastic_torque_straight` or :func:`elastic_torque_wrapped`)
    minus viscous torque, then the static-friction dead zone (N m, eye frame)."""
    tx, ty, tz = et(P, qw, qx, qy, qz, u)
    tx -= P[_D] * wx
    ty -= P[_D + 1] * wy
    tz -= P[_D + 2] * wz
    if P[_DZON] > 0.0:
        dzw = P[_DZW]
        dzt = P[_DZT]
        # MATLAB `if abs(v) < c` on a vector is true only when every component is below c
        if (abs(wx) < dzw and abs(wy) < dzw and abs(wz) < dzw
                and abs(tx) < dzt and abs(ty) < dzt and abs(tz) < dzt):
            tx = 0.0
            ty = 0.0
            tz = 0.0
    return tx, ty, tz


@njit(cache=True, fastmath=FASTMATH)
def total_torque_straight(P, qw, qx, qy, qz, wx, wy, wz, u):
    """:func:`total_torque_of` of straight cables."""
    return total_torque_of(elastic_torque_straight, P, qw, qx, qy, qz, wx, wy, wz, u)


@njit(cache=True, fastmath=FASTMATH)
def total_torque_wrapped(P, qw, qx, qy, qz, wx, wy, wz, u):
    """:func:`total_torque_of` of wrapped cables."""
    return total_torque_of(elastic_torque_wrapped, P, qw, qx, qy, qz, wx, wy, wz, u)


@njit(cache=True, fastmath=FASTMATH)
def total_torque(P, qw, qx, qy, qz, wx, wy, wz, u):
    """Elastic minus viscous torque, then the static-friction dead zone (N m, eye frame), for
    the packed cable path."""
    if P[_WRAP] != 0.0:
        return total_torque_wrapped(P, qw, qx, qy, qz, wx, wy, wz, u)
    return total_torque_straight(P, qw, qx, qy, qz, wx, wy, wz, u)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _euler_acc(P, wx, wy, wz, tx, ty, tz):
    """Euler's rigid-body equation: I^-1 (tau - omega x I omega), principal axes."""
    Ix, Iy, Iz = P[_I], P[_I + 1], P[_I + 2]
    gx = wy * Iz * wz - wz * Iy * wy
    gy = wz * Ix * wx - wx * Iz * wz
    gz = wx * Iy * wy - wy * Ix * wx
    return (P[_IINV] * (tx - gx), P[_IINV + 1] * (ty - gy), P[_IINV + 2] * (tz - gz))


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _deriv_of(tt, P, qw, qx, qy, qz, wx, wy, wz, u):
    """Time derivative of (q, omega) with total torque ``tt`` (:func:`total_torque_straight` or
    :func:`total_torque_wrapped`): dq = q * (0, omega) / 2 (eye-frame omega)."""
    tx, ty, tz = tt(P, qw, qx, qy, qz, wx, wy, wz, u)
    ax, ay, az = _euler_acc(P, wx, wy, wz, tx, ty, tz)
    dqw = 0.5 * (-qx * wx - qy * wy - qz * wz)
    dqx = 0.5 * (qw * wx + qy * wz - qz * wy)
    dqy = 0.5 * (qw * wy - qx * wz + qz * wx)
    dqz = 0.5 * (qw * wz + qx * wy - qy * wx)
    return dqw, dqx, dqy, dqz, ax, ay, az


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _deriv(P, qw, qx, qy, qz, wx, wy, wz, u):
    """:func:`_deriv_of` for the packed cable path."""
    if P[_WRAP] != 0.0:
        return _deriv_of(total_torque_wrapped, P, qw, qx, qy, qz, wx, wy, wz, u)
    return _deriv_of(total_torque_straight, P, qw, qx, qy, qz, wx, wy, wz, u)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def step_reference_of(tt, P, s, u):
    """One 1-ms step of the authors' semi-implicit Euler, in their order of operations, with
    total torque ``tt``.

    1. alpha from the torque of the end of the previous step; 2. omega += dt alpha, then
    R = R expm(dt [omega]x); 3. torque at the new state with this step's command (so the command
    acts from the next step on).
    """
    dt = P[_DT]
    qw, qx, qy, qz = s[0], s[1], s[2], s[3]
    ax, ay, az = _euler_acc(P, s[4], s[5], s[6], s[7], s[8], s[9])
    wx = s[4] + dt * ax
    wy = s[5] + dt * ay
    wz = s[6] + dt * az
    # quaternion of expm(dt [omega]x): exact rotation by |omega| dt about omega
    wn = math.sqrt(wx * wx + wy * wy + wz * wz)
    half = 0.5 * wn * dt
    c = math.cos(half)
    sc = math.sin(half) / wn if wn > 0.0 else 0.5 * dt
    bx, by, bz = sc * wx, sc * wy, sc * wz
    nw = qw * c - qx * bx - qy * by - qz * bz
    nx = qw * bx + qx * c + qy * bz - qz * by
    ny = qw * by - qx * bz + qy * c + qz * bx
    nz = qw * bz + qx * by - qy * bx + qz * c
    inv = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    nw *= inv
    nx *= inv
    ny *= inv
    nz *= inv
    tx, ty, tz = tt(P, nw, nx, ny, nz, wx, wy, wz, u)
    s[0], s[1], s[2], s[3] = nw, nx, ny, nz
    s[4], s[5], s[6] = wx, wy, wz
    s[7], s[8], s[9] = tx, ty, tz


@njit(cache=True, inline="always", fastmath=FASTMATH)
def step_rk4_of(tt, P, s, u, nsub):
    """One physics step (P[dt]) of classical RK4 in ``nsub`` substeps, command held, with
    total torque ``tt``."""
    h = P[_DT] / nsub
    qw, qx, qy, qz, wx, wy, wz = s[0], s[1], s[2], s[3], s[4], s[5], s[6]
    for _ in range(nsub):
        a0, a1, a2, a3, a4, a5, a6 = _deriv_of(tt, P, qw, qx, qy, qz, wx, wy, wz, u)
        hh = 0.5 * h
        b0, b1, b2, b3, b4, b5, b6 = _deriv_of(
            tt, P, qw + hh * a0, qx + hh * a1, qy + hh * a2, qz + hh * a3,
            wx + hh * a4, wy + hh * a5, wz + hh * a6, u)
        c0, c1, c2, c3, c4, c5, c6 = _deriv_of(
            tt, P, qw + hh * b0, qx + hh * b1, qy + hh * b2, qz + hh * b3,
            wx + hh * b4, wy + hh * b5, wz + hh * b6, u)
        d0, d1, d2, d3, d4, d5, d6 = _deriv_of(
            tt, P, qw + h * c0, qx + h * c1, qy + h * c2, qz + h * c3,
            wx + h * c4, wy + h * c5, wz + h * c6, u)
        k = h / 6.0
        qw += k * (a0 + 2.0 * (b0 + c0) + d0)
        qx += k * (a1 + 2.0 * (b1 + c1) + d1)
        qy += k * (a2 + 2.0 * (b2 + c2) + d2)
        qz += k * (a3 + 2.0 * (b3 + c3) + d3)
        wx += k * (a4 + 2.0 * (b4 + c4) + d4)
        wy += k * (a5 + 2.0 * (b5 + c5) + d5)
        wz += k * (a6 + 2.0 * (b6 + c6) + d6)
        inv = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw *= inv
        qx *= inv
        qy *= inv
        qz *= inv
    s[0], s[1], s[2], s[3] = qw, qx, qy, qz
    s[4], s[5], s[6] = wx, wy, wz


@njit(cache=True, fastmath=FASTMATH)
def step_reference_straight(P, s, u):
    """:func:`step_reference_of` of straight cables."""
    step_reference_of(total_torque_straight, P, s, u)


@njit(cache=True, fastmath=FASTMATH)
def step_reference_wrapped(P, s, u):
    """:func:`step_reference_of` of wrapped cables."""
    step_reference_of(total_torque_wrapped, P, s, u)


@njit(cache=True, fastmath=FASTMATH)
def step_rk4_straight(P, s, u, nsub):
    """:func:`step_rk4_of` of straight cables."""
    step_rk4_of(total_torque_straight, P, s, u, nsub)


@njit(cache=True, fastmath=FASTMATH)
def step_rk4_wrapped(P, s, u, nsub):
    """:func:`step_rk4_of` of wrapped cables."""
    step_rk4_of(total_torque_wrapped, P, s, u, nsub)


@njit(cache=True, fastmath=FASTMATH)
def step_straight(P, integ, nsub, s, u):
    """One physics step of straight cables with the chosen integrator (:data:`INTEGRATORS`)."""
    if integ == 0:
        step_reference_straight(P, s, u)
    else:
        step_rk4_straight(P, s, u, nsub)


@njit(cache=True, fastmath=FASTMATH)
def step_wrapped(P, integ, nsub, s, u):
    """One physics step of wrapped cables with the chosen integrator (:data:`INTEGRATORS`)."""
    if integ == 0:
        step_reference_wrapped(P, s, u)
    else:
        step_rk4_wrapped(P, s, u, nsub)


@njit(cache=True, fastmath=FASTMATH)
def step_reference(P, s, u):
    """:func:`step_reference_of` for the packed cable path."""
    if P[_WRAP] != 0.0:
        step_reference_wrapped(P, s, u)
    else:
        step_reference_straight(P, s, u)


@njit(cache=True, fastmath=FASTMATH)
def step_rk4(P, s, u, nsub):
    """:func:`step_rk4_of` for the packed cable path."""
    if P[_WRAP] != 0.0:
        step_rk4_wrapped(P, s, u, nsub)
    else:
        step_rk4_straight(P, s, u, nsub)


@njit(cache=True, fastmath=FASTMATH)
def step(P, integ, nsub, s, u):
    """One physics step with the chosen integrator (see :data:`INTEGRATORS`) for the packed
    cable path. Loops over many steps branch once, outside (:func:`rollout_kernel`)."""
    if P[_WRAP] != 0.0:
        step_wrapped(P, integ, nsub, s, u)
    else:
        step_straight(P, integ, nsub, s, u)


@njit(cache=True, fastmath=FASTMATH)
def tensions_straight(P, s, u, out):
    """:func:`tensions` of straight cables."""
    R = rotation_matrix(s[0], s[1], s[2], s[3])
    for m in range(6):
        _, _, _, ln = cable_geometry(P, R, m)
        out[m] = cable_tension(P, ln, u[m], m)


@njit(cache=True, fastmath=FASTMATH)
def tensions_wrapped(P, s, u, out):
    """:func:`tensions` of wrapped cables."""
    R = rotation_matrix(s[0], s[1], s[2], s[3])
    for m in range(6):
        out[m] = cable_tension(P, wrapped_geometry(P, R, m)[0], u[m], m)


@njit(cache=True, fastmath=FASTMATH)
def tensions(P, s, u, out):
    """Cable tensions (N) at state ``s`` with commands ``u``, written into ``out`` (6,)."""
    if P[_WRAP] != 0.0:
        tensions_wrapped(P, s, u, out)
    else:
        tensions_straight(P, s, u, out)


@njit(cache=True, fastmath=FASTMATH)
def path_geometry(P, q, L, A, D, W):
    """Cable paths at orientation ``q`` (w, x, y, z) for the packed cable path: lengths E -> H
    ``L`` (6,) m, moment arms ``A`` (3, 6) m (torque per unit tension, eye frame), ``D``
    (6, 3) the unit direction in which each cable leaves its insertion (towards H, or towards its
    first tangent point on the globe), so that A[:, m] = E_m x D[m], and ``W`` (6,) the arc
    angle on the globe (rad; > 0 where a wrapped cable lies on it, else the angle by which the
    straight cable clears it, <= 0; 0 for the straight path)."""
    R = rotation_matrix(q[0], q[1], q[2], q[3])
    for m in range(6):
        ex, ey, ez = P[_E + 3 * m], P[_E + 3 * m + 1], P[_E + 3 * m + 2]
        if P[_WRAP] == 0.0:
            dx, dy, dz, ln = cable_geometry(P, R, m)
            L[m] = ln
            W[m] = 0.0
            D[m, 0], D[m, 1], D[m, 2] = dx / ln, dy / ln, dz / ln
            A[0, m] = ey * D[m, 2] - ez * D[m, 1]
            A[1, m] = ez * D[m, 0] - ex * D[m, 2]
            A[2, m] = ex * D[m, 1] - ey * D[m, 0]
            continue
        ln, mx, my, mz, hx, hy, hz, arc = wrapped_geometry(P, R, m)
        L[m] = ln
        if arc > 0.0:
            W[m] = arc
        else:
            y, x = _wrap_terms(P, R, m)[8:]
            W[m] = min(math.atan2(y, x), 0.0)
        A[0, m], A[1, m], A[2, m] = mx, my, mz
        if arc > 0.0:
            # leaves e along -sin(alpha_e) e/|e| + cos(alpha_e) b, b = n x e/|e| in the plane
            ne = math.sqrt(ex * ex + ey * ey + ez * ez)
            nrm = math.sqrt(mx * mx + my * my + mz * mz)
            if nrm > 0.0:
                a, te, c = P[_A], P[_TE + m], 1.0 / (nrm * ne)
                D[m, 0] = (a * c * (my * ez - mz * ey) - te * ex / ne) / ne
                D[m, 1] = (a * c * (mz * ex - mx * ez) - te * ey / ne) / ne
                D[m, 2] = (a * c * (mx * ey - my * ex) - te * ez / ne) / ne
            else:  # collinear, no plane: the axis -e/|e| of the cone of possible directions
                D[m, 0], D[m, 1], D[m, 2] = -ex / ne, -ey / ne, -ez / ne
        else:
            dx, dy, dz = hx - ex, hy - ey, hz - ez
            D[m, 0], D[m, 1], D[m, 2] = dx / ln, dy / ln, dz / ln


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _elastic_torques_of(et, P, Q, U, out):
    for t in range(Q.shape[0]):
        out[t, 0], out[t, 1], out[t, 2] = et(P, Q[t, 0], Q[t, 1], Q[t, 2], Q[t, 3], U[t])


@njit(cache=True, fastmath=FASTMATH)
def elastic_torques(P, Q, U, out):
    """Elastic torques (N m, eye frame) of n samples: row t at quaternion ``Q[t]`` (n, 4) with
    commands ``U[t]`` (n, 6), written into ``out`` (n, 3) (the hold part of J_F)."""
    if P[_WRAP] != 0.0:
        _elastic_torques_of(elastic_torque_wrapped, P, Q, U, out)
    else:
        _elastic_torques_of(elastic_torque_straight, P, Q, U, out)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _rollout_of(st, tn, P, integ, nsub, s, U, out_q, out_w, out_f):
    for t in range(U.shape[0]):
        u = U[t]
        st(P, integ, nsub, s, u)
        sign = -1.0 if s[0] < 0.0 else 1.0
        for j in range(4):
            out_q[t, j] = sign * s[j]
        out_w[t, 0], out_w[t, 1], out_w[t, 2] = s[4], s[5], s[6]
        tn(P, s, u, out_f[t])


@njit(cache=True, fastmath=FASTMATH)
def rollout_kernel(P, integ, nsub, s, U, out_q, out_w, out_f):
    """Integrate ``U`` (T, 6), one row per physics step; row t of the outputs is the state after
    command row t (quaternion canonicalised to w >= 0). ``s`` is updated in place."""
    if P[_WRAP] != 0.0:
        _rollout_of(step_wrapped, tensions_wrapped, P, integ, nsub, s, U, out_q,
                    out_w, out_f)
    else:
        _rollout_of(step_straight, tensions_straight, P, integ, nsub, s, U, out_q,
                    out_w, out_f)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _batch_hold_of(st, P, integ, nsub, S, U, n_steps):
    for i in range(S.shape[0]):
        s = S[i]
        u = U[i]
        for _ in range(n_steps):
            st(P, integ, nsub, s, u)


@njit(cache=True, fastmath=FASTMATH)
def batch_hold_kernel(P, integ, nsub, S, U, n_steps):
    """Advance N eyes (S: (N, 10)) by ``n_steps`` physics steps each, command U[i] held."""
    if P[_WRAP] != 0.0:
        _batch_hold_of(step_wrapped, P, integ, nsub, S, U, n_steps)
    else:
        _batch_hold_of(step_straight, P, integ, nsub, S, U, n_steps)


def initial_state(quat=(1.0, 0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0),
                  tau=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A plant state vector; the reference simulator starts with tau = 0."""
    s = np.zeros(STATE_SIZE)
    q = np.asarray(quat, float)
    s[0:4] = q / np.linalg.norm(q)
    s[4:7] = omega
    s[7:10] = tau
    return s
