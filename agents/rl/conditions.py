"""The conditions a trained agent learned its task under, and the check where it meets an env.

An RL agent learned one task: a control period, an action map (``u_max`` and the pretension of
Eq. (22) set the command of each action), a plant, a cost and a motor noise. Run under other
ones it still acts, but on a task it never saw (the shipped PPO at ``control_dt_ms=1``: J 0.878
-> 0.989, gaze error 0.22 -> 0.69 deg; at ``u_max=3``: 0.96 deg of error). Where its episodes
start and which goals it is given are the evaluation's choice: the agents are trained on a wide
start and goal distribution precisely so that they can be evaluated on other sets.

Every constructor argument of BioEye-v0 and BioEyePlan-v0 has one role in
:data:`ENV_ARGUMENT_ROLES` (a test checks the table against both signatures, so a new argument
must be classified):

* a **task condition** (:data:`CONDITIONS`), read from the unwrapped env by the condition's
  ``read``: ``control_dt_ms``, ``integrator``, ``plant`` (``plant_params``, compared by
  digest), ``cost`` (the preset and the weight overrides, compared field by field),
  ``pretension_theta``, ``u_max``, ``motor_noise``;
* an **evaluation** choice (:data:`EVALUATION_ARGUMENTS`): starts, goals, ranges, rendering;
* a **plan-shape** argument of BioEyePlan-v0 (:data:`PLAN_SHAPE_ARGUMENTS`): the policy carries
  it (``ppo-plan`` rebuilds its parametrisation from its metadata), so no env can differ in it.

:func:`training_conditions` reads an agent's from its ``metadata.json`` (``plant_digest``,
``cost_params``, ``task_conditions`` where recorded, else the training ``env_kwargs`` on top of
BioEye-v0's defaults). :func:`check` compares them with an env's when the policy meets it
(``SB3Policy.reset``, so an env built by hand is checked too); a difference is a
:class:`ConditionMismatch` (a ``ValueError``) naming each condition, its trained and its env
value, unless the condition is allowed explicitly (``allow_mismatch``: names of
:data:`CONDITION_NAMES`, or ``"all"``). Allowed differences are returned, and the policy puts
them in its ``plan_info["training_mismatch"]``, so every record (and ``evaluate.py``'s report)
says under which overridden conditions it was played.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from eye_gym import ENV_ID

EVALUATION = "evaluation"
PLAN_SHAPE = "plan-shape"
NOT_RECORDED = "<not recorded>"
"""The trained value of a condition the metadata does not record."""
NO_METADATA = "metadata"
"""Key of :func:`unchecked` in a ``training_mismatch`` record: the agent had no metadata."""


@dataclass(frozen=True)
class Condition:
    """One task condition: its name, the env arguments that set it, how to read it from an
    unwrapped BioEye env, and what it means to the agent."""

    name: str
    arguments: tuple[str, ...]
    read: Callable[[Any], Any]
    meaning: str


CONDITIONS: tuple[Condition, ...] = (
    Condition("control_dt_ms", ("control_dt_ms",), lambda e: float(e.control_dt_ms),
              "control period (ms): the step the agent acts at"),
    Condition("integrator", ("integrator",), lambda e: str(e.plant.integrator),
              "plant integrator"),
    Condition("plant", ("plant_params",), lambda e: e.plant.params.digest(),
              "plant parameters (their digest)"),
    Condition("cost", ("cost", "lambda_accuracy", "lambda_duration", "lambda_energy", "beta",
                       "omega_scale"), lambda e: e.cost.to_dict(),
              "cost parameters: the reward the agent maximised"),
    Condition("pretension_theta", ("pretension_theta",),
              lambda e: float(e.rows.pretension.theta),
              "theta of Eq. (22): the pretension, the command of action 0"),
    Condition("u_max", ("u_max",), lambda e: float(e.u_max),
              "largest motor angle (rad): the command of action +1"),
    Condition("motor_noise", ("motor_noise",), lambda e: float(e.motor_noise),
              "coefficient of the signal-dependent motor noise"),
)
CONDITION_NAMES: tuple[str, ...] = tuple(c.name for c in CONDITIONS)
"""What ``allow_mismatch`` may name (or ``"all"``)."""
_SCALAR = tuple(c for c in CONDITIONS if c.name not in ("plant", "cost"))
"""Conditions read from the training ``env_kwargs`` (plant and cost have their own records)."""

EVALUATION_ARGUMENTS: tuple[str, ...] = (
    "start_mode", "random_start_max_deg", "goal_amplitude_deg", "oculomotor_range_deg",
    "start_mixture", "render_mode")
"""Env arguments that choose starts and goals (or rendering): evaluation may set them freely."""
PLAN_SHAPE_ARGUMENTS: tuple[str, ...] = (
    "n_basis", "basis_width", "plan_duration_ms", "weight_max_rad", "plan_duration_prior")
"""BioEyePlan-v0 arguments that define the plan parametrisation: the plan agent carries them."""

ENV_ARGUMENT_ROLES: dict[str, str] = {
    **{a: c.name for c in CONDITIONS for a in c.arguments},
    **dict.fromkeys(EVALUATION_ARGUMENTS, EVALUATION),
    **dict.fromkeys(PLAN_SHAPE_ARGUMENTS, PLAN_SHAPE),
}
"""Every BioEye-v0 / BioEyePlan-v0 constructor argument -> the task condition it sets, or
:data:`EVALUATION` or :data:`PLAN_SHAPE` (module docstring)."""


class ConditionMismatch(ValueError):
    """A policy meets an env whose task conditions differ from its training ones.

    Attributes:
        policy: the policy's name.
        mismatches: ``{key: (trained, env)}``, keys a condition name or ``"cost.<field>"``.
        conditions: the condition names to allow to run it anyway, in table order.
    """

    def __init__(self, policy: str, mismatches: Mapping[str, tuple[Any, Any]],
                 where: str = "this env's") -> None:
        self.policy = policy
        self.mismatches = dict(mismatches)
        self.conditions = tuple(n for n in CONDITION_NAMES
                                if any(condition_of(k) == n for k in self.mismatches))
        super().__init__(
            f"{policy} was trained under other conditions than {where}: "
            f"{describe(self.mismatches)}. Starts and goals may differ from training, these "
            f"may not: they define the task it learned. To run it anyway, allow them "
            f"explicitly: allow_mismatch={self.conditions!r} (load_policy / make_policy(name, "
            f"rl={{'allow_mismatch': ...}}); evaluate.py --allow-env-mismatch "
            f"{' '.join(self.conditions)})")


def condition_of(key: str) -> str:
    """The condition of a mismatch key (``"cost.beta"`` -> ``"cost"``)."""
    return key.split(".", 1)[0]


def allowed_conditions(allow: str | Iterable[str] | None) -> tuple[str, ...]:
    """``allow_mismatch`` as a tuple of condition names in table order.

    Args:
        allow: None (nothing), a name of :data:`CONDITION_NAMES`, ``"all"``, or several.

    Raises:
        TypeError: not a string or an iterable of strings.
        ValueError: an unknown name.
    """
    if allow is None:
        return ()
    names = (allow,) if isinstance(allow, str) else allow
    try:
        names = tuple(names)
    except TypeError:
        raise TypeError(f"allow_mismatch must be a condition name, 'all' or a sequence of "
                        f"them, got {allow!r}") from None
    for n in names:
        if not isinstance(n, str) or (n not in CONDITION_NAMES and n != "all"):
            raise ValueError(f"allow_mismatch: unknown condition {n!r}; allowed: "
                             f"{', '.join(CONDITION_NAMES)} or 'all'")
    return CONDITION_NAMES if "all" in names else tuple(c for c in CONDITION_NAMES
                                                        if c in names)


def env_conditions(env) -> dict[str, Any]:
    """The task conditions of an env (``env.unwrapped``: a :class:`eye_gym.envs.BioEyeEnv`).

    Raises:
        ValueError: the env is not a BioEye env (a condition cannot be read).
    """
    base = getattr(env, "unwrapped", env)
    out = {}
    for c in CONDITIONS:
        try:
            out[c.name] = c.read(base)
        except AttributeError as e:
            raise ValueError(f"cannot read the {c.name} of {type(base).__name__} (an agent "
                             f"plays a {ENV_ID} env, eye_gym.envs.BioEyeEnv): {e}") from None
    return out


def training_conditions(metadata: Mapping[str, Any]) -> dict[str, Any]:
    """The task conditions an agent was trained under, from its ``metadata.json``.

    ``plant`` is its ``plant_digest``, ``cost`` its ``cost_params`` (fields it lacks, added to
    :class:`eye_gym.cost.CostParams` after it was trained, take their defaults), the others its
    ``task_conditions`` where recorded, else BioEye-v0 built with the task arguments of its
    ``env_kwargs`` (the training env's arguments; the others were the defaults). A record the
    metadata lacks is :data:`NOT_RECORDED`.

    Raises:
        ValueError: ``env_kwargs`` with an argument this eye_gym does not know or values
            BioEye-v0 rejects, or ``cost_params`` with unknown fields.
    """
    from eye_gym.cost import get_cost
    from eye_gym.envs.bioeye import BioEyeEnv

    out: dict[str, Any] = {}
    recorded = dict(metadata.get("task_conditions") or {})
    kwargs = metadata.get("env_kwargs")
    if kwargs is not None:
        unknown = sorted(k for k in kwargs if k not in ENV_ARGUMENT_ROLES)
        if unknown:
            from eye_gym.envs.plan import RENAMED_ARGUMENTS as RENAMED

            renamed = "".join(f"; {k} was renamed {RENAMED[k]} (issue 19): write that in the "
                              f"metadata's env_kwargs" for k in unknown if k in RENAMED)
            raise ValueError(f"the agent's metadata env_kwargs name {unknown}, arguments this "
                             f"eye_gym's envs do not have{renamed}")
        scalar = {k: v for k, v in kwargs.items()
                  if ENV_ARGUMENT_ROLES[k] in {c.name for c in _SCALAR}}
        try:
            env = BioEyeEnv(**scalar)
        except (TypeError, ValueError) as e:
            raise ValueError(f"the agent's metadata env_kwargs {scalar} are not valid "
                             f"{ENV_ID} arguments: {e}") from e
        derived = env_conditions(env)
    for c in _SCALAR:
        if c.name in recorded:
            out[c.name] = recorded[c.name]
        else:
            out[c.name] = derived[c.name] if kwargs is not None else NOT_RECORDED
    out["plant"] = metadata.get("plant_digest") or NOT_RECORDED
    cost = metadata.get("cost_params")
    if cost is None:
        out["cost"] = NOT_RECORDED
    else:
        try:
            out["cost"] = get_cost(dict(cost)).to_dict()
        except (TypeError, ValueError) as e:
            raise ValueError(f"the agent's metadata cost_params are not CostParams fields: "
                             f"{e}") from e
    return {c.name: out[c.name] for c in CONDITIONS}


def differences(trained: Mapping[str, Any], actual: Mapping[str, Any]) -> dict[str, tuple]:
    """``{key: (trained, actual)}`` for each condition in both that differs; the cost field by
    field (``"cost.<field>"``), the others whole.

    Values are compared exactly: both sides come from the same decimal literals through the
    same conversions (``float`` of a JSON number or an argument), so equal settings are equal
    bits and any other difference is a different task.
    """
    out: dict[str, tuple] = {}
    for name in CONDITION_NAMES:
        if name not in trained or name not in actual:
            continue
        a, b = trained[name], actual[name]
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            for f in sorted(set(a) | set(b)):
                if a.get(f, NOT_RECORDED) != b.get(f, NOT_RECORDED):
                    out[f"{name}.{f}"] = (a.get(f, NOT_RECORDED), b.get(f, NOT_RECORDED))
        elif a != b:
            out[name] = (a, b)
    return out


def check_values(policy: str, trained: Mapping[str, Any], actual: Mapping[str, Any],
                 allow: Iterable[str] = (), where: str = "this env's") -> dict[str, dict]:
    """The allowed differences between ``trained`` and ``actual`` conditions as
    ``{key: {"trained": ..., "env": ...}}`` (empty when they agree).

    Raises:
        ConditionMismatch: a difference in a condition ``allow`` does not name.
    """
    allow = set(allow)
    diff = differences(trained, actual)
    refused = {k: v for k, v in diff.items() if condition_of(k) not in allow}
    if refused:
        raise ConditionMismatch(policy, refused, where)
    return {k: {"trained": a, "env": b} for k, (a, b) in diff.items()}


def check(policy: str, trained: Mapping[str, Any] | None, env,
          allow: Iterable[str] = ()) -> dict[str, dict]:
    """:func:`check_values` of an agent's training conditions against an env's
    (:func:`env_conditions`); ``trained`` None (no metadata) checks nothing and returns
    :func:`unchecked`."""
    if trained is None:
        return unchecked()
    return check_values(policy, trained, env_conditions(env), allow)


def unchecked() -> dict[str, dict]:
    """The ``training_mismatch`` record of an agent without metadata (nothing was checked)."""
    return {NO_METADATA: {"trained": "no metadata.json", "env": "conditions not checked"}}


def describe(mismatches: Mapping[str, Any]) -> str:
    """``"control_dt_ms: trained 3.0, env 1.0; u_max: trained 4.0, env 3.0"`` of a mismatch
    dict (values ``(trained, env)`` pairs or ``{"trained", "env"}`` records)."""
    parts = []
    for k, v in mismatches.items():
        a, b = (v["trained"], v["env"]) if isinstance(v, Mapping) else v
        if k == NO_METADATA:
            parts.append("no training metadata: the conditions were not checked and the "
                         "action map is the absolute one")
        else:
            parts.append(f"{k}: trained {a!r}, env {b!r}")
    return "; ".join(parts)


def records_mismatch(records: Iterable) -> dict[str, dict]:
    """The union of the ``plan_info["training_mismatch"]`` of saccade records (what the
    policy was allowed to differ in), in first-seen order."""
    out: dict[str, dict] = {}
    for r in records:
        for k, v in ((getattr(r, "plan_info", None) or {}).get("training_mismatch")
                     or {}).items():
            out.setdefault(k, v)
    return out
