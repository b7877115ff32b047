"""The SQP machinery, narx-sqp and plant-sqp."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from eye_gym.agents.narx_sqp import NarxPlanner, NarxSQPPolicy
from eye_gym.agents.plant_sqp import PlantProblem, PlantSQPPolicy
from eye_gym.agents.sqp_common import (
    duration_grid,
    fit_coefficients,
    gaussian_basis,
    n_basis,
    solve_inner,
)
from eye_gym.cost import CostParams
from eye_gym.envs.bioeye import BioEyeEnv
from eye_gym.models.narx import load_narx

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def model():
    return load_narx()


@pytest.fixture
def env():
    e = BioEyeEnv()
    yield e
    e.close()


def _episode(env, policy, goal, start="zero"):
    obs, info = env.reset(options={"goal": goal, "start": start})
    policy.reset(env, obs, info)
    ret, done = 0.0, False
    while not done:
        obs, r, done, _, info = env.step(policy.act(obs))
        ret += r
    return -ret, info


@pytest.mark.parametrize("n,K", [(2, 5), (5, 12), (50, 75), (13, 13)])
def test_basis_is_a_partition_of_unity(n, K):
    Phi = gaussian_basis(n, K)
    assert Phi.shape == (n, K)
    assert np.all(Phi >= 0.0)
    np.testing.assert_allclose(Phi.sum(axis=0), 1.0, atol=1e-12)
    # each Gaussian peaks at its own centre (the exponent is negative)
    assert np.all(np.diff(np.argmax(Phi, axis=1)) >= 0)


def test_bounds_on_coefficients_bound_the_commands():
    rng = np.random.default_rng(0)
    Phi = gaussian_basis(20, 33)
    M = rng.uniform(0.0, 3.0, (6, 20))
    U = (M @ Phi).T
    assert U.min() >= 0.0 and U.max() <= 3.0
    np.testing.assert_allclose(((np.full((6, 20), 2.0)) @ Phi).T, 2.0)
    np.testing.assert_allclose((fit_coefficients(U, Phi, 3.0) @ Phi).T, U, atol=1e-8)


def test_basis_count_and_duration_grid():
    assert duration_grid(CostParams(), 3.0, 10) == [7, 14, 21, 28, 35, 42, 49, 56, 63, 70]
    assert [n_basis(T) for T in (7, 35, 70)] == [5, 25, 50]
    with pytest.raises(ValueError):
        n_basis(0)


def test_narx_gradient_matches_torch_autograd(model):
    planner_n = NarxPlanner(model, CostParams(), backend="numba")
    planner_t = NarxPlanner(model, CostParams(), backend="torch")
    rng = np.random.default_rng(1)
    xh = np.tile([0.0, 0.01, -0.02, 0.0, 0.1, 0.0], (4, 1))
    up = np.full((1, 6), 2.0)
    U = rng.uniform(0.5, 2.5, (25, 6))
    Jn, Gn = planner_n.fun_grad(xh, up, (0.0, -0.2), 20)(U)
    Jt, Gt = planner_t.fun_grad(xh, up, (0.0, -0.2), 20)(U)
    assert Jn == pytest.approx(Jt, rel=1e-12)
    np.testing.assert_allclose(Gn, Gt, atol=1e-9 * max(1.0, np.abs(Gt).max()))


def test_narx_sqp_reduces_cost(model, env):
    env.reset(options={"goal": (15.0, 0.0), "start": "zero"})
    planner = NarxPlanner(model, env.cost)
    xh = np.zeros((4, 6))
    res = planner.plan(xh, env.u_hold[None], env.goal_rotvec[1:], durations=[21], maxiter=8)
    row = res["table"][0]
    assert row["J_plan"] < 0.5 * row["J_init"]
    assert res["commands"].shape == (21 + env.cost.window, 6)
    assert res["commands"].min() >= 0.0 and res["commands"].max() <= env.u_max


def test_narx_sqp_policy_in_env_and_continuous_history(env):
    pol = NarxSQPPolicy(d=3, maxiter=6)
    J1, info1 = _episode(env, pol, (12.0, 0.0), start="zero")
    assert pol.plan_info["continuous"] is False
    assert len(pol.plan_info["table"]) == 3
    rows = pol.plan_info["per_T"]  # Fig. 7 rows: planned J = its weighted partials
    for r in rows:
        assert r["J"] == pytest.approx(r["wJ_A"] + r["wJ_E"] + r["wJ_D"], rel=1e-9)
    assert info1["gaze_error_deg"] < 6.0  # a coarse plan still moves most of the way
    u_last = pol._played.copy()
    pretension = pol.u_pretension.copy()
    _episode(env, pol, (0.0, 8.0), start="continuous")
    assert pol.plan_info["continuous"] is True
    np.testing.assert_allclose(pol.plan_info["u_prev"], u_last)  # no new pretension
    np.testing.assert_array_equal(pol.u_pretension, pretension)  # set once
    _episode(env, pol, (-10.0, 0.0), start="zero")
    assert pol.plan_info["continuous"] is False
    np.testing.assert_allclose(pol.plan_info["u_prev"], pretension)


def test_plant_gradient_matches_finite_differences(env):
    env.reset(options={"goal": (10.0, 0.0), "start": "zero"})
    prob = PlantProblem.from_env(env)
    rng = np.random.default_rng(2)
    U = np.clip(env.u_hold + rng.normal(0.0, 0.3, (15, 6)), 0.0, 3.0)
    J, G = prob.fun_grad(10)(U)
    assert J == pytest.approx(prob.fixed_T_cost(U, 10), rel=1e-12)
    e = 1e-5
    for k, m in ((0, 3), (7, 1), (12, 5)):
        Up, Um = U.copy(), U.copy()
        Up[k, m] += e
        Um[k, m] -= e
        fd = (prob.fixed_T_cost(Up, 10) - prob.fixed_T_cost(Um, 10)) / (2 * e)
        assert G[k, m] == pytest.approx(fd, rel=1e-5, abs=1e-8)


def test_plant_sqp_never_worse_than_warm_start_and_matches_env(env):
    env.reset(options={"goal": (8.0, 0.0), "start": "zero"})
    u = env.u_hold.copy()
    pulse, step_ = u.copy(), u.copy()
    pulse[3] += 0.6
    pulse[1] -= 0.6
    step_[3] += 0.06
    step_[1] -= 0.06
    warm = np.vstack([np.tile(pulse, (5, 1)), np.tile(step_, (20, 1))])
    pol = PlantSQPPolicy(warm_starts=[warm], warm_policies=(), maxiter=6, polish=1,
                         raw_polish=False)
    J_env, _ = _episode(env, pol, (8.0, 0.0))
    info = pol.plan_info
    J_warm = info["log"][0]["J_true"]
    assert info["log"][0]["source"] == "given0"
    assert info["J"] <= J_warm
    assert info["J"] == min(r["J_true"] for r in info["log"])
    assert J_env == pytest.approx(info["J"], rel=1e-4)  # the env pays the planned true cost


def test_solve_inner_rejects_bad_method():
    with pytest.raises(ValueError):
        solve_inner(lambda U: (0.0, np.zeros_like(U)), gaussian_basis(2, 4), np.ones((6, 2)), 3.0,
                    method="nope")


# plant-sqp on the paper set, zero-initial, from docs/results/saccades.csv (the full run of the
# README): label -> (J, T samples, final gaze error deg). D11.3 is reproducible to 5e-6; R22.6
# and RD22.6 sit on flat optima: across numba targets (host vs NUMBA_CPU_NAME=generic, fresh
# caches) their J moved by 1.3e-4 and 5.6e-5, RD22.6's T by one sample, their final commands
# by 0.115 and 0.152 rad (docs/listing.md, "Reproducibility").
STORED_PLANT_SQP = {"D11.3": (0.7828604598192002, 15, 0.13416943345111046),
                    "R22.6": (0.8708737307014449, 27, 0.04699962071512061),
                    "RD22.6": (0.8862140860566343, 30, 0.03236647217055855)}


def test_plant_sqp_reproduces_the_stored_results_at_their_stable_digits(env):
    """plant-sqp's stored results hold on another machine at the digits docs/listing.md
    calls stable, and only those: J per saccade to 5e-4 relative, the saccade end to one sample,
    the final gaze to 0.01 deg; the commands are not compared (flat optima)."""
    from eye_gym.evaluation import run_saccade
    from eye_gym.saccade_sets import paper_set

    by_label = {s.label: s for s in paper_set().saccades}
    for label, (J_ref, T_ref, err_ref) in STORED_PLANT_SQP.items():
        rec = run_saccade(env, PlantSQPPolicy(), by_label[label].goal_azel, "zero", seed=0)
        assert rec.J == pytest.approx(J_ref, rel=5e-4), label  # measured <= 1.3e-4
        assert abs(rec.cost["T"] - T_ref) <= 1, label  # measured: RD22.6 30 / 31
        assert abs(rec.info["gaze_error_deg"] - err_ref) <= 0.01, label  # measured <= 0.0018
