"""plant-sqp against its committed results: J per saccade no worse than docs/results (issue 11).

    PYTHONPATH=. python benchmarks/check_plant_sqp.py [--sets paper heldout]
        [--sequences zero continuous] [--limit N] [--policy plant-sqp] [--search JSON]
        [--csv out.csv] [--committed fa571f1] [--per-saccade] [--same-starts]

Plays ``--policy`` through the episode runner (:func:`eye_gym.evaluation.run_set`) on the
sets and sequences, and compares each saccade's J with the row of the same policy name (default
``plant-sqp``), set, sequence and index in ``docs/results/saccades.csv`` (or that file at the
git revision ``--committed``, e.g. ``fa571f1``: the finite-difference plant-sqp that issue 11's
target refers to). Prints per group: the
mean old and new J, the mean and largest change, how many saccades are worse by more than
``--tol`` (1e-4), the planning time per saccade with linear-qp's on the same saccades (the
anchor, same run) and the spread of the multi-start optima (per saccade: worst and median minus
best over the start kinds). ``--search`` passes :func:`~eye_gym.agents.plant_sqp.optimise`
arguments to the policy (e.g. ``'{"scan_stop": null, "maxls": 20, "restarts": 0}'``, the
default before issue 11's speed-up), to time and score another configuration. Exit status 1
when a saccade is worse than ``--tol``.

In continuous sequences each saccade starts where this run's previous one ended, so its start is
not exactly the committed run's; the comparison there is per position in the sequence. With
``--same-starts`` each continuous saccade is also solved from the committed row's own start
(its ``start_az_deg``, ``start_el_deg``, at rest with the pretension solved there, as a
continuous start is; torsion in Listing's plane instead of the carried ~1e-4): the like-for-like
comparison of the same problem, reported as the group ``<set>/continuous@committed-starts``.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from eye_gym.agents.registry import make_policy  # noqa: E402
from eye_gym.envs.bioeye import BioEyeEnv  # noqa: E402
from eye_gym.evaluation import run_set  # noqa: E402
from eye_gym.saccade_sets import Saccade, get_set  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def committed(path: Path, policy: str, rev: str = "") -> dict:
    """J per (set, sequence, index) of ``policy`` in the results csv (at git revision ``rev``)."""
    if rev:
        rel = path.relative_to(ROOT).as_posix()
        text = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{rel}"], check=True,
                              capture_output=True, text=True).stdout
    else:
        text = path.read_text()
    out = {}
    for r in csv.DictReader(io.StringIO(text)):
        if r["policy"] == policy:
            out[(r["set"], r["sequence"], int(r["index"]))] = r
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", nargs="+", default=["paper", "heldout"])
    ap.add_argument("--sequences", nargs="+", default=["zero", "continuous"])
    ap.add_argument("--limit", type=int, default=0, help="first N saccades of each set (0: all)")
    ap.add_argument("--policy", default="plant-sqp")
    ap.add_argument("--reference", default="plant-sqp",
                    help="policy name of the committed rows to compare with")
    ap.add_argument("--search", default="{}",
                    help="JSON object of optimise() arguments for the policy")
    ap.add_argument("--committed", default="",
                    help="git revision of docs/results/saccades.csv to compare with "
                         "(default: the working tree's file)")
    ap.add_argument("--tol", type=float, default=1e-4)
    ap.add_argument("--csv", default="", help="write per-saccade rows here")
    ap.add_argument("--per-saccade", action="store_true",
                    help="print every saccade's old and new J (default: only the worse ones)")
    ap.add_argument("--no-anchor", action="store_true", help="skip the linear-qp timing")
    ap.add_argument("--same-starts", action="store_true",
                    help="also solve each continuous saccade from the committed row's start")
    args = ap.parse_args()
    if args.limit < 0:
        ap.error(f"--limit must be >= 0, got {args.limit}")
    try:
        search = json.loads(args.search)
    except json.JSONDecodeError as e:
        ap.error(f"--search must be a JSON object, got {args.search!r} ({e})")
    if not isinstance(search, dict):
        ap.error(f"--search must be a JSON object, got {args.search!r}")
    try:
        ref_rows = committed(ROOT / "docs" / "results" / "saccades.csv", args.reference,
                             args.committed)
    except subprocess.CalledProcessError as e:
        ap.error(f"--committed: cannot read docs/results/saccades.csv at {args.committed!r} "
                 f"({e.stderr.strip()})")
    ref = {k: float(r["J"]) for k, r in ref_rows.items()}
    env = BioEyeEnv()
    warm = make_policy(args.policy, **search)  # compile the kernels outside the timings
    run_set(env, warm, get_set("paper").saccades[:1], "zero", progress=False)
    rows = []
    bad = 0
    print(f"{'set/sequence':20s} {'n':>3s} {'J old':>8s} {'J new':>8s} {'mean d':>9s} "
          f"{'max d':>9s} {'worse':>5s} {'s/sacc':>7s} {'lqp s':>7s} {'spread med':>10s} "
          f"{'spread max':>10s}")
    for set_name in args.sets:
        sset = get_set(set_name)
        items = sset.saccades[:args.limit] if args.limit else sset.saccades
        groups = list(args.sequences)
        if args.same_starts and "continuous" in groups:
            groups.append("continuous@committed-starts")
        for group in groups:
            seq = group.split("@")[0]
            pol = make_policy(args.policy, **search)
            t0 = time.perf_counter()
            if group.endswith("@committed-starts"):
                given = []
                for i, s in enumerate(items):
                    r = ref_rows[(set_name, seq, i)]
                    given.append(Saccade(s.goal_azel, (float(r["start_az_deg"]),
                                                       float(r["start_el_deg"])), s.label))
                recs = run_set(env, pol, given, "given", progress=False, set_name=set_name)
            else:
                recs = run_set(env, pol, items, seq, progress=False, set_name=set_name)
            wall = time.perf_counter() - t0
            lqp_s = float("nan")
            if not args.no_anchor:
                lrecs = run_set(env, make_policy("linear-qp"), items,
                                "given" if "@" in group else seq, progress=False,
                                set_name=set_name)
                lqp_s = float(np.mean([r.plan_time_s for r in lrecs]))
            d, old, new, spread_med, spread_max = [], [], [], [], []
            for r in recs:
                key = (set_name, seq, r.index)
                ms = r.plan_info.get("multistart", {})
                row = {"set": set_name, "sequence": group, "index": r.index, "label": r.label,
                       "J_new": r.J, "J_old": ref.get(key, float("nan")),
                       "plan_s": r.plan_time_s, "T": r.cost["T"],
                       "ms_best": ms.get("best"), "ms_median": ms.get("median"),
                       "ms_worst": ms.get("worst")}
                rows.append(row)
                if key in ref:
                    d.append(r.J - ref[key])
                    old.append(ref[key])
                    new.append(r.J)
                if ms.get("best") is not None:
                    spread_med.append(ms["median"] - ms["best"])
                    spread_max.append(ms["worst"] - ms["best"])
            for row in rows[-len(recs):]:
                diff = row["J_new"] - row["J_old"]
                if args.per_saccade or diff > args.tol:
                    print(f"  {row['index']:3d} {row['label']:8s} old {row['J_old']:.6f} new "
                          f"{row['J_new']:.6f} {diff:+.2e}{'  WORSE' if diff > args.tol else ''}")
            d = np.array(d)
            worse = int(np.sum(d > args.tol))
            bad += worse
            print(f"{set_name + '/' + group:20s} {len(recs):3d} {np.mean(old):8.4f} "
                  f"{np.mean(new):8.4f} {np.mean(d):+9.2e} {np.max(d):+9.2e} {worse:5d} "
                  f"{np.mean([r.plan_time_s for r in recs]):7.3f} {lqp_s:7.3f} "
                  f"{np.median(spread_med):10.2e} {np.max(spread_max):10.2e}"
                  f"   ({wall:.0f} s)", flush=True)
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    print(f"saccades worse than committed by more than {args.tol:g}: {bad}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
