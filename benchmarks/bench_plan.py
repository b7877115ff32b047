"""ppo-plan against plant-sqp: planning time per saccade measured in the same run, and the
mean J ratio on the held-out and paper sets (zero-initial and continuous).

Planning time is ``SaccadeRecord.plan_time_s`` (the policy's ``reset``: for ppo-plan one
forward pass and the basis, for plant-sqp the whole optimisation) on the first ``--n-time``
held-out saccades, both policies in this process, one after the other. The J ratios compare
ppo-plan's records (``eye_gym.evaluation.run_set``) with plant-sqp's per-saccade J in the
committed full run (``docs/results/saccades.csv``, the same sets, cost and env), so plant-sqp
is not re-run for them; ``--rerun-sqp`` re-runs it instead.

    OMP_NUM_THREADS=1 python benchmarks/bench_plan.py             # timing + J ratios
    OMP_NUM_THREADS=1 python benchmarks/bench_plan.py --no-sets   # timing only
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

from eye_gym.agents.registry import make_policy
from eye_gym.envs.bioeye import BioEyeEnv
from eye_gym.evaluation import run_saccade, run_set
from eye_gym.saccade_sets import heldout_set, paper_set

ROOT = Path(__file__).resolve().parent.parent
RESULTS_CSV = ROOT / "docs" / "results" / "saccades.csv"


def sqp_from_csv(path: Path) -> dict[tuple[str, str], list[float]]:
    """plant-sqp's per-saccade J by (set, sequence), in set order, from a results CSV."""
    out: dict[tuple[str, str], list[tuple[int, float]]] = {}
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            if r["policy"] == "plant-sqp":
                out.setdefault((r["set"], r["sequence"]), []).append((int(r["index"]),
                                                                      float(r["J"])))
    return {k: [J for _, J in sorted(v)] for k, v in out.items()}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n-time", type=int, default=6, help="held-out saccades timed per policy")
    p.add_argument("--no-sets", action="store_true", help="skip the J ratios on the sets")
    p.add_argument("--rerun-sqp", action="store_true",
                   help="re-run plant-sqp on the sets instead of reading its committed J")
    p.add_argument("--results", type=Path, default=RESULTS_CSV)
    a = p.parse_args(argv)
    plan, sqp = make_policy("ppo-plan"), make_policy("plant-sqp")
    env = BioEyeEnv()
    sacc = heldout_set().saccades[:a.n_time]
    times = {}
    for name, pol in (("ppo-plan", plan), ("plant-sqp", sqp)):
        run_saccade(env, pol, sacc[0].goal_azel)  # warm-up (imports, JIT caches)
        recs = [run_saccade(env, pol, s.goal_azel) for s in sacc]
        times[name] = np.array([r.plan_time_s for r in recs])
        J = np.mean([r.J for r in recs])
        print(f"{name:10s} planning time per saccade: median {np.median(times[name]) * 1e3:9.3f}"
              f" ms, mean {times[name].mean() * 1e3:9.3f} ms; mean J {J:.4f}"
              f" ({len(sacc)} held-out saccades)")
    ratio = np.median(times["plant-sqp"]) / np.median(times["ppo-plan"])
    print(f"speed-up (median plant-sqp / median ppo-plan planning time): {ratio:.0f}x")
    obs = np.stack([plan.observation(env.unwrapped) for _ in range(1024)])
    t0 = time.perf_counter()
    plan.net.model.predict(plan.net.normalize_obs(obs), deterministic=True)
    print(f"ppo-plan batched: 1024 plans in one forward pass "
          f"{(time.perf_counter() - t0) * 1e6 / 1024:.1f} us per plan")
    if a.no_sets:
        return
    ref = None if a.rerun_sqp else sqp_from_csv(a.results)
    for s in (paper_set(), heldout_set()):
        for seq in ("zero", "continuous"):
            t0 = time.perf_counter()
            recs = run_set(BioEyeEnv(), plan, s, seq, progress=False)
            J = np.array([r.J for r in recs])
            J_ref = np.array(ref[(s.name, seq)]) if ref is not None else np.array(
                [r.J for r in run_set(BioEyeEnv(), sqp, s, seq, progress=False)])
            err = np.array([r.info["gaze_error_deg"] for r in recs])
            end = np.array([r.info.get("saccade_end_ms") or np.nan for r in recs])
            ok = np.mean([bool(r.info.get("is_success")) for r in recs])
            print(f"{s.name:8s} {seq:10s} ppo-plan J {J.mean():.4f}  plant-sqp J "
                  f"{J_ref.mean():.4f}  ratio {J.mean() / J_ref.mean():.4f}  (per saccade "
                  f"{np.min(J / J_ref):.3f}..{np.max(J / J_ref):.3f}; gaze error "
                  f"{err.mean():.2f} deg, end {np.nanmean(end):.0f} ms, success {ok:.2f}; "
                  f"{time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
