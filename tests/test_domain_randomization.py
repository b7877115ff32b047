"""Domain randomisation of BioEye-v0 (issue 22, item 1): per-episode plants, motor latency,
observation noise and delay; seeded, batched == single bit for bit, reward == -J of the drawn
plant, the ranges as documented, the draw in info, clear errors."""

import copy
import json
import math
import pickle
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import EPS, return_rtol, rollout_rounding

import eye_gym  # noqa: F401  (registers the envs)
from eye_gym.cost import episode_cost
from eye_gym.envs import BioEyeEnv
from eye_gym.envs.layout import OBS, OMEGA_OBS_SCALE
from eye_gym.envs.vector import BioEyeVectorEnv
from eye_gym.params import DEFAULT_PARAMS, PlantParams
from eye_gym.plant import EyePlant
from eye_gym.plant.plant import IntegrationDivergedError
from eye_gym.randomization import (
    DRAW_INFO_FIELDS,
    PRESETS,
    PlantRandomization,
    get_randomization,
)

GOAL = (15.0, 5.0)
SENSED = np.r_[np.arange(OBS["rotvec"].start, OBS["rotvec"].stop),
               np.arange(OBS["omega"].start, OBS["omega"].stop)]
EXACT = np.setdiff1d(np.arange(21), SENSED)
PLANT_ONLY = PRESETS["stress"].replace(latency_ms=(0, 0), obs_noise_deg=0.0,
                                       obs_noise_deg_s=0.0, obs_delay_steps=(0, 0))


def pulse(k: int) -> np.ndarray:
    """A rightward pulse-step action (the shape of a saccade command)."""
    a = np.zeros(6, np.float32)
    a[3], a[1] = (0.6, -0.6) if k < 8 else (0.15, -0.15)
    return a


def play(env, actions, seed=None, options=None):
    """Reset, then step ``actions`` (callable of the step index, or an array) to the
    episode's end: (reset obs, reset info, [(obs, reward, terminated, info), ...])."""
    obs0, info0 = env.reset(seed=seed, options=options)
    rows = []
    for k in range(1000):
        a = actions(k) if callable(actions) else actions[k]
        obs, r, term, _, info = env.step(a)
        rows.append((obs, r, term, info))
        if term:
            break
    return obs0, info0, rows


def assert_draws_equal(a: dict, b: dict, i=None):
    assert set(a) == set(b) == set(DRAW_INFO_FIELDS)
    for k in a:
        np.testing.assert_array_equal(a[k] if i is None else a[k][i], b[k], err_msg=k)


# --- seeding and the batched env ----------------------------------------------------------------

