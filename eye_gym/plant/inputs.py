"""Validation of the plant's inputs: motor commands, quaternions, 3-vectors and state vectors,
with the limits the plant accepts.

Below both :mod:`eye_gym.plant.plant` (the :class:`~eye_gym.plant.EyePlant` API) and
:mod:`eye_gym.plant.pretension` (Eq. (22)), which validate their arguments with these, so that
neither imports the other back.
"""

from __future__ import annotations

import numpy as np

from eye_gym.plant import kernels as K

COMMAND_LIMIT_RAD: float = 100.0
"""Largest motor-angle magnitude (rad) the plant accepts. The motors span [0, 4] rad; negative
angles (slack cables) and angles to 25x that range are physical enough to simulate, and every
integrator stays finite there (tests/test_fuzz_plant.py). From about 1e5 rad the tensions
(~1e7 N) make the 1-ms integration diverge to NaN, so such commands are an error."""

OMEGA_LIMIT_RAD_S: float = 1000.0
"""Largest angular-velocity component (rad/s) a plant state may carry: 80x the fastest human
saccade (~12 rad/s). The reference (explicit) integrator's gyroscopic term grows without bound
from a few thousand rad/s."""

TORQUE_LIMIT_NM: float = 100.0
"""Largest carried-torque component (N m) of a state vector (the cables give < 15 N m even at
:data:`COMMAND_LIMIT_RAD`)."""

_QUAT_MIN_NORM = 1e-9  # below this a quaternion has no direction to normalise to


def as_float_array(x, name: str) -> np.ndarray:
    """``x`` as a float64 array; complex, string or object input is a TypeError naming it
    (bools are taken as 0 and 1, unlike :func:`eye_gym.checks.real_array`)."""
    try:
        a = np.asarray(x)
    except (TypeError, ValueError) as e:  # ragged nested sequences
        raise ValueError(f"{name} must be an array of real numbers, got {x!r:.80}: {e}") from None
    if a.dtype.kind not in "biuf":
        raise TypeError(f"{name} must be real numbers (bool, int or float), got dtype {a.dtype}")
    return a.astype(np.float64, copy=False)


def check_commands(commands, ndim: int = 2, name: str = "commands") -> np.ndarray:
    """Validate motor commands (rad): real, last axis 6, finite, within +/-COMMAND_LIMIT_RAD.

    Args:
        commands: motor angles (rad), shape (T, 6) if ``ndim == 2`` else (6,).
        ndim: 2 for a command sequence, 1 for one command.
        name: the argument's name in error messages.

    Returns:
        A C-contiguous float64 copy or view.

    Raises:
        TypeError: for complex, string or object input.
        ValueError: for a wrong shape, NaN/inf or an angle beyond the limit.
    """
    u = as_float_array(commands, name)
    if u.ndim != ndim or u.shape[-1] != 6:
        want = "(T, 6)" if ndim == 2 else "(6,)"
        raise ValueError(f"{name} (motor angles, rad) must have shape {want}, got {u.shape}")
    if not np.all(np.isfinite(u)):
        raise ValueError(f"{name} (motor angles, rad) contain NaN or inf")
    big = np.abs(u).max(initial=0.0)
    if big > COMMAND_LIMIT_RAD:
        raise ValueError(
            f"{name} (motor angles) must lie within +/-{COMMAND_LIMIT_RAD:g} rad, got "
            f"{big:.6g} rad (the motors span [0, 4] rad)")
    return np.ascontiguousarray(u)


def check_quat(quat, name: str = "quat") -> np.ndarray:
    """A unit quaternion (w, x, y, z) from any finite, non-zero real 4-vector.

    Raises:
        TypeError: for complex, string or object input.
        ValueError: for a wrong shape, NaN/inf or a (near) zero norm.
    """
    q = as_float_array(quat, name)
    if q.shape != (4,):
        raise ValueError(f"{name} must be a quaternion (w, x, y, z) of shape (4,), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{name} must be finite, got {q.tolist()}")
    with np.errstate(over="ignore", under="ignore"):
        n = float(np.linalg.norm(q))
    if n == np.inf:  # the squares overflow (entries ~1e300): normalise a rescaled copy
        q = q / np.abs(q).max()
        n = float(np.linalg.norm(q))
    elif not n > _QUAT_MIN_NORM:
        raise ValueError(
            f"{name} must be a non-zero quaternion (norm > {_QUAT_MIN_NORM:g}), got {q.tolist()}")
    return q / n


def check_vector(x, name: str, limit: float, unit: str) -> np.ndarray:
    """A finite real 3-vector with every component within +/-``limit``."""
    v = as_float_array(x, name)
    if v.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {v.shape}")
    if not np.all(np.isfinite(v)) or np.abs(v).max() > limit:
        raise ValueError(
            f"{name} must be finite with components within +/-{limit:g} {unit}, got {v.tolist()}")
    return v


def check_state(state, name: str = "state") -> np.ndarray:
    """A validated copy of a plant state vector (10,): unit quaternion, omega (rad/s) and tau
    (N m) within :data:`OMEGA_LIMIT_RAD_S` and :data:`TORQUE_LIMIT_NM`.

    Raises:
        TypeError: for complex, string or object input.
        ValueError: for a wrong shape, NaN/inf, a zero quaternion or a component out of range.
    """
    s = as_float_array(state, name)
    if s.shape != (K.STATE_SIZE,):
        raise ValueError(
            f"{name} must be a plant state vector of shape ({K.STATE_SIZE},) (quat, omega rad/s, "
            f"tau N m), got {s.shape}")
    out = np.empty(K.STATE_SIZE)
    out[0:4] = check_quat(s[0:4], f"{name}[0:4] (quaternion)")
    out[4:7] = check_vector(s[4:7], f"{name}[4:7] (omega)", OMEGA_LIMIT_RAD_S, "rad/s")
    out[7:10] = check_vector(s[7:10], f"{name}[7:10] (tau)", TORQUE_LIMIT_NM, "N m")
    return out
