"""The compiled env step shared by :class:`BioEyeEnv` (N = 1) and :class:`BioEyeVectorEnv`.

It maps actions to motor angles, advances the plant (:func:`eye_gym.plant.kernels.step`), applies
the saccade-end rule and the reward terms of :mod:`eye_gym.cost`, and writes the observation and
the info values, all in one call. Every per-eye quantity lives in one row of a workspace array
``WS`` (columns below) because numba's per-argument dispatch cost dominates a 1-eye step.
The plant's cable path (straight or wrapped, :attr:`eye_gym.params.PlantParams.cable_path`)
travels in the packed parameters; these kernels need no switch of their own.
"""

from __future__ import annotations

import math

import numpy as np

from eye_gym._jit import njit
from eye_gym.cost import (
    C_BETA,
    C_DT,
    C_F0,
    C_FRAC,
    C_LA,
    C_LD,
    C_LE,
    C_LF,
    C_MINPK,
    C_TMAX,
    C_W,
    C_WT,
    duration_cost,
    end_update,
    energy_sample,
    fixation_sample,
    window_accuracy,
)
from eye_gym.envs import layout as L
from eye_gym.envs.layout import OBS_SIZE, OMEGA_BOUND, OMEGA_OBS_SCALE, ROTVEC_BOUND
from eye_gym.noise import played_command
from eye_gym.plant.kernels import (
    _WRAP,
    FASTMATH,
    elastic_torque,
    elastic_torque_straight,
    elastic_torque_wrapped,
    step_straight,
    step_wrapped,
    tensions,
    tensions_straight,
    tensions_wrapped,
)

__all__ = ["OBS_SIZE", "OMEGA_OBS_SCALE", "ROTVEC_BOUND", "OMEGA_BOUND", "env_step_kernel",
           "env_step_kernel_randomized", "reset_row", "reset_randomized", "sense",
           "write_outputs", "action_to_command", "cost_vector", "step_error",
           "randomized_width"]

# observation offsets (numba freezes module globals at compile time), from the one layout
O_ROTVEC, O_OMEGA, O_GOAL = L.OBS["rotvec"].start, L.OBS["omega"].start, L.OBS["goal"].start
O_APREV, O_ENDED = L.OBS["prev_action"].start, L.OBS["saccade_ended"].start
O_WLEFT, O_PEAK = L.OBS["window_left"].start, L.OBS["peak_speed"].start
O_SPR, O_ELAPSED, O_START = (L.OBS["speed_to_peak"].start, L.OBS["elapsed"].start,
                             L.OBS["start_yz"].start)
ELAPSED_MAX = L.OBS_ENTRIES[[e.name for e in L.OBS_ENTRIES].index("elapsed")].high

# workspace columns: plant state, pretension, previous command/action, goal, start, status,
# reward terms, and the info block (rotvec, quat, omega, motor angles, tension)
W_S, W_UH, W_UPREV, W_APREV, W_GOAL, W_START = 0, 10, 16, 22, 28, 30
W_PEAK, W_ENDED, W_WLEFT, W_N, W_T = 33, 34, 35, 36, 37
W_REW = 38  # duration, accuracy, energy, fixation
W_INFO = 42  # the info block of eye_gym.envs.layout.INFO_ENTRIES
INFO_SIZE = L.INFO_SIZE
W_SIZE = W_INFO + INFO_SIZE
I_ROTVEC, I_QUAT, I_OMEGA = L.INFO["rotvec"].start, L.INFO["quat"].start, L.INFO["omega"].start
I_U, I_TEN = L.INFO["motor_angles"].start, L.INFO["tension"].start
I_TAU = L.INFO["elastic_torque"].start


def cost_vector(cost, dt_ms: float) -> np.ndarray:
    """The kernel's cost argument ``C``: :meth:`eye_gym.cost.CostParams.kernel_array`."""
    return cost.kernel_array(dt_ms)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _clip(x, lo, hi):
    return lo if x < lo else (hi if x > hi else x)


@njit(cache=True, fastmath=FASTMATH)
def action_to_command(a, u_hold, u_max, out):
    """a in [-1, 1] -> motor angle: 0 -> u_hold, -1 -> 0 rad, +1 -> u_max (piecewise linear)."""
    for m in range(6):
        x = _clip(a[m], -1.0, 1.0)
        if x >= 0.0:
            out[m] = u_hold[m] + x * (u_max - u_hold[m])
        else:
            out[m] = u_hold[m] + x * u_hold[m]


