"""Where a trained agent's files are, how they are read and checked, and how a run is shipped.

The zoo's run-folder layout is written down here once (the trainer, the loaders, the learning
curves and the command lines all use these names)::

    <log folder>/<algo>/<env id>_<N>/          a run (run_folder_name; N from 1, claimed by
                                               the trainer, eye_gym.agents.rl.zoo)
        best_model.zip, best_vecnormalize.pkl  the best evaluation's model and statistics
        <env id>.zip                           the final model
        <env id>/vecnormalize.pkl              its statistics (the zoo's params folder, with
        <env id>/config.yml, args.yml          the run's hyperparameters and arguments)
        rl_model_<steps>_steps.zip             checkpoints, each with its own
        rl_model_vecnormalize_<steps>_steps.pkl  statistics (and replay buffer, off-policy)
        metadata.json                          what the loader checks (action map, conditions)

Layouts a policy can be loaded from (:func:`load_policy`):

* the shipped agents, ``eye_gym/data/agents/<name>/`` with ``model.zip``,
  ``vecnormalize.pkl`` (optional) and ``metadata.json`` (:func:`ship_agent` writes them);
* a zoo run folder as above;
* a model ``.zip`` file; its normalisation statistics and metadata are looked up beside it.

``metadata.json`` is required (``allow_missing_metadata=True`` loads a model without one, with
absolute actions and no checks, and its records say so): it holds the action map the agent was
trained through and the conditions it was trained under. Those conditions (control period,
integrator, plant, cost, pretension, ``u_max``, motor noise: :mod:`eye_gym.agents.rl.conditions`)
are checked against the env's at every ``reset``; an env that differs in one is a
:class:`~eye_gym.agents.rl.conditions.ConditionMismatch` unless ``allow_mismatch`` names it.
Starts and goals are the evaluation's choice and are not checked.
"""

from __future__ import annotations

import json
import pickle
import re
import shutil
import warnings
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import eye_gym
from eye_gym import ENV_ID, PLAN_ENV_ID
from eye_gym.agents.rl.conditions import allowed_conditions, check_values
from eye_gym.agents.rl.policy import ALGO_NAMES, SB3Policy, algo_class

AGENT_ALGOS: dict[str, str] = {"ppo": "ppo", "sac": "sac", "ppo-bc": "ppo", "ppo-noise": "ppo",
                               "ppo-wrapped": "ppo"}
"""Shipped BioEye-v0 agent name -> its SB3 algorithm; the agent lives in
``eye_gym/data/agents/<name>`` (``ppo-bc``: PPO initialised by behaviour cloning of linear-qp,
``train.py bc``, docs/rl_bc.md; ``ppo-wrapped``: the shipped PPO fine-tuned on the wrapped-cable
plant, ``PlantParams(cable_path="wrapped")``, docs/wrapped.md)."""
SHIPPED_DIR = Path(eye_gym.__file__).resolve().parent / "data" / "agents"
METADATA_FILE = "metadata.json"


# --- the zoo's run-folder layout ----------------------------------------------------------------

def run_folder_name(env_id: str, n: int) -> str:
    """``<env_id>_<n>``: the zoo's name of run ``n`` of ``env_id``."""
    return f"{env_id}_{int(n)}"


def run_number(name: str, env_id: str) -> int | None:
    """N of a run folder named ``<env_id>_<N>``, else None (e.g. a ``--uuid`` name)."""
    m = re.fullmatch(rf"{re.escape(str(env_id))}_(\d+)", name)
    return int(m.group(1)) if m else None


def run_numbers(algo_folder: str | Path, env_id: str = ENV_ID) -> list[int]:
    """The run numbers N of the ``<env_id>_<N>`` folders in ``<log folder>/<algo>``, sorted."""
    d = Path(algo_folder)
    found = (run_number(p.name, env_id) for p in d.glob(f"{env_id}_*") if p.is_dir()) \
        if d.is_dir() else ()
    return sorted(n for n in found if n is not None)


