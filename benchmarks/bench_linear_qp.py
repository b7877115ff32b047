"""Speed of the linear-QP controller on the 24-saccade zero-initial set, and its main sequence.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_linear_qp.py            # timing (one core)
    python benchmarks/bench_linear_qp.py --main-sequence                  # calibration report

Timing covers, per saccade, env reset (pretension), linearisation (cached after the first start),
the outer search over d = 10 horizons (plus the integer refinement unless ``--no-refine``), the
QPs and the open-loop playback through ``BioEyeEnv``. Anchors measured in the same run: one
plant rollout of 2e6 ms and one bounded QP solve (T = T_max).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core, and no BLAS thread contention
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from eye_gym import rotations as rot  # noqa: E402
from eye_gym.agents.linear_qp import CondensedQP, LinearQPPolicy, solve_fixed_horizon  # noqa: E402
from eye_gym.cost import CostParams  # noqa: E402
from eye_gym.envs import BioEyeEnv  # noqa: E402
from eye_gym.envs.episode import offset_gaze  # noqa: E402


def zero_initial_set() -> list[tuple[float, float]]:
    """Goals (azimuth, elevation) deg of the 24-saccade zero-initial set."""
    try:
        from eye_gym.saccade_sets import paper_set  # the official definition, when present

        return [tuple(float(x) for x in s.goal_azel) for s in paper_set()]
    except ImportError:
        pass
    goals = []
    for amp in (5.0, 15.0, 33.0):
        for direction in range(0, 360, 45):  # 0 = rightward, 90 = up
            az, el = rot.gaze_to_azel(offset_gaze(np.array([1.0, 0.0, 0.0]), amp, direction))
            goals.append((float(az), float(el)))
    return goals


def play(env: BioEyeEnv, policy: LinearQPPolicy, goal, start="zero") -> dict:
    obs, info = env.reset(options={"goal": goal, "start": start})
    policy.reset(env, obs, info)
    done = False
    speed = []
    ret = 0.0
    while not done:
        obs, r, done, _, info = env.step(policy.act(obs))
        speed.append(np.linalg.norm(info["omega"]))
        ret += r
    amp = float(rot.angle_between_deg(rot.gaze_direction(env.start_state.quat),
                                      rot.azel_to_gaze(*goal)))
    # signed amplitude error along the saccade: negative = undershoot
    g0 = rot.gaze_direction(env.start_state.quat)
    reached = float(rot.angle_between_deg(g0, rot.gaze_direction(info["quat"])))
    return {"goal": goal, "amplitude_deg": amp, "T_plan_ms": policy.plan_info["T_ms"],
            "end_ms": info["saccade_end_ms"], "peak_dps": float(np.degrees(max(speed))),
            "error_deg": info["gaze_error_deg"], "gain": reached / amp, "J": -ret}


def cost_from_args(a) -> CostParams:
    changes = {k: getattr(a, k) for k in ("lambda_accuracy", "lambda_duration", "lambda_energy",
                                          "beta", "omega_scale") if getattr(a, k) is not None}
    return CostParams().replace(**changes)


def main_sequence(cost: CostParams) -> None:
    env = BioEyeEnv(cost=cost)
    pol = LinearQPPolicy(evaluate_on_plant=True)
    print(f"cost: {cost}")
    res = play(env, pol, (22.0, 0.0))
    print("\n22 deg rightward from primary: cost vs planning horizon T "
          "(pred = linear model, plant = played on the true plant at horizon T;"
          " rule = saccade end by the 10% rule)")
    print(f"{'T_ms':>6} {'grid':>4} {'J':>8} {'lA*JA':>8} {'lE*JE':>8} {'lD*JD':>8} "
          f"{'plant_J':>8} {'plant_lA*JA':>11} {'rule_end':>8}")
    for r in pol.plan_info["per_T"]:
        print(f"{r['T_ms']:6.0f} {'*' if r['grid'] else '':>4} {r['J']:8.4f} {r['wJ_A']:8.4f} "
              f"{r['wJ_E']:8.4f} {r['wJ_D']:8.4f} {r['plant_J']:8.4f} "
              f"{cost.lambda_accuracy * r['plant_J_A']:11.4f} {r['rule_T_ms']:8.0f}")
    print(f"chosen T = {pol.plan_info['T_ms']:.0f} ms; played: end {res['end_ms']} ms, "
          f"peak {res['peak_dps']:.0f} deg/s, gain {res['gain']:.3f}")
    print("\nmain sequence (zero start)")
    print(f"{'dir':>5} {'A':>5} {'T_plan':>6} {'end':>5} {'Vpk':>5} {'gain':>6} {'err':>5}")
    rows = []
    pol = LinearQPPolicy()
    for direction in (0.0, 45.0, 90.0, 180.0, 270.0):
        for amp in (5.0, 10.0, 15.0, 22.0, 28.0, 33.0):
            az, el = rot.gaze_to_azel(offset_gaze(np.array([1.0, 0.0, 0.0]), amp, direction))
            r = play(env, pol, (float(az), float(el)))
            rows.append((direction, amp, r["T_plan_ms"], r["end_ms"], r["peak_dps"], r["gain"]))
            print(f"{direction:5.0f} {amp:5.1f} {r['T_plan_ms']:6.0f} {r['end_ms']:5.0f} "
                  f"{r['peak_dps']:5.0f} {r['gain']:6.3f} {r['error_deg']:5.2f}")
    a = np.array(rows, float)
    for name, sel in (("horizontal", np.isin(a[:, 0], (0.0, 180.0))), ("all", slice(None))):
        b = a[sel]
        slope, icpt = np.polyfit(b[:, 1], b[:, 3], 1)
        print(f"{name}: duration (10% rule) = {slope:.2f} ms/deg * A + {icpt:.1f} ms; "
              f"planning T = {np.polyfit(b[:, 1], b[:, 2], 1)[0]:.2f} A + "
              f"{np.polyfit(b[:, 1], b[:, 2], 1)[1]:.1f}; mean gain {b[:, 5].mean():.3f}")


def benchmark(refine: bool) -> None:
    goals = zero_initial_set()
    env = BioEyeEnv()
    # warm-up outside the timing: numba kernels are cached on disk but loaded on first call
    play(env, LinearQPPolicy(refine=refine), (10.0, 0.0))
    pol = LinearQPPolicy(refine=refine)
    n_qp = 0
    n_bounded = 0
    t0 = time.perf_counter()
    results = []
    for g in goals:
        results.append(play(env, pol, g))
        n_qp += pol.plan_info["n_qp"]
        n_bounded += sum(r["solver"] == "clarabel" for r in pol.plan_info["per_T"])
    t_set = time.perf_counter() - t0
    # continuous sequence: every start re-solves the pretension and re-linearises
    pol_c = LinearQPPolicy(refine=refine)
    env.reset(options={"goal": goals[0], "start": "zero"})  # the sequence starts at primary
    t0 = time.perf_counter()
    cont = [play(env, pol_c, g, start="zero" if i == 0 else "continuous")
            for i, g in enumerate(goals)]
    t_cont = time.perf_counter() - t0

    # anchors
    rng = np.random.default_rng(0)
    U = np.repeat(rng.uniform(0.0, 3.0, (2000, 6)), 1000, axis=0)  # 2e6 ms, 1-s holds
    t0 = time.perf_counter()
    env.plant.rollout(U)
    t_roll = time.perf_counter() - t0
    model = pol.model_for(env)
    T = env.cost.t_max_steps(env.control_dt_ms)
    qp = CondensedQP(model, T, env.cost)
    goal = rot.listing_rotvec(33.0, 0.0)
    t0 = time.perf_counter()
    n_rep = 20
    for _ in range(n_rep):
        solve_fixed_horizon(model, qp, goal, model.u_bar, env.cost, env.control_dt_ms, env.u_max)
    t_qp = (time.perf_counter() - t0) / n_rep
    import clarabel

    # one solve forced through Clarabel (bounded solver) on the same problem
    s0 = time.perf_counter()
    qp2 = CondensedQP(model, T, env.cost)
    qp2._Z = None  # disable the unconstrained shortcut
    for _ in range(n_rep):
        solve_fixed_horizon(model, qp2, goal, model.u_bar, env.cost, env.control_dt_ms,
                            env.u_max, settings=None)
    t_cl = (time.perf_counter() - s0) / n_rep
    errs = np.array([r["error_deg"] / r["amplitude_deg"] for r in results])
    errs_c = np.array([r["error_deg"] / r["amplitude_deg"] for r in cont])
    print(f"linear-qp, {len(goals)}-saccade zero-initial set, d = 10"
          f"{' + integer refinement' if refine else ''}: {t_set:.2f} s "
          f"({1000 * t_set / len(goals):.0f} ms per saccade; {n_qp} QPs, {n_bounded} of them "
          f"with active bounds (Clarabel); mean relative error {errs.mean():.3f})")
    print(f"continuous sequence (re-linearised at every start): {t_cont:.2f} s; "
          f"mean relative error {errs_c.mean():.3f}")
    print(f"anchor: plant rollout of 2e6 ms: {t_roll:.2f} s; one QP (T = T_max, 450 variables): "
          f"{1000 * t_qp:.2f} ms unconstrained-exact, {1000 * t_cl:.1f} ms via Clarabel "
          f"{clarabel.__version__}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--main-sequence", action="store_true",
                    help="print the 22-deg cost-vs-T table and the main sequence instead")
    ap.add_argument("--no-refine", action="store_true", help="grid of 10 horizons only")
    for k in ("lambda_accuracy", "lambda_duration", "lambda_energy", "beta", "omega_scale"):
        ap.add_argument("--" + k.replace("_", "-"), type=float, default=None, dest=k)
    a = ap.parse_args(argv)
    if a.main_sequence:
        main_sequence(cost_from_args(a))
    else:
        benchmark(refine=not a.no_refine)


if __name__ == "__main__":
    main()
