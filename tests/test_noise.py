"""Signal-dependent motor noise (eye_gym.noise) in both envs, and the minvar-qp controller."""

from __future__ import annotations

import numpy as np
import pytest

from eye_gym.agents.linear_qp import LinearQPPolicy, solve_fixed_horizon
from eye_gym.agents.minvar_qp import MinVarQPPolicy, expected_terms, solve_minvar_horizon
from eye_gym.cost import duration_cost
from eye_gym.envs import BioEyeEnv
from eye_gym.envs.vector import BioEyeVectorEnv
from eye_gym.evaluation import run_saccade
from eye_gym.noise import HUMAN_MOTOR_NOISE, motor_noise_coefficient

GOAL = (20.0, 5.0)


def _play(env, actions, seed, goal=GOAL):
    env.reset(seed=seed, options={"goal": goal})
    out = []
    for a in actions:
        obs, r, term, _, info = env.step(a)
        out.append((obs, r, info["quat"].copy(), info["tension"].copy()))
        if term:
            break
    return out


@pytest.fixture(scope="module")
def actions():
    return np.random.default_rng(3).uniform(-0.6, 0.6, (40, 6)).astype(np.float32)


def test_coefficient_parsing():
    assert motor_noise_coefficient("human") == HUMAN_MOTOR_NOISE
    assert motor_noise_coefficient(np.float32(0.25)) == pytest.approx(0.25)
    for bad in (-0.1, float("nan"), float("inf"), "loud"):
        with pytest.raises(ValueError, match="motor_noise"):
            BioEyeEnv(motor_noise=bad)
    for bad in (True, None, [0.1]):
        with pytest.raises(TypeError, match="motor_noise"):
            BioEyeEnv(motor_noise=bad)


def test_zero_noise_and_seeds(actions):
    base = _play(BioEyeEnv(), actions, 0)
    zero = _play(BioEyeEnv(motor_noise=0.0), actions, 0)
    assert all(np.array_equal(a[0], b[0]) and a[1] == b[1] for a, b in zip(base, zero, strict=True))
    env = BioEyeEnv(motor_noise=0.3)
    n1, n2, n3 = _play(env, actions, 7), _play(env, actions, 7), _play(env, actions, 8)
    assert all(np.array_equal(a[0], b[0]) and a[1] == b[1] for a, b in zip(n1, n2, strict=True))
    assert not np.array_equal(n1[-1][2], n3[-1][2])
    assert not np.array_equal(n1[-1][2], base[-1][2])


def test_zero_signal_is_noise_free():
    """Action 0 holds the pretension: no signal, so no noise (the eye stays exactly still)."""
    still = _play(BioEyeEnv(motor_noise=1.0), np.zeros((10, 6), np.float32), 1)
    ref = _play(BioEyeEnv(), np.zeros((10, 6), np.float32), 1)
    assert all(np.array_equal(a[2], b[2]) for a, b in zip(still, ref, strict=True))


def test_played_command_model(actions):
    """The env plays u + |u - u_hold| s eps (clipped) with eps from its seeded generator."""
    s, seed = 0.4, 11
    env = BioEyeEnv(motor_noise=s)
    played = _play(env, actions[:12], seed)
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
    env.reset(seed=seed, options={"goal": GOAL})
    uh = env.u_hold
    U = []
    for a in actions[:12]:
        u = env.action_to_command(a)
        U.append(np.clip(u + np.abs(u - uh) * s * rng.standard_normal(6), 0.0, env.u_max))
    traj = env.plant.rollout(np.repeat(np.array(U), env.n_ms, axis=0),
                             env.start_state.to_vector())
    quat = traj.quat[env.n_ms - 1::env.n_ms]
    err = max(np.abs(q - p[2]).max() for q, p in zip(quat[:len(played)], played, strict=True))
    assert err < 1e-12  # measured 0.0: the same compiled integrator


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_batched_equals_single(actions, mode):
    """Eye i of the batched env (seed + i) replays a single env seeded seed + i, through
    next-step and same-step autoresets."""
    N, seed = 3, 5
    venv = BioEyeVectorEnv(num_envs=N, autoreset_mode=mode, motor_noise=0.3,
                           goal_amplitude_deg=(5.0, 8.0))
    obs_v = [venv.reset(seed=seed)[0]]
    for k in range(60):
        obs_v.append(venv.step(np.tile(actions[k % 40], (N, 1)))[0])
    for i in range(N):
        env = BioEyeEnv(motor_noise=0.3, goal_amplitude_deg=(5.0, 8.0))
        obs, _ = env.reset(seed=seed + i)
        assert np.array_equal(obs, obs_v[0][i])
        done = False
        for k in range(60):
            if done and mode == "NextStep":
                obs, _ = env.reset()
                done = False
            else:
                obs, _, done, _, _ = env.step(actions[k % 40])
                if done and mode == "SameStep":
                    obs, _ = env.reset()
                    done = False
            assert np.array_equal(obs, obs_v[k + 1][i]), (i, k)


