"""Every bad input of BioEye-v0 is a clear error where it enters (issue 9, item 4 and the env
parts of 2, 3 and 7): the message names the argument, the bad value and what is allowed."""

import re

import numpy as np
import pytest
from conftest import Q_NORMALISE, torque_rounding

from eye_gym import rotations as rot
from eye_gym.envs import BioEyeEnv
from eye_gym.envs.bioeye import MAX_CONTROL_DT_MS
from eye_gym.envs.plan import BioEyePlanEnv
from eye_gym.envs.plan_vector import BioEyePlanVectorEnv
from eye_gym.envs.vector import BioEyeVectorEnv
from eye_gym.params import PlantParams
from eye_gym.plant import EyePlant
from eye_gym.plant.plant import IntegrationDivergedError

nan, inf = float("nan"), float("inf")


@pytest.mark.parametrize("kwargs, exc, match", [
    ({"control_dt_ms": 1e9}, ValueError,
     r"control_dt_ms must be a whole number of physics steps \(PlantParams.dt = 1 ms\) in "
     r"\[1, 1000\] ms"),
    ({"control_dt_ms": 0}, ValueError, "control_dt_ms"),
    ({"control_dt_ms": 2.5}, ValueError, "control_dt_ms.*2.5"),
    ({"control_dt_ms": nan}, ValueError, "control_dt_ms.*nan"),
    ({"control_dt_ms": "3"}, TypeError, "control_dt_ms"),
    ({"pretension_theta": nan}, ValueError, "pretension_theta.*nan"),
    ({"pretension_theta": -1.0}, ValueError, "pretension_theta"),
    ({"pretension_theta": 2.0, "u_max": 2.01}, ValueError,
     "pretension_theta=2.0 with u_max=2.01 has no tensioned equilibrium"),
    ({"u_max": inf}, ValueError, r"u_max must be in \(0, 100\] rad, got inf"),
    ({"pretension_theta": 1e9}, ValueError, r"pretension_theta must be in \(0, u_max = 4\]"),
    ({"u_max": nan}, ValueError, "u_max.*nan"),
    ({"u_max": 0.0}, ValueError, "u_max"),
    ({"oculomotor_range_deg": 0.0}, ValueError, r"oculomotor_range_deg must be in \(0, 90\]"),
    ({"oculomotor_range_deg": nan}, ValueError, "oculomotor_range_deg.*nan"),
    ({"oculomotor_range_deg": 120.0}, ValueError, "oculomotor_range_deg"),
    ({"oculomotor_range_deg": 4.0}, ValueError, "goal_amplitude_deg low.*low < oculomotor"),
    ({"goal_amplitude_deg": (10.0, 5.0)}, ValueError, "goal_amplitude_deg high"),
    ({"goal_amplitude_deg": (nan, 5.0)}, ValueError, "goal_amplitude_deg low"),
    ({"goal_amplitude_deg": 5.0}, TypeError, "goal_amplitude_deg must be a pair"),
    ({"random_start_max_deg": 50.0}, ValueError, "random_start_max_deg.*oculomotor_range_deg"),
    ({"random_start_max_deg": -1.0}, ValueError, "random_start_max_deg"),
    ({"lambda_energy": nan}, ValueError, "lambda_energy.*nan"),
    ({"beta": -0.1}, ValueError, "beta"),
    ({"omega_scale": "x"}, TypeError, "omega_scale"),
    ({"cost": "nope"}, ValueError, "cost: unknown cost preset 'nope'"),
    ({"cost": 3}, TypeError, "cost"),
    ({"start_mode": "sideways"}, ValueError, "start_mode must be one of"),
    ({"start_mode": 3}, ValueError, "start_mode"),
    ({"integrator": "euler"}, ValueError, "integrator"),
    ({"plant_params": 3}, TypeError, "plant_params must be a PlantParams"),
    ({"plant_params": {"cable_k": 1.0, "spring": 2}}, TypeError, "plant_params.*'spring'"),
    ({"plant_params": {"cable_path": "curly"}}, ValueError, "plant_params.*cable_path"),
    ({"render_mode": "ascii"}, ValueError, "render_mode.*'ascii'"),
])
def test_bad_constructor_arguments_are_named(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        BioEyeEnv(**kwargs)
    with pytest.raises(exc, match=match):  # the batched env validates through the same code
        BioEyeVectorEnv(2, **kwargs)


def test_largest_control_period_steps_quickly():
    env = BioEyeEnv(control_dt_ms=MAX_CONTROL_DT_MS)
    env.reset(seed=0)
    obs, r, term, _, _ = env.step(np.zeros(6, np.float32))
    assert np.isfinite(obs).all() and np.isfinite(r)


@pytest.mark.parametrize("options, match", [
    ({"start": (nan, 0.0)}, r"options\['start'\].*finite"),
    ({"start": (0.0, 1.0, 0.0, 0.0)}, r"180.0 deg rotation.*more than 90"),  # 180 deg torsion
    ({"start": (0.0, 0.0, 0.0, 0.0)}, r"options\['start'\] quaternion must have a norm"),
    ({"start": (60.0, 0.0)}, r"options\['start'\].*outside the oculomotor range"),
    ({"start": (1.0, 2.0, 3.0)}, r"options\['start'\]"),
    ({"start": "sideways"}, r"options\['start'\] must be one of"),
    ({"goal": (nan, 0.0)}, r"options\['goal'\] must be \(azimuth_deg, elevation_deg\)"),
    ({"goal": 1j}, r"options\['goal'\] must be .*real numbers"),
    ({"goal": (70.0, 0.0)}, r"options\['goal'\].*oculomotor range"),
    ({"colour": "red"}, r"unknown reset options \['colour'\]"),
])
def test_bad_reset_options_are_named(options, match):
    for env in (BioEyeEnv(), BioEyeVectorEnv(2)):
        with pytest.raises((ValueError, TypeError), match=match):
            env.reset(seed=0, options=options)


def test_a_start_without_equilibrium_is_an_error_when_asked_and_a_fallback_when_drawn():
    # with u_max = 2.2 rad Eq. (22) has a solution at 20 deg azimuth but none at 30 deg
    env = BioEyeEnv(u_max=2.2, start_mode="random", random_start_max_deg=40.0)
    with pytest.raises(ValueError, match=r"options\['start'\].*no tensioned equilibrium"):
        env.reset(seed=0, options={"start": (30.0, 0.0)})
    env.reset(seed=0, options={"start": (20.0, 0.0)})  # a feasible one still works
    kinds = set()
    for s in range(40):
        obs, info = env.reset(seed=s)
        kinds.add(info["start_fallback"])
        assert env.observation_space.contains(obs)
        # zero action holds the start still: the pretension there is an equilibrium, to its
        # rounding (3-4e-14 N m); measured 1.1e-15
        q, u = env.start_state.quat, env.u_hold
        assert np.abs(env.plant.elastic_torque(q, u)).max() < torque_rounding(
            env.plant.params, env.plant.tension(q, u))
    assert {"", "nearest"} <= kinds


def test_a_small_torsion_start_is_accepted_and_finite():
    q = rot.quat_mul(rot.axis_angle_to_quat(np.array([1.0, 0, 0]), np.radians(10.0)),
                     rot.listing_quat(10.0, 5.0))
    env = BioEyeEnv()
    obs, _ = env.reset(seed=0, options={"start": q})
    # the option, normalised (once more by the reset: not the identity in floating point);
    # measured 0
    np.testing.assert_allclose(env.start_state.quat, rot.quat_canonical(q), rtol=0,
                               atol=Q_NORMALISE)
    for _ in range(10):
        obs, r, *_ = env.step(np.zeros(6, np.float32))
        assert np.isfinite(obs).all() and np.isfinite(r) and abs(r) < 0.45  # measured max 0.15


@pytest.mark.parametrize("action, exc", [
    (np.array([0, 0, 1j, 0, 0, 0]), TypeError),
    (np.array(["a"] * 6), TypeError),
    (np.zeros(5), ValueError),
    (np.array([0, 0, np.nan, 0, 0, 0]), ValueError),
])
def test_bad_actions_are_rejected(action, exc):
    env = BioEyeEnv()
    env.reset(seed=0)
    with pytest.raises(exc, match="action"):
        env.step(action)
    venv = BioEyeVectorEnv(2)
    venv.reset(seed=0)
    with pytest.raises(exc, match="action"):
        venv.step(np.stack([action, action]) if action.shape == (6,) else np.zeros((2, 5)))


# --- issue 18 item 4: bad inputs and silent results of the adversarial pass ------------------

STIFF = PlantParams(inertia=(1e-5,) * 3, damping=(1e6,) * 3, cable_k=1e6)
"""Valid but stiff: the damping mode -D/I = -1e11 1/s is 1e8 times beyond RK4's step."""


def _all_envs(**kwargs):
    """The single, batched and plan envs built from the same BioEye arguments."""
    return [BioEyeEnv(**kwargs), BioEyeVectorEnv(2, **kwargs), BioEyePlanEnv(**kwargs),
            BioEyePlanVectorEnv(2, **kwargs)]


@pytest.mark.parametrize("integrator", ["rk4", "reference"])
def test_stiff_plant_parameters_are_an_error_at_construction(integrator):
    """Was: NaN observations, return and gaze error. The explicit integrator is linearly
    unstable at dt for these parameters, so every entry point refuses them."""
    for make in (BioEyeEnv, lambda **k: BioEyeVectorEnv(2, **k), BioEyePlanEnv,
                 lambda **k: BioEyePlanVectorEnv(2, **k)):
        with pytest.raises(IntegrationDivergedError,
                           match=rf"plant_params: PlantParams\(inertia=\[1e-05.*cable_k=1e\+06 N, "
                                 rf"dt=0.001 s\) are too stiff for the {integrator} integration"
                                 r".*use a smaller PlantParams.dt"):
            make(plant_params=STIFF, integrator=integrator)
    assert issubclass(IntegrationDivergedError, ValueError)
    # the plant's own rollout calls the same parameters diverged (one rule, one error class)
    plant = EyePlant(STIFF, integrator=integrator)
    with pytest.raises(IntegrationDivergedError, match="rollout: the integration diverged"):
        plant.rollout(np.tile(plant.pretension() + [0.5, 0, 0, 0, 0, 0], (100, 1)))


@pytest.mark.parametrize("integrator, stable_k, unstable_k", [
    ("rk4", 1.0e5, 1.2e5), ("reference", 4.0e4, 8.0e4)])
def test_the_stability_estimate_agrees_with_the_integration(integrator, stable_k, unstable_k):
    """The linearised step at rest (the construction check) on both sides of the boundary:
    accepted parameters hold a perturbed rest finitely, rejected ones diverge in a rollout,
    and the suggested dt is stable. Measured growth per step 0.954 / 1.84 (rk4) and
    0.956 / 4.34 (reference)."""
    for k, ok in ((stable_k, True), (unstable_k, False)):
        plant = EyePlant(PlantParams(cable_k=k), integrator=integrator)
        u = plant.pretension()
        U = np.tile(u, (300, 1))
        U[:20] += 0.01  # a small pulse, then the hold
        if ok:
            plant.check_integration_stable(u)
            assert np.isfinite(plant.rollout(U).omega).all()
            BioEyeEnv(plant_params=plant.params, integrator=integrator)
            continue
        with pytest.raises(IntegrationDivergedError, match=r"stable below ~([0-9.e-]+) s") as e:
            plant.check_integration_stable(u)
        with pytest.raises(IntegrationDivergedError, match="diverged"):
            plant.rollout(U)
        dt_ok = float(re.search(r"stable below ~([0-9.e-]+) s", str(e.value)).group(1))
        finer = EyePlant(PlantParams(cable_k=k, dt=0.9 * dt_ok), integrator=integrator)
        assert not finer.linear_stability(finer.pretension()).unstable


def test_default_and_undamped_plants_pass_the_stability_check():
    for p in (PlantParams(), PlantParams(damping=(0.0, 0.0, 0.0), deadzone=False),
              PlantParams(dt=0.01)):
        for integrator in ("rk4", "reference"):
            plant = EyePlant(p, integrator=integrator)
            st = plant.linear_stability(plant.pretension())
            # undamped: |eig| = 1 to rounding (measured 1 + 4e-16); default 0.998
            assert not st.unstable and st.growth < 1.0 + 1e-9, (p, integrator, st.growth)


def test_a_step_that_diverges_is_an_error_not_nan():
    """Stable at rest (accepted), but full co-contraction stiffens the cables beyond RK4's
    step: the third step's state is non-finite. Every env raises instead of returning NaN."""
    stiff = PlantParams(cable_k=1e5)
    env = BioEyeEnv(plant_params=stiff)
    env.reset(seed=0)
    with pytest.raises(IntegrationDivergedError, match=r"step: the integration diverged.*"
                                                       r"cable_k=100000 N.*call reset\(\)"):
        for _ in range(50):
            obs, r, *_ = env.step(np.ones(6, np.float32))
            assert np.isfinite(obs).all() and np.isfinite(r)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(6, np.float32))
    obs, info = env.reset()
    assert np.isfinite(obs).all() and info["start_fallback"] == ""
    venv = BioEyeVectorEnv(2, plant_params=stiff)
    venv.reset(seed=0)
    a = np.zeros((2, 6), np.float32)
    a[1] = 1.0  # only eye 1 co-contracts
    with pytest.raises(IntegrationDivergedError, match="integration of eye 1 diverged"):
        for _ in range(50):
            obs, r, *_ = venv.step(a)
            assert np.isfinite(obs).all() and np.isfinite(r).all()
    # the plan envs play through the same kernel: a non-finite state there is the same error
    for env in (BioEyePlanEnv(), BioEyePlanVectorEnv(2)):
        env.reset(seed=0)
        rows = env.eye.rows if isinstance(env, BioEyePlanEnv) else env.rows
        rows.WS[-1, 4] = np.nan  # what a diverged integration leaves
        with pytest.raises(IntegrationDivergedError, match="diverged"):
            env.step(np.zeros(env.action_space.shape, np.float32))


