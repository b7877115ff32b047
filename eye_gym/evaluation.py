"""The episode runner: plays any :class:`agents.base.SaccadePolicy` through the Gymnasium env on
fixed saccades and records everything the analysis suite needs.

Every policy, RL or optimal control, runs the same way: ``env.reset(options={"goal": ...,
"start": ...})``, ``policy.reset(env.unwrapped, obs, info)``, then ``policy.act(obs)`` per control
step until the episode terminates. The record keeps the state after every control step, the
commands and tensions, the rewards, and the paper cost recomputed from the trajectory by
:func:`eye_gym.cost.episode_cost`; the runner checks that the summed reward equals ``-J``.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from tqdm.auto import tqdm

from eye_gym import rotations as rot
from eye_gym.cost import episode_cost
from eye_gym.saccade_sets import SEQUENCES, Saccade, SaccadeSet

MAX_STEPS = 100_000
"""Safety cap on control steps per episode (the env terminates after at most T_max + W)."""

REWARD_TOLERANCE = 1e-9
"""Relative tolerance of the check sum(rewards) == -J."""

_ARRAYS = ("goal_azel", "goal_rotvec", "start_quat", "u_hold", "quat", "rotvec", "omega",
           "commands", "tension", "actions", "rewards")


def to_jsonable(x, max_size: int = 20_000):
    """numpy -> plain Python, recursively; arrays bigger than ``max_size`` become a note."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v, max_size) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v, max_size) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist() if x.size <= max_size else f"<array {x.shape} omitted>"
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    if hasattr(x, "to_dict"):
        return to_jsonable(x.to_dict(), max_size)
    return repr(x)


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
    | ``rewards`` | (n, 3) | per-step reward terms (duration, accuracy, energy) |
    | ``u_hold`` | (6,) | rad, pretension at the start (action 0) |
    | ``cost`` | dict | :class:`eye_gym.cost.CostTerms` of the trajectory (J, J_*, T, T_ms) |
    | ``weighted`` | dict | lambda-weighted terms (duration, accuracy, energy) |
    | ``reward_sum`` | float | sum of the env's rewards (== -cost["J"]) |
    | ``plan_time_s`` / ``act_time_s`` | float | s in ``policy.reset`` / in all ``policy.act`` |
    | ``info`` | dict | the env's info at termination (gaze_error_deg, is_success, ...) |
    | ``plan_info`` | dict | the policy's ``plan_info`` (if any), JSON-safe |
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
        policy: a :class:`agents.base.SaccadePolicy`.
        goal: (azimuth, elevation) deg.
        start: ``"zero"``, ``"continuous"``, ``"random"``, (azimuth, elevation) deg or a
            quaternion (passed to ``env.reset`` as ``options["start"]``).
        seed: passed to ``env.reset`` (only matters for random starts / goals).
        check_reward: raise ``RuntimeError`` unless sum(rewards) == -J (relative 1e-9).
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
                                             "actions", "rewards")}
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
        rows["actions"].append(np.clip(a, -1.0, 1.0))
        rows["rewards"].append((info["reward_duration"], info["reward_accuracy"],
                                info["reward_energy"]))
        if terminated or truncated:
            break
    else:
        raise RuntimeError(f"episode did not terminate within {MAX_STEPS} steps")
    arr = {k: np.asarray(v, float) for k, v in rows.items()}
    terms = episode_cost(arr["rotvec"], arr["omega"], arr["commands"], u_hold,
                         base.goal_rotvec, base.control_dt_ms, base.cost)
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
    """Play a set of saccades in a sequence.

    Args:
        sequence: ``"zero"`` (each from primary), ``"continuous"`` (the first from its own
            start, each later one from where the previous ended: env start ``"continuous"``,
            or the policy's ``continuous_start``, e.g. ``"chain"`` for NARX-SQP) or ``"given"``
            (each from its own start).
        seed: passed to the first ``env.reset`` of the set (None: leave the env's generator).
    """
    if sequence not in SEQUENCES:
        raise ValueError(f"sequence must be one of {SEQUENCES}, got {sequence!r}")
    items: Iterable[Saccade] = saccades.saccades if isinstance(saccades, SaccadeSet) else saccades
    items = list(items)
    if set_name is None:
        set_name = saccades.name if isinstance(saccades, SaccadeSet) else ""
    name = policy_name or getattr(policy, "name", type(policy).__name__)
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
        out.append(rec)
    return out
