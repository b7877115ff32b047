"""BioEye-v0: checkers, determinism, reward = -cost, docs vs signature, fuzz, batched env."""

import inspect
import pickle
import re
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import eye_gym  # noqa: F401  (registers BioEye-v0)
from eye_gym import rotations as rot
from eye_gym.cost import episode_cost
from eye_gym.envs import BioEyeEnv


def run_episode(env, actions_fn, options=None, seed=None):
    obs, info = env.reset(seed=seed, options=options)
    rows = {"rotvec": [], "omega": [], "motor_angles": [], "obs": [obs]}
    total, k = 0.0, 0
    while True:
        obs, r, term, trunc, info = env.step(actions_fn(k, obs))
        assert isinstance(r, float) and isinstance(term, bool) and isinstance(trunc, bool)
        assert r == info["reward_duration"] + info["reward_accuracy"] + info["reward_energy"]
        for key in ("rotvec", "omega", "motor_angles"):
            rows[key].append(info[key])
        rows["obs"].append(obs)
        total += r
        k += 1
        if term or trunc:
            break
    return total, {k: np.array(v) for k, v in rows.items()}, info


def pulse_step(k, obs, amp=0.6):
    a = np.zeros(6, np.float32)
    if k < 8:
        a[3], a[1] = amp, -amp
    else:
        a[3], a[1] = 0.25 * amp, -0.25 * amp
    return a


def test_checkers_pass_without_warnings():
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(gym.make("BioEye-v0").unwrapped)
        sb3_check(gym.make("BioEye-v0"))


@pytest.mark.parametrize("policy", ["pulse", "random"])
@pytest.mark.parametrize("start", ["zero", "random"])
def test_reward_sum_equals_minus_cost(policy, start):
    env = BioEyeEnv(start_mode=start)
    rng = np.random.default_rng(1)
    def fn(k, o):
        return pulse_step(k, o) if policy == "pulse" else rng.uniform(-1, 1, 6).astype(np.float32)
    total, rows, info = run_episode(env, fn, options={"goal": (15.0, 0.0)}, seed=3)
    terms = episode_cost(rows["rotvec"], rows["omega"], rows["motor_angles"], env.u_hold,
                         env.goal_rotvec, env.control_dt_ms, env.cost)
    assert total == pytest.approx(-terms.J, rel=1e-12, abs=1e-14)
    assert len(rows["rotvec"]) == terms.T + env.cost.window  # terminates at T + W
    assert info["saccade_end_ms"] == terms.T_ms


def test_same_seed_same_actions_bit_identical():
    a = run_episode(BioEyeEnv(), pulse_step, seed=7)
    b = run_episode(BioEyeEnv(), pulse_step, seed=7)
    for key in a[1]:
        np.testing.assert_array_equal(a[1][key], b[1][key])
    c = run_episode(BioEyeEnv(), pulse_step, seed=8)
    assert not np.array_equal(a[1]["obs"][0], c[1]["obs"][0])  # another goal


def test_zero_action_holds_the_eye_still():
    for start in ("zero", (15.0, 10.0)):
        env = BioEyeEnv()
        _, rows, _ = run_episode(env, lambda k, o: np.zeros(6, np.float32),
                                 options={"start": start, "goal": (0.0, 10.0)}, seed=0)
        np.testing.assert_allclose(rows["rotvec"], np.tile(rot.quat_to_rotvec(env.start_state.quat),
                                                           (len(rows["rotvec"]), 1)), atol=1e-9)


def test_action_mapping_reaches_the_physical_range():
    env = BioEyeEnv()
    env.reset(seed=0)
    np.testing.assert_allclose(env.action_to_command(-np.ones(6)), 0.0)
    np.testing.assert_allclose(env.action_to_command(np.ones(6)), env.u_max)
    np.testing.assert_allclose(env.action_to_command(np.zeros(6)), env.u_hold)
    assert env.u_max >= 3.0  # the paper's data range [0, 3] rad is reachable
    u = np.array([0.0, 1.0, 2.5, 3.0, 0.3, 2.0])
    np.testing.assert_allclose(env.action_to_command(env.command_to_action(u)), u, atol=1e-6)
    np.testing.assert_allclose(env.action_to_command(5 * np.ones(6)), env.u_max)  # clipped


