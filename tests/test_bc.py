"""The ppo-bc agent's pieces: teacher data through the episode runner, behaviour cloning that
really moves the policy to the teacher, and the checkpoint pair of ``train.py bc`` fine-tuned
through ``train.py --algo ppo -i`` with its own statistics."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

os.environ.setdefault("OMP_NUM_THREADS", "1")
torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

from eye_gym import rotations as rot  # noqa: E402
from eye_gym.agents.rl import bc, load_policy  # noqa: E402
from eye_gym.cli import train  # noqa: E402
from eye_gym.envs.bioeye import BioEyeEnv  # noqa: E402
from eye_gym.envs.layout import OBS  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def _yml_env_kwargs() -> dict:
    """The training env kwargs of hyperparams/ppo.yml's BioEye-v0 section."""
    return yaml.safe_load((ROOT / "hyperparams" / "ppo.yml").read_text())["BioEye-v0"][
        "env_kwargs"]


@pytest.fixture(scope="module")
def data() -> bc.TeacherData:
    """8 linear-qp saccades on the training distribution (mixture starts)."""
    return bc.collect_teacher_data("linear-qp", 8, _yml_env_kwargs(), seed=1)


def test_teacher_data_is_the_runner_s_episodes(data: bc.TeacherData):
    assert data.n_episodes == 8 and len(data.obs) == len(data.actions) == len(data.rewards)
    for e, s in enumerate(data.episode_slices()):
        # the rewards of each episode sum to -J (the runner's own check, kept in the data)
        assert data.rewards[s].sum() == pytest.approx(-data.J[e], rel=1e-9)
        # every observation of the episode holds its goal (x_G's y, z in rad/2)
        goal_yz = rot.listing_rotvec(*data.goal_azel[e])[1:]
        np.testing.assert_allclose(data.obs[s, OBS["goal"]], np.tile(goal_yz, (s.stop - s.start,
                                                                             1)), atol=1e-6)
        assert data.obs[s.start, OBS["elapsed"]][0] == 0.0  # recorded from the first step
    # the mixture's starts: primary and eccentric ones
    ecc = np.hypot(*data.start_azel.T)
    assert (ecc < 1e-9).any() and (ecc > 1.0).any(), ecc


def test_clone_moves_the_policy_to_the_teacher(data: bc.TeacherData):
    """BC on a tiny set reduces the action MSE against the teacher on episodes it did not
    see, and fits the value to the returns-to-go in VecNormalize's reward scale."""
    venv = VecNormalize(DummyVecEnv([BioEyeEnv]), gamma=0.999)
    model = PPO("MlpPolicy", venv, use_sde=True, gamma=0.999, seed=0, device="cpu",
                policy_kwargs=dict(log_std_init=-3.5, net_arch=dict(pi=[64, 64], vf=[64, 64]),
                                   activation_fn=torch.nn.Tanh))
    held_out = data.subset(np.arange(6, 8))
    r = bc.clone(model, data, epochs=40, batch_size=64, learning_rate=3e-3, val_fraction=0.25)
    h = r.history
    # VecNormalize's statistics are the teacher's (observations; running discounted return)
    np.testing.assert_allclose(venv.obs_rms.mean, data.obs.mean(0), rtol=1e-6, atol=1e-7)
    ret = bc.running_returns(data, 0.999)
    # rel. 1.5e-5 measured: RunningMeanStd's prior (count 1e-4, var 1) in the one update
    assert venv.ret_rms.var == pytest.approx(ret.var(), rel=5e-5)
    # measured (seed 0): held-out action MSE 0.0603 after epoch 1 -> 0.0103 after 40 (x0.17)
    assert h["val_action_mse"][-1] < 0.5 * h["val_action_mse"][0], h["val_action_mse"]
    # the same number from the public helper (float32 network vs float64 statistics: 2e-5)
    assert bc.action_mse(model, venv, held_out) == pytest.approx(h["val_action_mse"][-1],
                                                                 rel=1e-4)
    # measured: value MSE 0.0149 on the training episodes, target variance 1.449 (x0.0103)
    assert h["train_value_mse"][-1] < 0.03 * r.value_target_var, (h, r.value_target_var)


