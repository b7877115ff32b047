"""Listing's plane under the 2-D (gaze-direction, torsion-free) accuracy cost (issue 12), with or
without the fixation-force cost J_F.

    python -m eye_gym.analysis.cost2d [--out docs/results/cost2d]
    python -m eye_gym.analysis.cost2d --runs linear-qp@gaze-2d plant-sqp@gaze-2d-fixation ... \\
        --out docs/results/cost2d_fixation

Each run ``POLICY@COST`` plays the paper set and the oculomotor set (zero-initial) with that
policy (:func:`eye_gym.agents.registry.make_policy`) in an env with that cost: a preset name, or
``PRESET:field=value[,field=value]`` for a variant (e.g.
``gaze-2d-fixation:lambda_fixation=0.003``). The default runs are linear-qp with the default 3-D
zero-torsion accuracy and with ``"gaze-2d"`` (``torsion_weight = 0``: the goal fixes the gaze
direction only), as in docs/results/cost2d. Every run is scored by
:func:`eye_gym.analysis.tables.analyse_group` (Listing's-plane fit, torsion STD and max per
amplitude bin in Listing's coordinates and in the lab frame), beside the paper's Table III
(linear controller, zero-initial).

Where a run's cost has J_F (``lambda_fixation`` > 0) the summary adds (docs/fixation.md):
the static prediction of :mod:`eye_gym.analysis.fixation` at the set's goals (the torsion and
hold the fixation cost alone chooses, for the scalar level f_0 and for Eq. (22)'s per-cable
tensions), the primary position of least fixation force, and per run the comparison of the
final holds with that optimum and with Eq. (22). Writes ``summary.json``, ``report.txt``,
``listing_<set>.png`` and, with J_F, ``fixation_torsion_<set>.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from eye_gym.agents.registry import make_policy
from eye_gym.analysis.figures import _new, listing_planes, save_figure
from eye_gym.analysis.fixation import (
    eq22_reference,
    hold_comparison,
    primary_position,
    static_prediction,
)
from eye_gym.analysis.tables import PAPER, analyse_group
from eye_gym.cost import CostParams, parse_cost_spec
from eye_gym.envs import BioEyeEnv
from eye_gym.runner import run_set
from eye_gym.saccade_sets import oculomotor_set, paper_set

COSTS = ("default", "gaze-2d")
DEFAULT_RUNS = tuple(f"linear-qp@{c}" for c in COSTS)
SETS = {"paper": paper_set, "oculomotor": oculomotor_set}


def parse_run(spec: str) -> tuple[str, str, CostParams]:
    """``POLICY@COST`` -> (policy name, cost spec, cost)."""
    policy, at, cost = spec.partition("@")
    if not at or not policy:
        raise ValueError(f"bad run {spec!r}: use POLICY@COST, e.g. linear-qp@gaze-2d")
    return policy, cost, parse_cost_spec(cost)


def _run_summary(recs, g: dict, seconds: float) -> dict:
    """What the report shows of one run: the Listing tables, errors, mean cost terms, time."""
    out = {"listing": g["listing"], "torsion_listing": g["torsion_listing"],
           "torsion_lab": g["torsion_lab"], "rel_error": g["summary"]["rel_error"], "n": g["n"],
           "J_mean": float(np.mean([r.J for r in recs])),
           "weighted_mean": {k: float(np.mean([r.weighted.get(k, 0.0) for r in recs]))
                             for k in ("duration", "accuracy", "energy", "fixation")},
           "T_ms_mean": float(np.mean([r.cost["T_ms"] for r in recs])),
           "seconds": seconds}
    return out


def run(out: Path, runs: Sequence[str] = DEFAULT_RUNS, sets: Sequence[str] = tuple(SETS),
        progress: bool = False) -> dict:
    """Play every run on every set; returns the summary (figures written to ``out``)."""
    parsed = [parse_run(r) for r in runs]
    summary: dict = {"paper_table_III_zero": PAPER["table_III"]["zero"],
                     "paper_listing_rotation_z_deg": PAPER["listing_rotation_z_deg"],
                     "runs_spec": list(runs), "runs": {}}
    fix_costs = {c.fixation_tension for _, _, c in parsed if c.lambda_fixation > 0}
    plant = BioEyeEnv().plant
    if fix_costs:
        refs = {f"level f_0 = {f0:g} N": f0 for f0 in sorted(fix_costs)}
        refs["Eq. (22) tensions at primary"] = eq22_reference(plant)
        summary["fixation"] = {
            "references": {k: np.atleast_1d(v).tolist() for k, v in refs.items()},
            "primary_position": {k: primary_position(plant, v) for k, v in refs.items()},
            "static": {}}
    for set_name in sets:
        S = SETS[set_name]()
        groups, fix_groups = [], []
        if fix_costs:
            goals = [s.goal_azel for s in S.saccades]
            summary["fixation"]["static"][set_name] = {
                k: static_prediction(plant, goals, v) for k, v in refs.items()}
        for spec, (policy, cost_spec, cost) in zip(runs, parsed, strict=True):
            t0 = time.perf_counter()
            recs = run_set(BioEyeEnv(cost=cost), make_policy(policy), S, "zero",
                           progress=False, policy_name=policy)
            dt = time.perf_counter() - t0
            g = analyse_group(recs)
            key = f"{S.name}/{spec}"
            summary["runs"][key] = _run_summary(recs, g, dt)
            if fix_costs and (cost.lambda_fixation > 0 or cost.torsion_weight == 0):
                # torsion-free runs: their holds against the fixation optimum (the level of the
                # fixation runs for those without J_F)
                f0 = cost.fixation_tension if cost.lambda_fixation > 0 else min(fix_costs)
                hold = hold_comparison(recs, plant, cost.replace(fixation_tension=f0))
                summary["runs"][key]["hold"] = hold
                fix_groups.append((spec, hold))
            if ":" not in cost_spec:  # the figure shows the presets, not the sensitivity runs
                groups.append((spec, recs, g["listing"]))
            if progress:
                print(f"{key}: {dt:.1f} s", file=sys.stderr)
        if groups:
            listing_planes(groups, out / f"listing_{S.name}.png",
                           title=f"{S.name} set, zero-initial: Listing's plane per policy@cost")
        if fix_costs and fix_groups:
            torsion_figure(fix_groups, out / f"fixation_torsion_{S.name}.png",
                           title=f"{S.name} set: final torsion vs the fixation optimum")
    return summary


def torsion_figure(groups: Sequence[tuple[str, dict]], path: Path, title: str = "") -> Path:
    """Final torsion psi (about the line of sight, re the Listing orientation of the reached
    gaze) of each saccade against the fixation optimum's psi at that gaze, one marker per run;
    the diagonal is 'the hold is the fixation optimum', psi = 0 is Listing's law."""
    fig, axes = _new(5.2, 4.6)
    ax = axes[0][0]
    lo, hi = 0.0, 0.0
    for i, (label, hold) in enumerate(groups):
        x = np.array([r["psi_opt_deg"] for r in hold["rows"]])
        y = np.array([r["psi_deg"] for r in hold["rows"]])
        ax.plot(x, y, "os^vD"[i % 5], ms=4, alpha=0.8, label=label)
        lo, hi = min(lo, x.min(), y.min()), max(hi, x.max(), y.max())
    ax.plot([lo, hi], [lo, hi], "k--", lw=0.8, label="hold = fixation optimum")
    ax.axhline(0.0, color="tab:blue", lw=0.8)
    ax.set_xlabel("fixation-optimal torsion psi* at the reached gaze (deg)")
    ax.set_ylabel("final torsion psi (deg)")
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    return save_figure(fig, path)


