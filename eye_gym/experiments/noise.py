"""Monte Carlo evaluation of open-loop plans under signal-dependent motor noise (issue 12).

    python -m eye_gym.experiments.noise [--repeats 50] [--noise human] [--out docs/results/noise]
    python -m eye_gym.experiments.noise --calibrate --noise 0.3 [--repeats 20]

For every saccade of the paper set (zero-initial) each controller plans once (its plan does not
depend on the noise draws: the plan is made at reset) and the plan is played ``repeats`` times in
``BioEyeEnv(motor_noise=...)``, repeat j of saccade i seeded ``SEED0 + 1000 i + j``. Every
played saccade is scored by :func:`eye_gym.analysis.tables.record_metrics` (the one set of
metrics: 10%-rule end, amplitude, acceleration time, skewness = acceleration-time fraction), the
repeats of a saccade by :func:`eye_gym.analysis.noise.saccade_stats` and the main sequence by
:func:`eye_gym.analysis.tables.main_sequence_of`; the tables, figures and report are
:mod:`eye_gym.analysis.noise`'s.

Writes ``saccades.csv`` (per saccade and controller), ``summary.json`` (tables, targets, main
sequences, the human and paper references), ``report.txt`` and the figures.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from eye_gym.agents.base import OpenLoopPolicy
from eye_gym.agents.rl.conditions import describe, records_mismatch
from eye_gym.analysis.noise import (
    HUMAN,
    HUMAN_SCATTER_PCT,
    TARGETS,
    amplitude_trend,
    by_amplitude,
    compare,
    fig_accel,
    fig_endpoints,
    fig_main_sequence,
    fig_profiles,
    report,
    saccade_stats,
)
from eye_gym.analysis.tables import PAPER, main_sequence_of, record_metrics
from eye_gym.envs import BioEyeEnv
from eye_gym.noise import HUMAN_MOTOR_NOISE, motor_noise_coefficient
from eye_gym.runner import run_saccade
from eye_gym.saccade_sets import paper_set

SEED0 = 12_000
CONTROLLERS = ("linear-qp", "minvar-qp", "plant-sqp", "minvar-sqp", "ppo", "ppo-noise")
"""The controllers of the default run: the open-loop planners without and with the noise in their
cost (linear model, true plant), and the closed-loop PPO trained without and under the noise."""


class _Replay(OpenLoopPolicy):
    """Plays a fixed command plan (rad) open loop."""

    def __init__(self, name: str, commands: np.ndarray) -> None:
        super().__init__()
        self.name = name
        self._U = np.asarray(commands, float)

    def plan(self, env) -> np.ndarray:
        return self._U


def _policy(name: str):
    """The policy ``name``; a trained agent may play at another motor noise than it was trained
    at (the point of the study: ppo was trained without noise), which its records then say
    (``plan_info["training_mismatch"]``, the report's notes)."""
    from eye_gym.agents.registry import make_policy

    return make_policy(name, rl={"allow_mismatch": ("motor_noise",)})


def run_controller(name: str, motor_noise: float, repeats: int, saccades=None,
                   keep_records: int = 0) -> tuple[list[dict], list[dict], dict]:
    """Play each saccade ``repeats`` times in a noisy env.

    An open-loop planner plans once per saccade (in the noisy env: the noise-aware planners read
    ``env.motor_noise``; the plan does not depend on the draws) and the plan is replayed; a
    closed-loop policy (the RL agents) acts on every repeat, so it can correct the noise.

    Returns:
        (per-saccade stats, all per-repeat metrics, {label: first ``keep_records`` records}).
    """
    saccades = paper_set().saccades if saccades is None else saccades
    env = BioEyeEnv(motor_noise=motor_noise)
    pol = _policy(name)
    rows, allm, kept = [], [], {}
    for i, s in enumerate(saccades):
        player = pol
        if isinstance(pol, OpenLoopPolicy):
            env.reset(seed=0, options={"goal": s.goal_azel, "start": "zero"})
            player = _Replay(name, pol.plan(env))
        recs, ms = [], []
        for j in range(repeats):
            rec = run_saccade(env, player, s.goal_azel, "zero", policy_name=name,
                              set_name="paper", sequence="zero", index=i, label=s.label,
                              seed=SEED0 + 1000 * i + j)
            recs.append(rec)
            ms.append(record_metrics(rec))
        outside = describe(records_mismatch(recs))
        rows.append({"policy": name, "motor_noise": motor_noise, **saccade_stats(recs, ms),
                     "training_mismatch": outside})
        allm.extend(ms)
        if keep_records:
            kept[s.label] = recs[:keep_records]
    return rows, allm, kept


def calibrate(repeats: int, s0: float = HUMAN_MOTOR_NOISE) -> dict:
    """linear-qp's mean amplitude scatter (% of amplitude) on the paper set at ``s0`` and the
    coefficient that scales it to :data:`HUMAN_SCATTER_PCT` (the scatter is proportional to s
    to first order; the result is then checked by a second run)."""
    rows, _, _ = run_controller("linear-qp", s0, repeats)
    sd0 = amplitude_trend(rows)["sd_along_pct_mean"]
    s1 = s0 * HUMAN_SCATTER_PCT / sd0
    rows1, _, _ = run_controller("linear-qp", s1, repeats)
    return {"s0": s0, "sd_along_pct_at_s0": sd0, "s1": s1,
            "sd_along_pct_at_s1": amplitude_trend(rows1)["sd_along_pct_mean"],
            "target_pct": HUMAN_SCATTER_PCT, "repeats": repeats}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m eye_gym.experiments.noise",
                                 description="Monte Carlo of open-loop planners and "
                                             "closed-loop agents under motor noise")
    ap.add_argument("--repeats", type=int, default=50, help="noisy repeats per saccade")
    ap.add_argument("--noise", default="human", help='motor_noise: a number >= 0 or "human"')
    ap.add_argument("--out", default="docs/results/noise", help="output folder")
    ap.add_argument("--controllers", nargs="+", default=list(CONTROLLERS),
                    help=f"policies of eye_gym.agents.registry (default: {' '.join(CONTROLLERS)}"
                         f"); open-loop ones plan once per saccade, closed-loop ones act on "
                         f"every repeat")
    ap.add_argument("--calibrate", action="store_true",
                    help="measure linear-qp's scatter at --noise and the coefficient of the "
                         "human level; writes calibration.json")
    args = ap.parse_args(argv)
    try:
        try:
            level: float | str = float(args.noise)
        except ValueError:
            level = args.noise  # a name such as "human"
        s = motor_noise_coefficient(level)
    except (TypeError, ValueError) as e:
        ap.error(f"argument --noise: {e}")
    if args.calibrate and s <= 0:
        ap.error("argument --noise: --calibrate needs a coefficient > 0")
    from eye_gym.agents.registry import POLICIES

    bad = [c for c in args.controllers if c not in POLICIES]
    if bad:
        ap.error(f"argument --controllers: unknown policy {bad[0]!r}; known: "
                 f"{', '.join(POLICIES)}")
    if args.repeats < 2:
        ap.error(f"argument --repeats: must be >= 2, got {args.repeats}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if args.calibrate:  # --noise is the starting coefficient s0
        cal = calibrate(args.repeats, s)
        print(json.dumps(cal, indent=1))
        (out / "calibration.json").write_text(json.dumps(cal, indent=1))
        return 0
    tables, allm, kept, rows_all = {}, {}, {}, []
    for name, level in (("deterministic", 0.0), *((c, s) for c in args.controllers)):
        pol = "linear-qp" if name == "deterministic" else name
        reps = 2 if name == "deterministic" else args.repeats
        rows, ms, kp = run_controller(pol, level, reps, keep_records=20)
        for r in rows:
            r["policy"] = name
        rows_all += rows
        tables[name] = {"by_amplitude": by_amplitude(rows), "trend": amplitude_trend(rows),
                        "main_sequence": main_sequence_of(ms),
                        "training_mismatch": next((r["training_mismatch"] for r in rows
                                                   if r["training_mismatch"]), "")}
        allm[name], kept[name] = ms, kp
        print(f"{name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    summary = {"motor_noise": s, "repeats": args.repeats, "seed0": SEED0, "tables": tables,
               "targets": TARGETS, "human": HUMAN, "paper_table_IV": PAPER["table_IV"],
               "comparison": compare([r for r in rows_all if r["policy"] != "deterministic"])}
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    with open(out / "saccades.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows_all[0]))
        w.writeheader()
        w.writerows(rows_all)
    text = report(summary)
    (out / "report.txt").write_text(text + "\n")
    noisy = {k: v for k, v in tables.items() if k != "deterministic"}
    fig_accel({k: [r for r in rows_all if r["policy"] == k] for k in tables}, out / "accel.png")
    fig_endpoints({k: [r for r in rows_all if r["policy"] == k] for k in noisy},
                  out / "endpoints.png")
    fig_profiles({k: kept[k] for k in noisy}, out / "profiles.png")
    fig_main_sequence({k: allm[k] for k in tables},
                      {k: tables[k]["main_sequence"] for k in tables}, out / "main_sequence.png")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
