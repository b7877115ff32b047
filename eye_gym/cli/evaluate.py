"""Evaluate controllers of the biomimetic eye on fixed saccade sets, score them with the analysis
suite and print the paper's tables beside the paper's own numbers.

This module is the command line (``evaluate.py`` at the repository root calls :func:`main`);
:mod:`eye_gym.runner` is the episode runner it drives. Here: choosing policies, sets and
sequences, running each (policy, set, sequence) group through :func:`eye_gym.runner.run_group`
(in ``--jobs`` worker processes, :mod:`eye_gym.cli.workers`), reusing earlier records, scoring
with :mod:`eye_gym.analysis` and writing the output folder (:mod:`eye_gym.cli.output`). It has no
episode loop of its own (Fig. 7's extra saccade is played by :func:`eye_gym.runner.run_saccade`
too); ``evaluate.py seeds`` is :mod:`eye_gym.cli.seeds`. To score one policy of your own from
Python: :func:`eye_gym.evaluation.score`.

Usage (flags in the style of rl-baselines3-zoo's ``enjoy.py``)::

    python evaluate.py                                  # paper set, both sequences, every
                                                        # available default policy
    python evaluate.py --policies linear-qp zero --sets paper oculomotor
    python evaluate.py --algo ppo --exp-id 0 --load-best    # latest logs/ppo/BioEye-v0_N run
    python evaluate.py --quick --no-figures -f /tmp/out
    python evaluate.py --policies ppo --env-kwargs u_max:3.0 --allow-env-mismatch u_max
                                    # an agent outside its training conditions, on purpose
    python evaluate.py seeds --runs ppo=logs/ppo/BioEye-v0_1,logs/ppo/BioEye-v0_2 \
        --reference docs/results/saccades.csv -f docs/results/rl_seeds   # seeds x saccades

Note: unlike ``enjoy.py``, ``-f`` is the *output* folder (default ``results/``); the folder of
training runs is ``--log-folder`` (default ``logs/``).

Writes into the output folder: ``report.txt`` (what is printed), ``saccades.csv`` /
``saccades.json`` (one row per saccade and policy), ``tables/*.csv`` and ``analysis.json``
(every table, the paper's numbers beside; ``tables/optimality_gap.csv`` when plant-sqp ran),
``records/*.json`` (full trajectories, commands, tensions, rewards, plan info and the group's
fingerprint), ``figures/*.png`` and ``run.json`` (command, timing, versions).

The output folder only ever holds one whole run: the run is written into a new hidden folder
beside it (``.<name>.new-*``) and swapped in at the end, replacing an earlier run there. A folder
that holds anything ``evaluate.py`` does not write is refused, so nothing else is deleted. ``-f``
through a symlink writes into the link's target (the link stays); a symlink to nowhere is an
error (the target is not created). The folder cannot be the current folder, one holding it
(``.``, ``..``, ``/``) or the home folder: it is replaced as a whole, so it is refused before
anything runs (``use e.g. -f results``).

A run that fails, or is stopped by Ctrl-C, SIGTERM or SIGHUP, keeps the records of every group
that had finished in ``<name>.incomplete`` (for ``--reuse``; ``<name>.incomplete-*`` if that holds
other files), leaves the output folder as it was and no hidden folder behind. A stop ends the
worker processes at once (they ignore Ctrl-C, which the main process handles), prints one line
saying what was kept and where, and exits with 130, 143 or 129 (128 + the signal number). A
whole run that cannot be swapped in (a file appeared in the folder meanwhile) is kept in
``<name>.new``. ``evaluate.py seeds`` writes its three files into ``-f`` (created, symlinks
followed) only at the end, and checks that it can before the runs.
"""

from __future__ import annotations

import argparse
import contextlib
import shutil
import sys
import time
from concurrent.futures import FIRST_COMPLETED, Future, wait
from functools import partial
from pathlib import Path

import gymnasium as gym
import numpy as np

