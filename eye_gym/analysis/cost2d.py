"""Listing's plane under the 2-D (gaze-direction, torsion-free) accuracy cost (issue 12).

    python -m eye_gym.analysis.cost2d [--out docs/results/cost2d]

linear-qp plays the paper set and the oculomotor set (zero-initial) once with the default 3-D
zero-torsion accuracy and once with the preset ``"gaze-2d"`` (``torsion_weight = 0``: the goal
fixes the gaze direction only). Both are scored by :func:`eye_gym.analysis.tables.analyse_group`
(Listing's-plane fit, torsion STD and max per amplitude bin in Listing's coordinates and in the
lab frame), beside the paper's Table III (linear controller, zero-initial). Writes
``summary.json``, ``report.txt`` and ``listing_<set>.png``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

from eye_gym.agents.linear_qp import LinearQPPolicy
from eye_gym.analysis.figures import listing_planes
from eye_gym.analysis.tables import PAPER, analyse_group
from eye_gym.envs import BioEyeEnv
from eye_gym.evaluation import run_set
from eye_gym.saccade_sets import oculomotor_set, paper_set

COSTS = ("default", "gaze-2d")


def run(out: Path) -> dict:
    summary: dict = {"paper_table_III_zero": PAPER["table_III"]["zero"],
                     "paper_listing_rotation_z_deg": PAPER["listing_rotation_z_deg"], "runs": {}}
    for S in (paper_set(), oculomotor_set()):
        groups = []
        for cost in COSTS:
            recs = run_set(BioEyeEnv(cost=cost), LinearQPPolicy(), S, "zero", progress=False)
            g = analyse_group(recs)
            summary["runs"][f"{S.name}/{cost}"] = {
                "listing": g["listing"], "torsion_listing": g["torsion_listing"],
                "torsion_lab": g["torsion_lab"],
                "rel_error": g["summary"]["rel_error"], "n": g["n"]}
            groups.append((f"{cost}", recs, g["listing"]))
        listing_planes(groups, out / f"listing_{S.name}.png",
                       title=f"linear-qp, {S.name} set, zero-initial: 3-D vs 2-D accuracy")
    return summary


def report(summary: dict) -> str:
    lines = ["Torsion STD / max (deg) per amplitude bin, linear-qp, zero-initial"]
    paper = summary["paper_table_III_zero"]
    for key, r in summary["runs"].items():
        L = r["listing"]
        lines.append(f"\n{key}: Listing's plane rotation z {L['rotation_z_deg']:.2f} deg, "
                     f"y {L['rotation_y_deg']:.2f} deg (tilt {L['tilt_deg']:.2f}), "
                     f"rms {L['rms_deg']:.3f} deg; relative error {r['rel_error']['mean']:.3f}")
        for t_l, t_lab in zip(r["torsion_listing"], r["torsion_lab"], strict=True):
            if t_l["bin"] == "outside":
                continue
            p = paper.get(t_l["bin"], {}).get("linear", (float("nan"),) * 2)
            lines.append(f"  {t_l['bin']:>6} n={t_l['n_saccades']:2d}  Listing {t_l['std_deg']:.3f}"
                         f" / {t_l['max_deg']:.3f}   lab {t_lab['std_deg']:.3f} / "
                         f"{t_lab['max_deg']:.3f}   paper linear {p[0]} / {p[1]}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m eye_gym.analysis.cost2d",
                                 description="Listing's plane under the 2-D accuracy cost")
    ap.add_argument("--out", default="docs/results/cost2d", help="output folder")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary = run(out)
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    text = report(summary)
    (out / "report.txt").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
