"""Evaluate controllers of the biomimetic eye on fixed saccade sets, score them with the analysis
suite and print the paper's tables beside the paper's own numbers.

Usage (flags in the style of rl-baselines3-zoo's ``enjoy.py``)::

    python evaluate.py                                  # paper set, both sequences, every
                                                        # available policy
    python evaluate.py --policies linear-qp zero --sets paper oculomotor
    python evaluate.py --algo ppo --exp-id 0 --load-best    # latest logs/ppo/BioEye-v0_N run
    python evaluate.py --quick --no-figures -f /tmp/out

Note: unlike ``enjoy.py``, ``-f`` is the *output* folder (default ``results/``); the folder of
training runs is ``--log-folder`` (default ``logs/``).

Writes into the output folder: ``report.txt`` (what is printed), ``saccades.csv`` /
``saccades.json`` (one row per saccade and policy), ``tables/*.csv`` and ``analysis.json``
(every table, the paper's numbers beside), ``records/*.json`` (full trajectories, commands,
tensions, rewards, plan info), ``figures/*.png`` and ``run.json`` (command, timing, versions).
"""

from __future__ import annotations

import argparse
import ast
import csv
import json
import re
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
if str(ROOT) not in sys.path:  # run from a checkout without installation
    sys.path.insert(0, str(ROOT))

import gymnasium as gym  # noqa: E402

import eye_gym  # noqa: E402, F401  (registers BioEye-v0)
from agents import registry  # noqa: E402
from eye_gym.analysis import figures as F  # noqa: E402
from eye_gym.analysis.pairing import pulling_directions  # noqa: E402
from eye_gym.analysis.tables import (  # noqa: E402
    PAPER,
    analyse_records,
    flat_tables,
    format_overview,
    format_policy_report,
)
from eye_gym.evaluation import SaccadeRecord, run_saccade, run_set, to_jsonable  # noqa: E402
from eye_gym.saccade_sets import SETS, SaccadeSet, get_set  # noqa: E402

QUICK_LABELS = ("R5", "U11.3", "RU11.3", "R22.6", "U22.6", "RU22.6")
"""The paper-set saccades of ``--quick`` (other sets: their first 6)."""

FIG14_LABELS = ("R22.6", "U22.6", "RU22.6")
"""Figs. 14-15: 22.6 deg rightward, upward and the [22.6, 22.6] deg oblique saccade."""

FIG7_GOAL = (22.6, 0.0)


def parse_kwargs(items: list[str] | None) -> dict:
    """``key:value`` pairs (the zoo's StoreDict); values are Python literals when they parse,
    strings otherwise."""
    out: dict = {}
    for item in items or []:
        if ":" not in item:
            raise argparse.ArgumentTypeError(f"--env-kwargs expects key:value, got {item!r}")
        k, v = item.split(":", 1)
        try:
            out[k] = ast.literal_eval(v)
        except (ValueError, SyntaxError):
            out[k] = v
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--policies", nargs="+", default=None,
                   help=f"policies to run (default: every available one of "
                        f"{', '.join(registry.DEFAULT_POLICIES)})")
    p.add_argument("--sets", nargs="+", default=["paper"], choices=sorted(SETS),
                   help="saccade sets")
    p.add_argument("--sequences", nargs="+", default=["zero", "continuous"],
                   choices=["zero", "continuous"],
                   help="sequences for the paper and held-out sets (the oculomotor grid always "
                        "runs from its own starts)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the env, the random policy and the oculomotor grid")
    p.add_argument("-f", "--output-folder", type=Path, default=Path("results"),
                   help="output folder")
    p.add_argument("--env-kwargs", nargs="+", default=None, metavar="KEY:VALUE",
                   help="BioEye-v0 keyword arguments, e.g. cost:'paper-linear' lambda_energy:0.2")
    p.add_argument("--algo", choices=["ppo", "sac"], default=None,
                   help="RL agent the loading flags apply to (added to --policies)")
    p.add_argument("--log-folder", type=Path, default=Path("logs"),
                   help="folder of train.py runs (<log-folder>/<algo>/BioEye-v0_<N>)")
    p.add_argument("--exp-id", type=int, default=None,
                   help="run N of --log-folder (0: the latest); default: the shipped agent")
    p.add_argument("--load-best", action="store_true", help="load best_model.zip of the run")
    p.add_argument("--load-checkpoint", type=int, default=None, metavar="N",
                   help="load the checkpoint at N steps of the run")
    det = p.add_mutually_exclusive_group()
    det.add_argument("--deterministic", dest="deterministic", action="store_true", default=True,
                     help="RL agents act with their mean action")
    det.add_argument("--stochastic", dest="deterministic", action="store_false",
                     help="RL agents sample their actions")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--quick", action="store_true",
                   help=f"6 saccades per set ({', '.join(QUICK_LABELS)} of the paper set)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--reuse", type=Path, default=None, metavar="DIR",
                   help="load the records of every policy found in DIR/records (an earlier run "
                        "with the same sets, e.g. the slow plant-sqp) instead of re-running it")
    return p


