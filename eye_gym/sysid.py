"""System identification: fit :class:`~eye_gym.params.PlantParams` to recorded (command,
orientation) trajectories of the eye (issue 22, item 5; method and results in ``docs/sysid.md``).

A *recording* (:class:`Recording`, files by :func:`load_recording` / :func:`save_recording`) is a
log of the six motor angles and the eye's orientation on the plant's 1-ms grid. The fit
(:func:`fit_plant`) is a least-squares problem on the orientation error,

    min_theta  sum_n |2 vec(q_meas,n^-1 * q_n(theta))|^2      (rad^2; the small-angle error),

solved by Levenberg-Marquardt (Gauss-Newton with Marquardt's damping) with the exact Jacobian
of the RK4 plant, assembled from the discrete adjoint
(:func:`eye_gym.plant.adjoint.rollout_jacobian`; the parameter VJP is
:func:`~eye_gym.plant.adjoint.param_vjp`). The log is cut into segments (300 ms by default),
each integrated from its own initial state (orientation and angular velocity), which is
estimated with the parameters: velocities are not measured, and a short segment keeps the
problem close to linear where one long rollout would not be. The dead-zone thresholds make the
dynamics non-smooth (the torque jumps to 0 where every |omega_i| and |tau_i| is below them; the
derivative with respect to a threshold is 0 wherever it exists), so they are fitted apart by a
1-D search each (a grid, then golden-section) on each recording's *free run* (one rollout from
its first estimated state: a segment's own start could absorb where the eye stuck), alternating
with the smooth fit.

Identifiability (``docs/sysid.md``): scaling inertia, damping, cable constant and the dead
zone's torque threshold by one factor c leaves every trajectory unchanged (the torque is linear
in k, and I omega' = tau - D omega - omega x I omega scales as a whole), so orientation data
determine I/k, D/k, tau_dz/k, the spindle radius r and omega_dz but not k itself. The fit holds
one quantity at its ``initial`` value (``anchor``, default ``"cable_k"``); a measured cable
tension, a known inertia or a torque sensor would fix the scale.
"""

from __future__ import annotations

import argparse
import json
import math
import operator
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from eye_gym import rotations as rot
from eye_gym.checks import real_arg
from eye_gym.params import CABLES, DEFAULT_PARAMS, U_MAX, PlantParams
from eye_gym.plant import EyePlant
from eye_gym.plant import kernels as K
from eye_gym.plant.adjoint import N_PARAM_SLOTS, check_integrator, rollout_jacobian
from eye_gym.plant.plant import check_commands

# --- the recording ---------------------------------------------------------------------------

COMMAND_COLUMNS: tuple[str, ...] = tuple(f"u_{c}" for c in CABLES)
"""CSV columns of the six motor angles (rad), cable order IR, MR, SR, LR, IO, SO."""
QUAT_COLUMNS: tuple[str, ...] = ("q_w", "q_x", "q_y", "q_z")
"""CSV columns of the orientation quaternion (eye -> head, scalar first): the canonical form."""
ROTVEC_COLUMNS: tuple[str, ...] = ("r_x", "r_y", "r_z")
"""CSV columns of the alternative orientation: the package's rotation vector tan(rho/2) n
("rad/2", :func:`eye_gym.rotations.quat_to_rotvec`; not the angle-axis vector rho n)."""
TIME_COLUMNS: dict[str, float] = {"time_s": 1.0, "time_ms": 1e-3}
"""The time column (one of them) and its unit in s."""

MOTOR_ANGLE_MAX_RAD: float = 4.0 * math.pi
"""Largest motor angle a recording may hold (two turns of the spindle; ORIENT's motors span
[0, 4] rad). Larger values are taken for a unit error (degrees) and refused."""
QUAT_NORM_TOL: float = 0.01
"""A recorded quaternion's norm may differ from 1 by this much (it is then normalised)."""
TIME_JITTER: float = 0.1
"""A time stamp may lie this fraction of the log's period from its grid point."""


@dataclass(frozen=True)
class Recording:
    """A log of the eye on the plant's time grid.

    Row i is time ``t0 + i dt``: ``commands[i]`` (rad, IR..SO) is the motor command held over
    ``[t_i, t_i + dt)``, ``quat[i]`` the orientation measured at ``t_i`` (before that command
    acts), a unit quaternion (w, x, y, z) or NaN where row i has no measurement (a log slower
    than the grid, a dropped sample). The model's state after command row i is compared with
    ``quat[i + 1]``.

    Attributes:
        commands: (T, 6) rad.
        quat: (T, 4); rows of NaN are not observed.
        dt: grid step (s), the plant's ``PlantParams.dt``.
        t0: time of row 0 (s).
        source: where it came from (a path, or ``"simulated"``).
    """

    commands: np.ndarray
    quat: np.ndarray
    dt: float = 1e-3
    t0: float = 0.0
    source: str = ""

    def __post_init__(self) -> None:
        u = check_commands(self.commands, 2, "Recording.commands")
        q = np.array(self.quat, dtype=float)
        if q.shape != (len(u), 4):
            raise ValueError(f"Recording.quat must have shape ({len(u)}, 4) (one row per "
                             f"command row), got {q.shape}")
        seen = np.all(np.isfinite(q), axis=1)
        partial = np.any(np.isfinite(q), axis=1) & ~seen
        if partial.any():
            i = int(np.flatnonzero(partial)[0])
            raise ValueError(f"Recording.quat row {i} is partly NaN ({q[i].tolist()}): a row "
                             f"is either a whole quaternion or all NaN (not observed)")
        n = np.linalg.norm(q[seen], axis=1)
        bad = np.abs(n - 1.0) > QUAT_NORM_TOL
        if bad.any():
            i = int(np.flatnonzero(seen)[np.flatnonzero(bad)[0]])
            raise ValueError(
                f"Recording.quat row {i} has norm {n[bad][0]:.6g}: orientations must be unit "
                f"quaternions (w, x, y, z) within {QUAT_NORM_TOL:g} (a rotation vector belongs "
                f"in the r_x, r_y, r_z columns)")
        q[seen] /= n[:, None]
        real_arg("Recording.dt", self.dt, "in (0, 0.01] s", lambda v: 0 < v <= 0.01)
        real_arg("Recording.t0", self.t0, "finite (s)", lambda v: True)
        u = u.copy()
        u.setflags(write=False)
        q.setflags(write=False)
        object.__setattr__(self, "commands", u)
        object.__setattr__(self, "quat", q)
        object.__setattr__(self, "dt", float(self.dt))
        object.__setattr__(self, "t0", float(self.t0))

    @property
    def observed(self) -> np.ndarray:
        """(T,) bool: rows with a measured orientation."""
        return np.all(np.isfinite(self.quat), axis=1)

    @property
    def time(self) -> np.ndarray:
        """(T,) s."""
        return self.t0 + self.dt * np.arange(len(self))

    def __len__(self) -> int:
        return len(self.commands)


def _read_table(path: Path) -> tuple[dict[str, np.ndarray], str]:
    """Named columns of a CSV (header row, comma separated) or the arrays of an NPZ."""
    suffix = path.suffix.lower()
    if suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: np.asarray(z[k]) for k in z.files}
        except (OSError, ValueError, EOFError) as e:
            raise ValueError(f"recording {path}: not a readable .npz ({e})") from None
        cols: dict[str, np.ndarray] = {}
        for key, names in (("u", COMMAND_COLUMNS), ("q", QUAT_COLUMNS), ("r", ROTVEC_COLUMNS)):
            if key in arrays:
                a = np.asarray(arrays.pop(key))
                if a.ndim != 2 or a.shape[1] != len(names):
                    raise ValueError(f"recording {path}: array {key!r} must have shape "
                                     f"(N, {len(names)}), got {a.shape}")
                cols.update({n: a[:, j] for j, n in enumerate(names)})
        for k, a in arrays.items():
            if k in TIME_COLUMNS:
                cols[k] = np.ravel(a)
        return cols, "npz"
    if suffix != ".csv":
        raise ValueError(f"recording {path}: unknown format {path.suffix!r}; use .csv or .npz")
    try:
        with open(path, encoding="utf-8") as f:
            header = f.readline()
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"recording {path}: cannot read ({e})") from None
    names = [h.strip() for h in header.strip().split(",")]
    if not header.strip() or not any(n in TIME_COLUMNS for n in names):
        raise ValueError(f"recording {path}: the first line must be a header naming the columns "
                         f"(time_s or time_ms, {', '.join(COMMAND_COLUMNS)}, then "
                         f"{', '.join(QUAT_COLUMNS)} or {', '.join(ROTVEC_COLUMNS)}); got "
                         f"{header.strip()[:120]!r}")
    if len(set(names)) != len(names):
        raise ValueError(f"recording {path}: repeated column names in the header {names}")
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=float)
    except ValueError as e:
        raise ValueError(f"recording {path}: {e} (every row after the header must hold "
                         f"{len(names)} numbers; NaN marks a missing orientation)") from None
    if data.shape[1] != len(names):
        raise ValueError(f"recording {path}: {data.shape[1]} columns of numbers, the header "
                         f"names {len(names)}")
    return {n: data[:, j] for j, n in enumerate(names)}, "csv"


