"""PPO and SAC agents (Stable-Baselines3) on BioEye-v0: env wrappers for training and
evaluation, the optional potential-based shaping, and the loader of trained agents.

Layouts a policy can be loaded from (:func:`load_policy`):

* the shipped agents, ``eye_gym/data/agents/<algo>/`` with ``model.zip``,
  ``vecnormalize.pkl`` (optional) and ``metadata.json``;
* a zoo run folder ``logs/<algo>/BioEye-v0_<N>/`` written by ``train.py`` (``best_model.zip`` +
  ``best_vecnormalize.pkl``, the final ``BioEye-v0.zip`` + ``vecnormalize.pkl``, checkpoints
  ``rl_model_<steps>_steps.zip`` + ``rl_model_vecnormalize_<steps>_steps.pkl``, and
  ``metadata.json``);
* a model ``.zip`` file; its normalisation statistics and metadata are looked up beside it.

``metadata.json`` is required (``allow_missing_metadata=True`` loads a model without one, with
absolute actions and no checks, and its records say so): it holds the action map the agent was
trained through and the conditions it was trained under. Those conditions (control period,
integrator, plant, cost, pretension, ``u_max``, motor noise: :mod:`eye_gym.agents.conditions`)
are checked against the env's at every ``reset``; an env that differs in one is a
:class:`~eye_gym.agents.conditions.ConditionMismatch` unless ``allow_mismatch`` names it.
Starts and goals are the evaluation's choice and are not checked.

The observation normalisation of ``VecNormalize`` is applied by :class:`SB3Policy` itself
(frozen statistics, the equivalent of ``training=False, norm_reward=False``), so a policy acts on
the raw observations of a plain ``BioEyeEnv`` like every other :class:`SaccadePolicy`.
"""

from __future__ import annotations

import json
import pickle
import shutil
import warnings
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import eye_gym
from eye_gym.agents.base import SaccadePolicy
from eye_gym.agents.conditions import allowed_conditions, check_values, training_conditions
from eye_gym.agents.conditions import check as check_conditions
from eye_gym.envs.layout import OBS

ENV_ID = eye_gym.ENV_ID
ALGO_NAMES: tuple[str, ...] = ("ppo", "sac")
AGENT_ALGOS: dict[str, str] = {"ppo": "ppo", "sac": "sac", "ppo-bc": "ppo", "ppo-noise": "ppo"}
"""Shipped BioEye-v0 agent name -> its SB3 algorithm; the agent lives in
``eye_gym/data/agents/<name>`` (``ppo-bc``: PPO initialised by behaviour cloning of linear-qp,
``train.py bc``, docs/rl_bc.md)."""
SHIPPED_DIR = Path(eye_gym.__file__).resolve().parent / "data" / "agents"
METADATA_FILE = "metadata.json"


def algo_class(algo: str):
    """The SB3 class of ``algo`` ("ppo" or "sac"); imported lazily (torch is slow to import)."""
    algo = str(algo).lower()
    if algo not in ALGO_NAMES:
        raise ValueError(f"unknown algo {algo!r}; choose from {ALGO_NAMES}")
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}[algo]


def paper_goals() -> list[tuple[float, float]]:
    """Goals (azimuth, elevation) deg of the fixed 24-target zero-initial evaluation set."""
    from eye_gym.saccade_sets import paper_set

    return [tuple(float(x) for x in s.goal_azel) for s in paper_set()]


# --- wrappers ---------------------------------------------------------------------------------