def _drive(env, steps: int, truncate: bool):
    """Throw the eye rightwards; returns the last info."""
    for _ in range(steps):
        _, _, term, trunc, info = env.step(np.array([0, -1, 0, 1, 0, 0], np.float32))
        if term or trunc:
            assert trunc == truncate
            return info
    raise AssertionError("the episode did not end")


@pytest.mark.parametrize("mode", ["continuous", "chain"])
def test_a_carried_start_after_a_truncation_starts_where_the_eye_stopped(mode):
    """Was: the start of the last *terminated* episode's end (20 deg), not where TimeLimit cut
    the eye (7 deg), with start_fallback ''."""
    from gymnasium.wrappers import TimeLimit

    u = BioEyeEnv(start_mode=mode)
    u.reset(seed=0, options={"goal": (20.0, 0.0)})
    end1 = _drive(u, 100, truncate=False)["quat"]  # episode 1 terminates, far right
    env = TimeLimit(u, max_episode_steps=8)
    env.reset(options={"start": "zero", "goal": (20.0, 0.0)})
    info = _drive(env, 8, truncate=True)  # episode 2 is truncated mid-flight
    state = u.state_vector
    assert rot.angle_between_deg(rot.gaze_direction(end1),
                                 rot.gaze_direction(state[:4])) > 5.0  # measured 9.6 deg
    _, info0 = env.reset()
    assert info0["start_fallback"] == ""
    if mode == "chain":  # the whole state, velocity included, and the held command
        np.testing.assert_array_equal(u.state_vector[4:7], state[4:7])
        np.testing.assert_allclose(u.state_vector[:4], state[:4], rtol=0, atol=5e-16)  # 2.2e-16
        np.testing.assert_array_equal(u.u_hold, info["motor_angles"])
        assert np.abs(state[4:7]).max() > 1.0  # it was moving (rad/s)
    else:  # at rest where it was cut
        # renormalised: a few ulps of 1 (measured 1.1e-16)
        np.testing.assert_allclose(u.start_state.quat, info["quat"], rtol=0, atol=5e-16)
        np.testing.assert_array_equal(u.state_vector[4:7], 0.0)
    # a reset without a step between starts where the eye is: at that start
    q = u.start_state.quat.copy()
    env.reset()
    np.testing.assert_allclose(u.start_state.quat, q, rtol=0, atol=5e-16)  # measured 1.1e-16


