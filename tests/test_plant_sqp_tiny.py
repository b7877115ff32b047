"""plant-sqp on tiny saccades and goal == start (issue 18 item 4): the saccade-end rule.

The env ends a saccade only once its speed has passed ``min_peak_speed`` and then fallen below
``end_fraction`` of the peak; a plan that never moves that fast pays J_D(T_max). The optimality
reference must find the cheapest plan that fires the rule (a flick at the earliest end the rule
allows) where that beats holding still, i.e. for every goal the env allows.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from eye_gym.agents.linear_qp import LinearQPPolicy
from eye_gym.agents.plant_sqp import (
    PlantMPCPolicy,
    PlantProblem,
    PlantSQPPolicy,
    earliest_end,
    flick_plans,
    optimal_plan,
)
from eye_gym.cost import duration_cost, saccade_end
from eye_gym.envs.bioeye import BioEyeEnv
from eye_gym.plant.adjoint import cost_terms_grad, omega_vjp
from eye_gym.saccade_sets import get_set

ROOT = Path(__file__).resolve().parents[1]

TINY = [("zero", (0.0, 0.0)), ((10.0, 5.0), (10.0, 5.0)), ("zero", (0.2, 0.0)),
        ("zero", (0.0, -0.5))]
"""goal == start (primary and eccentric) and 0.2 / 0.5 deg goals."""


@pytest.fixture(scope="module")
def env():
    e = BioEyeEnv()
    yield e
    e.close()


def _states(prob: PlantProblem, U: np.ndarray, T: int) -> np.ndarray:
    return cost_terms_grad(prob.P, prob.integ, prob.nsub, prob.n_ms, prob.s0,
                           np.ascontiguousarray(U, float), prob.u_hold, 0.0, 0.0, T, prob.C,
                           False)[3]


def _episode(env, policy, start, goal) -> tuple[float, dict]:
    obs, info = env.reset(options={"goal": goal, "start": start})
    policy.reset(env, obs, info)
    ret, done = 0.0, False
    while not done:
        obs, r, done, _, info = env.step(policy.act(obs))
        ret += r
    return -ret, info


def best_hand_flick(prob: PlantProblem) -> float:
    """The lowest true J over a small family of hand-made flicks: an antagonist pair (MR-LR,
    IR-SR, IO-SO, either sign) pulsed by +a for k samples, braked by -b for one (or none), then
    the held command again."""
    W = prob.cost.window
    best = np.inf
    for i, j in ((1, 3), (0, 2), (4, 5)):
        for sign in (1.0, -1.0):
            d = np.zeros(6)
            d[i], d[j] = sign, -sign
            for k in (1, 2):
                for a in np.linspace(0.2, 1.2, 6):
                    for b in (0.0, 0.2, 0.4, 0.6):
                        U = np.tile(prob.u_hold, (k + 1 + W, 1))
                        U[:k] += a * d
                        U[k] -= b * d
                        best = min(best, prob.true_cost(np.clip(U, 0.0, prob.u_max))[0])
    return best


def test_omega_vjp_matches_central_differences(env):
    env.reset(options={"goal": (0.5, 0.0), "start": "zero"})
    prob = PlantProblem.from_env(env)
    rng = np.random.default_rng(3)
    U = np.clip(env.u_hold + rng.normal(0.0, 0.3, (9, 6)), 0.0, env.u_max)
    C = rng.normal(size=(10, 3))
    C[7:] = 0.0  # samples past the last seeded one are not rolled out: their rows get 0
    G = omega_vjp(prob.P, prob.nsub, prob.n_ms, prob.s0, U, C)
    assert np.all(G[7:] == 0.0)

    def F(V):
        return float(np.sum(C[1:] * _states(prob, V, 2)[1:, 4:7]))

    eps = 1e-6
    Gf = np.zeros_like(U)
    for k in range(len(U)):
        for m in range(6):
            Up, Um = U.copy(), U.copy()
            Up[k, m] += eps
            Um[k, m] -= eps
            Gf[k, m] = (F(Up) - F(Um)) / (2 * eps)
    # central differences: truncation ~eps^2 and rounding ~1e-16 / eps of the O(1) functional
    err = np.linalg.norm(G - Gf) / np.linalg.norm(Gf)
    assert err < 1e-7  # measured 3.4e-10


def test_end_penalty_value_and_gradient(env):
    """Both conditions violated (peak under min_peak_speed, no stop at T): the penalised
    fixed-T cost and its gradient agree with central differences; the unpenalised cost is the
    env's fixed-T cost."""
    env.reset(options={"goal": (0.5, 0.0), "start": "zero"})
    prob = PlantProblem.from_env(env)
    T = earliest_end(prob)
    assert T == 2
    U = flick_plans(prob)[0]
    U[0] = prob.u_hold + 0.3 * (U[0] - prob.u_hold)  # too slow a pulse
    U[1] = prob.u_hold
    s = np.linalg.norm(_states(prob, U, T)[1:T + 1, 4:7], axis=1)
    c = prob.cost
    assert s.max() < c.min_peak_speed and s[-1] > c.end_fraction * s.max()
    J, G = prob.fun_grad(T, end_at_T=True)(U)
    pen = prob.end_penalty(_states(prob, U, T), T, want_grad=False)[0]
    assert pen > 0.0
    assert J == pytest.approx(prob.fixed_T_cost(U, T) + pen, rel=1e-14)  # measured 6e-16
    assert prob.fun_grad(T)(U)[0] == pytest.approx(prob.fixed_T_cost(U, T), rel=1e-14)
    eps = 1e-6
    Gf = np.zeros_like(U)
    for k in range(len(U)):
        for m in range(6):
            Up, Um = U.copy(), U.copy()
            Up[k, m] += eps
            Um[k, m] -= eps
            Gf[k, m] = (prob.fixed_T_cost(Up, T, True) - prob.fixed_T_cost(Um, T, True)) / (
                2 * eps)
    err = np.linalg.norm(G - Gf) / np.linalg.norm(Gf)
    assert err < 1e-7  # measured 4.4e-10 (J ~ 100: rounding ~1e-14 / eps relative to |G| ~ 1e3)


