"""The linear-QP reference controller (eye_gym.agents.linear_qp)."""

import numpy as np
import pytest

from eye_gym import rotations as rot
from eye_gym.agents.linear_qp import CondensedQP, LinearQPPolicy, solve_fixed_horizon
from eye_gym.cost import CostParams, episode_cost
from eye_gym.envs import BioEyeEnv
from eye_gym.models.linear import linearize
from eye_gym.params import U_MAX
from eye_gym.plant import EyePlant

COST = CostParams()
DT = 3.0
PLANT = EyePlant()
MODEL = linearize(PLANT, dt_ms=DT)


def qp_objective(U, goal, u_hold, cost=COST, model=MODEL):
    """Independent evaluation of the QP objective: simulate the linear model, map r linearly,
    score with eye_gym.cost.episode_cost at the planning horizon."""
    T = len(U) - cost.window
    xi = model.simulate(U)
    r = model.rotvec_linear(xi[:, :3])
    terms = episode_cost(r, xi[:, 3:], U, u_hold, goal, DT, cost, T=T)
    return cost.lambda_accuracy * terms.J_accuracy + cost.lambda_energy * terms.J_energy, terms


@pytest.mark.parametrize("T, goal_azel", [(7, (22.0, 0.0)), (31, (15.0, -10.0))])
def test_qp_bounds_and_optimality(T, goal_azel):
    goal = rot.listing_rotvec(*goal_azel)
    qp = CondensedQP(MODEL, T, COST)
    sol = solve_fixed_horizon(MODEL, qp, goal, MODEL.u_bar, COST, DT, U_MAX)
    U = sol.commands
    assert U.shape == (T + COST.window, 6)
    # inside the bounds exactly (measured: by 8.2e-12 rad at T = 7, 0.29 rad at T = 31)
    assert U.min() >= 0.0 and U.max() <= U_MAX
    f_star, terms = qp_objective(U, goal, MODEL.u_bar)
    # the QP's own partials are exactly the cost module's terms on the predicted trajectory
    # (relative error measured: J_A 5.5e-14, J_E 1.6e-16, J_D 0)
    assert terms.J_accuracy == pytest.approx(sol.J_A, rel=1.6e-13)
    assert terms.J_energy == pytest.approx(sol.J_E, rel=4.5e-16)
    assert terms.J_duration == sol.J_D
    rng = np.random.default_rng(0)
    for scale in (1e-3, 1e-2, 1e-1):
        for _ in range(5):
            Up = np.clip(U + scale * rng.normal(size=U.shape), 0.0, U_MAX)
            # no slack: every perturbation is worse (measured: by >= 1.5e-5 f*)
            assert qp_objective(Up, goal, MODEL.u_bar)[0] >= f_star


def test_short_horizon_needs_the_bounded_solver():
    goal = rot.listing_rotvec(22.0, 0.0)
    sol = solve_fixed_horizon(MODEL, CondensedQP(MODEL, 7, COST), goal, MODEL.u_bar, COST, DT,
                              U_MAX)
    assert sol.solver == "clarabel"
    # a bound is active (measured: 8.2e-12 rad from 0)
    assert np.isclose(sol.commands.min(), 0.0, atol=2.5e-11) or np.isclose(
        sol.commands.max(), U_MAX, atol=2.5e-11)


def _play(env, policy, goal, start="zero"):
    obs, info = env.reset(options={"goal": goal, "start": start})
    policy.reset(env, obs, info)
    done = False
    cmds, ret = [], 0.0
    while not done:
        obs, r, done, _, info = env.step(policy.act(obs))
        cmds.append(info["motor_angles"])
        ret += r
    return info, np.array(cmds), ret


def test_rightward_saccade_lands_with_pulse_step_pairing():
    env = BioEyeEnv()
    pol = LinearQPPolicy(evaluate_on_plant=True)
    info, cmds, ret = _play(env, pol, (15.0, 0.0))
    assert info["gaze_error_deg"] < 0.19  # measured 0.064 deg
    du = cmds - env.u_hold
    LR, MR = 3, 1
    # agonist up, antagonist down (measured +1.05 rad, -1.64 rad)
    assert du[:, LR].max() > 0.35 and du[:, MR].min() < -0.55
    assert du[-1, LR] > 0 > du[-1, MR]  # the step holds the eye to the right
    assert du[:, LR].max() > 4.3 * du[-1, LR]  # pulse above step (measured 12.8x)
    # the horizontal pair dominates a horizontal saccade (measured 6.2x)
    assert np.abs(du[:, [LR, MR]]).max() > 3 * np.abs(du[:, [0, 2, 4, 5]]).max()
    per_T = pol.plan_info["per_T"]
    assert sum(r["grid"] for r in per_T) == 10
    best = min(per_T, key=lambda r: r["J"])
    assert best["T"] == pol.plan_info["T"]
    # the env's return is the plant cost of the played plan by the 10% rule
    assert -ret == pytest.approx(best["rule_J"], rel=2.6e-9)  # measured 8.8e-10


def test_eccentric_and_continuous_starts():
    env = BioEyeEnv()
    pol = LinearQPPolicy(refine=False)
    info, _, _ = _play(env, pol, (5.0, 8.0), start=(-15.0, -5.0))
    amp = rot.angle_between_deg(rot.azel_to_gaze(-15.0, -5.0), rot.azel_to_gaze(5.0, 8.0))
    assert amp == pytest.approx(23.81, abs=0.01)
    assert info["gaze_error_deg"] < 0.84  # deg, measured 0.28 (1.2% of the amplitude)
    # a continuous sequence re-linearises at each new start
    info2, _, _ = _play(env, pol, (-5.0, -5.0), start="continuous")
    assert len(pol._models) == 2
    assert info2["gaze_error_deg"] < 0.62  # deg, measured 0.21


def test_local_goal_mapping_removes_the_r_map_overshoot():
    with pytest.raises(ValueError):
        LinearQPPolicy(goal_mapping="exact")
    env = BioEyeEnv()
    gains = {}
    for gm in ("linear", "local"):
        info, _, _ = _play(env, LinearQPPolicy(goal_mapping=gm, refine=False), (33.0, 0.0))
        reached = rot.angle_between_deg(rot.gaze_direction(info["quat"]), [1.0, 0.0, 0.0])
        gains[gm] = reached / 33.0
    # measured gains: local 1.0083, linear 1.0443
    assert abs(gains["local"] - 1.0) < abs(gains["linear"] - 1.0)
    assert abs(gains["local"] - 1.0) < 0.025