def test_control_dt_ms_is_in_ms_whatever_the_physics_step():
    """Was: control_dt_ms counted physics steps (3 steps of 10 ms: a 30-ms period)."""
    fine = PlantParams(dt=1e-4)
    for env in (BioEyeEnv(plant_params=fine), BioEyeVectorEnv(2, plant_params=fine),
                BioEyePlanEnv(plant_params=fine)):
        assert (env.n_ms, env.control_dt_ms) == (30, 3.0)
    env = BioEyeEnv(plant_params=fine)
    env.reset(seed=0)
    a = np.array([0.5, -0.5, 0.2, 0.1, 0.0, -0.3], np.float32)
    _, r, _, _, info = env.step(a)
    # one step is 3 ms of physics: the plant's own rollout of 30 rows of the command
    traj = env.plant.rollout(np.tile(env.action_to_command(a), (30, 1)))
    np.testing.assert_array_equal(info["omega"], traj.omega[-1])  # the same kernel: exact
    # and the duration term prices 3 ms: -lambda_D J_D(3 ms), J_D(t) = 1 - 1 / (1 + beta t)
    c = env.cost
    assert info["reward_duration"] == pytest.approx(
        -c.lambda_duration * (1.0 - 1.0 / (1.0 + 3.0 * c.beta)), rel=1e-14)  # measured 0
    assert BioEyeEnv(plant_params=PlantParams(dt=0.01), control_dt_ms=30).n_ms == 3
    for make in (BioEyeEnv, lambda **k: BioEyeVectorEnv(2, **k), BioEyePlanEnv):
        with pytest.raises(ValueError, match=r"control_dt_ms must be a whole number of physics "
                                             r"steps \(PlantParams.dt = 10 ms\).*got 3"):
            make(plant_params=PlantParams(dt=0.01), control_dt_ms=3)
    with pytest.raises(ValueError, match=r"control_dt_ms.*\[0.01, 10\] ms"):  # <= 1000 steps
        BioEyeEnv(plant_params=PlantParams(dt=1e-5), control_dt_ms=20)


