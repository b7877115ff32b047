"""Robustness benchmark: every controller on a fixed, seeded set of perturbed plants (issue 22,
item 4).

    python -m eye_gym.experiments.robust                 # -> docs/results/robust/ (~10 min)
    python -m eye_gym.experiments.robust --quick -f /tmp/robust   # 1 plant a range x 2 saccades

(No ``evaluate.py robust``: the command line, :mod:`eye_gym.cli`, is a library module, and no
library module imports an experiment driver; ``tests/test_packaging.py`` holds that layering.)

The plants (:func:`plant_set`) are drawn once, from a generator seeded by ``--seed`` and the
range, from the plant part of :data:`eye_gym.randomization.PRESETS`: ``"orient"`` (meant to
cover a real build) and ``"stress"`` (about twice as wide), ``--plants`` of each; each is played
as a fixed plant (``BioEyeEnv(plant_params=...)``: no latency, no sensor noise, so the only
difference is the model error). The saccades are those of the shipped agents' regression score,
every 4th of the paper set (+/-5, +/-11.3, +/-22.6 deg horizontal), zero-initial.

On each plant, through the one episode runner (:func:`eye_gym.runner.run_group`, a fresh env and
policy per group), the controllers of :data:`CONTROLLERS`:

* ``oracle``: plant-sqp planned on that plant (``make_policy("plant-sqp", model=plant)``), the
  reference of every ratio;
* the open-loop planners on the nominal model (``model=PlantParams()``): ``plant-sqp``,
  ``linear-qp``, ``narx-sqp`` (the nominal plant's NARX weights), played open loop;
* ``plant-mpc`` on the nominal model (re-plans from the true state every 5 control steps);
* ``ppo``: the nominal agent, allowed explicitly (``allow_mismatch="plant"``);
* ``ppo-dr``: the agent trained under ``"orient"``; it accepts the ``"orient"`` plants (inside
  its training distribution), the ``"stress"`` ones only allowed explicitly.

Reported per controller and range (:func:`rows`, from :mod:`eye_gym.analysis`): J / oracle, the
ratio of mean J to the oracle's mean J over the same (plant, saccade) pairs, with its 95 %
paired BCa bootstrap interval (:func:`eye_gym.analysis.stats.bootstrap_ci`, resampling the pairs;
the plants' clustering is not modelled, so with few plants the interval is too narrow for a
population of builds), the worst plant's ratio, the gaze error at the saccade end (deg) and the
fraction of saccades ended within T_max (:func:`eye_gym.analysis.tables.record_metrics`). Then
the nominal plant: ppo and ppo-dr on the whole paper set, zero-initial, and the targets
(:func:`targets`). Outputs (``--out``): ``report.md``, ``summary.json``, ``table.csv``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path

import numpy as np

from eye_gym import ENV_ID
from eye_gym.analysis.stats import CONFIDENCE, bootstrap_ci, relative_gap
from eye_gym.analysis.tables import record_metrics
from eye_gym.experiments.wrapped import play
from eye_gym.files import atomic_write, to_jsonable, write_csv, write_json
from eye_gym.params import DEFAULT_PARAMS, PlantParams
from eye_gym.randomization import PRESETS
from eye_gym.runner import GroupTask
from eye_gym.saccade_sets import SaccadeSet, paper_set

REPO = Path(__file__).resolve().parents[2]
DEFAULT_OUT = REPO / "docs" / "results" / "robust"
RANGES: tuple[str, ...] = ("orient", "stress")
"""The ranges of :data:`eye_gym.randomization.PRESETS` the plants are drawn from."""
NOMINAL = "nominal"
ORACLE = "oracle"
OPEN_LOOP: tuple[str, ...] = ("plant-sqp", "linear-qp", "narx-sqp")
"""The open-loop planners, played on the nominal model."""
CONTROLLERS: tuple[str, ...] = (ORACLE, *OPEN_LOOP, "plant-mpc", "ppo", "ppo-dr")
DR_AGENT = "ppo-dr"
RATIO_TARGET = 1.10
"""ppo-dr's J / oracle on the preset's plants (issue 22)."""
NOMINAL_TARGET = 0.03
"""ppo-dr's J on the nominal plant against ppo's: within 3 %."""
QUICK_SEARCH = {"plant-sqp": {"warm_policies": (), "maxiter": 4, "polish": 1,
                              "raw_polish": False, "refine": 0},
                "narx-sqp": {"d": 2, "maxiter": 3},
                "linear-qp": {"n_durations": 4},
                "plant-mpc": {"warm_policies": (), "maxiter": 4, "polish": 1,
                              "raw_polish": False, "refine": 0, "every": 10,
                              "replan": {"maxiter": 4}}}
"""Cheap planner settings of ``--quick`` (a test of the driver, not a result)."""
_COST = {"plant-mpc": 20.0, "narx-sqp": 6.0, "plant-sqp": 3.0, ORACLE: 3.0}


# --- what runs ----------------------------------------------------------------------------------

def plant_set(spec: str, n: int, seed: int = 0) -> list[PlantParams]:
    """``n`` plants drawn from the plant part of preset ``spec`` around the nominal plant, from
    ``np.random.default_rng([seed, index of spec in RANGES])``: the same plants on every
    machine and whatever the other ranges' sizes (:meth:`PlantRandomization.draw`, whose draw
    count does not depend on the ranges)."""
    if spec not in RANGES:
        raise ValueError(f"spec must be one of {RANGES}, got {spec!r}")
    rng = np.random.default_rng([int(seed), RANGES.index(spec)])
    return [PRESETS[spec].draw(rng).params for _ in range(int(n))]


def saccades(n: int | None = None) -> SaccadeSet:
    """The benchmark's saccades: every 4th of the paper set (the regression goals), the first
    ``n`` of them when given."""
    s = paper_set()
    picked = s.saccades[::4][:n]
    return SaccadeSet(s.name, tuple(picked), s.sequences, s.description + " (every 4th)")


def policy_factory(controller: str, spec: str, plant: PlantParams,
                   quick: bool = False) -> Callable:
    """The picklable ``make_policy`` call of a controller on a plant of range ``spec``."""
    from eye_gym.agents import registry

    if controller == ORACLE:
        return partial(registry.make_policy, "plant-sqp", model=plant,
                       **(QUICK_SEARCH["plant-sqp"] if quick else {}))
    if controller in (*OPEN_LOOP, "plant-mpc"):
        return partial(registry.make_policy, controller, model=DEFAULT_PARAMS,
                       **(QUICK_SEARCH[controller] if quick else {}))
    if controller == "ppo":  # the nominal agent, on another plant on purpose
        allow = None if spec == NOMINAL else "plant"
        return partial(registry.make_policy, "ppo", rl={"allow_mismatch": allow})
    if controller == DR_AGENT:  # inside its training distribution it needs no override
        allow = ("plant", "plant_randomization") if spec == "stress" else None
        return partial(registry.make_policy, DR_AGENT, rl={"allow_mismatch": allow})
    raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")


def group_tasks(plants: dict[str, list[PlantParams]], controllers: Sequence[str],
                sacc: SaccadeSet, quick: bool = False) -> dict[tuple, GroupTask]:
    """``{(plant label, controller, set, "zero"): GroupTask}``; plant labels
    ``"<range>-<i>"``."""
    import gymnasium as gym

    out = {}
    for spec, ps in plants.items():
        for i, p in enumerate(ps):
            label = f"{spec}-{i}"
            make_env = partial(gym.make, ENV_ID, plant_params=p)
            for c in controllers:
                out[(label, c, sacc.name, "zero")] = GroupTask(
                    make_env, policy_factory(c, spec, p, quick), c, sacc, "zero", 0)
    return out


def nominal_tasks(agents: Sequence[str]) -> dict[tuple, GroupTask]:
    """The agents on the nominal plant, the whole paper set, zero-initial."""
    import gymnasium as gym

    s = paper_set()
    return {(NOMINAL, a, s.name, "zero"): GroupTask(partial(gym.make, ENV_ID),
                                                     policy_factory(a, NOMINAL, DEFAULT_PARAMS),
                                                     a, s, "zero", 0) for a in agents}


# --- analysis -----------------------------------------------------------------------------------

def _ratio(j, j_ref, axis: int = -1):
    return relative_gap(j, j_ref, axis=axis) + 1.0


def _pooled(results: dict[tuple, list], spec: str, controller: str) -> list[list]:
    """The records of a controller on each plant of a range: one list per plant (in plant
    order), each in set order."""
    keys = sorted((k for k in results if k[0].rsplit("-", 1)[0] == spec and k[1] == controller),
                  key=lambda k: int(k[0].rsplit("-", 1)[1]))
    return [sorted(results[k], key=lambda r: r.index) for k in keys]


def rows(results: dict[tuple, list], controllers: Sequence[str], seed: int = 0) -> list[dict]:
    """One row per (controller, range): J / oracle (ratio of means over the same (plant,
    saccade) pairs, 95 % paired bootstrap CI), the worst plant's ratio, mean J, gaze error
    (mean and max, deg) and the fraction of saccades ended."""
    out = []
    specs = [s for s in RANGES if any(k[0].startswith(s + "-") for k in results)]
    for spec in specs:
        j_ref = np.array([[r.J for r in rs] for rs in _pooled(results, spec, ORACLE)])
        for c in controllers:
            per_plant = _pooled(results, spec, c)
            if not per_plant:
                continue
            j = np.array([[r.J for r in rs] for rs in per_plant])  # (plants, saccades)
            m = [record_metrics(r) for rs in per_plant for r in rs]
            err = np.array([x["abs_error_deg"] for x in m])
            est, lo, hi = bootstrap_ci([j.ravel(), j_ref.ravel()], _ratio, paired=True,
                                       seed=seed)
            out.append({"controller": c, "range": spec, "n_plants": j.shape[0],
                        "n_saccades": j.size, "J_mean": float(j.mean()),
                        "J_over_oracle": est, "ci_low": lo, "ci_high": hi,
                        "confidence": CONFIDENCE,
                        "worst_plant_J_over_oracle": float(np.max(j.mean(1) / j_ref.mean(1))),
                        "gaze_error_deg_mean": float(err.mean()),
                        "gaze_error_deg_max": float(err.max()),
                        "ended_fraction": float(np.mean([x["ended"] for x in m]))})
    return out


def nominal_rows(results: dict[tuple, list], seed: int = 0) -> list[dict]:
    """ppo and ppo-dr on the nominal plant (the paper set, zero-initial): mean J, gaze error,
    ended fraction, and ppo-dr's J against ppo's (paired bootstrap CI of the relative gap)."""
    recs = {k[1]: sorted(v, key=lambda r: r.index) for k, v in results.items()
            if k[0] == NOMINAL}
    out = []
    for a, rs in recs.items():
        m = [record_metrics(r) for r in rs]
        row = {"agent": a, "n_saccades": len(rs), "J_mean": float(np.mean([r.J for r in rs])),
               "gaze_error_deg_mean": float(np.mean([x["abs_error_deg"] for x in m])),
               "ended_fraction": float(np.mean([x["ended"] for x in m]))}
        if a == DR_AGENT and "ppo" in recs:
            est, lo, hi = bootstrap_ci([np.array([r.J for r in rs]),
                                        np.array([r.J for r in recs["ppo"]])], relative_gap,
                                       paired=True, seed=seed)
            row.update(gap_to_ppo=est, gap_ci_low=lo, gap_ci_high=hi)
        out.append(row)
    return out


def targets(table: list[dict], nominal: list[dict]) -> list[dict]:
    """The issue's targets, each with its numbers and ``met`` (None where its rows are
    missing): ppo-dr <= 1.10 x the oracle on the ``"orient"`` plants; ppo-dr below every
    open-loop planner on the nominal model there; ppo-dr's nominal J within 3 % of ppo's."""
    by = {(r["controller"], r["range"]): r for r in table}
    dr = by.get((DR_AGENT, "orient"))
    out = [{"target": f"{DR_AGENT} J / oracle <= {RATIO_TARGET:.2f} on the orient plants",
            "value": None if dr is None else dr["J_over_oracle"],
            "ci": None if dr is None else [dr["ci_low"], dr["ci_high"]],
            "met": None if dr is None else bool(dr["J_over_oracle"] <= RATIO_TARGET)}]
    ol = [by[(c, "orient")] for c in OPEN_LOOP if (c, "orient") in by]
    out.append({"target": f"{DR_AGENT} below every open-loop planner on the nominal model "
                          "(orient plants)",
                "value": None if dr is None else dr["J_over_oracle"],
                "others": {r["controller"]: r["J_over_oracle"] for r in ol},
                "met": None if dr is None or not ol else
                bool(all(dr["J_over_oracle"] < r["J_over_oracle"] for r in ol))})
    nd = next((r for r in nominal if r["agent"] == DR_AGENT and "gap_to_ppo" in r), None)
    out.append({"target": f"{DR_AGENT} J on the nominal plant within "
                          f"{NOMINAL_TARGET:.0%} of ppo's (paper set, zero-initial)",
                "value": None if nd is None else nd["gap_to_ppo"],
                "ci": None if nd is None else [nd["gap_ci_low"], nd["gap_ci_high"]],
                "met": None if nd is None else bool(nd["gap_to_ppo"] <= NOMINAL_TARGET)})
    return out


# --- the report ---------------------------------------------------------------------------------

def _met(t: dict) -> str:
    return "not run" if t["met"] is None else ("met" if t["met"] else "not met")


def report(summary: dict) -> str:
    """``report.md`` of a :func:`run` summary."""
    L = ["# Robustness benchmark: controllers on perturbed plants", "",
         f"`{summary['command']}` ({summary['seconds']:.0f} s; issue 22, item 4; "
         "`eye_gym/experiments/robust.py`). Plants drawn from the plant part of the presets "
         f"(seed {summary['seed']}), played as fixed plants; {summary['n_saccades']} saccades "
         "of the paper set (every 4th), zero-initial. J / oracle = mean J / mean J of "
         "plant-sqp planned on the same plant over the same (plant, saccade) pairs, "
         f"{CONFIDENCE:.0%} paired bootstrap CI; open-loop planners and plant-mpc plan on the "
         "nominal model.", "",
         "| controller | range | plants x saccades | J / oracle [95% CI] | worst plant | "
         "gaze error mean / max (deg) | ended |", "|---|---|---|---|---|---|---|"]
    for r in summary["table"]:
        L.append(f"| {r['controller']} | {r['range']} | {r['n_plants']} x "
                 f"{r['n_saccades'] // max(r['n_plants'], 1)} | {r['J_over_oracle']:.3f} "
                 f"[{r['ci_low']:.3f}, {r['ci_high']:.3f}] | "
                 f"{r['worst_plant_J_over_oracle']:.3f} | {r['gaze_error_deg_mean']:.2f} / "
                 f"{r['gaze_error_deg_max']:.2f} | {r['ended_fraction']:.0%} |")
    if summary["nominal"]:
        L += ["", "## The nominal plant (paper set, zero-initial)", "",
              "| agent | saccades | mean J | gaze error (deg) | ended | J vs ppo [95% CI] |",
              "|---|---|---|---|---|---|"]
        for r in summary["nominal"]:
            gap = (f"{r['gap_to_ppo']:+.2%} [{r['gap_ci_low']:+.2%}, {r['gap_ci_high']:+.2%}]"
                   if "gap_to_ppo" in r else "-")
            L.append(f"| {r['agent']} | {r['n_saccades']} | {r['J_mean']:.4f} | "
                     f"{r['gaze_error_deg_mean']:.2f} | {r['ended_fraction']:.0%} | {gap} |")
    L += ["", "## Targets", ""]
    for t in summary["targets"]:
        val = "-" if t["value"] is None else f"{t['value']:.4g}"
        extra = ""
        if t.get("ci"):
            extra = f" [{t['ci'][0]:.4g}, {t['ci'][1]:.4g}]"
        if t.get("others"):
            extra += " vs " + ", ".join(f"{k} {v:.3f}" for k, v in t["others"].items())
        L.append(f"- {t['target']}: {val}{extra}: **{_met(t)}**")
    L += ["", "## Plants", "", "| plant | digest | inertia | damping | cable_k | "
          "spindle_radius | deadzone | points (max offset, mm) |",
          "|---|---|---|---|---|---|---|---|"]
    for p in summary["plants"]:
        L.append(f"| {p['label']} | {p['digest']} | {p['inertia']} | {p['damping']} | "
                 f"{p['cable_k']:.3f} | {p['spindle_radius']:.3f} | {p['deadzone']} | "
                 f"{p['points_mm']:.2f} |")
    return "\n".join(L) + "\n"


def plant_rows(plants: dict[str, list[PlantParams]]) -> list[dict]:
    """Each plant's factors against the nominal one (what the report's plant table shows)."""
    n = DEFAULT_PARAMS
    out = []
    for spec, ps in plants.items():
        for i, p in enumerate(ps):
            pts = max(np.abs(p.eye_points - n.eye_points).max(),
                      np.abs(p.head_points - n.head_points).max())
            out.append({"label": f"{spec}-{i}", "digest": p.digest(),
                        "inertia": np.round(p.inertia / n.inertia, 3).tolist(),
                        "damping": np.round(p.damping / n.damping, 3).tolist(),
                        "cable_k": p.cable_k / n.cable_k,
                        "spindle_radius": p.spindle_radius / n.spindle_radius,
                        "deadzone": [round(p.deadzone_omega / n.deadzone_omega, 3),
                                     round(p.deadzone_torque / n.deadzone_torque, 3)],
                        "points_mm": float(1e3 * pts)})
    return out


# --- the run ------------------------------------------------------------------------------------

def run(out: Path | None = DEFAULT_OUT, *, n_plants: int = 6, n_saccades: int | None = None,
        controllers: Sequence[str] = CONTROLLERS, ranges: Sequence[str] = RANGES,
        nominal: bool = True, quick: bool = False, jobs: int = 1, seed: int = 0,
        command: str = "", say: Callable[[str], None] = print) -> dict:
    """Play every group, analyse, and write the report (``out`` None: nothing written).

    Args:
        n_plants: plants per range; n_saccades: the first so many of :func:`saccades`
            (None: all 6); quick: :data:`QUICK_SEARCH` planner settings (a test of the driver).
        nominal: also play ppo and ppo-dr (those in ``controllers``) on the nominal plant.

    Returns:
        The summary (``results``: the records by (plant, controller, set, sequence);
        ``table``; ``nominal``; ``targets``; ``plants``).
    """
    t0 = time.perf_counter()
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown or ORACLE not in controllers:
        raise ValueError(f"controllers must be of {CONTROLLERS} and include {ORACLE!r}, got "
                         f"{tuple(controllers)}")
    plants = {spec: plant_set(spec, n_plants, seed) for spec in ranges}
    sacc = saccades(n_saccades)
    tasks = group_tasks(plants, controllers, sacc, quick)
    agents = [a for a in ("ppo", DR_AGENT) if a in controllers]
    if nominal and agents:
        tasks.update(nominal_tasks(agents))
    say(f"robustness benchmark: {len(tasks)} groups, {n_plants} plants of each of "
        f"{', '.join(ranges)} x {len(sacc)} saccades; {jobs} job(s)")
    costs = {k: _COST.get(k[1], 0.5) for k in tasks}
    results = play(dict(sorted(tasks.items(), key=lambda kv: -costs[kv[0]])), jobs, None,
                   False, say)
    table = rows({k: v for k, v in results.items() if k[0] != NOMINAL}, controllers, seed)
    nom = nominal_rows(results, seed)
    summary = {"command": command or "eye_gym.experiments.robust.run()", "seed": seed,
               "n_saccades": len(sacc), "results": results, "table": table, "nominal": nom,
               "targets": targets(table, nom), "plants": plant_rows(plants),
               "quick": quick}
    summary["seconds"] = time.perf_counter() - t0
    if out is not None:
        write(out, summary)
    return summary


def write(out: Path, summary: dict) -> None:
    """``report.md``, ``summary.json`` and ``table.csv`` of a :func:`run` summary in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "report.md", report(summary))
    keep = {k: v for k, v in summary.items() if k != "results"}
    write_json(out / "summary.json", to_jsonable(keep, max_size=10**6))
    write_csv(out / "table.csv", summary["table"])


