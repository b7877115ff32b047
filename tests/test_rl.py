"""RL agents: short PPO/SAC runs learn an easy goal, save/load round trips, the shipped agents,
the loader's errors, and train.py's zoo layout and resume."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")
torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from stable_baselines3 import PPO, SAC  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

import eye_gym  # noqa: E402,F401
from eye_gym.agents.rl import (  # noqa: E402
    LOWPASS,
    SHIPPED_DIR,
    ActionMap,
    FixedGoalWrapper,
    GoalCycleWrapper,
    LowPassAction,
    PotentialShaping,
    SB3Policy,
    apply_lowpass,
    load_policy,
    map_action,
    paper_goals,
)
from eye_gym.agents.rl.artifacts import latest_checkpoint, model_algo  # noqa: E402
from eye_gym.cli import train  # noqa: E402
from eye_gym.envs.bioeye import BioEyeEnv  # noqa: E402
from eye_gym.evaluation import run_saccade, run_set  # noqa: E402
from eye_gym.params import PlantParams  # noqa: E402
from eye_gym.saccade_sets import paper_set  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
GOAL = (15.0, 0.0)  # the easy fixed goal: 15 deg rightward from primary


def _fixed_env(n: int = 1, seed: int = 0, shaping: bool = False) -> DummyVecEnv:
    def make():
        env = FixedGoalWrapper(gym.make("BioEye-v0"), GOAL)
        return PotentialShaping(env, gamma=0.99) if shaping else env

    venv = DummyVecEnv([make for _ in range(n)])
    venv.seed(seed)
    return venv


def _det_cost(model) -> float:
    """Exact J of the deterministic policy on the fixed goal."""
    return run_saccade(BioEyeEnv(), SB3Policy(model, "test"), GOAL).J


def _hold_cost() -> float:
    return run_saccade(BioEyeEnv(), _Hold(), GOAL).J


def _start_from_hold(mean_layer: torch.nn.Module) -> None:
    """Zero the action-mean layer: the untrained deterministic policy is exactly 'hold' (a=0),
    whatever the seed, so "improves" is measured from a fixed, known starting point."""
    linear = next(m for m in mean_layer.modules() if isinstance(m, torch.nn.Linear))
    with torch.no_grad():
        linear.weight.zero_()
        linear.bias.zero_()


def test_ppo_improves_on_fixed_goal():
    model = PPO("MlpPolicy", _fixed_env(4), n_steps=128, batch_size=128, n_epochs=10,
                learning_rate=3e-3, gamma=0.99, seed=0, device="cpu",
                policy_kwargs=dict(net_arch=[32, 32], log_std_init=-2.0))
    _start_from_hold(model.policy.action_net)
    before = _det_cost(model)
    assert before == pytest.approx(_hold_cost(), rel=1e-6)  # ~9.6: 15 deg error, T_max
    model.learn(6144)
    after = _det_cost(model)
    assert after < 0.6 * before, (before, after)  # measured after/before 0.225 (seed 0)


def test_sac_improves_on_fixed_goal():
    # plain Gaussian exploration: on this short budget it learned from hold for seeds 0, 1, 2
    # alike (J 9.6 -> 1.3-1.5), where gSDE's result depended on the seed
    model = SAC("MlpPolicy", _fixed_env(4, shaping=True), learning_starts=400, batch_size=128,
                learning_rate=1e-3, train_freq=1, gradient_steps=1, gamma=0.99, seed=0,
                device="cpu", policy_kwargs=dict(net_arch=[64, 64], log_std_init=-3.0))
    _start_from_hold(model.actor.mu)
    before = _det_cost(model)
    assert before == pytest.approx(_hold_cost(), rel=1e-6)
    model.learn(1500)
    after = _det_cost(model)
    assert after < 0.4 * before, (before, after)  # measured after/before 0.138 (seed 0)


def test_goal_cycle_and_shaping():
    env = GoalCycleWrapper(BioEyeEnv())
    goals = paper_goals()
    assert len(goals) == 24
    seen = []
    for _ in range(26):
        env.reset()
        seen.append(tuple(env.unwrapped.goal_azel))
    assert seen[:24] == [tuple(g) for g in goals] and seen[24] == tuple(goals[0])
    # shaping: the added terms telescope to -Phi(s0) (gamma = 1), the env's own terms are exact
    sh = PotentialShaping(FixedGoalWrapper(BioEyeEnv(), GOAL), scale=30.0, gamma=1.0)
    obs, _ = sh.reset(seed=0)
    phi0 = sh._phi
    rng = np.random.default_rng(0)
    total_shaping, total_r, total_exact = 0.0, 0.0, 0.0
    while True:
        obs, r, term, trunc, info = sh.step(rng.uniform(-0.3, 0.3, 6).astype(np.float32))
        total_shaping += info["reward_shaping"]
        total_r += r
        total_exact += info["reward_duration"] + info["reward_accuracy"] + info["reward_energy"]
        if term:
            break
    assert total_shaping == pytest.approx(-phi0, abs=1e-9)
    assert total_r == pytest.approx(total_exact + total_shaping, abs=1e-9)


def test_save_load_round_trip(tmp_path: Path):
    venv = VecNormalize(_fixed_env(2), norm_obs=True, norm_reward=True)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=1, device="cpu",
                policy_kwargs=dict(net_arch=[16, 16]))
    model.learn(256)
    run = tmp_path / "run"
    run.mkdir()
    model.save(run / "best_model.zip")
    venv.save(str(run / "best_vecnormalize.pkl"))
    obs = np.stack([BioEyeEnv().reset(seed=s)[0] for s in range(8)])
    ref = model.predict(venv.normalize_obs(obs), deterministic=True)[0]
    # a model saved by hand has no metadata.json: loaded only when told (absolute actions,
    # which is how this one was trained)
    with pytest.raises(ValueError, match="no metadata.json beside it"):
        load_policy("ppo", run)
    pol = load_policy("ppo", run, allow_missing_metadata=True)
    got = np.stack([pol.act(o) for o in obs])
    np.testing.assert_allclose(got, np.clip(ref, -1, 1), atol=1e-6)
    # the same model again via the zip path: the normalisation is found beside it
    pol2 = load_policy("ppo", run / "best_model.zip", allow_missing_metadata=True)
    np.testing.assert_allclose(np.stack([pol2.act(o) for o in obs]), got, atol=0)


@pytest.mark.parametrize("algo", ["ppo", "sac", "ppo-bc", "ppo-noise", "ppo-wrapped",
                                  "ppo-dr"])
def test_shipped_agent_regression(algo: str):
    """Each shipped agent's mean J on fixed goals stays within 5 % of the value measured when
    it was shipped (metadata ``regression_J``: PPO 0.8777, SAC 1.4547, ppo-bc 1.6761, ppo-noise
    0.9652 on 6 goals, noise-free env; ppo-wrapped 0.8615 on the wrapped-cable plant, its
    ``env_kwargs``; ppo-dr, trained under plant_randomization="orient", on the nominal plant,
    which lies inside its distribution); the policy is deterministic, so any change of env,
    cost or loader shows here."""
    # ppo-noise was trained under motor_noise="human"; its regression value is noise-free
    noise_free = algo == "ppo-noise"
    pol = load_policy(algo, allow_mismatch="motor_noise" if noise_free else None)
    meta = pol.metadata
    for key in ("command", "seed", "num_timesteps", "eye_gym_version", "cost_params",
                "plant_digest", "env_kwargs", "regression_J"):
        assert key in meta, key
    reg = meta["regression_J"]
    goals = {tuple(g) for g in reg["goals_azel_deg"]}
    sacc = [s for s in paper_set().saccades if tuple(s.goal_azel) in goals]
    assert len(sacc) == len(goals) == 6
    recs = run_set(BioEyeEnv(**reg.get("env_kwargs", {})), pol, sacc, reg["start"],
                   progress=False)
    J = float(np.mean([r.J for r in recs]))
    assert J == pytest.approx(reg["mean_J"], rel=0.05), (J, reg["mean_J"])
    # under its own conditions nothing is overridden; ppo-noise's records say what was
    from eye_gym.noise import HUMAN_MOTOR_NOISE

    expected = {"motor_noise": {"trained": HUMAN_MOTOR_NOISE, "env": 0.0}} if noise_free else {}
    if algo == "ppo-dr":  # a fixed plant inside its distribution: accepted, and recorded
        from eye_gym.randomization import PRESETS

        expected = {"plant_randomization": {"trained": PRESETS["orient"].to_dict(),
                                            "env": None}}
    assert all(r.plan_info.get("training_mismatch", {}) == expected for r in recs)


class _Hold(SB3Policy):
    def __init__(self):  # the zero policy, through the same rollout helper
        self.name = "hold"

    def reset(self, env, obs, info):
        pass

    def act(self, obs):
        return np.zeros(6, np.float32)


def test_loader_errors(tmp_path: Path):
    with pytest.raises(ValueError, match="unknown algo"):
        load_policy("dqn")
    with pytest.raises(ValueError, match="no ppo model"):
        load_policy("ppo", tmp_path / "nothing.zip")
    bad = tmp_path / "corrupt"
    bad.mkdir()
    (bad / "model.zip").write_bytes(b"not a zip at all")
    with pytest.raises(ValueError, match="not a Stable-Baselines3 model"):
        load_policy("ppo", bad)
    # a zip of the wrong content
    trunc = tmp_path / "trunc"
    trunc.mkdir()
    import zipfile

    with zipfile.ZipFile(trunc / "model.zip", "w") as z:
        z.writestr("data", "{}")
    (trunc / "metadata.json").write_text(json.dumps({"algo": "ppo"}))
    with pytest.raises(ValueError, match="could not load"):
        load_policy("ppo", trunc)
    # wrong observation space (a Pendulum agent)
    other = tmp_path / "pendulum"
    other.mkdir()
    PPO("MlpPolicy", "Pendulum-v1", n_steps=64, device="cpu",
        policy_kwargs=dict(net_arch=[8])).save(other / "model.zip")
    (other / "metadata.json").write_text(json.dumps({"algo": "ppo"}))
    with pytest.raises(ValueError, match="observation space"):
        load_policy("ppo", other)
    # a model trained on another plant (digest in the metadata)
    good = tmp_path / "digest"
    good.mkdir()
    PPO("MlpPolicy", BioEyeEnv(), n_steps=64, device="cpu",
        policy_kwargs=dict(net_arch=[8])).save(good / "model.zip")
    (good / "metadata.json").write_text(json.dumps({"algo": "ppo", "plant_digest": "0" * 16}))
    digest_error = "plant: trained '0000000000000000', env '[0-9a-f]{16}'"
    with pytest.raises(ValueError, match=digest_error):  # a named plant: refused at load
        load_policy("ppo", good, plant_params=PlantParams())
    pol = load_policy("ppo", good)  # none named: refused by the env's plant at reset
    with pytest.raises(ValueError, match="plant"):
        pol.check_env(BioEyeEnv())
    assert load_policy("ppo", good, allow_mismatch="plant").name == "ppo"
    # metadata says sac, asked for ppo
    (good / "metadata.json").write_text(json.dumps({"algo": "sac"}))
    with pytest.raises(ValueError, match="holds a sac agent"):
        load_policy("ppo", good)
    # corrupt normalisation statistics
    (good / "metadata.json").write_text("{}")
    (good / "vecnormalize.pkl").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="VecNormalize"):
        load_policy("ppo", good)


def _cli(tmp_path: Path, algo: str, *extra: str) -> Path:
    return train.main(["--algo", algo, "-f", str(tmp_path), "--n-envs", "2", "--seed", "3",
                       "--eval-freq", "200", "--save-freq", "200", "--verbose", "0", *extra])


TINY_PPO = ["-params", "n_steps:128", "batch_size:64", "n_epochs:1",
            "policy_kwargs:dict(net_arch=[16, 16])"]


def test_train_cli_zoo_layout_and_resume(tmp_path: Path, capsys):
    # ppo.yml trains on the batched VecEnv (its Monitor CSV: batched.monitor.csv)
    run = _cli(tmp_path, "ppo", "-n", "512", "-tb", str(tmp_path / "tb"), *TINY_PPO,
               "--env-kwargs", "beta:0.005")
    assert run == tmp_path / "ppo" / "BioEye-v0_1"
    for name in ("BioEye-v0.zip", "best_model.zip", "best_vecnormalize.pkl",
                 "BioEye-v0/vecnormalize.pkl", "BioEye-v0/config.yml", "evaluations.npz",
                 "batched.monitor.csv", "metadata.json", "rl_model_400_steps.zip",
                 "rl_model_vecnormalize_400_steps.pkl"):
        assert (run / name).is_file(), name
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["num_timesteps"] == 512 and meta["seed"] == 3 and meta["normalize"] is True
    assert meta["cost_params"]["beta"] == 0.005 and meta["plant_digest"]
    assert "-n 512" in meta["command"]
    # the resolved task conditions: the loaded agent plays an env with its cost, and refuses
    # the default one (another beta)
    from eye_gym.agents.rl.conditions import ConditionMismatch

    assert meta["task_conditions"] == {"control_dt_ms": 3.0, "integrator": "rk4",
                                       "pretension_theta": 2.0, "u_max": 4.0,
                                       "motor_noise": 0.0, "plant_randomization": None}
    pol = load_policy("ppo", run)
    assert run_saccade(BioEyeEnv(beta=0.005), pol, GOAL).plan_info == {}
    with pytest.raises(ConditionMismatch, match=r"cost\.beta: trained 0\.005, env 0\.06"):
        run_saccade(BioEyeEnv(), pol, GOAL)
    # the evaluation: the exact cost on the fixed 24-target set (5 episodes asked -> 24)
    ev = np.load(run / "evaluations.npz")
    assert ev["results"].shape[1] == 24
    # -i from a checkpoint loads that checkpoint's own statistics, not the run's final ones
    ckpt = run / "rl_model_200_steps.zip"
    own = VecNormalize.load(str(run / "rl_model_vecnormalize_200_steps.pkl"),
                            DummyVecEnv([lambda: BioEyeEnv()]))
    final = VecNormalize.load(str(run / "BioEye-v0" / "vecnormalize.pkl"),
                              DummyVecEnv([lambda: BioEyeEnv()]))
    assert not np.allclose(own.obs_rms.mean, final.obs_rms.mean)
    capsys.readouterr()
    run2 = _cli(tmp_path, "ppo", "-i", str(ckpt), "-n", "256", *TINY_PPO[:4])
    assert run2 == tmp_path / "ppo" / "BioEye-v0_2"
    assert ("Loading the trained agent's VecNormalize stats "
            f"{run / 'rl_model_vecnormalize_200_steps.pkl'}") in capsys.readouterr().out
    # a run folder as -i resolves to its latest complete checkpoint
    (run / "rl_model_vecnormalize_400_steps.pkl").unlink()
    assert latest_checkpoint(run).name == "rl_model_200_steps.zip"


def test_runs_started_together_get_their_own_folders(tmp_path: Path):
    # the zoo picks <env>_<N> when its manager is built and creates the folder only when the
    # run starts: two runs started in the same second into one -f shared BioEye-v0_3 (logs/vf)
    from eye_gym.agents.rl.zoo import BioEyeExperimentManager as manager

    conf = str(train.HYPERPARAMS_DIR / "ppo.yml")
    (tmp_path / "ppo" / "BioEye-v0_4").mkdir(parents=True)  # an earlier run
    a, b = (manager(argparse.Namespace(), "ppo", "BioEye-v0", str(tmp_path), config=conf,
                    verbose=0) for _ in range(2))
    assert Path(a.save_path) == tmp_path / "ppo" / "BioEye-v0_5"
    assert Path(b.save_path) == tmp_path / "ppo" / "BioEye-v0_6"
    assert Path(b.save_path).is_dir() and b.params_path == f"{b.save_path}/BioEye-v0"


def test_batched_vec_env_equals_dummy_vec_env():
    """BioEyeBatchedVecEnv == DummyVecEnv of N Monitor-wrapped single envs with the same
    seeds, bit for bit across autoresets, with and without potential shaping and low-pass
    actions, and with a randomised plant (its nested ``plant_draw`` info); the zoo's route:
    the batched factory reads the wrappers off the DummyVecEnv."""
    from stable_baselines3.common.monitor import Monitor

    from eye_gym.agents.rl.vec_env import BioEyeBatchedVecEnv
    from eye_gym.agents.rl.vec_env import batched as to_batched

    n = 5
    for kw, shaped, alpha in (({}, False, None), ({"start_mode": "random"}, True, None),
                              ({"start_mode": "mixture"}, False, 0.5),
                              ({"start_mode": "mixture", "plant_randomization": "orient"},
                               False, 0.25)):
        def make(kw=kw, shaped=shaped, alpha=alpha):
            env = Monitor(gym.make("BioEye-v0", **kw))
            env = PotentialShaping(env, gamma=0.99) if shaped else env
            return LowPassAction(env, alpha) if alpha is not None else env

        dummy = DummyVecEnv([make] * n)
        tmpl = PotentialShaping(gym.make("BioEye-v0", **kw), gamma=0.99) if shaped else None
        amap = None if alpha is None else ActionMap(LOWPASS, alpha)
        batched = BioEyeBatchedVecEnv(n, kw, shaping=tmpl, action_map=amap)
        if alpha is not None:
            assert to_batched(DummyVecEnv([make] * n)).action_map == amap
        dummy.seed(11)
        batched.seed(11)
        assert np.array_equal(dummy.reset(), batched.reset())
        if "plant_randomization" in kw:  # a nested info: each eye's own draw, as the single's
            for i in range(n):
                d1, d2 = dummy.reset_infos[i]["plant_draw"], batched.reset_infos[i]["plant_draw"]
                assert d1.keys() == d2.keys()
                assert all(np.array_equal(d1[k], d2[k]) for k in d1)
        rng = np.random.default_rng(0)
        n_done = 0
        for _ in range(200):
            act = rng.uniform(-0.3, 0.3, (n, 6)).astype(np.float32)
            o1, r1, d1, i1 = dummy.step(act)
            o2, r2, d2, i2 = batched.step(act)
            assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)
            assert r2.dtype == r1.dtype == np.float32
            for i in range(n):
                for k in ("reward_duration", "reward_accuracy", "reward_energy"):
                    assert i1[i][k] == i2[i][k], k
                if d1[i]:
                    n_done += 1
                    assert np.array_equal(i1[i]["terminal_observation"],
                                          i2[i]["terminal_observation"])
                    for k in ("r", "l"):
                        assert i1[i]["episode"][k] == i2[i]["episode"][k], k
                    for k in ("gaze_error_deg", "is_success", "saccade_end_ms"):
                        assert i1[i].get(k) == i2[i].get(k), k  # None: saccade not ended
        assert n_done >= 10  # measured 13 and 14: autoresets are exercised


def test_lowpass_action_spreads_jumps_and_keeps_the_exact_cost():
    """LowPassAction(alpha): env action a_prev + alpha (t - a_prev). A constant target t
    from the hold (a = 0) approaches t geometrically, its billed squared steps summing to
    alpha / (2 - alpha) of the jump's (1/3 at alpha 0.5); the return is still -J of the
    commands played (run_saccade checks it), and SB3Policy's map is the wrapper's."""

    class Constant:
        name = "constant"

        def reset(self, env, obs, info):
            pass

        def act(self, obs):
            return np.array([0.6, -0.4, 0.3, -0.2, 0.5, -0.5], np.float32)

    energy, played = {}, {}
    for alpha in (1.0, 0.5):
        rec = run_saccade(LowPassAction(BioEyeEnv(), alpha), Constant(), GOAL)
        assert abs(rec.reward_sum + rec.cost["J"]) < 1e-12 * max(1.0, rec.cost["J"])
        energy[alpha] = rec.cost["J_energy"]
        played[alpha] = rec.commands
    assert len(played[0.5]) >= 20  # 20+ steps of 3 ms: the geometric tail is negligible
    # measured 0.333333 (alpha / (2 - alpha))
    assert abs(energy[0.5] / energy[1.0] - 1.0 / 3.0) < 1e-5
    prev = np.zeros(6, np.float32)
    t = Constant().act(None)
    assert np.array_equal(map_action(prev, t, None, 0.5), apply_lowpass(prev, t, 0.5))
    assert np.allclose(map_action(prev, 3 * t, None, 0.5), 0.5 * np.clip(3 * t, -1, 1))
    with pytest.raises(ValueError, match="alpha"):
        LowPassAction(BioEyeEnv(), 0.0)


def _run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env,
                          cwd=cwd or ROOT, timeout=120)


@pytest.mark.parametrize("extra, message", [
    # one rule with evaluate.py's (eye_gym.cli.args.parse_kwargs)
    (["--env-kwargs", "badkey"], "argument --env-kwargs: expected KEY:VALUE, got 'badkey'"),
    (["--env-kwargs", "foo:1"], "argument --env-kwargs: 'foo' is not a BioEye-v0 keyword "
                                "argument; allowed: control_dt_ms"),
    (["--env-kwargs", "render_mode:'human'"], "'render_mode' is not a BioEye-v0 keyword"),
    (["--env-kwargs", "cost:nope"], "must be a Python literal"),
    (["--env-kwargs", "cost:'nope'"], "cost"),
    (["--n-envs", "0"], "--n-envs: must be >= 1"),
    (["-n", "-5"], "-n/--n-timesteps: must be > 0"),
    (["-i", "MISSING.zip"], "is not a saved model"),
    # the ymls name the batched VecEnv, which replaces the zoo's DummyVecEnv (it was a
    # ValueError traceback from the zoo)
    (["--vec-env", "subproc"], "argument --vec-env: subproc cannot run the batched VecEnv"),
    (["--vec-env", "subproc", "-params", "vec_env_wrapper:'eye_gym.agents.vec_env.batched'"],
     "vec_env_wrapper: eye_gym.agents.vec_env.batched"),
    (["--unknown-flag"], "unrecognized arguments: --unknown-flag"),
    (["-f", "/dev/null/logs"], "-f/--log-folder: cannot write"),
    (["--env", "Foo-v0"], "--env: 'Foo-v0' is not an env of"),
    (["--env", "Foo-v0"], "(--algo ppo); supported: BioEye-v0, BioEyePlan-v0"),
    (["--algo", "sac", "--env", "BioEyePlan-v0"], "(--algo sac); supported: BioEye-v0"),
    (["-i", str(SHIPPED_DIR / "ppo-plan" / "model.zip")],
     "has observations (4,) and actions (19,), BioEye-v0 (--env) has (21,) and (6,): a model "
     "of another env cannot continue on this one; it is a model of BioEyePlan-v0 (--env)"),
    (["--env", "BioEyePlan-v0", "-i", str(SHIPPED_DIR / "ppo" / "model.zip")],
     "it is a model of BioEye-v0 (--env)"),
])
@pytest.mark.no_float
def test_train_cli_errors_are_one_line(tmp_path: Path, capsys, extra: list[str],
                                       message: str):
    with pytest.raises(SystemExit) as e:
        train.main(["--algo", "ppo", "-f", str(tmp_path), "-n", "64", *extra])
    assert e.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines[-1].startswith("train.py: error: ") and message in lines[-1], lines
    assert not list((tmp_path / "ppo").glob("BioEye-v0_*"))  # no stub run folder


@pytest.mark.no_float
def test_train_cli_error_in_a_fresh_process(tmp_path: Path):
    r = _run_cli(str(ROOT / "train.py"), "--algo", "ppo", "-f", str(tmp_path),
                 "--env-kwargs", "cost:nope")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("train.py: error: argument --env-kwargs")


def test_train_log_folder_through_a_symlink(tmp_path: Path, capsys):
    """-f LINK writes the run folders into the link's target; a link to nowhere is one line
    naming it (it was "cannot write to ...: File exists")."""
    (tmp_path / "target").mkdir()
    (tmp_path / "link").symlink_to("target")
    train.check_writable(tmp_path / "link" / "ppo", lambda m: pytest.fail(m))
    assert (tmp_path / "link").is_symlink() and (tmp_path / "target" / "ppo").is_dir()
    (tmp_path / "dangling").symlink_to("nowhere")
    with pytest.raises(SystemExit) as e:
        train.main(["--algo", "ppo", "-f", str(tmp_path / "dangling")])
    assert e.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last == (f"train.py: error: argument -f/--log-folder: {tmp_path / 'dangling'} is a "
                    f"symlink to {tmp_path / 'nowhere'}, which does not exist; create it "
                    f"(mkdir -p {tmp_path / 'nowhere'}) or name another folder")
    # the --out of curves and ship, checked before any work (they were tracebacks at the end)
    for cmd, out in ((["curves", str(tmp_path)], tmp_path / "dangling" / "c.png"),
                     (["ship", "--algo", "ppo", str(tmp_path)], tmp_path / "dangling")):
        with pytest.raises(SystemExit) as e:
            train.main([*cmd, "--out", str(out)])
        assert e.value.code == 2
        last = capsys.readouterr().err.strip().splitlines()[-1]
        assert last.startswith(f"train.py {cmd[0]}: error: argument --out: "
                               f"{tmp_path / 'dangling'} is a symlink to"), last
    assert not (tmp_path / "nowhere").exists()


@pytest.mark.parametrize("sig, group", [("SIGINT", True), ("SIGTERM", False)],
                         ids=["ctrl-c-to-the-job", "sigterm-to-the-process"])
@pytest.mark.no_float
def test_train_stop_signal_saves_the_model(tmp_path: Path, sig: str, group: bool):
    """Ctrl-C or SIGTERM during training: the model so far is saved, as the zoo does on Ctrl-C,
    one line says where, exit 130 / 143, no traceback, no process left (before: SIGTERM killed
    the run with no model saved, and Ctrl-C exited 0)."""
    import signal

    from conftest import StoppableRun

    work = tmp_path / "work"
    work.mkdir()
    run = StoppableRun([sys.executable, str(ROOT / "train.py"), "--algo", "ppo", "-f", "logs",
                        "-n", "10000000", "--seed", "0"], cwd=work, logs=tmp_path / "out",
                       env=dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT)))
    run.wait_for(lambda: "total_timesteps" in run.out.read_text(), 120, "a PPO update")
    signum = getattr(signal, sig)
    run.send(signum, group)
    rc, seconds = run.finish(60)
    err = run.stderr()
    assert rc == 128 + signum and "Traceback" not in err, err
    folder = Path("logs") / "ppo" / "BioEye-v0_1"
    assert err.strip().splitlines()[-1] == (
        f"train.py: stopped by {sig}; the model trained so far is saved in {folder}")
    assert seconds < 20.0  # measured 1-3 s: the PPO update under way, then the save
    model = PPO.load(work / folder / "BioEye-v0.zip", device="cpu")
    assert model.num_timesteps > 0
    assert (work / folder / "BioEye-v0" / "vecnormalize.pkl").is_file()
    assert run.left_behind() == []


@pytest.mark.no_float
def test_train_cli_errors_in_process(tmp_path: Path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if not os.access(ro, os.W_OK):  # root can write anywhere
            with pytest.raises(SystemExit) as e:
                train.main(["--algo", "ppo", "-f", str(ro / "logs")])
            assert e.value.code == 2
    finally:
        ro.chmod(0o700)
    ppo = tmp_path / "ppo.zip"
    PPO("MlpPolicy", BioEyeEnv(), n_steps=64, device="cpu",
        policy_kwargs=dict(net_arch=[8])).save(ppo)
    assert model_algo(ppo) == "ppo"
    with pytest.raises(SystemExit) as e:
        train.main(["--algo", "sac", "-i", str(ppo), "-f", str(tmp_path)])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        train.main(["zoo", "no_such_tool"])
    assert e.value.code == 2
    # a run that fails inside the zoo (here: a bad hyperparameter) leaves no stub folder
    with pytest.raises(TypeError):
        train.main(["--algo", "ppo", "-f", str(tmp_path), "-n", "64", "-params",
                    "no_such_arg:1"])
    assert not list((tmp_path / "ppo").glob("BioEye-v0_*"))


def test_optimize_with_shared_storage(tmp_path: Path):
    """Two Optuna trials of the zoo's -optimize on a sqlite study; a second run on the same
    --storage/--study-name adds its trial to the same study. SAC with learning_starts above
    the budget: the zoo's sampler cannot make a trial slow (PPO's samples n_steps up to 4096
    and 20 epochs: 45 s here)."""
    import optuna

    db = f"sqlite:///{tmp_path / 'study.db'}"
    common = ["--algo", "sac", "-f", str(tmp_path), "-optimize", "--n-trials", "1",
              "-n", "256", "--n-evaluations", "1", "--eval-episodes", "24", "--storage", db,
              "--study-name", "t", "--sampler", "random", "--pruner", "none",
              "--no-optim-plots", "--n-envs", "2", "--verbose", "0",
              "-params", "learning_starts:100000"]
    pytest.importorskip("pandas")  # the zoo's report needs it (not pulled by rl-zoo3)
    assert train.main(common) is None
    assert train.main(common) is None
    study = optuna.load_study(study_name="t", storage=db)
    assert len(study.trials) == 2
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)


def test_ship_agent_round_trip(tmp_path: Path, capsys):
    run = _cli(tmp_path, "ppo", "-n", "256", *TINY_PPO)
    out = train.main(["ship", "--algo", "ppo", str(run), "--out", str(tmp_path / "shipped")])
    assert {p.name for p in out.iterdir()} >= {"model.zip", "vecnormalize.pkl", "metadata.json"}
    pol = load_policy("ppo", out)
    assert pol.metadata["shipped_from"]["model"] == "best_model.zip"
    assert SHIPPED_DIR.name == "agents"
    # -i from a shipped agent continues with its own VecNormalize statistics (the zoo looks
    # only in <dir>/BioEye-v0/ and would silently start from fresh ones)
    capsys.readouterr()
    run2 = _cli(tmp_path, "ppo", "-i", str(out / "model.zip"), "-n", "256", *TINY_PPO[:4])
    assert ("Loading the trained agent's VecNormalize stats "
            f"{out / 'vecnormalize.pkl'}") in capsys.readouterr().out
    assert (run2 / "BioEye-v0.zip").is_file()
    # a chain of -i runs ships with its whole history: run3 <- run2 <- run
    run3 = _cli(tmp_path, "ppo", "-i", str(run2 / "BioEye-v0.zip"), "-n", "256", *TINY_PPO[:4])
    meta3 = json.loads((train.main(["ship", "--algo", "ppo", str(run3), "--out",
                                    str(tmp_path / "s3")]) / "metadata.json").read_text())
    assert meta3["initialised_from"]["trained_agent"] == str(run2 / "BioEye-v0.zip")
    assert meta3["initialised_from"]["initialised_from"]["trained_agent"] == \
        str(out / "model.zip")
    # a model whose statistics are nowhere to be found is an error, not fresh statistics
    lone = tmp_path / "lone"
    lone.mkdir()
    (lone / "model.zip").write_bytes((out / "model.zip").read_bytes())
    with pytest.raises(SystemExit) as e:
        train.main(["--algo", "ppo", "-f", str(tmp_path / "l"), "-i", str(lone / "model.zip"),
                    "-n", "256", *TINY_PPO[:4]])
    assert e.value.code == 2
    assert "no VecNormalize statistics found" in capsys.readouterr().err
    assert not list((tmp_path / "l" / "ppo").glob("BioEye-v0_*"))  # no stub run folder


def test_train_narx_subcommand(monkeypatch):
    import sys
    import types

    calls = []
    fake = types.ModuleType("eye_gym.models.narx_train")
    fake.main = lambda argv: calls.append(list(argv))
    monkeypatch.setitem(sys.modules, "eye_gym.models.narx_train", fake)
    import eye_gym.models

    monkeypatch.setattr(eye_gym.models, "narx_train", fake, raising=False)
    assert train.main(["narx", "--seed", "1"]) is None
    assert calls == [["--seed", "1"]]
    monkeypatch.setitem(sys.modules, "eye_gym.models.narx_train", None)  # not installed
    monkeypatch.delattr(eye_gym.models, "narx_train", raising=False)
    with pytest.raises(SystemExit, match="narx_train is not available"):
        train.main(["narx"])


def test_train_subproc_without_the_batched_wrapper(tmp_path: Path):
    """--vec-env subproc with the yml's batched wrapper is one line (test above); without it the
    zoo's SubprocVecEnv trains, and the run has its metadata.json (the run callback could not
    find the folder from a SubprocVecEnv's Monitor files)."""
    run = train.main(["--algo", "ppo", "-f", str(tmp_path), "--vec-env", "subproc",
                      "--n-envs", "2", "-n", "256", "--seed", "0", "--eval-freq", "-1",
                      "--verbose", "0", *TINY_PPO[:4], "vec_env_wrapper:None"])
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["vec_env"] == "SubprocVecEnv" and meta["num_timesteps"] == 256
    assert (run / "BioEye-v0.zip").is_file()