def _grid(t: np.ndarray, dt: float, where: str) -> tuple[int, int]:
    """The log's period as a whole multiple (n, 1) or divisor (1, m) of the grid step ``dt``;
    every time stamp within :data:`TIME_JITTER` periods of its grid point."""
    if len(t) < 2:
        raise ValueError(f"{where}: needs at least 2 rows, got {len(t)}")
    d = np.diff(t)
    if not np.all(np.isfinite(t)) or np.any(d <= 0):
        i = int(np.flatnonzero(~np.isfinite(t[1:]) | (d <= 0))[0]) + 1
        raise ValueError(f"{where}: time must be finite and strictly increasing; row {i} has "
                         f"{t[i]!r} after {t[i - 1]!r}")
    period = float(np.median(d))
    ratio = period / dt
    n, m = round(ratio), round(1.0 / ratio)
    if n >= 1 and abs(ratio - n) <= 0.01 * n:
        n, m = n, 1
    elif m >= 1 and abs(1.0 / ratio - m) <= 0.01 * m:
        n, m = 1, m
    else:
        raise ValueError(f"{where}: sampling period {period * 1e3:.6g} ms is neither a whole "
                         f"multiple nor a whole divisor of the plant's step {dt * 1e3:g} ms; "
                         f"resample the log to such a rate")
    p = dt * n / m
    k = (t - t[0]) / p
    off = np.abs(k - np.round(k))
    gaps = np.diff(np.round(k)) != 1
    if off.max() > TIME_JITTER or gaps.any():
        i = int(np.argmax(off)) if off.max() > TIME_JITTER else int(np.flatnonzero(gaps)[0]) + 1
        raise ValueError(f"{where}: row {i} (t = {t[i]:.6g} s) is off the log's uniform grid "
                         f"of {p * 1e3:g} ms (jitter above {TIME_JITTER:g} of a period, or a "
                         f"gap: commands must be known for every step)")
    return n, m


