"""The compiled env step shared by :class:`BioEyeEnv` (N = 1) and :class:`BioEyeVectorEnv`.

It maps actions to motor angles, advances the plant (:func:`eye_gym.plant.kernels.step`), applies
the saccade-end rule and the reward terms of :mod:`eye_gym.cost`, and writes the observation, all
in one call so that the Python overhead of a step stays small.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from eye_gym.cost import accuracy_sample, duration_cost, end_update, energy_sample
from eye_gym.plant.kernels import step, tensions

# observation layout (see the BioEyeEnv docstring table)
OBS_SIZE = 21
OMEGA_OBS_SCALE = 0.05  # s: 20 rad/s -> 1
ROTVEC_BOUND = 1.5
OMEGA_BOUND = 3.0
# status columns
ST_PEAK, ST_ENDED, ST_WLEFT, ST_N, ST_T = 0, 1, 2, 3, 4
N_STATUS = 5
# cost vector entries
C_LA, C_LD, C_LE, C_BETA, C_OS, C_W, C_TMAX, C_FRAC, C_MINPK, C_DT = range(10)


def cost_vector(cost, dt_ms: float) -> np.ndarray:
    return np.array([cost.lambda_accuracy, cost.lambda_duration, cost.lambda_energy, cost.beta,
                     cost.omega_scale, cost.window, cost.t_max_steps(dt_ms), cost.end_fraction,
                     cost.min_peak_speed, dt_ms])


@njit(cache=True, inline="always")
def _clip(x, lo, hi):
    return lo if x < lo else (hi if x > hi else x)


@njit(cache=True)
def action_to_command(a, u_hold, u_max, out):
    """a in [-1, 1] -> motor angle: 0 -> u_hold, -1 -> 0 rad, +1 -> u_max (piecewise linear)."""
    for m in range(6):
        x = _clip(a[m], -1.0, 1.0)
        if x >= 0.0:
            out[m] = u_hold[m] + x * (u_max - u_hold[m])
        else:
            out[m] = u_hold[m] + x * u_hold[m]


@njit(cache=True)
def write_obs(s, goal, a_prev, status, start_r, C, out):
    qw = s[0] if s[0] != 0.0 else 1e-12  # r = q_vec / q_w does not depend on the sign of q
    for j in range(3):
        out[j] = _clip(s[1 + j] / qw, -ROTVEC_BOUND, ROTVEC_BOUND)
        out[3 + j] = _clip(OMEGA_OBS_SCALE * s[4 + j], -OMEGA_BOUND, OMEGA_BOUND)
        out[18 + j] = start_r[j]
    out[6] = goal[0]
    out[7] = goal[1]
    for m in range(6):
        out[8 + m] = a_prev[m]
    out[14] = status[ST_ENDED]
    out[15] = status[ST_WLEFT] / C[C_W]
    out[16] = _clip(OMEGA_OBS_SCALE * status[ST_PEAK], 0.0, OMEGA_BOUND)
    out[17] = _clip(status[ST_N] / C[C_TMAX], 0.0, 2.0)


@njit(cache=True)
def env_step_kernel(P, integ, nsub, n_ms, u_max, C, S, A, UH, UPREV, APREV, GOAL, START_R,
                    STATUS, OBS, REW, TEN, U_OUT, DONE):
    """Step N eyes. REW[i] = (duration, accuracy, energy) terms, each with its sign."""
    for i in range(S.shape[0]):
        s = S[i]
        u = U_OUT[i]
        action_to_command(A[i], UH[i], u_max, u)
        for _ in range(n_ms):
            step(P, integ, nsub, s, u)
        tensions(P, s, u, TEN[i])
        st = STATUS[i]
        n = st[ST_N] + 1.0
        st[ST_N] = n
        r_e = -C[C_LE] * energy_sample(u, UPREV[i])
        r_d = 0.0
        r_a = 0.0
        done = False
        if st[ST_ENDED] == 0.0:
            speed = math.sqrt(s[4] * s[4] + s[5] * s[5] + s[6] * s[6])
            peak, ended = end_update(speed, st[ST_PEAK], C[C_MINPK], C[C_FRAC])
            st[ST_PEAK] = peak
            dt = C[C_DT]
            r_d = -C[C_LD] * (duration_cost(n * dt, C[C_BETA]) - duration_cost((n - 1.0) * dt,
                                                                               C[C_BETA]))
            if ended or n >= C[C_TMAX]:
                st[ST_ENDED] = 1.0
                st[ST_T] = n
                st[ST_WLEFT] = C[C_W]
        else:
            qw = s[0]
            r_a = -C[C_LA] * accuracy_sample(s[1] / qw, s[2] / qw, s[3] / qw, s[4], s[5], s[6],
                                             GOAL[i, 0], GOAL[i, 1], C[C_OS])
            st[ST_WLEFT] -= 1.0
            if st[ST_WLEFT] <= 0.0:
                done = True
        REW[i, 0] = r_d
        REW[i, 1] = r_a
        REW[i, 2] = r_e
        DONE[i] = done
        for m in range(6):
            UPREV[i, m] = u[m]
            APREV[i, m] = _clip(A[i, m], -1.0, 1.0)
        write_obs(s, GOAL[i], APREV[i], st, START_R[i], C, OBS[i])