def test_bad_actions_and_goals_raise():
    env = BioEyeEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(6))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([0, 0, np.nan, 0, 0, 0]))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array([0, 0, np.inf, 0, 0, 0]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(5))
    with pytest.raises(ValueError, match="oculomotor range"):
        env.reset(options={"goal": (70.0, 0.0)})
    with pytest.raises(ValueError, match="start"):
        env.reset(options={"start": "sideways"})
    with pytest.raises(ValueError):
        BioEyeEnv(control_dt_ms=2.5)


def test_random_goals_follow_the_documented_distribution():
    env = BioEyeEnv()
    amps = []
    for s in range(200):
        env.reset(seed=s)
        amps.append(rot.angle_between_deg(rot.azel_to_gaze(*env.goal_azel), [1.0, 0, 0]))
    amps = np.array(amps)
    assert amps.min() >= 5.0 - 1e-9 and amps.max() <= 33.0 + 1e-9
    assert 15 < amps.mean() < 23


def test_continuous_start_follows_the_last_end():
    env = BioEyeEnv(start_mode="continuous")
    run_episode(env, pulse_step, options={"goal": (15.0, 0.0)}, seed=0)
    end_q = env.state_vector[:4]
    env.reset(options={"goal": (0.0, 0.0)})
    np.testing.assert_allclose(env.start_state.quat, rot.quat_canonical(end_q))
    # pretension re-solved there: zero action holds that orientation
    assert np.abs(env.plant.elastic_torque(env.start_state.quat, env.u_hold)).max() < 1e-10


def test_fuzz_extreme_and_slack_commands_stay_finite():
    env = BioEyeEnv(start_mode="random")
    rng = np.random.default_rng(0)
    space = env.observation_space
    slack_seen = False
    for ep in range(20):
        env.reset(seed=ep)
        done = False
        while not done:
            kind = rng.integers(3)
            a = rng.choice([-1.0, 1.0], 6) if kind == 0 else rng.uniform(-3, 3, 6)
            obs, r, done, _, info = env.step(a.astype(np.float32))
            assert np.isfinite(obs).all() and np.isfinite(r)
            assert space.contains(obs)
            assert all(np.isfinite(info[k]).all() for k in ("rotvec", "omega", "tension"))
            slack_seen |= bool(info["slack"].any())
    assert slack_seen


def test_docstring_arguments_table_matches_signature():
    doc = BioEyeEnv.__doc__
    table = doc[doc.index("## Arguments"):doc.index("## Version History")]
    rows = re.findall(r"^\s*\| ``(\w+)`` \| ([^|]+) \|", table, flags=re.M)
    params = inspect.signature(BioEyeEnv.__init__).parameters
    names = [n for n in params if n != "self"]
    assert [r[0] for r in rows] == names
    for name, default in rows:
        actual = params[name].default
        text = default.strip().strip('"')
        if isinstance(actual, str):
            assert text == actual, name
        elif actual is None:
            assert text == "None", name
        elif isinstance(actual, tuple):
            assert tuple(float(x) for x in text.strip("()").split(",")) == actual, name
        else:
            assert float(text) == float(actual), name


def test_make_in_fresh_interpreter_and_make_vec():
    code = ("import gymnasium as gym; e = gym.make('eye_gym:BioEye-v0'); o, _ = e.reset(seed=0); "
            "print(o.shape)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "(21,)" in out.stdout
    venv = gym.make_vec("BioEye-v0", num_envs=3, vectorization_mode="sync")
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, 21)
    venv.step(np.zeros((3, 6), np.float32))
    venv.close()


