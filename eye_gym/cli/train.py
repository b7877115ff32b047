"""Train the RL agents of eye_gym with rl-baselines3-zoo, and regenerate the NARX model.

Training is the zoo's own ``ExperimentManager`` (its flags, ``logs/<algo>/BioEye-v0_<N>/``
layout, ``-optimize`` with Optuna, ``enjoy``, ``record_video`` and ``plots``), subclassed through
its public methods (:mod:`eye_gym.agents.rl.zoo`); this command line checks the arguments first
(one argparse-style line and exit 2 for a bad one, before any run folder exists), reads
``hyperparams/<algo>.yml`` of this repository, adds ``--n-envs`` and ``--vec-env batched`` and
resumes a checkpoint with its own VecNormalize statistics (``train.py`` at the repository root
calls :func:`main`)::

    python train.py --algo ppo --env BioEye-v0 -n 300000 --seed 0 -tb logs/tb -P
    python train.py --algo ppo --vec-env batched --n-envs 256 -params n_steps:64 batch_size:4096
    python train.py --algo sac -i logs/sac/BioEye-v0_1/rl_model_20000_steps.zip -n 20000
    python train.py --algo ppo -optimize --n-trials 20 --storage sqlite:///logs/optuna.db \\
        --study-name ppo-bioeye                                     # several processes at once
    python train.py ship --algo ppo logs/ppo/BioEye-v0_1           # -> eye_gym/data/agents
    python train.py bc --teacher linear-qp --saccades 3000 --seed 0 -f logs  # ppo-bc init
    python train.py ship --algo ppo --name ppo-bc logs/ppo/BioEye-v0_2     # -> .../ppo-bc
    python train.py narx [narx_train options]                      # NARX data + weights
    python train.py curves logs/ppo/BioEye-v0_{1,2,3}              # learning-curve figure
    python train.py zoo record_video --algo ppo --env BioEye-v0 -f logs --exp-id 1 -n 300
    python train.py zoo plots.plot_train --algo ppo --env BioEye-v0 -f logs

The same yml trains identically through ``python -m rl_zoo3.train --algo ppo --env BioEye-v0
--gym-packages eye_gym -conf hyperparams/ppo.yml``: the evaluation on the fixed goal set and the
run's ``metadata.json`` come from ``eye_gym.agents.rl.callbacks.BioEyeRunCallback``, named in the
yml.

Ctrl-C, SIGTERM or SIGHUP during training saves the model trained so far into the run folder (the
zoo does so on Ctrl-C; here the others do the same), then one line says where and the exit status
is 130, 143 or 129; a stop before any model was saved removes the run folder.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import zipfile
from pathlib import Path
from typing import Any

from eye_gym import ENV_ID, PLAN_ENV_ID
from eye_gym.cli.args import UsageError, parse_kwargs
from eye_gym.cli.stop import Stopped, StopSignals
from eye_gym.files import check_dangling, writable_folder

PROG = "train.py"
HYPERPARAMS_DIR = Path(__file__).resolve().parents[2] / "hyperparams"
"""The hyperparameter files of this checkout (``hyperparams/<algo>.yml``)."""
ALGOS = ("ppo", "sac")
VEC_ENVS = ("dummy", "subproc", "batched")
ZOO_TOOLS = ("enjoy", "record_video", "record_training", "plots.plot_train",
             "plots.all_plots", "plots.plot_from_file")


# --- the command line ---------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    """The flags of the zoo's ``rl_zoo3.train`` (same names, meanings and defaults; a test
    checks them against the installed zoo) with this repository's defaults (``--env``
    BioEye-v0, ``-conf`` ``hyperparams/<algo>.yml``, ``-n`` the file's ``n_timesteps``), plus
    ``--n-envs`` and ``--vec-env batched``."""
    from rl_zoo3.utils import StoreDict

    p = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    a = p.add_argument
    a("--algo", default="ppo", choices=ALGOS, help="RL algorithm")
    a("--env", default=ENV_ID, help=f"env id ({ENV_ID}, {PLAN_ENV_ID})")
    a("-tb", "--tensorboard-log", default="", help="tensorboard log folder")
    a("-i", "--trained-agent", default="",
      help="a model (.zip) to continue training, or a run folder (its latest complete "
           "checkpoint); its own VecNormalize statistics come with it")
    a("--truncate-last-trajectory", default=True, type=bool,
      help="HER: truncate the last trajectory of a reloaded replay buffer")
    a("-n", "--n-timesteps", type=int, default=None,
      help="environment steps (default: the hyperparameter file's n_timesteps)")
    a("--num-threads", type=int, default=-1, help="torch threads (-1: torch's default)")
    a("--log-interval", type=int, default=-1,
      help="log interval (-1: the algorithm's default, -2: no logging)")
    a("--eval-freq", type=int, default=25000,
      help="evaluate every N steps on the fixed 24-target set (negative: never)")
    a("--optimization-log-path", type=str, default=None,
      help="-optimize: folder of each trial's evaluations and best model")
    a("--eval-episodes", type=int, default=5,
      help="episodes per evaluation (rounded up to a multiple of 24)")
    a("--n-eval-envs", type=int, default=1, help="envs of the evaluation")
    a("--save-freq", type=int, default=-1, help="checkpoint every N steps (negative: never)")
    a("--save-replay-buffer", action="store_true", default=False,
      help="save the replay buffer too (off-policy algorithms)")
    a("-f", "--log-folder", default="logs", help="folder of the runs (<folder>/<algo>/...)")
    a("--seed", type=int, default=-1, help="random seed (negative: a random one)")
    a("--vec-env", default="dummy", choices=VEC_ENVS,
      help="VecEnv: the zoo's dummy or subproc, or batched (all eyes in one compiled step)")
    a("--n-envs", type=int, default=None,
      help="parallel envs (default: the hyperparameter file's n_envs)")
    a("--device", default="auto", help="torch device (cpu, cuda, auto)")
    a("--n-trials", type=int, default=500, help="-optimize: trials of this process")
    a("--max-total-trials", type=int, default=None,
      help="-optimize: trials of the whole study (over --n-trials)")
    a("-optimize", "--optimize-hyperparameters", action="store_true", default=False,
      help="search hyperparameters with Optuna")
    a("--no-optim-plots", action="store_true", default=False,
      help="-optimize: no plots of the study")
    a("--n-jobs", type=int, default=1, help="-optimize: parallel jobs")
    a("--sampler", default="tpe", choices=["random", "tpe", "auto"], help="-optimize: sampler")
    a("--pruner", default="median", choices=["halving", "median", "none"],
      help="-optimize: pruner")
    a("--n-startup-trials", type=int, default=10,
      help="-optimize: trials before the sampler is used")
    a("--n-evaluations", type=int, default=None,
      help="-optimize: evaluations per trial (default: one per 100k steps)")
    a("--storage", default=None, help="-optimize: Optuna storage (e.g. sqlite:///study.db)")
    a("--study-name", default=None, help="-optimize: study name (with --storage)")
    a("--trial-id", type=int, default=None, help="hyperparameters of this trial of --storage")
    a("--verbose", type=int, default=1, help="0: quiet, 1: info")
    a("--gym-packages", nargs="+", default=[], help="modules to import (they register envs)")
    a("--env-kwargs", nargs="+", default=None, metavar="KEY:VALUE",
      help="env arguments (Python literals; they replace the file's env_kwargs)")
    a("--eval-env-kwargs", nargs="+", default=None, metavar="KEY:VALUE",
      help="env arguments of the evaluation (default: the training ones)")
    a("-params", "--hyperparams", nargs="+", action=StoreDict, default=None,
      metavar="KEY:VALUE", help="hyperparameter overrides (e.g. learning_rate:0.01)")
    a("-conf", "--conf-file", default=None,
      help="hyperparameter file (default: hyperparams/<algo>.yml of this repository)")
    a("-uuid", "--uuid", action="store_true", default=False, help="a unique run folder name")
    a("--track", action="store_true", default=False, help="track with Weights & Biases")
    a("--wandb-project-name", default="sb3", help="--track: project")
    a("--wandb-entity", default=None, help="--track: entity (team)")
    a("--wandb-group", default=None, help="--track: group")
    a("-P", "--progress", action="store_true", default=False, help="a progress bar")
    a("-tags", "--wandb-tags", nargs="+", default=[], help="--track: tags")
    return p


def check_writable(log: Path, error) -> None:
    """Create the run folder ``log`` and check it can be written, else ``error(...)`` (the
    parser's one-line exit 2); a symlink on the way is followed, one to nowhere is an error
    (see :func:`eye_gym.files.writable_folder`)."""
    try:
        writable_folder(log, "argument -f/--log-folder")
    except ValueError as e:
        error(str(e))


def read_conf(conf: Path, error) -> dict[str, Any]:
    """A zoo hyperparameter yml as {env id: its entry}; a file that cannot be read is one
    ``error`` line."""
    from eye_gym.agents.rl.artifacts import read_zoo_config

    try:
        return {str(k): v for k, v in read_zoo_config(conf).items()}
    except ValueError as e:
        error(f"argument -conf/--conf-file: {e}")
    return {}


def check_env_id(env_id: str, conf: Path, entries: dict, algo: str, error) -> None:
    """``env_id`` must have an entry in ``conf`` (the zoo trains only those) and be registered
    with Gymnasium, else one ``error`` line listing the ids there are (before the zoo fails on
    it with a traceback)."""
    import gymnasium as gym

    if env_id not in entries:
        error(f"argument --env: {env_id!r} is not an env of {conf} (--algo {algo}); supported: "
              f"{', '.join(entries) or 'none'}")
    try:
        gym.spec(env_id)
    except gym.error.Error as e:
        error(f"argument --env: {env_id!r} has an entry in {conf} but is not a registered "
              f"Gymnasium env ({e})")


def check_model_spaces(path: Path, env_id: str, entries: dict, env_kwargs: dict,
                       error) -> None:
    """A model continued with ``-i`` must have the observation and action spaces of
    ``env_id`` built as the zoo will build it (the yml entry's ``env_kwargs`` updated by
    ``--env-kwargs``): a ``ppo-plan`` model, trained on BioEyePlan-v0's (4,) observations,
    cannot continue on BioEye-v0's (21,). Else one ``error`` line, naming the envs of
    ``entries`` whose spaces it has."""
    import gymnasium as gym

    from eye_gym.agents.rl.artifacts import model_space_shapes

    shapes = model_space_shapes(path)
    if shapes is None:
        return  # not recorded: the zoo's own check applies

    def env_shapes(eid: str, kwargs: dict) -> tuple[tuple[int, ...], tuple[int, ...]]:
        base = (entries.get(eid) or {}).get("env_kwargs") or {}
        env = gym.make(eid, disable_env_checker=True, **{**base, **kwargs})
        try:
            return env.observation_space.shape, env.action_space.shape
        finally:
            env.close()

    want = env_shapes(env_id, env_kwargs)
    if shapes == want:
        return
    fits = [e for e in entries if e != env_id and env_shapes(e, {}) == shapes]
    hint = f"; it is a model of {', '.join(fits)} (--env)" if fits else ""
    error(f"argument -i/--trained-agent: {path} has observations {shapes[0]} and actions "
          f"{shapes[1]}, {env_id} (--env) has {want[0]} and {want[1]}: a model of another env "
          f"cannot continue on this one{hint}")


def _names_batched(wrapper: Any) -> bool:
    """Whether a ``vec_env_wrapper`` entry (a dotted path, a list of them, or one-key dicts of
    path -> kwargs) names the batched VecEnv (:func:`eye_gym.agents.rl.vec_env.batched`,
    under any of its paths)."""
    import importlib

    from eye_gym.agents.rl.vec_env import batched

    names = wrapper if isinstance(wrapper, list) else [wrapper]
    for name in names:
        if isinstance(name, dict):
            name = next(iter(name), None)
        if not isinstance(name, str) or "." not in name:
            continue
        module, _, attr = name.rpartition(".")
        try:
            if getattr(importlib.import_module(module), attr, None) is batched:
                return True
        except ImportError:
            continue
    return False


def prepare(argv: list[str]) -> argparse.Namespace:
    """Parse and check the command line; returns the zoo's train namespace (:class:`ZooRun`'s
    ``args``) with this command line's own flags translated (``--n-envs``, ``--vec-env
    batched``, the defaults of ``-n`` and ``-conf``, ``-i`` of a run folder).

    Raises:
        SystemExit: (2) with one argparse-style line for a bad argument.
    """
    import eye_gym  # noqa: F401  (registers the envs)

    p = build_parser()
    a = p.parse_args(argv)
    if a.n_timesteps is not None and a.n_timesteps <= 0:
        p.error(f"argument -n/--n-timesteps: must be > 0 steps, got {a.n_timesteps} "
                "(leave it out to use the hyperparameter file's n_timesteps)")
    if a.n_envs is not None and a.n_envs < 1:
        p.error(f"argument --n-envs: must be >= 1, got {a.n_envs}")
    conf = Path(a.conf_file) if a.conf_file else HYPERPARAMS_DIR / f"{a.algo}.yml"
    if not conf.is_file():
        p.error(f"argument -conf/--conf-file: no such file {conf}")
    entries = read_conf(conf, p.error)
    check_env_id(a.env, conf, entries, a.algo, p.error)
    try:
        env_kwargs = parse_kwargs(a.env_kwargs, "--env-kwargs", a.env)
        eval_kwargs = parse_kwargs(a.eval_env_kwargs, "--eval-env-kwargs", a.env)
    except UsageError as e:
        p.error(str(e))
    hyperparams = dict(a.hyperparams or {})
    if a.n_envs is not None:
        hyperparams["n_envs"] = a.n_envs
    if a.vec_env == "batched":
        from eye_gym.agents.rl.vec_env import BATCHED_WRAPPER

        a.vec_env = "dummy"
        hyperparams["vec_env_wrapper"] = BATCHED_WRAPPER
    elif a.vec_env == "subproc":
        wrapper = hyperparams.get("vec_env_wrapper",
                                  (entries.get(a.env) or {}).get("vec_env_wrapper"))
        if _names_batched(wrapper):
            p.error(f"argument --vec-env: subproc cannot run the batched VecEnv that {conf} "
                    f"names (vec_env_wrapper: {wrapper}), which steps every eye in this "
                    "process; use --vec-env dummy or batched, or add -params "
                    "vec_env_wrapper:None for the zoo's SubprocVecEnv")
    check_writable(Path(a.log_folder) / a.algo, p.error)
    if a.trained_agent:
        from eye_gym.agents.rl.artifacts import latest_checkpoint, model_algo

        ta = Path(a.trained_agent)
        if ta.is_dir():
            try:
                ta = latest_checkpoint(ta)
            except ValueError as e:
                p.error(f"argument -i/--trained-agent: {e}")
        if not ta.is_file() or ta.suffix != ".zip" or not zipfile.is_zipfile(ta):
            p.error(f"argument -i/--trained-agent: {ta} is not a saved model (.zip)")
        held = model_algo(ta)
        if held != a.algo:
            p.error(f"argument -i/--trained-agent: {ta} holds a {held or 'unknown'} model, "
                    f"not {a.algo} (--algo)")
        check_model_spaces(ta, a.env, entries, env_kwargs, p.error)
        a.trained_agent = str(ta)
    a.conf_file = str(conf)
    a.n_timesteps = -1 if a.n_timesteps is None else a.n_timesteps  # the zoo's "from the file"
    a.env_kwargs = env_kwargs or None
    a.eval_env_kwargs = eval_kwargs or None
    a.hyperparams = hyperparams or None
    return a


# --- subcommands ------------------------------------------------------------------------------

def _curves(argv: list[str]) -> Path:
    cp = argparse.ArgumentParser(prog="train.py curves",
                                 description="learning-curve figure from run folders")
    cp.add_argument("run_dirs", nargs="+",
                    help="run folders, one per seed; A+B for a seed trained in two runs, B "
                         "started with -i from A's checkpoint (B's steps offset by A's)")
    cp.add_argument("--out", default="docs/figures/learning_curves.png")
    cp.add_argument("--no-zero-reference", action="store_true",
                    help="do not draw the hold-still (zero) policy's J")
    cp.add_argument("--reference", action="append", default=[], metavar="LABEL=J",
                    help="a horizontal line at J (e.g. plant-sqp's 24-target mean); repeatable")
    a = cp.parse_args(argv)
    try:
        check_dangling(Path(a.out), "argument --out")
    except ValueError as e:
        cp.error(str(e))
    extra = {}
    for r in a.reference:
        label, _, value = r.rpartition("=")
        try:
            extra[label] = float(value)
        except ValueError:
            cp.error(f"argument --reference: expected LABEL=J with a number J, got {r!r}")
        if not label:
            cp.error(f"argument --reference: expected LABEL=J, got {r!r}")
    for d in a.run_dirs:
        for part in d.split("+"):
            if not (Path(part) / "evaluations.npz").is_file():
                cp.error(f"argument run_dirs: {part} has no evaluations.npz")
    import numpy as np

    from eye_gym.agents.base import ZeroPolicy
    from eye_gym.agents.rl import plot_learning_curves
    from eye_gym.envs.bioeye import BioEyeEnv
    from eye_gym.runner import run_set
    from eye_gym.saccade_sets import paper_set

    refs = {}
    if not a.no_zero_reference:
        recs = run_set(BioEyeEnv(), ZeroPolicy(), paper_set(), progress=False)
        refs["zero policy (hold still)"] = float(np.mean([r.J for r in recs]))
    refs.update(extra)
    print(f"wrote {plot_learning_curves(a.run_dirs, a.out, refs)}")
    return Path(a.out)


def _ship(argv: list[str]) -> Path:
    sp = argparse.ArgumentParser(prog="train.py ship",
                                 description="copy a run's best agent into eye_gym/data/agents")
    sp.add_argument("run_dir")
    sp.add_argument("--algo", choices=ALGOS, required=True)
    sp.add_argument("--which", choices=["best", "final", "last-checkpoint"], default="best")
    sp.add_argument("--name", default=None,
                    help="shipped agent name (default: the algo), e.g. ppo-bc; the folder "
                         "eye_gym/data/agents/<name>")
    sp.add_argument("--out", default=None)
    a = sp.parse_args(argv)
    if a.out is not None:
        try:
            check_dangling(Path(a.out), "argument --out")
        except ValueError as e:
            sp.error(str(e))
    from eye_gym.agents.rl import AGENT_ALGOS, ship_agent

    if a.name is not None and AGENT_ALGOS.get(a.name) != a.algo:
        known = ", ".join(f"{n} ({al})" for n, al in AGENT_ALGOS.items())
        sp.error(f"argument --name: {a.name!r} is not a shipped agent of --algo {a.algo}; "
                 f"known agents (algo): {known}")
    try:
        out = ship_agent(a.run_dir, a.algo, a.out, a.which, name=a.name)
    except ValueError as e:
        sp.error(str(e))
    print(f"shipped {a.run_dir} -> {out}")
    return out


def _bc(argv: list[str], session: _Session) -> Path:
    """``train.py bc``: teacher data, behaviour cloning into the zoo's PPO, checkpoint pair."""
    from rl_zoo3.utils import StoreDict

    from eye_gym.agents.rl import bc

    bp = argparse.ArgumentParser(
        prog="train.py bc",
        description="PPO initialised by behaviour cloning of an optimal controller: the model "
                    "rl-baselines3-zoo builds from hyperparams/ppo.yml, its VecNormalize "
                    "statistics and value network set from the teacher's episodes, saved as "
                    "<run>/rl_model_0_steps.zip + rl_model_vecnormalize_0_steps.pkl for "
                    "'train.py --algo ppo -i'")
    bp.add_argument("--teacher", choices=bc.TEACHERS, default="linear-qp")
    bp.add_argument("--saccades", type=int, default=3000,
                    help="teacher episodes on the training env's random starts and goals")
    bp.add_argument("--data", default=None,
                    help="teacher data (.npz of an earlier run's teacher_data.npz) instead of "
                         "playing the teacher")
    bp.add_argument("--seed", type=int, default=0)
    bp.add_argument("-f", "--log-folder", default="logs")
    bp.add_argument("--epochs", type=int, default=30)
    bp.add_argument("--batch-size", type=int, default=1024)
    bp.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate of the cloning")
    bp.add_argument("--value-coef", type=float, default=1.0)
    bp.add_argument("--val-fraction", type=float, default=0.1,
                    help="fraction of the episodes held out for the validation losses")
    bp.add_argument("-params", "--hyperparams", nargs="+", action=StoreDict, default=None,
                    help=f"overrides of ppo.yml's {ENV_ID} entries, as for training "
                         "(e.g. n_envs:4)")
    bp.add_argument("-conf", "--conf-file", default=str(HYPERPARAMS_DIR / "ppo.yml"))
    a = bp.parse_args(argv)
    for flag, v, ok, allowed in (
            ("--saccades", a.saccades, a.saccades >= 2, ">= 2 episodes"),
            ("--epochs", a.epochs, a.epochs >= 1, ">= 1"),
            ("--batch-size", a.batch_size, a.batch_size >= 1, ">= 1"),
            ("--lr", a.lr, a.lr > 0, "> 0"),
            ("--value-coef", a.value_coef, a.value_coef >= 0, ">= 0"),
            ("--val-fraction", a.val_fraction, 0 <= a.val_fraction < 1, "in [0, 1)")):
        if not ok:
            bp.error(f"argument {flag}: must be {allowed}, got {v}")
    if not Path(a.conf_file).is_file():
        bp.error(f"argument -conf/--conf-file: no such file {a.conf_file}")
    data = None
    if a.data is not None:
        try:
            data = bc.TeacherData.load(a.data)
        except ValueError as e:
            bp.error(f"argument --data: {e}")
    check_writable(Path(a.log_folder) / "ppo", bp.error)

    import time

    import numpy as np

    import eye_gym  # noqa: F401  (registers BioEye-v0)
    from eye_gym.agents.rl.callbacks import BioEyeRunCallback
    from eye_gym.agents.rl.zoo import BioEyeExperimentManager
    from eye_gym.files import atomic_write

    t_start = time.time()
    ns = argparse.Namespace(algo="ppo", env=ENV_ID, seed=a.seed, log_folder=a.log_folder,
                            hyperparams=a.hyperparams, conf_file=a.conf_file, trained_agent="",
                            bc={k: v for k, v in vars(a).items() if k not in ("hyperparams",)})
    em = session.bc_manager = BioEyeExperimentManager(
        ns, "ppo", ENV_ID, a.log_folder, seed=a.seed, hyperparams=a.hyperparams,
        config=a.conf_file, verbose=0, device="cpu")
    run = Path(em.save_path)
    try:
        model, _ = em.setup_experiment()
        env_kwargs = dict(em.env_kwargs)
        if data is None:
            step = max(1, a.saccades // 20)

            def said(done: int, total: int, seconds: float) -> None:
                if done % step == 0 or done == total:
                    print(f"teacher {a.teacher}: {done}/{total} saccades, {seconds:.0f} s",
                          flush=True)

            print(f"playing {a.saccades} saccades of {a.teacher} on env_kwargs {env_kwargs}",
                  flush=True)
            data = bc.collect_teacher_data(a.teacher, a.saccades, env_kwargs, a.seed, said)
        elif data.info.get("env_kwargs") != env_kwargs:
            bp.error(f"argument --data: its env_kwargs {data.info.get('env_kwargs')} are not "
                     f"the training ones {env_kwargs}")
        data.save(run / "teacher_data.npz")
        print(f"teacher data: {len(data.obs)} steps of {data.n_episodes} saccades, mean J "
              f"{data.J.mean():.4f}; cloning {a.epochs} epochs", flush=True)

        def epoch_said(epoch: int, losses: dict[str, float]) -> None:
            print(f"epoch {epoch}/{a.epochs}: " + ", ".join(
                f"{k} {v:.5f}" for k, v in losses.items()), flush=True)

        vn = model.get_vec_normalize_env()
        mse0 = bc.action_mse(model, vn, data) if vn is not None else None
        try:
            result = bc.clone(model, data, epochs=a.epochs, batch_size=a.batch_size,
                              learning_rate=a.lr, value_coef=a.value_coef,
                              val_fraction=a.val_fraction, seed=a.seed, progress=epoch_said)
        except ValueError as e:
            bp.error(str(e))
    except BaseException:
        shutil.rmtree(run, ignore_errors=True)  # no model saved: a stub
        raise
    model.save(run / "rl_model_0_steps.zip")
    vn.save(str(run / "rl_model_vecnormalize_0_steps.pkl"))
    cb = BioEyeRunCallback(verbose=0)
    cb.init_callback(model)
    cb.run_dir = run
    meta = cb.metadata()
    meta["wall_time_s"] = round(time.time() - t_start, 1)
    meta["bc"] = {
        "teacher": data.info.get("teacher"), "n_saccades": data.n_episodes,
        "n_steps": int(len(data.obs)), "data_seed": data.info.get("seed"),
        "data_seconds": data.info.get("seconds"), "data_file": a.data,
        "teacher_mean_J": float(data.J.mean()),
        "teacher_plan_time_s_median": float(np.median(data.plan_time_s)),
        "action_mse_before": mse0, "epochs": a.epochs, "batch_size": a.batch_size,
        "learning_rate": a.lr, "value_coef": a.value_coef, "val_fraction": a.val_fraction,
        "dagger": False, **result.to_dict()}
    atomic_write(run / "metadata.json", json.dumps(meta, indent=2, default=str) + "\n")
    em_env = model.get_env()
    if em_env is not None:
        em_env.close()
    h = result.history
    print(f"action MSE {mse0:.5f} -> {h['train_action_mse'][-1]:.5f} (validation "
          f"{h['val_action_mse'][-1]:.5f}); value MSE {h['train_value_mse'][-1]:.5f} "
          f"(targets' variance {result.value_target_var:.4f})")
    print(f"wrote {run / 'rl_model_0_steps.zip'} + rl_model_vecnormalize_0_steps.pkl; "
          f"fine-tune with: python train.py --algo ppo --env {ENV_ID} -i "
          f"{run / 'rl_model_0_steps.zip'} -n <steps>")
    return run


def _zoo_tool(argv: list[str]) -> None:
    """``train.py zoo <tool> ...``: one of the zoo's scripts with BioEye-v0 registered (its
    ``record_video`` and ``plots`` have no ``--gym-packages``)."""
    import runpy

    if not argv or argv[0] not in ZOO_TOOLS:
        zp = argparse.ArgumentParser(prog="train.py zoo")
        zp.error(f"argument tool: choose from {', '.join(ZOO_TOOLS)}, got "
                 f"{argv[0] if argv else 'nothing'!r}")
    import eye_gym  # noqa: F401  (registers BioEye-v0)

    old_argv = sys.argv
    sys.argv = [f"rl_zoo3.{argv[0]}", *argv[1:]]
    try:
        runpy.run_module(f"rl_zoo3.{argv[0]}", run_name="__main__", alter_sys=True)
    finally:
        sys.argv = old_argv


def main(argv: list[str] | None = None) -> Path | None:
    """Run the command line; returns the run folder (None where there is none).

    A stop signal (Ctrl-C, SIGTERM, SIGHUP) during training ends it as Ctrl-C does in the zoo:
    the model trained so far is saved in the run folder. Then, or at a stop at any other time,
    one line says what was kept and the process exits with 128 + the signal number (130, 143,
    129), no traceback.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    session = _Session()
    with StopSignals() as stop:
        try:
            run = _dispatch(argv, session)
        except Stopped as e:
            _stopped(e.signum, None, argv, session)
        if stop.signum is not None:  # caught on the way: the zoo saved the model
            _stopped(stop.signum, run, argv, session)
    return run


class _Session:
    """What one command line built: the run's manager, for a stop signal's one line."""

    def __init__(self) -> None:
        self.zoo_run = None  # eye_gym.agents.rl.zoo.ZooRun of a training run
        self.bc_manager = None  # the manager of train.py bc

    @property
    def manager(self):
        return self.zoo_run.manager if self.zoo_run is not None else self.bc_manager


def _stopped(signum: int, run: Path | None, argv: list[str], session: _Session) -> None:
    """One line on what a stop signal left, then ``SystemExit(128 + signum)``."""
    e = Stopped(signum)
    em = session.manager
    if run is not None:
        kept = f"the model trained so far is saved in {run}"
    elif em is not None and em.optimize_hyperparameters:
        kept = "the trials that finished are in the Optuna study (its --storage, if given)"
    else:
        folder = Path(em.save_path) if em is not None else None
        if folder is not None and folder.is_dir():  # ZooRun keeps a folder with models only
            models = ", ".join(sorted(p.name for p in folder.glob("*.zip")))
            kept = f"the run folder {folder} keeps the models saved before the stop ({models})"
        elif argv[:1] in (["narx"], ["curves"], ["ship"], ["zoo"]):
            kept = f"train.py {argv[0]} did not finish"
        else:
            kept = "no model had been saved; nothing was kept"
    try:
        print(f"train.py: stopped by {e.signame}; {kept}", file=sys.stderr, flush=True)
    except OSError:  # SIGHUP: the terminal may be gone
        pass
    raise SystemExit(e.exit_status)


def _dispatch(argv: list[str], session: _Session) -> Path | None:
    """A subcommand, or a zoo training run."""
    if argv and argv[0] == "narx":
        try:
            from eye_gym.models import narx_train
        except ImportError as e:
            raise SystemExit(f"eye_gym.models.narx_train is not available ({e}); the NARX "
                             "training module must be installed to regenerate its weights") from e
        narx_train.main(argv[1:])
        return None
    if argv and argv[0] == "curves":
        return _curves(argv[1:])
    if argv and argv[0] == "ship":
        return _ship(argv[1:])
    if argv and argv[0] == "bc":
        return _bc(argv[1:], session)
    if argv and argv[0] == "zoo":
        _zoo_tool(argv[1:])
        return None
    args = prepare(argv)
    del args.n_envs  # this command line's own flag (now in hyperparams): args.yml keeps the zoo's
    from eye_gym.agents.rl.zoo import MissingStatsError, ZooRun

    session.zoo_run = ZooRun(args)
    # the run's records (metadata.json's command) name this command line, as the zoo's do its
    old_argv, sys.argv = sys.argv, [PROG, *argv]
    try:
        return session.zoo_run.run()
    except MissingStatsError as e:
        build_parser().error(str(e))
    finally:
        sys.argv = old_argv