def test_free_response_error_counts_physics_steps():
    """Table I's free response sampled every model period on a plant with a 0.5-ms step: the
    same as on the 1-ms plant to the integration error (it held 1.5 ms per 3-ms sample)."""
    from eye_gym.models.linear import free_response_error, linearize

    coarse, fine = EyePlant(), EyePlant(PlantParams(dt=5e-4))
    model = linearize(coarse, (1.0, 0.0, 0.0, 0.0), dt_ms=3.0)
    e1 = free_response_error(coarse, model, eta0=(0.0, 0.02, 0.0), horizon_ms=60)
    e2 = free_response_error(fine, model, eta0=(0.0, 0.02, 0.0), horizon_ms=60)
    assert abs(e1 - e2) < 0.1 * e1, (e1, e2)  # measured e1 0.0263, e2 0.0263


@pytest.mark.parametrize("cost, exc, match", [
    ({"t_max_ms": 1e6}, ValueError, r"CostParams.t_max_ms must be in \(0, 1000\] ms, got 1000000"),
    ({"t_max_ms": 1e7}, ValueError, "CostParams.t_max_ms.*got 10000000"),
    ({"window": 10**6}, ValueError, r"CostParams.window must be a whole number of samples in "
                                    r"\[1, 1000\]"),
    ({"window": 2.5}, ValueError, r"CostParams.window must be a whole number.*got 2.5"),
    ({"window": True}, TypeError, "CostParams.window"),
    ({"lambda_energy": True}, TypeError, r"CostParams.lambda_energy must be a real number"),
    ({"lambda_energy": "0.04"}, TypeError, r"CostParams.lambda_energy.*'0.04'"),
    ({"beta": None}, TypeError, "CostParams.beta"),
    ({"lambda_accuracy": 1e308}, ValueError,
     r"CostParams.lambda_accuracy must be in \[0, 1e\+09\]"),
    ({"end_fraction": np.True_}, TypeError, "CostParams.end_fraction"),
])
def test_cost_fields_are_checked_in_cost_params_itself(cost, exc, match):
    """Was: window 2.5 became 2, True 1.0, "0.04" 0.04, and t_max_ms 1e6 took 10 GB."""
    from eye_gym.cost import CostParams, parse_cost_spec

    with pytest.raises(exc, match=match):
        CostParams(**cost)
    with pytest.raises(exc, match="cost: " + match):  # every entry point: the env's cost dict
        BioEyeEnv(cost=cost)
    with pytest.raises(exc, match=match):
        BioEyePlanVectorEnv(2, cost=cost)
    if isinstance(next(iter(cost.values())), float):  # the CLIs' spec reads numbers
        (k, v), = cost.items()
        with pytest.raises(exc, match=k):
            parse_cost_spec(f"default:{k}={v!r}")


