"""``evaluate.py seeds``: several training runs (seeds) of RL agents scored on the same saccades.

Every run x saccade is played through :func:`eye_gym.runner.run_set` and pooled per agent with
:func:`eye_gym.analysis.stats.stratified_ci`: IQM and mean J with stratified bootstrap 95 %
intervals over seeds x saccades, the ratio to a reference policy's J (from an earlier
``evaluate.py`` run's ``saccades.csv``), the weighted cost terms, the gaze error and the
fraction of saccades ended by the 10 % rule. Each run is loaded as the algorithm and env its
``metadata.json`` records (never guessed from the agent's name)::

    python evaluate.py seeds --runs ppo=logs/ppo/BioEye-v0_1,logs/ppo/BioEye-v0_2 \
        --reference docs/results/saccades.csv -f docs/results/rl_seeds

It writes ``seeds_table.csv``, ``seeds_saccades.csv`` and ``report.txt`` into ``-f`` (created,
symlinks followed) only at the end, and checks that it can before the runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from eye_gym import ENV_ID, PLAN_ENV_ID
from eye_gym.cli.stop import Stopped, StopSignals, signals_deferred
from eye_gym.files import atomic_write, writable_folder, write_csv

PROG = "evaluate.py seeds"

SEED_TERMS = ("J", "cost_duration", "cost_accuracy", "cost_energy")
"""Per-saccade columns pooled by ``evaluate.py seeds`` (weighted terms, as in saccades.csv)."""


def seeds_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Score several training runs (seeds) of RL agents on the same saccades: "
                    "IQM and mean J with stratified bootstrap 95%% intervals over seeds x "
                    "saccades, the ratio to a reference policy's J, the weighted cost terms, "
                    "gaze error and the fraction ended by the 10%% rule.")
    p.add_argument("--runs", nargs="+", required=True, metavar="NAME=DIR[,DIR...]",
                   help="an agent name and its train.py run folders, one per seed")
    p.add_argument("--which", choices=["best", "final"], default="best",
                   help="model of each run folder")
    p.add_argument("--sets", nargs="+", default=["paper", "heldout"],
                   choices=["paper", "heldout"], help="saccade sets")
    p.add_argument("--sequences", nargs="+", default=["zero", "continuous"],
                   choices=["zero", "continuous"])
    p.add_argument("--reference", type=Path, default=None, metavar="CSV",
                   help="saccades.csv of an earlier evaluate.py run holding the reference "
                        "policy's per-saccade J (e.g. docs/results/saccades.csv)")
    p.add_argument("--reference-policy", default="plant-sqp")
    p.add_argument("-f", "--output-folder", type=Path, default=Path("results_seeds"),
                   help="folder of seeds_table.csv, seeds_saccades.csv and report.txt (created; "
                        "a symlink is followed), written at the end")
    p.add_argument("--no-progress", action="store_true")
    return p


def _parse_runs(p: argparse.ArgumentParser, items: list[str]) -> dict[str, list[Path]]:
    runs: dict[str, list[Path]] = {}
    for item in items:
        name, sep, dirs = item.partition("=")
        paths = [Path(d) for d in dirs.split(",") if d]
        if not sep or not name or not paths:
            p.error(f"argument --runs: expected NAME=DIR[,DIR...], got {item!r}")
        for d in paths:
            if not d.is_dir():
                p.error(f"argument --runs: no run folder {d}")
        runs[name] = paths
    return runs


def _reference_J(p: argparse.ArgumentParser, csv: Path, policy: str) -> dict:
    """(set, sequence, index) -> J of ``policy`` in an evaluate.py saccades.csv."""
    import csv as csv_mod

    if not csv.is_file():
        p.error(f"argument --reference: no such file {csv}")
    with open(csv, newline="") as fh:
        rows = [r for r in csv_mod.DictReader(fh) if r.get("policy") == policy]
    if not rows:
        p.error(f"argument --reference: {csv} has no rows of policy {policy!r}")
    return {(r["set"], r["sequence"], int(r["index"])): float(r["J"]) for r in rows}


def run_algo(run_dir: Path) -> tuple[str, str]:
    """(algorithm, env id) of a training run, from its ``metadata.json`` (``algo``, ``env``).

    Raises:
        ValueError: no ``metadata.json``, a corrupt one, or one without ``algo``.
    """
    from eye_gym.agents.rl import ALGO_NAMES, METADATA_FILE

    path = Path(run_dir) / METADATA_FILE
    if not path.is_file():
        raise ValueError(f"{run_dir} has no {METADATA_FILE} (a train.py run folder always has "
                         "one: it records the run's algorithm, action map and conditions)")
    try:
        meta = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"corrupt metadata {path}: {e}") from e
    algo = meta.get("algo") if isinstance(meta, dict) else None
    if algo not in ALGO_NAMES:
        raise ValueError(f"{path} records algo {algo!r}; expected one of {ALGO_NAMES}")
    return algo, str(meta.get("env") or ENV_ID)


def load_run(run_dir: Path, which: str = "best"):
    """The policy of a training run as its ``metadata.json`` says: an ``SB3Policy`` of its
    algorithm on BioEye-v0, or a ``PlanPolicy`` for a BioEyePlan-v0 run.

    Raises:
        ValueError: as :func:`run_algo` and the loaders.
    """
    algo, env_id = run_algo(run_dir)
    if env_id == PLAN_ENV_ID:
        from eye_gym.agents.rl.plan import load_plan_policy

        return load_plan_policy(algo, path=run_dir, which=which)
    if env_id != ENV_ID:
        raise ValueError(f"{run_dir} is a run of {env_id}; the agents play {ENV_ID} "
                         f"({ENV_ID} or {PLAN_ENV_ID} runs)")
    from eye_gym.agents.rl import load_policy

    return load_policy(algo, path=run_dir, which=which)


def main(argv: list[str] | None = None) -> int:
    """``python -m eye_gym.cli.seeds``: :func:`run` with the stop signals of the command lines
    (one line, exit 128 + the signal number; nothing is written)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    with StopSignals():
        try:
            return run(argv)
        except Stopped as e:
            try:
                print(f"{PROG}: stopped by {e.signame}; nothing was written", file=sys.stderr,
                      flush=True)
            except OSError:  # SIGHUP: the terminal may be gone
                pass
            return e.exit_status


