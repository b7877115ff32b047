"""The 2-D accuracy costs: the line-of-sight term ("gaze-2d") in the cost module, the env, the
adjoint, plant-sqp, minvar-sqp, linear-qp and narx-sqp; the rotation-vector variant without
r_x ("rotvec-2d", not torsion free)."""

from __future__ import annotations

import numpy as np
import pytest

from eye_gym import rotations as rot
from eye_gym.agents.linear_qp import CondensedQP, LinearQPPolicy, solve_fixed_horizon
from eye_gym.cost import (
    PRESETS,
    CostParams,
    accuracy_sample,
    duration_cost,
    episode_cost,
    gaze_error,
    gaze_jacobian,
    get_cost,
    parse_cost_spec,
    weighted_accuracy_sample,
    window_accuracy,
)
from eye_gym.envs import BioEyeEnv
from eye_gym.evaluation import run_saccade

GOAL = (15.0, 12.0)
EPS = np.finfo(float).eps


def _torsion_about(axis, psi_rad, q):
    """q turned by psi about the head-frame ``axis`` (unit): R(axis, psi) R(q)."""
    return rot.quat_mul(rot.axis_angle_to_quat(axis, psi_rad), q)


def test_weighted_sample_identities():
    rng = np.random.default_rng(0)
    for x in rng.normal(0, 0.3, (50, 9)):
        full = accuracy_sample(*x)
        assert weighted_accuracy_sample(*x, 1.0) == full  # bit-identical default
        assert weighted_accuracy_sample(*x, 0.0) == pytest.approx(full - x[0] ** 2, rel=1e-12,
                                                                    abs=1e-15)
    assert get_cost("default").torsion_weight == 1.0
    assert get_cost("rotvec-2d") == PRESETS["default"].replace(torsion_weight=0.0)
    assert get_cost("gaze-2d") == PRESETS["default"].replace(accuracy="gaze", torsion_weight=0.0)
    assert get_cost("gaze-2d-fixation") == get_cost("gaze-2d").replace(lambda_fixation=0.01)
    assert parse_cost_spec("gaze-2d-fixation:accuracy=rotvec") == get_cost("rotvec-2d-fixation")
    with pytest.raises(ValueError, match="torsion_weight"):
        get_cost({"torsion_weight": -1.0})
    with pytest.raises(ValueError, match="accuracy must be one of \\('rotvec', 'gaze'\\), "
                                         "got 'gaze-2d'"):
        CostParams(accuracy="gaze-2d")
    with pytest.raises(ValueError, match="torsion_weight must be 0 with accuracy='gaze'.*1.0"):
        CostParams(accuracy="gaze")


def test_gaze_error_ignores_torsion_about_the_line_of_sight():
    """Turning an orientation about its own line of sight leaves the gaze term unchanged to
    rounding (|g - t| = 2 sqrt(e) carries a few ulps), at any gaze error; the rotation-vector
    variant without r_x ("rotvec-2d") charges tan^2(psi/2) |r_G|^2 for the same turn at the goal
    (the audit's 6.3e-4 over W = 5 samples for psi = 5 deg at (-15, -25) deg)."""
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(300):
        gy, gz = rot.listing_rotvec(*rng.uniform(-35, 35, 2))[1:]
        q = rot.listing_quat(*rng.uniform(-35, 35, 2))
        q = _torsion_about(rot.gaze_direction(q), np.radians(rng.uniform(-10, 10)), q)
        e = gaze_error(*rot.quat_to_rotvec(q), gy, gz)
        q2 = _torsion_about(rot.gaze_direction(q), np.radians(rng.uniform(-30, 30)), q)
        worst = max(worst, abs(gaze_error(*rot.quat_to_rotvec(q2), gy, gz) - e)
                    / (EPS * np.sqrt(e)))
    assert worst < 8.0  # measured 1.5 (ulps of sqrt(e))
    qG = rot.listing_quat(-15.0, -25.0)
    rG = rot.quat_to_rotvec(qG)
    q = _torsion_about(rot.gaze_direction(qG), np.radians(5.0), qG)
    r = rot.quat_to_rotvec(q)
    assert gaze_error(*r, rG[1], rG[2]) < 1e-30  # measured 5.6e-33
    old = 5 * weighted_accuracy_sample(*r, 0.0, 0.0, 0.0, rG[1], rG[2], 0.02, 0.0)
    assert old == pytest.approx(5 * np.tan(np.radians(2.5)) ** 2 * (rG @ rG), rel=1e-14)
    assert old == pytest.approx(6.33e-4, abs=1e-6)  # measured 6.331e-4
    # and r_x at fixed (r_y, r_z), free under "rotvec-2d", moves the gaze: 1 deg of it at
    # (22.6, 22.6) deg (31.5 deg eccentric) turns the gaze by 0.26 deg, which "gaze-2d" prices
    rG = rot.listing_rotvec(22.6, 22.6)
    r = rG + np.array([np.tan(np.radians(0.5)), 0.0, 0.0])
    assert weighted_accuracy_sample(*r, 0.0, 0.0, 0.0, rG[1], rG[2], 0.02, 0.0) == 0.0
    delta = np.radians(rot.angle_between_deg(rot.gaze_direction(rot.rotvec_to_quat(r)),
                                             rot.gaze_direction(rot.rotvec_to_quat(rG))))
    assert np.degrees(delta) == pytest.approx(0.26, abs=0.005)  # measured 0.2615
    assert gaze_error(*r, rG[1], rG[2]) == pytest.approx(np.sin(delta / 2) ** 2, rel=1e-12)