def find_run(log_folder: str | Path, algo: str, exp_id: int, env_id: str = ENV_ID) -> Path:
    """``<log_folder>/<algo>/<env_id>_<exp_id>``; ``exp_id`` 0 is the highest N present (as
    the zoo's ``enjoy --exp-id 0``).

    Raises:
        ValueError: no such run (the message names the runs there are).
    """
    base = Path(log_folder) / algo
    ids = run_numbers(base, env_id)
    if exp_id == 0:
        if not ids:
            raise ValueError(f"--exp-id 0: no {algo} runs in {base}")
        exp_id = ids[-1]
    d = base / run_folder_name(env_id, exp_id)
    if not d.is_dir():
        have = ", ".join(map(str, ids)) if ids else "none"
        raise ValueError(f"--exp-id {exp_id}: no run folder {d} (runs of {algo} there: {have})")
    return d


def params_folder(run_dir: str | Path, env_id: str = ENV_ID) -> Path:
    """``<run>/<env_id>/``: the zoo's ``vecnormalize.pkl``, ``config.yml``, ``args.yml``."""
    return Path(run_dir) / env_id


def final_model(run_dir: str | Path, env_id: str = ENV_ID) -> Path:
    """``<run>/<env_id>.zip``: the model the zoo saves at the end of training."""
    return Path(run_dir) / f"{env_id}.zip"


def checkpoint_steps(path: str | Path) -> int | None:
    """N of a checkpoint ``rl_model_<N>_steps.zip``, else None."""
    m = re.fullmatch(r"rl_model_(\d+)_steps", Path(path).stem)
    return int(m.group(1)) if m else None


def checkpoint(run_dir: str | Path, steps: int) -> Path:
    """``<run>/rl_model_<steps>_steps.zip``."""
    return Path(run_dir) / f"rl_model_{int(steps)}_steps.zip"


def checkpoint_file(model_path: str | Path, kind: str) -> Path | None:
    """The file saved with a checkpoint: ``rl_model_<kind>_<N>_steps.pkl`` (``kind``
    ``"vecnormalize"`` or ``"replay_buffer"``) beside ``rl_model_<N>_steps.zip``; None for a
    model that is not a checkpoint."""
    p = Path(model_path)
    n = checkpoint_steps(p)
    return None if n is None else p.with_name(f"rl_model_{kind}_{n}_steps.pkl")


def checkpoints(run_dir: str | Path) -> list[Path]:
    """The checkpoints of a run, by step count."""
    found = [(checkpoint_steps(p), p) for p in Path(run_dir).glob("rl_model_*_steps.zip")]
    return [p for n, p in sorted((n, p) for n, p in found if n is not None)]


def trained_agent_of(run_dir: str | Path, env_id: str = ENV_ID) -> str | None:
    """The model a run was continued from (the zoo's ``-i``, its ``trained_agent`` in
    ``<run>/<env_id>/args.yml``, as given there), or None."""
    args = params_folder(run_dir, env_id) / "args.yml"
    if not args.is_file():
        return None
    return str(read_zoo_config(args).get("trained_agent") or "") or None


def latest_checkpoint(run_dir: str | Path) -> Path:
    """Newest checkpoint of a run that was written completely: a valid zip and, when the run
    normalises, its VecNormalize file (saved after the zip); else the final model.

    Raises:
        ValueError: no complete checkpoint and no final model.
    """
    run_dir = Path(run_dir)
    normalizes = any(run_dir.glob("rl_model_vecnormalize_*_steps.pkl"))
    for c in reversed(checkpoints(run_dir)):
        if zipfile.is_zipfile(c) and (not normalizes or checkpoint_file(c, "vecnormalize")
                                      .is_file()):
            return c
    final = final_model(run_dir, run_env_id(run_dir))
    if final.is_file():
        return final
    raise ValueError(f"no complete checkpoint in {run_dir}")