@pytest.mark.parametrize("start,goal", TINY, ids=["zero-goal0", "ecc-goal=start", "0.2deg",
                                                  "0.5deg-down"])
def test_plant_sqp_beats_hand_flicks_and_holding_still(env, start, goal):
    pol = PlantSQPPolicy()
    J_env, info = _episode(env, pol, start, goal)
    env.reset(options={"goal": goal, "start": start})
    prob = PlantProblem.from_env(env)
    J_hold = prob.true_cost(np.tile(prob.u_hold, (prob.cost.window + 1, 1)))[0]
    J_flick = best_hand_flick(prob)
    # holding still never fires the rule: J_D(T_max) plus the offset's accuracy cost
    assert J_hold >= duration_cost(prob.cost.t_max_ms, prob.cost.beta)
    assert J_flick < J_hold  # the family has a plan that fires the rule
    pi = pol.plan_info
    assert pi["J"] <= J_flick  # measured 0.285-0.294 against 0.388-0.402
    # the env pays the planned true cost, but for its float32 actions: their rounding (~2e-7
    # rad) moves the plan off the edge of the dead zone's capture where the branch polish
    # leaves it (J jumps there by ~1e-4); measured up to 4.7e-5
    assert J_env == pytest.approx(pi["J"], abs=1e-4)
    assert info["saccade_ended"] and pi["T"] == earliest_end(prob)


def test_earliest_end_plan_fires_the_rule_at_T0(env):
    """The winning flick ends at T0 by the env's rule and leaves the end penalty at 0."""
    env.reset(options={"goal": (0.0, 0.0), "start": "zero"})
    res = optimal_plan(env, (0.0, 0.0), env.start_state.to_vector(), env.u_hold)
    prob = PlantProblem.from_env(env)
    U = res["commands"]
    T0 = earliest_end(prob)
    S = _states(prob, U, T0)
    assert saccade_end(np.linalg.norm(S[1:, 4:7], axis=1), env.control_dt_ms,
                       env.cost) == T0 == res["T"]
    assert prob.end_penalty(S, T0)[0] == 0.0


def test_other_planners_on_goal_equal_start(env):
    """linear-qp and plant-mpc run on goal == start; plant-sqp is no worse than either."""
    J_sqp, _ = _episode(env, PlantSQPPolicy(), "zero", (0.0, 0.0))
    J_plateau = duration_cost(env.cost.t_max_ms, env.cost.beta)
    for pol in (LinearQPPolicy(), PlantMPCPolicy()):
        J, info = _episode(env, pol, "zero", (0.0, 0.0))
        assert np.isfinite(J) and info["saccade_ended"]
        assert J_sqp <= J + 1e-12, pol.name
    assert J < J_plateau  # plant-mpc's first plan is plant-sqp's flick


def test_mid_saccade_earliest_end_brakes(env):
    """Mid-saccade, past the peak speed, the rule can fire at the next sample: one brake plan,
    which slows the eye where holding the last command does not stop it."""
    obs, info = env.reset(options={"goal": (10.0, 0.0), "start": "zero"})
    pol = LinearQPPolicy()
    pol.reset(env, obs, info)
    for _ in range(4):
        obs, *_ = env.step(pol.act(obs))
    st = env.unwrapped.episode_status()
    assert not st["ended"] and st["peak_speed"] > env.cost.min_peak_speed
    prob = PlantProblem(env.plant, st["state"], st["u_held"], env.goal_rotvec, env.n_ms,
                        env.control_dt_ms, env.cost, env.u_max, elapsed=st["elapsed"],
                        peak_speed=st["peak_speed"])
    assert earliest_end(prob) == 1
    plans = flick_plans(prob)
    assert len(plans) == 1 and plans[0].shape == (1 + prob.cost.window, 6)
    hold = np.tile(prob.u_hold, (1 + prob.cost.window, 1))
    speed_hold = np.linalg.norm(_states(prob, hold, 1)[1, 4:7])
    speed_brake = np.linalg.norm(_states(prob, plans[0], 1)[1, 4:7])
    assert speed_brake < 0.5 * speed_hold  # measured 0.0017 rad/s against 3.9


def test_normal_saccade_unchanged():
    """A paper-set saccade (the smallest, 5 deg right) against its committed plant-sqp J: the
    earliest-end step loses there and the rest of the search is the one committed."""
    rows = {(r["set"], r["sequence"], int(r["index"])): float(r["J"])
            for r in csv.DictReader(open(ROOT / "docs" / "results" / "saccades.csv"))
            if r["policy"] == "plant-sqp"}
    sac = get_set("paper").saccades[0]
    env = BioEyeEnv()
    pol = PlantSQPPolicy()
    J, _ = _episode(env, pol, sac.start, sac.goal_azel)
    flick = min(e["J_true"] for e in pol.plan_info["log"] if e["source"].startswith("earliest"))
    assert flick > pol.plan_info["J"]
    # the search is chaotic in the last bits (run-to-run spread up to 1e-4 between processes
    # on a 22 deg saccade); measured 0 difference on all 48 paper saccades
    assert J == pytest.approx(rows[("paper", "zero", 0)], abs=1e-4)