def test_train_dash_i_needs_a_zip_name(tmp_path: Path, capsys):
    """The zoo continues only from a name ending in .zip (else it trains from scratch,
    silently, or fails its assert): a model saved under another name is one line."""
    import shutil

    model = tmp_path / "model.bin"
    shutil.copyfile(SHIPPED_DIR / "ppo" / "model.zip", model)
    with pytest.raises(SystemExit) as e:
        train.main(["--algo", "ppo", "-f", str(tmp_path), "-n", "64", "-i", str(model)])
    assert e.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"train.py: error: argument -i/--trained-agent: {model} is not a saved model (.zip)")


def test_dash_i_checkpoint_needs_its_own_statistics(tmp_path: Path, capsys):
    """-i of a checkpoint uses that checkpoint's statistics only (the loader's rule,
    artifacts.vecnormalize_for): the run's final ones, of another step, used to be taken when
    its own were missing."""
    import shutil

    run = tmp_path / "old"
    (run / "BioEye-v0").mkdir(parents=True)
    shutil.copyfile(SHIPPED_DIR / "ppo" / "model.zip", run / "rl_model_100_steps.zip")
    shutil.copyfile(SHIPPED_DIR / "ppo" / "vecnormalize.pkl", run / "BioEye-v0" /
                    "vecnormalize.pkl")
    with pytest.raises(SystemExit) as e:
        train.main(["--algo", "ppo", "-f", str(tmp_path / "logs"), "-n", "64", "-i",
                    str(run / "rl_model_100_steps.zip")])
    assert e.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("train.py: error: argument -i/--trained-agent: no VecNormalize "
                           f"statistics found for {run / 'rl_model_100_steps.zip'} (expected "
                           f"{run / 'rl_model_vecnormalize_100_steps.pkl'}; a checkpoint "
                           "continues with its own statistics only"), last
    assert not list((tmp_path / "logs" / "ppo").glob("BioEye-v0_*"))  # no stub run folder