def test_gaze_error_is_sin2_of_half_the_gaze_angle():
    """A rotation that moves the gaze by delta (about an axis normal to it, after any torsion)
    costs sin^2(delta / 2), to a few ulps of sqrt(e); for small delta that is (delta/2)^2, what
    the 3-D term charges at primary position (|dr| = delta / 2)."""
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(300):
        qG = rot.listing_quat(*rng.uniform(-35, 35, 2))
        t, rG = rot.gaze_direction(qG), rot.quat_to_rotvec(qG)
        delta = np.radians(10 ** rng.uniform(-3, 1.5))
        n = np.cross(t, rng.normal(size=3))
        n /= np.linalg.norm(n)
        q = _torsion_about(n, delta, _torsion_about(t, np.radians(rng.uniform(-20, 20)), qG))
        e = gaze_error(*rot.quat_to_rotvec(q), rG[1], rG[2])
        worst = max(worst, abs(e - np.sin(delta / 2) ** 2) / (EPS * np.sin(delta / 2)))
    assert worst < 8.0  # measured 1.8 (ulps of sqrt(e))
    delta = 1e-4  # small rightward error at primary: both terms (delta/2)^2 to O(delta^4)
    r = rot.quat_to_rotvec(rot.listing_quat(np.degrees(delta), 0.0))
    assert gaze_error(*r, 0.0, 0.0) == pytest.approx(delta**2 / 4, rel=1e-8)
    assert accuracy_sample(*r, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0) == pytest.approx(delta**2 / 4,
                                                                            rel=1e-8)


def test_gaze_jacobian_is_rank_2_blind_to_torsion_about_the_gaze():
    """d g / d r against central differences; its null direction is d r / d psi of a torsion
    about the gaze itself."""
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = rot.listing_quat(*rng.uniform(-35, 35, 2))
        r = rot.quat_to_rotvec(_torsion_about(rot.gaze_direction(q), 0.1, q))
        Jg = gaze_jacobian(r)
        h = 1e-6
        fd = np.column_stack([(rot.gaze_direction(rot.rotvec_to_quat(r + h * e))
                               - rot.gaze_direction(rot.rotvec_to_quat(r - h * e))) / (2 * h)
                              for e in np.eye(3)])
        np.testing.assert_allclose(Jg, fd, atol=1e-9)  # measured 4e-10 (FD truncation)
        g = rot.gaze_direction(rot.rotvec_to_quat(r))
        qr = rot.rotvec_to_quat(r)
        v = (rot.quat_to_rotvec(_torsion_about(g, h, qr))
             - rot.quat_to_rotvec(_torsion_about(g, -h, qr))) / (2 * h)
        assert np.linalg.norm(Jg @ v) < 1e-9 * np.linalg.norm(v)  # measured 3e-11
        assert np.linalg.svd(Jg, compute_uv=False)[1] > 0.5  # rank 2 (singular values ~1.9)


