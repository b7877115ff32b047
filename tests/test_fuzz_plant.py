"""Property-based fuzzing of the plant's public entries (issue 9): for any state, command or
orientation, valid input gives finite output and invalid input a ValueError/TypeError that names
the argument, never NaN, a crash or a write past an array.

Validity is decided here from the documented limits (:data:`COMMAND_LIMIT_RAD`,
:data:`OMEGA_LIMIT_RAD_S`, :data:`TORQUE_LIMIT_NM`, a non-zero finite quaternion), independently
of the checks in eye_gym/plant/plant.py, so both directions are tested: a valid case that raises
fails too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from eye_gym.plant import EyePlant, PlantState
from eye_gym.plant.inputs import COMMAND_LIMIT_RAD, OMEGA_LIMIT_RAD_S, TORQUE_LIMIT_NM

FUZZ = settings(derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow])
PLANTS = {"rk4": EyePlant(), "reference": EyePlant(integrator="reference")}
SPECIAL = [math.nan, math.inf, -math.inf, 1e300, -1e300, 1e6, -1e6, 0.0]

# --- strategies ------------------------------------------------------------------------------


def mostly(good, bad, one_in: int = 8):
    """``good``, except ``bad`` in one draw of ``one_in`` (hypothesis' ``one_of`` would merge
    repeated strategies, so weights are drawn explicitly)."""
    return st.integers(0, one_in - 1).flatmap(lambda i: bad if i == 0 else good)


@st.composite
def vectors(draw, n: int, lo: float, hi: float):
    """An n-vector inside [lo, hi], sometimes with an entry exactly at a limit; in one draw of 8
    one entry is replaced by an out-of-range or special value (so that with several arguments
    valid and invalid cases are both common). The plausible values come from a numpy generator
    seeded by hypothesis: one draw instead of n keeps a case at ~3 ms."""
    if n == 0:
        return []
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    v = rng.uniform(lo, hi, n).tolist()
    i = draw(st.integers(0, n - 1))
    kind = draw(st.integers(0, 7))
    if kind == 0:
        v[i] = draw(st.one_of(st.sampled_from(SPECIAL), st.floats(1.01 * hi, 2 * hi)))
    elif kind == 1:
        v[i] = draw(st.sampled_from([lo, hi]))  # the limit itself is allowed
    return v


@st.composite
def state_vectors(draw):
    q = [0.0] * 4 if draw(st.integers(0, 15)) == 0 else draw(vectors(4, -1, 1))
    w = draw(vectors(3, -OMEGA_LIMIT_RAD_S, OMEGA_LIMIT_RAD_S))
    t = draw(vectors(3, -TORQUE_LIMIT_NM, TORQUE_LIMIT_NM))
    return np.array(q + w + t)


def odd_arrays(shapes):
    """Wrong shapes, dtypes and non-arrays."""
    return st.one_of(
        st.sampled_from(shapes).map(lambda s: np.full(s, 0.5)),
        st.sampled_from([None, "abc", [1.0, "a"], 3.0, [[1.0, 2.0], [3.0]]]),
    )


def _as_dtype(x: np.ndarray, kind: str):
    with np.errstate(over="ignore"):  # 1e300 -> inf in float32 is part of the fuzz
        return _convert(x, kind)


def _convert(x: np.ndarray, kind: str):
    return {"f8": x, "f4": x.astype(np.float32), "i8": np.nan_to_num(x).clip(-1e9, 1e9)
            .astype(np.int64), "c16": x.astype(np.complex128) + 1j,
            "list": x.tolist(), "strided": np.repeat(x, 2, axis=-1)[..., ::2]}[kind]


DTYPES = mostly(st.just("f8"), st.sampled_from(["f4", "i8", "c16", "list", "strided"]), 3)


def commands(n: int | None):
    """Motor commands (6,) or (n, 6) with their dtype/container kind: mostly inside the motors'
    range [0, 4] rad, sometimes anywhere in the allowed range, one entry in 8 draws corrupted."""
    shape = (6,) if n is None else (n, 6)
    hi = mostly(st.just(4.0), st.just(COMMAND_LIMIT_RAD), 3)
    base = hi.flatmap(lambda h: vectors(6 * (1 if n is None else n), -h if h > 4 else 0.0, h))
    return st.tuples(base.map(lambda v: np.array(v, dtype=float).reshape(shape)), DTYPES)


# --- the independent validity rules ----------------------------------------------------------


def _shape(x) -> tuple | None:
    try:
        return np.shape(x)
    except ValueError:  # ragged nested lists
        return None


def _is_real_array(x, shape) -> bool:
    return isinstance(x, (np.ndarray, list)) and _shape(x) == shape \
        and np.asarray(x).dtype.kind in "biuf"


def quat_ok(q) -> bool:
    if not _is_real_array(q, (4,)):
        return False
    v = [float(a) for a in np.asarray(q)]
    if not all(math.isfinite(a) for a in v):
        return False
    return math.hypot(*v) > 1e-9  # any finite non-zero 4-vector normalises, even 1e300


def state_ok(s, need_f8: bool) -> bool:
    if need_f8 and not (isinstance(s, np.ndarray) and s.dtype == np.float64):
        return False
    if not _is_real_array(s, (10,)):
        return False
    v = np.asarray(s, float)
    return quat_ok(v[:4]) and bool(np.all(np.abs(v[4:7]) <= OMEGA_LIMIT_RAD_S)) \
        and bool(np.all(np.abs(v[7:]) <= TORQUE_LIMIT_NM))


def command_ok(u, shape) -> bool:
    return _is_real_array(u, shape) and bool(np.all(np.abs(np.asarray(u, float))
                                                    <= COMMAND_LIMIT_RAD))


def _check(call, valid: bool, names: tuple[str, ...]):
    """Run ``call``; valid input must give finite arrays, invalid input an error naming one of
    ``names``."""
    event("valid" if valid else "invalid")  # pytest --hypothesis-show-statistics
    try:
        out = call()
    except (ValueError, TypeError) as e:
        assert not valid, f"valid input raised {type(e).__name__}: {e}"
        assert any(n in str(e) for n in names), f"error does not name {names}: {e}"
        return None
    assert valid, "invalid input was accepted"
    for a in out:
        assert np.all(np.isfinite(a))
    return out


# --- properties ------------------------------------------------------------------------------


@settings(FUZZ, max_examples=1000)
@given(s=mostly(state_vectors(), odd_arrays([(4,), (11,), (2, 10), ()])),
       s_kind=DTYPES, u=commands(None),
       n_steps=mostly(st.integers(0, 20), st.sampled_from([-1, 2.5, True, "3"])),
       integ=st.sampled_from(sorted(PLANTS)))
def test_fuzz_step(s, s_kind, u, n_steps, integ):
    if isinstance(s, np.ndarray) and s.shape == (10,):
        s = _as_dtype(s, s_kind)
    u = _as_dtype(*u)
    guard = np.full(16, 7.0)  # the state lives inside a larger buffer: nothing past it moves
    if s_kind == "f8" and isinstance(s, np.ndarray) and s.ndim == 1 and s.size <= 16:
        guard[:s.size] = s
        s = guard[:s.size]
    before = s.copy() if isinstance(s, np.ndarray) else None
    valid = (state_ok(s, need_f8=True) and command_ok(u, (6,))
             and isinstance(n_steps, int) and not isinstance(n_steps, bool) and n_steps >= 0)
    out = _check(lambda: (PLANTS[integ].step(s, u, n_steps),), valid,
                 ("state", "command", "n_steps"))
    if isinstance(s, np.ndarray) and np.shares_memory(s, guard):
        np.testing.assert_array_equal(guard[s.size:], 7.0)
    if out is None and before is not None:
        np.testing.assert_array_equal(s, before)  # a rejected state is left unchanged


@settings(FUZZ, max_examples=700)
@given(s=st.one_of(mostly(state_vectors(), odd_arrays([(4,), (11,)]), 4), st.none(),
                   st.lists(st.floats(-1, 1), min_size=4, max_size=4).map(np.array)),
       as_state=st.booleans(), U=st.integers(0, 12).flatmap(commands),
       integ=st.sampled_from(sorted(PLANTS)))
def test_fuzz_rollout(s, as_state, U, integ):
    U = _as_dtype(*U)
    if as_state and isinstance(s, np.ndarray) and s.shape == (10,):
        s = PlantState(s[:4], s[4:7], s[7:])
        valid_s = state_ok(np.r_[s.quat, s.omega, s.tau], need_f8=False)
    elif s is None:
        valid_s = True
    elif _shape(s) == (4,):
        valid_s = quat_ok(s)
    else:
        valid_s = state_ok(s, need_f8=False)
    valid = valid_s and command_ok(U, (len(U), 6))
    out = _check(lambda: (lambda tr: (tr.quat, tr.omega, tr.tension, tr.final_state.omega))(
        PLANTS[integ].rollout(U, s)), valid, ("state", "commands"))
    if out is not None:
        assert out[0].shape == (len(U), 4)


@settings(FUZZ, max_examples=600)
@given(q=mostly(vectors(4, -1, 1).map(np.array), odd_arrays([(3,), (5,), (4, 1)]), 6),
       w=vectors(3, -OMEGA_LIMIT_RAD_S, OMEGA_LIMIT_RAD_S).map(np.array),
       u=commands(None))
def test_fuzz_static_quantities(q, w, u):
    plant = PLANTS["rk4"]
    u = _as_dtype(*u)
    ok_q, ok_u = quat_ok(q), command_ok(u, (6,))
    ok_w = bool(np.all(np.abs(w) <= OMEGA_LIMIT_RAD_S))
    _check(lambda: (plant.tension(q, u),), ok_q and ok_u, ("quat", "command"))
    _check(lambda: (plant.elastic_torque(q, u),), ok_q and ok_u, ("quat", "command"))
    _check(lambda: (plant.total_torque(q, w, u),), ok_q and ok_u and ok_w,
           ("quat", "omega", "command"))
    _check(lambda: (plant.moment_arms(q),), ok_q, ("quat",))
    _check(lambda: (plant.energy(q, w, u),), ok_q and ok_u and ok_w, ("quat", "omega", "command"))


@settings(FUZZ, max_examples=60)
@given(q=st.one_of(st.lists(st.floats(-0.25, 0.25), min_size=3, max_size=3)
                   .map(lambda v: np.r_[1.0, v]),
                   vectors(4, -1, 1).map(np.array)),
       theta=st.one_of(st.just(2.0), st.sampled_from([math.nan, -1.0, math.inf, 1.5])))
def test_fuzz_pretension(q, theta):
    """Pretension is finite or a clear error (a NoEquilibriumError is a ValueError too)."""
    plant = PLANTS["rk4"]
    valid = quat_ok(q) and math.isfinite(theta) and theta >= 0
    try:
        u = plant.pretension(q, theta=theta)
    except ValueError as e:
        assert valid or any(n in str(e) for n in ("quat", "theta")), e
        if valid:
            assert "no tensioned equilibrium" in str(e)  # the only error valid input may give
        return
    assert valid and np.all(np.isfinite(u)) and np.all((u >= -1e-9) & (u <= 4.0 + 1e-9))


@pytest.mark.parametrize("integ", sorted(PLANTS))
def test_limits_are_finite_corners(integ):
    """The corners of the allowed box stay finite for 200 ms with either integrator."""
    plant = PLANTS[integ]
    rng = np.random.default_rng(0)
    for _ in range(20):
        s = np.r_[rng.normal(size=4), rng.choice([-1, 1], 3) * OMEGA_LIMIT_RAD_S,
                  rng.choice([-1, 1], 3) * TORQUE_LIMIT_NM]
        U = rng.choice([-1, 1], (200, 6)) * COMMAND_LIMIT_RAD
        tr = plant.rollout(U, s)
        assert np.isfinite(tr.quat).all() and np.isfinite(tr.omega).all()