def test_train_narx_outputs_are_checked_first(tmp_path: Path, capsys):
    """``train.py narx`` writes its weights, data and figures after minutes of training: an
    output through a symlink to nowhere is one line before any work (it was a FileExistsError
    traceback from save_narx at the end)."""
    (tmp_path / "dangling").symlink_to("nowhere")
    for flag in ("--out", "--data", "--figures"):
        with pytest.raises(SystemExit) as e:
            train.main(["narx", flag, str(tmp_path / "dangling" / "x.npz")])
        assert e.value.code == 2
        last = capsys.readouterr().err.strip().splitlines()[-1]
        assert f"error: argument {flag}: {tmp_path / 'dangling'} is a symlink to " \
               f"{tmp_path / 'nowhere'}, which does not exist" in last, last
    assert not (tmp_path / "nowhere").exists()


def test_train_flags_are_the_zoos(tmp_path: Path):
    """train.py's parser (its own, since the zoo's train() builds its manager by a module
    global) has every flag of the installed rl_zoo3.train with the zoo's defaults, except
    the documented ones: --algo's choices, --env, -n and -conf, --vec-env batched, and the
    env kwargs (literals, parsed by eye_gym.cli.args.parse_kwargs)."""
    import ast
    import inspect

    import rl_zoo3.train as zoo_train

    ours = {a.dest: a for a in train.build_parser()._actions}
    tree = ast.parse(inspect.getsource(zoo_train))
    n = 0
    for call in ast.walk(tree):
        if not (isinstance(call, ast.Call) and getattr(call.func, "attr", "") == "add_argument"
                and getattr(call.func.value, "id", "") == "parser"):
            continue
        flags = [a.value for a in call.args]
        kw = {k.arg: k.value for k in call.keywords}
        dest = flags[-1].lstrip("-").replace("-", "_")
        assert dest in ours, flags
        assert set(flags) <= set(ours[dest].option_strings), (flags, ours[dest].option_strings)
        n += 1
        if dest in ("algo", "env", "n_timesteps", "conf_file", "vec_env", "env_kwargs",
                    "eval_env_kwargs"):
            continue
        default = ast.literal_eval(kw["default"]) if "default" in kw else None
        assert ours[dest].default == default, (dest, ours[dest].default, default)
    assert n == 43  # measured: the zoo 2.9's train flags
    assert set(ours["vec_env"].choices) == {"dummy", "subproc", "batched"}