def load_recording(path: str | Path, dt: float = 1e-3) -> Recording:
    """Read a recording (CSV or NPZ; the format is in ``docs/sysid.md``).

    CSV: a header row, then one row per sample: ``time_s`` (or ``time_ms``), the six motor
    angles ``u_IR, u_MR, u_SR, u_LR, u_IO, u_SO`` (rad), and the orientation, either the unit
    quaternion ``q_w, q_x, q_y, q_z`` (canonical; eye -> head, head frame x forward, y left,
    z up) or the rotation vector ``r_x, r_y, r_z`` = tan(rho/2) n (rad/2). Other columns are
    ignored. A missing orientation is NaN (the row's command is still used); a file without
    orientation columns is a command file (every row unobserved). NPZ: arrays ``time_s`` (or
    ``time_ms``) (N,), ``u`` (N, 6), and ``q`` (N, 4) or ``r`` (N, 3).

    Rates: the log's (uniform) period must be a whole multiple of ``dt`` (e.g. 2 ms: each
    command is held over 2 grid steps, every other orientation is observed) or a whole divisor
    (e.g. 0.5 ms: the commands of each grid step are averaged, the orientations at the grid
    points kept); time stamps may jitter by :data:`TIME_JITTER` of a period; gaps are refused.

    Raises:
        ValueError: a missing or unreadable file, missing columns, a unit that looks wrong,
            time that is not increasing or not on a uniform grid, bad quaternions; the message
            names the file, the row or column and what is allowed.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"recording {path}: no such file")
    dt = real_arg("dt", dt, "in (0, 0.01] s", lambda v: 0 < v <= 0.01)
    cols, _ = _read_table(path)
    where = f"recording {path}"
    tcols = [c for c in TIME_COLUMNS if c in cols]
    if len(tcols) != 1:
        raise ValueError(f"{where}: needs exactly one time column, time_s or time_ms; got "
                         f"{tcols or 'none'}")
    t = np.asarray(cols[tcols[0]], float) * TIME_COLUMNS[tcols[0]]
    missing = [c for c in COMMAND_COLUMNS if c not in cols]
    if missing:
        raise ValueError(f"{where}: missing motor-angle columns {missing} (rad, order "
                         f"{', '.join(COMMAND_COLUMNS)})")
    U = np.stack([np.asarray(cols[c], float) for c in COMMAND_COLUMNS], axis=1)
    has_q = all(c in cols for c in QUAT_COLUMNS)
    has_r = all(c in cols for c in ROTVEC_COLUMNS)
    if has_q and has_r:
        raise ValueError(f"{where}: holds both q_* and r_* orientation columns; keep one")
    if any(c in cols for c in QUAT_COLUMNS + ROTVEC_COLUMNS) and not (has_q or has_r):
        raise ValueError(f"{where}: incomplete orientation columns; give all of "
                         f"{', '.join(QUAT_COLUMNS)} or all of {', '.join(ROTVEC_COLUMNS)}")
    if has_q:
        Q = np.stack([np.asarray(cols[c], float) for c in QUAT_COLUMNS], axis=1)
    elif has_r:
        R = np.stack([np.asarray(cols[c], float) for c in ROTVEC_COLUMNS], axis=1)
        Q = np.full((len(R), 4), np.nan)
        ok = np.all(np.isfinite(R), axis=1)
        Q[ok] = rot.rotvec_to_quat(R[ok])
    else:
        Q = np.full((len(U), 4), np.nan)
    if not np.all(np.isfinite(U)):
        i = int(np.flatnonzero(~np.all(np.isfinite(U), axis=1))[0])
        raise ValueError(f"{where}: row {i} has a motor angle that is not a number "
                         f"({U[i].tolist()}); commands are needed for every row")
    big = np.abs(U).max()
    if big > MOTOR_ANGLE_MAX_RAD:
        raise ValueError(f"{where}: motor angles must be in rad (at most {MOTOR_ANGLE_MAX_RAD:.4g}"
                         f" in magnitude), got {big:.6g}: are they in degrees?")
    if tcols[0] == "time_s" and len(t) > 1 and np.median(np.diff(t)) >= 0.5:
        raise ValueError(f"{where}: time_s steps by {np.median(np.diff(t)):.6g} s: is the "
                         f"column in ms? Name it time_ms")
    n, m = _grid(t, dt, where)
    if n > 1:  # slower log: hold each command n steps, observe every n-th row
        U = np.repeat(U, n, axis=0)
        Qg = np.full((len(U), 4), np.nan)
        Qg[::n] = Q
        Q = Qg
    elif m > 1:  # faster log: average the commands of each step, keep the grid orientations
        T = len(U) // m
        U = U[:T * m].reshape(T, m, 6).mean(axis=1)
        Q = Q[:T * m:m]
    try:
        return Recording(U, Q, dt=dt, t0=float(t[0]), source=str(path))
    except ValueError as e:  # the file's rows: name it (row numbers are the grid's)
        raise ValueError(f"{where}: {e}") from None


def save_recording(path: str | Path, rec: Recording) -> Path:
    """Write ``rec`` as CSV or NPZ (by the suffix) in the canonical layout (``time_s``, the
    six ``u_*``, ``q_w .. q_z``; NaN for unobserved rows) that :func:`load_recording` reads."""
    from eye_gym.files import atomic_write, check_dangling

    path = Path(path)
    check_dangling(path, "path")
    if not isinstance(rec, Recording):
        raise TypeError(f"rec must be a Recording, got {type(rec).__name__}")
    if path.suffix.lower() == ".npz":
        path.parent.mkdir(parents=True, exist_ok=True)
        import io

        buf = io.BytesIO()
        np.savez_compressed(buf, time_s=rec.time, u=rec.commands, q=rec.quat)
        return atomic_write(path, buf.getvalue())
    if path.suffix.lower() != ".csv":
        raise ValueError(f"path {path}: use a .csv or .npz suffix")
    header = ",".join(("time_s", *COMMAND_COLUMNS, *QUAT_COLUMNS))
    rows = np.column_stack([rec.time, rec.commands, rec.quat])
    import io

    buf = io.StringIO()
    np.savetxt(buf, rows, delimiter=",", header=header, comments="", fmt="%.17g")
    return atomic_write(path, buf.getvalue())


def save_commands(path: str | Path, commands, dt: float = 1e-3) -> Path:
    """Write a command file (CSV: ``time_s`` and the six ``u_*`` columns, one row per ``dt``):
    an excitation to play on the robot (:func:`excitation_commands`)."""
    U = check_commands(commands)
    return save_recording(path, Recording(U, np.full((len(U), 4), np.nan), dt=dt))


# --- excitation and synthetic recordings -------------------------------------------------------

def excitation_commands(duration_ms: int = 20_000, seed: int = 0,
                        params: PlantParams | None = None, max_angle_deg: float = 25.0,
                        events_per_probe: int = 2, margin: float = 0.25) -> np.ndarray:
    """Motor commands (T, 6) rad at 1 ms for identification: random pulse-steps and
    dead-zone probes.

    * Pulse-steps: the NARX data generator's events (:func:`eye_gym.models.narx_data`'s
      ``_draw_event``: antagonist differentials, co-contraction, pulses with overshoot to the
      command bounds [0, 3] rad and slack cables; holds of 30-750 ms), at its 3-ms periods.
    * A probe after every ``events_per_probe`` events, for the dead zone (:func:`_probe`): the
      last step level held 1.5-2.5 s (the eye creeps to rest and sticks once every |omega_i| is
      below the threshold), then 5-6 slow ramps on the SR-IR or SO-IO differential, each
      raising the elastic torque by 3 torque thresholds over 300-500 ms (the torque rises
      through the threshold and the eye breaks away) and held 300-500 ms.

    Each event is simulated on ``params`` (default: the nominal plant) and on the same plant
    with its spindle radius times 1 - ``margin`` and 1 + ``margin`` (each from its own state),
    and redrawn with a smaller pulse if it would carry any of them beyond ``max_angle_deg``
    from primary: the robot's plant is known only roughly, and on a plant with larger spindles
    the same co-contraction can make the straight-cable eye unstable (with the nominal check
    alone, 20 s of excitation carried 4 of 6 plants perturbed by up to 25 % past 150 deg).
    """
    from eye_gym.models.narx_data import DIFFERENTIALS_RAD, _draw_event  # NARX's pulse-steps

    n_ms = operator.index(duration_ms)
    if n_ms < 100:
        raise ValueError(f"duration_ms must be >= 100, got {duration_ms}")
    plant = EyePlant(params)
    margin = real_arg("margin", margin, "in [0, 0.9]", lambda v: 0 <= v <= 0.9)
    r = plant.params.spindle_radius
    checks = [plant] + ([EyePlant(plant.params.replace(spindle_radius=r * f))
                         for f in (1 - margin, 1 + margin)] if margin > 0 else [])
    differential = DIFFERENTIALS_RAD[plant.params.cable_path]
    u0 = plant.pretension()
    rng = np.random.default_rng(seed)
    cos_max = math.cos(math.radians(max_angle_deg) / 2.0)
    states = [K.initial_state() for _ in checks]
    out: list[np.ndarray] = []
    total = 0
    step_prev = u0.copy()
    n_ev = 0

    def play(U: np.ndarray) -> tuple[list[np.ndarray], bool]:
        """Each check plant's state after ``U``, and whether all stay within the angle."""
        new, ok = [], True
        for pl, s0 in zip(checks, states, strict=True):
            s_try = s0.copy()
            q = np.empty((len(U), 4))
            K.rollout_kernel(pl.P, pl.integ_id, pl.substeps, s_try, U, q,
                             np.empty((len(U), 3)), np.empty((len(U), 6)))
            ok = ok and bool(np.all(np.abs(q[:, 0]) >= cos_max))  # the angle 2 acos |q_w|
            new.append(s_try)
        return new, ok

    while total < n_ms:
        probe = events_per_probe > 0 and n_ev % (events_per_probe + 1) == events_per_probe
        shrink = 1.0
        for _ in range(6):
            if probe:
                U = _probe(plant, states[0], step_prev, rng, shrink)
                new_step = U[-1]
            else:
                pulse, new_step, n_p, n_h = _draw_event(rng, u0, step_prev, U_MAX, shrink,
                                                            differential)
                U = np.repeat(np.vstack([np.tile(pulse, (n_p, 1)), np.tile(new_step, (n_h, 1))]),
                              3, axis=0)
            new_states, ok = play(U)
            if ok:
                break
            shrink *= 0.5
        else:  # hold the pretension for 300 ms: the eye relaxes towards primary
            U = np.tile(u0, (300, 1))
            new_step = u0.copy()
            new_states, _ = play(U)
        out.append(U)
        total += len(U)
        states = new_states
        step_prev = np.asarray(new_step, float).copy()
        n_ev += 1
    return np.concatenate(out)[:n_ms]


def _probe(plant: EyePlant, s: np.ndarray, u: np.ndarray, rng: np.random.Generator,
           shrink: float) -> np.ndarray:
    """A dead-zone probe from state ``s`` holding command ``u`` (see
    :func:`excitation_commands`): a hold of 1.5-2.5 s, then 5-6 ramps, each of 300-500 ms on the
    SR-IR or SO-IO differential (stiff axes: the eye settles and sticks again within a few
    hundred ms) with the amplitude that raises the elastic torque of ``plant`` at the state it
    has reached by 3 torque thresholds (at most 0.15 rad), followed by a hold of 300-500 ms."""
    parts: list[np.ndarray] = []
    u = np.asarray(u, float).copy()
    s = s.copy()

    def play(U: np.ndarray) -> None:
        n = len(U)
        K.rollout_kernel(plant.P, plant.integ_id, plant.substeps, s, U, np.empty((n, 4)),
                         np.empty((n, 3)), np.empty((n, 6)))
        parts.append(U)

    play(np.tile(u, (int(rng.integers(1500, 2500)), 1)))
    for _ in range(int(rng.integers(5, 7))):
        ag, an = ((2, 0), (5, 4))[int(rng.integers(2))]
        d = np.zeros(6)
        d[ag], d[an] = 1.0, -1.0
        q = rot.quat_normalize(s[:4])
        rate = (plant.elastic_torque(q, u + 1e-4 * d)
                - plant.elastic_torque(q, u - 1e-4 * d)) / 2e-4  # N m per rad
        amp = min(3.0 * plant.params.deadzone_torque / max(np.abs(rate).max(), 1e-6), 0.15)
        n_ramp = int(rng.integers(300, 500))
        ramp = np.linspace(0.0, amp * shrink * rng.choice((-1.0, 1.0)), n_ramp + 1)[1:]
        play(np.clip(u + ramp[:, None] * d, 0.0, U_MAX))
        u = parts[-1][-1].copy()
        play(np.tile(u, (int(rng.integers(300, 500)), 1)))
    return np.concatenate(parts)


