"""Does Listing's law emerge from a 2-D accuracy cost (and a fixation cost)? The experiment
driver of docs/listing.md (issue 23; issue 12 before it).

    python -m eye_gym.analysis.cost2d [--out docs/results/cost2d]
    python -m eye_gym.analysis.cost2d --runs linear-qp@gaze-2d plant-sqp@gaze-2d-fixation ... \\
        --sets paper --sequences zero continuous --out docs/results/cost2d

Each run ``POLICY@COST`` plays each set (paper, oculomotor) in each sequence (zero-initial,
continuous) with that policy (:func:`eye_gym.agents.registry.make_policy`) in an env with that
cost: a preset name, or ``PRESET:field=value[,field=value]`` for a variant (e.g.
``gaze-2d-fixation:lambda_fixation=0.003``). The default runs are linear-qp, plant-sqp and
narx-sqp under the 3-D accuracy (``"default"``), the rotation-vector accuracy without r_x
(``"rotvec-2d"``, issue 12's cost: not torsion free), the line-of-sight accuracy
(``"gaze-2d"``) and that plus the fixation cost (``"gaze-2d-fixation"``; narx-sqp refuses J_F,
its model predicts no tensions), on the paper set.

Every run is scored by :func:`eye_gym.analysis.tables.analyse_group`: Listing's-plane fit,
primary position and torsion STD and max per amplitude bin (Listing's coordinates and lab
frame) over the end orientations (primary) and over the trajectory samples
(:func:`eye_gym.analysis.listing.population_tables`), the plane's rotation in three
parametrisations (whether it is a property of the orientations or of the coordinates), beside
the paper's Table III (its linear controller). Each run's final holds are compared with the
static fixation optimum and with Eq. (22)'s pretension where they ended
(:func:`eye_gym.analysis.fixation.hold_comparison`: the pretension the controller chose); the
static fixation optimum at the set's goals (:func:`eye_gym.analysis.fixation.static_prediction`,
the torsion and hold the fixation cost alone chooses) and the orientation of least fixation
force (its primary position) are reported beside the runs. Writes ``summary.json``,
``report.md`` (Markdown tables), ``listing_<set>_<sequence>.png`` and
``fixation_torsion_<set>_<sequence>.png``.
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
from eye_gym.analysis.fixation import hold_comparison, primary_position, static_prediction
from eye_gym.analysis.listing import PARAMETRISATIONS, POPULATIONS, ListingFit
from eye_gym.analysis.tables import PAPER, analyse_group
from eye_gym.cost import CostParams, parse_cost_spec
from eye_gym.envs import BioEyeEnv
from eye_gym.runner import run_set
from eye_gym.saccade_sets import oculomotor_set, paper_set

COSTS = ("default", "rotvec-2d", "gaze-2d", "gaze-2d-fixation")
NO_FIXATION = ("narx-sqp", "minvar-qp")
"""Policies that refuse a cost with J_F (their models predict no cable tensions; they raise at
the first saccade, so the CLI refuses the run up front)."""
DEFAULT_RUNS = tuple(f"{p}@{c}" for p in ("linear-qp", "plant-sqp", "narx-sqp") for c in COSTS
                     if not (p in NO_FIXATION and c.endswith("fixation")))
SETS = {"paper": paper_set, "oculomotor": oculomotor_set}
SEQUENCES = ("zero", "continuous")
BINS = ("<10", "10-20", "20-35")


def parse_run(spec: str) -> tuple[str, str, CostParams]:
    """``POLICY@COST`` -> (policy name, cost spec, cost)."""
    policy, at, cost = spec.partition("@")
    if not at or not policy:
        raise ValueError(f"bad run {spec!r}: use POLICY@COST, e.g. linear-qp@gaze-2d")
    return policy, cost, parse_cost_spec(cost)


def _static(plant, goals, f0: float) -> dict:
    """The static fixation optimum at ``goals`` (end orientations: fixations) with its plane's
    primary position."""
    st = static_prediction(plant, goals, f0)
    st["primary_azel_deg"] = list(ListingFit(**st["listing"]).primary_azel_deg)
    return st


def _run_summary(recs, g: dict, hold: dict, seconds: float) -> dict:
    """What the report shows of one run: both populations, errors, cost terms, holds, time."""
    err = [m["final_error_deg"] for m in g["metrics"]]
    return {"populations": g["populations"], "rel_error": g["summary"]["rel_error"],
            "gaze_error_deg": {"mean": float(np.mean(err)), "max": float(np.max(err))},
            "n": g["n"], "J_mean": float(np.mean([r.J for r in recs])),
            "weighted_mean": {k: float(np.mean([r.weighted.get(k, 0.0) for r in recs]))
                              for k in ("duration", "accuracy", "energy", "fixation")},
            "T_ms_mean": float(np.mean([r.cost["T_ms"] for r in recs])),
            "hold": hold, "seconds": seconds}


def _rl(policy: str, rl_path: str | None) -> dict | None:
    """``make_policy``'s ``rl`` for a run: the RL policies load ``rl_path`` when given."""
    from eye_gym.agents.registry import is_rl

    return {"path": rl_path} if rl_path and is_rl(policy) else None