def test_gaze_2d_env_rewards_are_the_cost_of_each_sample():
    """Under "gaze-2d" each window step's accuracy reward is -lambda_A window_accuracy of the
    recorded sample (the same function on the same numbers, inlined in the env's fastmath
    kernel: equal to a few ulps), J_A is
    sin^2(delta/2) + omega_scale^2 |omega|^2 summed over the window, and the batched env
    and the plan env give the same rewards."""
    from eye_gym.envs.vector import BioEyeVectorEnv

    env = BioEyeEnv(cost="gaze-2d")
    c = env.cost
    rec = run_saccade(env, LinearQPPolicy(), GOAL, seed=0)  # checks sum(rewards) == -J
    T, W = rec.cost["T"], c.window
    C = c.kernel_array(env.control_dt_ms)
    g = rec.goal_rotvec
    worst = 0.0
    for n in range(T + 1, T + W + 1):
        r, w = rec.rotvec[n - 1], rec.omega[n - 1]
        want = -c.lambda_accuracy * window_accuracy(*r, *w, g[1], g[2], C)
        worst = max(worst, abs(rec.rewards[n - 1, 1] / want - 1.0))
    assert worst < 16 * EPS  # measured 1.4e-16
    t = rot.gaze_direction(rot.rotvec_to_quat(g))
    d = np.radians(rot.angle_between_deg(rot.gaze_direction(rot.rotvec_to_quat(
        rec.rotvec[T:T + W])), t))
    ref = np.sum(np.sin(d / 2) ** 2) + c.omega_scale**2 * np.sum(rec.omega[T:T + W] ** 2)
    assert rec.cost["J_accuracy"] == pytest.approx(ref, rel=1e-12)  # measured 2e-15
    assert rec.reward_sum == pytest.approx(-rec.J, rel=1.1e-15, abs=0)  # measured 0
    venv = BioEyeVectorEnv(num_envs=2, cost="gaze-2d")
    venv.reset(seed=0, options={"goal": GOAL})
    for k in range(len(rec.actions)):
        _, rew, _, _, info = venv.step(np.tile(rec.actions[k], (2, 1)))
        assert np.all(info["reward_accuracy"] == rec.rewards[k, 1])


def test_gaze_2d_plant_adjoint_matches_central_differences():
    """The exact gradient of the line-of-sight J_A (alone and with J_F) through the plant,
    as plant-sqp and minvar-sqp use it, against central differences; its J_A is episode_cost's
    of the same plan played on the plant."""
    from eye_gym.agents.plant_sqp import PlantProblem

    rng = np.random.default_rng(5)
    worst = 0.0
    for cost in ("gaze-2d", "gaze-2d-fixation"):
        env = BioEyeEnv(cost=cost)
        for goal in ((10.0, 0.0), (-16.0, 11.3)):
            env.reset(options={"goal": goal})
            prob = PlantProblem.from_env(env)
            T = 7
            U = np.clip(env.u_hold + rng.normal(0.0, 0.4, (T + env.cost.window, 6)), 0.05,
                        env.u_max)
            fg = prob.fun_grad(T)
            J, G = fg(U)
            # the gradient pass keeps its RK4 stages (equal to the env's states to ~1e-16)
            assert J == pytest.approx(prob.fixed_T_cost(U, T), rel=1e-14)  # measured 1.6e-16
            fd = np.zeros_like(U)
            for k in range(U.shape[0]):
                for m in range(6):
                    E = np.zeros_like(U)
                    E[k, m] = 1e-6
                    fd[k, m] = (prob.fixed_T_cost(U + E, T) - prob.fixed_T_cost(U - E, T)) / 2e-6
            worst = max(worst, np.linalg.norm(G - fd) / np.linalg.norm(fd))
            traj = env.plant.rollout(np.repeat(U, env.n_ms, axis=0), env.start_state.to_vector())
            i = np.arange(env.n_ms - 1, len(U) * env.n_ms, env.n_ms)
            terms = episode_cost(traj.rotvec[i], traj.omega[i], U, env.u_hold, env.goal_rotvec,
                                 env.control_dt_ms, env.cost, T=T, tension=traj.tension[i],
                                 torque=env.plant.elastic_torques(traj.quat[i], U))
            J_terms = terms.J - env.cost.lambda_duration * terms.J_duration
            assert J - prob._const(T) == pytest.approx(J_terms, rel=1e-14)  # measured 1e-16
    assert worst < 6.3e-9  # measured 1.5e-9


