"""Receding horizon on the true plant (plant-mpc) against its first plan (plant-sqp).

    PYTHONPATH=. python benchmarks/bench_mpc.py [--every 3 5] [--json out.json]

Per saccade and re-plan interval k: the env's J of plant-mpc, the J of its first plan (what
plant-sqp plays), the number of re-plans, the mean time per control step spent in ``act``
(re-plans included) and per re-plan, and linear-qp's planning time on the same saccade in the
same run (the anchor).
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from eye_gym.agents.linear_qp import LinearQPPolicy  # noqa: E402
from eye_gym.agents.plant_sqp import PlantMPCPolicy  # noqa: E402
from eye_gym.envs.bioeye import BioEyeEnv  # noqa: E402
from eye_gym.evaluation import run_saccade  # noqa: E402

GOALS = {"R22.6": (22.6, 0.0), "LU11.3": (-11.3, 11.3), "RD5": (5.0, -5.0),
         "D22.6": (0.0, -22.6)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--every", type=int, nargs="+", default=[3, 5])
    ap.add_argument("--json", default="")
    args = ap.parse_args()
    if any(k < 1 for k in args.every):
        ap.error(f"--every must be >= 1, got {args.every}")
    env = BioEyeEnv()
    run_saccade(env, PlantMPCPolicy(every=2, d=1, maxiter=2, scan_maxiter=2), (5.0, 0.0))
    out = []
    print(f"{'saccade':8s} {'k':>3s} {'J mpc':>8s} {'J first':>8s} {'dJ':>9s} {'replans':>7s} "
          f"{'s/step':>7s} {'s/replan':>8s} {'first s':>7s} {'lqp s':>7s}")
    for name, goal in GOALS.items():
        lq = run_saccade(env, LinearQPPolicy(), goal)
        for k in args.every:
            pol = PlantMPCPolicy(every=k)
            r = run_saccade(env, pol, goal)
            info = pol.plan_info
            reps = info["replans"]
            row = {"saccade": name, "every": k, "J": r.J, "J_first": info["J_first"],
                   "replans": len(reps), "act_s_per_step": info["act_s_per_step"],
                   "s_per_replan": float(np.mean([e["seconds"] for e in reps])) if reps else 0.0,
                   "first_plan_s": info["first_plan_s"], "linear_qp_plan_s": lq.plan_time_s}
            out.append(row)
            print(f"{name:8s} {k:3d} {r.J:8.5f} {info['J_first']:8.5f} "
                  f"{r.J - info['J_first']:+9.2e} {len(reps):7d} {row['act_s_per_step']:7.3f} "
                  f"{row['s_per_replan']:8.3f} {row['first_plan_s']:7.3f} {lq.plan_time_s:7.3f}",
                  flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
