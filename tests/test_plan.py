"""BioEyePlan-v0 (RL over whole plans) and the ppo-plan agent: registration, the env checkers,
reward == -J of the same commands through the episode runner, batched == single bit for bit,
the observation's variance over the start modes, and the shipped agent's recorded score."""

from __future__ import annotations

import inspect
import os
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from conftest import return_rtol
from gymnasium.vector import AutoresetMode

import eye_gym
from eye_gym import rotations as rot
from eye_gym.agents.base import OpenLoopPolicy
from eye_gym.envs.bioeye import BioEyeEnv
from eye_gym.envs.plan import (
    MAIN_SEQUENCE_MS,
    PLAN_OBS,
    BioEyePlanEnv,
    listing_coordinates,
    plan_amplitude_deg,
    plan_observation,
)
from eye_gym.envs.plan_vector import BioEyePlanVectorEnv
from eye_gym.evaluation import run_saccade, run_set
from eye_gym.saccade_sets import paper_set

os.environ.setdefault("OMP_NUM_THREADS", "1")
MIX = {"start_mode": "mixture", "start_mixture": {"zero": 1.0, "random": 1.0, "continuous": 1.0},
       "random_start_max_deg": 30.0, "goal_amplitude_deg": (4.0, 50.0)}
"""The training distribution of hyperparams/ppo.yml's BioEyePlan-v0 section
(:func:`test_training_kwargs_are_the_yml_section` checks it)."""


class _PlayAction(OpenLoopPolicy):
    """Plays one plan-env action's commands on a BioEye env (the map of ``basis``)."""

    name = "play-action"

    def __init__(self, basis, action: np.ndarray) -> None:
        super().__init__()
        self.basis, self.action = basis, action

    def plan(self, env) -> np.ndarray:
        obs = plan_observation(listing_coordinates(env.start_state.quat), env.goal_rotvec[1:3])
        return self.basis.commands(self.action, env.u_hold, env.u_max, obs)[0]


def test_registration_and_checkers():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    spec = gym.spec(eye_gym.PLAN_ENV_ID)
    assert spec.entry_point == "eye_gym.envs.plan:BioEyePlanEnv"
    venv = gym.make_vec(eye_gym.PLAN_ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv, BioEyePlanVectorEnv)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test
        for mode in ("zero", "random"):  # "continuous"/"mixture" carry state over resets
            env = gym.make(eye_gym.PLAN_ENV_ID, start_mode=mode)
            assert isinstance(env.unwrapped, BioEyePlanEnv)
            check_env(env.unwrapped, skip_render_check=True)
            sb3_check_env(env.unwrapped, warn=True)
        sb3_check_env(BioEyePlanEnv(**MIX), warn=True)
    table = re.findall(r"^\s*\| ``(\w+)`` \|", BioEyePlanEnv.__doc__, re.M)
    params = [p for p in inspect.signature(BioEyePlanEnv).parameters if p != "kwargs"]
    assert table == params  # the docstring's Arguments table is the signature
    with pytest.raises(TypeError):
        BioEyePlanEnv(no_such_argument=1)  # passed on to BioEyeEnv, which rejects it
    env = BioEyePlanEnv()
    assert env.action_space.shape == (19,)
    assert env.observation_structure == {"start_listing": 2, "goal": 2}
    for bad, match in (({"start_mode": "chain"}, "start_mode"), ({"n_basis": 0}, "n_basis"),
                       ({"start_mixture": {"zero": 0, "random": 0}}, "start_mixture"),
                       ({"start_mode": "mixture", "start_mixture": {"zero": 1, "chain": 1}},
                        "start_mixture has unknown start modes \\['chain'\\]"),
                       ({"plan_duration_ms": (50, 20)}, "plan_duration_ms"),
                       ({"start_mode": "nope"}, "start_mode")):
        with pytest.raises(ValueError, match=match):
            BioEyePlanEnv(**bad)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN|finite"):
        env.step(np.full(19, np.nan, np.float32))
    with pytest.raises(ValueError, match="chain"):
        env.reset(options={"start": "chain"})


@pytest.mark.parametrize("start, cost, prior", [
    ("zero", "default", "range"), ((12.0, -8.0), "default", "range"),
    ((12.0, -8.0), "gaze-2d-fixation", "range"), ((12.0, -8.0), "default", "main-sequence")])
