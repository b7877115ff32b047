"""The episode runner, the policy registry and evaluate.py."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import eye_gym  # noqa: F401
from agents import registry
from agents.base import OpenLoopPolicy, ZeroPolicy
from eye_gym.analysis.tables import analyse_records, flat_tables, format_policy_report
from eye_gym.cost import episode_cost
from eye_gym.evaluation import SaccadeRecord, run_saccade, run_set
from eye_gym.saccade_sets import Saccade

ROOT = Path(__file__).resolve().parent.parent


class PulseStep(OpenLoopPolicy):
    """Scripted horizontal pulse-step: LR up, MR down (rightward saccade)."""

    name = "pulse-step"

    def plan(self, env):
        n_pulse, n = 13, 60
        U = np.tile(env.u_hold, (n, 1))
        U[:n_pulse, 3] += 0.9
        U[n_pulse:, 3] += 0.15
        U[:n_pulse, 1] -= 0.9
        U[n_pulse:, 1] -= 0.15
        return U


@pytest.fixture(scope="module")
def env():
    e = gym.make("BioEye-v0")
    yield e
    e.close()


SACCADES = [Saccade((20.0, 0.0), "zero", "R20"), Saccade((10.0, 8.0), "zero", "RU")]


@pytest.mark.parametrize("policy", [ZeroPolicy(), PulseStep()], ids=["zero", "pulse-step"])
def test_run_set_records_are_consistent(env, policy):
    recs = run_set(env, policy, SACCADES, "continuous", progress=False, set_name="t")
    base = env.unwrapped
    W = base.cost.window
    for i, r in enumerate(recs):
        n = r.n_steps
        assert r.quat.shape == (n, 4) and r.rotvec.shape == (n, 3) and r.omega.shape == (n, 3)
        assert r.commands.shape == (n, 6) and r.tension.shape == (n, 6)
        assert r.rewards.shape == (n, 3)
        # the episode ends W samples after the saccade end
        assert n == r.cost["T"] + W
        np.testing.assert_allclose(r.rotvec, r.quat[:, 1:] / r.quat[:, :1], atol=1e-12)
        # reward sum == -J, both stored; J recomputed independently
        assert r.reward_sum == pytest.approx(-r.J, rel=1e-9, abs=1e-12)
        assert np.sum(r.rewards) == pytest.approx(r.reward_sum, rel=1e-12)
        terms = episode_cost(r.rotvec, r.omega, r.commands, r.u_hold, r.goal_rotvec, r.dt_ms,
                             r.cost_params)
        assert terms.J == pytest.approx(r.J, rel=1e-12)
        assert r.info["terminated"] and "gaze_error_deg" in r.info
        assert r.sequence == "continuous" and r.index == i and r.label == SACCADES[i].label
        # JSON round trip
        back = SaccadeRecord.from_dict(json.loads(json.dumps(r.to_dict())))
        np.testing.assert_array_equal(back.commands, r.commands)
        assert back.J == r.J
    # continuous: the second saccade starts where the first ended
    np.testing.assert_allclose(recs[1].start_quat, recs[0].quat[-1], atol=1e-12)
    if isinstance(policy, ZeroPolicy):
        np.testing.assert_allclose(recs[0].commands, np.tile(recs[0].u_hold, (n, 1))[:len(
            recs[0].commands)], atol=1e-12)
        assert recs[0].cost["T"] == base.cost.t_max_steps(base.control_dt_ms)


def test_pulse_step_is_analysed_as_agonist_antagonist(env):
    recs = run_set(env, PulseStep(), SACCADES[:1], "zero", progress=False, set_name="t",
                   policy_name="pulse-step")
    r = recs[0]
    # the commands the env applied are the plan (action mapping inverted exactly)
    np.testing.assert_allclose(r.commands[0, 3], r.u_hold[3] + 0.9, atol=1e-6)
    an = analyse_records(recs)
    g = an["groups"]["t/zero"]
    m = g["metrics"][0]
    assert m["ended"] and 5.0 < m["amplitude_deg"] < 40.0 and m["peak_velocity_deg_s"] > 100
    assert m["agonists"] == "LR" and m["antagonists"] == "MR"
    row = g["pairing"][0]
    assert row["direction"] == "R" and row["reciprocal_MR-LR"]
    tables = flat_tables({"pulse-step": an})
    assert {"table_III", "table_IV", "summary", "listing", "main_sequence", "pairing"} <= \
        set(tables)
    assert "Table III" in format_policy_report(an, "pulse-step")


def test_run_saccade_given_start(env):
    r = run_saccade(env, ZeroPolicy(), (0.0, 5.0), (10.0, 0.0))
    az, el = r.start_azel
    assert az == pytest.approx(10.0, abs=1e-9) and el == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError):
        run_set(env, ZeroPolicy(), SACCADES, "sideways", progress=False)


def test_registry():
    assert isinstance(registry.make_policy("zero"), ZeroPolicy)
    r1, r2 = registry.make_policy("random", seed=3), registry.make_policy("random", seed=3)
    assert np.array_equal(r1.act(None), r2.act(None))
    with pytest.raises(ValueError, match="known policies"):
        registry.make_policy("nope")
    spec = registry.PolicySpec("ghost", "agents.no_such_module", "X", "optimal-control", "")
    registry.POLICIES["ghost"] = spec
    try:
        assert not registry.module_available("ghost")
        with pytest.raises(registry.PolicyUnavailable, match="available policies: .*zero"):
            registry.make_policy("ghost")
    finally:
        del registry.POLICIES["ghost"]
    if importlib.util.find_spec("agents.linear_qp") is not None:
        assert "linear-qp" in registry.available_policies()


def _load_evaluate():
    spec = importlib.util.spec_from_file_location("evaluate_cli", ROOT / "evaluate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_evaluate_quick_writes_outputs(tmp_path, capsys):
    ev = _load_evaluate()
    out = tmp_path / "res"
    assert ev.main(["--quick", "--policies", "zero", "--no-progress", "-f", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Table III" in text and "paper linear" in text and "overview" in text
    rows = list(csv.DictReader(open(out / "saccades.csv")))
    assert len(rows) == 12  # 6 saccades x 2 sequences
    assert {r["sequence"] for r in rows} == {"zero", "continuous"}
    an = json.loads((out / "analysis.json").read_text())
    assert "zero" in an["policies"] and an["paper"]["table_IV"]["rel_error"]["linear"]
    for t in ("table_III", "table_IV", "summary", "listing", "main_sequence"):
        assert (out / "tables" / f"{t}.csv").is_file()
    recs = json.loads((out / "records" / "zero_paper_zero.json").read_text())
    assert len(recs) == 6 and len(recs[0]["commands"]) == recs[0]["cost"]["T"] + 5
    pngs = sorted(p.name for p in (out / "figures").rglob("*.png"))
    for name in ("fig10_listing_paper.png", "fig11_errors_paper.png",
                 "fig13_main_sequence_paper.png", "fig14_15_commands_paper_zero.png",
                 "fig16_pulling_directions.png"):
        assert name in pngs
    assert (out / "report.txt").read_text().count("==") > 4


def test_evaluate_reuses_saved_records(tmp_path, capsys):
    ev = _load_evaluate()
    first, second = tmp_path / "a", tmp_path / "b"
    args = ["--quick", "--policies", "zero", "--no-progress", "--no-figures", "--sequences", "zero"]
    assert ev.main([*args, "-f", str(first)]) == 0
    capsys.readouterr()
    assert ev.main([*args, "-f", str(second), "--reuse", str(first)]) == 0
    assert "reused from" in capsys.readouterr().out
    a = list(csv.DictReader(open(first / "saccades.csv")))
    b = list(csv.DictReader(open(second / "saccades.csv")))
    assert [r["J"] for r in a] == [r["J"] for r in b]


def test_evaluate_explicit_unavailable_policy_is_an_error(tmp_path, monkeypatch):
    ev = _load_evaluate()
    spec = registry.PolicySpec("ghost", "agents.no_such_module", "X", "optimal-control", "")
    monkeypatch.setitem(registry.POLICIES, "ghost", spec)
    with pytest.raises(SystemExit, match="not available"):
        ev.main(["--quick", "--policies", "ghost", "--no-figures", "-f", str(tmp_path)])


def test_optimality_gap_and_rl_flags(env, tmp_path):
    from eye_gym.analysis.tables import optimality_gaps

    ref = analyse_records(run_set(env, PulseStep(), SACCADES, "zero", progress=False,
                                  set_name="t", policy_name="plant-sqp"))
    other = analyse_records(run_set(env, ZeroPolicy(), SACCADES, "zero", progress=False,
                                    set_name="t", policy_name="zero"))
    rows = {r["policy"]: r for r in optimality_gaps({"plant-sqp": ref, "zero": other})}
    jr = ref["groups"]["t/zero"]["summary"]["J"]["mean"]
    jz = other["groups"]["t/zero"]["summary"]["J"]["mean"]
    assert rows["zero"]["gap_of_means"] == pytest.approx((jz - jr) / jr)
    assert rows["plant-sqp"]["gap_of_means"] == 0.0 and rows["plant-sqp"]["median_gap"] == 0.0
    assert optimality_gaps({"zero": other}) == []

    ev = _load_evaluate()
    for n in (1, 3, 12):
        (tmp_path / "ppo" / f"BioEye-v0_{n}").mkdir(parents=True)
    args = ev.build_parser().parse_args(["--algo", "ppo", "--exp-id", "0", "--load-best",
                                         "--log-folder", str(tmp_path)])
    kw = ev.rl_kwargs(args, "ppo")
    assert kw["path"] == tmp_path / "ppo" / "BioEye-v0_12" and kw["which"] == "best"
    assert kw["deterministic"] is True
    assert "path" not in ev.rl_kwargs(args, "sac")  # the other agent: shipped
    args = ev.build_parser().parse_args(["--exp-id", "3", "--load-checkpoint", "5000",
                                         "--stochastic", "--log-folder", str(tmp_path)])
    kw = ev.rl_kwargs(args, "ppo")
    assert kw["path"] == tmp_path / "ppo" / "BioEye-v0_3" / "rl_model_5000_steps.zip"
    assert kw["deterministic"] is False
    assert ev.parse_kwargs(["lambda_energy:0.2", "cost:paper-linear"]) == {
        "lambda_energy": 0.2, "cost": "paper-linear"}


def test_continuous_sequence_restarts_when_the_eye_leaves_the_range():
    from agents.base import SaccadePolicy
    from eye_gym.envs import BioEyeEnv
    from eye_gym.evaluation import run_set
    from eye_gym.saccade_sets import Saccade

    class HardRight(SaccadePolicy):
        name = "hard-right"

        def reset(self, env, obs, info):
            pass

        def act(self, obs):
            return np.array([0, -1, 0, 1, 0, 0], np.float32)

    sacc = [Saccade(goal_azel=(20.0, 0.0), start="zero", label="a"),
            Saccade(goal_azel=(0.0, 0.0), start="zero", label="b")]
    recs = run_set(BioEyeEnv(), HardRight(), sacc, "continuous", progress=False)
    assert "restarted_from_primary" not in recs[0].info
    assert "oculomotor range" in recs[1].info["restarted_from_primary"]
    np.testing.assert_allclose(recs[1].start_quat, [1, 0, 0, 0])