def simulate_recording(params: PlantParams, commands, noise_deg: float = 0.0, seed: int = 0,
                       state=None, substeps: int = 1) -> Recording:
    """Play ``commands`` (T, 6) rad (1 row per physics step) on the plant ``params`` (RK4) and
    record the orientation with measurement noise: a synthetic :class:`Recording` (row i: the
    orientation before command row i; row 0 the start, default at rest at primary).

    ``noise_deg``: the standard deviation (deg) of each of the three components of a
    rotation-vector error applied in the eye frame, ``q_meas = q * exp(n / 2)``, n ~ N(0,
    sigma^2 I), independent per row (so the error angle's rms is sqrt(3) noise_deg).
    """
    if not isinstance(params, PlantParams):
        raise TypeError(f"params must be a PlantParams, got {type(params).__name__}")
    sigma = math.radians(real_arg("noise_deg", noise_deg, ">= 0 deg", lambda v: v >= 0))
    plant = EyePlant(params, substeps=substeps)
    U = check_commands(commands)
    traj = plant.rollout(U, state)
    s0 = plant._state_vector(state)
    Q = np.vstack([rot.quat_canonical(s0[:4])[None], traj.quat[:-1]])
    if sigma > 0:
        n = np.random.default_rng(seed).normal(0.0, sigma, (len(Q), 3))
        ang = np.linalg.norm(n, axis=1)
        axis = n / np.where(ang > 0, ang, 1.0)[:, None]
        Q = rot.quat_mul(Q, rot.axis_angle_to_quat(axis, ang))
    return Recording(U, rot.quat_canonical(Q), dt=params.dt, source="simulated")


def free_run_error_deg(reference: PlantParams, model: PlantParams, commands,
                       state=None) -> np.ndarray:
    """(T,) angle (deg) between the orientations of two plants playing the same ``commands``
    from the same ``state`` (default at rest at primary): the fitted plant's free-run error
    against the true one."""
    a = EyePlant(reference).rollout(commands, state)
    b = EyePlant(model).rollout(commands, state)
    return rot.quat_angle_deg(a.quat, b.quat)


# --- what orientation data can determine -----------------------------------------------------

SMOOTH_GROUPS: dict[str, int] = {"inertia": 3, "damping": 3, "spindle_radius": 1, "cable_k": 1}
"""Parameters fitted by Gauss-Newton (log scale), with their sizes."""
DEADZONE_FIELDS: tuple[str, ...] = ("deadzone_omega", "deadzone_torque")
FIT_NAMES: tuple[str, ...] = (*SMOOTH_GROUPS, "deadzone", *DEADZONE_FIELDS)
"""What ``fit_plant(fit=...)`` accepts; ``"deadzone"`` is both thresholds."""
DEFAULT_FIT: tuple[str, ...] = ("inertia", "damping", "cable_k", "spindle_radius", "deadzone")
ANCHORS: tuple[str, ...] = ("cable_k", "inertia", "damping")
"""What may fix the scale that orientation data leave free: the cable constant, the sum of the
inertia's moments or the sum of the damping's, held at the initial value."""


def identifiable(params: PlantParams) -> dict[str, float | list[float]]:
    """The combinations of ``params`` that (command, orientation) data determine: I/k
    (s^2 m, 3), D/k (s m, 3), the spindle radius r (m), tau_dz/k (m) and omega_dz (rad/s).
    Two plants with equal combinations (and equal geometry) move identically."""
    k = params.cable_k
    return {"inertia/cable_k": (params.inertia / k).tolist(),
            "damping/cable_k": (params.damping / k).tolist(),
            "spindle_radius": params.spindle_radius,
            "deadzone_torque/cable_k": params.deadzone_torque / k,
            "deadzone_omega": params.deadzone_omega}


def rescale(params: PlantParams, c: float) -> PlantParams:
    """``params`` with inertia, damping, cable constant and dead-zone torque threshold times
    ``c``: the same trajectories for every command sequence (:func:`identifiable`)."""
    return params.replace(inertia=params.inertia * c, damping=params.damping * c,
                          cable_k=params.cable_k * c,
                          deadzone_torque=params.deadzone_torque * c)


# --- the fit -----------------------------------------------------------------------------------

@dataclass
class _Segment:
    U: np.ndarray  # (L, 6) commands
    qm: np.ndarray  # (L + 1, 4) measured orientation (NaN rows unobserved)
    obs: np.ndarray  # (L + 1,) bool
    q_ref: np.ndarray  # (4,) current estimate of the initial orientation
    omega0: np.ndarray  # (3,) current estimate of the initial angular velocity (rad/s)
    rec: int  # the recording it comes from
    i0: int  # its first row there


@dataclass
class FitResult:
    """What :func:`fit_plant` found.

    Attributes:
        params: the fitted :class:`PlantParams` (the fields not fitted as in ``initial``).
        initial: the starting point.
        fitted: names of the fitted fields.
        anchor: the quantity held at its initial value to fix the scale orientation data leave
            free (:data:`ANCHORS`), or None where the fit does not free all of inertia, damping
            and cable constant.
        rel_std: relative standard deviation of each fitted smooth field (per component), from
            the Gauss-Newton covariance sigma^2 (J^T J)^-1 at the solution (the segments'
            initial states included as nuisance parameters); the thresholds' from the local
            curvature of their 1-D profile (None where it is flat there).
        rms_deg: rms of the orientation error angle over the observed samples (deg) at the
            solution; ``initial_rms_deg`` with ``initial`` (and the initial states estimated).
        free_run_rms_deg: the same for each recording played as one free run from its first
            estimated state (the cost the dead-zone thresholds are searched on).
        iterations: accepted Gauss-Newton steps (all rounds); ``rounds``: smooth / dead-zone
            alternations.
        n_samples, n_segments: observed samples and segments used.
        time_s: wall time of the fit.
        history: per round: rms after the smooth fit, the thresholds after the searches.
        warnings: e.g. a parameter the data barely determine.
    """

    params: PlantParams
    initial: PlantParams
    fitted: tuple[str, ...]
    anchor: str | None
    rel_std: dict[str, list[float] | float | None]
    rms_deg: float
    initial_rms_deg: float
    free_run_rms_deg: float
    iterations: int
    rounds: int
    n_samples: int
    n_segments: int
    time_s: float
    history: list[dict] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def identifiable(self) -> dict[str, float | list[float]]:
        """:func:`identifiable` of the fitted parameters."""
        return identifiable(self.params)

    def to_dict(self) -> dict:
        return {"params": self.params.to_dict(), "initial": self.initial.to_dict(),
                "fitted": list(self.fitted), "anchor": self.anchor, "rel_std": self.rel_std,
                "identifiable": self.identifiable, "rms_deg": self.rms_deg,
                "initial_rms_deg": self.initial_rms_deg,
                "free_run_rms_deg": self.free_run_rms_deg, "iterations": self.iterations,
                "rounds": self.rounds, "n_samples": self.n_samples,
                "n_segments": self.n_segments, "time_s": self.time_s,
                "history": self.history, "warnings": self.warnings}


def _fit_names(fit) -> tuple[str, ...]:
    if isinstance(fit, str):
        fit = (fit,)
    try:
        names = tuple(fit)
    except TypeError:
        raise TypeError(f"fit must be a sequence of names from {FIT_NAMES}, got {fit!r}") from None
    bad = [n for n in names if n not in FIT_NAMES]
    if bad or not names:
        raise ValueError(f"fit must name one or more of {FIT_NAMES}, got {list(names)!r}")
    out = []
    for n in names:
        for m in (DEADZONE_FIELDS if n == "deadzone" else (n,)):
            if m not in out:
                out.append(m)
    return tuple(out)


def _as_recordings(recordings) -> list[Recording]:
    if isinstance(recordings, (Recording, str, Path)):
        recordings = [recordings]
    out = []
    for r in recordings:
        out.append(load_recording(r) if isinstance(r, (str, Path)) else r)
        if not isinstance(out[-1], Recording):
            raise TypeError(f"recordings must be Recording objects or paths, got "
                            f"{type(out[-1]).__name__}")
    if not out:
        raise ValueError("recordings: none given")
    return out


def _rel(qm: np.ndarray, q: np.ndarray) -> np.ndarray:
    """2 vec(conj(qm) * q) with the sign of the scalar part (rad): the error rotation vector
    of q against qm for small angles, (n, 3)."""
    p = rot.quat_mul(rot.quat_conj(qm), q)
    return 2.0 * np.where(p[:, :1] < 0, -1.0, 1.0) * p[:, 1:]