def test_cost_override_arguments_and_whole_floats():
    from eye_gym.cost import CostParams

    for kw, exc in (({"lambda_energy": True}, TypeError), ({"beta": "0.1"}, TypeError),
                    ({"omega_scale": 1e300}, ValueError)):
        with pytest.raises(exc, match=f"CostParams.{next(iter(kw))}"):
            BioEyeEnv(**kw)
    c = CostParams(window=7.0, t_max_ms=1000)
    assert c.window == 7 and isinstance(c.window, int) and c == CostParams(window=7,
                                                                             t_max_ms=1000.0)
    assert CostParams(window=np.int64(3)).window == 3


@pytest.mark.parametrize("field, value", [
    ("cable_k", True), ("dt", "0.001"), ("inertia", (True, True, True)),
    ("damping", ("0.04",) * 3), ("inertia", [4e-4, True, 4e-4]), ("deadzone", "no")])
def test_plant_params_take_no_bools_or_strings_for_numbers(field, value):
    with pytest.raises(TypeError, match=f"PlantParams.{field}"):
        PlantParams(**{field: value})


@pytest.mark.parametrize("make", [
    lambda: BioEyeEnv(), lambda: BioEyeVectorEnv(2), lambda: BioEyePlanEnv(),
    lambda: BioEyePlanVectorEnv(2)], ids=["single", "batched", "plan", "plan-batched"])
