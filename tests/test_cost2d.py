"""The 2-D (torsion-free) accuracy cost: cost module, env reward and linear-qp."""

from __future__ import annotations

import numpy as np
import pytest

from eye_gym.agents.linear_qp import CondensedQP, LinearQPPolicy, solve_fixed_horizon
from eye_gym.cost import (
    PRESETS,
    accuracy_sample,
    duration_cost,
    episode_cost,
    get_cost,
    weighted_accuracy_sample,
)
from eye_gym.envs import BioEyeEnv
from eye_gym.evaluation import run_saccade

GOAL = (15.0, 12.0)


def test_weighted_sample_identities():
    rng = np.random.default_rng(0)
    for x in rng.normal(0, 0.3, (50, 9)):
        full = accuracy_sample(*x)
        assert weighted_accuracy_sample(*x, 1.0) == full  # bit-identical default
        assert weighted_accuracy_sample(*x, 0.0) == pytest.approx(full - x[0] ** 2, rel=1e-12,
                                                                    abs=1e-15)
    assert get_cost("default").torsion_weight == 1.0
    assert get_cost("gaze-2d") == PRESETS["default"].replace(torsion_weight=0.0)
    with pytest.raises(ValueError, match="torsion_weight"):
        get_cost({"torsion_weight": -1.0})


def test_env_return_and_episode_cost_2d():
    """Under "gaze-2d" the env's return is -J of the torsion-free cost (checked in run_saccade),
    which is the 3-D J less lambda_A times the window's r_x^2."""
    env = BioEyeEnv(cost="gaze-2d")
    rec = run_saccade(env, LinearQPPolicy(), GOAL, seed=0)
    c3 = episode_cost(rec.rotvec, rec.omega, rec.commands, rec.u_hold, rec.goal_rotvec,
                      rec.dt_ms, "default", T=rec.cost["T"])
    T, W = rec.cost["T"], env.cost.window
    rx2 = float(np.sum(rec.rotvec[T:T + W, 0] ** 2))
    assert rec.cost["J_accuracy"] == pytest.approx(c3.J_accuracy - rx2, rel=1e-9, abs=1e-15)
    assert abs(rec.reward_sum + rec.cost["J"]) <= 1e-9 * max(1.0, rec.cost["J"])


def test_linear_qp_2d_is_optimal_for_its_cost():
    """At the same horizon the gaze-2d plan's predicted cost under the 2-D cost is no larger
    than the 3-D plan's; the 2-D plan leaves torsion free (larger lab torsion at the end)."""
    env = BioEyeEnv()
    env.reset(seed=0, options={"goal": GOAL})
    pol = LinearQPPolicy()
    model = pol.model_for(env)
    c3, c2 = get_cost("default"), get_cost("gaze-2d")
    T = 27
    q3, q2 = CondensedQP(model, T, c3), CondensedQP(model, T, c2)
    assert np.all(q2.G.reshape(c2.window, 6, -1)[:, 0] == 0.0)  # no r_x output rows
    s3 = solve_fixed_horizon(model, q3, env.goal_rotvec, env.u_hold, c3, 3.0, env.u_max)
    s2 = solve_fixed_horizon(model, q2, env.goal_rotvec, env.u_hold, c2, 3.0, env.u_max)
    du3 = (s3.commands - model.u_bar).ravel()
    y = q2.G @ du3 + q2.offsets(model, env.goal_rotvec, np.zeros(6))
    e = np.zeros(du3.size)
    e[:6] = env.u_hold - model.u_bar
    d = q2.Dm @ du3 - e
    J3_in_2d = c2.lambda_accuracy * (y @ y) + c2.lambda_energy * (d @ d) \
        + c2.lambda_duration * duration_cost(T * 3.0, c2.beta)
    assert s2.J <= J3_in_2d + 1e-12
    assert abs(s2.xi[-1, 0]) > abs(s3.xi[-1, 0])  # torsion (eta_x) left free


def test_cost2d_cli_refuses_an_agent_trained_on_another_cost(tmp_path, capsys):
    """``--runs ppo@gaze-2d`` ran the shipped PPO (trained on the 3-D cost) under the 2-D one
    without a word; it is one error line naming the differing cost field (read from the
    agent's metadata, before anything runs), as is an unknown policy."""
    from eye_gym.analysis import cost2d

    for run, message in (("ppo@gaze-2d", "argument --runs: ppo was trained under other "
                                         "conditions than this env's: cost.torsion_weight: "
                                         "trained 1.0, env 0.0."),
                         ("nope@gaze-2d", "argument --runs: unknown policy 'nope'")):
        with pytest.raises(SystemExit) as e:
            cost2d.main(["--runs", run, "--out", str(tmp_path / "o")])
        assert e.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert message in err[-1] and err[-1].startswith("python -m eye_gym.analysis.cost2d: ")
        assert not (tmp_path / "o").exists()