class GoalCycleWrapper(gym.Wrapper):
    """Cycles deterministically through fixed goals: reset ``i`` (without an explicit
    ``options["goal"]``) uses ``goals[i % len(goals)]`` from ``start``.

    Used for the EvalCallback: any ``len(goals)`` consecutive episodes cover the set exactly
    once, so the mean return over ``n_eval_episodes = len(goals)`` is the set's mean ``-J``
    whatever the phase of the cycle (SB3's DummyVecEnv auto-resets once more after each
    evaluation round).
    """

    def __init__(self, env: gym.Env, goals: Sequence[Sequence[float]] | None = None,
                 start: Any = "zero") -> None:
        super().__init__(env)
        goals = paper_goals() if goals is None else [tuple(map(float, g)) for g in goals]
        if len(goals) == 0 or any(len(g) != 2 for g in goals):
            raise ValueError("goals must be a non-empty list of (azimuth_deg, elevation_deg)")
        self.goals = goals
        self.start = start
        self._i = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        if options.get("goal") is None:
            options["goal"] = self.goals[self._i % len(self.goals)]
            self._i += 1
        options.setdefault("start", self.start)
        return self.env.reset(seed=seed, options=options)


class FixedGoalWrapper(GoalCycleWrapper):
    """Every episode has the same goal (and start): the easy task of the tests."""

    def __init__(self, env: gym.Env, goal: Sequence[float] = (15.0, 0.0),
                 start: Any = "zero") -> None:
        super().__init__(env, [tuple(goal)], start)


class PotentialShaping(gym.Wrapper):
    """Potential-based reward shaping (Ng, Harada & Russell 1999), a training-only option.

    ``r' = r + gamma * Phi(s') - Phi(s)`` with ``Phi(s) = -scale * |x_G - r(s)|^2``, the squared
    distance (rad/2)^2 between the eye's rotation vector and the goal (0, G_y, G_z), and
    ``Phi = 0`` at termination. The shaping terms of an episode then sum (discounted by
    ``gamma``) to ``-Phi(s_0)``, which no action changes, so the optimal policy of the exact
    cost is kept. ``info["reward_shaping"]`` holds the added term; the env's own
    ``reward_*`` terms still sum to the exact ``-J``, which evaluation always scores.

    ``scale`` None (default) is ``lambda_accuracy * W`` of the env's cost: ``-Phi`` is then the
    accuracy cost the episode would get if the eye stopped where it is, so the shaped value
    of a state near the saccade end is close to zero (the potential approximates the value
    there). ``gamma`` must equal the algorithm's discount for the invariance to hold exactly.
    """

    def __init__(self, env: gym.Env, scale: float | None = None, gamma: float = 0.99) -> None:
        super().__init__(env)
        if scale is None:
            cost = env.unwrapped.cost
            scale = cost.lambda_accuracy * cost.window
        if not np.isfinite(scale) or scale < 0:
            raise ValueError(f"scale must be finite and >= 0, got {scale}")
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma}")
        self.scale = float(scale)
        self.gamma = float(gamma)
        self._phi = 0.0

    def _potential(self, obs: np.ndarray) -> float:
        # |x_G - r|^2 with x_G = (0, G_y, G_z), both rad/2 (eye_gym.envs.layout)
        o = np.asarray(obs, float)
        r, g = o[OBS["rotvec"]], o[OBS["goal"]]
        d2 = r[0] ** 2 + (r[1] - g[0]) ** 2 + (r[2] - g[1]) ** 2
        return -self.scale * float(d2)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._phi = self._potential(obs)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        # a truncated episode would bootstrap from s', so Phi(s') stays; only termination is 0
        phi_next = 0.0 if terminated else self._potential(obs)
        shaping = self.gamma * phi_next - self._phi
        self._phi = phi_next
        info = dict(info, reward_shaping=float(shaping))
        return obs, float(reward + shaping), terminated, truncated, info


PREV_ACTION_SLICE = OBS["prev_action"]  # BioEyeEnv observation: the previous (held) action


