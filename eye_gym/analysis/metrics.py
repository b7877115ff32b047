"""Per-saccade measures.

Definitions (inputs as in :func:`saccade_metrics`; sample n = 0 is the start, sample n >= 1 the
state after command n - 1, at time n dt):

* **end sample T**: :func:`eye_gym.cost.saccade_end` (the paper's 10%-of-peak rule, capped at
  T_max); **duration** = T dt (ms). ``ended`` is False when the rule never fired (T = T_max).
* **amplitude**: angle (deg) between the start gaze and the gaze at the end sample T (the
  movement actually made; the main sequence uses it). **target amplitude**: angle between the
  start gaze and the goal gaze (used for amplitude bins and the relative error).
* **absolute error**: angle (deg) between the gaze at T and the goal gaze; **relative error** =
  absolute error / target amplitude. ``final_error_deg`` is the same at the last sample (the
  env's ``info["gaze_error_deg"]``).
* **peak velocity**: max eye speed |omega| (deg/s) over samples 1..T.
* **component velocities**: v = 2 d r / dt (deg/s; r the rotation vector in rad/2, finite
  differences between samples), which equals the angular velocity for small angles. A saccade
  whose rotation vector moves along a straight line has proportional y and z components.
* **straightness** (the paper's horizontal-vertical velocity correlation, Table IV): Pearson
  correlation of v_y and v_z over the saccade (samples 0..T), each signed along its net
  displacement, so a straight saccade scores +1 whatever its direction. Only for **oblique**
  saccades: both displacement components at least tan(15 deg) of the larger one; NaN otherwise.
* **acceleration time**: time (ms) of the peak speed; **skewness** = acceleration time /
  duration (0.5 symmetric, < 0.5 positively skewed profiles as in humans).
* **torsion**: 2 atan(r_x) (deg), the lab-frame cyclotorsion (Listing's-plane torsion needs the
  fitted plane of a whole set: :mod:`eye_gym.analysis.listing`).
"""

from __future__ import annotations

import numpy as np

from eye_gym import rotations as rot
from eye_gym.cost import CostParams, get_cost, saccade_end

OBLIQUE_MIN_RATIO = float(np.tan(np.radians(15.0)))
"""A saccade is oblique when its smaller displacement component is at least this fraction of
its larger one (its direction is more than 15 deg from the horizontal and vertical axes)."""

RAD2DEG = 180.0 / np.pi