import eye_gym
from eye_gym import ENV_ID
from eye_gym.agents import registry
from eye_gym.agents.rl.conditions import (
    CONDITION_NAMES,
    ConditionMismatch,
    describe,
    records_mismatch,
)
from eye_gym.analysis import figures as F
from eye_gym.analysis.pairing import pulling_directions
from eye_gym.analysis.tables import (
    PAPER,
    analyse_records,
    flat_tables,
    format_overview,
    format_policy_report,
    optimality_gaps,
)
from eye_gym.cli.args import UsageError, nonnegative_int, parse_kwargs, positive_int
from eye_gym.cli.output import (
    finished_groups,
    keep_incomplete,
    new_run_folder,
    resolve_output_folder,
    set_aside,
    swap_in,
)
from eye_gym.cli.stop import Stopped, StopSignals, signals_deferred
from eye_gym.cli.workers import (
    ADJOINT_POLICIES,
    DEFAULT_JOBS,
    WARM_UP_PARTS,
    SerialExecutor,
    start_workers,
    stop_workers,
    warm_kernels,
)
from eye_gym.files import atomic_write, write_csv, write_json
from eye_gym.models.linear import table1
from eye_gym.runner import (
    GroupTask,
    RecordFileError,
    fingerprint_differences,
    group_fingerprint,
    load_records,
    run_group_timed,
    run_saccade,
    save_records,
    timed_call,
)
from eye_gym.saccade_sets import (
    QUICK_LABELS,
    SETS,
    SaccadeSet,
    get_set,
    quick_subset,
    sequences_for,
)

PROG = "evaluate.py"

FIG7_GOAL = (22.6, 0.0)

COST_WEIGHT = {"plant-sqp": 100.0, "narx-sqp": 30.0, "linear-qp": 5.0, "rl": 2.0}
"""Rough relative run time per saccade, to start the longest groups first (balances the
workers; it does not change any result)."""


TABLE1_WEIGHT = 200.0
"""Table I's run time on the scale of :data:`COST_WEIGHT` x saccades (about 40 linear-qp
saccades)."""



def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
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
    p.add_argument("--seed", type=nonnegative_int, default=0,
                   help="seed of the env, the random policy and the oculomotor grid (>= 0)")
    p.add_argument("-f", "--output-folder", type=Path, default=Path("results"),
                   help="output folder. It only ever holds one whole run: the run is written "
                        "beside it and swapped in at the end, replacing an earlier run there "
                        "(so running the same command twice works). A folder holding files "
                        "evaluate.py does not write is refused, and so are the current folder, "
                        "one holding it and the home folder; a symlink is followed to its "
                        "target. A failed or stopped run keeps its finished groups in "
                        "<folder>.incomplete")
    p.add_argument("--env-kwargs", nargs="+", default=None, metavar="KEY:VALUE",
                   help=f"{ENV_ID} keyword arguments, Python literals (quote strings), e.g. "
                        "\"cost:'paper-linear'\" lambda_energy:0.2")
    p.add_argument("--jobs", "-j", type=positive_int, default=DEFAULT_JOBS, metavar="N",
                   help="worker processes; each (policy, set, sequence) group runs in one, with "
                        "its own env and policy, so the results equal a serial run (--jobs 1) "
                        "exactly. Default: the number of cores, at most 2")
    p.add_argument("--algo", choices=["ppo", "sac"], default=None,
                   help="RL agent the loading flags apply to (added to --policies)")
    p.add_argument("--log-folder", type=Path, default=Path("logs"),
                   help=f"folder of train.py runs (<log-folder>/<algo>/{ENV_ID}_<N>)")
    p.add_argument("--exp-id", type=nonnegative_int, default=None,
                   help="run N of --log-folder (0: the latest); default: the shipped agent")
    load = p.add_mutually_exclusive_group()
    load.add_argument("--load-best", action="store_true",
                      help="load best_model.zip of the --exp-id run (an error if it saved none, "
                           "as in the zoo's enjoy.py); default: its final model")
    load.add_argument("--load-checkpoint", type=nonnegative_int, default=None, metavar="N",
                      help="load the checkpoint at N steps of the --exp-id run")
    p.add_argument("--allow-env-mismatch", nargs="+", default=None, metavar="CONDITION",
                   choices=[*CONDITION_NAMES, "all"],
                   help="let the RL agents run on an env (--env-kwargs) that differs from "
                        "their training env in these task conditions (choices: "
                        f"{', '.join(CONDITION_NAMES)}, all); without it such an agent is "
                        "refused (asked for by name) or skipped. Starts and goals may always "
                        "differ. The report names every condition overridden")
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
                   help="take a group's records from DIR/records (an earlier run, e.g. of the "
                        "slow narx-sqp) instead of running it, when their fingerprint (policy "
                        "and version, cost, env arguments, plant, saccades) equals this run's; "
                        "a group whose fingerprint differs is run again, saying which field "
                        "differs")
    return p