@njit(cache=True, fastmath=FASTMATH)
def write_outputs(w, u, C, obs):
    """Observation (float32 row) and info block of one eye from its workspace row ``w``."""
    qw = w[W_S] if w[W_S] != 0.0 else 1e-12  # r = q_vec / q_w does not depend on q's sign
    inf = W_INFO
    for j in range(3):
        r = w[W_S + 1 + j] / qw
        obs[O_ROTVEC + j] = _clip(r, -ROTVEC_BOUND, ROTVEC_BOUND)
        obs[O_OMEGA + j] = _clip(OMEGA_OBS_SCALE * w[W_S + 4 + j], -OMEGA_BOUND, OMEGA_BOUND)
        w[inf + I_ROTVEC + j] = r
        w[inf + I_OMEGA + j] = w[W_S + 4 + j]
    for j in range(4):
        w[inf + I_QUAT + j] = w[W_S + j]
    obs[O_GOAL] = w[W_GOAL]
    obs[O_GOAL + 1] = w[W_GOAL + 1]
    # the start as its two Listing coordinates: its torsion (~1e-4 after a saccade, 0 in every
    # drawn start) would be a near-constant entry that normalisation blows up
    obs[O_START] = w[W_START + 1]
    obs[O_START + 1] = w[W_START + 2]
    for m in range(6):
        obs[O_APREV + m] = w[W_APREV + m]
        w[inf + I_U + m] = u[m]
    obs[O_ENDED] = w[W_ENDED]
    obs[O_WLEFT] = w[W_WLEFT] / C[C_W]
    obs[O_PEAK] = _clip(OMEGA_OBS_SCALE * w[W_PEAK], 0.0, OMEGA_BOUND)
    # how far the speed is from the end rule's threshold (end_fraction of the peak)
    peak = w[W_PEAK]
    speed = math.sqrt(w[W_S + 4] ** 2 + w[W_S + 5] ** 2 + w[W_S + 6] ** 2)
    obs[O_SPR] = _clip(speed / peak, 0.0, 1.0) if peak > 0.0 else 0.0
    obs[O_ELAPSED] = _clip(w[W_N] / C[C_TMAX], 0.0, ELAPSED_MAX)


@njit(cache=True, fastmath=FASTMATH)
def env_step_kernel(P, integ, nsub, n_ms, u_max, C, A, WS, OBS, DONE, SKIP):
    """Step N eyes (rows of WS) of one plant (packed parameters ``P``, (N_PARAMS,)) with
    actions A (N, 6); rows with SKIP[i] are left untouched (the batched env resets them
    instead). With motor noise A is (N, 12): columns 6-11 hold the scaled draws ``s * eps`` of
    :mod:`eye_gym.noise`, overwritten by the played commands (in A, not an extra argument:
    numba's per-argument dispatch cost shows in a 1-eye step).

    Returns the index ``i >= 0`` of the first eye whose action is not finite (then nothing is
    stepped), ``-2 - i`` if eye ``i`` is the first whose integration diverged (its state is not
    finite after the step: the plant's divergence rule, :func:`eye_gym.plant.plant.state_diverged`;
    every eye is stepped), or -1."""
    if P[_WRAP] != 0.0:  # the cable path, chosen once per call (its own compiled kernels)
        return _env_step_of(step_wrapped, tensions_wrapped, elastic_torque_wrapped, P, integ,
                            nsub, n_ms, u_max, C, A, WS, OBS, DONE, SKIP)
    return _env_step_of(step_straight, tensions_straight, elastic_torque_straight, P, integ,
                        nsub, n_ms, u_max, C, A, WS, OBS, DONE, SKIP)