def run(out: Path, runs: Sequence[str] = DEFAULT_RUNS, sets: Sequence[str] = ("paper",),
        sequences: Sequence[str] = ("zero",), progress: bool = False,
        rl_path: str | None = None) -> dict:
    """Play every run on every set and sequence; returns the summary (figures written to
    ``out``). ``rl_path``: a training run folder that the RL policies among the runs load
    instead of their shipped agent."""
    parsed = [parse_run(r) for r in runs]
    plant = BioEyeEnv().plant
    levels = sorted({c.fixation_tension for _, _, c in parsed})
    summary: dict = {"paper_table_III": PAPER["table_III"],
                     "paper_listing_rotation_z_deg": PAPER["listing_rotation_z_deg"],
                     "runs_spec": list(runs), "sets": list(sets), "sequences": list(sequences),
                     "populations": POPULATIONS, "runs": {},
                     "fixation": {"primary_position": {f"{f0:g}": primary_position(plant, f0)
                                                       for f0 in levels},
                                  "static": {}}}
    for set_name in sets:
        S = SETS[set_name]()
        goals = [s.goal_azel for s in S.saccades]
        summary["fixation"]["static"][set_name] = {f"{f0:g}": _static(plant, goals, f0)
                                                   for f0 in levels}
        for seq in sequences:
            groups, holds = [], []
            for spec, (policy, cost_spec, cost) in zip(runs, parsed, strict=True):
                t0 = time.perf_counter()
                recs = run_set(BioEyeEnv(cost=cost), make_policy(policy, rl=_rl(policy, rl_path)),
                               S, seq, progress=False, policy_name=policy)
                dt = time.perf_counter() - t0
                g = analyse_group(recs)
                hold = hold_comparison(recs, plant, cost)
                key = f"{S.name}/{seq}/{spec}"
                summary["runs"][key] = _run_summary(recs, g, hold, dt)
                if ":" not in cost_spec:  # the figures show the presets, not the variants
                    groups.append((spec, recs, g["populations"]))
                    holds.append((spec, hold))
                if progress:
                    print(f"{key}: {dt:.1f} s", file=sys.stderr)
            if groups:
                listing_planes(groups, out / f"listing_{S.name}_{seq}.png",
                               title=f"{S.name} set, {seq}: Listing's plane per policy@cost")
                torsion_figure(holds, out / f"fixation_torsion_{S.name}_{seq}.png",
                               title=f"{S.name} set, {seq}: final torsion vs the fixation "
                                     "optimum")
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
        ax.plot(x, y, "os^vDPX*"[i % 8], ms=4, alpha=0.8, label=label)
        lo, hi = min(lo, x.min(), y.min()), max(hi, x.max(), y.max())
    ax.plot([lo, hi], [lo, hi], "k--", lw=0.8, label="hold = fixation optimum")
    ax.axhline(0.0, color="tab:blue", lw=0.8)
    ax.set_xlabel("fixation-optimal torsion psi* at the reached gaze (deg)")
    ax.set_ylabel("final torsion psi (deg), end orientations")
    ax.legend(fontsize=6)
    if title:
        ax.set_title(title, fontsize=9)
    return save_figure(fig, path)


