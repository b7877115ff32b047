"""RL agents: short PPO/SAC runs learn an easy goal, save/load round trips, the shipped agents,
the loader's errors, and train.py's zoo layout and resume."""

from __future__ import annotations

import json
import os
import shutil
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
import train  # noqa: E402
from agents.rl import (  # noqa: E402
    SHIPPED_DIR,
    FixedGoalWrapper,
    GoalCycleWrapper,
    PotentialShaping,
    SB3Policy,
    load_policy,
    paper_goals,
    rollout,
)
from eye_gym.envs.bioeye import BioEyeEnv  # noqa: E402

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
    return rollout(SB3Policy(model, "test"), BioEyeEnv(), goal=GOAL)["J"]


def _hold_cost() -> float:
    return rollout(_Hold(), BioEyeEnv(), goal=GOAL)["J"]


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
    assert after < 0.7 * before, (before, after)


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
    assert after < 0.5 * before, (before, after)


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
    pol = load_policy("ppo", run, check_plant=False)
    got = np.stack([pol.act(o) for o in obs])
    np.testing.assert_allclose(got, np.clip(ref, -1, 1), atol=1e-6)
    # the same model again via the zip path: the normalisation is found beside it
    pol2 = load_policy("ppo", run / "best_model.zip")
    np.testing.assert_allclose(np.stack([pol2.act(o) for o in obs]), got, atol=0)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_shipped_policy_loads_and_acts(algo: str):
    pol = load_policy(algo)
    assert pol.name == algo
    meta = pol.metadata
    for key in ("command", "seed", "num_timesteps", "wall_time_s", "eye_gym_version",
                "cost_params", "plant_digest"):
        assert key in meta, key
    env = BioEyeEnv()
    res = rollout(pol, env, goal=(22.6, 0.0))
    assert np.isfinite(res["J"])
    # a trained agent does better than holding still on a large saccade
    hold = rollout(_Hold(), env, goal=(22.6, 0.0))["J"]
    assert res["J"] < hold, (res["J"], hold)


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
    with pytest.raises(ValueError, match="could not load"):
        load_policy("ppo", trunc)
    # wrong observation space (a Pendulum agent)
    other = tmp_path / "pendulum"
    other.mkdir()
    PPO("MlpPolicy", "Pendulum-v1", n_steps=64, device="cpu",
        policy_kwargs=dict(net_arch=[8])).save(other / "model.zip")
    with pytest.raises(ValueError, match="observation space"):
        load_policy("ppo", other)
    # a model trained on another plant (digest in the metadata)
    good = tmp_path / "digest"
    good.mkdir()
    PPO("MlpPolicy", BioEyeEnv(), n_steps=64, device="cpu",
        policy_kwargs=dict(net_arch=[8])).save(good / "model.zip")
    (good / "metadata.json").write_text(json.dumps({"algo": "ppo", "plant_digest": "0" * 16}))
    with pytest.raises(ValueError, match="trained on plant"):
        load_policy("ppo", good)
    assert load_policy("ppo", good, check_plant=False).name == "ppo"
    # metadata says sac, asked for ppo
    (good / "metadata.json").write_text(json.dumps({"algo": "sac"}))
    with pytest.raises(ValueError, match="holds a sac agent"):
        load_policy("ppo", good)
    # corrupt normalisation statistics
    (good / "metadata.json").write_text("{}")
    (good / "vecnormalize.pkl").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="VecNormalize"):
        load_policy("ppo", good)


def _cli(tmp_path: Path, *extra: str) -> Path:
    return train.main(["--algo", extra[0], "-f", str(tmp_path), "--n-envs", "2",
                       "--eval-freq", "200", "--eval-episodes", "2", "--save-freq", "200",
                       *extra[1:]])


def test_train_cli_zoo_layout_and_resume(tmp_path: Path):
    run = _cli(tmp_path, "ppo", "-n", "512", "--seed", "3", "-tb", str(tmp_path / "tb"),
               "-params", "n_steps:128", "batch_size:64", "n_epochs:1",
               "policy_kwargs:'dict(net_arch=[16, 16])'", "--env-kwargs", "beta:0.005")
    assert run == tmp_path / "ppo" / "BioEye-v0_1"
    for name in ("BioEye-v0.zip", "best_model.zip", "best_vecnormalize.pkl", "vecnormalize.pkl",
                 "evaluations.npz", "0.monitor.csv", "1.monitor.csv", "config.yml",
                 "command.txt", "metadata.json", "rl_model_400_steps.zip",
                 "rl_model_vecnormalize_400_steps.pkl"):
        assert (run / name).is_file(), name
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["num_timesteps"] == 512 and meta["seed"] == 3
    assert meta["cost_params"]["beta"] == 0.005
    assert "train.py" in meta["command"] and "-n 512" in meta["command"]
    ev = np.load(run / "evaluations.npz")
    assert ev["results"].shape[1] == 2
    # a killed run: the final save and the newest checkpoint's statistics are missing
    (run / "BioEye-v0.zip").unlink()
    (run / "rl_model_vecnormalize_400_steps.pkl").unlink()
    assert train.latest_checkpoint(run).name == "rl_model_200_steps.zip"
    run2 = _cli(tmp_path, "ppo", "-i", str(run), "--resume", "-n", "768")
    meta2 = json.loads((run2 / "metadata.json").read_text())
    assert meta2["continued_from"].endswith("rl_model_200_steps.zip")
    # the n_steps override and the env kwargs come back from the loaded run's config
    assert meta2["cost_params"]["beta"] == 0.005
    assert meta2["num_timesteps"] >= 768


def test_train_cli_sac_resume_with_replay_buffer(tmp_path: Path):
    common = ["-params", "learning_starts:50", "batch_size:32", "buffer_size:2000",
              "policy_kwargs:'dict(net_arch=[16, 16])'"]
    run = _cli(tmp_path, "sac", "-n", "400", *common)
    assert (run / "rl_model_replay_buffer_400_steps.pkl").is_file()
    assert not (run / "rl_model_replay_buffer_200_steps.pkl").exists()  # only the latest kept
    run2 = _cli(tmp_path, "sac", "-i", str(run / "rl_model_400_steps.zip"), "-n", "200")
    model = SAC.load(run2 / "BioEye-v0.zip")
    assert model.num_timesteps == 600
    rb = SAC.load(run2 / "BioEye-v0.zip")
    rb.load_replay_buffer(str(run2 / "replay_buffer.pkl"))
    # 2 envs: rows of 2 transitions. SB3 calls the checkpoint callback before storing the
    # step's transition, so the checkpoint at 400 steps holds 199 rows, then 100 more
    assert rb.replay_buffer.size() == 199 + 100
    shutil.rmtree(tmp_path / "sac")


def test_ship_agent_round_trip(tmp_path: Path):
    run = _cli(tmp_path, "ppo", "-n", "256", "-params", "n_steps:128", "batch_size:64",
               "n_epochs:1", "policy_kwargs:'dict(net_arch=[8])'")
    out = train.main(["ship", "--algo", "ppo", str(run), "--out", str(tmp_path / "shipped")])
    assert {p.name for p in out.iterdir()} >= {"model.zip", "vecnormalize.pkl", "metadata.json"}
    pol = load_policy("ppo", out)
    assert pol.metadata["shipped_from"]["model"] == "best_model.zip"
    assert SHIPPED_DIR.name == "agents"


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
