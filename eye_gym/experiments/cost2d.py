"""Does Listing's law emerge from a 2-D accuracy cost (and a fixation cost)? The experiment
driver of docs/listing.md (issue 23; issue 12 before it).

    python -m eye_gym.experiments.cost2d [--out docs/results/cost2d]
    python -m eye_gym.experiments.cost2d --runs linear-qp@gaze-2d plant-sqp@gaze-2d-fixation ... \\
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
force (its primary position) are reported beside the runs. The tables and figures are
:mod:`eye_gym.analysis.cost2d`'s. Writes ``summary.json``, ``report.md`` (Markdown tables),
``listing_<set>_<sequence>.png`` and ``fixation_torsion_<set>_<sequence>.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from eye_gym.agents.registry import make_policy
from eye_gym.analysis.cost2d import report, run_summary, static_summary, torsion_figure
from eye_gym.analysis.figures import listing_planes
from eye_gym.analysis.fixation import hold_comparison, primary_position
from eye_gym.analysis.listing import POPULATIONS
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


def parse_run(spec: str) -> tuple[str, str, CostParams]:
    """``POLICY@COST`` -> (policy name, cost spec, cost)."""
    policy, at, cost = spec.partition("@")
    if not at or not policy:
        raise ValueError(f"bad run {spec!r}: use POLICY@COST, e.g. linear-qp@gaze-2d")
    return policy, cost, parse_cost_spec(cost)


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
        summary["fixation"]["static"][set_name] = {f"{f0:g}": static_summary(plant, goals, f0)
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
                summary["runs"][key] = run_summary(recs, g, hold, dt)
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


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m eye_gym.experiments.cost2d",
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
    summary["command"] = "python -m eye_gym.experiments.cost2d " + " ".join(
        sys.argv[1:] if argv is None else argv)
    summary["seconds"] = time.perf_counter() - t0
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    text = report(summary)
    (out / "report.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
