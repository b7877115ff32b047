"""Planning on a model other than the plant (issue 22, item 2): ``make_policy(name, model=...)``
makes every model-based controller plan on ``model`` while the env plays its own plant; the
default is the env's plant; RL agents take another plant only when told, or when it lies inside
the plant_randomization they were trained under; bad values are clear errors."""

import numpy as np
import pytest

from eye_gym.agents.base import ModelEnv
from eye_gym.agents.registry import MODEL_POLICIES, make_policy
from eye_gym.agents.rl import load_policy
from eye_gym.agents.rl.conditions import ConditionMismatch
from eye_gym.agents.rl.policy import SB3Policy
from eye_gym.envs import BioEyeEnv
from eye_gym.params import DEFAULT_PARAMS
from eye_gym.randomization import PRESETS
from eye_gym.runner import run_saccade

GOAL = (11.3, 4.0)
PERTURBED = PRESETS["orient"].draw(np.random.default_rng(3)).params
OTHER = PRESETS["orient"].draw(np.random.default_rng(4)).params
FAST = {  # cheap settings: the property holds for any
    "linear-qp": {"n_durations": 4},
    "minvar-qp": {"n_durations": 4},
    "plant-sqp": {"warm_policies": (), "maxiter": 4, "polish": 1, "raw_polish": False,
                  "refine": 0},
    "narx-sqp": {"d": 2, "maxiter": 3},
}


def _plan(policy, env) -> np.ndarray:
    """The commands (rad) an open-loop policy plans for the env's current episode."""
    return np.asarray(policy.plan(policy.planning_env(env)), float)


@pytest.mark.parametrize("name,env_plant,model", [
    ("linear-qp", DEFAULT_PARAMS, OTHER),       # a nominal env, a perturbed model
    ("minvar-qp", PERTURBED, OTHER),
    ("plant-sqp", PERTURBED, DEFAULT_PARAMS),   # a perturbed env, the nominal model
    ("narx-sqp", PERTURBED, DEFAULT_PARAMS),    # the weights of the nominal plant
])
def test_a_policy_with_model_plans_on_the_model(name, env_plant, model):
    env = BioEyeEnv(plant_params=env_plant)
    on_model = BioEyeEnv(plant_params=model)
    pol = make_policy(name, model=model, **FAST[name])
    ref = make_policy(name, **FAST[name])
    for start in ("zero", "random"):
        opts = {"goal": GOAL, "start": start}
        env.reset(seed=5, options=opts)
        on_model.reset(seed=5, options=opts)
        np.testing.assert_array_equal(env.start_state.quat, on_model.start_state.quat)
        assert not np.array_equal(env.u_hold, on_model.u_hold)  # the plants' own pretensions
        view = pol.planning_env(env)
        assert isinstance(view, ModelEnv) and view.plant.params == model
        assert view.played_plant is env.plant
        np.testing.assert_array_equal(view.u_hold, on_model.u_hold)  # the model's rest
        # the same code on the same numbers, one machine: exact
        np.testing.assert_array_equal(_plan(pol, env), _plan(ref, on_model))
        # and not the plan on the env's plant (narx-sqp has no weights for that one)
        if name == "narx-sqp":
            with pytest.raises(ValueError, match=env_plant.digest()):
                _plan(ref, env)
        else:
            assert not np.array_equal(_plan(pol, env), _plan(ref, env))


def test_the_env_plays_its_own_plant_and_the_default_is_unchanged():
    """The trajectory of a policy with a model is the env plant's response to the played
    commands (a replay on an env of that plant is the same record, on the model's it is
    not); without a model the records are those of today's policy, bit for bit."""
    from eye_gym.agents.base import CallablePolicy

    kw = FAST["plant-sqp"]
    rec = run_saccade(BioEyeEnv(plant_params=PERTURBED),
                      make_policy("plant-sqp", model=DEFAULT_PARAMS, **kw), GOAL)

    def replay(env_plant):
        actions = iter(rec.actions)
        return run_saccade(BioEyeEnv(plant_params=env_plant),
                           CallablePolicy(lambda obs: next(actions)), GOAL)

    same, other = replay(PERTURBED), replay(DEFAULT_PARAMS)
    np.testing.assert_array_equal(rec.quat, same.quat)
    assert rec.cost["J"] == same.cost["J"]
    assert not np.array_equal(rec.quat[:len(other.quat)], other.quat[:len(rec.quat)])
    for name in ("linear-qp", "plant-sqp"):
        a = run_saccade(BioEyeEnv(plant_params=PERTURBED), make_policy(name, **FAST[name]),
                        GOAL)
        b = run_saccade(BioEyeEnv(plant_params=PERTURBED),
                        make_policy(name, model=None, **FAST[name]), GOAL)
        np.testing.assert_array_equal(a.actions, b.actions)
        np.testing.assert_array_equal(a.quat, b.quat)
    env = BioEyeEnv()
    assert make_policy("linear-qp").planning_env(env) is env