def load_group(folder: Path | None, name: str, s: SaccadeSet, seq: str) -> list | None:
    """Records of ``name`` on set ``s`` / sequence ``seq`` saved by an earlier run in
    ``folder`` (None if absent or of another length)."""
    if folder is None:
        return None
    path = folder / "records" / f"{name}_{s.name}_{seq}.json"
    if not path.is_file():
        return None
    rows = json.loads(path.read_text())
    if len(rows) != len(s):
        return None
    return [SaccadeRecord.from_dict(r) for r in rows]


# --- RL loading flags -------------------------------------------------------------------------

def run_folder(log_folder: Path, algo: str, exp_id: int) -> Path:
    """``<log_folder>/<algo>/BioEye-v0_<exp_id>``; exp_id 0 is the highest N present."""
    base = log_folder / algo
    if exp_id == 0:
        ids = [int(m.group(1)) for d in base.glob("BioEye-v0_*")
               if (m := re.fullmatch(r"BioEye-v0_(\d+)", d.name)) and d.is_dir()]
        if not ids:
            raise registry.PolicyUnavailable(f"no {algo} runs in {base}")
        exp_id = max(ids)
    d = base / f"BioEye-v0_{exp_id}"
    if not d.is_dir():
        raise registry.PolicyUnavailable(f"no run folder {d}")
    return d


def rl_kwargs(args, algo: str) -> dict:
    kw: dict = {"deterministic": args.deterministic}
    if args.algo not in (None, algo) or args.exp_id is None:
        return kw  # the shipped agent
    d = run_folder(args.log_folder, algo, args.exp_id)
    if args.load_checkpoint is not None:
        kw["path"] = d / f"rl_model_{args.load_checkpoint}_steps.zip"
    else:
        kw["path"] = d
        kw["which"] = "best" if args.load_best else "final"
    return kw


# --- running ----------------------------------------------------------------------------------

def quick_subset(s: SaccadeSet) -> SaccadeSet:
    if s.name == "paper":
        items = tuple(x for x in s.saccades if x.label in QUICK_LABELS)
    else:
        items = s.saccades[:6]
    return SaccadeSet(s.name, items, s.sequences, s.description + " (quick subset)")


def sets_to_run(args) -> list[SaccadeSet]:
    out = []
    for name in args.sets:
        s = get_set(name, seed=args.seed if name == "oculomotor" else None)
        out.append(quick_subset(s) if args.quick else s)
    return out


def sequences_for(s: SaccadeSet, requested: list[str]) -> list[str]:
    if s.sequences == ("given",):
        return ["given"]
    return [q for q in requested if q in s.sequences]


def resolve_policies(args) -> list[tuple[str, object]]:
    """(name, policy) pairs; unavailable defaults are skipped with a note, an unavailable
    explicitly requested policy is an error."""
    names = list(args.policies) if args.policies is not None else list(registry.DEFAULT_POLICIES)
    if args.algo and args.algo not in names:
        names.append(args.algo)
    requested = set(args.policies or []) | ({args.algo} if args.algo else set())
    if args.policies is None:
        slow = [n for n in registry.POLICIES if not registry.POLICIES[n].default
                and registry.module_available(n)]
        if slow:
            print(f"note: not run by default (slow): {', '.join(slow)}; add them with "
                  f"--policies {' '.join(names + slow)}")
    out = []
    for name in names:
        try:
            spec = registry.POLICIES.get(name)
            rl = rl_kwargs(args, name) if spec is not None and spec.kind == "rl" else None
            out.append((name, registry.make_policy(name, seed=args.seed, rl=rl)))
        except registry.PolicyUnavailable as e:
            if name in requested:
                raise SystemExit(f"error: {e}") from e
            print(f"note: skipping {name}: {e}")
        except ValueError as e:  # unknown name
            raise SystemExit(f"error: {e}") from e
    if not out:
        raise SystemExit("error: no policy could be built")
    return out


def make_env(env_kwargs: dict):
    return gym.make("BioEye-v0", **env_kwargs)


# --- writing ----------------------------------------------------------------------------------

def write_csv(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in keys})


def write_json(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(to_jsonable(obj, max_size=10**9), indent=1, allow_nan=True))