class _HeldActionMap(gym.Wrapper):
    """Base of the action maps that re-parametrise the agent's output relative to the held
    action ``a_prev`` of the observation (``OBS["prev_action"]`` of
    :mod:`eye_gym.envs.layout`); the observation holds that state, so the problem stays
    Markov. Reward and cost are untouched (the exact ``-J``)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._prev = np.zeros(6, np.float32)

    def _map(self, prev: np.ndarray, action: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._prev = np.asarray(obs[PREV_ACTION_SLICE], np.float32)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(self._map(self._prev, action))
        self._prev = np.asarray(obs[PREV_ACTION_SLICE], np.float32)
        return obs, reward, terminated, truncated, info


class DeltaAction(_HeldActionMap):
    """Incremental actions: the agent outputs a change ``d`` in [-1, 1]^6 and the env receives
    ``clip(a_prev + scale * d, -1, 1)``, with ``a_prev`` the held action of the observation
    (:class:`_HeldActionMap`). Only the action is re-parametrised, so that ``d = 0`` means
    "hold the last command" and costs no energy, the natural default of a pulse-step
    controller. With ``scale >= 1`` every absolute action sequence stays reachable within two
    steps of the previous one; :class:`SB3Policy` applies the same map when the metadata
    records ``delta_action_scale``.
    """

    def __init__(self, env: gym.Env, scale: float = 1.0) -> None:
        super().__init__(env)
        if not np.isfinite(scale) or scale <= 0:
            raise ValueError(f"scale must be finite and > 0, got {scale}")
        self.scale = float(scale)

    def _map(self, prev: np.ndarray, action: np.ndarray) -> np.ndarray:
        return apply_delta(prev, action, self.scale)


def apply_delta(prev: np.ndarray, delta: np.ndarray, scale: float) -> np.ndarray:
    """``clip(prev + scale * clip(delta, -1, 1), -1, 1)`` as float32 (see :class:`DeltaAction`)."""
    d = np.clip(np.asarray(delta, np.float64), -1.0, 1.0)
    return np.clip(np.asarray(prev, np.float64) + scale * d, -1.0, 1.0).astype(np.float32)


class LowPassAction(_HeldActionMap):
    """Low-pass actions: the agent outputs a target ``t`` in [-1, 1]^6 and the env receives
    ``a_prev + alpha (t - a_prev)``, a first-order filter of the targets whose state is the
    held action of the observation (:class:`_HeldActionMap`). Why: the energy term bills
    ``|u_k - u_{k-1}|^2``, so one jump of size d costs d^2 while the filter spreads it over
    steps for ``alpha / (2 - alpha) d^2`` (1/3 at alpha 0.5); unlike :class:`DeltaAction` the
    filter is stable, so exploration noise does not walk the command away. Every command
    sequence whose steps stay within ``alpha`` of the distance to the action bounds is
    reachable. :class:`SB3Policy` applies the same map when the metadata records
    ``lowpass_alpha``.
    """

    def __init__(self, env: gym.Env, alpha: float = 0.5) -> None:
        super().__init__(env)
        if not (np.isfinite(alpha) and 0.0 < alpha <= 1.0):
            raise ValueError(f"alpha must be in (0, 1], got {alpha}")
        self.alpha = float(alpha)

    def _map(self, prev: np.ndarray, action: np.ndarray) -> np.ndarray:
        return apply_lowpass(prev, action, self.alpha)


def apply_lowpass(prev: np.ndarray, target: np.ndarray, alpha: float) -> np.ndarray:
    """``prev + alpha (clip(target, -1, 1) - prev)`` as float32 (see :class:`LowPassAction`)."""
    t = np.clip(np.asarray(target, np.float64), -1.0, 1.0)
    p = np.asarray(prev, np.float64)
    return np.clip(p + alpha * (t - p), -1.0, 1.0).astype(np.float32)


def map_action(prev: np.ndarray, action: np.ndarray, delta_scale: float | None = None,
               lowpass_alpha: float | None = None) -> np.ndarray:
    """The env action of a network output under the training action map: delta
    (:class:`DeltaAction`), low-pass (:class:`LowPassAction`) or absolute (clipped)."""
    if delta_scale is not None:
        return apply_delta(prev, action, delta_scale)
    if lowpass_alpha is not None:
        return apply_lowpass(prev, action, lowpass_alpha)
    return np.clip(np.asarray(action, np.float32), -1.0, 1.0)


# --- policy wrapper ---------------------------------------------------------------------------

class SB3Policy(SaccadePolicy):
    """A trained SB3 model as a :class:`SaccadePolicy` (closed loop: acts on every observation).

    Args:
        model: a loaded ``PPO`` or ``SAC``.
        obs_rms: ``(mean, var)`` of ``VecNormalize``'s observation statistics, or None.
        clip_obs: ``VecNormalize.clip_obs``.
        epsilon: ``VecNormalize.epsilon``.
        deterministic: act with the mean action (True) or sample.
        metadata: the training metadata (command, seed, cost, plant digest, env kwargs, ...);
            its ``delta_action_scale`` (set when trained through :class:`DeltaAction`) or
            ``lowpass_alpha`` (:class:`LowPassAction`) makes ``act`` map the network's output
            to the env's action the same way, and its training conditions
            (:func:`eye_gym.agents.conditions.training_conditions`) are checked against the
            env's at every ``reset``. None: a model without a record (one built in this
            process; the loaders refuse a model without ``metadata.json`` unless told): nothing
            is checked, absolute actions, and every ``plan_info`` says so.
        allow_mismatch: task conditions the env may differ in (names of
            :data:`eye_gym.agents.conditions.CONDITION_NAMES`, or ``"all"``); the allowed
            differences met are in ``plan_info["training_mismatch"]`` after each ``reset``.

    Raises:
        ValueError: as :func:`eye_gym.agents.conditions.training_conditions`; at ``reset``, a
            :class:`eye_gym.agents.conditions.ConditionMismatch`.
    """

    def __init__(self, model, algo: str, obs_rms: tuple[np.ndarray, np.ndarray] | None = None,
                 clip_obs: float = 10.0, epsilon: float = 1e-8, deterministic: bool = True,
                 metadata: dict | None = None,
                 allow_mismatch: str | Sequence[str] | None = None) -> None:
        self.model = model
        self.name = str(algo).lower()
        self.deterministic = bool(deterministic)
        self.allow_mismatch = allowed_conditions(allow_mismatch)
        self._trained = None if metadata is None else training_conditions(metadata)
        self.metadata = dict(metadata or {})
        self.plan_info: dict = {}
        scale = self.metadata.get("delta_action_scale")
        self.delta_scale = None if scale is None else float(scale)
        alpha = self.metadata.get("lowpass_alpha")
        self.lowpass_alpha = None if alpha is None else float(alpha)
        if self.delta_scale is not None and self.lowpass_alpha is not None:
            raise ValueError("metadata records both delta_action_scale and lowpass_alpha; a run "
                             "trains with one action map")
        self.clip_obs = float(clip_obs)
        self.epsilon = float(epsilon)
        if obs_rms is None:
            self._mean = self._std = None
        else:
            mean, var = (np.asarray(x, np.float64) for x in obs_rms)
            if mean.shape != model.observation_space.shape or var.shape != mean.shape:
                raise ValueError(f"normalisation statistics have shape {mean.shape}, the model's "
                                 f"observation space {model.observation_space.shape}")
            self._mean, self._std = mean, np.sqrt(var + self.epsilon)

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        """The observation as the network saw it in training (VecNormalize, frozen)."""
        o = np.asarray(obs, np.float64)
        if self._mean is None:
            return o.astype(np.float32)
        return np.clip((o - self._mean) / self._std, -self.clip_obs, self.clip_obs).astype(
            np.float32)

    def check_env(self, env) -> dict[str, dict]:
        """The allowed differences between the env's task conditions and the training ones
        (``{key: {"trained": ..., "env": ...}}``, empty when none).

        Raises:
            ConditionMismatch: a difference ``allow_mismatch`` does not allow.
        """
        return check_conditions(self.name, self._trained, env, self.allow_mismatch)

    def reset(self, env, obs, info) -> None:
        mismatch = self.check_env(env)
        self.plan_info = {"training_mismatch": mismatch} if mismatch else {}

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs)
        if o.shape != self.model.observation_space.shape:
            raise ValueError(f"observation shape {o.shape}, the policy expects "
                             f"{self.model.observation_space.shape}")
        a, _ = self.model.predict(self.normalize_obs(o), deterministic=self.deterministic)
        return map_action(o[PREV_ACTION_SLICE], a, self.delta_scale, self.lowpass_alpha)


# --- locating and loading artefacts -----------------------------------------------------------

ZOO_PARAMS_DIR = ENV_ID  # the zoo keeps vecnormalize.pkl and config.yml in <run>/BioEye-v0/


def _vecnormalize_for(model_path: Path, env_id: str = ENV_ID) -> Path | None:
    """The normalisation statistics that belong to a model zip: a checkpoint's own
    ``rl_model_vecnormalize_<N>_steps.pkl``, the best model's ``best_vecnormalize.pkl``, else
    ``vecnormalize.pkl`` beside the zip (the shipped layout) or in the zoo's ``<run>/<env_id>/``.
    """
    stem, d = model_path.stem, model_path.parent
    if stem.startswith("rl_model_") and stem.endswith("_steps"):
        own = d / (stem.replace("rl_model_", "rl_model_vecnormalize_", 1) + ".pkl")
        return own if own.is_file() else None  # another step's statistics would be wrong
    candidates = [d / "best_vecnormalize.pkl"] if stem == "best_model" else []
    candidates += [d / "vecnormalize.pkl", d / env_id / "vecnormalize.pkl"]
    return next((c for c in candidates if c.is_file()), None)


def _run_normalized(model_path: Path, metadata: dict, env_id: str = ENV_ID) -> bool | None:
    """Whether the run normalised observations (metadata.json or the zoo's config.yml);
    None if neither says."""
    if "normalize" in metadata:
        return bool(metadata["normalize"])
    hp = metadata.get("hyperparams") or {}
    if "normalize" in hp:
        return str(hp["normalize"]) not in ("False", "false", "0", "None", "")
    cfg = model_path.parent / env_id / "config.yml"
    if cfg.is_file():
        return "normalize" in read_zoo_config(cfg)
    return None


def read_zoo_config(path: Path) -> dict:
    """The zoo's ``config.yml`` (a YAML-dumped OrderedDict of the run's hyperparameters) as a
    dict, read without constructing arbitrary Python objects."""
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
        return dict(yaml.load(path.read_text(), Loader=_Loader) or {})
    except (OSError, yaml.YAMLError, TypeError, ValueError) as e:
        raise ValueError(f"could not read the zoo config {path}: {e}") from e


WHICH = ("best", "final", "last-checkpoint")
"""The models of a zoo run folder :func:`resolve_artifacts` picks from (``which``)."""


def run_models(run_dir: str | Path, env_id: str = ENV_ID) -> dict[str, Path]:
    """The models a zoo run folder holds, by ``which``: ``"best"`` ``best_model.zip`` (saved by
    the EvalCallback when an evaluation improved), ``"final"`` ``<env_id>.zip`` (saved at the
    end of training), ``"last-checkpoint"`` the ``rl_model_<N>_steps.zip`` with the largest N;
    only those present."""
    d = Path(run_dir)
    ckpts = sorted(d.glob("rl_model_*_steps.zip"), key=lambda f: int(f.stem.split("_")[-2]))
    found = {"best": d / "best_model.zip", "final": d / f"{env_id}.zip",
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
    return model, _vecnormalize_for(model, env_id), meta if meta.is_file() else None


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
        rms = vn.obs_rms
        mean, var = np.asarray(rms.mean, float), np.asarray(rms.var, float)
        clip_obs, eps = float(vn.clip_obs), float(vn.epsilon)
    except Exception as e:  # corrupt file or not a VecNormalize pickle
        raise ValueError(f"could not read VecNormalize statistics from {path}: {e}") from e
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var))):
        raise ValueError(f"VecNormalize statistics in {path} are not finite "
                         f"(mean {mean.tolist()}, var {var.tolist()})")
    if np.any(var < 0):
        raise ValueError(f"VecNormalize statistics in {path} have a negative variance: "
                         f"{var.tolist()}")
    if not (np.isfinite(clip_obs) and clip_obs > 0 and np.isfinite(eps) and eps > 0):
        raise ValueError(f"VecNormalize in {path}: clip_obs {clip_obs} and epsilon {eps} "
                         "must be finite and > 0")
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


def make_eval_vec_env(env_kwargs: dict | None = None, like: Any = None, env_id: str = ENV_ID,
                      delta_scale: float | None = None, lowpass_alpha: float | None = None):
    """The evaluation VecEnv of every run: one ``Monitor``-wrapped ``env_id`` (BioEye-v0 or
    BioEyePlan-v0) with the exact cost (no shaping), cycling the fixed 24-target zero-initial
    set (:class:`GoalCycleWrapper`), with the training's action map (``delta_scale``:
    :class:`DeltaAction`, ``lowpass_alpha``: :class:`LowPassAction`; the network's outputs
    mean nothing without it), normalised like ``like`` (a training-side ``VecNormalize``,
    frozen: ``training=False, norm_reward=False``) when given."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    kwargs = {k: v for k, v in (env_kwargs or {}).items() if k != "render_mode"}

    def make() -> gym.Env:
        env: gym.Env = GoalCycleWrapper(gym.make(env_id, **kwargs))
        if delta_scale is not None:
            env = DeltaAction(env, delta_scale)
        elif lowpass_alpha is not None:
            env = LowPassAction(env, lowpass_alpha)
        return Monitor(env)

    venv = DummyVecEnv([make])
    if like is None:
        return venv
    out = VecNormalize(venv, training=False, norm_obs=like.norm_obs, norm_reward=False,
                       clip_obs=like.clip_obs, epsilon=like.epsilon, gamma=like.gamma)
    out.obs_rms = like.obs_rms.copy() if hasattr(like.obs_rms, "copy") else like.obs_rms
    return out