def test_plant_mpc_plans_on_the_model_and_replans_from_the_true_state():
    kw = {"warm_policies": (), "maxiter": 4, "polish": 1, "raw_polish": False, "refine": 0}
    replan = {"maxiter": 4}
    env = BioEyeEnv(plant_params=PERTURBED)
    pol = make_policy("plant-mpc", model=DEFAULT_PARAMS, every=10, replan=replan, **kw)
    ref = make_policy("plant-mpc", every=10, replan=replan, **kw)
    on_model = BioEyeEnv()
    for e, p in ((env, pol), (on_model, ref)):
        obs, info = e.reset(options={"goal": GOAL})
        p.reset(e, obs, info)
    assert pol.plan_info["J_first"] == ref.plan_info["J_first"]  # exact: the same problem
    assert pol.plan_info["T_first"] == ref.plan_info["T_first"]
    rec = run_saccade(env, pol, GOAL)
    assert pol.plan_info["replans"]  # it re-planned from the perturbed plant's states
    assert rec.cost["J"] > 0.0


def test_bad_model_values_are_errors_naming_the_argument():
    with pytest.raises(TypeError, match=r"model must be a PlantParams.*got int"):
        make_policy("linear-qp", model=3)
    with pytest.raises(TypeError, match=r"model: PlantParams has no field.*'cable_kk'"):
        make_policy("plant-sqp", model={"cable_kk": 20.0})
    with pytest.raises(ValueError, match=r"model: .*cable_k"):
        make_policy("plant-sqp", model={"cable_k": -1.0})
    with pytest.raises(ValueError, match=r"model: policy 'zero' plans on no model.*linear-qp"):
        make_policy("zero", model=DEFAULT_PARAMS)
    with pytest.raises(ValueError, match=r"model: policy 'ppo' plans on no model.*"
                                         r"allow_mismatch"):
        make_policy("ppo", model={"cable_path": "wrapped"})
    # narx-sqp: the weights of the model's plant, by digest; none for a perturbed plant
    with pytest.raises(ValueError, match=rf"model: narx-sqp .*{PERTURBED.digest()}.*shipped "
                                         r"weights cover"):
        make_policy("narx-sqp", model=PERTURBED)
    pol = make_policy("narx-sqp", model={"cable_path": "wrapped"})  # its shipped weights
    assert pol._model.meta["plant_digest"] == pol.planning_model.digest()
    assert set(MODEL_POLICIES) == {"linear-qp", "minvar-qp", "minvar-sqp", "narx-sqp",
                                   "plant-sqp", "plant-sqp-chain", "plant-mpc"}


def _reset(policy, env):
    obs, info = env.reset(options={"goal": GOAL})
    policy.reset(env, obs, info)
    return policy.plan_info.get("training_mismatch", {})


def test_rl_agents_take_another_plant_only_when_told_or_inside_their_distribution():
    ppo = load_policy("ppo")
    perturbed = BioEyeEnv(plant_params=PERTURBED)
    with pytest.raises(ConditionMismatch, match=r"plant: trained"):
        _reset(ppo, perturbed)
    allowed = load_policy("ppo", allow_mismatch="plant")
    assert set(_reset(allowed, perturbed)) == {"plant"}  # said in every record
    # the same network, declared trained under 'orient' (what ppo-dr's metadata records)
    meta = dict(ppo.metadata)
    meta["task_conditions"] = {**meta.get("task_conditions", {}),
                               "plant_randomization": PRESETS["orient"].to_dict()}
    dr = SB3Policy(ppo.model, "ppo", metadata=meta)
    assert set(_reset(dr, perturbed)) == {"plant", "plant_randomization"}  # inside: recorded
    assert set(_reset(dr, BioEyeEnv())) == {"plant_randomization"}  # the nominal plant too
    assert _reset(dr, BioEyeEnv(plant_randomization="orient")) == {}  # its training env
    stress = PRESETS["stress"].draw(np.random.default_rng(0)).params
    assert PRESETS["orient"].outside(stress)
    with pytest.raises(ConditionMismatch, match=r"outside the training plant_randomization: "
                                                r"inertia: factor"):
        _reset(dr, BioEyeEnv(plant_params=stress))
    with pytest.raises(ConditionMismatch, match=r"plant_randomization"):
        _reset(dr, BioEyeEnv(plant_randomization="stress"))  # another distribution


def test_outside_is_the_support_of_the_draw():
    spec = PRESETS["orient"]
    rng = np.random.default_rng(1)
    assert all(spec.outside(spec.draw(rng).params) == [] for _ in range(50))
    assert spec.outside(DEFAULT_PARAMS) == []
    k = DEFAULT_PARAMS.cable_k
    assert spec.outside(DEFAULT_PARAMS.replace(cable_k=k * 1.25)) == []  # the range's end
    assert spec.outside(DEFAULT_PARAMS.replace(cable_k=k * 1.2501))[0].startswith("cable_k")
    assert spec.outside(DEFAULT_PARAMS.replace(eye_radius=0.04))[0].startswith("eye_radius")
    assert spec.outside(DEFAULT_PARAMS, latency_ms=5) == ["latency_ms: 5, allowed [0, 4]"]
    pts = DEFAULT_PARAMS.head_points.copy()
    pts[2, 1] += 1.01e-3
    assert spec.outside(DEFAULT_PARAMS.replace(head_points=pts))[0].startswith("head_points")
