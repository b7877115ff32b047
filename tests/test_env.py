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
from conftest import EPS, Q_NORMALISE, return_rtol, tension_rounding, torque_rounding

import eye_gym  # noqa: F401  (registers BioEye-v0)
from eye_gym import rotations as rot
from eye_gym.cost import episode_cost
from eye_gym.envs import BioEyeEnv
from eye_gym.envs.layout import OBSERVATION_STRUCTURE

# The observation is float32: a float64 value rounded to it is off by at most half an ulp
# (2**-24 relative); one ulp leaves room for one extra float64 rounding before the cast.
F32_RTOL = 2.0**-23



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
        # but render()'s one-line note where this machine cannot show a mode (check_env makes
        # each declared render mode: human without a display, rgb_array without GL)
        warnings.filterwarnings("ignore", message=".*BioEye render: ")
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
    # measured rel 5.2e-16
    assert total == pytest.approx(-terms.J, rel=return_rtol(len(rows["rotvec"])), abs=0)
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
        # the dead zone holds the state (residual torque ~1e-16 N m): the env's q_vec / q_w
        # and quat_to_rotvec (one more normalisation) of the start differ by rounding only,
        # a few ulps of |r| <= 0.16; measured 1.4e-17
        r0 = rot.quat_to_rotvec(env.start_state.quat)
        np.testing.assert_allclose(rows["rotvec"], np.tile(r0, (len(rows["rotvec"]), 1)),
                                   rtol=0, atol=(Q_NORMALISE + 2 * EPS) * np.abs(r0).max())


def test_action_mapping_reaches_the_physical_range():
    env = BioEyeEnv()
    env.reset(seed=0)
    # exact by the arithmetic, with or without FMA: u_hold - u_hold = 0, u_hold + 0 = u_hold,
    # and u_hold + fl(u_max - u_hold) lies within half an ulp of u_max (the subtraction's
    # rounding), which rounds back to u_max
    np.testing.assert_array_equal(env.action_to_command(-np.ones(6)), 0.0)
    np.testing.assert_array_equal(env.action_to_command(np.ones(6)), env.u_max)
    np.testing.assert_array_equal(env.action_to_command(np.zeros(6)), env.u_hold)
    assert env.u_max >= 3.0  # the paper's data range [0, 3] rad is reachable
    u = np.array([0.0, 1.0, 2.5, 3.0, 0.3, 2.0])
    # the float32 action is within 2^-24 of itself relative, i.e. the command within
    # 2^-24 |u - u_hold| (plus float64 rounding); measured 5.3e-8
    np.testing.assert_allclose(env.action_to_command(env.command_to_action(u)), u, rtol=0,
                               atol=2.0**-24 * np.abs(u - env.u_hold).max() + 8 * EPS * 4)
    np.testing.assert_array_equal(env.action_to_command(5 * np.ones(6)), env.u_max)  # clipped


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
    # behavioural: amplitudes drawn in [5, 33] deg (1e-9 deg for the float round trip);
    # measured min 5.11, max 32.93 deg over 200 seeds
    assert amps.min() >= 5.0 - 1e-9 and amps.max() <= 33.0 + 1e-9
    assert 15 < amps.mean() < 23  # behavioural: mean near the middle; measured 20.3 deg


def test_continuous_start_follows_the_last_end():
    env = BioEyeEnv(start_mode="continuous")
    run_episode(env, pulse_step, options={"goal": (15.0, 0.0)}, seed=0)
    end_q = env.state_vector[:4]
    env.reset(options={"goal": (0.0, 0.0)})
    # the carried end, normalised (twice on this path: one more normalisation is not the
    # identity in floating point); measured 0, 1.1e-16 with SSE-only numpy
    np.testing.assert_allclose(env.start_state.quat, rot.quat_canonical(end_q), rtol=0,
                               atol=Q_NORMALISE)
    # pretension re-solved there: zero action holds that orientation (an equilibrium's
    # rounding, 3.6e-14 N m); measured 1.3e-16, 2.6e-16 on a cold numba cache
    q, u = env.start_state.quat, env.u_hold
    torque = np.abs(env.plant.elastic_torque(q, u)).max()
    assert torque < torque_rounding(env.plant.params, env.plant.tension(q, u))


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


