"""``ppo-plan``: an SB3 agent trained on BioEyePlan-v0 (RL over whole open-loop plans), played
on BioEye-v0 as a :class:`~eye_gym.agents.base.SaccadePolicy`.

At ``reset`` it builds the plan observation of the BioEye episode (the start's Listing
coordinates and the goal, :func:`eye_gym.envs.plan.plan_observation`), runs the policy network
once (deterministic, with its frozen VecNormalize statistics), maps the action to motor
commands with the parametrisation it was trained with (:class:`eye_gym.envs.plan.PlanBasis`)
and plays them open loop: the same commands, hence the same J, as BioEyePlan-v0 gives for that
action. It is an amortised optimiser: one forward pass per saccade.

    from eye_gym.agents.registry import make_policy
    policy = make_policy("ppo-plan")        # shipped: eye_gym/data/agents/ppo-plan/

The artefacts are read by :func:`eye_gym.agents.rl.artifacts.load_artifacts` (the loader of
``ppo`` and ``sac``, with BioEyePlan-v0's spaces), so every check of
:func:`eye_gym.agents.rl.load_policy` applies (corrupt files, missing statistics or metadata,
plant digest, spaces), and at every reset the BioEye env's task conditions are checked against
the training env's (:mod:`eye_gym.agents.rl.conditions`: control period, plant, cost,
pretension, ``u_max``, motor noise; ``allow_mismatch`` names those that may differ). The
plan-shape arguments (:data:`PLAN_ARGUMENTS`) cannot differ: the policy rebuilds its
parametrisation from them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from eye_gym import PLAN_ENV_ID
from eye_gym.agents.base import OpenLoopPolicy
from eye_gym.agents.rl.artifacts import load_artifacts, shipped_name
from eye_gym.agents.rl.conditions import PLAN_SHAPE_ARGUMENTS
from eye_gym.agents.rl.policy import SB3Policy
from eye_gym.envs.plan import BioEyePlanEnv, PlanBasis, listing_coordinates, plan_observation

PLAN_ARGUMENTS = PLAN_SHAPE_ARGUMENTS
"""BioEyePlan-v0 arguments that define the parametrisation (read from the run's env kwargs;
their role in :data:`eye_gym.agents.rl.conditions.ENV_ARGUMENT_ROLES`)."""


class PlanPolicy(OpenLoopPolicy):
    """A trained BioEyePlan-v0 agent playing its plan on a BioEye env (module docstring).

    Args:
        net: the trained network with its normalisation (an :class:`SB3Policy` named as the
            policy, e.g. ``"ppo-plan"``, which checks the env's task conditions at every reset
            and clips the action to [-1, 1]).
        basis: the parametrisation it was trained with; its control period and number of
            samples are re-derived from each env it plays on.
    """

    continuous_start = "continuous"

    def __init__(self, net: SB3Policy, basis: PlanBasis) -> None:
        super().__init__()
        self.net = net
        self.name = net.name  # "ppo-plan": the messages of its checks name it
        self.basis = basis
        self.deterministic = net.deterministic
        self.allow_mismatch = net.allow_mismatch
        # what eye_gym.evaluation.policy_fingerprint hashes: weights, statistics, metadata
        self.model, self.metadata = net.model, net.metadata
        self._mean, self._std = net._mean, net._std

    def observation(self, env) -> np.ndarray:
        """The BioEyePlan-v0 observation (4,) of an (unwrapped) BioEye env's current episode."""
        return plan_observation(listing_coordinates(env.start_state.quat),
                                env.goal_rotvec[1:3])[0]

    def plan(self, env) -> np.ndarray:
        env = getattr(env, "unwrapped", env)
        self.net.reset(env, None, {})  # the training-conditions check
        obs = self.observation(env)
        action = self.net.act(obs)
        basis = dataclasses.replace(
            self.basis, dt_ms=float(env.control_dt_ms),
            n_samples=env.cost.t_max_steps(env.control_dt_ms) + env.cost.window)
        self.plan_info = {"action": action.tolist(),
                          "planned_duration_ms": float(basis.planned_duration_ms(action, obs)),
                          **self.net.plan_info}
        return basis.commands(action, env.u_hold, env.u_max, obs)[0]


def load_plan_policy(algo: str = "ppo", path: str | Path | None = None,
                     deterministic: bool = True, which: str = "best", plant_params=None, *,
                     allow_mismatch: str | Sequence[str] | None = None,
                     allow_missing_metadata: bool = False) -> PlanPolicy:
    """Load a trained BioEyePlan-v0 agent as a :class:`PlanPolicy`.

    Args:
        algo: "ppo" or "sac".
        path: None (the shipped agent ``eye_gym/data/agents/<algo>-plan``), a ``train.py`` run
            folder of BioEyePlan-v0, a shipped-layout folder or a model ``.zip``.
        deterministic, which, plant_params, allow_mismatch: as
            :func:`eye_gym.agents.rl.load_policy`.
        allow_missing_metadata: True is an error for a plan agent: its parametrisation is in
            the metadata (the loaders take the same keywords, so a ``make_policy(..., rl=...)``
            dict fits every RL agent).

    Raises:
        ValueError: as :func:`eye_gym.agents.rl.load_policy` (with BioEyePlan-v0's spaces),
            parametrisation arguments in the metadata that BioEyePlan-v0 rejects, no
            metadata, or ``allow_missing_metadata``.
    """
    if allow_missing_metadata:
        raise ValueError("allow_missing_metadata: a plan agent cannot be loaded without its "
                         "metadata.json, which holds its plan parametrisation "
                         f"({', '.join(PLAN_ARGUMENTS)})")
    model, obs_rms, clip_obs, eps, metadata = load_artifacts(
        algo, path, which, plant_params, allow_mismatch=allow_mismatch, env_id=PLAN_ENV_ID,
        shipped=shipped_name(algo, PLAN_ENV_ID), space_kwargs=PLAN_ARGUMENTS)
    kwargs = {k: v for k, v in (metadata.get("env_kwargs") or {}).items() if k in PLAN_ARGUMENTS}
    basis = BioEyePlanEnv(**kwargs).basis  # validates them as the env does
    net = SB3Policy(model, shipped_name(algo, PLAN_ENV_ID), obs_rms, clip_obs, eps,
                    deterministic, metadata, allow_mismatch)
    return PlanPolicy(net, basis)