def _rel_matrix(qm: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(n, 3, 4): the linear map q -> :func:`_rel` (qm fixed, sign at q)."""
    aw, ax, ay, az = qm[:, 0], -qm[:, 1], -qm[:, 2], -qm[:, 3]
    M = np.stack([np.stack([ax, aw, -az, ay], -1), np.stack([ay, az, aw, -ax], -1),
                  np.stack([az, -ay, ax, aw], -1)], axis=1)
    sign = np.where(np.sum(qm * q, axis=1) < 0, -1.0, 1.0)
    return 2.0 * sign[:, None, None] * M


def _segments(recs: list[Recording], dt: float, seg_len: int, delay: int) -> list[_Segment]:
    segs = []
    for r_i, rec in enumerate(recs):
        if abs(rec.dt - dt) > 1e-12 * dt:
            raise ValueError(f"recording {rec.source or '?'} has dt = {rec.dt} s, the plant's "
                             f"PlantParams.dt is {dt} s")
        U = rec.commands
        if delay:
            U = np.vstack([np.tile(U[0], (delay, 1)), U[:-delay]])
        T = len(rec)
        obs = rec.observed
        for i0 in range(0, T - 1, seg_len):
            i1 = min(i0 + seg_len, T - 1)
            if i1 - i0 < max(20, seg_len // 3) and segs:
                continue  # a short tail: dropped
            o = obs[i0:i1 + 1]
            if o.sum() < 10:
                continue
            qm = rec.quat[i0:i1 + 1]
            j0 = int(np.flatnonzero(o)[0])
            q_ref = qm[j0]
            # angular velocity (eye frame): a line through the first 20 ms of observations
            # (refined by the fit; see _run_all for the candidate starts)
            idx = np.flatnonzero(o)[:20]
            phi = _rel(np.tile(q_ref, (len(idx), 1)), qm[idx])
            tt = (idx - j0) * dt
            w0 = np.polyfit(tt, phi, 1)[0] if len(idx) >= 5 else np.zeros(3)
            segs.append(_Segment(np.ascontiguousarray(U[i0:i1]), qm, o, q_ref.copy(),
                                 np.asarray(w0, float), r_i, i0))
    if not segs:
        raise ValueError(f"recordings: too short or too sparsely observed to fit (need "
                         f"segments of >= {max(20, seg_len // 3)} steps with >= 10 observed "
                         f"orientations)")
    return segs


def _start_state(seg: _Segment) -> np.ndarray:
    return K.initial_state(seg.q_ref, seg.omega0)


def _seg_run(plant: EyePlant, seg: _Segment) -> tuple[np.ndarray, np.ndarray]:
    """One segment from its start: (error rotation vectors (n_obs, 3) rad, the state (10,) at
    its end)."""
    s = _start_state(seg)
    L = len(seg.U)
    q = np.empty((L + 1, 4))
    w = np.empty((L, 3))
    q[0] = s[:4]
    K.rollout_kernel(plant.P, plant.integ_id, plant.substeps, s, seg.U, q[1:], w,
                     np.empty((L, 6)))
    if not np.all(np.isfinite(q)):
        return np.full((int(seg.obs.sum()), 3), np.inf), s
    return _rel(seg.qm[seg.obs], q[seg.obs]), s


def _follows(prev: _Segment | None, seg: _Segment) -> bool:
    return prev is not None and seg.rec == prev.rec and seg.i0 == prev.i0 + len(prev.U)


def _run_all(plant: EyePlant, segs: list[_Segment], adopt: bool, candidates: bool = False,
             free: dict[int, np.ndarray] | None = None) -> float:
    """The cost of every segment, run in order, each from its own start (``q_ref``,
    ``omega0``): velocities are not measured, and each segment's start is a nuisance unknown
    of the smooth fit. (Chaining a segment that the model enters coasting in the dead zone to
    its predecessor's end velocity, so that a start could not hide a threshold, left the fit
    above the noise on both test plants: a chain carries one segment's misfit into the next.
    The thresholds are searched on free runs instead, :func:`_search_threshold`.)

    Args:
        adopt: keep the starts used (with ``candidates``, the best candidate).
        candidates: for each segment, also try the state in which the model ends the
            predecessor and its own start with the velocity scaled into the dead zone (every
            |omega_i| at 0.9 omega_dz), and take the cheapest: a start fitted in the wrong
            branch of the dead zone (stuck, or not) is a local minimum for the Gauss-Newton
            steps.
        free: with ``candidates``, segment index -> a further candidate start: the state of
            the recording's free run there (:func:`_free_run_cost`), in the dead-zone branch
            that the whole history, not the segment's own start, selects.
    """
    total = 0.0
    end = None
    prev = None
    dzw = plant.params.deadzone_omega if plant.params.deadzone else 0.0
    for i_seg, seg in enumerate(segs):
        own = (seg.q_ref, seg.omega0)
        cands = [own]
        if candidates:
            if end is not None and _follows(prev, seg) and np.all(np.isfinite(end)):
                cands.append((rot.quat_canonical(end[:4]), end[4:7].copy()))
            w_max = np.abs(seg.omega0).max()
            if dzw > 0 and w_max >= 0.9 * dzw:
                cands.append((seg.q_ref, seg.omega0 * (0.9 * dzw / w_max)))
            if free is not None and i_seg in free:
                cands.append((rot.quat_canonical(free[i_seg][:4]), free[i_seg][4:7].copy()))
        best = None
        for q, w in cands:
            seg.q_ref, seg.omega0 = q, w
            r, e = _seg_run(plant, seg)
            c = float(np.sum(r ** 2))
            if best is None or c < best[0]:
                best = (c, q, w, e)
        total += best[0]
        seg.q_ref, seg.omega0 = (best[1], best[2]) if adopt else own
        end = best[3]
        prev = seg
    return total


class _Smooth:
    """The log-scale parameters of the Gauss-Newton fit and their map to the packed slots."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self.labels: list[tuple[str, int]] = [(n, j) for n in names
                                              for j in range(SMOOTH_GROUPS[n])]

    def values(self, p: PlantParams) -> np.ndarray:
        return np.array([np.atleast_1d(getattr(p, n))[j] for n, j in self.labels], float)

    def apply(self, p: PlantParams, x: np.ndarray) -> PlantParams:
        changes: dict = {}
        for (n, j), v in zip(self.labels, np.exp(x), strict=True):
            if SMOOTH_GROUPS[n] == 1:
                changes[n] = float(v)
            else:
                changes.setdefault(n, np.array(getattr(p, n), float))[j] = v
        return p.replace(**changes)

    def slot_map(self, p: PlantParams) -> np.ndarray:
        """(N_PARAM_SLOTS, n): d P[slot] / d log theta_j."""
        T = np.zeros((N_PARAM_SLOTS, len(self.labels)))
        for c, (n, j) in enumerate(self.labels):
            if n == "inertia":
                T[K._I + j, c] = p.inertia[j]
                T[K._IINV + j, c] = -1.0 / p.inertia[j]
            elif n == "damping":
                T[K._D + j, c] = p.damping[j]
            elif n == "cable_k":
                T[K._K, c] = p.cable_k
            else:
                T[K._RS, c] = p.spindle_radius
        return T


def _dq_ddelta(q: np.ndarray) -> np.ndarray:
    """(4, 3): d(q * exp(delta / 2)) / d delta at delta = 0."""
    return 0.5 * np.stack([rot.quat_mul(q, np.r_[0.0, e]) for e in np.eye(3)], axis=1)


def _exp_right(q: np.ndarray, delta: np.ndarray) -> np.ndarray:
    a = float(np.linalg.norm(delta))
    e = np.r_[1.0, 0.0, 0.0, 0.0] if a == 0 else np.r_[math.cos(a / 2), math.sin(a / 2)
                                                         * delta / a]
    return rot.quat_normalize(rot.quat_mul(q, e))