# --- RL loading flags -------------------------------------------------------------------------

def run_folder(log_folder: Path, algo: str, exp_id: int) -> Path:
    """``<log_folder>/<algo>/<ENV_ID>_<exp_id>``; exp_id 0 is the highest N present
    (:func:`eye_gym.agents.rl.artifacts.find_run`).

    Raises:
        UsageError: no such run.
    """
    from eye_gym.agents.rl.artifacts import find_run

    try:
        return find_run(log_folder, algo, exp_id, ENV_ID)
    except ValueError as e:
        raise UsageError(str(e)) from None


def rl_kwargs(args, name: str) -> dict:
    """:func:`eye_gym.agents.registry.make_policy` ``rl`` arguments of the trained agent
    ``name`` from the flags: ``--deterministic``/``--stochastic`` and
    ``--allow-env-mismatch`` for every one, the run-folder flags (``--exp-id``,
    ``--load-best``, ``--load-checkpoint``) for ``--algo`` (or, without it, ppo and sac).

    Raises:
        UsageError: no such run, or no such model in it (checked here, before anything runs).
    """
    from eye_gym.agents.rl import ALGO_NAMES, run_models
    from eye_gym.agents.rl.artifacts import checkpoint, final_model

    kw: dict = {"deterministic": args.deterministic}
    if args.allow_env_mismatch:
        kw["allow_mismatch"] = tuple(args.allow_env_mismatch)
    if name not in ALGO_NAMES or args.algo not in (None, name) or args.exp_id is None:
        return kw  # the shipped agent
    d = run_folder(args.log_folder, name, args.exp_id)
    models = run_models(d)
    have = ", ".join(m.name for m in models.values()) or "no model"
    if args.load_checkpoint is not None:
        kw["path"] = checkpoint(d, args.load_checkpoint)
        if not kw["path"].is_file():
            raise UsageError(f"--load-checkpoint {args.load_checkpoint}: no {kw['path']}")
    else:
        kw["path"] = d
        kw["which"] = "best" if args.load_best else "final"
        if kw["which"] not in models:
            flag, fix = (("--load-best", "drop --load-best for its final model or use "
                          "--load-checkpoint N") if args.load_best else
                         (f"--exp-id {args.exp_id}", "use --load-best or --load-checkpoint N"))
            what = "best_model.zip" if args.load_best else \
                f"final model {final_model(d, ENV_ID).name}"
            raise UsageError(f"{flag}: the run {d} saved no {what} (it has {have}); {fix}")
    return kw


def check_training_conditions(args, policies: list[tuple[str, partial]], env) -> list:
    """The (name, factory) pairs whose trained agents may play ``env`` (their metadata against
    the env's task conditions, :func:`eye_gym.agents.registry.check_env_conditions`), checked
    here so that a refusal is one line before anything runs: an agent asked for by name that
    differs without ``--allow-env-mismatch``, or cannot be found, is an error; a default one
    is skipped with a note.

    Raises:
        UsageError: as above, or no policy left.
    """
    requested = requested_policies(args)
    out = []
    for name, factory in policies:
        try:
            registry.check_env_conditions(name, env, factory.keywords.get("rl"))
        except ConditionMismatch as e:
            msg = (f"policy {name!r} was trained under other conditions than this run's env "
                   f"(--env-kwargs): {describe(e.mismatches)}; to run it anyway: "
                   f"--allow-env-mismatch {' '.join(e.conditions)}")
        except registry.PolicyUnavailable as e:
            msg = str(e)
        else:
            out.append((name, factory))
            continue
        if name in requested:
            raise UsageError(msg)
        print(f"note: skipping {name}: {msg}")
    if not out:
        raise UsageError("no policy could be built")
    return out