def main(argv: Sequence[str] | None = None, prog: str = "python -m eye_gym.experiments.robust"
         ) -> int:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n")[0])
    ap.add_argument("-f", "--out", type=Path, default=DEFAULT_OUT, help="report folder")
    ap.add_argument("--plants", type=int, default=6, help="plants per range (default 6)")
    ap.add_argument("--saccades", type=int, default=None,
                    help="the first N of the 6 benchmark saccades (default all)")
    ap.add_argument("--controllers", nargs="+", default=list(CONTROLLERS),
                    choices=CONTROLLERS, help="controllers (oracle always)")
    ap.add_argument("--quick", action="store_true",
                    help="1 plant a range x 2 saccades, cheap planner settings (a test)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes")
    ap.add_argument("--seed", type=int, default=0, help="seed of the plant draws")
    args = ap.parse_args(argv)
    if args.jobs < 1:
        ap.error(f"argument --jobs: must be >= 1, got {args.jobs}")
    if args.plants < 1:
        ap.error(f"argument --plants: must be >= 1, got {args.plants}")
    if args.saccades is not None and not 1 <= args.saccades <= 6:
        ap.error(f"argument --saccades: must be in 1..6, got {args.saccades}")
    if ORACLE not in args.controllers:
        ap.error(f"argument --controllers: must include {ORACLE!r} (the reference)")
    import os

    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")  # one thread per worker process, as evaluate.py
    cmd = f"{prog} " + " ".join(sys.argv[1:] if argv is None else list(argv))
    n_plants, n_sacc = (1, 2) if args.quick else (args.plants, args.saccades)
    s = run(args.out, n_plants=n_plants, n_saccades=n_sacc, controllers=args.controllers,
            quick=args.quick, jobs=args.jobs, seed=args.seed, command=cmd.strip())
    print(report(s))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