@njit(cache=True, fastmath=FASTMATH)
def env_step_kernel_randomized(P, integ, nsub, n_ms, u_max, C, A, WS, OBS, DONE, SKIP):
    """:func:`env_step_kernel` of a randomised env (:mod:`eye_gym.randomization`): eye ``i``
    plays its own plant ``P[i]`` (``P`` (N, N_PARAMS), one cable path for all rows; or
    (1, N_PARAMS) for every row) through its motor latency, and observes its sensor reading;
    both live in the columns of WS from :data:`W_SIZE` on (:data:`R_LAT` ...). The same
    arguments and returns otherwise."""
    if P[0, _WRAP] != 0.0:
        return _env_step_rows_of(step_wrapped, tensions_wrapped, elastic_torque_wrapped, P,
                                 integ, nsub, n_ms, u_max, C, A, WS, OBS, DONE, SKIP)
    return _env_step_rows_of(step_straight, tensions_straight, elastic_torque_straight, P,
                             integ, nsub, n_ms, u_max, C, A, WS, OBS, DONE, SKIP)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _first_bad_action(A, SKIP):
    """Index of the first stepped eye whose action is not finite, or -1."""
    for i in range(A.shape[0]):
        if SKIP[i]:
            continue
        for m in range(6):
            if not math.isfinite(A[i, m]):
                return i
    return -1


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _env_step_of(step, tensions, elastic_torque, P, integ, nsub, n_ms, u_max, C, A, WS, OBS,
                 DONE, SKIP):
    """:func:`env_step_kernel` with the plant's step, tensions and elastic torque of one cable
    path (:mod:`eye_gym.plant.kernels`): one plant ``P`` for every row."""
    bad = _first_bad_action(A, SKIP)
    if bad >= 0:
        return bad
    diverged = -1
    for i in range(WS.shape[0]):
        if SKIP[i]:
            continue
        finite = _eye_step_of(step, tensions, elastic_torque, P, integ, nsub, n_ms, u_max, C,
                              A[i], WS[i], OBS[i], DONE, i, False)
        if not finite and diverged < 0:
            diverged = i
    return -1 if diverged < 0 else -2 - diverged


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _env_step_rows_of(step, tensions, elastic_torque, P, integ, nsub, n_ms, u_max, C, A, WS,
                      OBS, DONE, SKIP):
    """:func:`env_step_kernel_randomized` of one cable path: row ``i`` plays ``P[i]``."""
    bad = _first_bad_action(A, SKIP)
    if bad >= 0:
        return bad
    diverged = -1
    one = P.shape[0] == 1
    for i in range(WS.shape[0]):
        if SKIP[i]:
            continue
        finite = _eye_step_of(step, tensions, elastic_torque, P[0] if one else P[i], integ,
                              nsub, n_ms, u_max, C, A[i], WS[i], OBS[i], DONE, i, True)
        if not finite and diverged < 0:
            diverged = i
    return -1 if diverged < 0 else -2 - diverged


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _eye_step_of(step, tensions, elastic_torque, P, integ, nsub, n_ms, u_max, C, a, w, obs,
                 DONE, i, randomized):
    """One control step of eye ``i`` (workspace row ``w``, action row ``a``, observation row
    ``obs``) on the plant ``P``: the command, the physics, the reward terms, the observation.
    ``randomized`` (a constant of each caller) adds the latency and the sensor of
    :func:`env_step_kernel_randomized`. Returns whether the state is finite."""
    s = w[W_S:W_S + 10]
    u = w[W_INFO + I_U:W_INFO + I_U + 6]
    action_to_command(a, w[W_UH:W_UH + 6], u_max, u)
    up = u
    if a.shape[0] > 6:  # motor noise (eye_gym.noise): the plant plays u~, J_E prices u
        up = a[6:12]
        played_command(u, w[W_UH:W_UH + 6], up, u_max)
    if randomized:  # the plant plays the command issued R_LAT physics steps ago
        up = _delayed_steps(step, P, integ, nsub, n_ms, s, up, w)
    else:
        for _ in range(n_ms):
            step(P, integ, nsub, s, up)
    finite = True
    for j in range(7):
        if not math.isfinite(s[j]):
            finite = False
            break
    tensions(P, s, up, w[W_INFO + I_TEN:W_INFO + I_TEN + 6])
    it = W_INFO + I_TAU
    w[it], w[it + 1], w[it + 2] = elastic_torque(P, s[0], s[1], s[2], s[3], up)
    n = w[W_N] + 1.0
    w[W_N] = n
    r_e = -C[C_LE] * energy_sample(u, w[W_UPREV:W_UPREV + 6])
    r_d = 0.0
    r_a = 0.0
    r_f = 0.0
    done = False
    if w[W_ENDED] == 0.0:
        speed = math.sqrt(s[4] * s[4] + s[5] * s[5] + s[6] * s[6])
        peak, ended = end_update(speed, w[W_PEAK], C[C_MINPK], C[C_FRAC])
        w[W_PEAK] = peak
        dt = C[C_DT]
        r_d = -C[C_LD] * (duration_cost(n * dt, C[C_BETA])
                          - duration_cost((n - 1.0) * dt, C[C_BETA]))
        if ended or n >= C[C_TMAX]:
            w[W_ENDED] = 1.0
            w[W_T] = n
            w[W_WLEFT] = C[C_W]
    else:
        qw = s[0]
        r_a = -C[C_LA] * window_accuracy(s[1] / qw, s[2] / qw, s[3] / qw, s[4], s[5], s[6],
                                         w[W_GOAL], w[W_GOAL + 1], C)
        if C[C_LF] > 0.0:  # J_F on this sample's tensions and torque (computed above)
            it = W_INFO + I_TAU
            r_f = -C[C_LF] * fixation_sample(w[W_INFO + I_TEN:W_INFO + I_TEN + 6], C[C_F0],
                                             w[it], w[it + 1], w[it + 2], C[C_WT])
        w[W_WLEFT] -= 1.0
        if w[W_WLEFT] <= 0.0:
            done = True
    w[W_REW] = r_d
    w[W_REW + 1] = r_a
    w[W_REW + 2] = r_e
    w[W_REW + 3] = r_f
    DONE[i] = done
    for m in range(6):
        w[W_UPREV + m] = u[m]
        w[W_APREV + m] = _clip(a[m], -1.0, 1.0)
    write_outputs(w, u, C, obs)
    if randomized:
        sense(w, obs)
    return finite