def _reference_spaces(env_kwargs: dict | None = None, env_id: str = ENV_ID):
    """(observation space, action space, plant digest) of ``env_id`` with ``env_kwargs``."""
    env = gym.make(env_id, disable_env_checker=True, **(env_kwargs or {})).unwrapped
    return env.observation_space, env.action_space, env.plant.params.digest()


def _same_box(a, b) -> bool:
    return (isinstance(a, gym.spaces.Box) and isinstance(b, gym.spaces.Box)
            and a.shape == b.shape and np.allclose(a.low, b.low) and np.allclose(a.high, b.high))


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
                         f"{_expected_vecnormalize(model_path, env_id)}); refusing to act on "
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
    obs_space, act_space, digest = _reference_spaces(
        {k: v for k, v in run_kwargs.items() if k in space_kwargs}, env_id)
    if plant_params is not None:
        digest = plant_params.digest()
    if not _same_box(model.observation_space, obs_space):
        raise ValueError(f"{model_path}: observation space {model.observation_space} does not "
                         f"match {env_id}'s {obs_space}")
    if not _same_box(model.action_space, act_space):
        raise ValueError(f"{model_path}: action space {model.action_space} does not match "
                         f"{env_id}'s {act_space}")
    if meta.get("plant_digest"):  # early, as at every reset (SB3Policy.check_env)
        where = "plant_params'" if plant_params is not None else "the default plant's"
        check_values(f"{model_path}", {"plant": meta["plant_digest"]}, {"plant": digest},
                     allow, where)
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
        plant_params: the :class:`eye_gym.PlantParams` the policy will act on (None: the
            default plant); its digest is checked against the metadata's at once.
        allow_mismatch: task conditions (:data:`eye_gym.agents.conditions.CONDITION_NAMES`:
            ``"control_dt_ms"``, ``"integrator"``, ``"plant"``, ``"cost"``,
            ``"pretension_theta"``, ``"u_max"``, ``"motor_noise"``; or ``"all"``) in which the
            env may differ from the training env. Without it every ``reset`` on an env that
            differs in one raises :class:`eye_gym.agents.conditions.ConditionMismatch`; with
            it the differences go into ``plan_info["training_mismatch"]`` of every record.
            ``"plant"`` also skips the check against ``plant_params`` (robustness studies).
        allow_missing_metadata: load a model without ``metadata.json`` (absolute actions, no
            condition checks; the records say so) instead of refusing it.

    Raises:
        ValueError: unknown algo, missing/corrupt file, no ``metadata.json`` (unless
            allowed), a model of another algorithm, spaces that differ from BioEye-v0's, or a
            plant digest that differs from the metadata's (unless ``"plant"`` is allowed).
    """
    name = str(algo).lower()
    algo = AGENT_ALGOS.get(name, name)
    model, obs_rms, clip_obs, eps, metadata = load_artifacts(
        algo, path, which, plant_params, allow_mismatch=allow_mismatch,
        allow_missing_metadata=allow_missing_metadata,
        shipped=name if name != algo else None)
    return SB3Policy(model, name, obs_rms, clip_obs, eps, deterministic, metadata,
                     allow_mismatch)


def _expected_vecnormalize(model_path: Path, env_id: str = ENV_ID) -> str:
    stem, d = model_path.stem, model_path.parent
    if stem.startswith("rl_model_") and stem.endswith("_steps"):
        return str(d / (stem.replace("rl_model_", "rl_model_vecnormalize_", 1) + ".pkl"))
    if stem == "model":
        return str(d / "vecnormalize.pkl")
    return f"{d / 'best_vecnormalize.pkl'} or {d / env_id / 'vecnormalize.pkl'}"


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
    from eye_gym import PLAN_ENV_ID

    return f"{algo}-plan" if env_id == PLAN_ENV_ID else str(algo)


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
    if model.name == "best_model.zip" and metadata.get("best"):
        metadata["model_num_timesteps"] = metadata["best"]["num_timesteps"]
    elif model.stem.startswith("rl_model_") and model.stem.endswith("_steps"):
        metadata["model_num_timesteps"] = int(model.stem.split("_")[-2])
    else:
        metadata["model_num_timesteps"] = metadata.get("num_timesteps")
    (out / METADATA_FILE).write_text(json.dumps(metadata, indent=2, sort_keys=True) + "\n")
    return out


def _initial_agent_metadata(run_dir: Path, env_id: str = ENV_ID, depth: int = 0) -> dict | None:
    """The ``metadata.json`` of the agent a zoo run was continued from (``-i``; its
    ``trained_agent`` in ``<run>/<env_id>/args.yml``) with the path, or None; a chain of
    ``-i`` runs nests, each level with its own ``initialised_from`` (up to 16 levels)."""
    args = run_dir / env_id / "args.yml"
    if depth >= 16:
        return None
    if not args.is_file():
        return None
    agent = read_zoo_config(args).get("trained_agent") or ""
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


def _wall_time_at(run_dir: Path, steps: np.ndarray) -> np.ndarray:
    """Wall time (s) of a run at each of ``steps`` from its Monitor CSV (episode lengths ``l``
    summed in the order the episodes ended, their end times ``t``); NaN without a CSV."""
    files = sorted(run_dir.glob("*monitor.csv"))
    if not files:
        return np.full(len(steps), np.nan)
    import pandas as pd

    df = pd.concat([pd.read_csv(f, skiprows=1) for f in files]).sort_values("t")
    return np.interp(steps, np.cumsum(df["l"].to_numpy()), df["t"].to_numpy())


def _chain_curve(spec: str | Path) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
    """(algo, eval steps, eval returns, wall time (s)) of one run, or of a chain of runs
    ``"A+B"`` where B was started with ``-i`` from A: the zoo counts B's steps from 0 again, so
    B's steps and wall times are offset by A's at the model B started from (the checkpoint
    ``rl_model_<N>_steps.zip`` of B's ``args.yml``: A's evaluations after N are dropped; A's
    final model: A's ``num_timesteps`` and ``wall_time_s``, else its last eval and Monitor
    time)."""
    algo = None
    steps: list[np.ndarray] = []
    returns: list[np.ndarray] = []
    wall: list[np.ndarray] = []
    step0 = wall0 = 0.0
    runs = [Path(p) for p in str(spec).split("+")]
    for k, d in enumerate(runs):
        ev = np.load(d / "evaluations.npz")
        meta_path = d / METADATA_FILE
        meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        algo = algo or meta.get("algo", d.parent.name)
        t = ev["timesteps"]
        w = _wall_time_at(d, t)
        r = ev["results"]
        end_step = float(meta.get("num_timesteps") or t[-1])
        end_wall = float(meta.get("wall_time_s") or w[-1])
        if k + 1 < len(runs):  # where the next run started from
            args = runs[k + 1] / ENV_ID / "args.yml"
            agent = Path(read_zoo_config(args).get("trained_agent") or "") \
                if args.is_file() else Path()
            if agent.stem.startswith("rl_model_") and agent.stem.endswith("_steps"):
                end_step = float(agent.stem.split("_")[-2])
                end_wall = float(_wall_time_at(d, np.array([end_step]))[0])
                keep = t <= end_step
                t, w, r = t[keep], w[keep], r[keep]
        steps.append(t + step0)
        returns.append(r.mean(axis=1))
        wall.append(w + wall0)
        step0 += end_step
        wall0 += end_wall
    return algo, np.concatenate(steps), np.concatenate(returns), np.concatenate(wall)


def learning_curves(run_dirs: Sequence[str | Path]) -> dict[str, dict[str, np.ndarray]]:
    """Eval return (= -J on the 24-target set) against steps and wall time, grouped by
    algorithm: ``{algo: {"steps": (n,), "returns": (n_seeds, n), "wall_s": (n_seeds, n)}}``,
    truncated to the shortest run. An entry ``"A+B"`` is one seed trained in two runs, B
    continuing A with ``-i`` (:func:`_chain_curve`)."""
    groups: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
    for spec in run_dirs:
        algo, steps, returns, wall = _chain_curve(spec)
        groups.setdefault(algo, []).append((steps, returns, wall))
    out = {}
    for algo, runs in groups.items():
        n = min(len(t) for t, _, _ in runs)
        out[algo] = {"steps": runs[0][0][:n], "returns": np.stack([r[:n] for _, r, _ in runs]),
                     "wall_s": np.stack([w[:n] for _, _, w in runs])}
    return out


def plot_learning_curves(run_dirs: Sequence[str | Path], out: str | Path,
                         references: dict[str, float] | None = None) -> Path:
    """Mean +/- std over seeds of the eval cost J = -return (24-target zero-initial set,
    exact cost, deterministic policy), log scale, one column per algorithm: against env steps
    (top) and against wall time (bottom, each seed its own line); thin lines are the single
    seeds; ``references`` draws horizontal lines (label -> J)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = learning_curves(run_dirs)
    fig, axes = plt.subplots(2, len(curves), figsize=(5.2 * len(curves), 7.4), squeeze=False)
    for k, (algo, c) in enumerate(sorted(curves.items())):
        J = -c["returns"]
        m, s = J.mean(0), J.std(0)
        ax, axt = axes[0, k], axes[1, k]
        for run, wall in zip(J, c["wall_s"], strict=True):
            ax.plot(c["steps"], run, lw=0.6, alpha=0.5, color="C0")
            axt.plot(wall / 60.0, run, lw=0.8, alpha=0.8, color="C0")
        ax.plot(c["steps"], m, lw=2, color="C0", label=f"mean of {len(J)} seeds")
        ax.fill_between(c["steps"], np.maximum(m - s, 1e-3), m + s, alpha=0.25, color="C0",
                        label="+/- 1 std over seeds")
        for a_ in (ax, axt):
            for i, (label, value) in enumerate((references or {}).items()):
                a_.axhline(value, ls="--", lw=1, color=f"C{i + 1}", label=label)
            a_.set_yscale("log")
            a_.set_ylabel("J = -eval return (24 targets, lower is better)")
            a_.grid(alpha=0.3, which="both")
            a_.legend(fontsize=8, loc="upper right")
        ax.set_xlabel("environment steps")
        axt.set_xlabel("wall time (min, this run's machine)")
        ax.set_title(f"{algo.upper()} on BioEye-v0")
    fig.tight_layout()
    from eye_gym.analysis.figures import save_figure

    return save_figure(fig, out, dpi=120)