def test_bools_are_no_goals_starts_or_actions(make):
    """Was: (True, False) read as (1, 0) deg, while a bool keyword argument is a TypeError."""
    env = make()
    env.reset(seed=0)
    for options, what in (({"goal": (True, False)}, "options['goal']"),
                          ({"start": (True, False)}, "options['start']"),
                          ({"start": (np.True_, 0.0, 0.0, 0.0)}, "options['start']"),
                          ({"goal": [5.0, False]}, "options['goal']")):
        with pytest.raises(TypeError, match=re.escape(what) + ".*not bools"):
            env.reset(options=options)
    env.reset(seed=0)
    shape = env.action_space.shape
    mixed = np.full(shape, 0.5, dtype=object)
    mixed.flat[0] = True  # np.asarray would read [True, 0.5, ...] as floats
    for a in (np.ones(shape, bool), np.zeros(shape, bool).tolist(), mixed.tolist()):
        with pytest.raises(TypeError, match="action.*not bools"):
            env.step(a)
    obs, *_ = env.step(np.zeros(shape, np.float32))  # numbers still work
    assert np.isfinite(obs).all()


def test_start_mixture_weights_near_the_float_limit_keep_their_ratios():
    """Was: weights of 1e308 overflowed the sum and every draw was "random"."""
    from eye_gym.envs.episode import check_start_mixture, draw_start_mode

    env = BioEyeEnv(start_mode="mixture",
                    start_mixture={"zero": 1e308, "random": 1e308, "continuous": 2e307})
    rng = np.random.default_rng(0)
    n = 20000
    draws = [draw_start_mode(rng, env.rows._mix_modes, env.rows._mix_cdf) for _ in range(n)]
    for mode, p in (("zero", 1 / 2.2), ("random", 1 / 2.2), ("continuous", 0.2 / 2.2)):
        f = draws.count(mode) / n
        assert abs(f - p) < 4 * np.sqrt(p * (1 - p) / n), (mode, f)  # 4 binomial SDs
    modes, cdf = check_start_mixture({"zero": 1e308, "random": 1e308, "continuous": 0.0})
    assert modes == ("zero", "random")  # a weight of 0 is never drawn
    np.testing.assert_allclose(cdf, (0.5, 1.0), rtol=1e-15)  # measured 0
    for bad in ({"zero": inf}, {"zero": 1e308, "random": -1.0}, {"zero": 5e-324 * 0}):
        with pytest.raises(ValueError, match="start_mixture"):
            BioEyeEnv(start_mode="mixture", start_mixture=bad)
    with pytest.raises(TypeError, match="start_mixture"):
        BioEyeEnv(start_mode="mixture", start_mixture={"zero": True})
    # the plan env's mixture is BioEye's, checked by the same rule
    with pytest.raises(TypeError, match="start_mixture"):
        BioEyePlanEnv(start_mode="mixture", start_mixture={"zero": "1", "random": "1"})
    with pytest.raises(ValueError, match="start_mixture"):
        BioEyePlanEnv(start_mode="mixture", start_mixture={"zero": inf, "random": 1.0})


