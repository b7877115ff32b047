"""Policies by name, with lazy imports (torch and the solvers load only when needed).

======================  ==========================================  ===================
name                    object                                      kind
======================  ==========================================  ===================
``zero``                :class:`eye_gym.agents.base.ZeroPolicy`             floor baseline
``random``              :class:`eye_gym.agents.base.RandomPolicy`           floor baseline
``linear-qp``           ``eye_gym.agents.linear_qp:LinearQPPolicy``         optimal control
``minvar-qp``           ``eye_gym.agents.minvar_qp:MinVarQPPolicy``         optimal control
``minvar-sqp``          ``eye_gym.agents.minvar_sqp:MinVarSQPPolicy``       optimal control
``narx-sqp``            ``eye_gym.agents.narx_sqp:NarxSQPPolicy``           optimal control
``plant-sqp``           ``eye_gym.agents.plant_sqp:PlantSQPPolicy``         optimal control
``plant-sqp-chain``     ``eye_gym.agents.plant_sqp:PlantSQPChainPolicy``    optimal control
``plant-mpc``           ``eye_gym.agents.plant_sqp:PlantMPCPolicy``         optimal control
``ppo`` / ``sac``       ``eye_gym.agents.rl.load_policy(algo, ...)``        RL (trained agent)
``ppo-plan``            ``eye_gym.agents.rl.plan.load_plan_policy``         RL over plans
``ppo-bc``              ``eye_gym.agents.rl.load_policy("ppo-bc")``         RL from a teacher
``ppo-noise``           ``eye_gym.agents.rl.load_policy("ppo-noise")``      RL under motor noise
``ppo-wrapped``         ``eye_gym.agents.rl.load_policy("ppo-wrapped")``    RL, wrapped cables
======================  ==========================================  ===================

``ppo-plan`` (kind ``"rl-plan"``) is trained on BioEyePlan-v0 (one whole open-loop plan per
episode, :mod:`eye_gym.envs.plan`): an amortised optimiser, reported apart from the pure-RL
agents (kind ``"rl"``), which act closed loop on BioEye-v0. ``ppo-bc`` (kind ``"rl-teacher"``)
is PPO initialised by behaviour cloning of linear-qp (:mod:`eye_gym.agents.rl.bc`), then
fine-tuned on the exact cost: it uses an optimal controller, so it is reported apart too.

:func:`make_policy` raises :class:`PolicyUnavailable` (with the list of what is available) when a
policy's module is not installed or its trained agent cannot be found.

Continuous sequences (:func:`eye_gym.evaluation.run_set`) follow each policy's
``continuous_start``: ``"continuous"`` starts each saccade at rest where the last one ended with
the pretension re-solved there (``linear-qp``, ``plant-sqp``, ``plant-mpc``, the RL agents);
``"chain"`` carries the whole plant state and the last command over (the paper's NARX protocol:
``narx-sqp``, ``plant-sqp-chain``). ``plant-sqp`` is the optimality reference of the first
protocol and ``plant-sqp-chain`` of the second, so each policy's gap is like for like.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable
from dataclasses import dataclass

from eye_gym import PLAN_ENV_ID
from eye_gym.agents.base import SaccadePolicy


class PolicyUnavailable(RuntimeError):
    """A known policy that cannot be built here (module missing, no trained agent)."""


@dataclass(frozen=True)
class PolicySpec:
    name: str
    module: str
    attr: str
    kind: str
    description: str
    default: bool = True
    """In ``evaluate.py``'s default list (False for policies too slow for its 2-minute run)."""