def test_gaze_2d_minvar_sqp_without_noise_is_the_plant_cost():
    from eye_gym.agents.minvar_sqp import expected_cost_grad
    from eye_gym.agents.plant_sqp import PlantProblem

    env = BioEyeEnv(cost="gaze-2d")
    env.reset(options={"goal": GOAL})
    prob = PlantProblem.from_env(env)
    U = np.clip(env.u_hold + np.random.default_rng(3).normal(0.0, 0.4, (30, 6)), 0.0, env.u_max)
    J0, G0 = expected_cost_grad(prob, U, 25, np.zeros((2, 30, 6)))
    J, G = prob.fun_grad(25)(U)
    assert J0 == pytest.approx(J, rel=1e-14)  # measured 0
    np.testing.assert_allclose(G0, G, rtol=0, atol=1e-14 * np.abs(G).max())  # measured 0


def test_linear_qp_gaze_rows_are_blind_to_torsion_about_the_goal():
    """linear-qp's "gaze-2d" accuracy is the gaze linearised about the goal: the position rows
    of its output map are 0.5 J_g(r_G) dr/deta, a rank-2 form whose null direction is torsion
    about the goal's line of sight; its plan is optimal for that form (no worse than the 3-D
    plan scored under it) and is more accurate in gaze on the plant than the rotvec-2d plan's
    blind spot allows."""
    env = BioEyeEnv()
    env.reset(seed=0, options={"goal": GOAL})
    pol = LinearQPPolicy()
    model = pol.model_for(env)
    c3, c2 = get_cost("default"), get_cost("gaze-2d")
    T = 27
    q2 = CondensedQP(model, T, c2, env.goal_rotvec)
    Mp = q2.M[:3, :3]
    sv = np.linalg.svd(Mp, compute_uv=False)
    assert sv[2] < 1e-12 * sv[0] and sv[1] > 0.1 * sv[0]  # measured 3e-17 / 0.92
    qG = rot.rotvec_to_quat(env.goal_rotvec)
    t, h = rot.gaze_direction(qG), 1e-6
    v = (rot.quat_to_rotvec(_torsion_about(t, h, qG))
         - rot.quat_to_rotvec(_torsion_about(t, -h, qG))) / (2 * h)  # dr/dpsi at the goal
    eta = np.linalg.solve(model.dr_deta, v)
    assert np.linalg.norm(Mp @ eta) < 1e-9 * sv[0] * np.linalg.norm(eta)  # measured 2e-12
    with pytest.raises(ValueError, match="goal_rotvec is needed"):
        CondensedQP(model, T, c2)
    with pytest.raises(ValueError, match="linearised about the goal"):
        q2.offsets(model, np.array([0.0, 0.1, 0.1]), np.zeros(6))
    q3 = CondensedQP(model, T, c3)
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


def test_rotvec_2d_env_return_and_episode_cost():
    """Under "rotvec-2d" the env's return is -J of the cost without r_x (checked in
    run_saccade), which is the 3-D J less lambda_A times the window's r_x^2."""
    env = BioEyeEnv(cost="rotvec-2d")
    rec = run_saccade(env, LinearQPPolicy(), GOAL, seed=0)
    c3 = episode_cost(rec.rotvec, rec.omega, rec.commands, rec.u_hold, rec.goal_rotvec,
                      rec.dt_ms, "default", T=rec.cost["T"])
    T, W = rec.cost["T"], env.cost.window
    rx2 = float(np.sum(rec.rotvec[T:T + W, 0] ** 2))
    assert rec.cost["J_accuracy"] == pytest.approx(c3.J_accuracy - rx2, rel=1e-9, abs=1e-15)
    assert abs(rec.reward_sum + rec.cost["J"]) <= 1e-9 * max(1.0, rec.cost["J"])


def test_linear_qp_rotvec_2d_is_optimal_for_its_cost():
    """At the same horizon the rotvec-2d plan's predicted cost under its cost is no larger
    than the 3-D plan's; it leaves r_x free (larger lab torsion at the end)."""
    env = BioEyeEnv()
    env.reset(seed=0, options={"goal": GOAL})
    pol = LinearQPPolicy()
    model = pol.model_for(env)
    c3, c2 = get_cost("default"), get_cost("rotvec-2d")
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