def test_seeded_episodes_are_identical_and_each_draws_a_new_eye():
    """The same seed gives the same plants, latencies, readings, rewards and infos bit for
    bit; each episode draws a new eye; another seed another one."""
    def run(seed):
        env = BioEyeEnv(plant_randomization="stress", start_mode="random", motor_noise=0.2)
        out = []
        for ep in range(3):
            obs0, info0, rows = play(env, pulse, seed=seed if ep == 0 else None)
            out.append((obs0, info0["plant_draw"], env.plant.params,
                        [(o, r, i["quat"]) for o, r, _, i in rows]))
        return out

    a, b, c = run(3), run(3), run(4)
    for (o1, d1, p1, r1), (o2, d2, p2, r2) in zip(a, b, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert_draws_equal(d1, d2)
        assert p1 == p2
        for (x1, y1, q1), (x2, y2, q2) in zip(r1, r2, strict=True):
            np.testing.assert_array_equal(x1, x2)
            assert y1 == y2
            np.testing.assert_array_equal(q1, q2)
    digests = {ep[2].digest() for ep in a}
    assert len(digests) == 3 and DEFAULT_PARAMS.digest() not in digests
    assert a[0][2] != c[0][2]


@pytest.mark.parametrize("start_mode", ["random", "chain"])
@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_batched_env_equals_single_envs_with_randomization(start_mode, mode):
    """Eye i of the batched env seeded s replays a single env seeded s + i bit for bit under
    plant draws, latency, observation noise and delay and motor noise: observations, rewards,
    terminations and infos (the draws of every reset included), through autoresets."""
    N, seed = 3, 7
    kw = dict(plant_randomization="stress", start_mode=start_mode, motor_noise=0.2)
    venv = BioEyeVectorEnv(num_envs=N, autoreset_mode=mode, **kw)
    singles = [BioEyeEnv(**kw) for _ in range(N)]
    obs, vinfo = venv.reset(seed=seed)
    for i, e in enumerate(singles):
        o, info = e.reset(seed=seed + i)
        np.testing.assert_array_equal(obs[i], o)
        assert vinfo["_plant_draw"][i]
        assert_draws_equal(vinfo["plant_draw"], info["plant_draw"], i)
    rng = np.random.default_rng(0)
    done = np.zeros(N, bool)
    n_resets = np.zeros(N, int)
    for _ in range(250):
        a = rng.uniform(-1, 1, (N, 6)).astype(np.float32)
        obs, rew, term, _, vinfo = venv.step(a)
        for i, e in enumerate(singles):
            if mode == "NextStep" and done[i]:
                (o, info), r, t = e.reset(), 0.0, False
            else:
                o, r, t, _, info = e.step(a[i])
                if t and mode == "SameStep":
                    final = vinfo["final_info"]
                    np.testing.assert_array_equal(final["quat"][i], info["quat"])
                    assert final["reward_energy"][i] == info["reward_energy"]
                    np.testing.assert_array_equal(vinfo["final_obs"][i], o)
                    o, info = e.reset()
            np.testing.assert_array_equal(obs[i], o)
            assert rew[i] == r and term[i] == t
            for key in ("rotvec", "quat", "omega", "motor_angles", "tension", "elastic_torque"):
                np.testing.assert_array_equal(vinfo[key][i], info[key], err_msg=key)
            if "plant_draw" in info:
                n_resets[i] += 1
                assert vinfo["_plant_draw"][i]
                assert_draws_equal(vinfo["plant_draw"], info["plant_draw"], i)
                assert venv.plants[i].params == e.plant.params
            else:
                assert not vinfo.get("_plant_draw", np.zeros(N, bool))[i]
        done = term
    assert n_resets.min() >= 2  # every eye's autoresets (with their draws) were compared


# --- the reward and the physics ----------------------------------------------------------------

def test_reward_is_minus_J_of_the_drawn_plants_own_rollout():
    """The return equals -J (eye_gym.cost.episode_cost) of the drawn plant's rollout of the
    commands it played (the issued ones, held for a control period and delayed by the drawn
    latency) with J_E of the issued commands; the nominal plant's rollout of the same commands
    has another J (the env really played the drawn plant)."""
    spec = PLANT_ONLY.replace(latency_ms=(5, 5))  # 5 ms: not a multiple of the 3-ms period
    env = BioEyeEnv(plant_randomization=spec)
    rng = np.random.default_rng(1)
    acts = rng.uniform(-0.6, 0.6, (100, 6)).astype(np.float32)
    _, info0, rows = play(env, acts, seed=4, options={"goal": GOAL})
    assert info0["plant_draw"]["latency_ms"] == 5
    n, m = len(rows), env.n_ms
    U = np.array([i["motor_angles"] for _, _, _, i in rows])  # the commands issued
    played = np.concatenate([np.tile(env.u_hold, (5, 1)), np.repeat(U, m, axis=0)])[:n * m]
    k = np.arange(m - 1, n * m, m)  # the physics step that ends each control period
    traj = env.plant.rollout(played, env.start_state)
    q = np.array([i["quat"] for _, _, _, i in rows])
    np.testing.assert_allclose(q, traj.quat[k], rtol=0, atol=rollout_rounding(n * m))
    # measured 0.0
    total = sum(r for _, r, _, _ in rows)
    terms = episode_cost(traj.rotvec[k], traj.omega[k], U, env.u_hold, env.goal_rotvec,
                         env.control_dt_ms, env.cost)
    assert terms.T + env.cost.window == n
    assert total == pytest.approx(-terms.J, rel=return_rtol(n), abs=0)  # measured 0.0
    nominal = EyePlant().rollout(played, env.start_state)
    J_nom = episode_cost(nominal.rotvec[k], nominal.omega[k], U, env.u_hold, env.goal_rotvec,
                         env.control_dt_ms, env.cost).J
    assert abs(J_nom - terms.J) > 1e-3 * terms.J


def test_latency_shifts_the_plants_input_by_exactly_the_delay():
    """With a latency of L ms the plant's state at the end of every control period equals
    that of a latency-0 env on the same drawn plant, stepped every 1 ms, fed the held command
    for L ms and then each issued command for 3 ms (L = 2: commands shift within periods;
    L = 3: by one whole period). The same compiled kernel computes both sides: exact."""
    acts = [pulse(k) for k in range(100)]
    for lat in (2, 3):
        env = BioEyeEnv(plant_randomization=PLANT_ONLY.replace(latency_ms=(lat, lat)))
        _, info0, rows = play(env, acts, seed=5, options={"goal": GOAL})
        assert info0["plant_draw"]["latency_ms"] == lat
        ref = BioEyeEnv(plant_randomization=PLANT_ONLY, control_dt_ms=1)
        ref.reset(seed=5, options={"goal": GOAL})  # the same plant: the draws do not depend
        # on the ranges
        assert ref.plant.params == env.plant.params and ref.plant_draw.latency_ms == 0
        np.testing.assert_array_equal(ref.u_hold, env.u_hold)
        shifted = [np.zeros(6, np.float32)] * lat + [a for a in acts for _ in range(3)]
        compared = 0
        for j in range(3 * len(rows)):
            *_, term, _, info = ref.step(shifted[j])
            if j % 3 == 2:
                np.testing.assert_array_equal(info["quat"], rows[j // 3][3]["quat"])
                np.testing.assert_array_equal(info["omega"], rows[j // 3][3]["omega"])
                compared += 1
            if term:
                break
        assert compared >= 15  # the whole saccade (the 1-ms env ends W = 5 ms after it)
    # and the latency is felt: the first period of the L = 3 env holds still
    np.testing.assert_array_equal(rows[0][3]["quat"], env.start_state.quat)


def test_observation_noise_and_delay_change_only_the_observation():
    """Sensor noise and delay leave the plant, the rewards and info's true values exactly as
    without them; the observation's rotvec and omega entries are the true ones of
    obs_delay_steps earlier plus Gaussian noise of the documented SD (in the observation's
    units), every other entry is exact."""
    sd_deg, sd_deg_s = 0.5, 20.0
    base = PLANT_ONLY.replace(latency_ms=(2, 2))
    clean = BioEyeEnv(plant_randomization=base)
    delayed = BioEyeEnv(plant_randomization=base.replace(obs_delay_steps=(1, 1)))
    noisy = BioEyeEnv(plant_randomization=base.replace(obs_noise_deg=sd_deg,
                                                       obs_noise_deg_s=sd_deg_s))
    acts = [pulse(k) for k in range(100)]
    runs = [play(e, acts, seed=9, options={"goal": GOAL}) for e in (clean, delayed, noisy)]
    (c0, ci, c), (d0, _, d), (n0, ni, n) = runs
    assert clean.plant.params == delayed.plant.params == noisy.plant.params
    assert ni["plant_draw"]["obs_noise_deg"] == sd_deg
    assert len(c) == len(d) == len(n)
    for (oc, rc, _, ic), (od, rd, _, idd), (on, rn, _, inn) in zip(c, d, n, strict=True):
        assert rc == rd == rn
        for key in ("rotvec", "quat", "omega", "motor_angles", "tension"):
            np.testing.assert_array_equal(ic[key], idd[key])
            np.testing.assert_array_equal(ic[key], inn[key])
        np.testing.assert_array_equal(oc[EXACT], od[EXACT])
        np.testing.assert_array_equal(oc[EXACT], on[EXACT])
    # delay: the reading of one control step earlier (the first reading before the first step)
    clean_obs = [c0] + [o for o, *_ in c]
    delayed_obs = [d0] + [o for o, *_ in d]
    np.testing.assert_array_equal(delayed_obs[0][SENSED], clean_obs[0][SENSED])
    for k in range(1, len(clean_obs)):
        np.testing.assert_array_equal(delayed_obs[k][SENSED], clean_obs[k - 1][SENSED])
    # noise: (reading - truth) / SD is standard normal (90 + 90 samples: the SD within 25%,
    # a 3.4-sigma band of its estimate, and the mean within 4 sigma)
    rv = np.array([o[OBS["rotvec"]] for o in [n0] + [o for o, *_ in n]], float)
    om = np.array([o[OBS["omega"]] for o in [n0] + [o for o, *_ in n]], float)
    true_rv = np.array([ci["rotvec"]] + [i["rotvec"] for *_, i in c])
    true_om = np.array([ci["omega"]] + [i["omega"] for *_, i in c])
    z_r = (rv - true_rv) / (0.5 * math.radians(sd_deg))
    z_w = (om - OMEGA_OBS_SCALE * true_om) / (OMEGA_OBS_SCALE * math.radians(sd_deg_s))
    for z in (z_r, z_w):
        assert abs(z.std() - 1.0) < 0.25 and abs(z.mean()) < 4.0 / math.sqrt(z.size), z.std()


def test_zero_action_holds_a_drawn_eye_still_through_the_latency():
    """Action 0 is the drawn plant's own pretension, and the commands in flight at the start
    are that held command: the eye does not move (its state stays exactly the start's)."""
    env = BioEyeEnv(plant_randomization="stress", start_mode="random")
    for seed in range(3):
        _, info, rows = play(env, lambda k: np.zeros(6, np.float32), seed=seed)
        assert env.plant.params != DEFAULT_PARAMS
        for *_, i in rows:
            np.testing.assert_array_equal(i["quat"], env.start_state.quat)


# --- the ranges, the info, the errors -----------------------------------------------------------

@pytest.mark.parametrize("name", ["orient", "stress"])
def test_preset_draws_stay_within_the_documented_ranges(name):
    """Every factor and offset of 300 draws lies in the preset's documented range and spans
    most of it; the drawn parameters are the nominal ones times the factors (plus the
    offsets); the preset's numbers are docs/sim2real.md's table."""
    spec = PRESETS[name]
    rng = np.random.default_rng(0)
    draws = [spec.draw(rng) for _ in range(300)]
    p0 = DEFAULT_PARAMS
    for field_, keys in (("inertia", ["inertia_factor"]), ("damping", ["damping_factor"]),
                         ("cable_k", ["cable_k_factor"]),
                         ("spindle_radius", ["spindle_radius_factor"]),
                         ("deadzone", ["deadzone_omega_factor", "deadzone_torque_factor"])):
        x = getattr(spec, field_)
        for key in keys:
            f = np.array([d.info()[key] for d in draws])
            assert f.min() >= 1 - x and f.max() <= 1 + x, key
            assert f.min() < 1 - 0.9 * x and f.max() > 1 + 0.9 * x, key  # the range is used
    for key, x in (("insertion_offset_mm", spec.insertion_mm),
                   ("routing_offset_mm", spec.routing_mm)):
        off = np.array([d.info()[key] for d in draws])
        # the offset is recomputed from the drawn points: 2 roundings of a 0.1 m coordinate
        assert np.abs(off).max() <= x + 2 * EPS * 0.1 * 1e3 and np.abs(off).max() > 0.95 * x
    for key, (lo, hi) in (("latency_ms", spec.latency_ms),
                          ("obs_delay_steps", spec.obs_delay_steps)):
        v = {d.info()[key] for d in draws}
        assert v == set(range(lo, hi + 1)), key
    for d in draws[:20]:
        i, p = d.info(), d.params
        np.testing.assert_array_equal(p.inertia, p0.inertia * i["inertia_factor"])
        np.testing.assert_array_equal(p.damping, p0.damping * i["damping_factor"])
        assert p.cable_k == p0.cable_k * i["cable_k_factor"]
        assert p.spindle_radius == p0.spindle_radius * i["spindle_radius_factor"]
        assert p.deadzone_torque == p0.deadzone_torque * i["deadzone_torque_factor"]
        np.testing.assert_allclose(p.head_points, p0.head_points + 1e-3 * i["routing_offset_mm"],
                                   rtol=0, atol=4 * EPS * 0.1)  # a few roundings of 0.1 m
    doc = (Path(__file__).resolve().parents[1] / "docs" / "sim2real.md").read_text()
    table = {}
    for row in re.findall(r"^\| ``(\w+)`` \|([^\n]*)$", doc, flags=re.M):
        cells = [c.strip() for c in row[1].split("|")]
        table[row[0]] = cells
    col = 0 if name == "orient" else 1
    for f, v in spec.to_dict().items():
        shown = table[f][col]
        nums = [abs(float(s)) for s in re.findall(r"[-+]?\d*\.?\d+", shown)]
        expected = v if isinstance(v, list) else [v * 100 if f in (
            "inertia", "damping", "cable_k", "spindle_radius", "deadzone") else v]
        assert nums[:len(expected)] == pytest.approx(expected), (f, shown)


def test_info_and_the_env_carry_the_draw():
    """The reset's info["plant_draw"] is the episode's draw: env.plant's parameters are the
    nominal ones times its factors, env.plant_draw its object; info's values stay true (the
    observation is the reading); steps do not repeat it."""
    nominal = DEFAULT_PARAMS.replace(cable_k=22.0)
    env = BioEyeEnv(plant_params=nominal, plant_randomization="orient")
    assert env.plant is env.nominal_plant and env.plant_draw is None  # before the first reset
    obs, info = env.reset(seed=2)
    d = info["plant_draw"]
    assert_draws_equal(d, env.plant_draw.info())
    assert env.plant.params.cable_k == 22.0 * d["cable_k_factor"]
    np.testing.assert_array_equal(env.plant.params.inertia, nominal.inertia * d["inertia_factor"])
    assert env.nominal_plant.params == nominal
    assert d["obs_noise_deg"] == 0.1 and d["latency_ms"] in range(5)
    _, _, _, _, step_info = env.step(np.zeros(6, np.float32))
    assert "plant_draw" not in step_info
    np.testing.assert_array_equal(step_info["rotvec"], info["rotvec"])  # true: still at rest
    assert not np.array_equal(obs[OBS["rotvec"]], np.float32(info["rotvec"]))  # the reading


def test_invalid_specs_are_clear_errors():
    """A bad spec names the argument or field, the value and what is allowed."""
    cases = [
        ("oriental", ValueError, r"plant_randomization must be None, one of \['orient', "
                                 r"'stress'\].*got 'oriental'"),
        (3, TypeError, "plant_randomization must be None, one of .* got int"),
        ({"inertial": 0.1}, ValueError, r"unknown fields \['inertial'\]; allowed: "),
        ({"inertia": 1.0}, ValueError, r"plant_randomization.inertia must be in \[0, 1\) .*"
                                       "got 1.0"),
        ({"damping": -0.1}, ValueError, r"plant_randomization.damping must be in \[0, 1\]"),
        ({"cable_k": True}, TypeError, "plant_randomization.cable_k must be a real number"),
        ({"routing_mm": 6.0}, ValueError, r"routing_mm must be in \[0, 5\] mm, got 6.0"),
        ({"latency_ms": (3, 1)}, ValueError, r"latency_ms high must be a whole number \(low, "
                                             r"high\) whole ms with 0 <= low <= high <= 50, got 1"),
        ({"latency_ms": (0, 2.5)}, ValueError, "latency_ms high must be a whole number"),
        ({"latency_ms": 4}, TypeError, r"latency_ms must be \(low, high\)"),
        ({"obs_delay_steps": (0, 21)}, ValueError, "obs_delay_steps high must be a whole "
                                                   "number .* <= 20"),
        ({"obs_noise_deg": float("nan")}, ValueError, "obs_noise_deg must be in"),
    ]
    for spec, exc, message in cases:
        with pytest.raises(exc, match=message):
            BioEyeEnv(plant_randomization=spec)
    # a latency that is no whole number of physics steps (dt = 2 ms)
    with pytest.raises(ValueError, match=r"latency_ms: 1 ms is not a whole number of physics "
                                         r"steps \(PlantParams.dt = 2 ms\)"):
        BioEyeEnv(plant_params=DEFAULT_PARAMS.replace(dt=0.002), control_dt_ms=4,
                  plant_randomization={"latency_ms": (0, 2)})
    # ranges whose stiffest corner the integrator cannot follow: an error at construction
    with pytest.raises(IntegrationDivergedError, match="plant_randomization .* the corner: "
                                                       "PlantParams.*too stiff"):
        BioEyeEnv(plant_randomization={"inertia": 0.9999, "cable_k": 0.99})
    # all ranges 0: no randomisation (the nominal env)
    assert get_randomization({}) is None and get_randomization(PlantRandomization()) is None
    assert BioEyeEnv(plant_randomization={"latency_ms": (0, 0)}).plant_randomization is None


def test_drawn_plants_are_valid_stable_and_have_a_pretension():
    """Every draw of "stress" (the wider preset) is a valid plant with an Eq. (22) pretension
    at primary position on which the integrator is linearly stable, with a margin; so are the
    draws around a wrapped-cable plant, whose insertion points may not enter the globe."""
    rng = np.random.default_rng(3)
    worst = 0.0
    for nominal in (DEFAULT_PARAMS, PlantParams(cable_path="wrapped")):
        for _ in range(60):
            p = PRESETS["stress"].draw(rng, nominal).params
            assert p.cable_path == nominal.cable_path
            if p.cable_path == "wrapped":
                assert np.all(np.linalg.norm(p.eye_points, axis=1) >= p.eye_radius)
            plant = EyePlant(p)
            st = plant.linear_stability(plant.pretension())
            assert not st.unstable
            worst = max(worst, float(np.abs(st.eigenvalues).max()) * p.dt)
    for corner in PRESETS["stress"].corners():
        plant = EyePlant(corner)
        st = plant.linear_stability(plant.pretension())
        assert not st.unstable
        worst = max(worst, float(np.abs(st.eigenvalues).max()) * corner.dt)
    assert worst < 0.5  # measured 0.27 (a corner; 0.23 over the draws); RK4: stable to 2.8


def test_randomized_env_pickles_mid_episode_and_the_nominal_env_is_unchanged():
    """A copied randomised env goes on with the episode's drawn plant, latency ring and
    sensor; an all-zero spec builds the nominal env (same kernel, same bits)."""
    env = BioEyeEnv(plant_randomization="stress", motor_noise=0.2)
    env.reset(seed=1)
    for k in range(4):
        env.step(pulse(k))
    twins = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    for k in range(4, 40):
        o, r, t, _, _ = env.step(pulse(k))
        for tw in twins:
            o2, r2, t2, _, _ = tw.step(pulse(k))
            np.testing.assert_array_equal(o, o2)
            assert r == r2 and t == t2
        if t:
            break
    a = play(BioEyeEnv(), pulse, seed=3)
    b = play(BioEyeEnv(plant_randomization={"inertia": 0.0}), pulse, seed=3)
    for (o1, r1, _, _), (o2, r2, _, _) in zip(a[2], b[2], strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


def test_plan_env_plays_the_drawn_plant_batched_as_single():
    """BioEyePlan-v0 takes the randomisation too: the plant and latency parts (its
    observation, the commanded start and the goal, is no sensor reading: no noise, no delay);
    the batched plan env reproduces the single one bit for bit, draws included."""
    from eye_gym.envs.plan import BioEyePlanEnv
    from eye_gym.envs.plan_vector import BioEyePlanVectorEnv

    N = 3
    venv = BioEyePlanVectorEnv(num_envs=N, plant_randomization="orient", start_mode="random")
    obs, vinfo = venv.reset(seed=2)
    acts = np.random.default_rng(0).uniform(-0.3, 0.3, (N, 19)).astype(np.float32)
    vobs, vrew, _, _, vstep = venv.step(acts)
    for i in range(N):
        env = BioEyePlanEnv(plant_randomization="orient", start_mode="random")
        o, info = env.reset(seed=2 + i)
        np.testing.assert_array_equal(obs[i], o)
        assert_draws_equal(vinfo["plant_draw"], info["plant_draw"], i)
        assert info["plant_draw"]["obs_noise_deg"] == 0.0
        assert env.eye.plant_randomization == PRESETS["orient"].without_sensing()
        o, r, _, _, sinfo = env.step(acts[i])
        np.testing.assert_array_equal(vobs[i], o)
        assert vrew[i] == r and vstep["J"][i] == sinfo["J"]
        assert env.plant is env.eye.plant and env.plant.params != DEFAULT_PARAMS


def test_training_conditions_include_the_randomization():
    """The randomisation is a task condition: an agent trained under "orient" (its metadata,
    through JSON) runs on "orient" envs and is refused on nominal ones, a nominal agent is
    refused on "orient" envs unless allowed; the nominal plant's digest is unchanged by the
    draws."""
    from eye_gym.agents.rl import conditions as C

    orient = BioEyeEnv(plant_randomization="orient")
    nominal = BioEyeEnv()
    orient.reset(seed=0)
    assert orient.plant.params != DEFAULT_PARAMS
    meta = {"env_kwargs": {"plant_randomization": "orient"},
            "plant_digest": DEFAULT_PARAMS.digest(), "cost_params": orient.cost.to_dict(),
            "task_conditions": json.loads(json.dumps(
                {k: v for k, v in C.env_conditions(orient).items() if k not in ("plant",
                                                                               "cost")}))}
    trained = C.training_conditions(meta)
    assert trained == C.env_conditions(orient)
    assert C.check("ppo-dr", trained, orient) == {}
    with pytest.raises(C.ConditionMismatch, match=r"plant_randomization: trained \{'inertia': "
                                                  r"0.2.*env None"):
        C.check("ppo-dr", trained, nominal)
    base = C.training_conditions({"env_kwargs": {}, "plant_digest": DEFAULT_PARAMS.digest(),
                                  "cost_params": nominal.cost.to_dict()})
    with pytest.raises(C.ConditionMismatch, match="allow_mismatch=\\('plant_randomization',\\)"):
        C.check("ppo", base, orient)
    allowed = C.check("ppo", base, orient, allow=["plant_randomization"])
    assert set(allowed) == {"plant_randomization"}
    stress = BioEyeEnv(plant_randomization="stress")
    diff = C.differences(trained, C.env_conditions(stress))
    assert {C.condition_of(k) for k in diff} == {"plant_randomization"}
    assert "plant_randomization.inertia" in diff  # field by field