# --- what to run ------------------------------------------------------------------------------

def sets_to_run(args) -> list[SaccadeSet]:
    out = []
    for name in args.sets:
        s = get_set(name, seed=args.seed if name == "oculomotor" else None)
        out.append(quick_subset(s) if args.quick else s)
    return out


def make_env(env_kwargs: dict):
    """A fresh :data:`eye_gym.ENV_ID` env."""
    return gym.make(ENV_ID, **env_kwargs)


def requested_policies(args) -> set[str]:
    return set(args.policies or []) | ({args.algo} if args.algo else set())


def resolve_policies(args) -> list[tuple[str, partial]]:
    """(name, factory) pairs; the factory builds a fresh policy (in a worker process).

    A default policy whose module is missing is skipped with a note; one asked for by name is
    an error. (A missing trained agent shows only when it is built; :func:`main` then skips a
    default policy and stops for one asked for.)

    Raises:
        UsageError: unknown policy, an unavailable requested one, a missing ``--exp-id`` run.
    """
    names = list(args.policies) if args.policies is not None else list(registry.DEFAULT_POLICIES)
    if args.algo and args.algo not in names:
        names.append(args.algo)
    requested = requested_policies(args)
    if args.policies is None:
        slow = [n for n in registry.POLICIES if not registry.POLICIES[n].default
                and registry.module_available(n)]
        if slow:
            print(f"note: not run by default (slow): {', '.join(slow)}; add them with "
                  f"--policies {' '.join(names + slow)}")
    out = []
    for name in dict.fromkeys(names):
        spec = registry.POLICIES.get(name)
        if spec is None:
            raise UsageError(f"--policies: unknown policy {name!r}; known policies: "
                             f"{', '.join(registry.POLICIES)}")
        if not registry.module_available(name):
            msg = (f"policy {name!r} needs module {spec.module}, which is not available here; "
                   f"available policies: {', '.join(registry.available_policies())}")
            if name in requested:
                raise UsageError(msg)
            print(f"note: skipping {name}: {msg}")
            continue
        rl = rl_kwargs(args, name) if registry.is_rl(name) else None
        out.append((name, partial(registry.make_policy, name, seed=args.seed, rl=rl)))
    if not out:
        raise UsageError("no policy could be built")
    return out


def schedule(todo: list[tuple[str, str, str]], n_workers: int
             ) -> tuple[tuple[str, ...], list[tuple[str, str, str]]]:
    """(kernel warm-up parts to submit first, the groups in submission order) for groups
    ``todo`` sorted by decreasing weight. With several workers and a planner that uses the
    adjoint, the two largest kernel sets are compiled side by side first
    (:func:`eye_gym.cli.workers.warm_kernels`: on a cold cache each is compiled once, not once
    per worker) and the planners' groups go last, by weight among themselves: by then their
    kernels are in the cache. The order changes no record."""
    if n_workers < 2 or not any(k[0] in ADJOINT_POLICIES for k in todo):
        return (), list(todo)
    return WARM_UP_PARTS, sorted(todo, key=lambda k: k[0] in ADJOINT_POLICIES)  # stable


def _weight(name: str, n: int) -> float:
    spec = registry.POLICIES.get(name)
    w = COST_WEIGHT.get(name, COST_WEIGHT["rl"] if spec is not None and spec.kind.startswith("rl")
                        else 1.0)
    return w * n


# --- reuse ------------------------------------------------------------------------------------

