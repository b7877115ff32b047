"""Validation of numeric arguments, shared by the plant parameters, the cost and the envs.

One rule everywhere: a number is an int or a float (Python or numpy); ``bool`` (also
``numpy.bool_``, also inside sequences and arrays), ``str``, complex and None are not numbers and
raise ``TypeError``, so that ``True`` or ``"0.04"`` never silently become 1.0 or 0.04.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

_REAL_TYPES = (int, float, np.integer, np.floating)


def is_real_number(value: Any) -> bool:
    """Whether ``value`` is a real scalar number (int or float, Python or numpy; not a bool)."""
    return isinstance(value, _REAL_TYPES) and not isinstance(value, (bool, np.bool_))


def _as_float(value: Any) -> float:
    try:
        return float(value)
    except OverflowError:  # an int beyond float64's range
        return math.inf


def real_arg(name: str, value: Any, allowed: str, ok: Callable[[float], bool]) -> float:
    """``value`` as a float after checking that it is a real number for which ``ok(v)`` holds.

    Raises:
        TypeError: not a real number (bool, str, complex, None, ...).
        ValueError: ``ok`` fails (NaN and inf fail every range); the message names ``name``,
            the value and ``allowed``.
    """
    if not is_real_number(value):
        raise TypeError(f"{name} must be a real number {allowed}, got {value!r}")
    v = _as_float(value)
    if not (math.isfinite(v) and ok(v)):
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    return v


def integer_arg(name: str, value: Any, allowed: str, ok: Callable[[int], bool]) -> int:
    """``value`` as an int after checking that it is a real number with a whole value (``5``
    and ``5.0``, not ``2.5``) for which ``ok(n)`` holds.

    Raises:
        TypeError: not a real number (bool, str, ...).
        ValueError: not a whole number, not finite, or ``ok`` fails.
    """
    if not is_real_number(value):
        raise TypeError(f"{name} must be a whole number {allowed}, got {value!r}")
    v = _as_float(value)
    if not (math.isfinite(v) and v == math.floor(v) and ok(int(v))):
        raise ValueError(f"{name} must be a whole number {allowed}, got {value!r}")
    return int(v)


def holds_bool(value: Any) -> bool:
    """Whether ``value`` is a bool or a list or tuple holding one (at any depth)."""
    if isinstance(value, (bool, np.bool_)):
        return True
    if isinstance(value, (list, tuple)):
        return any(holds_bool(v) for v in value)
    return False


def real_array(value: Any, what: str, allowed: str) -> np.ndarray:
    """``value`` as a float64 array (same shape) of real numbers.

    Raises:
        TypeError: not an array of real numbers: bools (a bool array, or a bool anywhere in
            a list or tuple), complex, strings, ragged sequences, None, ...; the message names
            ``what`` and ``allowed``.
    """
    try:
        a = np.asarray(value)
    except Exception:  # ragged sequences and the like
        raise TypeError(f"{what} must be {allowed}; got {value!r}") from None
    if a.dtype.kind not in "iuf" or holds_bool(value):
        raise TypeError(f"{what} must be {allowed} (real numbers, not bools); got {value!r}")
    return a.astype(float)


def real_vector(value: Any, what: str, allowed: str) -> np.ndarray:
    """:func:`real_array`, flattened."""
    return real_array(value, what, allowed).ravel()


def check_seed(seed: Any) -> None:
    """Raise unless ``seed`` is None or an int >= 0 (Python or numpy; not a bool: Gymnasium's
    seeding would take ``True`` as seed 1)."""
    if seed is None:
        return
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an int >= 0 or None, got {seed!r}")
    if seed < 0:
        raise ValueError(f"seed must be an int >= 0 or None, got {seed!r}")
