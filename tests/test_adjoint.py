"""The discrete adjoint of the RK4 plant and the fixed-T cost (eye_gym.plant.adjoint)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import rollout_rounding

from eye_gym.envs.bioeye import BioEyeEnv
from eye_gym.plant import EyePlant
from eye_gym.plant.adjoint import cost_grad, plan_cost_grad
from eye_gym.plant.kernels import tensions

GOALS = [(10.0, 0.0), (-16.0, 11.3), (0.0, -22.6)]
GRAD_RTOL = 1e-6
"""The gradient's required accuracy against central differences (the issue's target), relative
to the largest entry. It is not a rounding bound: a central difference at eps = 1e-6 divides
J's rounding by 2 eps, and J's worst-case rounding over a plan's rollout (rollout_rounding,
times lambda_A 2 W |r - g|) would allow 1e-4; the truncation is ~1e-12. Measured 7e-9 to 1.2e-8
on AVX-512, AVX2 and generic targets: the requirement holds with a factor 80."""


@pytest.fixture(scope="module")
def env():
    e = BioEyeEnv()
    yield e
    e.close()


def _args(env, U, T, want_grad, s0=None, u_prev=None):
    p, c = env.plant, env.cost
    return (p.P, p.integ_id, p.substeps, env.n_ms,
            env.start_state.to_vector() if s0 is None else s0, np.ascontiguousarray(U),
            env.u_hold if u_prev is None else u_prev, env.goal_rotvec[1], env.goal_rotvec[2], T,
            c.window, c.lambda_accuracy, c.lambda_energy, c.omega_scale, want_grad)


def _J(env, U, T, **kw):
    ja, je, _, _ = cost_grad(*_args(env, U, T, False, **kw))
    return env.cost.lambda_accuracy * ja + env.cost.lambda_energy * je


def _fd(env, U, T, eps=1e-6, **kw):
    G = np.zeros_like(U)
    for k in range(U.shape[0]):
        for m in range(6):
            Up, Um = U.copy(), U.copy()
            Up[k, m] += eps
            Um[k, m] -= eps
            G[k, m] = (_J(env, Up, T, **kw) - _J(env, Um, T, **kw)) / (2 * eps)
    return G


def _random_plan(env, rng, K, sd=0.4):
    """Random commands around the pretension (rad), within [0.05, u_max]: at u = 0 a cable of
    the primary position has zero stretch (a kink), which central differences straddle."""
    return np.clip(env.u_hold + rng.normal(0.0, sd, (K, 6)), 0.05, env.u_max)


def test_gradient_matches_central_differences():
    """5 random plans on each of 3 saccades; relative error of the whole gradient."""
    env = BioEyeEnv()
    rng = np.random.default_rng(11)
    worst = 0.0
    slack_seen = False
    for goal in GOALS:
        env.reset(options={"goal": goal, "start": "zero"})
        for _ in range(5):
            T = int(rng.integers(5, 30))
            K = T + env.cost.window + int(rng.integers(0, 3))  # rows past the window too
            U = _random_plan(env, rng, K, sd=1.2)  # large enough to slacken cables
            _, _, S, G = cost_grad(*_args(env, U, T, True))
            fd = _fd(env, U, T)
            worst = max(worst, np.abs(G - fd).max() / np.abs(fd).max())
            f = np.empty(6)
            for k in range(K):
                tensions(env.plant.P, S[k + 1], U[k], f)
                slack_seen |= bool(np.any(f <= 0.0))
    assert slack_seen  # the slack branch is exercised
    assert worst <= GRAD_RTOL  # measured 1.1e-8


def test_gradient_from_a_moving_state_with_a_held_command(env):
    """Mid-saccade start: nonzero omega and an arbitrary held command u_{-1}."""
    env.reset(options={"goal": (12.0, 4.0), "start": "zero"})
    s0 = env.start_state.to_vector()
    s0[0:4] = [0.995, 0.01, -0.02, 0.095]
    s0[0:4] /= np.linalg.norm(s0[0:4])
    s0[4:7] = [0.3, -2.0, 8.0]
    rng = np.random.default_rng(3)
    u_prev = np.clip(env.u_hold + rng.normal(0.0, 0.5, 6), 0.0, env.u_max)
    U = _random_plan(env, rng, 17)
    _, _, _, G = cost_grad(*_args(env, U, 9, True, s0=s0, u_prev=u_prev))
    fd = _fd(env, U, 9, s0=s0, u_prev=u_prev)
    assert np.abs(G - fd).max() / np.abs(fd).max() <= GRAD_RTOL  # measured 1.2e-8


def test_forward_pass_is_the_env_trajectory(env):
    """The stored states are the env's, bit for bit (one source of truth for the dynamics)."""
    env.reset(options={"goal": (-11.3, 11.3), "start": "zero"})
    s0 = env.start_state.to_vector()
    U = _random_plan(env, np.random.default_rng(5), 30)
    played, quat, omega = [], [], []
    for k in range(30):
        _, _, done, _, info = env.step(env.command_to_action(U[k]))
        played.append(info["motor_angles"])  # the env's command (float32 action mapped back)
        quat.append(info["quat"])
        omega.append(info["omega"])
        if done:
            break
    n = len(played)
    _, _, S, _ = cost_grad(*_args(env, np.array(played), n - 5, False, s0=s0))
    np.testing.assert_array_equal(np.array(quat), S[1:, 0:4])  # kernels.step itself
    np.testing.assert_array_equal(np.array(omega), S[1:, 4:7])
    # the gradient's forward pass keeps the RK4 stages (same _deriv, its own combination):
    # equal up to the round-off of n n_ms steps; measured 1.1e-16 (q), 4.4e-16 rad/s (omega)
    _, _, S, _ = cost_grad(*_args(env, np.array(played), n - 5, True, s0=s0))
    steps = n * env.n_ms
    np.testing.assert_allclose(np.array(quat), S[1:, 0:4], rtol=0, atol=rollout_rounding(steps))
    np.testing.assert_allclose(np.array(omega), S[1:, 4:7], rtol=0,
                               atol=rollout_rounding(steps, np.abs(omega).max()))