@pytest.mark.parametrize("cost", ["gaze-2d", "rotvec-2d"])
def test_narx_2d_gradient_matches_torch_autograd(cost):
    """narx-sqp's compiled cost and adjoint price the env's accuracy (it ignored the torsion
    weight before: "rotvec-2d" ran the 3-D cost), as torch autograd of the same cost does."""
    import torch

    from eye_gym.agents.narx_sqp import NarxPlanner
    from eye_gym.models.narx import load_narx

    torch.set_num_threads(1)
    model = load_narx()
    c = get_cost(cost)
    pn, pt = NarxPlanner(model, c, backend="numba"), NarxPlanner(model, c, backend="torch")
    rng = np.random.default_rng(1)
    xh = np.tile([0.0, 0.01, -0.02, 0.0, 0.1, 0.0], (4, 1))
    up = np.full((1, 6), 2.0)
    U = rng.uniform(0.5, 2.5, (25, 6))
    Jn, Gn = pn.fun_grad(xh, up, (0.1, -0.2), 20)(U)
    Jt, Gt = pt.fun_grad(xh, up, (0.1, -0.2), 20)(U)
    assert Jn == pytest.approx(Jt, rel=1e-12)
    np.testing.assert_allclose(Gn, Gt, atol=1e-9 * max(1.0, np.abs(Gt).max()))
    J3, _ = NarxPlanner(model, get_cost("default")).fun_grad(xh, up, (0.1, -0.2), 20)(U)
    assert J3 != Jn  # the 2-D accuracy is priced, not the 3-D one


def test_cost2d_cli_refuses_an_agent_trained_on_another_cost(tmp_path, capsys):
    """``--runs ppo@gaze-2d`` ran the shipped PPO (trained on the 3-D cost) under the 2-D one
    without a word; it is one error line naming the differing cost field (read from the
    agent's metadata, before anything runs), as is an unknown policy."""
    from eye_gym.experiments import cost2d

    for run, message in (("ppo@gaze-2d", "argument --runs: ppo was trained under other "
                                         "conditions than this env's: cost.accuracy: "
                                         "trained 'rotvec', env 'gaze'; cost.torsion_weight: "
                                         "trained 1.0, env 0.0."),
                         ("nope@gaze-2d", "argument --runs: unknown policy 'nope'"),
                         ("narx-sqp@gaze-2d-fixation", "argument --runs: narx-sqp does not "
                                                       "support the fixation cost")):
        with pytest.raises(SystemExit) as e:
            cost2d.main(["--runs", run, "--out", str(tmp_path / "o")])
        assert e.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert message in err[-1] and err[-1].startswith("python -m eye_gym.experiments.cost2d: ")
        assert not (tmp_path / "o").exists()


def test_cost2d_driver_reports_both_populations(tmp_path):
    """The driver's summary and Markdown report give Listing's plane and Table III over the end
    orientations (24, one per saccade) and over the trajectory samples, each labelled, with the
    primary position, the parametrisation check, the holds and the static fixation optimum."""
    import json

    from eye_gym.experiments import cost2d

    assert cost2d.main(["--runs", "linear-qp@gaze-2d", "--out", str(tmp_path)]) == 0
    summ = json.loads((tmp_path / "summary.json").read_text())
    r = summ["runs"]["paper/zero/linear-qp@gaze-2d"]
    pops = r["populations"]
    assert list(pops) == ["end", "trajectory"]
    assert pops["end"]["listing"]["n"] == 24 and pops["trajectory"]["listing"]["n"] > 24 * 20
    assert pops["end"]["label"] == "end orientations"
    assert len(pops["end"]["rotation_z_by_parametrisation"]) == 3
    assert r["hold"]["summary"]["n"] == 24
    assert summ["fixation"]["static"]["paper"]["6.5"]["listing"]["n"] == 25  # with primary
    text = (tmp_path / "report.md").read_text()
    for head in ("## paper set, zero: end orientations (primary)",
                 "## paper set, zero: trajectory samples",
                 "static fixation optimum (f_0 = 6.5 N)",
                 "paper's linear controller (Table III, all samples)"):
        assert head in text, head
    assert (tmp_path / "listing_paper_zero.png").stat().st_size > 0
    assert (tmp_path / "fixation_torsion_paper_zero.png").stat().st_size > 0