def test_return_is_minus_cost():
    """The reward of a noisy episode sums to -episode_cost of the recorded trajectory (checked
    inside run_saccade), and the noise moves the endpoint."""
    env = BioEyeEnv(motor_noise="human")
    pol = LinearQPPolicy()
    a, b = run_saccade(env, pol, GOAL, seed=1), run_saccade(env, pol, GOAL, seed=2)
    assert abs(a.reward_sum + a.cost["J"]) <= 1e-9 * max(1.0, a.cost["J"])
    assert not np.allclose(a.quat[-1], b.quat[-1])


def _linear_mc(qp, model, du, g, e, c, s, cost, n, rng):
    """Monte Carlo mean of the cost of plan du in the linear model under the noise."""
    eps = rng.standard_normal((n, du.size))
    y = (du + s * np.abs(du - c) * eps) @ qp.G.T + g
    d = qp.Dm @ du - e
    J = cost.lambda_accuracy * np.einsum("ij,ij->i", y, y) + cost.lambda_energy * (d @ d) \
        + cost.lambda_duration * duration_cost(qp.T * 3.0, cost.beta)
    return J.mean(), J.std() / np.sqrt(n)


def test_minvar_qp():
    env = BioEyeEnv(motor_noise="human")
    env.reset(seed=0, options={"goal": GOAL})
    lin, mv = LinearQPPolicy(), MinVarQPPolicy()
    # noise 0: exactly linear-qp
    assert np.array_equal(lin.plan(env), MinVarQPPolicy(motor_noise=0.0).plan(env))
    s, cost = env.motor_noise, env.cost
    model = lin.model_for(env)
    rng = np.random.default_rng(0)
    out = {}
    for name, pol in (("lin", lin), ("mv", mv)):
        pol.plan(env)
        T = pol.plan_info["T"]
        qp = lin.qp_for(model, T, cost)
        if name == "lin":
            sol = solve_fixed_horizon(model, qp, env.goal_rotvec, env.u_hold, cost, 3.0,
                                      env.u_max)
        else:
            sol = solve_minvar_horizon(model, qp, env.goal_rotvec, env.u_hold, cost, 3.0,
                                       env.u_max, s)
            assert sol.J == pytest.approx(pol.plan_info["J_pred"], rel=1e-9)
        du = (sol.commands - model.u_bar).ravel()
        g = qp.offsets(model, env.goal_rotvec, np.zeros(6))
        e = np.zeros(du.size)
        e[:6] = env.u_hold - model.u_bar
        c = np.tile(e[:6], qp.N)
        JA, JE = expected_terms(qp, du, g, e, c, s)
        J = cost.lambda_accuracy * JA + cost.lambda_energy * JE \
            + cost.lambda_duration * duration_cost(T * 3.0, cost.beta)
        mc, se = _linear_mc(qp, model, du, g, e, c, s, cost, 20000, rng)
        assert abs(mc - J) < 4 * se  # the analytic expectation is the MC mean
        out[name] = (J, mc, se)
    # minvar's expected cost is the lower one, analytically and by Monte Carlo
    assert out["mv"][0] < out["lin"][0]
    assert out["mv"][1] + 3 * out["mv"][2] < out["lin"][1] - 3 * out["lin"][2]


def test_monte_carlo_stats_and_cli(capsys):
    """Noise-free repeats have zero scatter and the undershoot of the metrics' amplitude; the
    CLI rejects a bad level with exit status 2."""
    from eye_gym.experiments import noise as N
    from eye_gym.saccade_sets import paper_set

    sacc = paper_set().saccades[:1]
    rows, ms, _ = N.run_controller("linear-qp", 0.0, 3, saccades=sacc)
    r = rows[0]
    assert r["sd_along_pct"] < 1e-9 and r["sd_across_pct"] < 1e-9  # measured 0 and 1.4e-15
    m = ms[0]
    assert r["undershoot_pct"] == pytest.approx(
        100 * (1 - m["amplitude_deg"] / m["target_amplitude_deg"]), rel=1e-12)
    noisy, _, _ = N.run_controller("linear-qp", 0.39, 4, saccades=sacc)
    assert noisy[0]["sd_along_pct"] > 0.0
    with pytest.raises(SystemExit) as e:
        N.main(["--noise", "-1"])
    assert e.value.code == 2