def record_path(folder: Path, name: str, set_name: str, seq: str) -> Path:
    return folder / "records" / f"{name}_{set_name}_{seq}.json"


def check_reuse_folder(folder: Path | None) -> None:
    """Raises UsageError unless ``folder`` is None or an earlier run's output folder."""
    if folder is None:
        return
    if not folder.is_dir():
        raise UsageError(f"--reuse: {folder} is not a folder")
    if not (folder / "records").is_dir():
        raise UsageError(f"--reuse: {folder} has no records/ folder (not an evaluate.py "
                         "output folder)")


def reusable(folder: Path | None, task: GroupTask, env, say) -> list | None:
    """The records of ``task`` in ``folder`` if their fingerprint equals this run's; None (and
    a note saying why) otherwise.

    Raises:
        UsageError: a record file that cannot be read (e.g. truncated).
    """
    if folder is None:
        return None
    key = f"{task.policy_name} {task.saccades.name}/{task.sequence}"
    path = record_path(folder, task.policy_name, task.saccades.name, task.sequence)
    if not path.is_file():
        say(f"note: {key}: nothing to reuse ({path} does not exist)")
        return None
    try:
        records = load_records(path)
    except RecordFileError as e:
        raise UsageError(f"--reuse: {e}") from e
    stored = [r.fingerprint for r in records]
    if not records or not stored[0]:
        say(f"note: not reusing {path}: its records carry no fingerprint (written by an "
            f"older evaluate.py); running {key} again")
        return None
    if any(f != stored[0] for f in stored):
        say(f"note: not reusing {path}: its records carry different fingerprints; running "
            f"{key} again")
        return None
    try:
        expected = group_fingerprint(env, task.make_policy(), task.saccades, task.sequence,
                                     task.seed, policy_name=task.policy_name)
    except (ValueError, OSError, ImportError, registry.PolicyUnavailable) as e:
        say(f"note: not reusing {path}: {task.policy_name} cannot be built here to check the "
            f"fingerprint ({type(e).__name__}: {e})")
        return None
    diff = fingerprint_differences(stored[0], expected)
    if diff:
        say(f"note: not reusing {path}: fingerprint differs (records != this run): "
            f"{'; '.join(diff)}; running {key} again")
        return None
    say(f"reused {len(records)} records of {key} from {path}")
    return records


# --- report pieces ----------------------------------------------------------------------------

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


def table_one(t1: dict, seconds: float, say) -> list[dict]:
    """Print the paper's Table I (validity of the linearisation) on our plant beside the
    paper's; returns its rows."""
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
    say(f"  ({seconds:.1f} s)")
    return rows


def strip_group(g: dict) -> dict:
    return {k: v for k, v in g.items() if k not in ("metrics", "pulses")}


# --- main -------------------------------------------------------------------------------------