def _normal_equations(plant: EyePlant, smooth: _Smooth, segs: list[_Segment]):
    """(H, g, cost, blocks): J^T J, J^T r and r^T r over every segment, and each segment's
    Jacobian blocks (J_smooth (m, n_smooth), J_start (m, 6)); unknowns ordered (smooth
    log-parameters, then per segment delta (3) and omega0 (3))."""
    ng = len(smooth.labels)
    n = ng + 6 * len(segs)
    H = np.zeros((n, n))
    g = np.zeros(n)
    cost = 0.0
    Tg = smooth.slot_map(plant.params)
    blocks = []
    for i, seg in enumerate(segs):
        Y, S = rollout_jacobian(plant.P, plant.substeps, _start_state(seg), seg.U)
        q = Y[seg.obs, :4]
        qm = seg.qm[seg.obs]
        r = _rel(qm, q).ravel()
        M = _rel_matrix(qm, q)  # (m, 3, 4)
        Jq = np.einsum("nij,njc->nic", M, S[seg.obs, :4, :])  # (m, 3, 18)
        Jg = (Jq[:, :, :N_PARAM_SLOTS] @ Tg).reshape(3 * len(q), ng)
        Jl = np.concatenate([Jq[:, :, N_PARAM_SLOTS:N_PARAM_SLOTS + 4] @ _dq_ddelta(seg.q_ref),
                             Jq[:, :, N_PARAM_SLOTS + 4:]], axis=2).reshape(-1, 6)
        a = ng + 6 * i
        H[:ng, :ng] += Jg.T @ Jg
        H[:ng, a:a + 6] += Jg.T @ Jl
        H[a:a + 6, :ng] = H[:ng, a:a + 6].T
        H[a:a + 6, a:a + 6] = Jl.T @ Jl
        g[:ng] += Jg.T @ r
        g[a:a + 6] = Jl.T @ r
        cost += float(r @ r)
        blocks.append((Jg, Jl))
    return H, g, cost, blocks


def _solve_arrow(A: np.ndarray, g: np.ndarray, ng: int) -> tuple[np.ndarray, np.ndarray]:
    """Solve A x = g for the normal equations' arrow structure (the ``ng`` shared parameters
    first, then one 6 x 6 block per segment, coupled only to the shared ones) by the Schur
    complement: 6 x 6 solves per segment and one ng x ng solve, where a dense solve of the
    whole (ng + 6 n_seg) system costs n_seg^3 (and BLAS threads on a loaded machine spend far
    more). Returns (x, the Schur complement: the inverse of the shared parameters' block of
    A^-1)."""
    n_seg = (len(g) - ng) // 6
    idx = ng + 6 * np.arange(n_seg)[:, None] + np.arange(6)
    C = A[idx[:, :, None], idx[:, None, :]]  # (n_seg, 6, 6)
    B = A[:ng][:, idx].transpose(1, 0, 2)  # (n_seg, ng, 6)
    rhs = np.concatenate([B.transpose(0, 2, 1), g[idx][:, :, None]], axis=2)
    sol = np.linalg.solve(C, rhs)  # C^-1 [B^T, g_i]
    CB, Cg = sol[:, :, :ng], sol[:, :, ng]
    S = A[:ng, :ng] - np.einsum("kia,kaj->ij", B, CB)
    if ng:
        xg = np.linalg.solve(S, g[:ng] - np.einsum("kia,ka->i", B, Cg))
    else:
        xg = np.zeros(0)
    xl = Cg - np.einsum("kaj,j->ka", CB, xg)
    return np.concatenate([xg, xl.ravel()]), S


def _gauss_newton(params: PlantParams, smooth: _Smooth, segs: list[_Segment], substeps: int,
                  max_iter: int, tol: float, log) -> tuple[PlantParams, int, tuple, float]:
    """Levenberg-Marquardt over the smooth parameters and the segments' initial states (which
    it updates in place). Returns (params, accepted steps, (H, blocks) of
    :func:`_normal_equations` at the solution, cost)."""
    x = np.log(smooth.values(params)) if smooth.labels else np.zeros(0)
    ng = len(x)
    plant = EyePlant(params, substeps=substeps)
    _run_all(plant, segs, adopt=True)
    H, g, cost, blocks = _normal_equations(plant, smooth, segs)
    lam = 1e-3
    accepted = 0
    for it in range(max_iter):
        d = np.diag(H).copy()
        d = np.maximum(d, 1e-12 * max(d.max(), 1e-300))
        step = None
        for _ in range(12):
            try:
                step = -_solve_arrow(H + lam * np.diag(d), g, ng)[0]
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            x_new = x + step[:ng]
            if np.any(np.abs(step[:ng]) > 1.0):  # at most a factor e per step
                lam *= 10.0
                continue
            try:
                p_new = smooth.apply(params, x_new) if ng else params
                plant_new = EyePlant(p_new, substeps=substeps)
            except ValueError:
                lam *= 10.0
                continue
            saved = [(s.q_ref.copy(), s.omega0.copy()) for s in segs]
            for i, s in enumerate(segs):
                a = ng + 6 * i
                s.q_ref = _exp_right(s.q_ref, step[a:a + 3])
                s.omega0 = s.omega0 + step[a + 3:a + 6]
            c_new = _run_all(plant_new, segs, adopt=True)
            if c_new < cost:
                break
            for s, (qr, w0) in zip(segs, saved, strict=True):
                s.q_ref, s.omega0 = qr, w0
            lam *= 4.0
        else:
            break
        if not c_new < cost:
            break
        accepted += 1
        rel_drop = (cost - c_new) / cost
        x, params, plant = x_new, p_new, plant_new
        H, g, cost, blocks = _normal_equations(plant, smooth, segs)
        lam = max(lam / 3.0, 1e-9)
        if log:
            log(f"  GN {it + 1}: rms {_rms_deg(cost, segs):.5f} deg, step "
                f"{np.abs(step[:ng]).max(initial=0):.2e} (log)")
        if rel_drop < tol or (rel_drop < 1e-4 and np.abs(step[:ng]).max(initial=0) < 1e-4):
            break
    return params, accepted, (H, blocks), cost


def _rms_deg(cost: float, segs: list[_Segment] | int) -> float:
    """rms error angle (deg) of a cost (rad^2) over the observed samples of ``segs`` (or
    ``segs`` samples)."""
    n = segs if isinstance(segs, int) else sum(int(s.obs.sum()) for s in segs)
    return math.degrees(math.sqrt(cost / n))


@dataclass
class _Track:
    """One recording as a single free run: the (delay-shifted) commands from its first
    segment's start row on, the measured orientations, and the segment whose start it takes."""
    U: np.ndarray  # (L, 6)
    qm: np.ndarray  # (L + 1, 4)
    obs: np.ndarray  # (L + 1,) bool
    seg: int  # index of the segment that supplies the start state


def _tracks(recs: list[Recording], segs: list[_Segment], delay: int) -> list[_Track]:
    """Each recording as one free run from its first segment's estimated start. (Free runs
    of 3 s, each from its own fitted start, did no better on six test plants; nor did a joint
    9 x 9 grid over both thresholds after the 1-D searches.)"""
    out = []
    for r_i, rec in enumerate(recs):
        first = [i for i, s_ in enumerate(segs) if s_.rec == r_i]
        if not first:
            continue
        i0 = segs[first[0]].i0
        U = rec.commands
        if delay:
            U = np.vstack([np.tile(U[0], (delay, 1)), U[:-delay]])
        out.append(_Track(np.ascontiguousarray(U[i0:len(rec) - 1]), rec.quat[i0:],
                          rec.observed[i0:], first[0]))
    return out


def _free_run_cost(plant: EyePlant, tracks: list[_Track], segs: list[_Segment],
                   starts: dict[int, np.ndarray] | None = None) -> float:
    """Sum of squared orientation errors (rad^2) of each recording played as one free run
    from its first segment's estimated start (no further states fitted). ``starts``, if
    given, is filled with segment index -> the free run's state (10,) at that segment's
    first row."""
    total = 0.0
    for tr in tracks:
        s = _start_state(segs[tr.seg])
        L = len(tr.U)
        q = np.empty((L + 1, 4))
        w = np.empty((L, 3))
        q[0] = s[:4]
        K.rollout_kernel(plant.P, plant.integ_id, plant.substeps, s, tr.U, q[1:], w,
                         np.empty((L, 6)))
        if not np.all(np.isfinite(q)):
            return math.inf
        total += float(np.sum(_rel(tr.qm[tr.obs], q[tr.obs]) ** 2))
        if starts is not None:
            i0 = segs[tr.seg].i0
            for i, sg in enumerate(segs):
                if sg.rec == segs[tr.seg].rec and 0 <= sg.i0 - i0 < L:
                    j = sg.i0 - i0
                    starts[i] = K.initial_state(q[j], w[j - 1] if j else segs[tr.seg].omega0)
    return total