def _assert_infos_match(vinfo, sinfo, i):
    """Eye ``i`` of the batched env's infos equals the single env's info dict."""
    for key in ("reward_duration", "reward_accuracy", "reward_energy", "rotvec", "quat", "omega",
                "motor_angles", "tension", "slack", "saccade_ended"):
        assert vinfo["_" + key][i]
        np.testing.assert_array_equal(vinfo[key][i], sinfo[key])
    if sinfo["saccade_end_ms"] is None:
        assert not vinfo["_saccade_end_ms"][i] and np.isnan(vinfo["saccade_end_ms"][i])
    else:
        assert vinfo["_saccade_end_ms"][i] and vinfo["saccade_end_ms"][i] == sinfo["saccade_end_ms"]
    for key in ("gaze_error_deg", "is_success", "start_fallback"):
        assert bool(vinfo.get("_" + key, np.zeros(i + 1, bool))[i]) == (key in sinfo), key
        if key in sinfo:
            assert vinfo[key][i] == sinfo[key], key


@pytest.mark.parametrize("start_mode", ["zero", "random", "continuous", "chain", "mixture"])
def test_batched_env_equals_single_envs(start_mode):
    """Next-step autoreset, every start mode (fallbacks included), infos, reset options that
    hold for one reset only (autoresets draw new goals, as SyncVectorEnv does)."""
    N = 4
    venv = gym.make_vec("BioEye-v0", num_envs=N, vectorization_mode="vector_entry_point",
                        start_mode=start_mode)
    singles = [BioEyeEnv(start_mode=start_mode) for _ in range(N)]
    obs, vinfo = venv.reset(seed=11, options={"goal": (20.0, 5.0)})
    for i, e in enumerate(singles):
        o, info = e.reset(seed=11 + i, options={"goal": (20.0, 5.0)})
        np.testing.assert_array_equal(obs[i], o)
        _assert_infos_match(vinfo, info, i)
    rng = np.random.default_rng(0)
    done = np.zeros(N, bool)
    n_done, fallbacks, goals = 0, 0, set()
    for _ in range(400):
        a = rng.uniform(-1, 1, (N, 6)).astype(np.float32)
        obs, rew, term, trunc, vinfo = venv.step(a)
        for i, e in enumerate(singles):
            if done[i]:  # next-step autoreset
                (o, info), r, t = e.reset(), 0.0, False
                fallbacks += info["start_fallback"] != ""
                goals.add(tuple(e.goal_azel))
            else:
                o, r, t, _, info = e.step(a[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rew[i] == r and term[i] == t
            _assert_infos_match(vinfo, info, i)
        n_done += int(term.sum())
        done = term
    assert n_done >= 3 * N  # autoreset really exercised
    assert (20.0, 5.0) not in goals and len(goals) >= 2 * N  # the option did not persist
    if start_mode == "chain":
        assert fallbacks >= 1  # random actions leave the range: the fallback was compared too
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
    # velocity and torque carried as they are, the quaternion normalised once more (measured
    # exact, 2.2e-16 with SSE-only numpy)
    np.testing.assert_array_equal(env.state_vector[4:], last_state[4:])
    np.testing.assert_allclose(env.state_vector[:4], last_state[:4], rtol=0, atol=Q_NORMALISE)
    np.testing.assert_array_equal(env.u_hold, last_u)  # no pretension re-solved
    np.testing.assert_allclose(obs[3:6], np.clip(0.05 * last_state[4:7], -3, 3),
                               rtol=F32_RTOL)  # measured rel 4.7e-8
    total, rows, _ = run_episode(env, pulse_step, options={"goal": (0.0, 10.0)})
    terms = episode_cost(rows["rotvec"], rows["omega"], rows["motor_angles"], last_u,
                         env.goal_rotvec, env.control_dt_ms, env.cost)
    # measured rel 0 (AVX-512), 1.7e-16 (AVX2), 3.6e-16 (generic numba)
    assert total == pytest.approx(-terms.J, rel=return_rtol(len(rows["rotvec"])), abs=0)


@pytest.mark.parametrize("start_mode", ["zero", "random", "continuous", "chain", "mixture"])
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
                        "motor_angles", "tension", "gaze_error_deg", "is_success"):
                np.testing.assert_array_equal(f1[key][m], f2[key][m])
                np.testing.assert_array_equal(f1["_" + key], f2["_" + key])
            n_done += int(m.sum())
        for key in ("quat", "motor_angles", "reward_energy"):  # the reset's info where reset
            np.testing.assert_array_equal(i1[key], i2[key])
    assert n_done >= 2 * N  # autoresets really exercised


def test_layout_is_the_docstring_table_the_bounds_and_what_the_kernel_writes():
    from eye_gym.envs import layout as L

    doc = BioEyeEnv.__doc__
    table = doc[doc.index("## Observation Space"):doc.index("## Rewards")]
    rows = re.findall(r"^\s*\| ([\d-]+) \| (\w+) \|([^|]+)\|([^|]*)\|([^|]+)\|$", table,
                      flags=re.M)
    assert len(rows) == len(L.OBS_ENTRIES)
    for (index, name, desc, unit, bounds), e in zip(rows, L.OBS_ENTRIES, strict=True):
        lo, _, hi = index.partition("-")
        assert (int(lo), int(hi or lo) + 1) == (e.start, e.stop), name
        assert (name, desc.strip(), unit.strip()) == (e.name, e.description, e.unit)
        b = bounds.strip()
        want = (-float(b[3:]), float(b[3:])) if b.startswith("+/-") else \
            tuple(float(x) for x in b.strip("[]").split(","))
        assert want == (e.low, e.high), name
    env = BioEyeEnv()
    lo, hi = L.observation_bounds()
    np.testing.assert_array_equal(env.observation_space.low, lo)
    np.testing.assert_array_equal(env.observation_space.high, hi)
    assert sum(env.observation_structure.values()) == env.observation_space.shape[0] == L.OBS_SIZE
    # what the kernel writes where, against values computed here from the env's state
    obs, _ = env.reset(seed=0, options={"start": (10.0, -5.0), "goal": (-15.0, 8.0)})
    a = np.array([0.5, -2.0, 0.1, 0.0, 1.0, -0.3], np.float32)
    obs, _, _, _, info = env.step(a)
    s = env.state_vector
    O = L.OBS
    np.testing.assert_allclose(obs[O["rotvec"]], s[1:4] / s[0], rtol=F32_RTOL)  # measured 4.8e-8
    np.testing.assert_allclose(obs[O["omega"]], L.OMEGA_OBS_SCALE * s[4:7],
                               rtol=F32_RTOL)  # measured rel 3.2e-8
    np.testing.assert_allclose(obs[O["goal"]], env.goal_rotvec[1:],
                               rtol=F32_RTOL)  # measured rel 3.3e-8
    np.testing.assert_array_equal(obs[O["prev_action"]], np.clip(a, -1, 1))
    np.testing.assert_allclose(obs[O["start_yz"]],
                               rot.quat_to_rotvec(env.start_state.quat)[1:],
                               rtol=F32_RTOL)  # measured rel 9.5e-9
    for _ in range(30):  # later: speed / peak, against the env's state
        obs, _, term, _, info = env.step(np.zeros(6, np.float32))
        s = env.state_vector
        peak = obs[O["peak_speed"]] / L.OMEGA_OBS_SCALE
        np.testing.assert_allclose(obs[O["speed_to_peak"]],
                                   min(np.linalg.norm(s[4:7]) / peak, 1.0),
                                   rtol=1e-5)  # measured rel 6e-8 (peak_speed is float32)
        if term:
            break
    obs, _ = env.reset(seed=0, options={"start": (10.0, -5.0), "goal": (-15.0, 8.0)})
    obs, _, _, _, info = env.step(a)
    s = env.state_vector
    np.testing.assert_allclose(obs[O["elapsed"]], 1 / env.cost.t_max_steps(env.control_dt_ms),
                               rtol=F32_RTOL)  # measured rel 5.6e-9
    assert obs[O["saccade_ended"]] == 0.0 and obs[O["window_left"]] == 0.0
    np.testing.assert_array_equal(info["quat"], s[:4])
    np.testing.assert_array_equal(info["omega"], s[4:7])
    np.testing.assert_array_equal(info["motor_angles"], env.action_to_command(a))
    # the env's kernel and plant.tension (another compilation, other FMA contractions): a
    # tension's rounding (1.3e-13 N); measured rel 3.3e-16 (2.3e-15 N)
    np.testing.assert_allclose(info["tension"], env.plant.tension(s[:4], info["motor_angles"]),
                               rtol=0, atol=tension_rounding(env.plant.params))
    assert set(L.INFO) <= set(info)


def test_command_to_action_at_a_saturated_chain_pretension_is_finite():
    # issue 8's repro: a chain start whose carried command sits at u_max divided 0 by 0
    env = BioEyeEnv(start_mode="chain")
    run_episode(env, lambda k, o: np.array([0, 1, 0, 1, 0, 0], np.float32),
                options={"goal": (10.0, 0.0)}, seed=0)
    env.reset(options={"goal": (0.0, 0.0)})
    assert (env.u_hold == env.u_max).any()  # the case of the bug
    a = env.command_to_action(env.u_hold)
    np.testing.assert_array_equal(a, np.zeros(6, np.float32))
    np.testing.assert_array_equal(env.action_to_command(a), env.u_hold)
    u = np.array([0.0, 1.0, 2.5, 3.0, 0.3, 2.0])
    # as in test_action_mapping_reaches_the_physical_range; measured 5.3e-8
    np.testing.assert_allclose(env.action_to_command(env.command_to_action(u)), u, rtol=0,
                               atol=2.0**-24 * np.abs(u - env.u_hold).max() + 8 * EPS * 4)
    env.step(a)  # does not raise


@pytest.mark.parametrize("start_mode", ["continuous", "chain"])
def test_carried_starts_fall_back_and_never_raise(start_mode):
    from eye_gym.envs.episode import START_FALLBACKS, eccentricity_deg, start_problem

    env = BioEyeEnv(start_mode=start_mode)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    seen = set()
    for _ in range(200):
        done = False
        while not done:
            obs, r, done, _, _ = env.step(rng.uniform(-1, 1, 6).astype(np.float32))
            assert np.isfinite(obs).all() and np.isfinite(r)
        end = rot.quat_canonical(env.state_vector[:4])
        obs, info = env.reset()
        seen.add(info["start_fallback"])
        q = env.start_state.quat
        assert start_problem(q, env.oculomotor_range_deg) is None
        if info["start_fallback"] == "nearest":  # same gaze direction, eccentricity reduced
            assert start_problem(end, env.oculomotor_range_deg) is not None or \
                env.rows._solve(end) is None  # the carried end was not a valid start
            g_end, g0 = rot.gaze_direction(end), rot.gaze_direction(q)
            # the fallback gaze passes offset_gaze, listing_quat, quat_canonical and
            # gaze_direction: about 32 roundings of unit-size values, an angle of 32 EPS rad
            # (measured 2.1e-14 deg), and a direction error of that over the tangent part's
            # length sin(eccentricity) (measured 8.9e-16 rad)
            assert eccentricity_deg(g0) <= min(eccentricity_deg(g_end),
                                               env.oculomotor_range_deg) + np.degrees(32 * EPS)
            d_end = np.arctan2(g_end[2], -g_end[1])
            d0 = np.arctan2(g0[2], -g0[1])
            assert abs(np.angle(np.exp(1j * (d_end - d0)))) < 32 * EPS / np.hypot(g0[1], g0[2])
            np.testing.assert_array_equal(env.state_vector[4:], 0.0)  # at rest
        elif info["start_fallback"] == "" and start_mode == "chain":
            np.testing.assert_array_equal(env.start_state.quat, end)
        assert env.observation_space.contains(obs)
    assert seen <= set(START_FALLBACKS) and "nearest" in seen


def test_start_fallback_is_primary_where_nothing_nearer_is_feasible():
    env = BioEyeEnv(start_mode="continuous")
    env.reset(seed=0)
    # the eye is now (and a continuous start carries) out of the range
    env.rows.WS[0, :10] = np.r_[rot.listing_quat(60.0, 0.0), np.zeros(6)]
    env.rows._solve = lambda q: None  # no equilibrium anywhere but the cached primary one
    obs, info = env.reset()
    assert info["start_fallback"] == "primary"
    np.testing.assert_array_equal(env.start_state.quat, [1, 0, 0, 0])
    np.testing.assert_array_equal(env.u_hold, env.rows.pretension.primary)


def test_vector_env_never_gets_stuck_in_carried_starts():
    from eye_gym.envs.vector import BioEyeVectorEnv

    for mode in ("continuous", "chain"):
        venv = BioEyeVectorEnv(16, start_mode=mode)
        venv.reset(seed=0)
        rng = np.random.default_rng(1)
        fell_back = 0
        for _ in range(600):
            obs, r, term, _, info = venv.step(rng.uniform(-1, 1, (16, 6)).astype(np.float32))
            assert np.isfinite(obs).all() and np.isfinite(r).all()
            if "start_fallback" in info:
                fell_back += int((info["start_fallback"][info["_start_fallback"]] != "").sum())
        assert fell_back >= (1 if mode == "chain" else 0), mode  # chain leaves the range often


def test_vector_reset_seeds_options_and_rejections():
    from eye_gym.envs.vector import BioEyeVectorEnv

    venv = BioEyeVectorEnv(4)
    obs, _ = venv.reset(seed=[1, 2, 3, 40])
    for i, s in enumerate([1, 2, 3, 40]):
        np.testing.assert_array_equal(obs[i], BioEyeEnv().reset(seed=s)[0])
    obs2, _ = venv.reset(seed=[1, None, 3, None])
    np.testing.assert_array_equal(obs2[[0, 2]], obs[[0, 2]])
    for bad, exc in (([1, 2], ValueError), ([1, 2, 3, -1], ValueError), ("7", TypeError),
                     ([1.5, 2, 3, 4], ValueError)):
        with pytest.raises(exc, match="seed"):
            venv.reset(seed=bad)
    with pytest.raises(ValueError, match="unknown reset options.*'colour'"):
        venv.reset(options={"colour": 1})
    with pytest.raises(ValueError, match="oculomotor range"):
        venv.reset(options={"start": (60.0, 0.0)})
    with pytest.raises(ValueError, match=r"goals'\]\[2\]"):
        venv.reset(options={"goals": [(0, 0), (5, 0), (80, 0), (0, 5)]})
    obs, _ = venv.reset(options={"goals": [(0, 10), (5, 0), (-20, 0), (0, 5)]})
    np.testing.assert_array_equal(venv.goal_azel, [(0, 10), (5, 0), (-20, 0), (0, 5)])
    with pytest.raises(ValueError, match="autoreset_mode"):
        BioEyeVectorEnv(2, autoreset_mode="Disabled")
    with pytest.raises(ValueError, match="num_envs"):
        BioEyeVectorEnv(0)


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
@pytest.mark.parametrize("start_mode", ["random", "chain"])
def test_copied_mid_episode_env_continues_the_episode(how, start_mode):
    import copy

    env = BioEyeEnv(start_mode=start_mode)
    run_episode(env, pulse_step, seed=3)  # something to carry into the next start
    env.reset()
    for k in range(5):
        env.step(pulse_step(k, None))
    twin = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    for k in range(5, 200):
        a = pulse_step(k, None)
        out1, out2 = env.step(a), twin.step(a)
        np.testing.assert_array_equal(out1[0], out2[0])
        assert out1[1:4] == out2[1:4]
        if out1[2]:
            break
    # the generator and the carried state continue too: the next episodes agree
    np.testing.assert_array_equal(env.reset()[0], twin.reset()[0])


def test_carried_start_problem_predicts_the_fallback():
    env = BioEyeEnv(start_mode="continuous")
    assert env.carried_start_problem() is None  # nothing carried yet
    run_episode(env, lambda k, o: np.array([0, -1, 0, 1, 0, 0], np.float32),
                options={"goal": (20.0, 0.0)}, seed=0)  # thrown far right, out of the range
    why = env.carried_start_problem()
    assert "outside the oculomotor range of 40 deg" in why
    assert env.carried_start_problem("chain") == why
    _, info = env.reset()
    assert info["start_fallback"] == "nearest"
    run_episode(env, lambda k, o: np.zeros(6, np.float32), seed=1)  # holds still: valid end
    assert env.carried_start_problem() is None
    assert env.reset()[1]["start_fallback"] == ""


def test_copied_batched_env_continues():
    import copy

    from gymnasium.vector import AutoresetMode

    venv = gym.make_vec("BioEye-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.SAME_STEP, start_mode="chain")
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(30):
        venv.step(rng.uniform(-1, 1, (3, 6)).astype(np.float32))
    twins = [copy.deepcopy(venv), pickle.loads(pickle.dumps(venv))]
    for _ in range(100):  # autoresets included: the generators were copied too
        a = rng.uniform(-1, 1, (3, 6)).astype(np.float32)
        o, r, t, _, _ = venv.step(a)
        for twin in twins:
            o2, r2, t2, _, _ = twin.step(a)
            np.testing.assert_array_equal(o, o2)
            np.testing.assert_array_equal(r, r2)
            np.testing.assert_array_equal(t, t2)


def _smooth_random_rollout(mode: str, n: int = 32, steps: int = 300, seed: int = 0):
    """Observations of ``n`` batched eyes under piecewise-constant random actions (|a| <= 0.6,
    redrawn every 5 control steps), autoreset included."""
    from eye_gym.envs.vector import BioEyeVectorEnv

    v = BioEyeVectorEnv(n, start_mode=mode, random_start_max_deg=30.0)
    o, _ = v.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [o]
    for k in range(steps):
        if k % 5 == 0:
            a = rng.uniform(-0.6, 0.6, (n, 6)).astype(np.float32)
        o, *_ = v.step(a)
        out.append(o)
    return np.concatenate(out)


def test_no_observation_entry_is_near_constant_or_blows_up_under_normalisation():
    """Issue 10: v0's start torsion was exactly 0 in every "zero" and "random" start and ~1e-4
    after a saccade, so VecNormalize divided it by sqrt(1e-8). Over the training mixture every
    entry varies, and the statistics of the mixture keep every start mode's observations
    within VecNormalize's clip range."""
    from eye_gym.envs.episode import BASE_START_MODES
    from eye_gym.envs.layout import OBS_ENTRIES

    names = [f"{e.name}[{j}]" for e in OBS_ENTRIES for j in range(e.size)]
    mix = _smooth_random_rollout("mixture")
    mu, sd = mix.mean(0), mix.std(0)
    assert sd.min() >= 0.01, names[sd.argmin()]  # measured 0.025 (rotvec[0], the torsion)
    for mode in BASE_START_MODES:
        d = _smooth_random_rollout(mode, seed=1)
        z = np.abs(d - mu) / np.sqrt(sd ** 2 + 1e-8)  # VecNormalize's epsilon
        assert z.max() <= 10.0, (mode, names[z.max(0).argmax()])  # measured 5.6-9.1 (chain)
        if mode != "zero":  # the start entries vary in every eccentric start mode
            assert d[:, 19:21].std(0).min() >= 0.02, mode  # measured >= 0.041 (continuous)


def test_start_mixture_draws_the_documented_modes():
    from eye_gym.envs.episode import DEFAULT_START_MIXTURE

    env = BioEyeEnv(start_mode="mixture")
    assert env.start_mixture == DEFAULT_START_MIXTURE
    primary, episodes = 0, 400
    env.reset(seed=3)
    for _ in range(episodes):
        obs, _ = env.reset()
        primary += bool(np.all(obs[19:21] == 0.0))
    # resets with no step between them: a "continuous" start begins where the eye is, i.e. at
    # the last start, so primary is a two-state Markov chain (zero -> primary, random ->
    # eccentric, continuous -> as before) with stationary P(primary) = 0.25 / (0.25 + 0.25)
    # = 0.5 and second eigenvalue 0.5 (variance x3: SD 0.043); measured 202/400
    assert 0.37 <= primary / episodes <= 0.63
    only_random = BioEyeEnv(start_mode="mixture", start_mixture={"random": 1.0, "zero": 0.0})
    only_random.reset(seed=0)
    assert all(np.any(only_random.reset()[0][19:21] != 0.0) for _ in range(20))
    for bad, err in (({"zero": -1.0}, ValueError), ({"sideways": 1.0}, ValueError),
                     ({"zero": 0.0}, ValueError), ([("zero", 1.0)], TypeError),
                     ({"zero": float("nan")}, ValueError)):
        with pytest.raises(err, match="start_mixture"):
            BioEyeEnv(start_mode="mixture", start_mixture=bad)


def test_bioeye_v0_is_the_env_and_the_only_version():
    """The design card's id: ``BioEye-v0`` makes today's env with no warning (every warning
    is an error here), and no other ``BioEye-v*`` id is registered (issue 18)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make("BioEye-v0")
        obs, _ = env.reset(seed=0)
    assert eye_gym.ENV_ID == "BioEye-v0"
    assert isinstance(env.unwrapped, BioEyeEnv) and obs.shape == (21,)
    assert env.unwrapped.observation_structure == dict(OBSERVATION_STRUCTURE)
    ids = sorted(k for k in gym.registry if re.fullmatch(r"BioEye-v\d+", k))
    assert ids == ["BioEye-v0"]
    assert gym.spec(eye_gym.PLAN_ENV_ID).id == "BioEyePlan-v0"  # stays as it is
