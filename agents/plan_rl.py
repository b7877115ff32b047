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

The artefacts are read by :func:`eye_gym.agents.rl.load_artifacts` (the loader of ``ppo`` and
``sac``, with BioEyePlan-v0's spaces), so every check of :func:`eye_gym.agents.rl.load_policy`
applies (corrupt files, missing statistics, plant digest, spaces).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from eye_gym import PLAN_ENV_ID
from eye_gym.agents.base import OpenLoopPolicy
from eye_gym.agents.rl import SB3Policy, load_artifacts, shipped_name
from eye_gym.envs.plan import BioEyePlanEnv, PlanBasis, listing_coordinates, plan_observation

PLAN_ARGUMENTS = ("n_basis", "basis_width", "plan_duration_ms", "weight_max_rad",
                  "plan_duration_prior")
"""BioEyePlan-v0 arguments that define the parametrisation (read from the run's env kwargs)."""


class PlanPolicy(OpenLoopPolicy):
    """A trained BioEyePlan-v0 agent playing its plan on a BioEye env (module docstring).

    Args:
        net: the trained network with its normalisation (an :class:`SB3Policy`, which checks
            the plant digest at every reset and clips the action to [-1, 1]).
        basis: the parametrisation it was trained with; its control period and number of
            samples are re-derived from each env it plays on.
    """

    continuous_start = "continuous"

    def __init__(self, net: SB3Policy, basis: PlanBasis) -> None:
        super().__init__()
        self.net = net
        self.name = f"{net.name}-plan"
        self.basis = basis
        self.deterministic = net.deterministic
        # what eye_gym.evaluation.policy_fingerprint hashes: weights, statistics, metadata
        self.model, self.metadata = net.model, net.metadata
        self._mean, self._std = net._mean, net._std

    def observation(self, env) -> np.ndarray:
        """The BioEyePlan-v0 observation (4,) of an (unwrapped) BioEye env's current episode."""
        return plan_observation(listing_coordinates(env.start_state.quat),
                                env.goal_rotvec[1:3])[0]

    def plan(self, env) -> np.ndarray:
        env = getattr(env, "unwrapped", env)
        self.net.reset(env, None, {})  # plant-digest check
        obs = self.observation(env)
        action = self.net.act(obs)
        basis = dataclasses.replace(
            self.basis, dt_ms=float(env.control_dt_ms),
            n_samples=env.cost.t_max_steps(env.control_dt_ms) + env.cost.window)
        self.plan_info = {"action": action.tolist(),
                          "planned_duration_ms": float(basis.planned_duration_ms(action, obs))}
        return basis.commands(action, env.u_hold, env.u_max, obs)[0]


def load_plan_policy(algo: str = "ppo", path: str | Path | None = None,
                     deterministic: bool = True, which: str = "best", plant_params=None,
                     check_plant: bool = True) -> PlanPolicy:
    """Load a trained BioEyePlan-v0 agent as a :class:`PlanPolicy`.

    Args:
        algo: "ppo" or "sac".
        path: None (the shipped agent ``eye_gym/data/agents/<algo>-plan``), a ``train.py`` run
            folder of BioEyePlan-v0, a shipped-layout folder or a model ``.zip``.
        deterministic, which, plant_params, check_plant: as
            :func:`eye_gym.agents.rl.load_policy`.

    Raises:
        ValueError: as :func:`eye_gym.agents.rl.load_policy` (with BioEyePlan-v0's spaces),
            or parametrisation arguments in the metadata that BioEyePlan-v0 rejects.
    """
    model, obs_rms, clip_obs, eps, metadata = load_artifacts(
        algo, path, which, plant_params, check_plant, env_id=PLAN_ENV_ID,
        shipped=shipped_name(algo, PLAN_ENV_ID), space_kwargs=PLAN_ARGUMENTS)
    kwargs = {k: v for k, v in (metadata.get("env_kwargs") or {}).items() if k in PLAN_ARGUMENTS}
    basis = BioEyePlanEnv(**kwargs).basis  # validates them as the env does
    net = SB3Policy(model, algo, obs_rms, clip_obs, eps, deterministic, metadata)
    return PlanPolicy(net, basis)