def test_reward_is_minus_J_of_the_same_commands(start, cost, prior):
    """The plan env's reward equals -J of its commands played by the episode runner on a
    BioEye env (the same start, goal, pretension and cost, the fixation term included), to
    the rounding of summing the same per-step terms in another order (return_rtol):
    measured |difference| <= 1.4e-14, at J of 1-30."""
    env = BioEyePlanEnv(cost=cost, plan_duration_prior=prior)
    rng = np.random.default_rng(1)
    for goal in ((22.6, 0.0), (-8.0, 15.0)):
        action = rng.uniform(-0.3, 0.3, 19).astype(np.float32)
        env.reset(seed=0, options={"goal": goal, "start": start})
        _, reward, terminated, truncated, info = env.step(action)
        assert terminated and not truncated
        rec = run_saccade(BioEyeEnv(cost=cost), _PlayAction(env.basis, action), goal, start)
        rtol = return_rtol(rec.n_steps)
        assert abs(reward + rec.J) <= rtol * rec.J  # measured 0 to 1.4e-14
        assert info["J"] == -reward
        w = rec.weighted
        for term in ("duration", "accuracy", "energy", "fixation"):  # weighted, as the record's
            # measured <= 1.7e-16 relative (1.4e-14 at J_fixation = 82 under the fixation cost)
            assert abs(info[f"J_{term}"] - w[term]) <= rtol * abs(w[term])
        assert info["gaze_error_deg"] == rec.info["gaze_error_deg"]
        assert info["n_steps"] == rec.n_steps


@pytest.mark.parametrize("mode, noise", [(AutoresetMode.SAME_STEP, 0.0),
                                         (AutoresetMode.NEXT_STEP, 0.2)])
def test_batched_equals_single_bit_for_bit(mode, noise):
    """N single envs seeded seed + i == the batched env seeded seed, over several plans of the
    start mixture (continuous starts included), with and without motor noise."""
    n, kw = 6, dict(MIX, motor_noise=noise, cost="gaze-2d-fixation" if noise else "default",
                    plan_duration_prior="main-sequence" if noise else "range")
    venv = BioEyePlanVectorEnv(n, mode, **kw)
    singles = [BioEyePlanEnv(**kw) for _ in range(n)]
    obs = venv.reset(seed=5)[0]
    assert np.array_equal(obs, np.stack([e.reset(seed=5 + i)[0] for i, e in enumerate(singles)]))
    rng = np.random.default_rng(0)
    modes = set()
    for _ in range(4):
        a = rng.uniform(-0.25, 0.25, (n, 19)).astype(np.float32)
        obs, rew, term, _, infos = venv.step(a)
        outs = [e.step(a[i]) for i, e in enumerate(singles)]
        assert term.all() and np.array_equal(rew, [o[1] for o in outs])
        info = infos["final_info"] if mode == AutoresetMode.SAME_STEP else infos
        for k in ("J", "J_duration", "J_accuracy", "J_energy", "J_fixation", "gaze_error_deg",
                  "is_success",
                  "saccade_end_ms", "n_steps", "start_mode", "start_fallback"):
            assert [info[k][i] for i in range(n)] == [o[4][k] for o in outs], k
        modes.update(info["start_mode"])
        if mode == AutoresetMode.SAME_STEP:
            assert np.array_equal(infos["final_obs"], np.stack([o[0] for o in outs]))
        else:
            assert np.array_equal(obs, np.stack([o[0] for o in outs]))
            obs, rew, term = venv.step(a)[:3]  # next-step autoreset: reward 0, no plan played
            assert not term.any() and not rew.any()
        assert np.array_equal(obs, np.stack([e.reset()[0] for e in singles]))
    assert modes == {"zero", "random", "continuous"}