def test_artefact_errors(tmp_path: Path):
    """A normalised run without its statistics, statistics with NaN or negative variance, and
    a bit-flipped policy.pth are clear errors at load, never a policy on raw observations."""
    import pickle
    import shutil
    import zipfile

    ship = tmp_path / "ppo"
    shutil.copytree(SHIPPED_DIR / "ppo", ship)
    (ship / "vecnormalize.pkl").unlink()
    with pytest.raises(ValueError, match="normalised observations but its VecNormalize"):
        load_policy("ppo", ship)
    for bad in ("nan", "negative"):
        shutil.copyfile(SHIPPED_DIR / "ppo" / "vecnormalize.pkl", ship / "vecnormalize.pkl")
        with open(ship / "vecnormalize.pkl", "rb") as f:
            vn = pickle.load(f)
        vn.obs_rms.var[3] = np.nan if bad == "nan" else -1.0
        for k in ("venv", "class_attributes", "returns"):  # dropped again by __getstate__
            vn.__dict__.setdefault(k, None)
        with open(ship / "vecnormalize.pkl", "wb") as f:
            pickle.dump(vn, f)
        with pytest.raises(ValueError, match="not finite" if bad == "nan" else "negative"):
            load_policy("ppo", ship)
    shutil.copyfile(SHIPPED_DIR / "ppo" / "vecnormalize.pkl", ship / "vecnormalize.pkl")
    with zipfile.ZipFile(ship / "model.zip") as z:
        info = z.getinfo("policy.pth")
    raw = bytearray((ship / "model.zip").read_bytes())
    raw[info.header_offset + 30 + len(info.filename) + info.compress_size // 2] ^= 0x10
    (ship / "model.zip").write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="policy.pth"):
        load_policy("ppo", ship)