def _bins(rows: Sequence[dict], key: str = "std_deg", key2: str | None = "max_deg") -> list[str]:
    by = {r["bin"]: r for r in rows}
    out = []
    for b in BINS:
        r = by.get(b)
        if r is None or not r["n_saccades"]:
            out.append("-")
        else:
            out.append(f"{r[key]:.3f}" + (f" / {r[key2]:.3f}" if key2 else ""))
    return out


def _paper_bins(seq: str) -> list[str]:
    t = PAPER["table_III"].get(seq, {})
    return [f"{t[b]['linear'][0]} / {t[b]['linear'][1]}" if b in t else "-" for b in BINS]


def _row(cells: Sequence) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def report(summary: dict) -> str:
    """The summary as Markdown tables: per set and sequence, the torsion over the end
    orientations and over the trajectory samples (each against the paper's linear controller and
    the static fixation optimum), the plane's rotation in three parametrisations, and accuracy,
    cost and the pretension chosen."""
    lines = ["# Listing's plane under the 2-D accuracy costs (python -m eye_gym.analysis.cost2d)",
             "", "Torsion STD / max (deg) per target-amplitude bin in the Listing coordinates of "
             "each population's own fitted plane; lab: STD of 2 atan r_x. rot z / rot y: the "
             "plane's rotation about z and y (deg); rms: RMS distance from the plane (deg); "
             "primary: the plane's primary gaze (az, el deg; half-angle rule)."]
    fx = summary["fixation"]
    for set_name in summary["sets"]:
        for seq in summary["sequences"]:
            keys = [k for k in summary["runs"] if k.startswith(f"{set_name}/{seq}/")]
            if not keys:
                continue
            for pop, label in POPULATIONS.items():
                lines += ["", f"## {set_name} set, {seq}: {label}"
                          + (" (primary)" if pop == "end" else ""), "",
                          _row(["policy @ cost", "rot z", "rot y", "rms", "primary az, el",
                                *(f"{b} deg" for b in BINS), "lab STD <10 / 10-20 / 20-35"]),
                          _row(["---"] * 9)]
                for k in keys:
                    P = summary["runs"][k]["populations"][pop]
                    L = P["listing"]
                    pa = P["primary_azel_deg"]
                    lines.append(_row([k.split("/", 2)[2], f"{L['rotation_z_deg']:.2f}",
                                       f"{L['rotation_y_deg']:.2f}", f"{L['rms_deg']:.3f}",
                                       f"{pa[0]:.1f}, {pa[1]:.1f}", *_bins(P["torsion_listing"]),
                                       " / ".join(_bins(P["torsion_lab"], key2=None))]))
                if pop == "end":
                    for f0, st in fx["static"][set_name].items():
                        L, pa = st["listing"], st["primary_azel_deg"]
                        lines.append(_row([f"static fixation optimum (f_0 = {f0} N)",
                                           f"{L['rotation_z_deg']:.2f}",
                                           f"{L['rotation_y_deg']:.2f}", f"{L['rms_deg']:.3f}",
                                           f"{pa[0]:.1f}, {pa[1]:.1f}",
                                           *_bins(st["torsion_listing"]),
                                           " / ".join(_bins(st["torsion_lab"], key2=None))]))
                pr = summary["paper_listing_rotation_z_deg"].get(seq, {}).get("linear", "-")
                lines.append(_row(["paper's linear controller (Table III, all samples)", pr,
                                   "", "", "", *_paper_bins(seq), ""]))
            lines += ["", f"## {set_name} set, {seq}: the plane's rotation about z (deg) in three "
                      "parametrisations (end orientations; trajectory samples)", "",
                      _row(["policy @ cost", *PARAMETRISATIONS]), _row(["---"] * 4)]
            for k in keys:
                pops = summary["runs"][k]["populations"]
                cells = []
                for e, t in zip(pops["end"]["rotation_z_by_parametrisation"].values(),
                                pops["trajectory"]["rotation_z_by_parametrisation"].values(),
                                strict=True):
                    cells.append(f"{e:.2f}; {t:.2f}")
                lines.append(_row([k.split("/", 2)[2], *cells]))
            lines += ["", f"## {set_name} set, {seq}: accuracy, cost and the pretension chosen",
                      "", _row(["policy @ cost", "rel err", "gaze err mean / max (deg)", "J",
                                "lambda_F J_F", "T (ms)", "abs(psi - psi*) (deg)",
                                "max abs(u - u_eq22) (rad)", "max abs(u - u_fix) (rad)",
                                "RMS f - f_0 (N; optimum)", "tau_end (mN m)", "drift (deg)",
                                "time (s)"]),
                      _row(["---"] * 13)]
            for k in keys:
                r = summary["runs"][k]
                h = r["hold"]["summary"]
                lines.append(_row([
                    k.split("/", 2)[2], f"{r['rel_error']['mean']:.3f}",
                    f"{r['gaze_error_deg']['mean']:.3f} / {r['gaze_error_deg']['max']:.3f}",
                    f"{r['J_mean']:.4f}", f"{r['weighted_mean']['fixation']:.4f}",
                    f"{r['T_ms_mean']:.1f}", f"{h['abs_psi_minus_opt_deg']:.2f}",
                    f"{h['du_eq22_max']:.3f}", f"{h['du_fix_max']:.3f}",
                    f"{h['f_rms_dev']:.3f} ({h['f_rms_dev_opt']:.3f})",
                    f"{1e3 * h['tau_end_max']:.2f}", f"{h['drift_deg']:.3f}",
                    f"{r['seconds']:.0f}"]))
    lines += ["", "## The fixation cost alone: orientation of least fixation force", ""]
    for f0, pp in fx["primary_position"].items():
        lines.append(f"- f_0 = {f0} N: {pp['angle_deg']:.2f} deg from straight ahead (gaze az "
                     f"{pp['gaze_azel_deg'][0]:.2f}, el {pp['gaze_azel_deg'][1]:.2f} deg, "
                     f"torsion {pp['torsion_deg']:.2f} deg); J {pp['J']:.3g} N^2 there, "
                     f"{pp['J_straight']:.4f} straight ahead")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m eye_gym.analysis.cost2d",
                                 description="Listing's plane under the 2-D accuracy costs")
    ap.add_argument("--out", default="docs/results/cost2d", help="output folder")
    ap.add_argument("--runs", nargs="+", default=list(DEFAULT_RUNS), metavar="POLICY@COST",
                    help="runs: a policy name and a cost preset, optionally with field=value "
                         "changes (default: %(default)s)")
    ap.add_argument("--sets", nargs="+", default=["paper"], choices=list(SETS),
                    help="saccade sets (default: %(default)s)")
    ap.add_argument("--sequences", nargs="+", default=["zero"], choices=list(SEQUENCES),
                    help="sequences (default: %(default)s)")
    ap.add_argument("--rl-path", default=None, metavar="DIR",
                    help="a training run folder (train.py -f LOGS: LOGS/ppo/<env id>_N) that "
                         "the RL policies in --runs load (its best model) instead of the shipped "
                         "agent")
    ap.add_argument("--progress", action="store_true", help="print each run's time")
    args = ap.parse_args(argv)
    from eye_gym.agents.registry import PolicyUnavailable, check_env_conditions

    try:
        for r in args.runs:
            policy, _, cost = parse_run(r)
            if policy in NO_FIXATION and cost.lambda_fixation > 0:
                raise ValueError(f"{policy} does not support the fixation cost (lambda_fixation "
                                 f"= {cost.lambda_fixation}): its model predicts no cable "
                                 f"tensions")
            # a trained agent learned one cost: another is refused here, in one line (its
            # reset would raise it at the first saccade)
            check_env_conditions(policy, BioEyeEnv(cost=cost), _rl(policy, args.rl_path))
    except (ValueError, PolicyUnavailable) as e:
        ap.error(f"argument --runs: {e}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    summary = run(out, args.runs, args.sets, args.sequences, args.progress, args.rl_path)
    summary["command"] = "python -m eye_gym.analysis.cost2d " + " ".join(
        sys.argv[1:] if argv is None else argv)
    summary["seconds"] = time.perf_counter() - t0
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    text = report(summary)
    (out / "report.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