def test_main_sequence_duration_prior():
    """Under plan_duration_prior="main-sequence", action 0 = 0 plans the human main-sequence
    duration 2.2 A + 21 ms of the observed amplitude, +/-1 twice / half of it (clipped to the
    range); the amplitude read from the observation is the start-goal angle."""
    env = BioEyePlanEnv(plan_duration_prior="main-sequence", **MIX)
    a_ms, b_ms = MAIN_SEQUENCE_MS
    for seed in range(6):
        obs, _ = env.reset(seed=seed)
        A = float(plan_amplitude_deg(obs)[0])
        eye = env.eye
        A_true = float(rot.angle_between_deg(rot.gaze_direction(eye.start_state.quat),
                                             rot.azel_to_gaze(*eye.goal_azel)))
        assert abs(A - A_true) < 0.05  # measured <= 0.02 deg (start torsion, float32 obs)
        for a0, f in ((0.0, 1.0), (1.0, 2.0), (-1.0, 0.5)):
            act = np.zeros(19, np.float32)
            act[0] = a0
            T = float(env.basis.planned_duration_ms(act, obs))
            assert T == pytest.approx(np.clip((a_ms * A + b_ms) * f, 15.0, 180.0), rel=1e-12)
        act = env.basis.actions_of_weights(60.0, np.zeros((3, 6)), obs)
        assert float(env.basis.planned_duration_ms(act, obs)) == pytest.approx(60.0, rel=1e-6)
    with pytest.raises(ValueError, match="needs the plan observations"):
        env.basis.planned_duration_ms(np.zeros(19))
    with pytest.raises(ValueError, match="plan_duration_prior"):
        BioEyePlanEnv(plan_duration_prior="fast")
    # the default mapping is unchanged: linear over the range, no observation needed
    assert float(BioEyePlanEnv().basis.planned_duration_ms(np.zeros(19))) == 97.5


def test_old_start_mixture_names_are_refused_naming_the_new_ones():
    """The plan env's own words for the start mixture ("mix", start_mix) became BioEye's
    ("mixture", start_mixture, issue 19): the old ones are one clear error naming the new ones
    (no silent alias), in the env and in an agent's recorded training kwargs."""
    from eye_gym.agents.rl import conditions as C

    with pytest.raises(ValueError, match="start_mode 'mix' was renamed 'mixture'.*start_mixture"):
        BioEyePlanEnv(start_mode="mix")
    with pytest.raises(TypeError, match="start_mix was renamed start_mixture"):
        BioEyePlanEnv(start_mode="mixture", start_mix=(1, 1, 1))
    with pytest.raises(ValueError, match="start_mix was renamed start_mixture"):
        C.training_conditions({"env_kwargs": {"start_mode": "mix", "start_mix": [0.5, 0.5, 0]}})


def test_training_kwargs_are_the_yml_section():
    """hyperparams/ppo.yml's BioEyePlan-v0 env kwargs are the shipped ppo-plan's recorded
    training kwargs (in the new words, with its equal weights) and this module's MIX; with
    the mixture's modes in the draw's order."""
    import json
    from pathlib import Path

    import yaml

    from eye_gym.agents.rl.artifacts import SHIPPED_DIR

    yml = yaml.safe_load((Path(__file__).resolve().parents[1] / "hyperparams" / "ppo.yml")
                         .read_text())["BioEyePlan-v0"]["env_kwargs"]
    meta = json.loads((SHIPPED_DIR / "ppo-plan" / "metadata.json").read_text())
    assert meta["env_kwargs"] == yml
    assert list(meta["env_kwargs"]["start_mixture"]) == ["zero", "random", "continuous"]
    assert {k: v for k, v in yml.items() if k in MIX} == {k: list(v) if isinstance(v, tuple)
                                                          else v for k, v in MIX.items()}
    assert meta["env_kwargs_renamed"]["trained_as"]["start_mode"] == "mix"


def test_mixture_draws_equal_weights_as_the_old_mix():
    """With equal weights the rows' mixture draw picks zero, random, continuous for the uniform
    draw u in [0, 1/3), [1/3, 2/3), [2/3, 1), as the plan env's own draw of "mix" did (its
    cumulative probabilities (1/3, 2/3, 1) of the default start_mix); the single and batched
    env report the drawn mode."""
    from eye_gym.envs.episode import draw_start_mode

    env = BioEyePlanEnv(**MIX)
    rows = env.eye.rows
    assert rows._mix_modes == ("zero", "random", "continuous")
    assert np.array_equal(rows._mix_cdf, np.cumsum([1 / 3, 1 / 3, 1 / 3]))
    seen = set()
    for seed in range(12):
        _, info = env.reset(seed=seed)
        u = np.random.default_rng(seed).random()
        want = draw_start_mode(np.random.default_rng(seed), rows._mix_modes, rows._mix_cdf)
        assert info["start_mode"] == want == ("zero", "random", "continuous")[int(3 * u)]
        seen.add(want)
    assert seen == {"zero", "random", "continuous"}
    venv = BioEyePlanVectorEnv(4, **MIX)
    _, infos = venv.reset(seed=3)
    single = [BioEyePlanEnv(**MIX).reset(seed=3 + i)[1]["start_mode"] for i in range(4)]
    assert infos["start_mode"].tolist() == single