def vecnormalize_for(model_path: str | Path, env_id: str = ENV_ID) -> Path | None:
    """The normalisation statistics that belong to a model zip: a checkpoint's own
    ``rl_model_vecnormalize_<N>_steps.pkl`` (only: another step's statistics would be wrong),
    the best model's ``best_vecnormalize.pkl``, else ``vecnormalize.pkl`` beside the zip (the
    shipped layout) or in the zoo's ``<run>/<env_id>/``; None where there are none."""
    model_path = Path(model_path)
    own = checkpoint_file(model_path, "vecnormalize")
    if own is not None:
        return own if own.is_file() else None
    d = model_path.parent
    candidates = [d / "best_vecnormalize.pkl"] if model_path.stem == "best_model" else []
    candidates += [d / "vecnormalize.pkl", params_folder(d, env_id) / "vecnormalize.pkl"]
    return next((c for c in candidates if c.is_file()), None)


def expected_vecnormalize(model_path: Path, env_id: str = ENV_ID) -> str:
    """Where :func:`vecnormalize_for` looks for a model's statistics (for messages)."""
    own = checkpoint_file(model_path, "vecnormalize")
    if own is not None:
        return str(own)
    d = model_path.parent
    if model_path.stem == "model":
        return str(d / "vecnormalize.pkl")
    best = f"{d / 'best_vecnormalize.pkl'}, " if model_path.stem == "best_model" else ""
    return f"{best}{d / 'vecnormalize.pkl'} or {params_folder(d, env_id) / 'vecnormalize.pkl'}"


def replay_buffer_for(model_path: str | Path) -> Path | None:
    """A checkpoint's own replay buffer ``rl_model_replay_buffer_<N>_steps.pkl``, or None."""
    own = checkpoint_file(model_path, "replay_buffer")
    return own if own is not None and own.is_file() else None


def model_algo(path: str | Path) -> str | None:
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


def model_space_shapes(path: str | Path) -> tuple[tuple[int, ...], tuple[int, ...]] | None:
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


def read_zoo_config(path: Path) -> dict:
    """The zoo's ``config.yml`` / ``args.yml`` (a YAML-dumped OrderedDict) or a hyperparameter
    file as a dict, read without constructing arbitrary Python objects.

    Raises:
        ValueError: the file cannot be read or is not YAML.
    """
    import yaml

    class _Loader(yaml.SafeLoader):
        pass

    def _ordered(loader, node):
        # the tag applies OrderedDict to its argument list: one list of (key, value) pairs
        args = loader.construct_sequence(node, deep=True)
        return dict(args[0]) if args else {}

    _Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict",
                            _ordered)
    _Loader.add_multi_constructor("tag:yaml.org,2002:python/", lambda ld, s, n: None)
    try:
        return dict(yaml.load(Path(path).read_text(), Loader=_Loader) or {})
    except (OSError, yaml.YAMLError, TypeError, ValueError) as e:
        raise ValueError(f"could not read the zoo config {path}: {e}") from e


def run_env_id(run_dir: str | Path) -> str:
    """The env id a run folder (or a model file's folder) was trained on: its
    ``metadata.json``'s ``env``, else BioEye-v0."""
    d = Path(run_dir)
    meta = (d if d.is_dir() else d.parent) / METADATA_FILE
    try:
        return str(json.loads(meta.read_text()).get("env") or ENV_ID)
    except (OSError, json.JSONDecodeError, AttributeError):
        return ENV_ID


def shipped_name(algo: str, env_id: str = ENV_ID) -> str:
    """The shipped folder (and registry name) of an ``algo`` agent of ``env_id``: ``"ppo"``
    for BioEye-v0, ``"ppo-plan"`` for BioEyePlan-v0."""
    return f"{algo}-plan" if env_id == PLAN_ENV_ID else str(algo)


