"""Property-based fuzz of BioEye-v0 (issue 9): env kwargs, reset options and actions, single and
batched env. Every case gives a valid finite step inside the observation bounds, or a
``ValueError``/``TypeError`` whose message names the argument; never NaN/inf, a hang or a crash.

The ``eye_gym-ci`` profile is derandomized (a fixed seed per test) with no deadline, so CI runs
the same cases every time; about 5,400 cases in all.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from eye_gym.envs import BioEyeEnv  # noqa: E402
from eye_gym.envs.episode import START_MODES  # noqa: E402
from eye_gym.envs.vector import BioEyeVectorEnv  # noqa: E402

settings.register_profile("eye_gym-ci", deadline=None, derandomize=True, database=None,
                          print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                                 HealthCheck.filter_too_much])
CI = settings.get_profile("eye_gym-ci")

nan, inf = float("nan"), float("inf")
weird = st.sampled_from([nan, inf, -inf, 0.0, -1.0, 1e9, -1e300, 1e-300, "3", None, True,
                         1j, [1.0], (2.0, 3.0)])
real = st.floats(allow_nan=True, allow_infinity=True, width=64)

kwargs_st = st.fixed_dictionaries({}, optional={
    "control_dt_ms": st.one_of(st.sampled_from([1, 2, 3, 5, 10, 1000, 1001, 2.5]),
                               st.integers(-5, 2000), weird),
    "pretension_theta": st.one_of(st.floats(0.5, 3.0), real, weird),
    "u_max": st.one_of(st.floats(2.0, 8.0), real, weird),
    "oculomotor_range_deg": st.one_of(st.floats(5.0, 90.0), real, weird),
    "random_start_max_deg": st.one_of(st.floats(0.0, 40.0), real, weird),
    "goal_amplitude_deg": st.one_of(st.tuples(st.floats(0.1, 40.0), st.floats(0.1, 60.0)),
                                    st.tuples(real, real), weird),
    "start_mode": st.one_of(st.sampled_from(START_MODES), st.text(max_size=5), weird),
    "lambda_energy": st.one_of(st.none(), st.floats(0.0, 10.0), real, weird),
    "beta": st.one_of(st.none(), st.floats(0.0, 1.0), real, weird),
    "cost": st.one_of(st.sampled_from(["default", "paper-linear", "nope", 3,
                                       {"lambda_accuracy": nan}, {"window": 0},
                                       {"window": 2.5}, {"lambda_energy": True},
                                       {"lambda_energy": "0.04"}, {"t_max_ms": 1e7}]),
                      st.none()),
    "integrator": st.sampled_from(["rk4", "reference", "euler", 7]),
})

start_st = st.one_of(
    st.sampled_from(START_MODES + ("sideways",)),
    st.tuples(st.floats(-60, 60), st.floats(-60, 60)),  # (azimuth, elevation) deg
    st.tuples(real, real),
    st.lists(st.floats(-2, 2), min_size=4, max_size=4),  # quaternions, any torsion
    st.lists(real, min_size=0, max_size=5),
    weird,
)
goal_st = st.one_of(st.none(), st.tuples(st.floats(-50, 50), st.floats(-50, 50)),
                    st.tuples(real, real), st.lists(real, max_size=3), weird)
options_st = st.one_of(st.none(), st.fixed_dictionaries({}, optional={
    "start": start_st, "goal": goal_st, "colour": st.just(1)}), weird)

action_st = st.one_of(
    st.lists(st.floats(-1, 1, width=32), min_size=6, max_size=6),
    st.lists(st.floats(-1e6, 1e6), min_size=6, max_size=6),
    st.lists(real, min_size=6, max_size=6),
    st.lists(st.floats(-1, 1), min_size=0, max_size=8),
    st.sampled_from([[1j] * 6, ["a"] * 6, [[0.0] * 6], None]),
)


def names_one(err: Exception, names) -> bool:
    return any(n in str(err) for n in names)


@functools.lru_cache(maxsize=8)
def cached_env(start_mode: str) -> BioEyeEnv:
    return BioEyeEnv(start_mode=start_mode)


def check_step(env, out) -> bool:
    obs, r, term, trunc, info = out
    assert np.isfinite(obs).all() and math.isfinite(r), (obs, r)
    assert env.observation_space.contains(obs), obs
    assert np.isfinite(info["rotvec"]).all() and np.isfinite(info["tension"]).all()
    assert isinstance(term, bool) and trunc is False
    return term


def play(env, actions) -> None:
    """Step ``actions`` (resetting where an episode ends); bad actions must raise naming it."""
    for a in actions:
        try:
            out = env.step(np.asarray(a) if a is not None else a)
        except (ValueError, TypeError) as e:
            assert names_one(e, ["action"]), e
            continue
        if check_step(env, out):
            env.reset()


@settings(CI, max_examples=1500)
@given(kwargs=kwargs_st, seed=st.integers(0, 2**32 - 1), actions=st.lists(action_st, max_size=4))
def test_fuzz_constructor_arguments(kwargs, seed, actions):
    try:
        env = BioEyeEnv(**kwargs)
    except (ValueError, TypeError) as e:
        assert names_one(e, list(kwargs) + ["goal_amplitude_deg"]), (kwargs, e)
        return
    obs, info = env.reset(seed=seed)
    assert np.isfinite(obs).all() and env.observation_space.contains(obs)
    play(env, actions)


@settings(CI, max_examples=2000)
@given(mode=st.sampled_from(START_MODES), options=options_st, seed=st.integers(0, 2**32 - 1),
       warm=st.integers(0, 1), actions=st.lists(action_st, max_size=5))
def test_fuzz_reset_options_and_actions(mode, options, seed, warm, actions):
    env = cached_env(mode)
    env.reset(seed=seed)
    for _ in range(warm):  # finish episodes so that "continuous"/"chain" carry something
        while not check_step(env, env.step(env.np_random.uniform(-1, 1, 6).astype(np.float32))):
            pass
        env.reset()
    try:
        obs, info = env.reset(options=options)
    except (ValueError, TypeError) as e:
        assert names_one(e, ["options"]), (options, e)
        env.reset()
        return
    assert np.isfinite(obs).all() and env.observation_space.contains(obs)
    assert info["start_fallback"] in ("", "nearest", "primary")
    play(env, actions)


@settings(CI, max_examples=1500)
@given(mode=st.sampled_from(START_MODES), seed=st.integers(0, 2**32 - 1),
       actions=st.lists(st.one_of(st.lists(st.floats(-3, 3), min_size=6, max_size=6),
                                  st.sampled_from([[-1.0] * 6, [1.0] * 6, [0.0] * 6])),
                        min_size=1, max_size=25))
def test_fuzz_long_action_sequences_stay_finite(mode, seed, actions):
    env = cached_env(mode)
    env.reset(seed=seed)
    for a in actions:
        if check_step(env, env.step(np.asarray(a, np.float32))):
            env.reset()


@settings(CI, max_examples=400)
@given(mode=st.sampled_from(START_MODES), same_step=st.booleans(),
       seed=st.one_of(st.integers(0, 2**31), st.lists(st.one_of(st.none(), st.integers(-2, 99)),
                                                       min_size=2, max_size=4), weird),
       options=st.one_of(options_st, st.fixed_dictionaries({"goals": st.lists(
           st.tuples(st.floats(-60, 60), st.floats(-60, 60)), min_size=2, max_size=4)})),
       actions=st.lists(st.floats(-2, 2), min_size=18, max_size=18), steps=st.integers(1, 60))
def test_fuzz_batched_env(mode, same_step, seed, options, actions, steps):
    venv = BioEyeVectorEnv(3, autoreset_mode="SameStep" if same_step else "NextStep",
                           start_mode=mode)
    try:
        venv.reset(seed=seed)
    except (ValueError, TypeError) as e:
        assert names_one(e, ["seed"]), (seed, e)
        venv.reset(seed=0)
    try:
        obs, _ = venv.reset(options=options)
    except (ValueError, TypeError) as e:
        assert names_one(e, ["options"]), (options, e)
        obs, _ = venv.reset()
    a = np.asarray(actions, np.float32).reshape(3, 6)
    for _ in range(steps):
        obs, r, term, trunc, info = venv.step(a)
        assert np.isfinite(obs).all() and np.isfinite(r).all()
        assert venv.observation_space.contains(obs)
        if "final_obs" in info:
            assert np.isfinite(info["final_obs"]).all()


COST_FIELDS = ("lambda_accuracy", "lambda_duration", "lambda_energy", "beta", "omega_scale",
               "window", "t_max_ms", "end_fraction", "min_peak_speed", "torsion_weight",
               "lambda_fixation", "fixation_tension", "fixation_torque_weight")


@settings(CI, max_examples=800)
@given(fields=st.fixed_dictionaries({}, optional={
    f: st.one_of(st.floats(0.0, 2000.0), st.integers(-5, 2000), real, weird,
                 st.sampled_from([np.True_, np.float32(0.5), np.int64(7), 1e308, 10**400]))
    for f in COST_FIELDS}))
def test_fuzz_cost_params(fields):
    """CostParams(**fields) is a valid cost (every field a finite float within its bound, the
    window a whole int) equal to one built from those values, or a TypeError/ValueError naming
    a given field; never a silent coercion (issue 18 item 4)."""
    from eye_gym.cost import MAX_COST_CONSTANT, MAX_T_MAX_MS, MAX_WINDOW, CostParams

    try:
        c = CostParams(**fields)
    except (TypeError, ValueError) as e:
        assert names_one(e, [f"CostParams.{f}" for f in fields]), (fields, e)
        return
    for f, v in fields.items():
        assert not isinstance(v, (bool, np.bool_, str)), (f, v)
        assert float(getattr(c, f)) == float(v), (f, v)  # the value given, not a rounding
    assert isinstance(c.window, int) and 1 <= c.window <= MAX_WINDOW
    assert 0 < c.t_max_ms <= MAX_T_MAX_MS and 0 < c.end_fraction < 1
    for f in COST_FIELDS:
        assert math.isfinite(getattr(c, f)) and getattr(c, f) <= max(MAX_COST_CONSTANT, 1e3)


@settings(CI, max_examples=150)
@given(mode=st.sampled_from(["continuous", "chain"]), limit=st.integers(1, 40),
       seed=st.integers(0, 2**32 - 1), episodes=st.integers(1, 3))
def test_fuzz_carried_start_begins_where_the_eye_was(mode, limit, seed, episodes):
    """After episodes that terminate or are truncated by TimeLimit anywhere, a carried start
    begins where the eye is (or falls back, saying so)."""
    from gymnasium.wrappers import TimeLimit

    env = TimeLimit(BioEyeEnv(start_mode=mode), max_episode_steps=limit)
    env.reset(seed=seed)
    u = env.unwrapped
    for _ in range(episodes):
        while True:
            _, _, term, trunc, _ = env.step(env.np_random.uniform(-1, 1, 6).astype(np.float32))
            if term or trunc:
                break
        where = u.state_vector
        problem = u.carried_start_problem()
        _, info = env.reset()
        assert (info["start_fallback"] == "") == (problem is None), (problem, info)
        if problem is None:  # renormalised quaternion: a few ulps (measured <= 2.2e-16)
            np.testing.assert_allclose(u.start_state.quat, where[:4], rtol=0, atol=5e-16)
            if mode == "chain":
                np.testing.assert_array_equal(u.state_vector[4:7], where[4:7])
