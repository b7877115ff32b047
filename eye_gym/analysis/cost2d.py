"""Scoring, tables and figures of the 2-D accuracy cost experiment of docs/listing.md (issue 23;
issue 12 before it; the driver is :mod:`eye_gym.experiments.cost2d`).

:func:`run_summary` is what the report shows of one run (both populations of
:func:`eye_gym.analysis.tables.analyse_group`, errors, cost terms, the final holds of
:func:`eye_gym.analysis.fixation.hold_comparison`); :func:`static_summary` the static fixation
optimum at a set's goals with its plane's primary position; :func:`torsion_figure` each run's
final torsion against the fixation optimum's; :func:`report` the whole summary as Markdown
tables beside the paper's Table III (its linear controller).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from eye_gym.analysis.fixation import static_prediction
from eye_gym.analysis.listing import PARAMETRISATIONS, POPULATIONS, ListingFit
from eye_gym.analysis.tables import PAPER
from eye_gym.plotting import new_figure, save_figure

BINS = ("<10", "10-20", "20-35")
"""Target-amplitude bins (deg) of the report's torsion columns."""


def static_summary(plant, goals, f0: float) -> dict:
    """The static fixation optimum at ``goals`` (end orientations: fixations) with its plane's
    primary position."""
    st = static_prediction(plant, goals, f0)
    st["primary_azel_deg"] = list(ListingFit(**st["listing"]).primary_azel_deg)
    return st


def run_summary(recs, g: dict, hold: dict, seconds: float) -> dict:
    """What the report shows of one run: both populations, errors, cost terms, holds, time."""
    err = [m["final_error_deg"] for m in g["metrics"]]
    return {"populations": g["populations"], "rel_error": g["summary"]["rel_error"],
            "gaze_error_deg": {"mean": float(np.mean(err)), "max": float(np.max(err))},
            "n": g["n"], "J_mean": float(np.mean([r.J for r in recs])),
            "weighted_mean": {k: float(np.mean([r.weighted.get(k, 0.0) for r in recs]))
                              for k in ("duration", "accuracy", "energy", "fixation")},
            "T_ms_mean": float(np.mean([r.cost["T_ms"] for r in recs])),
            "hold": hold, "seconds": seconds}


def torsion_figure(groups: Sequence[tuple[str, dict]], path: Path, title: str = "") -> Path:
    """Final torsion psi (about the line of sight, re the Listing orientation of the reached
    gaze) of each saccade against the fixation optimum's psi at that gaze, one marker per run;
    the diagonal is 'the hold is the fixation optimum', psi = 0 is Listing's law."""
    fig, axes = new_figure(5.2, 4.6)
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
    lines = ["# Listing's plane under the 2-D accuracy costs "
             "(python -m eye_gym.experiments.cost2d)",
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


if __name__ == "__main__":  # the command line of the reports in docs/results/cost2d*
    import sys

    print("python -m eye_gym.analysis.cost2d: error: the experiment driver moved to python -m "
          "eye_gym.experiments.cost2d (same arguments)", file=sys.stderr)
    raise SystemExit(2)
