"""Every bad input of BioEye-v0 is a clear error where it enters (issue 9, item 4 and the env
parts of 2, 3 and 7): the message names the argument, the bad value and what is allowed."""

import numpy as np
import pytest
from conftest import Q_NORMALISE, torque_rounding

from eye_gym import rotations as rot
from eye_gym.envs import BioEyeEnv
from eye_gym.envs.bioeye import MAX_CONTROL_DT_MS
from eye_gym.envs.vector import BioEyeVectorEnv

nan, inf = float("nan"), float("inf")


@pytest.mark.parametrize("kwargs, exc, match", [
    ({"control_dt_ms": 1e9}, ValueError, r"control_dt_ms must be a whole number of ms in \[1,"),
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
    ({"plant_params": {}}, TypeError, "plant_params"),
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