def test_observation_varies_over_the_start_mixture():
    """Every observation entry varies over the training distribution (zero, random eccentric
    and continuous starts), and no start entry is near-constant within the eccentric modes."""
    venv = BioEyePlanVectorEnv(64, AutoresetMode.SAME_STEP, **MIX)
    obs = [venv.reset(seed=0)[0]]
    modes = [venv._reset_infos()["start_mode"]]
    rng = np.random.default_rng(0)
    for _ in range(5):  # small random plans: continuous starts are where they ended
        o, *_, infos = venv.step(rng.uniform(-0.1, 0.1, (64, 19)).astype(np.float32))
        obs.append(o)
        modes.append(infos["start_mode"])
    obs, modes = np.concatenate(obs), np.concatenate(modes)
    std = obs.std(axis=0)
    assert np.all(std > 0.05), std  # measured 0.091, 0.100, 0.153, 0.166 rad/2
    start = obs[:, PLAN_OBS["start_listing"]]
    assert not start[modes == "zero"].any()
    for m in ("random", "continuous"):
        assert np.all(start[modes == m].std(axis=0) > 0.03), m  # measured 0.086-0.134


def test_shipped_ppo_plan_keeps_its_recorded_score():
    """The shipped ppo-plan agent loads through the registry and, deterministic, reproduces
    the mean J recorded when it was shipped (metadata ``regression_J``)."""
    pytest.importorskip("torch")
    from eye_gym.agents.registry import POLICIES, make_policy

    assert POLICIES["ppo-plan"].kind == "rl-plan"
    pol = make_policy("ppo-plan")
    reg = pol.metadata["regression_J"]
    goals = {tuple(g) for g in reg["goals_azel_deg"]}
    sacc = [s for s in paper_set().saccades if tuple(s.goal_azel) in goals]
    recs = run_set(BioEyeEnv(), pol, sacc, reg["start"], progress=False)
    J = float(np.mean([r.J for r in recs]))
    # measured: identical to the recorded value on the shipping machine (0 difference); the
    # tolerance allows float32 rounding of other BLAS builds in the network's forward pass
    assert J == pytest.approx(reg["mean_J"], rel=1e-6), (J, reg["mean_J"])
    # the same action through BioEyePlan-v0 (built with the agent's parametrisation, e.g. its
    # main-sequence duration prior) gives the same J (the agent's plan is the env's)
    from eye_gym.agents.rl.plan import PLAN_ARGUMENTS

    kw = {k: v for k, v in pol.metadata["env_kwargs"].items() if k in PLAN_ARGUMENTS}
    env = BioEyePlanEnv(**kw)
    for s, r in zip(sacc[:2], recs[:2], strict=False):
        obs, _ = env.reset(options={"goal": s.goal_azel, "start": "zero"})
        assert np.array_equal(obs, pol.observation(env.eye))
        reward = env.step(np.asarray(r.plan_info["action"], np.float32))[1]
        # as in test_reward_is_minus_J_of_the_same_commands
        assert abs(reward + r.J) <= return_rtol(r.n_steps) * r.J


def test_zoo_batched_vec_env_runs_the_plan_env():
    """The SB3 VecEnv of the zoo path (``vec_env_wrapper: eye_gym.agents.rl.vec_env.batched``)
    steps BioEyePlan-v0 and carries every cost term of :data:`eye_gym.cost.REWARD_TERMS`
    (the fixation term included) in its infos."""
    from eye_gym.agents.rl.vec_env import BioEyeBatchedVecEnv
    from eye_gym.cost import REWARD_TERMS

    venv = BioEyeBatchedVecEnv(4, dict(MIX), env_id="BioEyePlan-v0")
    venv.seed(0)
    venv.reset()
    _, rew, done, infos = venv.step(np.zeros((4, 19), np.float32))
    assert done.all() and np.all(rew < 0)
    for i in infos:
        assert {f"reward_{t}" for t in REWARD_TERMS} <= set(i)
        assert sum(i[f"reward_{t}"] for t in REWARD_TERMS) == pytest.approx(i["episode"]["r"])