# --- locating and reading artefacts -------------------------------------------------------------

def _run_normalized(model_path: Path, metadata: dict, env_id: str = ENV_ID) -> bool | None:
    """Whether the run normalised observations (metadata.json or the zoo's config.yml);
    None if neither says."""
    if "normalize" in metadata:
        return bool(metadata["normalize"])
    hp = metadata.get("hyperparams") or {}
    if "normalize" in hp:
        return str(hp["normalize"]) not in ("False", "false", "0", "None", "")
    cfg = params_folder(model_path.parent, env_id) / "config.yml"
    if cfg.is_file():
        return "normalize" in read_zoo_config(cfg)
    return None


WHICH = ("best", "final", "last-checkpoint")
"""The models of a zoo run folder :func:`resolve_artifacts` picks from (``which``)."""


def run_models(run_dir: str | Path, env_id: str = ENV_ID) -> dict[str, Path]:
    """The models a zoo run folder holds, by ``which``: ``"best"`` ``best_model.zip`` (saved by
    the EvalCallback when an evaluation improved), ``"final"`` ``<env_id>.zip`` (saved at the
    end of training), ``"last-checkpoint"`` the ``rl_model_<N>_steps.zip`` with the largest N;
    only those present."""
    d = Path(run_dir)
    ckpts = checkpoints(d)
    found = {"best": d / "best_model.zip", "final": final_model(d, env_id),
             "last-checkpoint": ckpts[-1] if ckpts else None}
    return {k: v for k, v in found.items() if v is not None and v.is_file()}


def resolve_artifacts(algo: str, path: str | Path | None = None, which: str = "best",
                      env_id: str = ENV_ID, shipped: str | None = None
                      ) -> tuple[Path, Path | None, Path | None]:
    """(model zip, VecNormalize pickle or None, metadata JSON or None) for ``path``.

    ``path`` None is the shipped agent ``shipped`` (default ``algo``, the folder name under
    ``eye_gym/data/agents/``); a folder is the shipped layout (``model.zip``, its one model:
    ``which`` must stay ``"best"``, the default) or a zoo run folder of ``env_id``, from which
    ``which`` picks ``"best"`` (``best_model.zip``), ``"final"`` (``<env_id>.zip``) or
    ``"last-checkpoint"`` (:func:`run_models`). As the zoo's ``enjoy --load-best``, a model
    that is not there is an error naming the ones that are, never another model.

    Raises:
        ValueError: unknown ``algo`` or ``which``, or no such model at ``path``.
    """
    algo = str(algo).lower()
    if algo not in ALGO_NAMES:
        raise ValueError(f"unknown algo {algo!r}; choose from {ALGO_NAMES}")
    if which not in WHICH:
        raise ValueError(f"which must be one of {', '.join(map(repr, WHICH))}, got {which!r}")
    p = SHIPPED_DIR / (shipped or algo) if path is None else Path(path)
    if p.is_dir():
        if (p / "model.zip").is_file():
            if which != "best":
                raise ValueError(f"{p} is a shipped agent folder (model.zip): it holds one "
                                 f"model, which which={which!r} cannot choose; leave which at "
                                 "its default ('best') to load it")
            model = p / "model.zip"
        else:
            models = run_models(p, env_id)
            if which not in models:
                if not models:
                    raise ValueError(f"no model found in {p} (expected model.zip, "
                                     f"best_model.zip, {env_id}.zip or rl_model_<N>_steps.zip)")
                have = ", ".join(f"{m.name} (which={k!r})" for k, m in models.items())
                why = {"best": "best_model.zip: the run saved no best model (its evaluation "
                               "never ran or never finished)",
                       "final": f"{env_id}.zip: the run saved no final model (it did not "
                                "finish)",
                       "last-checkpoint": "checkpoint rl_model_<N>_steps.zip"}[which]
                raise ValueError(f"which={which!r}: no {why} in {p}; it has {have}")
            model = models[which]
    elif p.is_file():
        model = p
    elif p.with_suffix(".zip").is_file():
        model = p.with_suffix(".zip")
    else:
        hint = " (no shipped agent: train one with train.py and ship it)" if path is None else ""
        raise ValueError(f"no {algo} model at {p}{hint}")
    meta = model.parent / METADATA_FILE
    return model, vecnormalize_for(model, env_id), meta if meta.is_file() else None