# -- randomised rows (eye_gym.randomization): columns of WS from W_SIZE on ---------------------
R_LAT = W_SIZE  # motor latency of the episode (physics steps)
R_LPOS = W_SIZE + 1  # next write slot of the command ring
R_LCAP = W_SIZE + 2  # slots of the command ring (the env's largest latency + 1)
R_DELAY = W_SIZE + 3  # observation delay of the episode (control steps)
R_DPOS = W_SIZE + 4  # next write slot of the reading ring
R_SD_R = W_SIZE + 5  # SD of the rotation-vector reading (rad/2)
R_SD_W = W_SIZE + 6  # SD of the angular-velocity reading (observation units)
R_EPS = W_SIZE + 7  # (6) this step's standard normal draws of the reading (rotvec, omega)
R_HELD = W_SIZE + 13  # (6) the command the plant holds (the delayed one)
R_RING = W_SIZE + 19  # command ring (6 per slot, R_LCAP slots), then the reading ring


def randomized_width(max_latency_steps: int, max_delay_steps: int) -> int:
    """Columns of a randomised env's workspace row (:data:`W_SIZE` + the randomisation's):
    room for a command ring of ``max_latency_steps + 1`` slots and a reading ring of
    ``max_delay_steps + 1`` slots."""
    return R_RING + 6 * (max_latency_steps + 1) + 6 * (max_delay_steps + 1)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _delayed_steps(step, P, integ, nsub, n_ms, s, up, w):
    """``n_ms`` physics steps of a row whose plant plays each command ``L = w[R_LAT]`` physics
    steps after it was issued (``up``, held this control period): a ring of the last L + 1
    physics steps' commands, filled with the episode's held command at its start
    (:func:`reset_randomized`); with L = 0 its one slot is the command itself. One call of
    ``step`` for every latency, so the plant's arithmetic does not depend on it. Returns the
    command the plant holds at the end (a view of the row)."""
    held = w[R_HELD:R_HELD + 6]
    slots = int(w[R_LAT]) + 1
    for _ in range(n_ms):
        pos = int(w[R_LPOS])
        b = R_RING + 6 * pos
        for m in range(6):
            w[b + m] = up[m]
        # the slot after this one was written L steps ago (or holds the start's command)
        nxt = pos + 1 if pos + 1 < slots else 0
        r = R_RING + 6 * nxt
        for m in range(6):
            held[m] = w[r + m]
        w[R_LPOS] = nxt
        step(P, integ, nsub, s, held)
    return held