def with_start(start: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Prepend the start sample to per-step rows."""
    return np.concatenate([np.asarray(start, float)[None], np.asarray(rows, float)], axis=0)


def component_velocity_deg_s(rotvec_with_start: np.ndarray, dt_ms: float) -> np.ndarray:
    """v = 2 dr/dt (deg/s), (n, 3) for n + 1 samples: row i is the velocity between sample i and
    sample i + 1."""
    r = np.asarray(rotvec_with_start, float)
    return 2.0 * np.diff(r, axis=0) / (dt_ms * 1e-3) * RAD2DEG


def velocity_correlation(v_y: np.ndarray, v_z: np.ndarray, d_y: float, d_z: float) -> float:
    """Pearson correlation of two component velocity profiles, each signed along its net
    displacement (d_y, d_z); NaN when either profile is constant."""
    a = np.asarray(v_y, float) * (1.0 if d_y >= 0 else -1.0)
    b = np.asarray(v_z, float) * (1.0 if d_z >= 0 else -1.0)
    if len(a) < 2 or np.std(a) <= 1e-12 * (1 + np.max(np.abs(a))) or \
            np.std(b) <= 1e-12 * (1 + np.max(np.abs(b))):
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def is_oblique(d_y: float, d_z: float, min_ratio: float = OBLIQUE_MIN_RATIO) -> bool:
    big = max(abs(d_y), abs(d_z))
    return bool(big > 0 and min(abs(d_y), abs(d_z)) >= min_ratio * big)


def saccade_metrics(start_quat: np.ndarray, quat: np.ndarray, omega: np.ndarray,
                    goal_azel, dt_ms: float, cost: CostParams | str | dict | None = None,
                    T: int | None = None) -> dict:
    """Per-saccade measures (module docstring) of one trajectory.

    Args:
        start_quat: (4,) orientation at rest before the first command.
        quat: (n, 4) orientation after each command (eye -> head, w >= 0).
        omega: (n, 3) angular velocity (rad/s, eye frame) after each command.
        goal_azel: goal (azimuth, elevation) deg.
        dt_ms: control period (ms).
        cost: cost parameters (the saccade-end rule's fraction, guard and T_max).
        T: end sample; None applies :func:`eye_gym.cost.saccade_end`.

    Returns:
        a flat dict of floats / ints / bools (JSON- and CSV-ready).
    """
    quat = np.asarray(quat, float)
    omega = np.asarray(omega, float)
    if quat.ndim != 2 or quat.shape[1] != 4 or omega.shape != (len(quat), 3) or len(quat) < 1:
        raise ValueError(f"quat must be (n, 4) and omega (n, 3); got {quat.shape}, {omega.shape}")
    if dt_ms <= 0:
        raise ValueError(f"dt_ms must be positive, got {dt_ms}")
    cost = get_cost(cost)
    speed = np.linalg.norm(omega, axis=1)
    if T is None:
        T = saccade_end(speed, dt_ms, cost)
    T = int(min(max(T, 1), len(quat)))
    ended = bool(T < cost.t_max_steps(dt_ms))

    q_all = with_start(rot.quat_canonical(start_quat), quat)  # sample n = row n
    r_all = rot.quat_to_rotvec(q_all)
    g_start = rot.gaze_direction(q_all[0])
    g_end = rot.gaze_direction(q_all[T])
    g_last = rot.gaze_direction(q_all[-1])
    g_goal = rot.azel_to_gaze(*np.asarray(goal_azel, float))
    target_amp = float(rot.angle_between_deg(g_start, g_goal))
    amp = float(rot.angle_between_deg(g_start, g_end))
    err = float(rot.angle_between_deg(g_end, g_goal))
    err_last = float(rot.angle_between_deg(g_last, g_goal))

    sp = speed[:T] * RAD2DEG  # samples 1..T
    k_peak = int(np.argmax(sp))
    peak = float(sp[k_peak])
    accel_ms = (k_peak + 1) * dt_ms
    duration = T * dt_ms

    # direction of the intended movement in the tangent (azimuth, elevation) plane
    az0, el0 = rot.gaze_to_azel(g_start)
    d_az = float(goal_azel[0] - az0)
    d_el = float(goal_azel[1] - el0)
    direction = float(np.degrees(np.arctan2(d_el, d_az)) % 360.0)
    # displacement of the rotation vector towards the goal (rightward = -r_z, up = -r_y)
    r_goal = rot.listing_rotvec(*goal_azel)
    d_r = r_goal - r_all[0]
    oblique = is_oblique(d_r[1], d_r[2])
    v = component_velocity_deg_s(r_all[: T + 1], dt_ms)
    straight = velocity_correlation(v[:, 1], v[:, 2], d_r[1], d_r[2]) if oblique else float("nan")

    tors = rot.rotvec_to_deg(r_all[:, 0])
    return {
        "T": T,
        "ended": ended,
        "duration_ms": float(duration),
        "amplitude_deg": amp,
        "target_amplitude_deg": target_amp,
        "direction_deg": direction,
        "peak_velocity_deg_s": peak,
        "abs_error_deg": err,
        "rel_error": err / target_amp if target_amp > 0 else float("nan"),
        "final_error_deg": err_last,
        "oblique": oblique,
        "straightness": straight,
        "accel_time_ms": float(accel_ms),
        "skewness": float(accel_ms / duration),
        "torsion_max_deg": float(np.max(np.abs(tors[: T + 1]))),
        "torsion_end_deg": float(tors[T]),
    }