def _search_threshold(params: PlantParams, name: str, tracks: list[_Track],
                      segs: list[_Segment], substeps: int, span: float = 1.6, n_grid: int = 13,
                      n_fine: int = 17, rtol: float = 1e-3
                      ) -> tuple[PlantParams, float, list[tuple[float, float]]]:
    """1-D minimisation over one dead-zone threshold, from its value v in ``params``, of the
    free-run cost (:func:`_free_run_cost`).

    Why a free run: whether the eye sticks, and where, depends on its history (it enters the
    dead zone coasting at the speed it had at the threshold and stays there until the elastic
    torque exceeds tau_dz), so a segment started from a fitted state of its own can absorb
    the thresholds' effect into that state; one rollout of the whole log cannot. The cost is
    piecewise smooth in a threshold, with jumps where a trajectory that grazes the dead zone
    switches between sticking and not: a log grid of ``n_grid`` points over
    [v / span, v span], one of ``n_fine`` points across the best coarse cell, then
    golden-section to ``rtol`` (log) in the best fine cell. Returns (params, cost, the
    evaluations (value, cost))."""
    v0 = getattr(params, name)
    evals: dict[float, float] = {}

    def f(logv: float) -> float:
        v = float(math.exp(logv))
        if v not in evals:
            evals[v] = _free_run_cost(EyePlant(params.replace(**{name: v}), substeps=substeps),
                                      tracks, segs)
        return evals[v]

    grid = np.linspace(math.log(v0 / span), math.log(v0 * span), n_grid)
    x0 = grid[int(np.argmin([f(x) for x in grid]))]
    h = (grid[1] - grid[0]) / 2.0
    fine = np.linspace(x0 - h, x0 + h, n_fine)
    i = int(np.argmin([f(x) for x in fine]))
    a, b = fine[max(i - 1, 0)], fine[min(i + 1, n_fine - 1)]
    gr = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - gr * (b - a), a + gr * (b - a)
    while b - a > rtol:
        if f(c) <= f(d):
            b, d = d, c
            c = b - gr * (b - a)
        else:
            a, c = c, d
            d = a + gr * (b - a)
    best = min(evals, key=evals.get)
    return params.replace(**{name: best}), evals[best], sorted(evals.items())


def _profile_rel_std(evals: list[tuple[float, float]], best: float, sigma2: float
                     ) -> float | None:
    """Relative std of a threshold from a parabola through its profile near the minimum
    (cost = RSS: a rise of sigma^2 is one standard deviation)."""
    x = np.log([v for v, _ in evals]) - math.log(best)
    y = np.array([c for _, c in evals])
    near = np.abs(x) <= max(0.05, np.sort(np.abs(x))[min(6, len(x) - 1)])
    if near.sum() < 4:
        return None
    a2 = np.polyfit(x[near], y[near], 2)[0]
    return float(math.sqrt(sigma2 / a2)) if a2 > 0 else None


def fit_plant(recordings, initial: PlantParams | None = None, fit: Sequence[str] = DEFAULT_FIT,
              *, anchor: str = "cable_k", segment_ms: float = 300.0, delay_ms: int = 0,
              substeps: int = 1, max_iter: int = 40, tol: float = 1e-8, rounds: int = 6,
              log=None) -> FitResult:
    """Fit plant parameters to recordings (see the module docstring and ``docs/sysid.md``).

    Args:
        recordings: a :class:`Recording`, a path (:func:`load_recording`) or a list of them.
        initial: the starting point and every field not fitted (default: the nominal plant);
            its geometry (insertion and routing points, extra lengths, cable path) is taken as
            known.
        fit: fields to fit (:data:`FIT_NAMES`; ``"deadzone"`` = both thresholds).
        anchor: where inertia, damping and cable constant are all fitted, which of them is held
            at its ``initial`` value (:data:`ANCHORS`; the sums of the inertia's and the
            damping's moments for those): orientation data determine them only up to one common
            factor (:func:`identifiable`).
        segment_ms: segment length (ms); each segment starts from its own estimated state.
        delay_ms: whole ms between a recorded command and its action (commands shifted).
        substeps: RK4 substeps of the model (the plant's default 1).
        max_iter: Gauss-Newton iterations per round.
        tol: relative cost decrease below which Gauss-Newton stops (with steps below 1e-5).
        rounds: alternations of the smooth fit and the threshold searches (stops early when
            the thresholds move by less than 0.3 %; the last round is kept);
            1 where the dead zone is not fitted.
        log: a callable taking progress lines (e.g. ``print``), or None.

    Returns:
        :class:`FitResult`.

    Raises:
        ValueError, TypeError: bad arguments (named) or recordings too short to fit.
    """
    t_start = time.perf_counter()
    initial = DEFAULT_PARAMS if initial is None else initial
    if not isinstance(initial, PlantParams):
        raise TypeError(f"initial must be a PlantParams, got {type(initial).__name__}")
    names = _fit_names(fit)
    if anchor not in ANCHORS:
        raise ValueError(f"anchor must be one of {ANCHORS}, got {anchor!r}")
    dz = tuple(n for n in names if n in DEADZONE_FIELDS)
    if dz and not initial.deadzone:
        raise ValueError(f"fit names the dead-zone thresholds {dz}, but initial.deadzone is "
                         f"False (the model has no dead zone)")
    smooth_names = [n for n in SMOOTH_GROUPS if n in names]
    scale_free = {"inertia", "damping", "cable_k"} <= set(smooth_names)
    if scale_free:
        smooth_names.remove("cable_k")  # held; the anchor's value is restored at the end
    for n in smooth_names:
        if np.any(np.atleast_1d(getattr(initial, n)) <= 0):
            raise ValueError(f"initial.{n} must be positive to be fitted (log scale), got "
                             f"{getattr(initial, n)}")
    seg_len = EyePlant(initial).physics_steps(segment_ms, "segment_ms", max_steps=100_000)
    delay = operator.index(delay_ms)
    if not 0 <= delay <= 1000:
        raise ValueError(f"delay_ms must be a whole number of ms in [0, 1000], got {delay_ms}")
    rounds = operator.index(rounds)
    if rounds < 1:
        raise ValueError(f"rounds must be >= 1, got {rounds}")
    check_integrator(EyePlant(initial, substeps=substeps).integ_id)
    recs = _as_recordings(recordings)
    segs = _segments(recs, initial.dt, seg_len, int(round(delay * 1e-3 / initial.dt)))
    tracks = _tracks(recs, segs, int(round(delay * 1e-3 / initial.dt)))
    n_free = sum(int(t_.obs.sum()) for t_ in tracks)
    smooth = _Smooth(tuple(smooth_names))
    params = initial
    plant0 = EyePlant(params, substeps=substeps)
    c0 = _run_all(plant0, segs, adopt=True, candidates=True)
    initial_rms = _rms_deg(c0, segs)
    if log:
        log(f"{len(segs)} segments, {sum(int(s.obs.sum()) for s in segs)} observed samples; "
            f"initial rms {initial_rms:.4f} deg")
    history: list[dict] = []
    iters = 0
    lin: tuple = (None, None)
    cost = c0
    n_rounds = rounds if dz else 1
    dz_evals: dict[str, list] = {}
    done = 0
    free: dict[int, np.ndarray] | None = None
    for rnd in range(n_rounds):
        done = rnd + 1
        _run_all(EyePlant(params, substeps=substeps), segs, adopt=True, candidates=True,
                 free=free)
        # far from the thresholds the smooth fit is biased: a few steps only before the first
        # threshold search
        n_it = max_iter if rnd or not dz else min(max_iter, 8)
        params, k, lin, cost = _gauss_newton(params, smooth, segs, substeps, n_it, tol, log)
        iters += k
        entry = {"round": rnd + 1, "gn_steps": k, "rms_deg_smooth": _rms_deg(cost, segs)}
        before = {n: getattr(params, n) for n in dz}
        fr = None
        for n in dz:
            params, fr, dz_evals[n] = _search_threshold(
                params, n, tracks, segs, substeps, span=1.6 if rnd == 0 else 1.15,
                n_grid=13 if rnd == 0 else 7)
        for n in dz:
            entry[n] = getattr(params, n)
        if dz:
            entry["rms_deg_free_run"] = _rms_deg(fr, n_free)
        history.append(entry)
        if log:
            log(f"round {rnd + 1}: " + ", ".join(f"{k_}={v:.6g}" if isinstance(v, float) else
                                                 f"{k_}={v}" for k_, v in entry.items()))
        if not dz:
            break
        free = {}
        _free_run_cost(EyePlant(params, substeps=substeps), tracks, segs, free)
        if rnd and all(abs(getattr(params, n) / before[n] - 1.0) < 3e-3 for n in dz):
            break
    if dz:  # the smooth parameters again at the last thresholds
        # (the last round's, not the one of lowest free-run cost: that cost jumps by more than
        # its noise where one sticking event moves, and picked an unconverged first round)
        _run_all(EyePlant(params, substeps=substeps), segs, adopt=True, candidates=True,
                 free=free)
        params, k, lin, cost = _gauss_newton(params, smooth, segs, substeps, max_iter, tol, log)
        iters += k
    free_rms = _rms_deg(_free_run_cost(EyePlant(params, substeps=substeps), tracks, segs),
                        n_free)
    H = lin[0]
    n_obs = sum(int(s.obs.sum()) for s in segs)
    n_unknown = len(smooth.labels) + 6 * len(segs) + len(dz)
    sigma2 = cost / max(3 * n_obs - n_unknown, 1)
    rel_std: dict[str, list[float] | float | None] = {}
    warnings: list[str] = []
    if smooth.labels:
        try:
            cov = np.linalg.inv(_solve_arrow(H, np.zeros(len(H)), len(smooth.labels))[1]) \
                * sigma2
            sd = np.sqrt(np.maximum(np.diag(cov)[:len(smooth.labels)], 0.0))
        except np.linalg.LinAlgError:
            sd = np.full(len(smooth.labels), np.inf)
        for n in smooth.names:
            v = [float(s) for (m, _), s in zip(smooth.labels, sd, strict=True) if m == n]
            rel_std[n] = v if SMOOTH_GROUPS[n] > 1 else v[0]
            if max(v) > 0.05:
                warnings.append(f"{n} is poorly determined by these recordings (relative std "
                                f"{max(v):.3g}); excite more (larger, faster commands)")
    for n in dz:
        rel_std[n] = _profile_rel_std(dz_evals[n], getattr(params, n), sigma2)
    used_anchor = None
    if scale_free:
        used_anchor = anchor
        if anchor != "cable_k":
            field_ = "inertia" if anchor == "inertia" else "damping"
            c = float(np.sum(getattr(initial, field_)) / np.sum(getattr(params, field_)))
            params = rescale(params, c)
        rel_std["cable_k"] = 0.0 if anchor == "cable_k" else None
    return FitResult(params=params, initial=initial, fitted=names, anchor=used_anchor,
                     rel_std=rel_std, rms_deg=_rms_deg(cost, segs), initial_rms_deg=initial_rms,
                     free_run_rms_deg=free_rms,
                     iterations=iters, rounds=done, n_samples=n_obs, n_segments=len(segs),
                     time_s=time.perf_counter() - t_start, history=history, warnings=warnings)