def read_metadata(model_path: Path, meta_path: Path | None,
                  allow_missing_metadata: bool = False) -> dict | None:
    """The training metadata of a model: ``meta_path`` read, or None where there is none and
    ``allow_missing_metadata`` is set.

    Raises:
        ValueError: corrupt metadata, or none (unless ``allow_missing_metadata``): it records
            the action map the agent was trained through and its training conditions, so
            without it the agent would act on another action map unnoticed (the shipped PPO,
            trained through a low-pass map, scores J 1.120 instead of 0.878).
    """
    if meta_path is None:
        if allow_missing_metadata:
            return None
        raise ValueError(
            f"{model_path} has no {METADATA_FILE} beside it: it records the action map the "
            "agent was trained through (low-pass, delta), its normalisation and its training "
            "conditions, and a train.py run folder always has one; copy it next to the model, "
            "or pass allow_missing_metadata=True to load the model with absolute actions and "
            "no condition checks (its records then say so)")
    try:
        metadata = json.loads(meta_path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"corrupt metadata {meta_path}: {e}") from e
    if not isinstance(metadata, dict):
        raise ValueError(f"corrupt metadata {meta_path}: a {type(metadata).__name__}, not an "
                         "object")
    return metadata


def agent_metadata(algo: str, path: str | Path | None = None, which: str = "best",
                   env_id: str = ENV_ID, shipped: str | None = None,
                   allow_missing_metadata: bool = False) -> dict | None:
    """The training metadata of the agent :func:`load_artifacts` would load, read without
    loading the model (no torch): for checks before anything is run (``evaluate.py``).

    Raises:
        ValueError: as :func:`resolve_artifacts` and :func:`read_metadata`.
    """
    model, _, meta = resolve_artifacts(algo, path, which, env_id, shipped)
    return read_metadata(model, meta, allow_missing_metadata)


def read_obs_rms(path: Path) -> tuple[tuple[np.ndarray, np.ndarray], float, float]:
    """``((mean, var), clip_obs, epsilon)`` from a pickled ``VecNormalize``.

    Raises:
        ValueError: the file is not a VecNormalize pickle, or its statistics are not finite or
            have a negative variance (the policy would act on garbage).
    """
    try:
        with open(path, "rb") as f:
            vn = pickle.load(f)
        stats = _raw_obs_rms(vn)
    except Exception as e:  # corrupt file or not a VecNormalize pickle
        raise ValueError(f"could not read VecNormalize statistics from {path}: {e}") from e
    return _checked_obs_rms(*stats, f"VecNormalize statistics in {path}")


def obs_rms_of(vn: Any) -> tuple[tuple[np.ndarray, np.ndarray], float, float]:
    """``((mean, var), clip_obs, epsilon)`` of a ``VecNormalize`` object, checked as
    :func:`read_obs_rms` checks a file's.

    Raises:
        TypeError: ``vn`` has no VecNormalize statistics.
        ValueError: statistics that are not finite or have a negative variance.
    """
    try:
        stats = _raw_obs_rms(vn)
    except (AttributeError, TypeError, ValueError) as e:
        raise TypeError(f"expected a VecNormalize (its obs_rms, clip_obs, epsilon), got "
                        f"{type(vn).__name__}: {e}") from None
    return _checked_obs_rms(*stats, "the VecNormalize statistics")


