"""Benchmark of narx-sqp (full 10-duration search) and plant-sqp on a few saccades.

    PYTHONPATH=. python benchmarks/bench_sqp.py [--quick] [--no-plant] [--no-narx]
        [--plant-configs NAME ...] [--json out.json]

Prints, per saccade and configuration: planning time, planned cost, the env's true cost J
(-return), the measured saccade end T, the final gaze error and the SLSQP iterations; then
plant-sqp (the full 10-duration search on exact adjoint gradients, warm-started from
linear-qp) per configuration with its planning time beside linear-qp's on the same saccade in
the same run (the anchor; ``ratio`` = plan s / lqp s) and linear-qp's optimality gap
(J - J_opt) / J_opt. A further anchor (a fixed plant rollout and a fixed SLSQP problem) is timed
at the start and end so that figures from a loaded machine can be compared.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from scipy.optimize import minimize  # noqa: E402

from eye_gym.agents.narx_sqp import NarxSQPPolicy  # noqa: E402
from eye_gym.agents.plant_sqp import FAST_SEARCH, PlantSQPPolicy  # noqa: E402
from eye_gym.envs.bioeye import BioEyeEnv  # noqa: E402

GOALS = {"10 deg right": (10.0, 0.0), "22 deg right": (22.0, 0.0),
         "15 deg oblique (up-right)": (10.6, 10.6)}
PLANT_CONFIGS = {
    "default (L-BFGS-B)": {},
    # the default before the scan's early stop and the shorter line searches
    "full scan, maxls 20": dict(scan_stop=None, maxls=20, restarts=0),
    "FAST_SEARCH": FAST_SEARCH,
    "SLSQP": dict(method="SLSQP"),
    "multi-start at every T": dict(refine=None),
}
CONFIGS = {
    "paper: SLSQP 15 it/T": dict(maxiter=15),
    "SLSQP to ftol 1e-7": dict(maxiter=300, ftol=1e-7),
    "L-BFGS-B to ftol 1e-7": dict(maxiter=300, ftol=1e-7, method="L-BFGS-B"),
}


def episode(env, policy, goal):
    obs, info = env.reset(options={"goal": goal, "start": "zero"})
    t0 = time.perf_counter()
    policy.reset(env, obs, info)
    t_plan = time.perf_counter() - t0
    ret, done = 0.0, False
    while not done:
        obs, r, done, _, info = env.step(policy.act(obs))
        ret += r
    return {"J": -ret, "plan_s": t_plan, "T_ms": info["saccade_end_ms"],
            "err_deg": info["gaze_error_deg"]}


def anchor() -> dict:
    """Fixed workloads timed in this run: 1e5 plant steps and a 300-variable bounded SLSQP."""
    from eye_gym.plant import EyePlant

    p = EyePlant()
    U = np.tile(p.pretension(), (100_000, 1))
    p.rollout(U[:10])
    t0 = time.perf_counter()
    p.rollout(U)
    t_plant = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    A = rng.normal(size=(300, 300)) / 30
    H = A @ A.T + np.eye(300)
    b = rng.normal(size=300)
    t0 = time.perf_counter()
    minimize(lambda x: (0.5 * x @ H @ x - b @ x, H @ x - b), np.ones(300), jac=True,
             method="SLSQP", bounds=[(0, 3)] * 300, options={"maxiter": 30})
    return {"plant_1e5_steps_s": t_plant, "slsqp_300var_30it_s": time.perf_counter() - t0}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="only the paper config, one saccade")
    ap.add_argument("--no-plant", action="store_true", help="skip plant-sqp")
    ap.add_argument("--no-narx", action="store_true", help="skip the narx-sqp configurations")
    ap.add_argument("--plant-configs", nargs="+", default=None, metavar="NAME",
                    help=f"plant-sqp configurations to run (default all: {list(PLANT_CONFIGS)})")
    ap.add_argument("--json", default="")
    args = ap.parse_args()
    for name in args.plant_configs or ():
        if name not in PLANT_CONFIGS:
            ap.error(f"--plant-configs: unknown configuration {name!r}; choose from "
                     f"{list(PLANT_CONFIGS)}")
    torch.set_num_threads(1)
    env = BioEyeEnv()
    goals = dict(list(GOALS.items())[:1]) if args.quick else GOALS
    configs = dict(list(CONFIGS.items())[:1]) if args.quick else CONFIGS
    out = {"anchor_before": anchor(), "narx": {}, "plant": {}}
    # compile the kernels outside the timings
    NarxSQPPolicy(d=1, maxiter=1).reset(env, *env.reset(options={"goal": (5.0, 0.0)}))
    print(f"anchor: {out['anchor_before']}")
    print(f"{'saccade':28s} {'config':24s} {'plan s':>7s} {'J_plan':>8s} {'J_env':>8s} "
          f"{'T ms':>6s} {'err':>6s} {'iters':>6s}")
    for gname, goal in goals.items() if not args.no_narx else ():
        for cname, kw in configs.items():
            pol = NarxSQPPolicy(**kw)
            r = episode(env, pol, goal)
            r.update(J_plan=pol.plan_info["J_plan"], T_plan_ms=pol.plan_info["T_ms"],
                     iters=sum(t["nit"] for t in pol.plan_info["table"]))
            out["narx"][f"{gname} | {cname}"] = r
            print(f"{gname:28s} {cname:24s} {r['plan_s']:7.2f} {r['J_plan']:8.4f} {r['J']:8.4f} "
                  f"{r['T_ms']:6.0f} {r['err_deg']:6.2f} {r['iters']:6d}")
    if not args.no_plant:
        from eye_gym.agents.linear_qp import LinearQPPolicy

        # compile the adjoint outside the timings
        episode(env, PlantSQPPolicy(d=1, maxiter=2, scan_maxiter=2), (5.0, 0.0))
        plant_cfgs = dict(list(PLANT_CONFIGS.items())[:1]) if args.quick else PLANT_CONFIGS
        if args.plant_configs:
            plant_cfgs = {k: PLANT_CONFIGS[k] for k in args.plant_configs}
        print(f"\n{'saccade':28s} {'policy':24s} {'plan s':>7s} {'lqp s':>7s} {'ratio':>6s} "
              f"{'J_env':>8s} {'gap':>7s} {'T ms':>6s} {'err':>6s}")
        for gname, goal in goals.items():
            lq = episode(env, LinearQPPolicy(), goal)  # the anchor: same saccade, same run
            for cname, kw in plant_cfgs.items():
                pol = PlantSQPPolicy(**kw)
                r = episode(env, pol, goal)
                J_opt = r["J"]
                rows = {f"plant-sqp {cname}": r, "linear-qp": lq}
                for name, row in rows.items():
                    row["gap"] = (row["J"] - J_opt) / J_opt
                    print(f"{gname:28s} {name:24s} {row['plan_s']:7.3f} {lq['plan_s']:7.3f} "
                          f"{row['plan_s'] / lq['plan_s']:6.1f} {row['J']:8.4f} "
                          f"{100 * row['gap']:6.2f}% {row['T_ms']:6.0f} {row['err_deg']:6.2f}")
                out["plant"][f"{gname} | {cname}"] = {
                    "rows": rows, "notes": pol.plan_info["warm_start_notes"],
                    "source": pol.plan_info["source"], "multistart": pol.plan_info["multistart"],
                    "inner_solves": len(pol.plan_info["log"])}
    out["anchor_after"] = anchor()
    print(f"anchor after: {out['anchor_after']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1, default=float)


if __name__ == "__main__":
    main()