def test_eval_is_exact_cost_on_fixed_set(tmp_path: Path):
    """SAC trains with potential shaping, yet the zoo's EvalCallback (fixed by
    BioEyeRunCallback) scores the exact J on the 24-target set: the best evaluation equals
    run_set's mean J of best_model.zip with best_vecnormalize.pkl."""
    run = _cli(tmp_path, "sac", "-n", "400", "-params", "learning_starts:100", "batch_size:32",
               "policy_kwargs:dict(net_arch=[16, 16])")
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["reward_shaping"]["type"] == "potential" and meta["best"] is not None
    ev = np.load(run / "evaluations.npz")
    best = ev["results"].mean(axis=1)[list(ev["timesteps"]).index(meta["best"]["num_timesteps"])]
    recs = run_set(BioEyeEnv(), load_policy("sac", run, which="best"), paper_set(),
                   progress=False)
    J = float(np.mean([r.J for r in recs]))
    assert -best == pytest.approx(J, abs=1e-5), (best, J)  # Monitor rounds returns to 1e-6


def test_eval_keeps_the_training_action_map(tmp_path: Path):
    """A PPO trained through LowPassAction is evaluated through it too: the best evaluation
    equals run_set's mean J of the loaded best model (SB3Policy applies the recorded map).
    Before, the eval env dropped every training wrapper, so a low-pass agent was scored (and
    its best model chosen) on absolute actions: 1.03-1.12 where it plays 0.90-0.91."""
    run = _cli(tmp_path, "ppo", "-n", "512", *TINY_PPO,
               "env_wrapper:{'eye_gym.agents.rl.LowPassAction': {'alpha': 0.5}}")
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["lowpass_alpha"] == 0.5 and meta["delta_action_scale"] is None
    ev = np.load(run / "evaluations.npz")
    best = ev["results"].mean(axis=1)[list(ev["timesteps"]).index(meta["best"]["num_timesteps"])]
    pol = load_policy("ppo", run, which="best")
    assert pol.action_map == ActionMap(LOWPASS, 0.5)
    J = float(np.mean([r.J for r in run_set(BioEyeEnv(), pol, paper_set(), progress=False)]))
    assert -best == pytest.approx(J, abs=1e-5), (best, J)  # Monitor rounds returns to 1e-6