def _raw_obs_rms(vn: Any) -> tuple[np.ndarray, np.ndarray, float, float]:
    rms = vn.obs_rms
    return (np.asarray(rms.mean, float), np.asarray(rms.var, float), float(vn.clip_obs),
            float(vn.epsilon))


def _checked_obs_rms(mean: np.ndarray, var: np.ndarray, clip_obs: float, eps: float,
                     what: str) -> tuple[tuple[np.ndarray, np.ndarray], float, float]:
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var))):
        raise ValueError(f"{what} are not finite (mean {mean.tolist()}, var {var.tolist()})")
    if np.any(var < 0):
        raise ValueError(f"{what} have a negative variance: {var.tolist()}")
    if not (np.isfinite(clip_obs) and clip_obs > 0 and np.isfinite(eps) and eps > 0):
        raise ValueError(f"{what}: clip_obs {clip_obs} and epsilon {eps} must be finite and > 0")
    return (mean, var), clip_obs, eps


def check_model_zip(path: Path) -> None:
    """Check that ``path`` is an intact SB3 model archive (zip CRCs of every member).

    Raises:
        ValueError: not a zip, or a member (e.g. ``policy.pth``) fails its CRC check.
    """
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path} is not a Stable-Baselines3 model (not a zip archive)")
    try:
        with zipfile.ZipFile(path) as z:
            bad = z.testzip()
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as e:
        raise ValueError(f"{path} is a corrupt model archive: {e}") from e
    if bad is not None:
        raise ValueError(f"{path} is corrupt: its member {bad!r} fails the zip CRC check "
                         "(the file was damaged after it was saved)")


def _reference_spaces(env_kwargs: dict | None = None, env_id: str = ENV_ID):
    """(observation space, action space, plant digest) of ``env_id`` with ``env_kwargs``."""
    env = gym.make(env_id, disable_env_checker=True, **(env_kwargs or {})).unwrapped
    return env.observation_space, env.action_space, env.plant.params.digest()


def _same_box(a, b) -> bool:
    return (isinstance(a, gym.spaces.Box) and isinstance(b, gym.spaces.Box)
            and a.shape == b.shape and np.allclose(a.low, b.low) and np.allclose(a.high, b.high))


# --- loading ------------------------------------------------------------------------------------

def load_artifacts(algo: str, path: str | Path | None = None, which: str = "best",
                   plant_params=None, *, allow_mismatch: str | Sequence[str] | None = None,
                   allow_missing_metadata: bool = False, env_id: str = ENV_ID,
                   shipped: str | None = None, space_kwargs: Sequence[str] = ()):
    """The checked pieces of a trained agent of ``env_id``: ``(model, obs_rms, clip_obs,
    epsilon, metadata)``, ``obs_rms`` the ``(mean, var)`` of its VecNormalize or None,
    ``metadata`` None only without ``metadata.json`` and with ``allow_missing_metadata``.

    Args: as :func:`load_policy`; ``env_id`` the env the agent acts on (its spaces are
    checked, built with the run's env kwargs named in ``space_kwargs``, e.g. BioEyePlan-v0's
    ``n_basis``), ``shipped`` the shipped folder name (default ``algo``).

    Raises:
        ValueError: as :func:`load_policy`.
    """
    allow = allowed_conditions(allow_mismatch)
    model_path, vn_path, meta_path = resolve_artifacts(algo, path, which, env_id, shipped)
    check_model_zip(model_path)
    metadata = read_metadata(model_path, meta_path, allow_missing_metadata)
    meta = metadata or {}
    if meta.get("algo") and meta["algo"] != algo.lower():
        raise ValueError(f"{model_path} holds a {meta['algo']} agent, not {algo}")
    normalized = _run_normalized(model_path, meta, env_id)
    if normalized and vn_path is None:
        raise ValueError(f"{model_path} was trained with normalised observations but its "
                         "VecNormalize statistics are missing (expected "
                         f"{expected_vecnormalize(model_path, env_id)}); refusing to act on "
                         "raw observations")
    cls = algo_class(algo)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = cls.load(model_path, device="cpu")
    except Exception as e:
        raise ValueError(f"could not load a {algo} model from {model_path}: "
                         f"{type(e).__name__}: {e}") from e
    run_kwargs = meta.get("env_kwargs") or {}
    obs_space, act_space, _ = _reference_spaces(
        {k: v for k, v in run_kwargs.items() if k in space_kwargs}, env_id)
    if not _same_box(model.observation_space, obs_space):
        raise ValueError(f"{model_path}: observation space {model.observation_space} does not "
                         f"match {env_id}'s {obs_space}")
    if not _same_box(model.action_space, act_space):
        raise ValueError(f"{model_path}: action space {model.action_space} does not match "
                         f"{env_id}'s {act_space}")
    if meta.get("plant_digest") and plant_params is not None:
        # early, as at every reset (SB3Policy.check_env), which checks the env's plant when
        # none is named here: an agent trained on another plant than the default (ppo-wrapped)
        # loads, and is refused by an env of another plant
        check_values(f"{model_path}", {"plant": meta["plant_digest"]},
                     {"plant": plant_params.digest()}, allow, "plant_params'")
    if vn_path is not None and normalized is not False:
        obs_rms, clip_obs, eps = read_obs_rms(vn_path)
        return model, obs_rms, clip_obs, eps, metadata
    return model, None, 10.0, 1e-8, metadata