def run(argv: list[str]) -> int:
    """The program (module docstring); ``evaluate.py seeds ...`` runs it inside
    :func:`eye_gym.cli.evaluate.main`'s stop-signal handling. A bad command line is one
    ``evaluate.py seeds: error: ...`` line and exit 2."""
    import gymnasium as gym

    from eye_gym.analysis.stats import stratified_ci
    from eye_gym.analysis.tables import record_metrics
    from eye_gym.runner import run_set
    from eye_gym.saccade_sets import get_set

    p = seeds_parser()
    a = p.parse_args(argv)
    runs = _parse_runs(p, a.runs)
    ref = _reference_J(p, a.reference, a.reference_policy) if a.reference else None
    out = a.output_folder
    try:  # before the runs: it is written only at the end
        writable_folder(out, "argument -f/--output-folder")
    except ValueError as e:
        p.error(str(e))
    env = gym.make(ENV_ID)
    rows, table, lines = [], [], []
    for name, dirs in runs.items():
        try:
            policies = [load_run(d, a.which) for d in dirs]
            for pol in policies:
                # here, not at the first saccade: one line, not a traceback
                getattr(pol, "net", pol).check_env(env)
        except (ValueError, FileNotFoundError) as e:
            p.error(f"argument --runs: {name}: {e}")
        for set_name in a.sets:
            saccades = get_set(set_name)
            for seq in a.sequences:
                per_run = []
                for k, (d, pol) in enumerate(zip(dirs, policies, strict=True)):
                    recs = run_set(env, pol, saccades, seq, progress=not a.no_progress,
                                   policy_name=name, set_name=set_name)
                    ms = [record_metrics(r) for r in recs]
                    per_run.append(ms)
                    for i, m in enumerate(ms):
                        rows.append({"agent": name, "run": str(d), "seed_index": k,
                                     "set": set_name, "sequence": seq, "index": i,
                                     **{t: m[t] for t in SEED_TERMS},
                                     "abs_error_deg": m["abs_error_deg"], "ended": m["ended"],
                                     "duration_ms": m["duration_ms"]})
                J = np.array([[m["J"] for m in ms] for ms in per_run])
                row = {"agent": name, "set": set_name, "sequence": seq, "seeds": len(dirs),
                       "saccades": J.shape[1]}
                for stat in ("iqm", "mean"):
                    e, lo, hi = stratified_ci(J, statistic=stat)
                    row.update({f"J_{stat}": e, f"J_{stat}_low": lo, f"J_{stat}_high": hi})
                if ref is not None:
                    try:
                        jr = np.array([ref[(set_name, seq, i)] for i in range(J.shape[1])])
                    except KeyError as e:
                        p.error(f"argument --reference: no {a.reference_policy} row {e}")
                    e, lo, hi = stratified_ci(J, jr, "ratio")
                    row.update({"ratio": e, "ratio_low": lo, "ratio_high": hi,
                                "reference_J_mean": float(jr.mean())})
                pooled = [m for ms in per_run for m in ms]
                for t in (*SEED_TERMS[1:], "abs_error_deg", "duration_ms"):
                    row[f"{t}_mean"] = float(np.mean([m[t] for m in pooled]))
                row["per_seed_J_mean"] = ";".join(f"{x:.4f}" for x in J.mean(1))
                row["ended_fraction"] = float(np.mean([m["ended"] for m in pooled]))
                table.append(row)
                line = (f"{name:8s} {set_name:8s} {seq:10s} IQM {row['J_iqm']:.3f} "
                        f"[{row['J_iqm_low']:.3f}, {row['J_iqm_high']:.3f}]  mean "
                        f"{row['J_mean']:.3f} [{row['J_mean_low']:.3f}, {row['J_mean_high']:.3f}]")
                if ref is not None:
                    line += (f"  / {a.reference_policy} {row['ratio']:.3f} "
                             f"[{row['ratio_low']:.3f}, {row['ratio_high']:.3f}]")
                line += (f"  per seed {row['per_seed_J_mean']}  gaze error "
                         f"{row['abs_error_deg_mean']:.2f} deg  ended "
                         f"{100 * row['ended_fraction']:.0f}%")
                print(line, flush=True)
                lines.append(line)
    with signals_deferred():  # the three files of one run, not a stop signal between them
        write_csv(out / "seeds_saccades.csv", rows)
        write_csv(out / "seeds_table.csv", table)
        atomic_write(out / "report.txt", "\n".join(
            [f"{PROG} {' '.join(argv)}",
             "IQM / mean J over seeds x saccades, 95% stratified bootstrap intervals "
             "(saccades resampled, seeds resampled within each saccade)", *lines]) + "\n")
    print(f"wrote {out}/seeds_table.csv, seeds_saccades.csv, report.txt")
    return 0




if __name__ == "__main__":
    from eye_gym.cli.stop import exit_with

    exit_with(main())