def test_zoo_cli_and_train_py_train_identically(tmp_path: Path):
    """The same yml, seed and flags through the zoo's ``train()`` and ``train.py`` give
    bit-identical weights and both write metadata.json (the callback named in the yml)."""
    args = ["--algo", "ppo", "--env", "BioEye-v0", "-n", "256", "--seed", "0",
            "--eval-freq", "-1", "--verbose", "0", "-params", "n_envs:2", "n_steps:128",
            "n_epochs:1", "policy_kwargs:dict(net_arch=[8])"]
    import rl_zoo3.train as zoo_train

    argv = sys.argv
    sys.argv = ["rl_zoo3.train", "--gym-packages", "eye_gym", "-conf",
                str(ROOT / "hyperparams" / "ppo.yml"), "-f", str(tmp_path / "zoo"), *args]
    try:
        zoo_train.train()  # the zoo's own CLI, in process (a subprocess costs ~20 s here)
    finally:
        sys.argv = argv
    train.main(["-f", str(tmp_path / "ours"), *args])
    runs = [tmp_path / d / "ppo" / "BioEye-v0_1" for d in ("zoo", "ours")]
    a, b = (PPO.load(r / "BioEye-v0.zip", device="cpu").policy.state_dict() for r in runs)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    for r in runs:
        assert json.loads((r / "metadata.json").read_text())["num_timesteps"] == 256


def test_learning_curves_map_eval_steps_to_wall_time(tmp_path):
    """Wall time at an eval step comes from the Monitor CSV: episode lengths summed in end
    order against their end times (linear interpolation between episodes)."""
    from eye_gym.agents.rl import learning_curves

    for seed, scale in ((0, 1.0), (1, 2.0)):
        d = tmp_path / f"run{seed}"
        d.mkdir()
        np.savez(d / "evaluations.npz", timesteps=np.array([100, 300]),
                 results=np.array([[-2.0, -4.0], [-1.0, -1.0]]) * scale)
        (d / "batched.monitor.csv").write_text(
            '#{"t_start": 0}\nr,l,t\n-1,100,10.0\n-1,100,20.0\n-1,200,40.0\n')
    c = learning_curves([tmp_path / "run0", tmp_path / "run1"])
    (algo,) = c
    np.testing.assert_array_equal(c[algo]["steps"], [100, 300])
    np.testing.assert_array_equal(c[algo]["returns"], [[-3.0, -1.0], [-6.0, -2.0]])
    # 100 steps end at t = 10 s; 300 steps lie halfway through the third episode (200 -> 400)
    np.testing.assert_allclose(c[algo]["wall_s"], [[10.0, 30.0], [10.0, 30.0]])
    # a chain "run0+run1" (run1 continued run0 with -i): run1's steps and wall times follow
    # run0's totals from its metadata (the zoo counts a continuation's steps from 0 again)
    (tmp_path / "run0" / "metadata.json").write_text(
        json.dumps({"algo": "ppo", "num_timesteps": 400, "wall_time_s": 50.0}))
    c = learning_curves([f"{tmp_path / 'run0'}+{tmp_path / 'run1'}"])
    np.testing.assert_array_equal(c["ppo"]["steps"], [100, 300, 500, 700])
    np.testing.assert_array_equal(c["ppo"]["returns"], [[-3.0, -1.0, -6.0, -2.0]])
    np.testing.assert_allclose(c["ppo"]["wall_s"], [[10.0, 30.0, 60.0, 80.0]])
    # run1 started from run0's 200-step checkpoint: run0's eval at 300 is not in the chain
    (tmp_path / "run1" / "BioEye-v0").mkdir()
    (tmp_path / "run1" / "BioEye-v0" / "args.yml").write_text(
        "!!python/object/apply:collections.OrderedDict\n- - - trained_agent\n"
        f"    - {tmp_path / 'run0' / 'rl_model_200_steps.zip'}\n")
    c = learning_curves([f"{tmp_path / 'run0'}+{tmp_path / 'run1'}"])
    np.testing.assert_array_equal(c["ppo"]["steps"], [100, 300, 500])
    np.testing.assert_array_equal(c["ppo"]["returns"], [[-3.0, -6.0, -2.0]])
    np.testing.assert_allclose(c["ppo"]["wall_s"], [[10.0, 30.0, 50.0]])  # 200 steps at 20 s