def main(argv: list[str] | None = None) -> int:
    """Run the command line; a bad one prints one ``evaluate.py: error: ...`` line and raises
    ``SystemExit(2)``. A stop signal (Ctrl-C, SIGTERM, SIGHUP) ends the run at once with one
    line saying what was kept and where, and returns the shell's status for it, 128 + the
    signal number (130, 143, 129)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    with StopSignals():
        try:
            if argv and argv[0] == "seeds":
                from eye_gym.cli import seeds

                return seeds.run(argv[1:])
            args = build_parser().parse_args(argv)
            try:
                return _main(args, argv)
            except UsageError as e:
                print(f"{PROG}: error: {e}", file=sys.stderr)
                raise SystemExit(2) from None
        except Stopped as e:
            with contextlib.suppress(OSError):  # SIGHUP: the terminal may be gone
                print(f"{PROG}: stopped by {e.signame}; {e.kept or 'nothing was written'}",
                      file=sys.stderr, flush=True)
            return e.exit_status


def _check_inputs(args) -> tuple[dict, object]:
    """Validated env kwargs and a :data:`eye_gym.ENV_ID` env built with them."""
    env_kwargs = parse_kwargs(args.env_kwargs, "--env-kwargs", ENV_ID, check=False)
    if args.exp_id is None:
        for flag, given in (("--load-best", args.load_best),
                            ("--load-checkpoint", args.load_checkpoint is not None)):
            if given:
                raise UsageError(f"{flag} picks a model of a training run: give the run with "
                                 "--exp-id N (0: the latest); without it the shipped agents, "
                                 "which hold one model each, are loaded")
    try:
        env = make_env(env_kwargs)
    except (ValueError, TypeError) as e:
        raise UsageError(f"argument --env-kwargs: {e}") from e
    check_reuse_folder(args.reuse)
    return env_kwargs, env


def _main(args, argv: list[str] | None) -> int:
    t_start = time.perf_counter()
    env_kwargs, env = _check_inputs(args)
    sets = sets_to_run(args)
    policies = check_training_conditions(args, resolve_policies(args), env)
    out = resolve_output_folder(args.output_folder)
    tmp: Path | None = None
    swapping = False
    try:
        with signals_deferred():  # a stop signal finds the new folder made and its name kept
            tmp = new_run_folder(out)
        code = _run(args, argv, env_kwargs, env, sets, policies, tmp, t_start)
        swapping = True
        swap_in(tmp, out)
    except UsageError:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        raise
    except (OSError, RuntimeError) as e:
        if not swapping:
            _fail(e, tmp, out)
            raise
        kept = set_aside(tmp, out, "new")  # the whole run, which could not be swapped in
        raise SystemExit(f"{PROG}: error: -f: cannot replace {args.output_folder} by this run "
                         f"({e}); this run is in {kept}") from None
    except BaseException as e:
        _fail(e, tmp, out)
        if isinstance(e, Stopped) and swapping and not tmp.exists():
            e.kept = f"the run had finished and is in {args.output_folder}"
        raise
    return code


def _fail(e: BaseException, tmp: Path | None, out: Path) -> None:
    """After a failure or a stop signal in :func:`_main`: keep the finished groups' records (see
    :func:`keep_incomplete`) and say where, on the :class:`~eye_gym.cli.Stopped` for its one
    line, else as a note before the traceback."""
    if tmp is None or not tmp.exists():  # nothing made yet, or swapped in already
        return
    kept = keep_incomplete(tmp, out)
    n = finished_groups(kept) if kept is not None else 0
    what = (f"the records of the {n} group{'s' if n != 1 else ''} that finished are in {kept} "
            f"(use --reuse {kept})" if kept is not None else
            "no group had finished; nothing was kept")
    if isinstance(e, Stopped):
        e.kept = what
    elif kept is not None:
        print(f"note: {what}", file=sys.stderr)


def _run(args, argv, env_kwargs: dict, env, sets: list[SaccadeSet], policies: list, tmp: Path,
         t_start: float) -> int:
    report: list[str] = []

    def say(text: str) -> None:
        print(text, flush=True)
        report.append(text)

    say(f"eye_gym evaluate: policies {', '.join(n for n, _ in policies)}; sets "
        f"{', '.join(f'{s.name} ({len(s)})' for s in sets)}; env kwargs {env_kwargs or '{}'}; "
        f"{args.jobs} job{'s' if args.jobs > 1 else ''}")
    requested = requested_policies(args)
    progress = not args.no_progress

    # every group, reused or to run; the longest first so that the workers finish together
    tasks: dict[tuple[str, str, str], GroupTask] = {}
    for name, factory in policies:
        for s in sets:
            for seq in sequences_for(s, args.sequences):
                make = partial(gym.make, ENV_ID, **env_kwargs)
                tasks[(name, s.name, seq)] = GroupTask(make, factory, name, s, seq, args.seed)
    results: dict[tuple[str, str, str], list] = {}
    reused: dict[str, int] = {}
    for key, task in tasks.items():
        recs = reusable(args.reuse, task, env, say)
        if recs is not None:
            results[key] = recs
            reused[key[0]] = reused.get(key[0], 0) + len(recs)
            save_records(record_path(tmp, *key), recs)
    todo = sorted((k for k in tasks if k not in results),
                  key=lambda k: -_weight(k[0], len(tasks[k].saccades)))
    want_table1 = any(n == "linear-qp" for n, _ in policies) and not args.quick

    wall = {"setup": time.perf_counter() - t_start}  # seconds since the start, per phase
    n_workers = min(args.jobs, max(1, len(todo) + want_table1))
    pool = SerialExecutor() if n_workers == 1 else start_workers(
        n_workers, rl=any(registry.POLICIES[k[0]].kind.startswith("rl") for k in todo))
    warm_parts, todo = schedule(todo, n_workers)
    for part in warm_parts:
        pool.submit(warm_kernels, part, env_kwargs)
    futures: dict[tuple[str, str, str], Future] = {}
    saved: set[tuple[str, str, str]] = set()

    def keep(k: tuple[str, str, str], recs: list) -> None:
        # written as soon as the group finishes, so that a later failure or stop signal loses
        # nothing of it (see keep_incomplete)
        save_records(record_path(tmp, *k), recs)
        saved.add(k)

    try:
        # Table I (about 8 s of one core) goes in where its length puts it
        t1_fut = None
        for k in todo:
            if want_table1 and t1_fut is None and _weight(k[0], len(tasks[k].saccades)) < \
                    TABLE1_WEIGHT:
                t1_fut = pool.submit(timed_call, table1, env.unwrapped.plant)
            futures[k] = pool.submit(run_group_timed, tasks[k], progress and n_workers == 1)
        if want_table1 and t1_fut is None:
            t1_fut = pool.submit(timed_call, table1, env.unwrapped.plant)
        timings: dict[str, float] = {}
        if t1_fut is not None:
            timings["table_I"] = 0.0
        rank = {k: i for i, k in enumerate(todo)}
        pending = {futures[k]: k for k in todo}
        finished: dict[tuple[str, str, str], list] = {}
        errors: dict[tuple[str, str, str], Exception] = {}
        while pending:  # the groups as they finish, in whatever order
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in sorted(done, key=lambda f: rank[pending[f]]):
                k = pending.pop(fut)
                try:
                    recs, seconds = fut.result()
                except (ValueError, OSError, ImportError, registry.PolicyUnavailable) as e:
                    # a default policy whose artefacts (e.g. trained weights) are missing is
                    # skipped; one asked for by name is an error
                    if k[0] in requested:
                        raise
                    errors[k] = e
                    continue
                timings[k[0]] = timings.get(k[0], 0.0) + seconds
                finished[k] = recs
                keep(k, recs)
                wall["groups_done"] = time.perf_counter() - t_start
                if progress and n_workers > 1:
                    print(f"  [{len(todo) - len(pending)}/{len(todo)}] {k[0]} {k[1]}/{k[2]}: "
                          f"{len(recs)} saccades in {seconds:.1f} s", file=sys.stderr,
                          flush=True)
        skipped: set[str] = set()
        for k in todo:  # in a fixed order, so the report does not depend on which ended first
            if k in errors and k[0] not in skipped:
                e = errors[k]
                say(f"note: skipping {k[0]}: {type(e).__name__}: {e}")
                skipped.add(k[0])
            if k in finished:
                results[k] = finished[k]

        all_records: dict[str, list] = {}
        analyses: dict[str, dict] = {}
        mismatches: dict[str, dict] = {}  # policy -> the training conditions it overrode
        fig_futures: list[Future] = []
        for name, _ in policies:
            if name in skipped:
                continue
            recs = [r for k, v in results.items() if k[0] == name for r in v]
            if not recs:
                continue
            all_records[name] = recs
            analyses[name] = analyse_records(recs)
            spec = registry.POLICIES.get(name)
            if not args.no_figures and (spec is None or spec.kind != "baseline"):
                # the floors (zero, random) are rows of the tables; drawing their (absent)
                # saccades cost a quarter of the main job's figure time
                fig_futures.append(pool.submit(timed_call, F.policy_figures, tmp, name, recs,
                                               analyses[name]))
            say("")
            say(format_policy_report(analyses[name], name))
            n_re = reused.get(name, 0)
            say(f"  ({len(recs)} saccades in {timings.get(name, 0.0):.1f} s"
                + (f"; {n_re} reused from {args.reuse})" if n_re else ")"))
            outside = records_mismatch(recs)
            if outside:
                mismatches[name] = outside
                say(f"  note: {name} played outside its training conditions "
                    f"(--allow-env-mismatch): {describe(outside)}")
        table1_rows: list[dict] = []
        if t1_fut is not None and "linear-qp" in analyses:
            t1, seconds = t1_fut.result()
            timings["table_I"] = seconds
            table1_rows = table_one(t1, seconds, say)
        gap_rows = optimality_gaps(analyses)
        say("")
        say(format_overview(analyses, gap_rows))
        if "plant-sqp" not in analyses:
            say("(optimality gap: plant-sqp was not run; ask for it with --policies ... "
                "plant-sqp)")

        # -- files --
        saccade_rows = [m for an in analyses.values() for g in an["groups"].values()
                        for m in g["metrics"]]
        write_csv(tmp / "saccades.csv", saccade_rows)
        write_json(tmp / "saccades.json", saccade_rows)
        tables = flat_tables(analyses, gap_rows)
        if table1_rows:
            tables["table1"] = table1_rows
        for tname, rows in tables.items():
            if rows:
                write_csv(tmp / "tables" / f"{tname}.csv", rows)
        write_json(tmp / "analysis.json", {
            "paper": PAPER, "tables": tables,
            "policies": {n: {"groups": {k: strip_group(g) for k, g in an["groups"].items()},
                             "pooled": an["pooled"]} for n, an in analyses.items()}})

        fig_paths: list[Path] = []
        if not args.no_figures:
            t0 = time.perf_counter()
            if "linear-qp" in all_records:
                p = fig7(tmp, env_kwargs, all_records["linear-qp"])
                if p is not None:
                    fig_paths.append(p)
            pd = pulling_directions(env.unwrapped.plant)
            write_json(tmp / "tables" / "pulling_directions.json", pd)
            fig_paths.append(F.pulling_directions_figure(pd, tmp / "figures" /
                                                         "fig16_pulling_directions.png"))
            timings["figures"] = time.perf_counter() - t0  # those drawn here
            for fut in fig_futures:
                paths, seconds = fut.result()
                fig_paths += paths
                timings["figures"] += seconds
        wall["figures_done"] = time.perf_counter() - t_start
    except BaseException:
        # keep the groups that finished but were not yet written, then end the workers now
        for k, fut in futures.items():
            if k not in saved and fut.done() and not fut.cancelled() and \
                    fut.exception() is None:
                with contextlib.suppress(OSError):
                    keep(k, fut.result()[0])
        stop_workers(pool)
        raise
    pool.shutdown(wait=True)
    elapsed = time.perf_counter() - t_start
    say("")
    say(f"wrote {args.output_folder}/: saccades.csv/json, tables/*.csv, analysis.json, "
        f"records/*.json, {len(fig_paths)} figures; total {elapsed:.1f} s")
    atomic_write(tmp / "report.txt", "\n".join(report) + "\n")
    write_json(tmp / "run.json", {
        "argv": sys.argv if argv is None else [PROG, *argv],
        "elapsed_s": elapsed, "jobs": args.jobs, "timings_s": timings, "wall_s": wall,
        "env_kwargs": env_kwargs, "policies": list(analyses), "sets": [s.name for s in sets],
        "training_mismatch": mismatches,
        "reused": reused, "reuse_folder": str(args.reuse) if args.reuse else None,
        "versions": {"eye_gym": eye_gym.__version__, "numpy": np.__version__,
                     "gymnasium": gym.__version__, "python": sys.version.split()[0]},
        "figures": [str(p.relative_to(tmp)) for p in fig_paths]})
    return 0
