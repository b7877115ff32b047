"""The linear-QP reference controller (eye_gym.agents.linear_qp)."""

import numpy as np
import pytest
from conftest import EPS, return_rtol

from eye_gym import rotations as rot
from eye_gym.agents.linear_qp import CondensedQP, LinearQPPolicy, solve_fixed_horizon
from eye_gym.cost import CostParams, episode_cost
from eye_gym.envs import BioEyeEnv
from eye_gym.models.linear import linearize
from eye_gym.params import U_MAX
from eye_gym.plant import EyePlant
from eye_gym.plant.adjoint import plan_cost_grad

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
    # the QP's own partials are the cost module's terms on the predicted trajectory, to the
    # rounding of two computations of the outputs y = G du + g (the QP's dot products of 6 N
    # terms; the model's simulation, as many): 2 x 6 N EPS of |G| |du| + |g| each, moving
    # |y|^2 by 2 |y|_1 that; the energy's jumps are of the commands (<= U_MAX, 2 roundings
    # each) or of du; the same duration_cost. Measured rel: J_A 5.5e-14, J_E 1.6e-16, J_D 0
    du = (U - MODEL.u_bar).ravel()
    g = qp.offsets(MODEL, goal, np.zeros(6))
    y = qp.G @ du + g
    dy = 2 * 6 * qp.N * EPS * float((np.abs(qp.G) @ np.abs(du) + np.abs(g)).max())
    assert terms.J_accuracy == pytest.approx(
        sol.J_A, rel=0, abs=2 * np.abs(y).sum() * dy + len(y) * EPS * sol.J_A)
    jumps = np.abs(np.diff(np.vstack([MODEL.u_bar, U]), axis=0)).sum()
    assert terms.J_energy == pytest.approx(
        sol.J_E, rel=0, abs=2 * jumps * 2 * EPS * U_MAX + (6 * qp.N + 2) * EPS * sol.J_E)
    assert terms.J_duration == sol.J_D  # exact: the same duration_cost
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
    # a bound is active, to clarabel's feasibility tolerance (qp_settings: 1e-10 of the
    # bounds' size, <= U_MAX); measured: 8.2e-12 rad from 0
    tol = 1e-10 * U_MAX
    assert np.isclose(sol.commands.min(), 0.0, atol=tol) or np.isclose(
        sol.commands.max(), U_MAX, atol=tol)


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
    # the env's return is the plant cost of the played plan by the 10% rule; the env plays it
    # through float32 actions, each command within 2^-24 |u - u_hold| of the plan's, which
    # moves J by at most the plant's exact gradient (at the episode's T) times that, to first
    # order, plus the return's rounding; measured rel 8.8e-10
    T = round(info["saccade_end_ms"] / env.control_dt_ms)
    _, G = plan_cost_grad(env.plant, env.start_state.to_vector(), cmds, env.u_hold,
                          env.goal_rotvec[1:], T, env.n_ms, env.cost)
    f32 = float(np.sum(np.abs(G) * 2.0**-24 * np.abs(cmds - env.u_hold)))
    assert -ret == pytest.approx(best["rule_J"], rel=return_rtol(len(cmds)), abs=f32)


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