def test_batched_env_equals_single_envs():
    N = 4
    venv = gym.make_vec("BioEye-v0", num_envs=N, vectorization_mode="vector_entry_point")
    singles = [BioEyeEnv() for _ in range(N)]
    obs, _ = venv.reset(seed=11)
    np.testing.assert_array_equal(obs, np.array([e.reset(seed=11 + i)[0]
                                                 for i, e in enumerate(singles)]))
    rng = np.random.default_rng(0)
    done = np.zeros(N, bool)
    n_done = 0
    for _ in range(250):
        a = rng.uniform(-1, 1, (N, 6)).astype(np.float32)
        obs, rew, term, trunc, info = venv.step(a)
        for i, e in enumerate(singles):
            if done[i]:  # next-step autoreset
                o, r, t = e.reset()[0], 0.0, False
            else:
                o, r, t, _, _ = e.step(a[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rew[i] == r and term[i] == t
        n_done += int(term.sum())
        done = term
    assert n_done >= N  # autoreset really exercised
    with pytest.raises(ValueError, match="NaN"):
        venv.step(np.full((N, 6), np.nan))


def test_pickle_and_render():
    env = BioEyeEnv(render_mode="rgb_array", control_dt_ms=1)
    env2 = pickle.loads(pickle.dumps(env))
    assert env2.control_dt_ms == 1.0 and env2.metadata["render_fps"] == 1000
    env.reset(seed=0)
    env.step(np.array([0, -1, 0, 1, 0, 0], np.float32))  # MR fully unwound: slack
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0
    env.close()


def test_chain_start_carries_state_and_command():
    env = BioEyeEnv(start_mode="chain")
    _, rows, info = run_episode(env, pulse_step, options={"goal": (15.0, 0.0)}, seed=0)
    last_state = env.state_vector
    last_u = info["motor_angles"].copy()
    obs, _ = env.reset(options={"goal": (0.0, 10.0)})
    np.testing.assert_array_equal(env.state_vector, last_state)  # velocity and torque included
    np.testing.assert_array_equal(env.u_hold, last_u)  # no pretension re-solved
    np.testing.assert_allclose(obs[3:6], np.clip(0.05 * last_state[4:7], -3, 3), rtol=1e-6)
    total, rows, _ = run_episode(env, pulse_step, options={"goal": (0.0, 10.0)})
    terms = episode_cost(rows["rotvec"], rows["omega"], rows["motor_angles"], last_u,
                         env.goal_rotvec, env.control_dt_ms, env.cost)
    assert total == pytest.approx(-terms.J, rel=1e-12)


@pytest.mark.parametrize("start_mode", ["zero", "random", "continuous"])
def test_same_step_autoreset_equals_sync_vector_env(start_mode):
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    from eye_gym.envs.vector import BioEyeVectorEnv

    N = 4
    venv = BioEyeVectorEnv(N, autoreset_mode=AutoresetMode.SAME_STEP, start_mode=start_mode)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert BioEyeVectorEnv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP  # per instance
    sync = SyncVectorEnv([lambda: BioEyeEnv(start_mode=start_mode)] * N,
                         autoreset_mode=AutoresetMode.SAME_STEP)
    o1, _ = venv.reset(seed=5)
    o2, _ = sync.reset(seed=5)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(2)
    n_done = 0
    for _ in range(200):
        a = rng.uniform(-1, 1, (N, 6)).astype(np.float32)
        o1, r1, t1, tr1, i1 = venv.step(a)
        o2, r2, t2, tr2, i2 = sync.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(t1, t2)
        np.testing.assert_array_equal(tr1, tr2)
        assert ("final_obs" in i1) == ("final_obs" in i2)
        if "final_obs" in i2:
            m = i2["_final_obs"]
            np.testing.assert_array_equal(i1["_final_obs"], m)
            assert i1["final_obs"].shape == (N, 21) and i1["final_obs"].dtype == np.float32
            np.testing.assert_array_equal(i1["final_obs"][m], np.stack(i2["final_obs"][m]))
            f1, f2 = i1["final_info"], i2["final_info"]
            for key in ("reward_duration", "reward_accuracy", "reward_energy", "quat",
                        "motor_angles", "tension"):
                np.testing.assert_array_equal(f1[key][m], f2[key][m])
            n_done += int(m.sum())
        for key in ("quat", "motor_angles", "reward_energy"):  # the reset's info where reset
            np.testing.assert_array_equal(i1[key], i2[key])
    assert n_done >= 2 * N  # autoresets really exercised
