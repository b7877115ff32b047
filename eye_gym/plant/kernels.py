"""Compiled (numba) kernels of the eye plant: one step function shared by rollouts, the single
env and the batched env.

State vector ``s`` (float64, length 10): quaternion ``(w, x, y, z)`` eye->head, angular velocity
``omega`` (rad/s, eye frame) and the total torque ``tau`` (N m) that the reference integrator
carries from one step to the next (the other integrators ignore it on input and refresh it).

Parameters travel as one flat float64 array (see :func:`pack_params`) so that every kernel has the
same small signature and numba compiles each once.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from eye_gym.params import PlantParams

# offsets into the packed parameter vector
_I, _IINV, _D, _K, _RS, _DZW, _DZT, _DZON = 0, 3, 6, 9, 10, 11, 12, 13
_E, _H, _DL, _L0, _DT = 14, 32, 50, 56, 62
N_PARAMS = 63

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
    return P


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
def cable_tension(P, length, u, m):
    """Tension (N) of cable m for free length ``length`` (m) and motor angle ``u`` (rad)."""
    l0 = P[_L0 + m]
    stretch = length + P[_DL + m] + P[_RS] * u - l0
    if stretch <= 0.0:
        return 0.0  # slack: cables only pull
    return P[_K] * stretch / l0


@njit(cache=True, fastmath=FASTMATH)
def elastic_torque(P, qw, qx, qy, qz, u):
    """Elastic torque of the six cables, eye frame (N m)."""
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
def total_torque(P, qw, qx, qy, qz, wx, wy, wz, u):
    """Elastic minus viscous torque, then the static-friction dead zone (N m, eye frame)."""
    tx, ty, tz = elastic_torque(P, qw, qx, qy, qz, u)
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


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _euler_acc(P, wx, wy, wz, tx, ty, tz):
    """Euler's rigid-body equation: I^-1 (tau - omega x I omega), principal axes."""
    Ix, Iy, Iz = P[_I], P[_I + 1], P[_I + 2]
    gx = wy * Iz * wz - wz * Iy * wy
    gy = wz * Ix * wx - wx * Iz * wz
    gz = wx * Iy * wy - wy * Ix * wx
    return (P[_IINV] * (tx - gx), P[_IINV + 1] * (ty - gy), P[_IINV + 2] * (tz - gz))


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _deriv(P, qw, qx, qy, qz, wx, wy, wz, u):
    """Time derivative of (q, omega): dq = q * (0, omega) / 2 (eye-frame omega)."""
    tx, ty, tz = total_torque(P, qw, qx, qy, qz, wx, wy, wz, u)
    ax, ay, az = _euler_acc(P, wx, wy, wz, tx, ty, tz)
    dqw = 0.5 * (-qx * wx - qy * wy - qz * wz)
    dqx = 0.5 * (qw * wx + qy * wz - qz * wy)
    dqy = 0.5 * (qw * wy - qx * wz + qz * wx)
    dqz = 0.5 * (qw * wz + qx * wy - qy * wx)
    return dqw, dqx, dqy, dqz, ax, ay, az


@njit(cache=True, fastmath=FASTMATH)
def step_reference(P, s, u):
    """One 1-ms step of the authors' semi-implicit Euler, in their order of operations.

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
    tx, ty, tz = total_torque(P, nw, nx, ny, nz, wx, wy, wz, u)
    s[0], s[1], s[2], s[3] = nw, nx, ny, nz
    s[4], s[5], s[6] = wx, wy, wz
    s[7], s[8], s[9] = tx, ty, tz


@njit(cache=True, fastmath=FASTMATH)
def step_rk4(P, s, u, nsub):
    """One physics step (P[dt]) of classical RK4 in ``nsub`` substeps, command held."""
    h = P[_DT] / nsub
    qw, qx, qy, qz, wx, wy, wz = s[0], s[1], s[2], s[3], s[4], s[5], s[6]
    for _ in range(nsub):
        a0, a1, a2, a3, a4, a5, a6 = _deriv(P, qw, qx, qy, qz, wx, wy, wz, u)
        hh = 0.5 * h
        b0, b1, b2, b3, b4, b5, b6 = _deriv(
            P, qw + hh * a0, qx + hh * a1, qy + hh * a2, qz + hh * a3,
            wx + hh * a4, wy + hh * a5, wz + hh * a6, u)
        c0, c1, c2, c3, c4, c5, c6 = _deriv(
            P, qw + hh * b0, qx + hh * b1, qy + hh * b2, qz + hh * b3,
            wx + hh * b4, wy + hh * b5, wz + hh * b6, u)
        d0, d1, d2, d3, d4, d5, d6 = _deriv(
            P, qw + h * c0, qx + h * c1, qy + h * c2, qz + h * c3,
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
def step(P, integ, nsub, s, u):
    """One physics step with the chosen integrator (see :data:`INTEGRATORS`)."""
    if integ == 0:
        step_reference(P, s, u)
    else:
        step_rk4(P, s, u, nsub)


@njit(cache=True, fastmath=FASTMATH)
def tensions(P, s, u, out):
    """Cable tensions (N) at state ``s`` with commands ``u``, written into ``out`` (6,)."""
    R = rotation_matrix(s[0], s[1], s[2], s[3])
    for m in range(6):
        _, _, _, ln = cable_geometry(P, R, m)
        out[m] = cable_tension(P, ln, u[m], m)


@njit(cache=True, fastmath=FASTMATH)
def elastic_torques(P, Q, U, out):
    """Elastic torques (N m, eye frame) of n samples: row t at quaternion ``Q[t]`` (n, 4) with
    commands ``U[t]`` (n, 6), written into ``out`` (n, 3) (the hold part of J_F)."""
    for t in range(Q.shape[0]):
        out[t, 0], out[t, 1], out[t, 2] = elastic_torque(P, Q[t, 0], Q[t, 1], Q[t, 2], Q[t, 3],
                                                         U[t])


@njit(cache=True, fastmath=FASTMATH)
def rollout_kernel(P, integ, nsub, s, U, out_q, out_w, out_f):
    """Integrate ``U`` (T, 6), one row per physics step; row t of the outputs is the state after
    command row t (quaternion canonicalised to w >= 0). ``s`` is updated in place."""
    for t in range(U.shape[0]):
        u = U[t]
        step(P, integ, nsub, s, u)
        sign = -1.0 if s[0] < 0.0 else 1.0
        for j in range(4):
            out_q[t, j] = sign * s[j]
        out_w[t, 0], out_w[t, 1], out_w[t, 2] = s[4], s[5], s[6]
        tensions(P, s, u, out_f[t])


@njit(cache=True, fastmath=FASTMATH)
def batch_hold_kernel(P, integ, nsub, S, U, n_steps):
    """Advance N eyes (S: (N, 10)) by ``n_steps`` physics steps each, command U[i] held."""
    for i in range(S.shape[0]):
        s = S[i]
        u = U[i]
        for _ in range(n_steps):
            step(P, integ, nsub, s, u)


def initial_state(quat=(1.0, 0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0),
                  tau=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A plant state vector; the reference simulator starts with tau = 0."""
    s = np.zeros(STATE_SIZE)
    q = np.asarray(quat, float)
    s[0:4] = q / np.linalg.norm(q)
    s[4:7] = omega
    s[7:10] = tau
    return s