def test_dead_zone_has_zero_gradient(env):
    """At rest holding the pretension the eye sits in the dead zone: small command changes do
    not move it, and the accuracy part of the gradient is zero (the inside branch)."""
    env.reset(options={"goal": (5.0, 0.0), "start": "zero"})
    U = np.tile(env.u_hold, (8, 1))
    c = env.cost
    J, G = plan_cost_grad(env.plant, env.start_state.to_vector(), U, env.u_hold,
                          env.goal_rotvec[1:], 2, env.n_ms, c.replace(lambda_energy=0.0))
    assert J > 0.0
    if not env.plant.params.deadzone:
        pytest.skip("dead zone disabled in these plant parameters")
    np.testing.assert_array_equal(G, 0.0)


def test_reference_integrator_is_refused():
    plant = EyePlant(integrator="reference")
    with pytest.raises(ValueError, match="rk4"):
        plan_cost_grad(plant, np.r_[1.0, np.zeros(9)], np.ones((6, 6)), np.ones(6), (0.0, 0.1),
                       1, 3, BioEyeEnv().cost)


def test_dead_zone_barrier_gradient_matches_central_differences(env):
    """The barrier of plant-sqp's dead-zone polish: exact gradient through RK4 stage states
    (every stage of a step, omega and torque rows, both branch directions)."""
    from eye_gym.plant.adjoint import dead_zone_barrier_grad, dead_zone_stage_values

    env.reset(options={"goal": (10.0, 0.0), "start": "zero"})
    p = env.plant
    rng = np.random.default_rng(2)
    U = _random_plan(env, rng, 20, sd=0.5)
    s0 = env.start_state.to_vector()
    V = dead_zone_stage_values(p.P, p.substeps, env.n_ms, s0, U, 60)
    steps = np.array([10, 30, 59, 59, 59, 44, 44, 20])
    stages = np.array([0, 1, 2, 3, 0, 1, 3, 2])
    comps = np.array([3, 4, 0, 1, 5, 3, 2, 4])
    v = np.abs(V[steps, stages, comps])
    a = np.where(np.arange(8) % 2 == 0, -1.0, 1.0)
    b = np.where(a < 0, 1.5 * v, -0.5 * v)  # every margin positive

    def B(X, grad=False):
        return dead_zone_barrier_grad(p.P, p.substeps, env.n_ms, s0, X, steps, stages, comps,
                                      a, b, 1e-3, grad)

    _, m_min, G = B(U, True)
    assert m_min > 0
    eps = 1e-6
    fd = np.zeros_like(U)
    for k in range(U.shape[0]):
        for m in range(6):
            Up, Um = U.copy(), U.copy()
            Up[k, m] += eps
            Um[k, m] -= eps
            fd[k, m] = (B(Up)[0] - B(Um)[0]) / (2 * eps)
    assert np.abs(G - fd).max() / np.abs(fd).max() <= GRAD_RTOL  # measured 6.8e-9
