"""The episode runner: plays any :class:`eye_gym.agents.base.SaccadePolicy` through the Gymnasium
env on fixed saccades, records everything the analysis suite needs, and reads and writes the
records.

:func:`run_saccade` plays one episode, :func:`run_set` a saccade set in one sequence,
:func:`run_group` one (policy, set, sequence) group from picklable factories (what
``evaluate.py`` sends to its worker processes). Every caller that plays episodes for scoring
(``evaluate.py``, :func:`eye_gym.evaluation.score`, the tests, behaviour cloning's teacher, the
learning curves) uses these; there is no other episode loop. It also owns the record files:
their fingerprint (:func:`group_fingerprint`, :func:`fingerprint_differences`) and their atomic
writing and checked reading (:func:`save_records`, :func:`load_records`; the atomic writes
themselves are :mod:`eye_gym.files`).

The layers above it: :mod:`eye_gym.evaluation` (:func:`~eye_gym.evaluation.score`: any policy,
callable or SB3 model through this runner and the analysis suite, with its gap to plant-sqp;
it also re-exports this module's names) and ``evaluate.py`` (:mod:`eye_gym.cli.evaluate`, the
command line: policies, sets, worker processes, the output folder). This module imports
neither, so the controllers and the analysis can use it.

Every policy, RL or optimal control, runs the same way: ``env.reset(options={"goal": ...,
"start": ...})``, ``policy.reset(env.unwrapped, obs, info)``, then ``policy.act(obs)`` per control
step until the episode terminates. The record keeps the state after every control step, the
commands and tensions, the rewards, and the paper cost recomputed from the trajectory by
:func:`eye_gym.cost.episode_cost`; the runner checks that the summed reward equals ``-J``.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from eye_gym import rotations as rot
from eye_gym.cost import REWARD_TERMS, CostParams, episode_cost
from eye_gym.files import to_jsonable, write_json
from eye_gym.params import PlantParams
from eye_gym.saccade_sets import SEQUENCES, Saccade, SaccadeSet

MAX_STEPS = 100_000
"""Safety cap on control steps per episode (the env terminates after at most T_max + W)."""

REWARD_TOLERANCE = 1e-9
"""Relative tolerance of the check sum(rewards) == -J."""

_ARRAYS = ("goal_azel", "goal_rotvec", "start_quat", "u_hold", "quat", "rotvec", "omega",
           "commands", "tension", "actions", "rewards")


@dataclass
class SaccadeRecord:
    """One saccade played through the env. Per-step arrays have one row per control step
    (row k = state after command k, time (k + 1) dt_ms).

    | field | shape / type | unit |
    |---|---|---|
    | ``policy``, ``set_name``, ``sequence``, ``label`` | str | |
    | ``index`` | int | position in the set |
    | ``goal_azel`` | (2,) | deg (azimuth right +, elevation up +) |
    | ``goal_rotvec`` | (3,) | rad/2, the zero-torsion goal x_G |
    | ``start_quat`` | (4,) | orientation at rest before the first command |
    | ``dt_ms`` | float | control period |
    | ``quat`` / ``rotvec`` / ``omega`` | (n, 4) / (n, 3) / (n, 3) | -, rad/2, rad/s (eye frame) |
    | ``commands`` / ``tension`` | (n, 6) | rad / N, IR..SO |
    | ``actions`` | (n, 6) | normalised actions sent to the env |
    | ``rewards`` | (n, 4) | per-step reward terms (:data:`eye_gym.cost.REWARD_TERMS`: duration, |
    | | | accuracy, energy, fixation; records written before J_F have 3 columns) |
    | ``u_hold`` | (6,) | rad, pretension at the start (action 0) |
    | ``cost`` | dict | :class:`eye_gym.cost.CostTerms` of the trajectory (J, J_*, T, T_ms) |
    | ``weighted`` | dict | lambda-weighted terms (duration, accuracy, energy, fixation) |
    | ``reward_sum`` | float | sum of the env's rewards (== -cost["J"]) |
    | ``plan_time_s`` / ``act_time_s`` | float | s in ``policy.reset`` / in all ``policy.act`` |
    | ``info`` | dict | the env's info at termination (gaze_error_deg, is_success, ...) |
    | ``plan_info`` | dict | the policy's ``plan_info`` (if any), JSON-safe |
    | ``fingerprint`` | dict | :func:`group_fingerprint` of the group (set by :func:`run_set`) |
    """

    policy: str
    set_name: str
    sequence: str
    index: int
    label: str
    goal_azel: np.ndarray
    goal_rotvec: np.ndarray
    start_quat: np.ndarray
    dt_ms: float
    quat: np.ndarray
    rotvec: np.ndarray
    omega: np.ndarray
    commands: np.ndarray
    tension: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    u_hold: np.ndarray
    cost: dict
    weighted: dict
    cost_params: dict
    reward_sum: float
    plan_time_s: float
    act_time_s: float
    info: dict = field(default_factory=dict)
    plan_info: dict = field(default_factory=dict)
    fingerprint: dict = field(default_factory=dict)
    """What produced the record (:func:`group_fingerprint`); empty for a bare
    :func:`run_saccade` and in records written before fingerprints existed."""

    @property
    def n_steps(self) -> int:
        return len(self.quat)

    @property
    def J(self) -> float:
        return float(self.cost["J"])

    @property
    def start_azel(self) -> tuple[float, float]:
        az, el = rot.gaze_to_azel(rot.gaze_direction(self.start_quat))
        return float(az), float(el)

    @property
    def slack_samples(self) -> int:
        """Control samples at which at least one cable was slack."""
        return int(np.sum(np.any(self.tension <= 0.0, axis=1)))

    @property
    def min_tension(self) -> float:
        return float(np.min(self.tension))

    def to_dict(self, arrays: bool = True) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        if not arrays:
            for k in ("quat", "rotvec", "omega", "commands", "tension", "actions", "rewards"):
                d.pop(k)
        return to_jsonable(d, max_size=10**9)

    @classmethod
    def from_dict(cls, d: dict) -> SaccadeRecord:
        kw = dict(d)
        for k in _ARRAYS:
            kw[k] = np.asarray(kw[k], float)
        return cls(**kw)


def _plan_info(policy) -> dict:
    info = getattr(policy, "plan_info", None)
    return to_jsonable(dict(info)) if isinstance(info, dict) else {}


def run_saccade(env, policy, goal, start="zero", *, policy_name: str | None = None,
                set_name: str = "", sequence: str = "", index: int = 0, label: str = "",
                seed: int | None = None, check_reward: bool = True) -> SaccadeRecord:
    """Play one saccade and record it.

    Args:
        env: ``gymnasium.make("BioEye-v0", ...)`` or a :class:`eye_gym.envs.BioEyeEnv`.
        policy: a :class:`eye_gym.agents.base.SaccadePolicy`.
        goal: (azimuth, elevation) deg.
        start: ``"zero"``, ``"continuous"``, ``"random"``, (azimuth, elevation) deg or a
            quaternion (passed to ``env.reset`` as ``options["start"]``).
        seed: passed to ``env.reset`` (only matters for random starts / goals).
        check_reward: raise ``RuntimeError`` unless sum(rewards) == -J (relative 1e-9).

    Returns:
        The :class:`SaccadeRecord` (its ``fingerprint`` is left empty: :func:`run_set` sets it).

    Raises:
        ValueError: a goal or start the env rejects.
        RuntimeError: the reward check fails, or the episode does not end.
    """
    base = env.unwrapped
    obs, info = env.reset(seed=seed, options={"goal": tuple(float(g) for g in goal),
                                              "start": start})
    t0 = time.perf_counter()
    policy.reset(base, obs, info)
    plan_time = time.perf_counter() - t0
    start_quat = base.start_state.quat.copy()
    u_hold = base.u_hold
    rows: dict[str, list] = {k: [] for k in ("quat", "rotvec", "omega", "commands", "tension",
                                             "actions", "rewards", "elastic_torque")}
    act_time = 0.0
    reward_sum = 0.0
    terminated = truncated = False
    for _ in range(MAX_STEPS):
        t1 = time.perf_counter()
        a = np.asarray(policy.act(obs), np.float32)
        act_time += time.perf_counter() - t1
        obs, r, terminated, truncated, info = env.step(a)
        reward_sum += r
        rows["quat"].append(info["quat"])
        rows["rotvec"].append(info["rotvec"])
        rows["omega"].append(info["omega"])
        rows["commands"].append(info["motor_angles"])
        rows["tension"].append(info["tension"])
        rows["elastic_torque"].append(info["elastic_torque"])
        rows["actions"].append(np.clip(a, -1.0, 1.0))
        rows["rewards"].append(tuple(info[f"reward_{k}"] for k in REWARD_TERMS))
        if terminated or truncated:
            break
    else:
        raise RuntimeError(f"episode did not terminate within {MAX_STEPS} steps")
    arr = {k: np.asarray(v, float) for k, v in rows.items()}
    torque = arr.pop("elastic_torque")  # J_F's hold part; not a record field (from quat, u)
    terms = episode_cost(arr["rotvec"], arr["omega"], arr["commands"], u_hold,
                         base.goal_rotvec, base.control_dt_ms, base.cost, tension=arr["tension"],
                         torque=torque)
    if check_reward and terminated and \
            abs(reward_sum + terms.J) > REWARD_TOLERANCE * max(1.0, abs(terms.J)):
        raise RuntimeError(f"sum of rewards {reward_sum!r} != -J = {-terms.J!r} "
                           f"(saccade {label or index})")
    final = {k: v for k, v in info.items() if k not in ("quat", "rotvec", "omega")}
    final["terminated"] = bool(terminated)
    final["truncated"] = bool(truncated)
    return SaccadeRecord(
        policy=policy_name or getattr(policy, "name", type(policy).__name__),
        set_name=set_name, sequence=sequence, index=int(index), label=label,
        goal_azel=np.asarray(base.goal_azel, float).copy(),
        goal_rotvec=np.asarray(base.goal_rotvec, float).copy(),
        start_quat=start_quat, dt_ms=float(base.control_dt_ms), u_hold=u_hold,
        cost=terms.to_dict(), weighted=terms.weighted(base.cost),
        cost_params=base.cost.to_dict(), reward_sum=float(reward_sum),
        plan_time_s=float(plan_time), act_time_s=float(act_time),
        info=to_jsonable(final), plan_info=_plan_info(policy), **arr)


def run_set(env, policy, saccades: SaccadeSet | Sequence[Saccade], sequence: str = "zero",
            progress: bool = True, *, policy_name: str | None = None, set_name: str | None = None,
            seed: int | None = 0, check_reward: bool = True) -> list[SaccadeRecord]:
    """Play a set of saccades in a sequence (one env and one policy, in order).

    Args:
        sequence: ``"zero"`` (each from primary), ``"continuous"`` (the first from its own
            start, each later one from where the previous ended: env start ``"continuous"``,
            or the policy's ``continuous_start``, e.g. ``"chain"`` for NARX-SQP) or ``"given"``
            (each from its own start).
        seed: passed to the first ``env.reset`` of the set (None: leave the env's generator).

    Returns:
        One record per saccade, each carrying the group's :func:`group_fingerprint`.
    """
    if sequence not in SEQUENCES:
        raise ValueError(f"sequence must be one of {SEQUENCES}, got {sequence!r}")
    items: Iterable[Saccade] = saccades.saccades if isinstance(saccades, SaccadeSet) else saccades
    items = list(items)
    if set_name is None:
        set_name = saccades.name if isinstance(saccades, SaccadeSet) else ""
    name = policy_name or getattr(policy, "name", type(policy).__name__)
    # taken before the first episode, while the policy is as it was built
    fingerprint = group_fingerprint(env, policy, items, sequence, seed, policy_name=name,
                                    set_name=set_name)
    out: list[SaccadeRecord] = []
    bar = tqdm(items, desc=f"{name} {set_name}/{sequence}", disable=not progress, leave=False,
               unit="sacc")
    for i, s in enumerate(bar):
        if sequence == "zero":
            start = "zero"
        elif sequence == "continuous":
            # a policy may ask for the paper's NARX chaining (state and command carried over)
            start = s.start if i == 0 else getattr(policy, "continuous_start", "continuous")
        else:
            start = s.start
        kw = dict(policy_name=name, set_name=set_name, sequence=sequence, index=i,
                  label=s.label, seed=seed if i == 0 else None, check_reward=check_reward)
        # a continuous sequence whose last saccade ended where no start is valid (outside the
        # oculomotor range: a floor baseline can throw the eye anywhere) restarts from primary
        why = env.unwrapped.carried_start_problem(start) \
            if sequence == "continuous" and i > 0 and isinstance(start, str) else None
        rec = run_saccade(env, policy, s.goal_azel, "zero" if why else start, **kw)
        if why:
            rec.info["restarted_from_primary"] = why
        rec.fingerprint = fingerprint
        out.append(rec)
    return out


# --- fingerprints -----------------------------------------------------------------------------

FINGERPRINT_FORMAT = 1
"""Version of the :func:`group_fingerprint` layout (a record of another format is not reused)."""

_COST_KWARGS = ("cost", "lambda_accuracy", "lambda_duration", "lambda_energy", "beta",
                "omega_scale")
"""Env arguments that only set the cost: the fingerprint keeps the resulting cost parameters
instead, so that ``cost:"paper-linear"`` and the same weights given one by one agree."""

_NOT_RESULTS = ("render_mode",)
"""Env arguments that cannot change a result."""


def _digest(obj) -> str:
    """Short SHA-256 of a JSON-able object (keys sorted) or of bytes."""
    blob = obj if isinstance(obj, bytes) else json.dumps(to_jsonable(obj, max_size=10**9),
                                                          sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def _canonical(obj):
    """JSON round trip, so that a fingerprint compares equal to the one read from a file."""
    return json.loads(json.dumps(to_jsonable(obj, max_size=10**9), sort_keys=True))


def env_settings(env) -> dict:
    """Every constructor argument of the env that can change a result, defaults included.

    Read from the arguments the env was built with (``EzPickle``, else ``env.spec.kwargs``) and
    bound to its signature, so a new keyword of :class:`eye_gym.envs.BioEyeEnv` is covered
    without a change here. The plant parameters and cost arguments are left out: the plant
    digest and the cost parameters in :func:`group_fingerprint` stand for them.
    """
    base = getattr(env, "unwrapped", env)
    args = getattr(base, "_ezpickle_args", None)
    kwargs = getattr(base, "_ezpickle_kwargs", None)
    if args is None and kwargs is None:
        spec = getattr(env, "spec", None)
        args, kwargs = (), dict(getattr(spec, "kwargs", None) or {})
    try:
        bound = inspect.signature(type(base)).bind_partial(*(args or ()), **(kwargs or {}))
        bound.apply_defaults()
        values = dict(bound.arguments)
    except (TypeError, ValueError):  # not introspectable: what was given
        values = dict(kwargs or {})
    skip = set(_COST_KWARGS) | set(_NOT_RESULTS) | {"plant_params"}
    return {k: v for k, v in values.items() if k not in skip}


def policy_fingerprint(policy, name: str | None = None) -> dict:
    """Name and version of a policy.

    ``package_version`` is ``eye_gym.__version__``; ``version`` the policy's own ``version``
    attribute (None where it has none); ``settings`` its public scalar attributes (e.g.
    ``n_durations`` of linear-qp, ``deterministic`` of an RL agent). A trained agent (an object
    with ``model.policy.state_dict()``, i.e. Stable-Baselines3) adds ``model_digest``, a hash of
    its network weights and observation-normalisation statistics, and ``metadata_digest``, a
    hash of its training metadata, so a retrained agent with the same name is told apart.
    """
    from eye_gym import __version__

    settings = {}
    for k, v in sorted(vars(policy).items()) if hasattr(policy, "__dict__") else ():
        if k.startswith("_") or k == "name":
            continue
        if isinstance(v, (bool, int, float, str, type(None))) or (
                isinstance(v, tuple) and all(isinstance(x, (bool, int, float, str)) for x in v)):
            settings[k] = v
        elif isinstance(v, CostParams):  # e.g. planning weights other than the env's
            settings[k] = v.to_dict()
        elif isinstance(v, PlantParams):
            settings[k] = v.digest()
    fp = {"name": name or getattr(policy, "name", type(policy).__name__),
          "class": f"{type(policy).__module__}.{type(policy).__qualname__}",
          "package_version": __version__, "version": getattr(policy, "version", None),
          "settings": settings}
    model = getattr(policy, "model", None)
    state_dict = getattr(getattr(model, "policy", None), "state_dict", None)
    if callable(state_dict):
        h = hashlib.sha256()
        for k, t in state_dict().items():
            h.update(k.encode())
            h.update(np.ascontiguousarray(t.detach().cpu().numpy()).tobytes())
        for attr in ("_mean", "_std"):  # VecNormalize statistics, if any
            a = getattr(policy, attr, None)
            if a is not None:
                h.update(np.ascontiguousarray(a, np.float64).tobytes())
        fp["model_digest"] = h.hexdigest()[:16]
    metadata = getattr(policy, "metadata", None)
    if isinstance(metadata, dict):
        fp["metadata_digest"] = _digest(metadata)
    return fp


def saccades_fingerprint(saccades: SaccadeSet | Sequence[Saccade], sequence: str,
                         seed: int | None, set_name: str | None = None) -> dict:
    """Name, size and content (goals, starts, labels) of a saccade list and how it is run."""
    items = list(saccades.saccades if isinstance(saccades, SaccadeSet) else saccades)
    if set_name is None:
        set_name = saccades.name if isinstance(saccades, SaccadeSet) else ""
    return {"set": set_name, "sequence": sequence, "seed": seed, "n": len(items),
            "content_digest": _digest([s.to_dict() for s in items])}


def group_fingerprint(env, policy, saccades: SaccadeSet | Sequence[Saccade], sequence: str,
                      seed: int | None = 0, *, policy_name: str | None = None,
                      set_name: str | None = None) -> dict:
    """What determines the records of one (policy, set, sequence) group.

    Returns:
        A JSON-safe dict: ``format``, ``policy`` (:func:`policy_fingerprint`), ``cost`` (the
        env's :class:`eye_gym.cost.CostParams` fields), ``env`` (:func:`env_settings`),
        ``plant_digest`` (:meth:`eye_gym.params.PlantParams.digest`; of the nominal plant of
        a randomised env) and ``saccades``
        (:func:`saccades_fingerprint`). Two runs with equal fingerprints give equal records.
    """
    base = getattr(env, "unwrapped", env)
    # a randomised env's own plant changes every episode: its nominal one (and the
    # plant_randomization of env_settings) determine the records
    plant = getattr(base, "nominal_plant", None) or getattr(base, "plant", None)
    cost = getattr(base, "cost", None)
    return _canonical({
        "format": FINGERPRINT_FORMAT,
        "policy": policy_fingerprint(policy, policy_name),
        "cost": cost.to_dict() if hasattr(cost, "to_dict") else None,
        "env": env_settings(env),
        "plant_digest": plant.params.digest() if plant is not None else None,
        "saccades": saccades_fingerprint(saccades, sequence, seed, set_name),
    })


def fingerprint_differences(stored: dict, expected: dict, prefix: str = "") -> list[str]:
    """Fields that differ between two fingerprints, as ``"path: stored value != expected"``
    lines (dotted paths, e.g. ``"cost.lambda_energy: 0.67 != 1.0"``); empty when equal."""
    out = []
    for k in sorted(set(stored) | set(expected), key=str):
        path = f"{prefix}{k}"
        a, b = stored.get(k, "<missing>"), expected.get(k, "<missing>")
        if isinstance(a, dict) and isinstance(b, dict):
            out += fingerprint_differences(a, b, path + ".")
        elif a != b:
            out.append(f"{path}: {a!r} != {b!r}")
    return out


# --- files ------------------------------------------------------------------------------------

class RecordFileError(ValueError):
    """A record file that cannot be read back (truncated, not JSON, not records)."""


def save_records(path: str | Path, records: Sequence[SaccadeRecord]) -> Path:
    """A group's records as one JSON list (full arrays), written atomically."""
    return write_json(path, [r.to_dict() for r in records])


def load_records(path: str | Path) -> list[SaccadeRecord]:
    """Records written by :func:`save_records`.

    Raises:
        FileNotFoundError: no such file.
        RecordFileError: the file is truncated, not JSON, or not a list of records; the message
            names the file.
    """
    path = Path(path)
    text = path.read_text()
    try:
        rows = json.loads(text)
    except json.JSONDecodeError as e:
        raise RecordFileError(
            f"{path} is not a complete record file ({len(text)} bytes; JSON error at char "
            f"{e.pos}: {e.msg}); delete it to run the group again") from e
    if not isinstance(rows, list):
        raise RecordFileError(f"{path} holds a {type(rows).__name__}, not a list of records")
    try:
        return [SaccadeRecord.from_dict(r) for r in rows]
    except (TypeError, KeyError, ValueError) as e:
        raise RecordFileError(f"{path} does not hold saccade records: {e}") from e


# --- groups -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class GroupTask:
    """One (policy, set, sequence) group, described by picklable factories so that it can run
    in a worker process (``concurrent.futures.ProcessPoolExecutor``).

    Attributes:
        make_env: builds a fresh env, e.g. ``functools.partial(gym.make, "BioEye-v0", ...)``.
        make_policy: builds a fresh policy, e.g. ``functools.partial(registry.make_policy,
            "linear-qp")``.
        policy_name: name written into the records.
        saccades: the set (or list) to play.
        sequence: ``"zero"``, ``"continuous"`` or ``"given"``.
        seed: seed of the group's first ``env.reset`` (:func:`run_set`).
    """

    make_env: Callable
    make_policy: Callable
    policy_name: str
    saccades: SaccadeSet | tuple[Saccade, ...]
    sequence: str
    seed: int | None = 0


def run_group(task: GroupTask, progress: bool = False) -> list[SaccadeRecord]:
    """Play one group with a fresh env and a fresh policy (:func:`run_set`).

    Nothing is shared with any other group, so the records are the same whether the groups run
    one after another or in parallel processes, and in any order.
    """
    env = task.make_env()
    try:
        policy = task.make_policy()
        return run_set(env, policy, task.saccades, task.sequence, progress,
                       policy_name=task.policy_name, seed=task.seed)
    finally:
        env.close()


def run_group_timed(task: GroupTask, progress: bool = False) -> tuple[list[SaccadeRecord], float]:
    """(records, wall seconds) of :func:`run_group`."""
    records, seconds = timed_call(run_group, task, progress)
    return records, seconds


def timed_call(fn: Callable, *args, **kwargs) -> tuple[object, float]:
    """(``fn(*args, **kwargs)``, wall seconds): a picklable wrapper for worker processes."""
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0