def load_policy(algo: str, path: str | Path | None = None, deterministic: bool = True,
                which: str = "best", plant_params=None, *,
                allow_mismatch: str | Sequence[str] | None = None,
                allow_missing_metadata: bool = False) -> SB3Policy:
    """Load a trained PPO/SAC agent as an :class:`SB3Policy`.

    Args:
        algo: "ppo", "sac" or a shipped agent name of :data:`AGENT_ALGOS` ("ppo-bc": a PPO
            model, shipped in ``eye_gym/data/agents/ppo-bc``; the policy is named after it).
        path: None (the agent shipped in ``eye_gym/data/agents/<algo>``), a run folder of
            ``train.py``, a shipped-layout folder, or a model ``.zip``.
        deterministic: act with the mean action.
        which: for a run folder, "best" (``best_model.zip``), "final" (``BioEye-v0.zip``) or
            "last-checkpoint"; one that the folder lacks is an error naming those it has.
        plant_params: the :class:`eye_gym.PlantParams` the policy will act on; its digest is
            checked against the metadata's at once (None: at each ``reset``, against the env's
            plant, as every task condition).
        allow_mismatch: task conditions (:data:`eye_gym.agents.rl.conditions.CONDITION_NAMES`:
            ``"control_dt_ms"``, ``"integrator"``, ``"plant"``, ``"cost"``,
            ``"pretension_theta"``, ``"u_max"``, ``"motor_noise"``; or ``"all"``) in which the
            env may differ from the training env. Without it every ``reset`` on an env that
            differs in one raises :class:`eye_gym.agents.rl.conditions.ConditionMismatch`;
            with it the differences go into ``plan_info["training_mismatch"]`` of every
            record. ``"plant"`` also skips the check against ``plant_params`` (robustness
            studies).
        allow_missing_metadata: load a model without ``metadata.json`` (absolute actions, no
            condition checks; the records say so) instead of refusing it.

    Raises:
        ValueError: unknown algo, missing/corrupt file, no ``metadata.json`` (unless
            allowed), a model of another algorithm, spaces that differ from BioEye-v0's, or a
            ``plant_params`` whose digest differs from the metadata's (unless ``"plant"`` is
            allowed).
    """
    name = str(algo).lower()
    algo = AGENT_ALGOS.get(name, name)
    model, obs_rms, clip_obs, eps, metadata = load_artifacts(
        algo, path, which, plant_params, allow_mismatch=allow_mismatch,
        allow_missing_metadata=allow_missing_metadata,
        shipped=name if name != algo else None)
    return SB3Policy(model, name, obs_rms, clip_obs, eps, deterministic, metadata,
                     allow_mismatch)