def test_bc_checkpoint_pair_fine_tunes_through_dash_i(data: bc.TeacherData, tmp_path: Path,
                                                      capsys):
    """``train.py bc`` writes a zoo checkpoint pair; ``train.py --algo ppo -i`` restores the
    cloned weights and its VecNormalize statistics (learning rate 0: the weights stay the
    cloned ones, the statistics keep the teacher's counts), and ``ship --name ppo-bc`` carries
    the BC metadata."""
    npz = data.save(tmp_path / "teacher.npz")
    small = ["n_envs:2", "n_steps:32", "batch_size:64", "n_epochs:1"]
    run = train.main(["bc", "--data", str(npz), "--epochs", "3", "--batch-size", "64",
                      "-f", str(tmp_path), "-params", *small])
    ckpt = run / "rl_model_0_steps.zip"
    assert ckpt.is_file() and (run / "rl_model_vecnormalize_0_steps.pkl").is_file()
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["algo"] == "ppo" and meta["normalize"] is True and meta["plant_digest"]
    assert meta["bc"]["teacher"] == "linear-qp" and meta["bc"]["n_steps"] == len(data.obs)
    bc_vn = VecNormalize.load(str(run / "rl_model_vecnormalize_0_steps.pkl"),
                              DummyVecEnv([BioEyeEnv]))
    assert bc_vn.obs_rms.count == pytest.approx(len(data.obs), abs=1e-3)
    # the BC policy alone, from its run folder (its only model: the checkpoint pair)
    bc_policy = load_policy("ppo", run, which="last-checkpoint")
    capsys.readouterr()
    run2 = train.main(["--algo", "ppo", "-i", str(ckpt), "-n", "64", "-f", str(tmp_path),
                       "-params", *small, "learning_rate:0.0", "--eval-freq", "100000"])
    assert ("Loading the trained agent's VecNormalize stats "
            f"{run / 'rl_model_vecnormalize_0_steps.pkl'}") in capsys.readouterr().out
    final_vn = VecNormalize.load(str(run2 / "BioEye-v0" / "vecnormalize.pkl"),
                                 DummyVecEnv([BioEyeEnv]))
    # restored, then updated: the teacher's rows plus the fine-tune's (a fresh VecNormalize
    # would count only ~70 observations)
    assert final_vn.obs_rms.count > len(data.obs)
    assert final_vn.ret_rms.count > bc_vn.ret_rms.count
    tuned = load_policy("ppo", run2, which="final")
    obs = data.obs[::7]
    np.testing.assert_allclose(np.stack([tuned.model.predict(bc_policy.normalize_obs(o),
                                                             deterministic=True)[0]
                                         for o in obs]),
                               np.stack([bc_policy.model.predict(bc_policy.normalize_obs(o),
                                                                 deterministic=True)[0]
                                         for o in obs]), atol=1e-6)
    shipped = train.main(["ship", "--algo", "ppo", "--name", "ppo-bc", "--which", "final",
                          str(run2), "--out", str(tmp_path / "ppo-bc")])
    pol = load_policy("ppo-bc", shipped)
    assert pol.name == "ppo-bc"
    assert pol.metadata["agent_name"] == "ppo-bc"
    assert pol.metadata["initialised_from"]["bc"]["teacher"] == "linear-qp"
    with pytest.raises(SystemExit) as e:
        train.main(["ship", "--algo", "sac", "--name", "ppo-bc", str(run2)])
    assert e.value.code == 2


@pytest.mark.parametrize("argv, message", [
    (["--saccades", "1"], "--saccades: must be >= 2"),
    (["--epochs", "0"], "--epochs: must be >= 1"),
    (["--val-fraction", "1"], "--val-fraction: must be in [0, 1)"),
    (["--teacher", "narx-sqp"], "invalid choice"),
    (["--data", "/nonexistent.npz"], "--data"),
])
def test_bc_cli_errors(tmp_path: Path, capsys, argv: list[str], message: str):
    with pytest.raises(SystemExit) as e:
        train.main(["bc", "-f", str(tmp_path), *argv])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("train.py bc: error: ") and message in err, err
    assert not list((tmp_path / "ppo").glob("BioEye-v0_*"))