def test_shipped_ppo_keeps_its_score_in_continuous_sequences():
    """The v0 agents failed where the last saccade ended (held-out continuous J 23.8, the
    start-torsion entry blown up by VecNormalize); the v2 agent, trained on the start mixture,
    stays near its zero-initial cost there. Measured: 0.9151 on these 8 held-out saccades
    (the v1 agent: 1.1411)."""
    from eye_gym.saccade_sets import heldout_set

    sacc = heldout_set().saccades[:8]
    recs = run_set(BioEyeEnv(), load_policy("ppo"), sacc, "continuous", progress=False)
    J = float(np.mean([r.J for r in recs]))
    assert J == pytest.approx(0.9151, rel=0.05), J


# --- training conditions (issue 18): an agent runs only under the task it learned -------------

def test_conditions_table_classifies_every_env_argument():
    """Every BioEye-v0 / BioEyePlan-v0 argument has one role; changing a task argument changes
    exactly its condition in the env's reading, and an evaluation argument changes none."""
    import inspect

    from eye_gym.agents.rl import conditions as C
    from eye_gym.envs.plan import BioEyePlanEnv
    from eye_gym.params import DEFAULT_PARAMS

    names = set()
    for cls in (BioEyeEnv, BioEyePlanEnv):
        names |= {p.name for p in inspect.signature(cls).parameters.values()
                  if p.kind is not inspect.Parameter.VAR_KEYWORD}
    assert names == set(C.ENV_ARGUMENT_ROLES)
    base = C.env_conditions(BioEyeEnv())
    task = {"control_dt_ms": 1, "integrator": "reference",
            "plant_params": DEFAULT_PARAMS.replace(cable_k=21.0), "cost": "paper-linear",
            "lambda_energy": 0.2, "beta": 0.01, "pretension_theta": 1.5, "u_max": 3.0,
            "motor_noise": 0.3, "plant_randomization": "orient"}
    assert set(task) | {"lambda_accuracy", "lambda_duration", "omega_scale"} == {
        a for c in C.CONDITIONS for a in c.arguments}
    for arg, value in task.items():
        diff = C.differences(base, C.env_conditions(BioEyeEnv(**{arg: value})))
        assert {C.condition_of(k) for k in diff} == {C.ENV_ARGUMENT_ROLES[arg]}, arg
    for arg, value in {"start_mode": "mixture", "random_start_max_deg": 5.0,
                       "goal_amplitude_deg": (2.0, 10.0), "oculomotor_range_deg": 45.0,
                       "start_mixture": {"zero": 1.0}}.items():
        assert C.differences(base, C.env_conditions(BioEyeEnv(**{arg: value}))) == {}, arg
    # the shipped agents' records read back as the default env's conditions (ppo-noise: but
    # its noise), whatever their starts and goals
    for name in ("ppo", "sac", "ppo-bc", "ppo-plan"):
        meta = json.loads((SHIPPED_DIR / name / "metadata.json").read_text())
        assert C.training_conditions(meta) == base, name
    with pytest.raises(ValueError, match="unknown condition 'dt'; allowed: control_dt_ms"):
        C.allowed_conditions(["dt"])
    assert C.allowed_conditions("all") == C.CONDITION_NAMES
    assert C.allowed_conditions(("u_max", "plant")) == ("plant", "u_max")


@pytest.mark.parametrize("name", ["ppo", "sac", "ppo-bc", "ppo-noise", "ppo-plan",
                                  "ppo-wrapped", "ppo-dr"])
def test_rl_agents_refuse_other_task_conditions(name: str):
    """Every trained agent, at the first reset of an env that differs from its training env
    in a task condition, raises a ValueError naming the condition, both values and the
    override; the registry's torch-free pre-check says the same. Allowed, it plays and every
    record names what was overridden. (Before: the shipped PPO at u_max 3 played silently
    with 0.96 deg of gaze error; ppo-plan at pretension_theta 1.5 with 1.45 deg.)"""
    from eye_gym.agents.registry import check_env_conditions, make_policy
    from eye_gym.agents.rl.conditions import ConditionMismatch
    from eye_gym.noise import HUMAN_MOTOR_NOISE

    own = {"ppo-noise": {"motor_noise": "human"},
           "ppo-wrapped": {"plant_params": {"cable_path": "wrapped"}},
           "ppo-dr": {"plant_randomization": "orient"}}.get(name, {})
    pol = make_policy(name)
    # its own conditions and other starts and goals are fine (the env built by hand, wrapped)
    env = LowPassAction(gym.make("BioEye-v0", start_mode="random", oculomotor_range_deg=45.0,
                                 **own), 0.5)
    assert check_env_conditions(name, env) == {}
    assert run_saccade(env, pol, (30.0, 10.0), "random", seed=3).plan_info.get(
        "training_mismatch") is None
    other = BioEyeEnv(u_max=3.0, pretension_theta=1.5, **own)
    message = "pretension_theta: trained 2.0, env 1.5; u_max: trained 4.0, env 3.0."
    for check in (lambda: run_saccade(other, pol, GOAL), lambda: check_env_conditions(name, other)):
        with pytest.raises(ConditionMismatch) as e:
            check()
        assert isinstance(e.value, ValueError) and f"{name} was trained under other " \
            f"conditions than this env's: {message}" in str(e.value)
        assert "allow_mismatch=('pretension_theta', 'u_max')" in str(e.value)
        assert "--allow-env-mismatch pretension_theta u_max" in str(e.value)
    allowed = make_policy(name, rl={"allow_mismatch": ["u_max", "pretension_theta"]})
    rec = run_saccade(other, allowed, GOAL)
    assert rec.plan_info["training_mismatch"] == {
        "pretension_theta": {"trained": 2.0, "env": 1.5}, "u_max": {"trained": 4.0, "env": 3.0}}
    assert check_env_conditions(name, other, {"allow_mismatch": "all"}) == \
        rec.plan_info["training_mismatch"]
    if name == "ppo-noise":  # noise-free is outside its training conditions too
        with pytest.raises(ConditionMismatch, match=f"motor_noise: trained {HUMAN_MOTOR_NOISE}"):
            run_saccade(BioEyeEnv(), pol, GOAL)
    if name == "ppo-wrapped":  # so is the default (straight-cable) plant
        from eye_gym.params import DEFAULT_PARAMS

        with pytest.raises(ConditionMismatch, match=f"plant: trained "
                                                    f"'{PlantParams(cable_path='wrapped').digest()}"
                                                    f"', env '{DEFAULT_PARAMS.digest()}'"):
            run_saccade(BioEyeEnv(), pol, GOAL)


def test_cost_and_plant_are_conditions_too():
    """The cost field by field and the plant digest, at every reset (a user-built env)."""
    from eye_gym.agents.rl.conditions import ConditionMismatch
    from eye_gym.params import DEFAULT_PARAMS

    pol = load_policy("ppo")
    with pytest.raises(ConditionMismatch, match=r"cost\.lambda_energy: trained 0\.04, env 0\.2"):
        run_saccade(BioEyeEnv(lambda_energy=0.2), pol, GOAL)
    plant = DEFAULT_PARAMS.replace(cable_k=21.0)
    with pytest.raises(ConditionMismatch, match=f"plant: trained '89380c094122ed7e', env "
                                                f"'{plant.digest()}'"):
        run_saccade(BioEyeEnv(plant_params=plant), pol, GOAL)
    # "plant" allowed: the load-time check against plant_params is skipped as well
    pol = load_policy("ppo", plant_params=plant, allow_mismatch="plant")
    rec = run_saccade(BioEyeEnv(plant_params=plant), pol, GOAL)
    assert set(rec.plan_info["training_mismatch"]) == {"plant"}