def strip_group(g: dict) -> dict:
    return {k: v for k, v in g.items() if k not in ("metrics", "pulses")}


def policy_figures(out: Path, name: str, records: list, analysis: dict) -> list[Path]:
    paths = []
    fdir = out / "figures" / name
    set_names = list(dict.fromkeys(r.set_name for r in records))
    for s in set_names:
        groups = [(g["sequence"], [r for r in records if r.set_name == s
                                   and r.sequence == g["sequence"]], g["listing"])
                  for g in analysis["groups"].values() if g["set"] == s]
        paths.append(F.listing_planes(groups, fdir / f"fig10_listing_{s}.png",
                                      f"{name}: Listing's plane, {s} set"))
        metrics = [m for g in analysis["groups"].values() if g["set"] == s for m in g["metrics"]]
        paths.append(F.error_figure(metrics, fdir / f"fig11_errors_{s}.png",
                                    f"{name}: gaze error, {s} set"))
        seqs = [g for g, _, _ in groups]
        seq = "zero" if "zero" in seqs else seqs[0]
        recs = [r for r in records if r.set_name == s and r.sequence == seq]
        paths.append(F.velocity_profiles(recs, fdir / f"fig12_velocity_{s}_{seq}.png",
                                         f"{name}: velocity profiles, {s} / {seq}"))
        paths.append(F.main_sequence_figure(metrics, analysis["pooled"][s]["main_sequence"],
                                            fdir / f"fig13_main_sequence_{s}.png",
                                            f"{name}: main sequence, {s} set"))
        sel = [r for r in recs if r.label in FIG14_LABELS]
        sel.sort(key=lambda r: FIG14_LABELS.index(r.label))
        if sel:
            paths.append(F.motor_commands(sel, fdir / f"fig14_15_commands_{s}_{seq}.png",
                                          f"{name}: motor commands minus pretension"))
    return paths


def fig7(out: Path, env_kwargs: dict, records: list) -> Path | None:
    """Fig. 7 bottom from linear-qp: replan the 22.6 deg rightward saccade with every horizon
    also played on the true plant (falls back on the recorded plan_info)."""
    per_T = None
    chosen = None
    try:
        pol = registry.make_policy("linear-qp", evaluate_on_plant=True)
        rec = run_saccade(make_env(env_kwargs), pol, FIG7_GOAL, "zero", policy_name="linear-qp",
                          label="R22.6")
        per_T = rec.plan_info.get("per_T") or rec.plan_info.get("cost_vs_T")
        chosen = rec.plan_info.get("T_ms")
    except (TypeError, registry.PolicyUnavailable):
        for r in records:
            if r.label == "R22.6" and r.sequence == "zero":
                per_T = r.plan_info.get("per_T") or r.plan_info.get("cost_vs_T")
                chosen = r.plan_info.get("T_ms")
    if not per_T:
        return None
    return F.cost_vs_T(per_T, out / "figures" / "fig7_cost_vs_T.png",
                       "linear-qp: 22.6 deg rightward saccade from primary", chosen,
                       PAPER["fig7"]["optimal_T_ms"])


