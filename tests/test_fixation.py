"""The fixation-force cost J_F (issue 12 item 3): cost module, env reward, episode runner,
plant-sqp's adjoint, linear-qp's tension model and the fixation-chosen pretension."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import EPS, return_rtol, tension_rounding, torque_rounding

from eye_gym import rotations as rot
from eye_gym.agents.linear_qp import CondensedQP, LinearQPPolicy, solve_fixed_horizon
from eye_gym.agents.minvar_qp import MinVarQPPolicy
from eye_gym.cost import FIXATION_WEIGHT, PRESETS, episode_cost, get_cost, parse_cost_spec
from eye_gym.envs import BioEyeEnv
from eye_gym.envs.vector import BioEyeVectorEnv
from eye_gym.evaluation import run_saccade
from eye_gym.models.linear import exp_quat, tension_jacobian
from eye_gym.plant import EyePlant
from eye_gym.plant.adjoint import cost_grad, cost_terms_grad
from eye_gym.plant.pretension import _geometry, fixation_hold, fixation_pretension

LR, MR = 3, 1
GOAL = (18.0, 10.0)


def _pulse_step(k: int) -> np.ndarray:
    a = np.zeros(6)
    a[LR], a[MR] = (0.5, -0.5) if k < 10 else (0.08, -0.08)
    return a


def _play(env, n_max: int = 200):
    env.reset(seed=0, options={"goal": GOAL})
    out = []
    for k in range(n_max):
        _, r, term, _, info = env.step(_pulse_step(k))
        out.append((r, info))
        if term:
            return out
    raise AssertionError("episode did not end")


def test_presets_and_level():
    """J_F is off in every preset but gaze-2d-fixation and rotvec-2d-fixation; f_0 is Eq. (22)'s
    mean primary tension."""
    for name, c in PRESETS.items():
        assert c.lambda_fixation == (FIXATION_WEIGHT if name.endswith("-2d-fixation") else 0.0)
    assert get_cost("gaze-2d-fixation") == get_cost("gaze-2d").replace(
        lambda_fixation=FIXATION_WEIGHT)
    plant = EyePlant()
    q = np.array([1.0, 0.0, 0.0, 0.0])
    f = plant.tension(q, plant.pretension(q, theta=2.0))
    assert abs(f.mean() - get_cost("default").fixation_tension) < 0.05  # measured 0.018
    with pytest.raises(ValueError, match="lambda_fixation"):
        get_cost({"lambda_fixation": -0.1})


def test_default_reward_has_no_fixation_term():
    """Default cost: reward_fixation is exactly 0 and the reward is the three old terms' sum;
    episode_cost with the tensions gives the same J as without them (J_F is not computed)."""
    steps = _play(BioEyeEnv())
    for r, info in steps:
        assert info["reward_fixation"] == 0.0
        assert r == info["reward_duration"] + info["reward_accuracy"] + info["reward_energy"]
    rows = {k: np.array([i[k] for _, i in steps]) for k in ("rotvec", "omega", "motor_angles",
                                                             "tension")}
    env = BioEyeEnv()
    env.reset(seed=0, options={"goal": GOAL})
    args = (rows["rotvec"], rows["omega"], rows["motor_angles"], env.u_hold, env.goal_rotvec,
            env.control_dt_ms, "default")
    a, b = episode_cost(*args), episode_cost(*args, tension=rows["tension"])
    assert a == b and a.J_fixation == 0.0  # exact: the same function, J_F skipped
    # measured rel <= 1.2e-16 (the order of the float sum)
    assert -sum(r for r, _ in steps) == pytest.approx(a.J, rel=return_rtol(len(steps)))


def test_reward_is_minus_J_with_fixation():
    """gaze-2d-fixation: the return is -J (run_saccade checks it, rel 1e-9), the fixation reward
    lives in the window only and sums to -lambda_F J_F, with J_F (force and hold parts)
    recomputed here from the recorded tensions and the plant's elastic torque at the recorded
    states and commands (the env's info["elastic_torque"]); the batched env gives the single
    env's fixation rewards exactly."""
    env = BioEyeEnv(cost="gaze-2d-fixation")
    rec = run_saccade(env, LinearQPPolicy(), GOAL, seed=0)
    c, T, W = env.cost, rec.cost["T"], env.cost.window
    assert rec.rewards.shape[1] == 4
    r_f = rec.rewards[:, 3]
    assert np.all(r_f[:T] == 0.0) and np.all(r_f[T:] < 0.0)
    tau = env.plant.elastic_torques(rec.quat, rec.commands)
    # the env's own last torque (the same kernel, compiled in another context: FMA
    # contraction): two computations of one torque (3.6e-14 N m); measured 6.6e-17 N m
    dtau = torque_rounding(env.plant.params, rec.tension[-1])
    assert np.abs(tau[-1] - rec.info["elastic_torque"]).max() < dtau
    force = float(np.sum((rec.tension[T:T + W] - c.fixation_tension) ** 2))
    hold = c.fixation_torque_weight * float(np.sum(tau[T:T + W] ** 2))
    assert hold > 3.0 * force  # measured hold / force 9.0 (linear-qp's model error in torque)
    J_F = force + hold
    # the env's torques are not bit-equal to the plant's here: w_tau 2 |tau| dtau per
    # component and sample, and the sums' roundings (6 W + 4 terms of one sign);
    # measured rel 3.9e-15 and 4.2e-15
    J_F_tol = (2 * c.fixation_torque_weight * np.abs(tau[T:T + W]).sum() * dtau
               + (6 * W + 4) * EPS * J_F)
    assert rec.cost["J_fixation"] == pytest.approx(J_F, rel=0, abs=J_F_tol)
    assert -r_f.sum() == pytest.approx(c.lambda_fixation * J_F, rel=0,
                                       abs=c.lambda_fixation * (J_F_tol + W * EPS * J_F))
    # measured rel <= 1.2e-16
    assert rec.reward_sum == pytest.approx(-rec.J, rel=return_rtol(rec.n_steps))
    assert rec.weighted["fixation"] > 0.05  # measured 0.17: the term matters
    with pytest.raises(ValueError, match="tension"):
        episode_cost(rec.rotvec, rec.omega, rec.commands, rec.u_hold, rec.goal_rotvec, rec.dt_ms,
                     c)
    with pytest.raises(ValueError, match="torque"):
        episode_cost(rec.rotvec, rec.omega, rec.commands, rec.u_hold, rec.goal_rotvec, rec.dt_ms,
                     c, tension=rec.tension)
    force_only = episode_cost(rec.rotvec, rec.omega, rec.commands, rec.u_hold, rec.goal_rotvec,
                              rec.dt_ms, c.replace(fixation_torque_weight=0.0),
                              tension=rec.tension)
    # the same tensions summed in another order: 6 W + 2 roundings of one sign; measured 2.1e-16
    assert force_only.J_fixation == pytest.approx(force, rel=(6 * W + 2) * EPS, abs=0)
    # the batched env shares the kernel: the same actions give the same rewards (exact)
    venv = BioEyeVectorEnv(num_envs=2, cost="gaze-2d-fixation")
    venv.reset(seed=0, options={"goal": GOAL})
    acts = rec.actions
    for k in range(len(acts)):
        _, rew, _, _, info = venv.step(np.tile(acts[k], (2, 1)))
        assert np.all(info["reward_fixation"] == rec.rewards[k, 3])
        assert np.all(rew == rec.rewards[k].sum())
    # under motor noise the hold part prices the played command's torque (info["elastic_torque"],
    # not a function of the recorded command): the return is still -J
    env_n = BioEyeEnv(cost="gaze-2d-fixation", motor_noise=0.39)
    rec_n = run_saccade(env_n, LinearQPPolicy(), GOAL, seed=0)
    assert rec_n.reward_sum == pytest.approx(-rec_n.J, rel=return_rtol(rec_n.n_steps),
                                             abs=0)  # measured rel 0


def _terms(env, U, T, lam_f, tw, want, w_tau=None):
    p, c = env.plant, env.cost
    w_tau = c.fixation_torque_weight if w_tau is None else w_tau
    C = c.replace(torsion_weight=tw, lambda_fixation=lam_f,
                  fixation_torque_weight=w_tau).kernel_array(env.control_dt_ms)
    return cost_terms_grad(p.P, p.integ_id, p.substeps, env.n_ms, env.start_state.to_vector(),
                           np.ascontiguousarray(U), env.u_hold, env.goal_rotvec[1],
                           env.goal_rotvec[2], T, C, want)


def _J(env, U, T, lam_f, tw, w_tau=None):
    c = env.cost
    a, e, f, _, _ = _terms(env, U, T, lam_f, tw, False, w_tau)
    return c.lambda_accuracy * a + c.lambda_energy * e + lam_f * f


def test_adjoint_fixation_gradient():
    """The exact gradient with J_F (its force part alone, and with the hold torque) and the
    torsion weight against central differences; the adjoint's J_F against episode_cost of the
    same plan played on the plant; without J_F the old interface is the same function. (The
    line-of-sight accuracy's gradient: tests/test_cost2d.py.)"""
    env = BioEyeEnv(cost="rotvec-2d-fixation")
    rng = np.random.default_rng(5)
    worst = 0.0
    for goal in ((10.0, 0.0), (-16.0, 11.3)):
        env.reset(options={"goal": goal})
        U = np.clip(env.u_hold + rng.normal(0.0, 0.4, (12, 6)), 0.05, env.u_max)
        T = 7
        for lam_f, tw, w_tau in ((FIXATION_WEIGHT, 0.0, None), (1.0, 0.3, 0.0),
                                 (1.0, 0.3, 3e4)):
            c = env.cost
            ja, je, jf, S, G = _terms(env, U, T, lam_f, tw, True, w_tau)
            Gfd = np.zeros_like(U)
            for k in range(U.shape[0]):
                for m in range(6):
                    Up, Um = U.copy(), U.copy()
                    Up[k, m] += 1e-6
                    Um[k, m] -= 1e-6
                    Gfd[k, m] = (_J(env, Up, T, lam_f, tw, w_tau)
                                 - _J(env, Um, T, lam_f, tw, w_tau)) / 2e-6
            worst = max(worst, np.linalg.norm(G - Gfd) / np.linalg.norm(Gfd))
        # J_F of the adjoint == the cost module's J_F of the plant rollout at the same T
        ja, _, jf, _, _ = _terms(env, U, T, c.lambda_fixation, c.torsion_weight, False)
        traj = env.plant.rollout(np.repeat(U, env.n_ms, axis=0), env.start_state.to_vector())
        i = np.arange(env.n_ms - 1, len(U) * env.n_ms, env.n_ms)
        tau = env.plant.elastic_torques(traj.quat[i], U)
        terms = episode_cost(traj.rotvec[i], traj.omega[i], U, env.u_hold, env.goal_rotvec,
                             env.control_dt_ms, c, T=T, tension=traj.tension[i], torque=tau)
        # the adjoint's states are the plant's (kernels.step), its tensions, torques and rotation
        # vectors its own: per window sample 2 |f - f_0| and 2 w_tau |tau| times their
        # rounding, 8 EPS of the squared magnitudes of J_A's terms, and the sums' roundings;
        # measured rel 1.1e-16 (J_F) and <= 1.9e-16 (J_A)
        win = slice(T, T + c.window)
        dten = tension_rounding(env.plant.params)
        jf_tol = (2 * np.abs(traj.tension[win] - c.fixation_tension).sum() * dten
                  + 2 * c.fixation_torque_weight * np.abs(tau[win]).sum()
                  * torque_rounding(env.plant.params, traj.tension[win].max(axis=0))
                  + (6 * c.window + 4) * EPS * terms.J_fixation)
        g = np.array([0.0, *env.goal_rotvec[1:]])
        ja_tol = 8 * EPS * float(np.sum((np.abs(traj.rotvec[i][win]) + np.abs(g)) ** 2)
                                 + np.sum((c.omega_scale * traj.omega[i][win]) ** 2))
        assert jf == pytest.approx(terms.J_fixation, rel=0, abs=jf_tol)
        assert ja == pytest.approx(terms.J_accuracy, rel=0, abs=ja_tol)
        old = cost_grad(env.plant.P, 1, env.plant.substeps, env.n_ms,
                        env.start_state.to_vector(), U, env.u_hold, env.goal_rotvec[1],
                        env.goal_rotvec[2], T, c.window, c.lambda_accuracy, c.lambda_energy,
                        c.omega_scale, True)
        new = _terms(env, U, T, 0.0, 1.0, True, 0.0)
        assert old[0] == new[0] and old[1] == new[1] and np.array_equal(old[3], new[4])
    # the gradient's required accuracy (tests/test_adjoint.py's GRAD_RTOL: the target,
    # not a rounding bound); measured 2.1e-9
    assert worst < 1e-6


@pytest.mark.parametrize("policy, tau_max", [
    # a QP on the linear model, its solver's plan on every machine; measured 4.6e-3 N m (its
    # model's torque error), drift 0.30 deg (1/30 of the force part's alone)
    ("linear-qp", 1.4e-2),
    # plant-sqp's search over this flat cost ends at another local optimum when the last bits
    # of the plant change: measured T = 21, 3.0e-4 N m, 0.20 deg (1/41 of the force part's
    # drift) natively, T = 31, 1.8e-3 N m, 0.50 deg (1/17) with numba's generic target; what
    # the hold part guarantees at any of them is the docstring's claim: within the dead zone
    ("plant-sqp", None),
])
def test_hold_part_makes_the_hold_sustainable(policy, tau_max):
    """The fix of the hold part: with the force part alone both controllers end the window
    holding a command far off equilibrium (elastic torque 27-30 mN m, above the 5 mN m dead
    zone) and the gaze drifts 8-9 deg in the next 300 ms; with the hold part plant-sqp's held
    command is an equilibrium to within the dead zone (linear-qp's within its linear model's
    torque error) and the drift is a few tenths of a degree, a fraction of the force part's."""
    from eye_gym.agents.registry import make_policy
    from eye_gym.analysis.fixation import hold_comparison

    out = {}
    for w_tau in (0.0, None):
        c = get_cost("gaze-2d-fixation")
        c = c if w_tau is None else c.replace(fixation_torque_weight=w_tau)
        env = BioEyeEnv(cost=c)
        rec = run_saccade(env, make_policy(policy), GOAL, seed=0)
        out[w_tau] = hold_comparison([rec], env.plant, c)["rows"][0]
    assert out[0.0]["tau_end_max"] > 9e-3  # measured 2.7e-2 (plant-sqp), 3.0e-2 N m
    assert out[0.0]["drift_deg"] > 2.7  # measured 8.2 (plant-sqp), 9.0 deg
    # the dead zone: the plant's static friction holds the eye still below this torque
    tau_max = EyePlant().params.deadzone_torque if tau_max is None else tau_max
    assert out[None]["tau_end_max"] < tau_max
    assert out[None]["drift_deg"] < 0.2 * out[0.0]["drift_deg"]


def test_tension_jacobian_central_differences():
    plant = EyePlant()
    q = np.array([0.98, 0.05, -0.12, 0.15])
    q = q / np.linalg.norm(q)
    u = np.array([1.9, 2.3, 2.1, 1.7, 2.0, 2.2])
    f, F_eta, f_u = tension_jacobian(plant, q, u)
    dten = tension_rounding(plant.params)  # 1.3e-13 N
    assert np.abs(f - plant.tension(q, u)).max() < dten  # measured 3.6e-15
    # central differences: each tension's rounding over 2 eps twice (1.3e-7 N/rad), plus the
    # truncation eps^2 / 6 times the third derivative (< 1e-11 at the geometry's O(10 N));
    # measured <= 1.5e-9 (eta) and <= 1.0e-9 (u)
    eps = 1e-6
    fd_tol = dten / eps + 1e-11
    for j in range(3):
        e = np.zeros(3)
        e[j] = eps
        d = (plant.tension(_right(q, e), u) - plant.tension(_right(q, -e), u)) / (2 * eps)
        assert np.abs(d - F_eta[:, j]).max() < fd_tol
    for m in range(6):
        du = np.zeros(6)
        du[m] = eps
        d = (plant.tension(q, u + du) - plant.tension(q, u - du)) / (2 * eps)
        assert abs(d[m] - f_u[m]) < fd_tol
        assert np.all(np.delete(d, m) == 0.0)  # one motor, one cable: exactly the same values


def _right(q, eta):
    """R(q) exp(eta^): eta perturbs the orientation on the right (the linear model's eta)."""
    return rot.quat_mul(q, exp_quat(np.asarray(eta, float)))


def test_linear_qp_fixation_rows():
    """linear-qp with J_F: its predicted J_F is the linear tension and torque models' sum over
    the window of its own plan, the plan is the QP's optimum (no random perturbation lowers the
    objective), and without J_F the matrices keep their 6W accuracy rows."""
    env = BioEyeEnv(cost="gaze-2d-fixation")
    env.reset(seed=0, options={"goal": GOAL})
    model = LinearQPPolicy().model_for(env)
    c, T = env.cost, 20
    g = env.goal_rotvec  # the gaze accuracy is linearised about the goal
    qp = CondensedQP(model, T, c, g)
    assert qp.G.shape[0] == 15 * c.window  # accuracy, tension and torque rows
    assert CondensedQP(model, T, get_cost("gaze-2d"), g).G.shape[0] == 6 * c.window
    assert CondensedQP(model, T, c.replace(fixation_torque_weight=0.0), g).G.shape[0] \
        == 12 * c.window
    sol = solve_fixed_horizon(model, qp, env.goal_rotvec, env.u_hold, c, 3.0, env.u_max)
    du = sol.commands - model.u_bar
    f = (model.tension_bar + sol.xi[T:, :3] @ model.tension_eta.T
         + model.tension_u * du[T:])
    tau = model.torque_bar + sol.xi[T:, :3] @ model.torque_eta.T + du[T:] @ model.torque_u.T
    J_F = float(np.sum((f - c.fixation_tension) ** 2) + c.fixation_torque_weight * np.sum(tau**2))
    assert sol.J_F == pytest.approx(J_F, rel=2e-15)  # measured rel 6.7e-16
    g = qp.offsets(model, env.goal_rotvec, np.zeros(6))
    e = np.zeros(du.size)
    e[:6] = env.u_hold - model.u_bar

    def obj(x):
        y, d = qp.G @ x + g, qp.Dm @ x - e
        return qp.lam_A * (y @ y) + qp.lam_E * (d @ d)
    x0 = du.ravel()
    rng = np.random.default_rng(1)
    lb, ub = -np.tile(model.u_bar, qp.N), np.tile(env.u_max - model.u_bar, qp.N)
    for _ in range(20):  # two commands sit at the bound 0 (clarabel path)
        x = np.clip(x0 + 1e-3 * rng.normal(size=x0.size), lb, ub)
        assert obj(x) > obj(x0)  # measured: at least 2.4e-4 higher
    with pytest.raises(ValueError, match="fixation"):
        env_n = BioEyeEnv(cost="gaze-2d-fixation", motor_noise=0.39)
        run_saccade(env_n, MinVarQPPolicy(), GOAL, seed=0)


def _torsion_cost(plant, az, el, f0, psi):
    """fixation_hold's J at the gaze (az, el) with torsion psi (rad) about the line of sight."""
    q = rot.quat_mul(rot.listing_quat(az, el), np.array([np.cos(psi / 2), np.sin(psi / 2), 0, 0]))
    return fixation_hold(plant, q, f0)[2]


HOLD_CASES = [  # (az, el) deg, f_0 N, margin N, u_max rad: which constraint is active
    (0.0, 0.0, 6.5, 0.1, 4.0),  # none
    (30.0, 0.0, 6.5, 5.0, 4.0),  # LR's tension floor
    (30.0, 30.0, 6.5, 0.1, 2.5),  # SR's and LR's motor bound u_max
    (25.0, -10.0, 1.0, 0.8, 4.0),  # MR's motor bound u >= 0
]


@pytest.mark.parametrize("az, el, f0, margin, u_max", HOLD_CASES)
def test_fixation_hold_kkt(az, el, f0, margin, u_max):
    """fixation_hold: zero torque, bounds met, the KKT conditions of its QP (stationarity with
    positive multipliers on the active bounds), and no lower cost from SLSQP on the plant's own
    tension and torque functions (an independent formulation)."""
    from scipy.optimize import minimize

    plant = EyePlant()
    q = rot.listing_quat(az, el)
    u, f, J = fixation_hold(plant, q, f0, margin, u_max)
    # an equilibrium's rounding (3-4e-14 N m; measured <= 1.6e-16 N m) and a tension's
    # (1.3e-13 N; measured <= 5.3e-15 N)
    assert np.abs(plant.elastic_torque(q, u)).max() < torque_rounding(plant.params, f)
    assert np.abs(plant.tension(q, u) - f).max() < tension_rounding(plant.params)
    assert np.all(f >= margin - 1e-12) and np.all((u >= 0) & (u <= u_max))
    # KKT of min |w|^2, w = f - f0: 2 w = A^T nu + sum_active mu_i n_i with mu_i > 0
    c, g, A = _geometry(plant, q)
    w = f - f0
    lo, hi = np.maximum(margin, c) - f0, c + u_max * g - f0
    act = [np.eye(6)[i] for i in range(6) if abs(w[i] - lo[i]) < 1e-9] + \
          [-np.eye(6)[i] for i in range(6) if abs(w[i] - hi[i]) < 1e-9]
    assert len(act) == (0, 1, 2, 1)[HOLD_CASES.index((az, el, f0, margin, u_max))]
    N = np.vstack([A] + act)
    mult, *_ = np.linalg.lstsq(N.T, 2 * w, rcond=None)
    # stationarity to the rounding of a backward-stable solve of this KKT system (its own in
    # fixation_hold, lstsq's here): a few EPS per row of |N^T| |mult| + |2 w| (1-3e-13 N);
    # measured <= 3.1e-14
    kkt_scale = (np.abs(N.T) @ np.abs(mult) + 2 * np.abs(w)).max()
    assert np.abs(N.T @ mult - 2 * w).max() < 4 * len(N) * EPS * kkt_scale
    assert np.all(mult[3:] > 0.0)
    res = minimize(lambda x: np.sum((plant.tension(q, x) - f0) ** 2), np.full(6, 0.5 * u_max),
                   method="SLSQP", bounds=[(0.0, u_max)] * 6,
                   constraints=[{"type": "eq", "fun": lambda x: 1e3 * plant.elastic_torque(q, x)},
                                {"type": "ineq", "fun": lambda x: plant.tension(q, x) - margin}],
                   options={"ftol": 1e-14, "maxiter": 500})
    # SLSQP's point is feasible only to its own accuracy (it may stop on its line search at
    # the optimum): measured |tau| <= 8.7e-15 N m (3.5e-14 with AVX2 kernels), tensions >=
    # margin - 7.1e-15 N. By the KKT conditions above (2 w = A^T nu + sum mu_i n_i, |w|^2
    # convex) every w has |w|^2 >= J + nu . (A w - A w*) + sum mu_i n_i . (w - w*), and
    # A w - A w* is the torque at w (A w* = 0): a point off the constraints by that much can
    # be lower than J by at most |nu| |tau| + sum mu_i (bound violation_i); below that (and
    # the rounding of both J, 12 EPS J plus the tensions' rounding) SLSQP finds nothing.
    # measured res.fun - J >= -1.3e-12 N^2
    f_x = plant.tension(q, res.x)
    viol = np.array([max(0.0, n @ (w - (f_x - f0))) for n in act])  # into the active bounds
    allowance = (np.linalg.norm(mult[:3]) * np.linalg.norm(plant.elastic_torque(q, res.x))
                 + float(mult[3:] @ viol))
    rounding = 12 * EPS * J + 2 * np.abs(w).sum() * tension_rounding(plant.params)
    assert allowance < 1e-9 * J  # SLSQP did converge: its infeasibility is immaterial
    assert res.fun >= J - allowance - rounding


@pytest.mark.parametrize("az, el", [(0.0, 0.0), (25.0, -10.0), (-15.0, 30.0)])
def test_fixation_pretension_torsion_is_a_minimum(az, el):
    """Over the torsion psi about the line of sight the hold cost V(psi) is stationary and
    convex at the chosen psi, and no higher than at Listing's zero torsion."""
    plant = EyePlant()
    res = fixation_pretension(plant, az, el, 6.5)
    psi, h = np.radians(res["torsion_deg"]), 1e-3
    V = [_torsion_cost(plant, az, el, 6.5, p) for p in (psi - h, psi, psi + h)]
    assert res["J"] == pytest.approx(V[1], rel=1e-12) and res["J"] <= res["J_listing"]
    d1, d2 = (V[2] - V[0]) / (2 * h), (V[2] - 2 * V[1] + V[0]) / h**2
    assert d2 > 0 and abs(d1) < 1.5e-6 * d2  # measured |d1| / d2 <= 4.8e-7 rad


def test_primary_position_and_run_specs():
    """The least-force orientation: with Eq. (22)'s primary tensions as the reference it is
    straight ahead (J = 0 there); with the level f_0 it is where six equal tensions f_0 hold the
    eye (J = 0, every tension f_0), away from straight ahead. Run specs of the cost2d CLI."""
    from eye_gym.analysis.fixation import eq22_reference, primary_position

    plant = EyePlant()
    ref = primary_position(plant, eq22_reference(plant))
    assert ref["J"] < 1e-28 and ref["angle_deg"] < 1e-6  # measured 1.5e-29 N^2, 0 deg
    lev = primary_position(plant, 6.5)
    assert lev["J"] < 1.7e-18  # measured 5.7e-19 N^2
    assert np.abs(np.array(lev["tension"]) - 6.5).max() < 1.4e-9  # measured 5.0e-10 N
    assert lev["angle_deg"] > 5.0 and lev["J_straight"] > 0.04  # measured 7.75 deg, 0.045 N^2
    cost = parse_cost_spec("gaze-2d-fixation:lambda_fixation=0.003,window=7")
    assert (cost.lambda_fixation, cost.window, cost.torsion_weight) == (0.003, 7, 0.0)
    for bad in ("nope", "gaze-2d:lambda=1", "gaze-2d:window=x", "gaze-2d:window"):
        with pytest.raises(ValueError):
            parse_cost_spec(bad)
