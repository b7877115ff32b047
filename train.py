"""Train the RL agents that eye_gym ships (PPO, SAC with Stable-Baselines3) and regenerate the
NARX model: one script for every trained artefact of the package.

Zoo-style CLI (rl-baselines3-zoo's flags and ``logs/<algo>/<env>_<N>/`` layout)::

    python train.py --algo ppo --env BioEye-v0 -n 300000 --seed 0 -tb logs/tb -P
    python train.py --algo sac -n 60000 --seed 1 --eval-freq 5000 --save-freq 5000
    python train.py --algo ppo -i logs/ppo/BioEye-v0_1 --resume      # after a kill
    python train.py --algo ppo -params n_steps:128 learning_rate:1e-4 --env-kwargs beta:0.005
    python train.py ship --algo ppo logs/ppo/BioEye-v0_1              # -> eye_gym/data/agents
    python train.py narx [narx_train options]                         # NARX data + weights
    python train.py curves logs/ppo/BioEye-v0_{1,2,3} logs/sac/BioEye-v0_{1,2,3}  # figure

A run folder holds ``BioEye-v0.zip`` (final), ``best_model.zip`` + ``best_vecnormalize.pkl``,
checkpoints ``rl_model_<steps>_steps.zip`` with their ``rl_model_vecnormalize_*`` (and, for SAC,
the latest ``rl_model_replay_buffer_*``), ``vecnormalize.pkl``, ``evaluations.npz`` (the
EvalCallback on the fixed 24-target zero-initial set), ``<i>.monitor.csv``, ``config.yml``,
``args.yml``, ``command.txt``, ``progress.json`` and ``metadata.json``.

``-i`` continues from a saved agent (zip or run folder: its latest complete checkpoint),
restoring VecNormalize and the SAC replay buffer; ``-n`` steps more, or with ``--resume`` up
to ``-n`` in total (the default ``-n`` then being the loaded run's budget), so a killed run
loses at most one checkpoint interval.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import shlex
import sys
import time
import zipfile
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")  # shared CPUs; set before torch is imported

import yaml

ROOT = Path(__file__).resolve().parent
HYPERPARAMS_DIR = ROOT / "hyperparams"
ENV_ID = "BioEye-v0"
INFO_KEYWORDS = ("gaze_error_deg", "saccade_end_ms", "is_success")


# --- zoo-style parsing ------------------------------------------------------------------------

def _literal(value: str) -> Any:
    """A ``key:value`` value: a Python literal if it parses as one, else the string."""
    try:
        return ast.literal_eval(value)
    except (ValueError, SyntaxError):
        return value


class StoreDict(argparse.Action):
    """``key:value key2:value2`` -> dict (the zoo's StoreDict)."""

    def __call__(self, parser, namespace, values, option_string=None):
        out = {}
        for item in values:
            if ":" not in item:
                raise argparse.ArgumentError(self, f"expected key:value, got {item!r}")
            k, v = item.split(":", 1)
            out[k] = _literal(v)
        setattr(namespace, self.dest, out)


def _eval_expr(expr: str) -> Any:
    """Evaluate a zoo hyperparameter string such as ``"dict(net_arch=[64, 64])"``."""
    import torch.nn as nn

    return eval(expr, {"__builtins__": {}}, {"dict": dict, "nn": nn, "list": list,
                                            "True": True, "False": False, "None": None})


def _schedule(value: Any):
    """``"lin_3e-4"`` -> linear decay from 3e-4 to 0 (zoo syntax); numbers pass through."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])
        return lambda progress_remaining: progress_remaining * start
    return float(value) if isinstance(value, str) else value


def load_hyperparams(algo: str, env_id: str, overrides: dict | None = None,
                     path: Path | None = None) -> dict:
    """The env's entry of ``hyperparams/<algo>.yml`` with ``-params`` overrides applied."""
    path = HYPERPARAMS_DIR / f"{algo}.yml" if path is None else path
    with open(path) as f:
        table = yaml.safe_load(f)
    if env_id not in table:
        raise ValueError(f"no hyperparameters for {env_id} in {path}; keys: {sorted(table)}")
    hp = dict(table[env_id])
    hp.update(overrides or {})
    return hp


def split_hyperparams(hp: dict) -> tuple[dict, dict]:
    """(run settings: n_envs, n_timesteps, policy, normalize, env_wrapper; algo kwargs)."""
    hp = dict(hp)
    run = {"n_envs": int(hp.pop("n_envs", 1)),
           "n_timesteps": int(float(hp.pop("n_timesteps", 1e5))),
           "policy": hp.pop("policy", "MlpPolicy"), "normalize": hp.pop("normalize", False),
           "normalize_kwargs": hp.pop("normalize_kwargs", {}),
           "env_wrapper": hp.pop("env_wrapper", None)}
    for k in ("frame_stack", "callback", "n_eval_envs"):  # zoo keys we do not use
        hp.pop(k, None)
    if isinstance(run["normalize"], str):
        run["normalize_kwargs"] = dict(_eval_expr(run["normalize"]), **run["normalize_kwargs"])
        run["normalize"] = True
    if "policy_kwargs" in hp and isinstance(hp["policy_kwargs"], str):
        hp["policy_kwargs"] = _eval_expr(hp["policy_kwargs"])
    for k in ("learning_rate", "clip_range"):
        if k in hp:
            hp[k] = _schedule(hp[k])
    for k in ("buffer_size", "batch_size", "n_steps", "n_epochs", "learning_starts",
              "gradient_steps"):
        if k in hp and isinstance(hp[k], float):
            hp[k] = int(hp[k])
    if isinstance(hp.get("train_freq"), list):
        hp["train_freq"] = tuple(hp["train_freq"])
    return run, hp


TRAINING_ONLY_WRAPPERS = ("PotentialShaping",)  # reward shaping: never in evaluation


def wrapper_from_spec(spec: Any, gamma: float, evaluation: bool = False):
    """The zoo's ``env_wrapper`` (a dotted name, or ``{name: kwargs}``, or a list of them) as a
    single callable; ``agents.rl.PotentialShaping`` gets the algorithm's gamma by default and
    is left out when ``evaluation`` (the evaluation scores the exact cost), while action
    re-parametrisations (``agents.rl.DeltaAction``) apply to both."""
    if spec is None:
        return None
    import importlib

    specs = spec if isinstance(spec, list) else [spec]
    chain = []
    for s in specs:
        name, kwargs = (next(iter(s.items())) if isinstance(s, dict) else (s, {}))
        mod, _, cls = str(name).rpartition(".")
        if evaluation and cls in TRAINING_ONLY_WRAPPERS:
            continue
        wcls = getattr(importlib.import_module(mod), cls)
        kwargs = dict(kwargs or {})
        if cls == "PotentialShaping":
            kwargs.setdefault("gamma", gamma)
        chain.append((wcls, kwargs))
    if not chain:
        return None

    def wrap(env):
        for wcls, kw in chain:
            env = wcls(env, **kw)
        return env

    return wrap


def wrapper_metadata(spec: Any) -> dict:
    """What the loader must know of the wrappers: the DeltaAction scale, the shaping used."""
    out: dict = {"env_wrapper": spec, "delta_action_scale": None, "reward_shaping": None}
    for s in (spec if isinstance(spec, list) else [spec] if spec else []):
        name, kwargs = (next(iter(s.items())) if isinstance(s, dict) else (s, {}))
        cls = str(name).rpartition(".")[2]
        if cls == "DeltaAction":
            out["delta_action_scale"] = float((kwargs or {}).get("scale", 1.0))
        elif cls == "PotentialShaping":
            out["reward_shaping"] = {"type": "potential", **(kwargs or {})}
    return out


# --- run folder -------------------------------------------------------------------------------

def next_run_dir(log_folder: Path, algo: str, env_id: str) -> Path:
    base = log_folder / algo
    base.mkdir(parents=True, exist_ok=True)
    ids = [int(p.name.rsplit("_", 1)[1]) for p in base.glob(f"{env_id}_*")
           if p.name.rsplit("_", 1)[1].isdigit()]
    run = base / f"{env_id}_{max(ids, default=0) + 1}"
    run.mkdir()
    return run


def latest_checkpoint(run_dir: Path) -> Path:
    """Newest checkpoint of a run that was written completely: a valid zip and, when the run
    normalises, its VecNormalize file (saved last by SB3's CheckpointCallback)."""
    normalizes = any(run_dir.glob("rl_model_vecnormalize_*_steps.pkl"))
    ckpts = sorted(run_dir.glob("rl_model_*_steps.zip"), key=lambda f: int(f.stem.split("_")[-2]))
    for c in reversed(ckpts):
        vn = c.with_name(c.name.replace("rl_model_", "rl_model_vecnormalize_", 1)).with_suffix(
            ".pkl")
        if zipfile.is_zipfile(c) and (not normalizes or vn.is_file()):
            return c
    final = run_dir / f"{ENV_ID}.zip"
    if final.is_file():
        return final
    raise ValueError(f"no complete checkpoint in {run_dir}")


def _companions(model_path: Path) -> tuple[Path | None, Path | None]:
    """(VecNormalize, replay buffer) saved with a model zip by this script."""
    d, stem = model_path.parent, model_path.stem
    if stem.startswith("rl_model_") and stem.endswith("_steps"):
        vn = d / (stem.replace("rl_model_", "rl_model_vecnormalize_", 1) + ".pkl")
        rb = d / (stem.replace("rl_model_", "rl_model_replay_buffer_", 1) + ".pkl")
    elif stem == "best_model":
        vn, rb = d / "best_vecnormalize.pkl", d / "replay_buffer.pkl"
    else:
        vn, rb = d / "vecnormalize.pkl", d / "replay_buffer.pkl"
    return (vn if vn.is_file() else None), (rb if rb.is_file() else None)


# --- training ---------------------------------------------------------------------------------

def make_envs(env_id: str, n_envs: int, seed: int, env_kwargs: dict, run_dir: Path | None,
              vec_env: str, wrapper_spec, normalize: bool, normalize_kwargs: dict, gamma: float):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    import eye_gym  # noqa: F401  (registers BioEye-v0)
    from agents.rl import GoalCycleWrapper

    cls = {"dummy": DummyVecEnv, "subproc": SubprocVecEnv}[vec_env]
    eval_wrap = wrapper_from_spec(wrapper_spec, gamma, evaluation=True)

    def eval_wrapper(env):
        env = GoalCycleWrapper(env)
        return eval_wrap(env) if eval_wrap else env

    env = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs,
                       monitor_dir=str(run_dir) if run_dir else None,
                       wrapper_class=wrapper_from_spec(wrapper_spec, gamma),
                       vec_env_cls=cls, monitor_kwargs={"info_keywords": INFO_KEYWORDS})
    # evaluation: the exact cost (no shaping), the fixed 24-target zero-initial set, in order
    eval_env = make_vec_env(env_id, n_envs=1, seed=seed + 10_000, env_kwargs=env_kwargs,
                            wrapper_class=eval_wrapper, vec_env_cls=DummyVecEnv)
    if normalize:
        nk = dict(normalize_kwargs)
        nk.setdefault("gamma", gamma)
        env = VecNormalize(env, **nk)
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False,
                                **{k: v for k, v in nk.items() if k in ("clip_obs", "epsilon")})
    return env, eval_env