def test_agent_without_metadata_is_refused(tmp_path: Path):
    """A shipped-layout folder without metadata.json used to load without its low-pass action
    map (PPO: J 0.878 -> 1.120 on the regression goals); it is refused, or loaded on request
    with absolute actions and records that say so. Shipping a run without one is refused."""
    import shutil

    from eye_gym.agents.rl import ship_agent

    bare = tmp_path / "ppo"
    shutil.copytree(SHIPPED_DIR / "ppo", bare)
    (bare / "metadata.json").unlink()
    with pytest.raises(ValueError, match="has no metadata.json beside it: it records the action "
                                         "map.*allow_missing_metadata=True"):
        load_policy("ppo", bare)
    pol = load_policy("ppo", bare, allow_missing_metadata=True)
    assert pol.action_map is None and load_policy("ppo").action_map == ActionMap(LOWPASS, 0.25)
    rec = run_saccade(BioEyeEnv(u_max=3.0), pol, GOAL)  # nothing can be checked
    assert set(rec.plan_info["training_mismatch"]) == {"metadata"}
    with pytest.raises(ValueError, match="plan agent cannot be loaded without"):
        from eye_gym.agents.rl.plan import load_plan_policy

        load_plan_policy(allow_missing_metadata=True)
    run = tmp_path / "run"
    run.mkdir()
    shutil.copyfile(bare / "model.zip", run / "best_model.zip")
    with pytest.raises(ValueError, match="no metadata.json"):
        ship_agent(run, "ppo", tmp_path / "out")


def test_which_names_the_models_a_run_has(tmp_path: Path):
    """As the zoo's enjoy --load-best: a run folder without the model asked for is an error
    naming the models it has (it used to load the final model or the last checkpoint
    silently); a shipped folder's one model is not chosen by which."""
    import shutil

    from eye_gym.agents.rl import resolve_artifacts

    run = tmp_path / "BioEye-v0_1"
    run.mkdir()
    shutil.copyfile(SHIPPED_DIR / "ppo" / "model.zip", run / "BioEye-v0.zip")
    shutil.copyfile(SHIPPED_DIR / "ppo" / "model.zip", run / "rl_model_200_steps.zip")
    with pytest.raises(ValueError, match=r"which='best': no best_model.zip: the run saved no "
                                         r"best model .* it has BioEye-v0.zip \(which='final'\), "
                                         r"rl_model_200_steps.zip \(which='last-checkpoint'\)"):
        resolve_artifacts("ppo", run, "best")
    assert resolve_artifacts("ppo", run, "final")[0] == run / "BioEye-v0.zip"
    assert resolve_artifacts("ppo", run, "last-checkpoint")[0] == run / "rl_model_200_steps.zip"
    (run / "BioEye-v0.zip").unlink()
    with pytest.raises(ValueError, match="which='final': no BioEye-v0.zip"):
        load_policy("ppo", run, which="final")
    with pytest.raises(ValueError, match="shipped agent folder .* which='final' cannot"):
        load_policy("ppo", which="final")


def test_noise_study_runs_agents_at_other_noise_explicitly():
    """eye_gym.experiments.noise plays ppo (trained noise-free) under the noise on purpose: it
    passes the override, and its rows say so."""
    from eye_gym.experiments import noise as N

    rows, _, _ = N.run_controller("ppo", 0.39, 2, saccades=paper_set().saccades[:1])
    assert rows[0]["training_mismatch"] == "motor_noise: trained 0.0, env 0.39"
    rows, _, _ = N.run_controller("linear-qp", 0.39, 2, saccades=paper_set().saccades[:1])
    assert rows[0]["training_mismatch"] == ""


# --- the action-map table (issue 19): every reader of an action map reads ACTION_MAPS --------

def test_action_map_table_is_what_every_reader_uses(tmp_path: Path):
    """For each map of ACTION_MAPS: its dotted path (the ymls' env_wrapper) is its wrapper;
    the batched VecEnv finds it on the zoo's sub-envs; the metadata record reads back as the
    same map; and SB3Policy acts through it exactly as the wrapper does."""
    import importlib

    from stable_baselines3.common.monitor import Monitor

    from eye_gym.agents.rl import ACTION_MAPS, action_maps
    from eye_gym.agents.rl.vec_env import batched as to_batched

    assert {k.name for k in ACTION_MAPS} == {"delta", "lowpass"}
    assert len({k.metadata_key for k in ACTION_MAPS}) == len(ACTION_MAPS)
    model = PPO("MlpPolicy", BioEyeEnv(), n_steps=64, device="cpu", seed=0,
                policy_kwargs=dict(net_arch=[8]))
    obs = np.stack([BioEyeEnv().reset(seed=s)[0] for s in range(4)])
    for kind, value in zip(ACTION_MAPS, (0.7, 0.25), strict=True):
        amap = ActionMap(kind, value)
        module, _, name = kind.path.rpartition(".")
        assert getattr(importlib.import_module(module), name) is kind.wrapper
        record = action_maps.metadata_of(amap)
        assert record[kind.metadata_key] == value and \
            sum(v is not None for v in record.values()) == 1
        assert action_maps.from_metadata(json.loads(json.dumps(record))) == amap
        venv = DummyVecEnv([lambda m=amap: m.wrap(Monitor(gym.make("BioEye-v0")))] * 2)
        assert to_batched(venv).action_map == amap
        pol = SB3Policy(model, "t", metadata={"algo": "ppo", **record})
        assert pol.action_map == amap
        for o in obs:
            raw = model.predict(o, deterministic=True)[0]
            want = kind.apply(o[action_maps.PREV_ACTION_SLICE], raw, value)
            assert np.array_equal(pol.act(o), want)
    with pytest.raises(ValueError, match="metadata records both delta_action_scale and "
                                         "lowpass_alpha; a run trains with one action map"):
        action_maps.from_metadata({"delta_action_scale": 1.0, "lowpass_alpha": 0.5})
    with pytest.raises(ValueError, match="alpha must be in"):
        action_maps.from_metadata({"lowpass_alpha": 2.0})


def test_dotted_paths_outside_the_code_resolve():
    """Every ``eye_gym.agents...`` path the hyperparameter files, the docs and the shipped
    metadata name (env_wrapper, vec_env_wrapper, callback, functions in commands) imports,
    the old paths of zoo run folders' config.yml included."""
    import importlib
    import re

    texts = [p.read_text() for p in (*(ROOT / "hyperparams").glob("*.yml"),
                                      *(ROOT / "docs").glob("*.md"), ROOT / "README.md",
                                      *SHIPPED_DIR.glob("*/metadata.json"))]
    texts.append("eye_gym.agents.vec_env.batched eye_gym.agents.callbacks.BioEyeRunCallback "
                 "eye_gym.agents.rl.LowPassAction eye_gym.agents.rl.PotentialShaping")
    paths = {m for t in texts for m in re.findall(r"eye_gym\.agents(?:\.\w+)+", t)}
    assert len(paths) > 15  # measured 21
    for path in sorted(paths):
        try:
            importlib.import_module(path)
            continue
        except ModuleNotFoundError:
            pass
        module, _, name = path.rpartition(".")
        obj = importlib.import_module(module)
        assert hasattr(obj, name), path


def test_batched_refuses_wrappers_it_cannot_reproduce():
    """The batched VecEnv reproduces the Monitor, the shaping and the action maps; any other
    wrapper of the zoo's sub-envs used to be dropped silently (the guard meant to catch ours
    tested ``__module__.startswith("agents.")``, which never matches eye_gym.agents)."""
    from gymnasium.wrappers import ClipAction
    from stable_baselines3.common.monitor import Monitor

    from eye_gym.agents.rl.vec_env import batched as to_batched

    for wrap, name in ((GoalCycleWrapper, "eye_gym.agents.rl.wrappers.GoalCycleWrapper"),
                       (ClipAction, "ClipAction")):
        venv = DummyVecEnv([lambda wrap=wrap: wrap(Monitor(gym.make("BioEye-v0")))] * 2)
        with pytest.raises(ValueError, match=f"cannot reproduce the wrapper .*{name}"):
            to_batched(venv)