POLICIES: dict[str, PolicySpec] = {s.name: s for s in (
    PolicySpec("linear-qp", "eye_gym.agents.linear_qp", "LinearQPPolicy", "optimal-control",
               "the paper's linearised model + QP over durations (Section V-A, Alg. 1)"),
    PolicySpec("minvar-qp", "eye_gym.agents.minvar_qp", "MinVarQPPolicy", "optimal-control",
               "linear-qp on the expected cost under the env's motor_noise", default=False),
    PolicySpec("minvar-sqp", "eye_gym.agents.minvar_sqp", "MinVarSQPPolicy", "optimal-control",
               "plant-sqp on the sample-average expected cost under the env's motor_noise "
               "(~10-20 s per saccade)", default=False),
    PolicySpec("narx-sqp", "eye_gym.agents.narx_sqp", "NarxSQPPolicy", "optimal-control",
               "the paper's NARX network model + SQP (Section V-B; ~2 s per saccade on one "
               "core, so not in the default list)", default=False),
    PolicySpec("plant-sqp", "eye_gym.agents.plant_sqp", "PlantSQPPolicy", "optimal-control",
               "the optimum on the true nonlinear plant (exact adjoint gradients, multi-start; "
               "the optimality reference; continuous sequences re-solve the pretension)"),
    PolicySpec("plant-sqp-chain", "eye_gym.agents.plant_sqp", "PlantSQPChainPolicy",
               "optimal-control",
               "plant-sqp in the paper's chained continuous sequences (state and command carried "
               "over, like narx-sqp)", default=False),
    PolicySpec("plant-mpc", "eye_gym.agents.plant_sqp", "PlantMPCPolicy", "optimal-control",
               "receding horizon on the true plant: re-plans every k control steps from the "
               "env's current state", default=False),
    PolicySpec("ppo", "eye_gym.agents.rl", "load_policy", "rl",
               "trained PPO agent (Stable-Baselines3)"),
    PolicySpec("sac", "eye_gym.agents.rl", "load_policy", "rl",
               "trained SAC agent (Stable-Baselines3)"),
    PolicySpec("ppo-plan", "eye_gym.agents.rl.plan", "load_plan_policy", "rl-plan",
               f"trained PPO agent over whole open-loop plans ({PLAN_ENV_ID}): one forward "
               "pass per saccade"),
    PolicySpec("ppo-bc", "eye_gym.agents.rl", "load_policy", "rl-teacher",
               "PPO initialised by behaviour cloning of linear-qp, fine-tuned on the exact cost"),
    PolicySpec("ppo-noise", "eye_gym.agents.rl", "load_policy", "rl",
               "the shipped PPO fine-tuned under motor_noise='human' (closed loop against the "
               "noise; for noisy evaluations)", default=False),
    PolicySpec("ppo-wrapped", "eye_gym.agents.rl", "load_policy", "rl",
               "the shipped PPO fine-tuned on the wrapped-cable plant (PlantParams(cable_path="
               "'wrapped'); for that plant only, docs/wrapped.md)", default=False),
    PolicySpec("zero", "eye_gym.agents.base", "ZeroPolicy", "baseline", "holds the pretension"),
    PolicySpec("random", "eye_gym.agents.base", "RandomPolicy", "baseline",
               "uniform random actions"),
)}

DEFAULT_POLICIES: tuple[str, ...] = tuple(n for n, s in POLICIES.items() if s.default)
"""What ``evaluate.py`` runs without ``--policies`` (unavailable ones are skipped). ``plant-sqp``
is in it (~1.6 s of CPU per saccade, the default run's 48 saccades in about 40 s on two worker
processes), so every default run reports each policy's optimality gap. ``narx-sqp`` (~2-10 s per
saccade), ``minvar-qp``, ``minvar-sqp`` and ``ppo-noise`` (meaningful with ``motor_noise``
only), ``ppo-wrapped`` (the wrapped-cable plant only), ``plant-sqp-chain`` and
``plant-mpc`` are asked for by name."""


def module_available(name: str) -> bool:
    """True when the policy's module can be imported (without importing it)."""
    spec = _spec(name)
    try:
        return importlib.util.find_spec(spec.module) is not None
    except (ImportError, ValueError):
        return False


def _spec(name: str) -> PolicySpec:
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; known policies: {', '.join(POLICIES)}")
    return POLICIES[name]


def available_policies() -> list[str]:
    """Policies whose module is importable (an RL one may still lack a trained agent)."""
    return [n for n in POLICIES if module_available(n)]


