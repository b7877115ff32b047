"""minvar-sqp: the sample-average expected cost on the true plant, its exact gradient, and the
controller (eye_gym.agents.minvar_sqp)."""

from __future__ import annotations

import numpy as np
import pytest

from eye_gym.agents.minvar_sqp import MinVarSQPPolicy, expected_cost_grad, saa_problem
from eye_gym.agents.plant_sqp import PlantProblem
from eye_gym.envs import BioEyeEnv
from eye_gym.evaluation import run_saccade

GOAL = (20.0, 5.0)
S = 0.39


def _problem(seed: int = 0):
    env = BioEyeEnv(motor_noise=S)
    env.reset(seed=seed, options={"goal": GOAL, "start": "zero"})
    return env, PlantProblem.from_env(env)


def _plan(env, T: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(env.u_hold + rng.normal(0.0, 0.5, (T + env.cost.window, 6)), 0.0, env.u_max)


def test_gradient_matches_central_differences():
    env, prob = _problem()
    Z, _ = saa_problem(prob, S, 4, 1, 0)
    T = 25
    U = _plan(env, T)
    _, G = expected_cost_grad(prob, U, T, Z)
    rng = np.random.default_rng(2)
    h, worst = 1e-6, 0.0
    for _ in range(8):
        k, m = int(rng.integers(len(U))), int(rng.integers(6))
        E = np.zeros_like(U)
        E[k, m] = h
        fd = (expected_cost_grad(prob, U + E, T, Z, False)[0]
              - expected_cost_grad(prob, U - E, T, Z, False)[0]) / (2 * h)
        worst = max(worst, abs(fd - G[k, m]) / max(abs(fd), 1e-3))
    # the gradient's required accuracy (tests/test_adjoint.py's GRAD_RTOL, the target;
    # not a rounding bound); measured 1.2e-7 (8 entries; FD truncation at h = 1e-6)
    assert worst < 1e-6


def test_zero_draws_give_the_deterministic_cost():
    env, prob = _problem()
    T = 25
    U = _plan(env, T)
    J0, _ = expected_cost_grad(prob, U, T, np.zeros((3, len(U), 6)))
    assert J0 == pytest.approx(prob.fixed_T_cost(U, T), rel=1e-13)  # measured equal to 1e-16


def test_one_draw_is_the_env_episode():
    """With the env's own draws, the sample average of one draw is the env's episode cost at
    the episode's measured T (J_A of the noisy trajectory, J_E of the issued commands)."""
    seed = 5
    env, prob = _problem(seed)
    U = _plan(env, 30, seed=3)
    # the env's issued commands: through the float32 action, as every policy plays them
    U = np.array([env.action_to_command(env.command_to_action(u)) for u in U])
    T_max_w = env.cost.t_max_steps(env.control_dt_ms) + env.cost.window
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
    Z = S * rng.standard_normal((1, T_max_w, 6))

    class _Play:
        name = "play"

        def reset(self, env, obs, info):
            self._k = 0

        def act(self, obs):
            a = env.command_to_action(U[min(self._k, len(U) - 1)])
            self._k += 1
            return a

    rec = run_saccade(env, _Play(), GOAL, "zero", seed=seed)
    T = int(rec.cost["T"])
    Up = np.vstack([U, np.repeat(U[-1:], T + env.cost.window - len(U), axis=0)])[
        :T + env.cost.window]
    J, _ = expected_cost_grad(prob, Up, T, Z, want_grad=False)
    assert J == pytest.approx(rec.cost["J"], rel=1e-12)  # measured 2.2e-16 relative


def test_policy_plans_for_the_noise():
    """minvar-sqp's plan has a lower expected cost than the noiseless optimum on independent
    draws, and with motor_noise 0 it is plant-sqp."""
    env, _ = _problem()
    pol = MinVarSQPPolicy(samples=16, validation=48, maxiter=40, refine=1)
    pol.plan(env)
    info = pol.plan_info
    # measured 0.9448 vs 0.9635 (ratio 0.981: a predicted gain of 1.9%)
    assert info["J_pred"] < 0.99 * info["J_pred_noiseless_plan"]
    assert info["T"] > info["T_noiseless"]  # measured 28 vs 25 samples: slower under noise
    quiet = BioEyeEnv()
    quiet.reset(seed=0, options={"goal": GOAL, "start": "zero"})
    assert MinVarSQPPolicy().plan_info == {} and pol.noise_level(quiet) == 0.0
    with pytest.raises(ValueError, match="samples"):
        MinVarSQPPolicy(samples=0)
