"""Agonist/antagonist pairing and pulse-step shape of the motor commands; pulling directions.

Per saccade, with delta_m(k) = u_m(k) - u_hold_m (motor angle minus the start's pretension, rad):

* **pulse** of motor m: the signed extreme of delta_m over the saccade's commands k < T;
  **step**: delta_m of the last command (the post-saccadic hold);
* **role**: ``"agonist"`` if the pulse is > 0 (the motor winds up: pulls), ``"antagonist"`` if
  < 0 (relaxes), ``"held"`` if |pulse| is below ``rel_threshold`` of the largest |pulse| of the
  saccade or below ``abs_threshold`` rad;
* **pulse duration**: (last - first + 1) dt over the commands with |delta - step| at least half
  of |pulse - step| (full width at half height of the pulse above the step), compared with the
  saccade duration T dt (the paper: "pulse durations match the saccade durations").

:func:`pairing_by_direction` groups saccades by direction (rounded to 45 deg, labels R, RU, U,
...) and reports the majority role of each motor and whether each antagonist pair (MR-LR,
IR-SR, IO-SO) acted reciprocally (one agonist, the other antagonist).

:func:`pulling_directions` is the paper's Fig. 16: each motor in turn +0.1 rad from the
pretension at primary position, the others held, plant rolled out 100 ms; the normalised
rotation vector reached is that cable's pulling direction.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

import numpy as np

from eye_gym.params import ANTAGONIST_PAIRS, CABLES

ROLES = ("agonist", "antagonist", "held")


def pulse_step(commands: np.ndarray, u_hold: np.ndarray, T: int, dt_ms: float,
               rel_threshold: float = 0.25, abs_threshold: float = 0.005) -> list[dict]:
    """Pulse-step description per motor (module docstring) of one saccade's commands.

    Args:
        commands: (n, 6) motor angles (rad), row k = u_k.
        u_hold: (6,) pretension held before the saccade (rad).
        T: saccade end (samples); the pulse is sought over commands 0..T-1.
        dt_ms: control period (ms).
    """
    U = np.asarray(commands, float)
    if U.ndim != 2 or U.shape[1] != 6 or len(U) < 1:
        raise ValueError(f"commands must be (n, 6), got {U.shape}")
    delta = U - np.asarray(u_hold, float)[None]
    T = int(min(max(T, 1), len(U)))
    pulse_part = delta[:T]
    k_ext = np.argmax(np.abs(pulse_part), axis=0)
    pulse = pulse_part[k_ext, np.arange(6)]
    step = delta[-1]
    biggest = float(np.max(np.abs(pulse)))
    out = []
    for m in range(6):
        if abs(pulse[m]) < max(abs_threshold, rel_threshold * biggest):
            role = "held"
        else:
            role = "agonist" if pulse[m] > 0 else "antagonist"
        height = abs(pulse[m] - step[m])
        if height > 1e-12:
            above = np.flatnonzero(np.abs(delta[:, m] - step[m]) >= 0.5 * height)
            pulse_ms = float((above[-1] - above[0] + 1) * dt_ms)
        else:
            pulse_ms = 0.0
        out.append({"motor": CABLES[m], "role": role, "pulse_rad": float(pulse[m]),
                    "step_rad": float(step[m]), "pulse_duration_ms": pulse_ms,
                    "pulse_over_saccade_duration": pulse_ms / (T * dt_ms),
                    "pulse_over_step": float(pulse[m] / step[m]) if abs(step[m]) > 1e-9
                    else float("nan")})
    return out


def direction_label(direction_deg: float) -> str:
    names = ("R", "RU", "U", "LU", "L", "LD", "D", "RD")
    return names[int(np.round((direction_deg % 360.0) / 45.0)) % 8]


def reciprocal_pairs(roles: Sequence[str]) -> dict[str, bool]:
    """Per antagonist pair "MR-LR" etc.: True when one motor is agonist and the other
    antagonist."""
    out = {}
    for i, j in ANTAGONIST_PAIRS:
        out[f"{CABLES[i]}-{CABLES[j]}"] = {roles[i], roles[j]} == {"agonist", "antagonist"}
    return out


def pairing_by_direction(directions_deg: Sequence[float],
                         pulses: Sequence[list[dict]]) -> list[dict]:
    """One row per direction label: majority role per motor, the agonists / antagonists,
    reciprocity of each pair, and the mean pulse-step shape of the active motors."""
    if len(directions_deg) != len(pulses):
        raise ValueError("one direction per saccade is needed")
    groups: dict[str, list[int]] = {}
    for i, d in enumerate(directions_deg):
        groups.setdefault(direction_label(d), []).append(i)
    order = ("R", "RU", "U", "LU", "L", "LD", "D", "RD")
    rows = []
    for lab in order:
        if lab not in groups:
            continue
        idx = groups[lab]
        roles = []
        for m in range(6):
            c = Counter(pulses[i][m]["role"] for i in idx)
            roles.append(c.most_common(1)[0][0])
        active = [(i, m) for i in idx for m in range(6) if pulses[i][m]["role"] != "held"]
        ratio = [pulses[i][m]["pulse_over_saccade_duration"] for i, m in active]
        p_over_s = [pulses[i][m]["pulse_over_step"] for i, m in active
                    if np.isfinite(pulses[i][m]["pulse_over_step"])]
        consistency = float(np.mean([pulses[i][m]["role"] == roles[m]
                                     for i in idx for m in range(6)]))
        rows.append({
            "direction": lab, "n_saccades": len(idx),
            **{f"role_{CABLES[m]}": roles[m] for m in range(6)},
            "agonists": "+".join(CABLES[m] for m in range(6) if roles[m] == "agonist"),
            "antagonists": "+".join(CABLES[m] for m in range(6) if roles[m] == "antagonist"),
            **{f"reciprocal_{k}": v for k, v in reciprocal_pairs(roles).items()},
            "role_consistency": consistency,
            "mean_pulse_over_saccade_duration": float(np.mean(ratio)) if ratio else float("nan"),
            "median_pulse_over_step": float(np.median(p_over_s)) if p_over_s else float("nan"),
        })
    return rows


def pulling_directions(plant=None, delta_rad: float = 0.1, duration_ms: int = 100,
                       quat=(1.0, 0.0, 0.0, 0.0)) -> dict:
    """Fig. 16: normalised rotation vector after ``duration_ms`` of +``delta_rad`` on one motor
    (others at the pretension of ``quat``). Returns directions (6, 3), the raw rotation vectors
    reached (rad/2) and their angles (deg)."""
    from eye_gym.plant import EyePlant

    plant = EyePlant() if plant is None else plant
    u0 = plant.pretension(quat)
    n = max(1, int(round(duration_ms * 1e-3 / plant.dt)))
    reached = np.zeros((6, 3))
    for m in range(6):
        u = u0.copy()
        u[m] += delta_rad
        traj = plant.rollout(np.tile(u, (n, 1)), state=np.asarray(quat, float))
        reached[m] = traj.rotvec[-1]
    norms = np.linalg.norm(reached, axis=1, keepdims=True)
    return {"motors": list(CABLES), "directions": reached / np.where(norms > 0, norms, 1.0),
            "rotvec": reached, "angle_deg": np.degrees(2.0 * np.arctan(norms[:, 0])),
            "delta_rad": delta_rad, "duration_ms": duration_ms}
