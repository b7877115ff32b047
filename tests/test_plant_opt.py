"""The true-plant optimum as a service (optimal_plan), plant-sqp-chain and plant-mpc."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import return_rtol

from eye_gym.agents.plant_sqp import (
    PlantMPCPolicy,
    PlantProblem,
    PlantSQPChainPolicy,
    PlantSQPPolicy,
    env_episode_state,
    optimal_plan,
)
from eye_gym.envs.bioeye import BioEyeEnv
from eye_gym.evaluation import run_saccade, run_set
from eye_gym.plant.adjoint import plan_cost_grad
from eye_gym.saccade_sets import Saccade

FAST = dict(d=3, maxiter=30, scan_maxiter=10, refine=1, polish=1, max_walk=1)
"""A small search: these tests check definitions and bookkeeping, not optimality."""


@pytest.fixture
def env():
    e = BioEyeEnv()
    yield e
    e.close()


def _action64(env, u):
    """The env's action for command u in float64 (command_to_action rounds to float32, a
    command error up to ~5e-8 rad; at the dead zone's edge, where optimal plans can sit, that
    moves J by up to ~2e-4)."""
    uh = env.u_hold
    return np.clip((u - uh) / np.where(u >= uh, env.u_max - uh, uh), -1.0, 1.0)


def _play(env, commands, n=None):
    """Play commands (last row held) until the episode ends or n steps; returns reward sum."""
    ret, k, done = 0.0, 0, False
    while not done and (n is None or k < n):
        u = commands[min(k, len(commands) - 1)]
        _, r, done, _, _ = env.step(_action64(env, u))
        ret += r
        k += 1
    return ret, done


def test_mid_saccade_replan_is_the_rest_of_the_episode(env):
    """From a mid-saccade state of a played plan: the replanned J is not worse than continuing,
    and both are exactly what the env still charges."""
    goal = (15.0, -5.0)
    env.reset(options={"goal": goal, "start": "zero"})
    pol = PlantSQPPolicy(**FAST)
    U = pol.plan(env)
    n0 = 6
    _play(env, U, n0)
    st = env_episode_state(env)
    assert st["elapsed"] == n0 and not st["ended"] and st["peak_speed"] > 1.0
    assert np.linalg.norm(st["state"][4:7]) > 1.0  # moving
    rest = U[n0:]
    prob = PlantProblem(env.plant, st["state"], st["u_held"], env.goal_rotvec, env.n_ms,
                        env.control_dt_ms, env.cost, env.u_max, elapsed=n0,
                        peak_speed=st["peak_speed"])
    J_cont = prob.true_cost(rest)[0]
    ret_cont, done = _play(env, rest)
    assert done
    assert -ret_cont == pytest.approx(J_cont, rel=1e-12)  # measured 2e-16 (one ulp)
    res = optimal_plan(env, goal, st["state"], st["u_held"], elapsed=n0,
                       peak_speed=st["peak_speed"], warm_starts=[rest], **FAST)
    assert res["J"] <= J_cont
    env.reset(options={"goal": goal, "start": "zero"})
    _play(env, U, n0)
    ret_new, done = _play(env, res["commands"])
    assert done
    assert -ret_new == pytest.approx(res["J"], rel=1e-12)  # measured 2e-16 (one ulp)


def test_fresh_plan_from_a_moving_state_is_the_chain_episode(env):
    """elapsed = 0 from the end state of a saccade: the cost of a 'chain' start there."""
    env.reset(options={"goal": (10.0, 0.0), "start": "zero"})
    U = PlantSQPPolicy(**FAST).plan(env)
    _play(env, U, 9)  # stop mid-flight: the next episode starts moving
    while True:
        _, _, done, _, _ = env.step(env.command_to_action(U[-1]))
        if done:
            break
    env.reset(options={"goal": (-5.0, 8.0), "start": "chain"})
    s0 = env.start_state.to_vector()
    res = optimal_plan(env, (-5.0, 8.0), s0, env.u_hold, **FAST)
    ret, done = _play(env, res["commands"])
    assert done
    assert -ret == pytest.approx(res["J"], rel=1e-12)  # measured 2e-16 (one ulp)


def test_chain_policy_sequence_pays_its_planned_cost(env):
    pol = PlantSQPChainPolicy(**FAST)
    assert pol.continuous_start == "chain" and PlantSQPPolicy.continuous_start == "continuous"
    recs = run_set(env, pol, [Saccade((8.0, 0.0)), Saccade((-4.0, 6.0))], "continuous",
                   progress=False)
    assert np.linalg.norm(recs[1].u_hold - recs[0].commands[-1]) < 1e-9  # command carried over
    for i, r in enumerate(recs):
        # the env plays the plan through float32 actions, each command within
        # 2^-24 |u - u_hold| of the plan's: J moves by at most the plant's exact gradient (at
        # the episode's T, from its start: at rest, then the carried state) times that, to
        # first order, plus the return's rounding; measured rel 4e-10
        s0 = np.r_[r.start_quat, np.zeros(3) if i == 0 else recs[i - 1].omega[-1], np.zeros(3)]
        _, G = plan_cost_grad(env.unwrapped.plant, s0, r.commands, r.u_hold, r.goal_rotvec[1:],
                              r.cost["T"], env.unwrapped.n_ms, env.unwrapped.cost)
        f32 = float(np.sum(np.abs(G) * 2.0**-24 * np.abs(r.commands - r.u_hold)))
        assert r.J == pytest.approx(r.plan_info["J"], rel=return_rtol(r.n_steps), abs=f32)
        ms = r.plan_info["multistart"]
        assert ms["best"] <= ms["median"] <= ms["worst"]
        assert r.plan_info["J"] <= ms["best"] + 1e-12


def test_mpc_never_worse_than_its_first_plan(env):
    pol = PlantMPCPolicy(every=4, **FAST)
    rec = run_saccade(env, pol, (-11.3, 11.3))
    info = pol.plan_info
    assert len(info["replans"]) >= 2
    for r in info["replans"]:
        assert r["J"] <= r["J_shifted"] + 1e-12
    assert rec.J <= info["J_first"] * (1 + 1e-6)
    assert info["act_s_per_step"] > 0.0


def test_optimal_plan_rejects_bad_state(env):
    env.reset(options={"goal": (5.0, 0.0)})
    with pytest.raises(ValueError, match="state"):
        optimal_plan(env, (5.0, 0.0), np.zeros(5), env.u_hold)
    with pytest.raises(ValueError, match="elapsed"):
        optimal_plan(env, (5.0, 0.0), env.start_state.to_vector(), env.u_hold, elapsed=500)


def test_scan_stops_after_two_durations_above_its_best(env):
    from eye_gym.agents.plant_sqp import optimise

    env.reset(options={"goal": (5.0, 0.0), "start": "zero"})
    prob = PlantProblem.from_env(env)
    kw = dict(d=10, scan_maxiter=10, refine=0, raw_polish=False)

    def scan_J(res):
        return [e["J_true"] for e in res["log"] if e["source"].startswith("scan")]

    full = scan_J(optimise(prob, [], scan_stop=None, **kw))
    assert len(full) == 10
    # where the rule stops: after the first two durations in a row above 1.02 x the best before
    n, best, above = len(full), np.inf, 0
    for i, J in enumerate(full):
        above = above + 1 if J > 1.02 * best else 0
        best = min(best, J)
        if above == 2:
            n = i + 1
            break
    assert n < 10  # a 5 deg saccade's J rises past its best duration (measured: stops at 4)
    assert scan_J(optimise(prob, [], scan_stop=0.02, **kw)) == full[:n]
    with pytest.raises(ValueError, match="walk solve"):
        optimise(prob, [], walk_solves=("basis", "newton"), **kw)


def test_dead_zone_polish_reaches_the_committed_optimum_of_a_stalled_saccade(env):
    """held10 (zero start): L-BFGS-B stalled at the edge of the dead-zone capture 2.6e-4 above
    the finite-difference plant-sqp of commit fa571f1 (J 0.883374, docs/results/saccades.csv
    there); the branch polish must end at or below it (issue 11: within 1e-4), and never
    raises the fixed-T cost of the plan it starts from."""
    from eye_gym.agents.plant_sqp import dead_zone_polish
    from eye_gym.saccade_sets import get_set

    s = get_set("heldout").saccades[10]
    env.reset(seed=0, options={"goal": s.goal_azel, "start": "zero"})
    pol = PlantSQPPolicy()
    U = pol.plan(env)
    J = pol.plan_info["J"]
    assert J <= 0.8833739539712631 + 1e-4  # measured 0.883291
    prob = PlantProblem.from_env(env.unwrapped)
    T = pol.plan_info["T"]
    U0 = U[:T + env.cost.window]
    U1, info = dead_zone_polish(prob, U0, T, maxiter=10)
    assert info["J_plan"] <= prob.fixed_T_cost(U0, T)
    # the polish scores with the gradient pass, equal to the env rollout to ~1e-16
    assert prob.fixed_T_cost(U1, T) == pytest.approx(info["J_plan"], rel=1e-12, abs=0)


def test_search_options_are_checked_once_and_override_in_order(env):
    """optimise's settings are one SearchOptions (checked when a policy is built, not at its
    first plan); keywords override an options object; a keyword that is no setting is a
    TypeError naming it."""
    from eye_gym.agents.plant_sqp import FAST_SEARCH, SearchOptions, optimise

    with pytest.raises(ValueError, match="unknown start kind 'warmest'; choose from"):
        PlantSQPPolicy(starts=("warmest",))
    with pytest.raises(ValueError, match="unknown walk solve 'newton'"):
        SearchOptions(walk_solves=("newton",))
    with pytest.raises(TypeError, match="no_such_setting"):
        PlantSQPPolicy(no_such_setting=1)
    assert PlantSQPPolicy(**FAST_SEARCH).options == SearchOptions(**FAST_SEARCH)
    env.reset(options={"goal": (5.0, 0.0), "start": "zero"})
    prob = PlantProblem.from_env(env)
    kw = dict(d=3, scan_maxiter=5, refine=0, raw_polish=False, branch_polish=0,
              earliest=False)
    a = optimise(prob, [], SearchOptions(**kw, scan_stop=None))
    b = optimise(prob, [], SearchOptions(**kw), scan_stop=None)
    strip = [{k: v for k, v in e.items() if k != "seconds"} for e in a["log"]]
    assert strip == [{k: v for k, v in e.items() if k != "seconds"} for e in b["log"]]
    from eye_gym.agents.sqp_common import duration_grid

    assert [e["source"] for e in a["log"]] == [  # scan_stop=None: every duration (23, 46, 70)
        f"scan T={T} from scan" for T in duration_grid(prob.cost, prob.dt_ms, 3)]
    with pytest.raises(TypeError, match="no_such_setting"):
        optimise(prob, [], no_such_setting=1)


def test_control_period_of_a_bare_plant_is_the_envs_default_in_ms():
    """optimal_plan on a plant: the control period defaults to the env's 3 ms whatever the
    plant's dt (was: 3 physics steps, i.e. 1.5 ms at dt = 0.5 ms), n_ms and dt_ms give each
    other, and two that disagree are one error naming both."""
    from eye_gym.agents.plant_sqp import control_period
    from eye_gym.envs.bioeye import DEFAULT_CONTROL_DT_MS
    from eye_gym.params import DEFAULT_PARAMS
    from eye_gym.plant import EyePlant

    fine = EyePlant(DEFAULT_PARAMS.replace(dt=5e-4))
    assert control_period(fine, None, DEFAULT_CONTROL_DT_MS) == (6, 3.0)
    assert control_period(fine, 4, None) == (4, 2.0)
    assert control_period(EyePlant(), None, 3.0) == (3, 3.0) == control_period(EyePlant(), 3,
                                                                               None)
    with pytest.raises(ValueError, match=r"n_ms = 3 physics steps of 0.5 ms disagree with "
                                         r"dt_ms = 3.0 ms \(6 steps\)"):
        control_period(fine, 3, 3.0)
    with pytest.raises(ValueError, match="dt_ms"):
        control_period(fine, None, 0.7)  # not a whole number of 0.5-ms steps
    with pytest.raises(ValueError, match="n_ms"):
        control_period(fine, 0, None)
    s0 = np.r_[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    uh = BioEyeEnv().rows.pretension.primary
    with pytest.raises(ValueError, match="disagree"):
        optimal_plan(fine, (5.0, 0.0), s0, uh, n_ms=3, dt_ms=3.0)
