"""Train the RL agents of eye_gym with rl-baselines3-zoo, and regenerate the NARX model.

Training is the zoo's own ``ExperimentManager`` (its flags, ``logs/<algo>/BioEye-v0_<N>/``
layout, ``-optimize`` with Optuna, ``enjoy``, ``record_video`` and ``plots``); this script checks
the arguments first (one argparse-style line and exit 2 for a bad one, before any run folder
exists), reads ``hyperparams/<algo>.yml`` of this repository, adds ``--n-envs`` and
``--vec-env batched`` and resumes a checkpoint with its own VecNormalize statistics::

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
import functools
import inspect
import json
import os
import re
import shutil
import signal
import sys
import zipfile
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")  # shared CPUs; set before torch is imported

if __name__ == "__main__":  # a stop signal during the import below (~1 s), before main()
    def _stopped_early(signum: int, frame) -> None:  # takes over: nothing is written yet
        print(f"train.py: stopped by {signal.Signals(signum).name}; nothing was written",
              file=sys.stderr)
        raise SystemExit(128 + signum)

    for _s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_s, _stopped_early)

from eye_gym.cli import Stopped, StopSignals, check_dangling, writable_folder  # noqa: E402

ROOT = Path(__file__).resolve().parent
HYPERPARAMS_DIR = ROOT / "hyperparams"
ENV_ID = "BioEye-v0"
ALGOS = ("ppo", "sac")
BATCHED_WRAPPER = "eye_gym.agents.rl.vec_env.batched"


# --- argument checks (before the zoo creates a run folder) -------------------------------------

def check_writable(log: Path, error) -> None:
    """Create the run folder ``log`` and check it can be written, else ``error(...)`` (the
    parser's one-line exit 2); a symlink on the way is followed, one to nowhere is an error
    (see :func:`eye_gym.cli.writable_folder`)."""
    try:
        writable_folder(log, "argument -f/--log-folder")
    except ValueError as e:
        error(str(e))


def _check_parser() -> argparse.ArgumentParser:
    """The flags this script checks or adds; everything else goes to the zoo's parser."""
    p = argparse.ArgumentParser(prog="train.py", add_help=False)
    p.add_argument("--algo", default="ppo", choices=ALGOS)
    p.add_argument("--env", default=ENV_ID)
    p.add_argument("-n", "--n-timesteps", type=int, default=None)
    p.add_argument("--n-envs", type=int, default=None)
    p.add_argument("--vec-env", default="dummy", choices=["dummy", "subproc", "batched"])
    p.add_argument("--env-kwargs", nargs="+", default=None)
    p.add_argument("--eval-env-kwargs", nargs="+", default=None)
    p.add_argument("-params", "--hyperparams", nargs="+", default=None)
    p.add_argument("-f", "--log-folder", default="logs")
    p.add_argument("-i", "--trained-agent", default="")
    p.add_argument("-conf", "--conf-file", default=None)
    return p


def env_arguments(env_id: str = ENV_ID) -> list[str]:
    """The keyword arguments of ``env_id``'s env class (for BioEyePlan-v0 its own and, passed
    on, every :class:`eye_gym.envs.BioEyeEnv` argument)."""
    import gymnasium as gym
    from gymnasium.envs.registration import load_env_creator

    import eye_gym  # noqa: F401  (registers the envs)
    from eye_gym.envs.bioeye import BioEyeEnv

    cls = load_env_creator(gym.spec(env_id).entry_point)
    params = inspect.signature(cls).parameters.values()
    names = [p.name for p in params if p.kind is not inspect.Parameter.VAR_KEYWORD]
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        names += [k for k in inspect.signature(BioEyeEnv).parameters if k not in names]
    return names


def parse_kwargs(items: list[str], flag: str, error, env_id: str = ENV_ID) -> dict[str, Any]:
    """``key:value`` items as the zoo reads them (the value is a Python expression), each key
    checked against ``env_id``'s arguments (:func:`env_arguments`) and the whole set by
    building the env, so a bad one is one line from ``error``."""
    import gymnasium as gym

    try:
        allowed = env_arguments(env_id)
    except gym.error.Error as e:
        error(f"argument --env: {e}")
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition(":")
        if not sep or not key:
            error(f"argument {flag}: expected key:value, got {item!r}")
        if key not in allowed:
            error(f"argument {flag}: unknown env argument {key!r}; allowed: "
                  f"{', '.join(allowed)}")
        try:
            out[key] = eval(value, {"__builtins__": {}}, {})  # the zoo's StoreDict eval
        except Exception:
            error(f"argument {flag}: value of {key!r} must be a Python literal "
                  f"(quote strings: {key}:'text'), got {value!r}")
    try:
        gym.make(env_id, disable_env_checker=True, **out).close()
    except (TypeError, ValueError) as e:
        error(f"argument {flag}: {e}")
    return out


def model_algo(path: Path) -> str | None:
    """The algorithm (``"ppo"``, ``"sac"``, ...) of an SB3 model zip, from its ``data`` entry."""
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
    except (OSError, KeyError, zipfile.BadZipFile, json.JSONDecodeError, UnicodeDecodeError):
        return None
    module = str(data.get("policy_class", {}).get("__module__", ""))
    parts = module.split(".")
    if len(parts) > 2 and parts[0] == "stable_baselines3" and parts[1] != "common":
        return parts[1]
    # PPO's MlpPolicy lives in stable_baselines3.common: tell the algorithms by their fields
    if "clip_range" in data and "n_epochs" in data:
        return "ppo"
    if "target_entropy" in data:
        return "sac"
    return None


def read_conf(conf: Path, error) -> dict[str, Any]:
    """A zoo hyperparameter yml as {env id: its entry}; a file that cannot be read is one
    ``error`` line."""
    from eye_gym.agents.rl import read_zoo_config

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

    import eye_gym  # noqa: F401  (registers the envs)

    if env_id not in entries:
        error(f"argument --env: {env_id!r} is not an env of {conf} (--algo {algo}); supported: "
              f"{', '.join(entries) or 'none'}")
    try:
        gym.spec(env_id)
    except gym.error.Error as e:
        error(f"argument --env: {env_id!r} has an entry in {conf} but is not a registered "
              f"Gymnasium env ({e})")


def model_space_shapes(path: Path) -> tuple[tuple[int, ...], tuple[int, ...]] | None:
    """(observation shape, action shape) recorded in an SB3 model zip's ``data`` entry, or
    None where it does not say."""
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
        obs, act = (tuple(int(n) for n in data[k]["_shape"])  # a JSON list of ints
                    for k in ("observation_space", "action_space"))
        return obs, act
    except (OSError, KeyError, TypeError, ValueError, zipfile.BadZipFile,
            UnicodeDecodeError):
        return None


def check_model_spaces(path: Path, env_id: str, entries: dict, env_kwargs: dict,
                       error) -> None:
    """A model continued with ``-i`` must have the observation and action spaces of
    ``env_id`` built as the zoo will build it (the yml entry's ``env_kwargs`` updated by
    ``--env-kwargs``): a ``ppo-plan`` model, trained on BioEyePlan-v0's (4,) observations,
    cannot continue on BioEye-v0's (21,). Else one ``error`` line, naming the envs of
    ``entries`` whose spaces it has."""
    import gymnasium as gym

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


def latest_checkpoint(run_dir: Path) -> Path:
    """Newest checkpoint of a run that was written completely: a valid zip and, when the run
    normalises, its VecNormalize file (saved after the zip).

    Raises:
        ValueError: no complete checkpoint and no final model.
    """
    normalizes = any(run_dir.glob("rl_model_vecnormalize_*_steps.pkl"))
    ckpts = sorted(run_dir.glob("rl_model_*_steps.zip"), key=lambda f: int(f.stem.split("_")[-2]))
    for c in reversed(ckpts):
        vn = c.with_name(c.name.replace("rl_model_", "rl_model_vecnormalize_", 1)).with_suffix(
            ".pkl")
        if zipfile.is_zipfile(c) and (not normalizes or vn.is_file()):
            return c
    from eye_gym.agents.rl import run_env_id

    final = run_dir / f"{run_env_id(run_dir)}.zip"
    if final.is_file():
        return final
    raise ValueError(f"no complete checkpoint in {run_dir}")


def _set_option(argv: list[str], flags: tuple[str, ...], value: str | None,
                drop: bool = False) -> list[str]:
    """``argv`` with the value of an option replaced (or the option dropped)."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] in flags:
            i += 2
            continue
        out.append(argv[i])
        i += 1
    return out if drop or value is None else out + [flags[0], value]


def _add_params(argv: list[str], params: list[str]) -> list[str]:
    """Append ``key:value`` items to the (single) ``-params`` option of ``argv``."""
    for i, a in enumerate(argv):
        if a in ("-params", "--hyperparams"):
            j = i + 1
            while j < len(argv) and not argv[j].startswith("-"):
                j += 1
            return argv[:j] + params + argv[j:]
    return argv + ["-params", *params]


def prepare(argv: list[str]) -> list[str]:
    """Check the arguments and translate this script's own flags into the zoo's.

    Raises:
        SystemExit: (2) with one argparse-style line for a bad argument.
    """
    p = _check_parser()
    a, _ = p.parse_known_args(argv)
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
    env_kwargs: dict[str, Any] = {}
    for flag, items in (("--env-kwargs", a.env_kwargs), ("--eval-env-kwargs", a.eval_env_kwargs)):
        if items:
            kw = parse_kwargs(items, flag, p.error, a.env)
            env_kwargs = kw if flag == "--env-kwargs" else env_kwargs
    check_writable(Path(a.log_folder) / a.algo, p.error)
    if a.trained_agent:
        ta = Path(a.trained_agent)
        if ta.is_dir():
            try:
                ta = latest_checkpoint(ta)
            except ValueError as e:
                p.error(f"argument -i/--trained-agent: {e}")
            argv = _set_option(argv, ("-i", "--trained-agent"), str(ta))
        if not ta.is_file() or not zipfile.is_zipfile(ta):
            p.error(f"argument -i/--trained-agent: {ta} is not a saved model (.zip)")
        held = model_algo(ta)
        if held != a.algo:
            p.error(f"argument -i/--trained-agent: {ta} holds a {held or 'unknown'} model, "
                    f"not {a.algo} (--algo)")
        check_model_spaces(ta, a.env, entries, env_kwargs, p.error)
    argv = _set_option(argv, ("-conf", "--conf-file"), str(conf))
    argv = _set_option(_set_option(argv, ("--algo",), a.algo), ("--env",), a.env)
    params = []
    if a.n_envs is not None:
        argv = _set_option(argv, ("--n-envs",), None, drop=True)
        params.append(f"n_envs:{a.n_envs}")
    if a.vec_env == "batched":
        argv = _set_option(argv, ("--vec-env",), "dummy")
        params.append(f"vec_env_wrapper:'{BATCHED_WRAPPER}'")
    return _add_params(argv, params) if params else argv


# --- the zoo, subclassed where our layout needs it --------------------------------------------

class MissingStatsError(ValueError):
    """``-i`` names a model whose VecNormalize statistics cannot be found while the run
    normalises observations."""


@functools.lru_cache(maxsize=1)
def _manager_class():
    from rl_zoo3.exp_manager import ExperimentManager

    class BioEyeExperimentManager(ExperimentManager):
        """The zoo's ExperimentManager; ``-i`` from a checkpoint uses that checkpoint's own
        VecNormalize statistics and replay buffer (``rl_model_vecnormalize_<N>_steps.pkl``,
        ``rl_model_replay_buffer_<N>_steps.pkl``) where the zoo would take the run's final
        ones from ``<run>/BioEye-v0/``."""

        last: BioEyeExperimentManager | None = None

        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            type(self).last = self
            if not self.optimize_hyperparameters:
                self._claim_run_folder()

        def _claim_run_folder(self) -> None:
            """Create the run folder now, taking the next free ``<env>_<N>``: the zoo only
            picks N (the highest existing one + 1) here and creates the folder later, so two
            runs started in the same second into one ``-f`` would share a folder. ``mkdir``
            without ``exist_ok`` is atomic, so each run gets its own."""
            name = Path(self.save_path).name
            m = re.fullmatch(rf"{re.escape(str(self.env_name))}_(\d+)", name)
            if m is None:  # --uuid names are unique already
                return
            log_path = Path(self.log_path)
            log_path.mkdir(parents=True, exist_ok=True)
            n = int(m.group(1))
            while True:
                path = log_path / f"{self.env_name}_{n}"
                try:
                    path.mkdir()
                    break
                except FileExistsError:
                    n += 1
            self.save_path = str(path)
            self.params_path = f"{self.save_path}/{self.env_name}"

        def _own(self, kind: str) -> Path | None:
            ta = Path(self.trained_agent) if self.trained_agent else None
            if ta is None or not (ta.stem.startswith("rl_model_") and
                                  ta.stem.endswith("_steps")):
                return None
            own = ta.with_name(ta.stem.replace("rl_model_", f"rl_model_{kind}_", 1) + ".pkl")
            return own if own.is_file() else None

        def _trained_stats(self) -> Path | None:
            """The VecNormalize statistics saved with the ``-i`` model: a checkpoint's own
            (``rl_model_vecnormalize_<N>_steps.pkl``), ``best_vecnormalize.pkl`` beside
            ``best_model.zip``, ``vecnormalize.pkl`` beside a shipped agent's ``model.zip``
            (``train.py ship``), or the zoo's ``<run>/BioEye-v0/vecnormalize.pkl``."""
            if not self.trained_agent:
                return None
            ta = Path(self.trained_agent)
            best = ta.with_name("best_vecnormalize.pkl") if ta.name == "best_model.zip" else None
            for path in (self._own("vecnormalize"), best, ta.parent / "vecnormalize.pkl",
                         ta.parent / str(self.env_name) / "vecnormalize.pkl"):
                if path is not None and path.is_file():
                    return path
            return None

        def _maybe_normalize(self, env, eval_env: bool):
            own = self._trained_stats()
            if own is None:
                if self.trained_agent and self.normalize:
                    # the zoo would start from fresh statistics: every input the model knew
                    # would be rescaled (the v1 ppo-noise run started that way, J 1.0 -> 1.7)
                    raise MissingStatsError(
                        f"argument -i/--trained-agent: no VecNormalize statistics found for "
                        f"{self.trained_agent} (looked for the checkpoint's own, "
                        "best_vecnormalize.pkl, vecnormalize.pkl and "
                        f"{self.env_name}/vecnormalize.pkl beside it); put the statistics it "
                        "was trained with there, or pass -params normalize:False if it was "
                        "trained without normalisation")
                return super()._maybe_normalize(env, eval_env)
            from stable_baselines3.common.vec_env import VecNormalize

            print(f"Loading the trained agent's VecNormalize stats {own}")
            env = VecNormalize.load(str(own), env)
            if eval_env:
                env.training, env.norm_reward = False, False
            return env

        def _load_pretrained_agent(self, hyperparams, env):
            model = super()._load_pretrained_agent(hyperparams, env)
            own = self._own("replay_buffer")
            if own is not None and hasattr(model, "load_replay_buffer"):
                print(f"Loading the checkpoint's replay buffer {own}")
                model.load_replay_buffer(str(own))
            return model

    return BioEyeExperimentManager


def run_zoo(argv: list[str]) -> Path | None:
    """``rl_zoo3.train`` on ``argv`` with :func:`_manager_class`'s manager; returns the run
    folder (None for ``-optimize``). A run that fails leaves no stub folder behind."""
    import rl_zoo3.train as zoo_train

    import eye_gym  # noqa: F401  (registers BioEye-v0)

    manager = _manager_class()
    manager.last = None
    plain = zoo_train.ExperimentManager
    zoo_train.ExperimentManager = manager  # the zoo's train() builds it by this name
    old_argv = sys.argv
    sys.argv = ["train.py", *argv]
    try:
        zoo_train.train()
    except BaseException as e:
        em = manager.last
        if em is not None and Path(em.save_path).is_dir() and \
                not any(Path(em.save_path).glob("*.zip")):
            shutil.rmtree(em.save_path, ignore_errors=True)  # no model saved: a stub
        if isinstance(e, MissingStatsError):
            _check_parser().error(str(e))
        raise
    finally:
        sys.argv = old_argv
        zoo_train.ExperimentManager = plain
    em = manager.last
    if em is None or em.optimize_hyperparameters:
        return None
    return Path(em.save_path)


def zoo_hyperparams(algo: str, overrides: dict | None = None) -> dict[str, Any]:
    """The algorithm keyword arguments (policy included) that the zoo builds from
    ``hyperparams/<algo>.yml`` with ``overrides``: used by the benchmarks."""
    import tempfile

    import eye_gym  # noqa: F401  (registers BioEye-v0)

    manager = _manager_class()
    with tempfile.TemporaryDirectory() as tmp:
        em = manager(argparse.Namespace(), algo, ENV_ID, tmp, hyperparams=overrides,
                     config=str(HYPERPARAMS_DIR / f"{algo}.yml"), verbose=0)
        hp, _ = em.read_hyperparameters()
        kwargs, *_ = em._preprocess_hyperparams(hp)
    return kwargs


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
    from eye_gym.evaluation import run_set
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


def _bc(argv: list[str]) -> Path:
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
                    help="overrides of ppo.yml's BioEye-v0 entries, as for training "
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
    from eye_gym.evaluation import atomic_write

    t_start = time.time()
    ns = argparse.Namespace(algo="ppo", env=ENV_ID, seed=a.seed, log_folder=a.log_folder,
                            hyperparams=a.hyperparams, conf_file=a.conf_file, trained_agent="",
                            bc={k: v for k, v in vars(a).items() if k not in ("hyperparams",)})
    em = _manager_class()(ns, "ppo", ENV_ID, a.log_folder, seed=a.seed,
                          hyperparams=a.hyperparams, config=a.conf_file, verbose=0,
                          device="cpu")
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


ZOO_TOOLS = ("enjoy", "record_video", "record_training", "plots.plot_train",
             "plots.all_plots", "plots.plot_from_file")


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
    with StopSignals() as stop:
        try:
            run = _dispatch(argv)
        except Stopped as e:
            _stopped(e.signum, None, argv)
        if stop.signum is not None:  # caught on the way: the zoo saved the model
            _stopped(stop.signum, run, argv)
    return run


def _stopped(signum: int, run: Path | None, argv: list[str]) -> None:
    """One line on what a stop signal left, then ``SystemExit(128 + signum)``."""
    e = Stopped(signum)
    em = _manager_class().last if _manager_class.cache_info().currsize else None
    if run is not None:
        kept = f"the model trained so far is saved in {run}"
    elif em is not None and em.optimize_hyperparameters:
        kept = "the trials that finished are in the Optuna study (its --storage, if given)"
    else:
        folder = Path(em.save_path) if em is not None else None
        if folder is not None and folder.is_dir():  # run_zoo keeps a folder with models only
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


def _dispatch(argv: list[str]) -> Path | None:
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
        return _bc(argv[1:])
    if argv and argv[0] == "zoo":
        _zoo_tool(argv[1:])
        return None
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
    return run_zoo(prepare(argv))


if __name__ == "__main__":
    main()