# --- command line ------------------------------------------------------------------------------

PROG = "python -m eye_gym.sysid"


def _load_params(path: str) -> PlantParams:
    try:
        d = json.loads(Path(path).read_text())
        return PlantParams.from_dict(d["params"] if "params" in d else d)
    except (OSError, json.JSONDecodeError, TypeError, ValueError, KeyError) as e:
        raise ValueError(f"argument --initial/--params: {path}: not a PlantParams JSON ({e})") \
            from None


def _fmt(v) -> str:
    return " ".join(f"{x:.5g}" for x in np.atleast_1d(v))


def _table(res: FitResult) -> str:
    lines = [f"{'parameter':<18} {'initial':>34} {'fitted':>34} {'rel. std':>10}"]
    for n in res.fitted + (("cable_k",) if res.anchor and "cable_k" not in res.fitted else ()):
        a, b = getattr(res.initial, n), getattr(res.params, n)
        sd = res.rel_std.get(n)
        sds = "-" if sd is None else " ".join(f"{x:.2g}" for x in np.atleast_1d(sd))
        lines.append(f"{n:<18} {_fmt(a):>34} {_fmt(b):>34} {sds:>10}")
    lines.append("identifiable: " + json.dumps(
        {k: np.round(v, 8).tolist() if isinstance(v, list) else round(v, 8)
         for k, v in res.identifiable.items()}))
    if res.anchor:
        lines.append(f"scale: {res.anchor} held at its initial value (orientation data fix only "
                     f"I/k, D/k, tau_dz/k)")
    lines.append(f"residual rms {res.rms_deg:.4f} deg (initial {res.initial_rms_deg:.4f}; "
                 f"free run {res.free_run_rms_deg:.4f}), "
                 f"{res.n_samples} samples in {res.n_segments} segments, {res.iterations} "
                 f"Gauss-Newton steps, {res.rounds} rounds, {res.time_s:.1f} s")
    lines += [f"warning: {w}" for w in res.warnings]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m eye_gym.sysid {fit, excite, simulate}``; bad input: one error line, exit 2."""
    ap = argparse.ArgumentParser(prog=PROG, description="Fit PlantParams to recorded (command, "
                                 "orientation) trajectories (docs/sysid.md).")
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("fit", help="fit plant parameters to recordings")
    f.add_argument("logs", nargs="+", help="recordings (.csv or .npz; docs/sysid.md)")
    f.add_argument("--out", help="write the fitted parameters and the fit record (JSON)")
    f.add_argument("--initial", help="starting PlantParams (JSON; default the nominal plant)")
    f.add_argument("--fit", default=",".join(DEFAULT_FIT),
                   help=f"comma-separated fields, from {','.join(FIT_NAMES)}")
    f.add_argument("--anchor", default="cable_k", choices=ANCHORS)
    f.add_argument("--segment-ms", type=float, default=300.0)
    f.add_argument("--delay-ms", type=int, default=0)
    f.add_argument("--quiet", action="store_true")
    e = sub.add_parser("excite", help="write an excitation command file to play on the robot")
    e.add_argument("--out", required=True, help="command file (.csv or .npz)")
    e.add_argument("--duration-s", type=float, default=20.0)
    e.add_argument("--seed", type=int, default=0)
    s = sub.add_parser("simulate", help="play a command file on a plant: a synthetic recording")
    s.add_argument("--commands", required=True, help="command file or recording")
    s.add_argument("--out", required=True, help="recording (.csv or .npz)")
    s.add_argument("--params", help="PlantParams JSON (default the nominal plant)")
    s.add_argument("--noise-deg", type=float, default=0.05)
    s.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    try:
        if args.cmd == "fit":
            if args.out:
                from eye_gym.files import check_dangling

                check_dangling(Path(args.out), "argument --out")
            initial = _load_params(args.initial) if args.initial else None
            names = tuple(x.strip() for x in args.fit.split(",") if x.strip())
            res = fit_plant(args.logs, initial, names, anchor=args.anchor,
                            segment_ms=args.segment_ms, delay_ms=args.delay_ms,
                            log=None if args.quiet else print)
            print(_table(res))
            if args.out:
                from eye_gym.files import write_json

                write_json(args.out, res.to_dict())
                print(f"-> {args.out}")
        elif args.cmd == "excite":
            dur = real_arg("argument --duration-s", args.duration_s, "in [0.1, 3600] s",
                           lambda v: 0.1 <= v <= 3600)
            U = excitation_commands(int(round(dur * 1000)), seed=args.seed)
            print(f"{len(U)} ms of commands -> {save_commands(args.out, U)}")
        else:
            params = _load_params(args.params) if args.params else DEFAULT_PARAMS
            cmd = load_recording(args.commands, params.dt)
            rec = simulate_recording(params, cmd.commands, args.noise_deg, args.seed)
            print(f"{len(rec)} rows -> {save_recording(args.out, rec)}")
    except (ValueError, TypeError) as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