def report(summary: dict) -> str:
    lines = ["Torsion STD / max (deg) per amplitude bin, zero-initial"]
    paper = summary["paper_table_III_zero"]
    for key, r in summary["runs"].items():
        L = r["listing"]
        w = r.get("weighted_mean", {})
        lines.append(f"\n{key}: Listing's plane rotation z {L['rotation_z_deg']:.2f} deg, "
                     f"y {L['rotation_y_deg']:.2f} deg (tilt {L['tilt_deg']:.2f}), "
                     f"rms {L['rms_deg']:.3f} deg; relative error {r['rel_error']['mean']:.3f}")
        if w:
            lines.append(f"  J {r['J_mean']:.4f} (duration {w['duration']:.4f}, accuracy "
                         f"{w['accuracy']:.4f}, energy {w['energy']:.4f}, fixation "
                         f"{w['fixation']:.4f}); T {r['T_ms_mean']:.1f} ms; {r['seconds']:.0f} s")
        for t_l, t_lab in zip(r["torsion_listing"], r["torsion_lab"], strict=True):
            if t_l["bin"] == "outside":
                continue
            p = paper.get(t_l["bin"], {}).get("linear", (float("nan"),) * 2)
            lines.append(f"  {t_l['bin']:>6} n={t_l['n_saccades']:2d}  Listing {t_l['std_deg']:.3f}"
                         f" / {t_l['max_deg']:.3f}   lab {t_lab['std_deg']:.3f} / "
                         f"{t_lab['max_deg']:.3f}   paper linear {p[0]} / {p[1]}")
        if "hold" in r:
            h = r["hold"]["summary"]
            lines.append(f"  final hold: |psi - psi*| {h['abs_psi_minus_opt_deg']:.2f} deg; max "
                         f"|u - u_fix| {h['du_fix_max']:.3f} rad, max |u - u_eq22| "
                         f"{h['du_eq22_max']:.3f} rad; RMS |f - f_0| {h['f_rms_dev']:.3f} N "
                         f"(optimum there {h['f_rms_dev_opt']:.3f} N); end torque "
                         f"{1e3 * h['tau_end_max']:.2f} mN m, drift {h['drift_deg']:.3f} deg "
                         f"in 300 ms after the window")
    fx = summary.get("fixation")
    if fx:
        lines.append("\nThe fixation cost alone (static: eye at rest at each goal, torsion and "
                     "hold chosen by min sum (f - f_0)^2)")
        for ref, pp in fx["primary_position"].items():
            lines.append(f"  {ref}: least-force orientation rotated {pp['angle_deg']:.2f} deg "
                         f"from straight ahead (gaze az {pp['gaze_azel_deg'][0]:.2f}, el "
                         f"{pp['gaze_azel_deg'][1]:.2f} deg, torsion {pp['torsion_deg']:.2f} deg); "
                         f"J {pp['J']:.4f} N^2 there, {pp['J_straight']:.4f} straight ahead")
        for set_name, by_ref in fx["static"].items():
            for ref, st in by_ref.items():
                L = st["listing"]
                tl = ", ".join(f"{t['bin']} {t['std_deg']:.2f} / {t['max_deg']:.2f}"
                               for t in st["torsion_listing"] if t["bin"] != "outside")
                lines.append(f"  {set_name} goals, {ref}: plane rotation z "
                             f"{L['rotation_z_deg']:.2f}, y {L['rotation_y_deg']:.2f} deg, rms "
                             f"{L['rms_deg']:.3f} deg; torsion STD / max (Listing) {tl}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m eye_gym.analysis.cost2d",
                                 description="Listing's plane under the 2-D accuracy cost")
    ap.add_argument("--out", default="docs/results/cost2d", help="output folder")
    ap.add_argument("--runs", nargs="+", default=list(DEFAULT_RUNS), metavar="POLICY@COST",
                    help="runs: a policy name and a cost preset, optionally with field=value "
                         "changes (default: %(default)s)")
    ap.add_argument("--sets", nargs="+", default=list(SETS), choices=list(SETS),
                    help="saccade sets (default: both)")
    ap.add_argument("--progress", action="store_true", help="print each run's time")
    args = ap.parse_args(argv)
    from eye_gym.agents.registry import PolicyUnavailable, check_env_conditions

    try:
        for r in args.runs:
            policy, _, cost = parse_run(r)
            # a trained agent learned one cost: another is refused here, in one line (its
            # reset would raise it at the first saccade)
            check_env_conditions(policy, BioEyeEnv(cost=cost))
    except (ValueError, PolicyUnavailable) as e:
        ap.error(f"argument --runs: {e}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    summary = run(out, args.runs, args.sets, args.progress)
    summary["command"] = "python -m eye_gym.analysis.cost2d " + " ".join(
        sys.argv[1:] if argv is None else argv)
    summary["seconds"] = time.perf_counter() - t0
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    text = report(summary)
    (out / "report.txt").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