def _load(spec: PolicySpec) -> Callable:
    if not module_available(spec.name):
        raise PolicyUnavailable(
            f"policy {spec.name!r} needs module {spec.module}, which is not available here; "
            f"available policies: {', '.join(available_policies())}")
    return getattr(importlib.import_module(spec.module), spec.attr)


def is_rl(name: str) -> bool:
    """Whether ``name`` is a trained agent (kind ``rl``, ``rl-plan`` or ``rl-teacher``)."""
    return _spec(name).kind.startswith("rl")


def _rl_agent(name: str) -> tuple[str, str]:
    """(SB3 algorithm, env id) of the trained agent ``name``."""
    from eye_gym import ENV_ID, PLAN_ENV_ID
    from eye_gym.agents.rl import AGENT_ALGOS

    if _spec(name).kind == "rl-plan":
        return name.removesuffix("-plan"), PLAN_ENV_ID
    return AGENT_ALGOS.get(name, name), ENV_ID


def check_env_conditions(name: str, env, rl: dict | None = None) -> dict[str, dict]:
    """The check every trained agent makes when it meets ``env``
    (:meth:`eye_gym.agents.rl.SB3Policy.check_env`), from its metadata alone (no torch, no
    model loaded): for checks before a run. Other policies have no training conditions.

    Args:
        name: a key of :data:`POLICIES`.
        env: the env (or its unwrapped BioEyeEnv) the policy will play.
        rl: as :func:`make_policy` (``path``, ``which``, ``allow_mismatch``,
            ``allow_missing_metadata``; the others do not matter here).

    Returns:
        The allowed differences (``{key: {"trained": ..., "env": ...}}``), empty when none.

    Raises:
        eye_gym.agents.rl.conditions.ConditionMismatch: a difference that is not allowed.
        PolicyUnavailable: no trained agent where asked (missing or corrupt metadata).
    """
    if not is_rl(name):
        return {}
    from eye_gym.agents.rl import agent_metadata, conditions

    rl = dict(rl or {})
    algo, env_id = _rl_agent(name)
    try:
        meta = agent_metadata(algo, rl.get("path"), rl.get("which", "best"), env_id,
                              shipped=name, allow_missing_metadata=bool(
                                  rl.get("allow_missing_metadata", False)))
        trained = None if meta is None else conditions.training_conditions(meta)
        allow = conditions.allowed_conditions(rl.get("allow_mismatch"))
    except (FileNotFoundError, ValueError) as e:
        raise PolicyUnavailable(f"policy {name!r}: {e}") from e
    return conditions.check(name, trained, env, allow)


def make_policy(name: str, seed: int = 0, rl: dict | None = None, **kwargs) -> SaccadePolicy:
    """Build a policy by name.

    Args:
        name: a key of :data:`POLICIES`.
        seed: seed of the ``random`` policy.
        rl: keyword arguments for :func:`eye_gym.agents.rl.load_policy` (``path``,
            ``deterministic``, ``which``, ``allow_mismatch``, ``allow_missing_metadata``, ...)
            for the BioEye-v0 agents, and for :func:`eye_gym.agents.rl.plan.load_plan_policy`
            for ``ppo-plan``. ``allow_mismatch`` names the task conditions in which the env
            may differ from the agent's training env (:mod:`eye_gym.agents.rl.conditions`); a
            difference it does not name raises at the first ``reset``.
        kwargs: constructor arguments of the optimal-control policies.

    Raises:
        ValueError: unknown name.
        PolicyUnavailable: module missing, or no trained RL agent where asked.
    """
    spec = _spec(name)
    obj = _load(spec)
    if name == "zero":
        return obj()
    if name == "random":
        return obj(seed=seed)
    if spec.kind in ("rl", "rl-plan", "rl-teacher"):
        algo = name.removesuffix("-plan")  # ppo-plan: load_plan_policy("ppo"); ppo-bc as named
        try:
            policy = obj(algo, **(rl or {}))
        except (FileNotFoundError, ValueError) as e:
            raise PolicyUnavailable(f"policy {name!r}: {e}") from e
        return policy
    return obj(**kwargs)