def plant_digest(env_kwargs: dict) -> tuple[str, dict]:
    from eye_gym.envs.bioeye import BioEyeEnv

    e = BioEyeEnv(**env_kwargs)
    return e.plant.params.digest(), e.cost.to_dict()


def train(args: argparse.Namespace, argv: list[str]) -> Path:
    import torch

    torch.set_num_threads(1)
    import stable_baselines3 as sb3
    from stable_baselines3.common.callbacks import CallbackList, EvalCallback
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    import eye_gym
    from agents.callbacks import (
        CostTermsCallback,
        LatestReplayCheckpoint,
        ProgressRecordCallback,
        SaveVecNormalizeCallback,
    )
    from agents.rl import algo_class

    t0 = time.time()
    algo = args.algo
    cls = algo_class(algo)
    loaded_cfg: dict = {}
    trained = None
    if args.trained_agent:
        trained = Path(args.trained_agent)
        if trained.is_dir():
            trained = latest_checkpoint(trained)
        if not zipfile.is_zipfile(trained):
            raise ValueError(f"--trained-agent {trained} is not a saved model (.zip)")
        cfg_path = trained.parent / "config.yml"
        if cfg_path.is_file():
            loaded_cfg = yaml.safe_load(cfg_path.read_text()) or {}
    hp_over = dict(loaded_cfg.get("hyperparams_overrides", {}))
    hp_over.update(args.hyperparams or {})
    hp = load_hyperparams(algo, args.env, hp_over,
                          Path(args.hyperparams_file) if args.hyperparams_file else None)
    run, algo_kwargs = split_hyperparams(hp)
    if args.n_envs is not None:
        run["n_envs"] = int(args.n_envs)
    n_timesteps = int(args.n_timesteps) if args.n_timesteps is not None else int(
        loaded_cfg.get("n_timesteps", run["n_timesteps"]))
    seed = int(args.seed) if args.seed is not None else int(loaded_cfg.get("seed", 0))
    env_kwargs = dict(loaded_cfg.get("env_kwargs", {}))
    env_kwargs.update(args.env_kwargs or {})
    gamma = float(algo_kwargs.get("gamma", 0.99))
    set_random_seed(seed)

    run_dir = next_run_dir(Path(args.log_folder), algo, args.env)
    command = "python train.py " + " ".join(shlex.quote(a) for a in argv)
    (run_dir / "command.txt").write_text(command + "\n")
    config = {"algo": algo, "env": args.env, "seed": seed, "n_timesteps": n_timesteps,
              "n_envs": run["n_envs"], "env_kwargs": env_kwargs, "hyperparams": hp,
              "hyperparams_overrides": hp_over, "vec_env": args.vec_env,
              "trained_agent": str(trained) if trained else None}
    (run_dir / "config.yml").write_text(yaml.safe_dump(config, sort_keys=False))
    (run_dir / "args.yml").write_text(yaml.safe_dump(
        {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}))

    env, eval_env = make_envs(args.env, run["n_envs"], seed, env_kwargs, run_dir, args.vec_env,
                              run["env_wrapper"], run["normalize"],
                              run["normalize_kwargs"], gamma)
    tb = args.tensorboard_log or None
    if trained is not None:
        vn_path, rb_path = _companions(trained)
        if isinstance(env, VecNormalize):
            if vn_path is None:
                raise ValueError(f"no VecNormalize statistics saved with {trained}")
            env = VecNormalize.load(str(vn_path), env.venv)
            env.training = True
        # -params given now apply to the continued model (the zoo does the same); the network
        # (policy_kwargs) is fixed by the saved weights
        new_kwargs = split_hyperparams(args.hyperparams or {})[1]
        new_kwargs.pop("policy_kwargs", None)
        model = cls.load(trained, env=env, tensorboard_log=tb, device="cpu", seed=seed,
                         **new_kwargs)
        if rb_path is not None and hasattr(model, "load_replay_buffer"):
            model.load_replay_buffer(str(rb_path))
        if args.resume:
            n_timesteps = max(0, n_timesteps - int(model.num_timesteps))
        print(f"continuing {trained} at {model.num_timesteps} steps for {n_timesteps} more"
              + (f" (replay buffer {rb_path.name})" if rb_path else ""))
    else:
        model = cls(run["policy"], env, seed=seed, tensorboard_log=tb, device="cpu",
                    verbose=args.verbose, **algo_kwargs)

    n_envs = run["n_envs"]
    callbacks = [CostTermsCallback(), ProgressRecordCallback(run_dir / "progress.json",
                                                             max(1, 2000 // n_envs), t0)]
    if args.save_freq > 0:
        callbacks.append(LatestReplayCheckpoint(max(args.save_freq // n_envs, 1), str(run_dir),
                                                name_prefix="rl_model",
                                                save_replay_buffer=args.save_replay_buffer,
                                                save_vecnormalize=True))
    if args.eval_freq > 0:
        callbacks.append(EvalCallback(
            eval_env, n_eval_episodes=args.eval_episodes,
            eval_freq=max(args.eval_freq // n_envs, 1),
            log_path=str(run_dir), best_model_save_path=str(run_dir), deterministic=True,
            callback_on_new_best=SaveVecNormalizeCallback(run_dir), verbose=args.verbose))
    model.learn(n_timesteps, callback=CallbackList(callbacks), progress_bar=args.progress,
                reset_num_timesteps=trained is None, tb_log_name=f"{algo}_{run_dir.name}")

    model.save(run_dir / f"{args.env}.zip")
    vn = model.get_vec_normalize_env()
    if vn is not None:
        vn.save(str(run_dir / "vecnormalize.pkl"))
    if args.save_replay_buffer and hasattr(model, "save_replay_buffer"):
        model.save_replay_buffer(str(run_dir / "replay_buffer.pkl"))
    digest, cost = plant_digest(env_kwargs)
    best = run_dir / "best_model.json"
    meta = {"algo": algo, "env": args.env, "command": command, "seed": seed,
            "num_timesteps": int(model.num_timesteps), "wall_time_s": round(time.time() - t0, 1),
            "n_envs": n_envs, "hyperparams": {k: str(v) for k, v in hp.items()},
            "env_kwargs": env_kwargs, "eye_gym_version": eye_gym.__version__,
            "stable_baselines3_version": sb3.__version__, "torch_version": torch.__version__,
            "cost_params": cost, "plant_digest": digest, **wrapper_metadata(run["env_wrapper"]),
            "best": json.loads(best.read_text()) if best.is_file() else None,
            "continued_from": str(trained) if trained else None,
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    (run_dir / "metadata.json").write_text(json.dumps(meta, indent=2) + "\n")
    env.close()
    eval_env.close()
    print(f"saved {run_dir} ({meta['num_timesteps']} steps, {meta['wall_time_s']} s)")
    return run_dir


# --- CLI --------------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=["ppo", "sac"], required=True)
    p.add_argument("--env", default=ENV_ID)
    p.add_argument("-n", "--n-timesteps", type=int, default=None,
                   help="training steps (default: the hyperparameter file's n_timesteps)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default 0)")
    p.add_argument("-tb", "--tensorboard-log", default="", help="TensorBoard log folder")
    p.add_argument("--eval-freq", type=int, default=10_000,
                   help="evaluate every this many env steps (all envs together); <= 0: never")
    p.add_argument("--eval-episodes", type=int, default=24,
                   help="episodes per evaluation (24: the fixed paper set once)")
    p.add_argument("--save-freq", type=int, default=10_000,
                   help="checkpoint every this many env steps; <= 0: never")
    p.add_argument("--no-replay-buffer", dest="save_replay_buffer", action="store_false",
                   help="do not save SAC's replay buffer with checkpoints")
    p.add_argument("-f", "--log-folder", default="logs")
    p.add_argument("--env-kwargs", nargs="+", action=StoreDict, default={},
                   help="env keyword arguments, key:value")
    p.add_argument("-params", "--hyperparams", nargs="+", action=StoreDict, default={},
                   help="hyperparameter overrides, key:value")
    p.add_argument("-yaml", "--yaml-file", dest="hyperparams_file", default=None,
                   help="hyperparameter file (default hyperparams/<algo>.yml)")
    p.add_argument("--n-envs", type=int, default=None)
    p.add_argument("--vec-env", choices=["dummy", "subproc"], default="dummy")
    p.add_argument("-P", "--progress", action="store_true", help="progress bar")
    p.add_argument("-i", "--trained-agent", default="",
                   help="continue from a saved agent (.zip or a run folder)")
    p.add_argument("--resume", action="store_true",
                   help="with -i: -n is the total budget, not the extra steps")
    p.add_argument("--verbose", type=int, default=0)
    return p


def main(argv: list[str] | None = None) -> Path | None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "narx":
        try:
            from eye_gym.models import narx_train
        except ImportError as e:
            raise SystemExit(f"eye_gym.models.narx_train is not available ({e}); the NARX "
                             "training module must be installed to regenerate its weights") from e
        narx_train.main(argv[1:])
        return None
    if argv and argv[0] == "curves":
        cp = argparse.ArgumentParser(prog="train.py curves",
                                     description="learning-curve figure from run folders")
        cp.add_argument("run_dirs", nargs="+")
        cp.add_argument("--out", default="docs/figures/learning_curves.png")
        cp.add_argument("--no-zero-reference", action="store_true",
                        help="do not draw the hold-still (zero) policy's J")
        a = cp.parse_args(argv[1:])
        from agents.base import ZeroPolicy
        from agents.rl import evaluate_set, plot_learning_curves

        refs = {} if a.no_zero_reference else {
            "zero policy (hold still)": evaluate_set(ZeroPolicy())["J"]}
        print(f"wrote {plot_learning_curves(a.run_dirs, a.out, refs)}")
        return Path(a.out)
    if argv and argv[0] == "ship":
        sp = argparse.ArgumentParser(prog="train.py ship",
                                     description="copy a run's best agent into eye_gym/data/agents")
        sp.add_argument("run_dir")
        sp.add_argument("--algo", choices=["ppo", "sac"], required=True)
        sp.add_argument("--which", choices=["best", "final", "last-checkpoint"], default="best")
        sp.add_argument("--out", default=None)
        a = sp.parse_args(argv[1:])
        from agents.rl import ship_agent

        out = ship_agent(a.run_dir, a.algo, a.out, a.which)
        print(f"shipped {a.run_dir} -> {out}")
        return out
    args = build_parser().parse_args(argv)
    if args.resume and not args.trained_agent:
        raise SystemExit("--resume needs -i/--trained-agent")
    return train(args, argv)


if __name__ == "__main__":
    main()