def test_render_before_reset_is_reset_needed():
    """Was: a frame of the zero quaternion titled "gaze (+nan, +nan)"."""
    import gymnasium as gym

    env = BioEyeEnv(render_mode="rgb_array")
    with pytest.raises(gym.error.ResetNeeded, match=r"render\(\) before reset\(\)"):
        env.render()
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3
    env.close()


def _same_step_results(a, b) -> None:
    """The same step results; ``truncated`` where not also ``terminated``: Gymnasium's
    TimeLimit (and the native envs) also truncate an episode that terminates at the limit,
    while rl_zoo3 (imported by train.py) patches TimeLimit not to."""
    (oa, ra, ta, ua, ia), (ob, rb, tb, ub, ib) = a, b
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(ra, rb)
    np.testing.assert_array_equal(ta, tb)
    np.testing.assert_array_equal(ua & ~ta, ub & ~tb)
    assert ("final_obs" in ia) == ("final_obs" in ib)
    if "final_obs" in ia:  # SyncVectorEnv's is an object array of the sub-envs' observations
        np.testing.assert_array_equal(ia["_final_obs"], ib["_final_obs"])
        for i in np.flatnonzero(ia["_final_obs"]):
            np.testing.assert_array_equal(ia["final_obs"][i], ib["final_obs"][i])


@pytest.mark.parametrize("autoreset", ["NextStep", "SameStep"])
@pytest.mark.parametrize("start_mode", ["random", "chain"])
def test_make_vec_vector_entry_point_truncates_like_sync(autoreset, start_mode):
    """Was: a TypeError from the constructor. The native batched env applies TimeLimit's rule
    and autoresets a truncated eye as SyncVectorEnv does (same bits: the same kernel)."""
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode

    mode = AutoresetMode(autoreset)
    kw = dict(num_envs=3, max_episode_steps=5, start_mode=start_mode,
              vector_kwargs={"autoreset_mode": mode})
    sync = gym.make_vec("BioEye-v0", vectorization_mode="sync", **kw)
    kw.pop("vector_kwargs")
    native = gym.make_vec("BioEye-v0", vectorization_mode="vector_entry_point",
                          autoreset_mode=mode, **kw)
    assert isinstance(native.unwrapped, BioEyeVectorEnv)
    np.testing.assert_array_equal(native.reset(seed=4)[0], sync.reset(seed=4)[0])
    rng = np.random.default_rng(0)
    truncated = 0
    for k in range(40):
        a = rng.uniform(-1, 1, (3, 6)).astype(np.float32)
        out = native.step(a)
        _same_step_results(out, sync.step(a))
        truncated += int(out[3].sum())
        if mode == AutoresetMode.NEXT_STEP:  # every 6th step resets (5 steps + the reset)
            assert out[3].all() == (k % 6 == 4), k
    assert truncated >= 3 * 6  # measured 18 (NextStep), 24 (SameStep)