def table_one(plant, say) -> list[dict]:
    """The paper's Table I (validity of the linearisation) on our plant, beside the paper's."""
    from eye_gym.models.linear import table1

    t0 = time.perf_counter()
    t1 = table1(plant)
    say("")
    say("== Table I: largest perturbation with linear-model error < 5% "
        "(definition: docs/calibration.md) ==")
    say(f"  {'perturbation':14s} {'site':14s} {'ours (worst dir.)':>18s} {'median':>8s} "
        f"{'paper':>8s}")
    rows = []
    paper = PAPER["table_I"]
    for site, label in (("primary", "origin"), ("ecc30", "ecc30")):
        r = t1[site]
        ours_v = r["velocity_worst_dps"]
        for kind, ours, med, pap in (
                ("delta R (deg)", r["orientation_worst_deg"], r["orientation_median_deg"],
                 paper["orientation_deg"][label]),
                ("delta w (deg/s)", ours_v, float("nan"), paper["velocity"][label])):
            ours_s = "no max" if not np.isfinite(ours) else f"{ours:.2f}"
            say(f"  {kind:14s} {label:14s} {ours_s:>18s} {med:8.2f} {pap!s:>8s}")
            rows.append({"perturbation": kind, "site": label, "ours_worst": ours_s,
                         "ours_median": med, "paper": pap})
    say(f"  ({time.perf_counter() - t0:.1f} s)")
    return rows


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    t_start = time.perf_counter()
    env_kwargs = parse_kwargs(args.env_kwargs)
    out: Path = args.output_folder
    out.mkdir(parents=True, exist_ok=True)
    sets = sets_to_run(args)
    policies = resolve_policies(args)
    report: list[str] = []

    def say(text: str) -> None:
        print(text, flush=True)
        report.append(text)

    say(f"eye_gym evaluate: policies {', '.join(n for n, _ in policies)}; sets "
        f"{', '.join(f'{s.name} ({len(s)})' for s in sets)}; env kwargs {env_kwargs or '{}'}")
    all_records: dict[str, list] = {}
    analyses: dict[str, dict] = {}
    timings: dict[str, float] = {}
    requested = set(args.policies or []) | ({args.algo} if args.algo else set())
    for name, policy in policies:
        env = make_env(env_kwargs)
        t0 = time.perf_counter()
        recs = []
        n_reused = 0
        try:
            for s in sets:
                for seq in sequences_for(s, args.sequences):
                    group = load_group(args.reuse, name, s, seq)
                    if group is not None:
                        n_reused += len(group)
                    else:
                        group = run_set(env, policy, s, seq, progress=not args.no_progress,
                                        policy_name=name, seed=args.seed)
                    # written at once, so that a later failure loses nothing (see --reuse)
                    write_json(out / "records" / f"{name}_{s.name}_{seq}.json",
                               [r.to_dict() for r in group])
                    recs += group
        except (ValueError, OSError, registry.PolicyUnavailable) as e:
            # a default policy whose artefacts (e.g. trained weights) are missing is skipped;
            # one asked for by name is an error
            if name in requested:
                raise
            say(f"note: skipping {name}: {type(e).__name__}: {e}")
            continue
        finally:
            env.close()
        timings[name] = time.perf_counter() - t0
        all_records[name] = recs
        analyses[name] = analyse_records(recs)
        say("")
        say(format_policy_report(analyses[name], name))
        say(f"  ({len(recs)} saccades in {timings[name]:.1f} s"
            + (f"; {n_reused} reused from {args.reuse})" if n_reused else ")"))
    table1_rows: list[dict] = []
    if "linear-qp" in analyses and not args.quick:
        table1_rows = table_one(make_env(env_kwargs).unwrapped.plant, say)
    say("")
    say(format_overview(analyses))
    if "plant-sqp" not in analyses:
        say("(optimality gap: plant-sqp was not run; it is slow, ask for it with --policies "
            "... plant-sqp)")

    # -- files --
    saccade_rows = [m for an in analyses.values() for g in an["groups"].values()
                    for m in g["metrics"]]
    write_csv(out / "saccades.csv", saccade_rows)
    write_json(out / "saccades.json", saccade_rows)
    tables = flat_tables(analyses)
    if table1_rows:
        tables["table1"] = table1_rows
    for tname, rows in tables.items():
        if rows:
            write_csv(out / "tables" / f"{tname}.csv", rows)
    write_json(out / "analysis.json", {
        "paper": PAPER, "tables": tables,
        "policies": {n: {"groups": {k: strip_group(g) for k, g in an["groups"].items()},
                         "pooled": an["pooled"]} for n, an in analyses.items()}})

    fig_paths: list[Path] = []
    if not args.no_figures:
        t0 = time.perf_counter()
        for name, recs in all_records.items():
            fig_paths += policy_figures(out, name, recs, analyses[name])
        if "linear-qp" in all_records:
            p = fig7(out, env_kwargs, all_records["linear-qp"])
            if p is not None:
                fig_paths.append(p)
        plant = make_env(env_kwargs).unwrapped.plant
        pd = pulling_directions(plant)
        write_json(out / "tables" / "pulling_directions.json", pd)
        fig_paths.append(F.pulling_directions_figure(pd, out / "figures" /
                                                     "fig16_pulling_directions.png"))
        timings["figures"] = time.perf_counter() - t0
    elapsed = time.perf_counter() - t_start
    say("")
    say(f"wrote {out}/: saccades.csv/json, tables/*.csv, analysis.json, records/*.json, "
        f"{len(fig_paths)} figures; total {elapsed:.1f} s")
    (out / "report.txt").write_text("\n".join(report) + "\n")
    write_json(out / "run.json", {
        "argv": sys.argv if argv is None else ["evaluate.py", *argv],
        "elapsed_s": elapsed, "timings_s": timings, "env_kwargs": env_kwargs,
        "policies": list(analyses), "sets": [s.name for s in sets],
        "versions": {"eye_gym": eye_gym.__version__, "numpy": np.__version__,
                     "gymnasium": gym.__version__, "python": sys.version.split()[0]},
        "figures": [str(p.relative_to(out)) for p in fig_paths]})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