# --- shipping -----------------------------------------------------------------------------------

def ship_agent(run_dir: str | Path, algo: str, out_dir: str | Path | None = None,
               which: str = "best", name: str | None = None) -> Path:
    """Copy a run's model (best by default), its VecNormalize statistics and its metadata into
    the shipped layout (default ``eye_gym/data/agents/<name>/``; ``name`` default ``<algo>``,
    ``<algo>-plan`` for a run on BioEyePlan-v0, read from the run's ``metadata.json``);
    returns the folder.

    A run continued from another one (the zoo's ``-i``, recorded as ``trained_agent`` in
    ``<run>/<env_id>/args.yml``) also carries that agent's ``metadata.json`` as
    ``initialised_from`` (for ``ppo-bc``: the behaviour-cloning run, its teacher and data).

    Raises:
        ValueError: no such model (``which``) or no ``metadata.json`` in ``run_dir``, or
            ``name`` is not a shipped BioEye-v0 agent of ``algo`` (:data:`AGENT_ALGOS`).
    """
    env_id = run_env_id(run_dir)
    if name is not None and (AGENT_ALGOS.get(name) != str(algo).lower() or env_id != ENV_ID):
        raise ValueError(f"name {name!r} is not a shipped {env_id} agent of algo {algo!r}; "
                         f"known {ENV_ID} agents: {AGENT_ALGOS}")
    model, vn, meta = resolve_artifacts(algo, run_dir, which, env_id)
    metadata = read_metadata(model, meta)  # a shipped agent without one would not load
    out = SHIPPED_DIR / (name or shipped_name(algo, env_id)) if out_dir is None else \
        Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(model, out / "model.zip")
    if vn is not None:
        shutil.copyfile(vn, out / "vecnormalize.pkl")
    elif (out / "vecnormalize.pkl").exists():
        (out / "vecnormalize.pkl").unlink()
    metadata["shipped_from"] = {"run_dir": str(run_dir), "model": model.name,
                                "vecnormalize": vn.name if vn is not None else None}
    if name is not None:
        metadata["agent_name"] = name
    init = _initial_agent_metadata(model.parent, env_id)
    if init is not None:
        metadata["initialised_from"] = init
    # the steps of the shipped weights themselves (num_timesteps is the whole run's)
    steps = checkpoint_steps(model)
    if model.name == "best_model.zip" and metadata.get("best"):
        metadata["model_num_timesteps"] = metadata["best"]["num_timesteps"]
    elif steps is not None:
        metadata["model_num_timesteps"] = steps
    else:
        metadata["model_num_timesteps"] = metadata.get("num_timesteps")
    (out / METADATA_FILE).write_text(json.dumps(metadata, indent=2, sort_keys=True) + "\n")
    return out


def _initial_agent_metadata(run_dir: Path, env_id: str = ENV_ID, depth: int = 0) -> dict | None:
    """The ``metadata.json`` of the agent a zoo run was continued from (``-i``; its
    ``trained_agent`` in ``<run>/<env_id>/args.yml``) with the path, or None; a chain of
    ``-i`` runs nests, each level with its own ``initialised_from`` (up to 16 levels)."""
    if depth >= 16:
        return None
    agent = trained_agent_of(run_dir, env_id)
    meta = Path(agent).parent / METADATA_FILE if agent else None
    if meta is None or not meta.is_file():
        return None
    try:
        out = json.loads(meta.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"corrupt metadata {meta} of the initial agent {agent}: {e}") from e
    earlier = _initial_agent_metadata(Path(agent).parent, env_id, depth + 1)
    if earlier is not None:  # else keep what the metadata holds (a shipped agent's record)
        out["initialised_from"] = earlier
    return {"trained_agent": agent, **out}