@njit(cache=True, fastmath=FASTMATH)
def sense(w, obs):
    """The sensor of a randomised row: this step's reading (true rotation vector and scaled
    angular velocity plus SD x the draws in ``R_EPS``) enters the reading ring, and the
    observation's rotvec and omega entries show the reading of ``w[R_DELAY]`` control steps
    ago (clipped to their bounds). Every other entry stays the true one."""
    slots = int(w[R_DELAY]) + 1
    base = R_RING + 6 * int(w[R_LCAP])
    pos = int(w[R_DPOS])
    b = base + 6 * pos
    inf = W_INFO
    for j in range(3):
        w[b + j] = w[inf + I_ROTVEC + j] + w[R_SD_R] * w[R_EPS + j]
        w[b + 3 + j] = OMEGA_OBS_SCALE * w[inf + I_OMEGA + j] + w[R_SD_W] * w[R_EPS + 3 + j]
    nxt = pos + 1 if pos + 1 < slots else 0
    r = base + 6 * nxt
    for j in range(3):
        obs[O_ROTVEC + j] = _clip(w[r + j], -ROTVEC_BOUND, ROTVEC_BOUND)
        obs[O_OMEGA + j] = _clip(w[r + 3 + j], -OMEGA_BOUND, OMEGA_BOUND)
    w[R_DPOS] = nxt


@njit(cache=True, fastmath=FASTMATH)
def reset_randomized(w, obs):
    """The randomised columns of a row just reset by :func:`reset_row` (latency, delay, SDs
    and draws already set): the command ring and the held command filled with the episode's
    held command ``W_UH``, and the reading ring with the first reading (the observation)."""
    for k in range(int(w[R_LCAP])):
        for m in range(6):
            w[R_RING + 6 * k + m] = w[W_UH + m]
    for m in range(6):
        w[R_HELD + m] = w[W_UH + m]
    w[R_LPOS] = 0.0
    # the first reading enters slot 0 and is copied to every slot (the eye was at rest)
    w[R_DPOS] = 0.0
    sense(w, obs)
    slots = int(w[R_DELAY]) + 1
    base = R_RING + 6 * int(w[R_LCAP])
    for k in range(1, slots):
        for j in range(6):
            w[base + 6 * k + j] = w[base + j]
    for j in range(3):
        obs[O_ROTVEC + j] = _clip(w[base + j], -ROTVEC_BOUND, ROTVEC_BOUND)
        obs[O_OMEGA + j] = _clip(w[base + 3 + j], -OMEGA_BOUND, OMEGA_BOUND)
    w[R_DPOS] = 1.0 if slots > 1 else 0.0


def step_error(code: int, plant, actions: np.ndarray, batched: bool) -> Exception:
    """The error of a failed :func:`env_step_kernel` call (``code`` != -1) of an env whose
    actions were ``actions``: a ``ValueError`` naming the non-finite action, or the plant's
    :class:`~eye_gym.plant.plant.IntegrationDivergedError` naming the eye and the parameters
    (``plant``: the env's :class:`~eye_gym.plant.EyePlant`, or a list of one per eye)."""
    from eye_gym.plant.plant import IntegrationDivergedError, divergence_hint

    if code >= 0:
        if batched:
            return ValueError(f"actions of eye {code} contain NaN or inf: "
                              f"{actions[code].tolist()}")
        return ValueError(f"action contains NaN or inf: {actions.tolist()}")
    eye = f" of eye {-2 - code}" if batched else ""
    if isinstance(plant, list):
        plant = plant[-2 - code]
    return IntegrationDivergedError(
        f"step: the integration{eye} diverged (non-finite state); "
        f"{divergence_hint(plant.params)}; the episode cannot go on: call reset()")


@njit(cache=True, fastmath=FASTMATH)
def reset_row(P, w, quat, u_hold, goal_yz, start_r, C, obs):
    """Put one eye at rest at ``quat`` holding ``u_hold``; fills its observation and info."""
    for j in range(W_SIZE):
        w[j] = 0.0
    for j in range(4):
        w[W_S + j] = quat[j]
    for m in range(6):
        w[W_UH + m] = u_hold[m]
        w[W_UPREV + m] = u_hold[m]
    w[W_GOAL] = goal_yz[0]
    w[W_GOAL + 1] = goal_yz[1]
    for j in range(3):
        w[W_START + j] = start_r[j]
    u = w[W_INFO + I_U:W_INFO + I_U + 6]
    for m in range(6):
        u[m] = u_hold[m]
    tensions(P, w[W_S:W_S + 10], u, w[W_INFO + I_TEN:W_INFO + I_TEN + 6])
    it = W_INFO + I_TAU
    w[it], w[it + 1], w[it + 2] = elastic_torque(P, quat[0], quat[1], quat[2], quat[3], u)
    write_outputs(w, u, C, obs)