@pytest.mark.parametrize("limit", [1, 2])
def test_plan_vector_env_truncates_like_sync(limit):
    import gymnasium as gym

    native = gym.make_vec("BioEyePlan-v0", num_envs=2, vectorization_mode="vector_entry_point",
                          max_episode_steps=limit)
    sync = gym.make_vec("BioEyePlan-v0", num_envs=2, vectorization_mode="sync",
                        max_episode_steps=limit)
    np.testing.assert_array_equal(native.reset(seed=1)[0], sync.reset(seed=1)[0])
    for k in range(3):
        a = np.full((2, 19), 0.1, np.float32)
        out = native.step(a)
        _same_step_results(out, sync.step(a))
        # every plan step terminates: TimeLimit truncates it too at a limit of 1 (not on the
        # next-step autoreset's step, k = 1)
        np.testing.assert_array_equal(out[3], limit == 1 and k != 1)


@pytest.mark.parametrize("bad", [0, -1, 2.5, "5"])
def test_bad_max_episode_steps_are_named(bad):
    with pytest.raises((ValueError, TypeError), match="max_episode_steps"):
        BioEyeVectorEnv(2, max_episode_steps=bad)
    with pytest.raises((ValueError, TypeError), match="max_episode_steps"):
        BioEyePlanVectorEnv(2, max_episode_steps=bad)


@pytest.mark.parametrize("options, exc, match", [
    ({"goals": 5}, ValueError, r"options\['goals'\] must be one \(azimuth_deg, elevation_deg\) "
                               r"per eye, shape \(2, 2\); got shape \(\): 5"),
    ({"goals": [(0.0, 5.0)]}, ValueError, r"shape \(2, 2\); got shape \(1, 2\)"),
    ({"goals": [0.0, 5.0]}, ValueError, r"shape \(2, 2\); got shape \(2,\)"),
    ({"goals": "ab"}, TypeError, r"options\['goals'\]"),
    ({"goals": {"a": 1}}, TypeError, r"options\['goals'\]"),
    ({"goals": [(0.0, 1.0), (2.0, "3")]}, TypeError, r"options\['goals'\]"),
    ({"goals": [(True, False), (0.0, 0.0)]}, TypeError, r"options\['goals'\].*not bools"),
    ({"goals": [(0.0, 1.0), (2.0, 3.0)], "goal": (1.0, 1.0)}, ValueError, "not both"),
])
def test_bad_per_eye_goals_say_what_shape_is_expected(options, exc, match):
    """Was: "object of type 'int' has no len()"."""
    for venv in (BioEyeVectorEnv(2), BioEyePlanVectorEnv(2)):
        with pytest.raises(exc, match=match):
            venv.reset(seed=0, options=options)
        obs, _ = venv.reset(options={"goals": np.array([[0.0, 5.0], [5.0, 0.0]])})
        np.testing.assert_array_equal(venv.goal_azel, [[0.0, 5.0], [5.0, 0.0]])


@pytest.mark.parametrize("seed, exc", [(True, TypeError), (np.True_, TypeError), (1.5, TypeError),
                                       ("3", TypeError), (-1, ValueError)])
def test_bad_seeds_are_named(seed, exc):
    """A bool seed was taken as seed 1 (Gymnasium's seeding checks ``isinstance(seed, int)``)."""
    for env in (BioEyeEnv(), BioEyePlanEnv()):
        with pytest.raises(exc, match="seed must be an int >= 0 or None"):
            env.reset(seed=seed)
    with pytest.raises((TypeError, ValueError), match="seed"):
        BioEyeVectorEnv(2).reset(seed=seed)


def test_start_mixture_draws_do_not_depend_on_the_dict_order():
    """metadata.json is written with sorted keys: an env rebuilt from it must draw the same
    start modes for the same seeds as the env it was trained on (the draw goes through the
    modes in their fixed order, not the dict's)."""
    w = {"zero": 0.25, "random": 0.25, "continuous": 0.5}
    shuffled = {"continuous": 0.5, "zero": 0.25, "random": 0.25}
    draws = []
    for mix in (w, shuffled):
        env = BioEyeEnv(start_mode="mixture", start_mixture=mix)
        env.reset(seed=3)
        modes = []
        for _ in range(60):
            env.reset()
            modes.append(str(env.rows.episode_start_mode[0]))
        draws.append(modes)
    assert draws[0] == draws[1]
    assert set(draws[0]) == {"zero", "random", "continuous"}
