"""The episode runner, the policy registry and evaluate.py."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from conftest import EPS, Q_NORMALISE, return_rtol

import eye_gym  # noqa: F401
from eye_gym.agents import registry
from eye_gym.agents.base import OpenLoopPolicy, ZeroPolicy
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
        assert r.rewards.shape == (n, 4)  # duration, accuracy, energy, fixation
        # the episode ends W samples after the saccade end
        assert n == r.cost["T"] + W
        # the env's kernel divides by q_w as a product with its reciprocal (fastmath arcp):
        # one more rounding of |r|; measured 2.8e-17
        np.testing.assert_allclose(r.rotvec, r.quat[:, 1:] / r.quat[:, :1], rtol=0,
                                   atol=2 * EPS * np.abs(r.rotvec).max())
        # reward sum == -J, both stored; the record's J is episode_cost of its own arrays (the
        # independent plain-numpy J is tests/test_cost_reference.py); measured rel 3.7e-16 and
        # 3.5e-16 (np.sum's pairwise order against the running sum)
        assert r.reward_sum == pytest.approx(-r.J, rel=return_rtol(n), abs=0)
        assert np.sum(r.rewards) == pytest.approx(r.reward_sum, rel=return_rtol(n), abs=0)
        terms = episode_cost(r.rotvec, r.omega, r.commands, r.u_hold, r.goal_rotvec, r.dt_ms,
                             r.cost_params)
        assert terms.J == r.J  # exact: the same function of the same arrays
        assert r.info["terminated"] and "gaze_error_deg" in r.info
        assert r.sequence == "continuous" and r.index == i and r.label == SACCADES[i].label
        # JSON round trip
        back = SaccadeRecord.from_dict(json.loads(json.dumps(r.to_dict())))
        np.testing.assert_array_equal(back.commands, r.commands)
        assert back.J == r.J
    # continuous: the second saccade starts where the first ended, normalised twice by the
    # env (measured 0, 1.1e-16 with SSE-only numpy)
    np.testing.assert_allclose(recs[1].start_quat, recs[0].quat[-1], rtol=0,
                               atol=2 * Q_NORMALISE)
    if isinstance(policy, ZeroPolicy):
        np.testing.assert_array_equal(recs[0].commands, np.tile(recs[0].u_hold, (n, 1))[:len(
            recs[0].commands)])  # exact: action 0 maps to u_hold + 0 * (.)
        assert recs[0].cost["T"] == base.cost.t_max_steps(base.control_dt_ms)


def test_pulse_step_is_analysed_as_agonist_antagonist(env):
    recs = run_set(env, PulseStep(), SACCADES[:1], "zero", progress=False, set_name="t",
                   policy_name="pulse-step")
    r = recs[0]
    # the commands the env applied are the plan (action mapping inverted exactly)
    # the float32 action is within 2^-24 of itself relative: the command within 2^-24 of
    # |u - u_hold| = 0.9 rad, plus float64 rounding; measured 2.6e-8
    np.testing.assert_allclose(r.commands[0, 3], r.u_hold[3] + 0.9,
                               rtol=0, atol=2.0**-24 * 0.9 + 8 * EPS * 4)
    an = analyse_records(recs)
    g = an["groups"]["t/zero"]
    m = g["metrics"][0]
    # behavioural: a real saccade (measured 11.2 deg, peak 261 deg/s)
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
    # listing_quat, the env's normalisation, gaze_direction and gaze_to_azel: about 32
    # roundings of unit-size values, 32 EPS rad; measured 1.8e-15 deg (both)
    tol = np.degrees(32 * EPS)
    assert az == pytest.approx(10.0, abs=tol) and el == pytest.approx(0.0, abs=tol)
    with pytest.raises(ValueError):
        run_set(env, ZeroPolicy(), SACCADES, "sideways", progress=False)


def test_registry():
    assert isinstance(registry.make_policy("zero"), ZeroPolicy)
    r1, r2 = registry.make_policy("random", seed=3), registry.make_policy("random", seed=3)
    assert np.array_equal(r1.act(None), r2.act(None))
    with pytest.raises(ValueError, match="known policies"):
        registry.make_policy("nope")
    spec = registry.PolicySpec("ghost", "eye_gym.agents.no_such_module", "X", "optimal-control", "")
    registry.POLICIES["ghost"] = spec
    try:
        assert not registry.module_available("ghost")
        with pytest.raises(registry.PolicyUnavailable, match="available policies: .*zero"):
            registry.make_policy("ghost")
    finally:
        del registry.POLICIES["ghost"]
    if importlib.util.find_spec("eye_gym.agents.linear_qp") is not None:
        assert "linear-qp" in registry.available_policies()


def _load_evaluate():
    """The library module of ``evaluate.py`` (the script is a thin entry over it)."""
    import eye_gym.cli.evaluate as ev

    return ev


def test_evaluate_quick_writes_outputs(tmp_path, capsys):
    ev = _load_evaluate()
    out = tmp_path / "res"
    assert ev.main(["--quick", "--policies", "linear-qp", "zero", "--no-progress", "-f",
                    str(out), "--jobs", "1"]) == 0
    text = capsys.readouterr().out
    assert "Table III" in text and "paper linear" in text and "overview" in text
    rows = [r for r in csv.DictReader(open(out / "saccades.csv")) if r["policy"] == "zero"]
    assert len(rows) == 12  # 6 saccades x 2 sequences
    assert {r["sequence"] for r in rows} == {"zero", "continuous"}
    an = json.loads((out / "analysis.json").read_text())
    assert "zero" in an["policies"] and an["paper"]["table_IV"]["rel_error"]["linear"]
    for t in ("table_III", "table_IV", "summary", "listing", "main_sequence"):
        assert (out / "tables" / f"{t}.csv").is_file()
    recs = json.loads((out / "records" / "zero_paper_zero.json").read_text())
    assert len(recs) == 6 and len(recs[0]["commands"]) == recs[0]["cost"]["T"] + 5
    pngs = sorted(p.name for p in (out / "figures" / "linear-qp").rglob("*.png"))
    assert not (out / "figures" / "zero").exists()  # a floor: rows of the tables, no figures
    for name in ("fig10_listing_paper.png", "fig11_errors_paper.png",
                 "fig13_main_sequence_paper.png", "fig14_15_commands_paper_zero.png"):
        assert name in pngs
    assert (out / "figures" / "fig16_pulling_directions.png").is_file()
    assert (out / "report.txt").read_text().count("==") > 4
    # the atomic writes (temp file, temp folder) leave the modes a plain open()/mkdir would give
    from eye_gym.files import current_umask

    umask = current_umask()
    assert (out.stat().st_mode & 0o777) == 0o777 & ~umask
    for f in (out / "report.txt", out / "saccades.csv", out / "figures" / pngs_dir(out)):
        assert (f.stat().st_mode & 0o777) == 0o666 & ~umask, f


def pngs_dir(out: Path) -> Path:
    """One PNG of the run, relative to its figures folder."""
    return next((out / "figures").rglob("*.png")).relative_to(out / "figures")


def test_evaluate_reuses_saved_records(tmp_path, capsys):
    ev = _load_evaluate()
    first, second = tmp_path / "a", tmp_path / "b"
    args = ["--quick", "--policies", "zero", "--no-progress", "--no-figures", "--sequences", "zero",
            "--jobs", "1"]
    assert ev.main([*args, "-f", str(first)]) == 0
    capsys.readouterr()
    assert ev.main([*args, "-f", str(second), "--reuse", str(first)]) == 0
    text = capsys.readouterr().out
    assert "reused from" in text
    assert f"reused 6 records of zero paper/zero from {first / 'records'}" in text
    a = list(csv.DictReader(open(first / "saccades.csv")))
    b = list(csv.DictReader(open(second / "saccades.csv")))
    assert [r["J"] for r in a] == [r["J"] for r in b]


@pytest.mark.no_float
def test_evaluate_explicit_unavailable_policy_is_an_error(tmp_path, monkeypatch, capsys):
    ev = _load_evaluate()
    spec = registry.PolicySpec("ghost", "eye_gym.agents.no_such_module", "X", "optimal-control", "")
    monkeypatch.setitem(registry.POLICIES, "ghost", spec)
    with pytest.raises(SystemExit) as e:
        ev.main(["--quick", "--policies", "ghost", "--no-figures", "-f", str(tmp_path / "o")])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("evaluate.py: error:") and "not available" in err[0]


def test_optimality_gap_and_rl_flags(env, tmp_path):
    from eye_gym.analysis.tables import optimality_gaps

    ref = analyse_records(run_set(env, PulseStep(), SACCADES, "zero", progress=False,
                                  set_name="t", policy_name="plant-sqp"))
    other = analyse_records(run_set(env, ZeroPolicy(), SACCADES, "zero", progress=False,
                                    set_name="t", policy_name="zero"))
    rows = {r["policy"]: r for r in optimality_gaps({"plant-sqp": ref, "zero": other})}
    jr = ref["groups"]["t/zero"]["summary"]["J"]["mean"]
    jz = other["groups"]["t/zero"]["summary"]["J"]["mean"]
    z = rows["zero"]
    # mean / mean - 1 against (a - b) / b: a few roundings of the ratio's size each;
    # measured rel 2.0e-16
    assert z["gap_of_means"] == pytest.approx((jz - jr) / jr, rel=0,
                                              abs=2 * EPS * (jz / jr + 1))
    assert z["gap_ci_low"] <= z["gap_of_means"] <= z["gap_ci_high"] and z["starts"] == "same"
    # IQM of 2 = their mean (exact: a sum of two numbers does not depend on their order)
    assert z["n"] == 2 and z["J_iqm"] == jz
    r = rows["plant-sqp"]  # the reference against itself: no gap, no spread
    assert r["gap_of_means"] == 0.0 and r["median_gap"] == 0.0
    assert r["gap_ci_low"] == 0.0 and r["gap_ci_high"] == 0.0
    assert optimality_gaps({"zero": other}) == []

    ev = _load_evaluate()
    for n in (1, 3, 12):
        (tmp_path / "ppo" / f"BioEye-v0_{n}").mkdir(parents=True)
    (tmp_path / "ppo" / "BioEye-v0_12" / "best_model.zip").write_bytes(b"")
    args = ev.build_parser().parse_args(["--algo", "ppo", "--exp-id", "0", "--load-best",
                                         "--log-folder", str(tmp_path)])
    kw = ev.rl_kwargs(args, "ppo")
    assert kw["path"] == tmp_path / "ppo" / "BioEye-v0_12" and kw["which"] == "best"
    assert kw["deterministic"] is True
    assert "path" not in ev.rl_kwargs(args, "sac")  # the other agent: shipped
    (tmp_path / "ppo" / "BioEye-v0_3" / "rl_model_5000_steps.zip").write_bytes(b"")
    args = ev.build_parser().parse_args(["--exp-id", "3", "--load-checkpoint", "5000",
                                         "--stochastic", "--log-folder", str(tmp_path)])
    kw = ev.rl_kwargs(args, "ppo")
    assert kw["path"] == tmp_path / "ppo" / "BioEye-v0_3" / "rl_model_5000_steps.zip"
    assert kw["deterministic"] is False
    # --env-kwargs: one rule with train.py's (eye_gym.cli.args.parse_kwargs): Python literals,
    # so a string is quoted; a bare word, once a string here and an error in train.py, is an
    # error in both
    from eye_gym.cli.args import UsageError, parse_kwargs

    assert parse_kwargs(["lambda_energy:0.2", "cost:'paper-linear'"]) == {
        "lambda_energy": 0.2, "cost": "paper-linear"}
    with pytest.raises(UsageError, match="value of 'cost' must be a Python literal"):
        parse_kwargs(["cost:paper-linear"])


def test_continuous_sequence_restarts_when_the_eye_leaves_the_range():
    from eye_gym.agents.base import SaccadePolicy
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
    np.testing.assert_array_equal(recs[1].start_quat, [1, 0, 0, 0])  # measured 0


# --- fingerprints, reuse, files, output folder, CLI errors, jobs, gap statistics ---------------

QUICK = ["--quick", "--no-figures", "--no-progress", "--jobs", "1"]


def _saccade_J(folder: Path) -> dict:
    return {(r["policy"], r["sequence"], r["label"]): float(r["J"])
            for r in csv.DictReader(open(folder / "saccades.csv"))}


def test_fingerprint_names_what_differs(env):
    from eye_gym.agents.linear_qp import LinearQPPolicy
    from eye_gym.evaluation import fingerprint_differences, group_fingerprint, policy_fingerprint

    fp = group_fingerprint(env, ZeroPolicy(), SACCADES, "zero", 0)
    assert fp["plant_digest"] == env.unwrapped.plant.params.digest()
    assert fp["cost"] == json.loads(json.dumps(env.unwrapped.cost.to_dict()))
    assert fp["env"]["control_dt_ms"] == 3 and "cost" not in fp["env"]
    assert fp["saccades"]["n"] == 2 and fp["policy"]["name"] == "zero"
    assert fingerprint_differences(fp, fp) == []
    # the repro of the bug: records of another cost were reused as the default-cost result
    e2 = gym.make("BioEye-v0", cost="paper-linear")
    diff = fingerprint_differences(group_fingerprint(e2, ZeroPolicy(), SACCADES, "zero", 0), fp)
    assert diff == ["cost.lambda_accuracy: 0.33 != 100.0", "cost.lambda_energy: 0.67 != 0.04"]
    e3 = gym.make("BioEye-v0", control_dt_ms=2)
    assert fingerprint_differences(group_fingerprint(e3, ZeroPolicy(), SACCADES, "zero", 0),
                                   fp) == ["env.control_dt_ms: 2 != 3"]
    other_goal = [SACCADES[0], Saccade((10.0, 9.0), "zero", "RU")]
    assert fingerprint_differences(group_fingerprint(env, ZeroPolicy(), other_goal, "zero", 0),
                                   fp)[0].startswith("saccades.content_digest")
    # controllers: settings and an optional version attribute
    a, b = policy_fingerprint(LinearQPPolicy()), policy_fingerprint(LinearQPPolicy(n_durations=5))
    assert fingerprint_differences(a, b) == ["settings.n_durations: 10 != 5"]
    p = ZeroPolicy()
    p.version = "2"
    assert policy_fingerprint(p)["version"] == "2" and policy_fingerprint(ZeroPolicy())["version"] \
        is None

    class Tensor:  # what policy_fingerprint reads of a torch tensor
        def __init__(self, a):
            self.a = np.asarray(a, np.float32)

        def detach(self):
            return self

        def cpu(self):
            return self

        def numpy(self):
            return self.a

    class Agent(ZeroPolicy):  # an SB3-like agent: model.policy.state_dict(), metadata
        def __init__(self, w):
            self.model = type("M", (), {})()
            self.model.policy = type("P", (), {"state_dict": lambda _s: {"w": Tensor(w)}})()
            self.metadata = {"algo": "ppo", "n_timesteps": 10}

    fa, fb = policy_fingerprint(Agent([1.0, 2.0])), policy_fingerprint(Agent([1.0, 2.5]))
    assert fa["model_digest"] != fb["model_digest"] and fa["metadata_digest"] == \
        fb["metadata_digest"]
    # run_set stamps every record with the group's fingerprint; it survives the JSON round trip
    recs = run_set(env, ZeroPolicy(), SACCADES, "zero", progress=False, set_name="t")
    assert all(r.fingerprint == recs[0].fingerprint for r in recs)
    back = SaccadeRecord.from_dict(json.loads(json.dumps(recs[0].to_dict())))
    assert back.fingerprint == recs[0].fingerprint and back.fingerprint["saccades"]["set"] == "t"


def test_reuse_refuses_records_of_another_cost(tmp_path, capsys):
    ev = _load_evaluate()
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    args = [*QUICK, "--policies", "zero", "--sequences", "zero"]
    assert ev.main([*args, "-f", str(a), "--env-kwargs", "cost:'paper-linear'"]) == 0
    assert ev.main([*args, "-f", str(b)]) == 0
    capsys.readouterr()
    assert ev.main([*args, "-f", str(c), "--reuse", str(a)]) == 0
    text = capsys.readouterr().out
    assert f"not reusing {a / 'records' / 'zero_paper_zero.json'}: fingerprint differs" in text
    assert "cost.lambda_energy: 0.67 != 0.04" in text and "reused from" not in text
    # the result is the default-cost one, not the reused paper-linear one
    assert _saccade_J(c) == _saccade_J(b) != _saccade_J(a)


@pytest.mark.no_float
def test_reuse_errors(tmp_path, capsys):
    from eye_gym.evaluation import RecordFileError, load_records, save_records

    ev = _load_evaluate()
    with pytest.raises(SystemExit) as e:
        ev.main([*QUICK, "--policies", "zero", "-f", str(tmp_path / "o"),
                 "--reuse", str(tmp_path / "nonexistent")])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"evaluate.py: error: --reuse: {tmp_path / 'nonexistent'} is not a folder"]
    # a truncated record file: a clear error naming the file, no JSONDecodeError traceback
    a = tmp_path / "a"
    assert ev.main([*QUICK, "--policies", "zero", "--sequences", "zero", "-f", str(a)]) == 0
    path = a / "records" / "zero_paper_zero.json"
    path.write_text(path.read_text()[:5000])
    with pytest.raises(RecordFileError, match="zero_paper_zero.json is not a complete record"):
        load_records(path)
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        ev.main([*QUICK, "--policies", "zero", "--sequences", "zero", "-f", str(tmp_path / "b"),
                 "--reuse", str(a)])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "not a complete record file" in err[0]
    assert not (tmp_path / "b").exists()  # nothing half-written
    # records without a fingerprint (an older evaluate.py) are not trusted
    old = run_set(gym.make("BioEye-v0"), ZeroPolicy(), SACCADES, "zero", progress=False)
    for r in old:
        r.fingerprint = {}
    save_records(path, old)
    assert ev.main([*QUICK, "--policies", "zero", "--sequences", "zero", "-f", str(tmp_path / "b"),
                    "--reuse", str(a)]) == 0
    assert "carry no fingerprint" in capsys.readouterr().out


@pytest.mark.no_float
def test_atomic_writes_keep_the_old_file(tmp_path, monkeypatch):
    import os

    from eye_gym.evaluation import atomic_write
    from eye_gym.plotting import new_figure, save_figure

    p = tmp_path / "x.json"
    atomic_write(p, "old")

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="No space"):
        atomic_write(p, "new" * 1000)
    assert p.read_text() == "old" and sorted(q.name for q in tmp_path.iterdir()) == ["x.json"]
    monkeypatch.undo()
    fig, _ = new_figure(2, 2)
    png = save_figure(fig, tmp_path / "f" / "a.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [q.name for q in png.parent.iterdir()] == ["a.png"]  # no temporary file left


@pytest.mark.no_float
def test_output_folder_holds_one_run(tmp_path, capsys, monkeypatch):
    ev = _load_evaluate()
    out = tmp_path / "res"
    assert ev.main([*QUICK, "--policies", "zero", "random", "--sequences", "zero",
                    "-f", str(out)]) == 0
    first = _saccade_J(out)
    # the same command twice works; a smaller second run leaves nothing of the first
    assert ev.main([*QUICK, "--policies", "zero", "--sequences", "zero", "-f", str(out)]) == 0
    assert sorted(p.name for p in (out / "records").iterdir()) == ["zero_paper_zero.json"]
    assert {k[0] for k in _saccade_J(out)} == {"zero"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]  # no temporary folder left
    # a run that fails leaves the earlier run whole, and its finished records aside
    monkeypatch.setattr(ev, "analyse_records", lambda recs: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        ev.main([*QUICK, "--policies", "random", "--sequences", "zero", "-f", str(out)])
    monkeypatch.undo()
    assert sorted(p.name for p in (out / "records").iterdir()) == ["zero_paper_zero.json"]
    assert (tmp_path / "res.incomplete" / "records" / "random_paper_zero.json").is_file()
    assert first[("random", "zero", "R5")] == pytest.approx(
        load_records_J(tmp_path / "res.incomplete" / "records" / "random_paper_zero.json"),
        rel=0, abs=0)  # exact: measured deviation 0
    # a folder with other files is refused, untouched
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep")
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        ev.main([*QUICK, "--policies", "zero", "-f", str(other)])
    assert e.value.code == 2 and (other / "notes.txt").read_text() == "keep"
    assert "notes.txt" in capsys.readouterr().err


ZERO = [*QUICK, "--policies", "zero", "--sequences", "zero"]


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("evaluate.py: error: "), err
    return err[0]


@pytest.mark.no_float
def test_output_folder_through_a_symlink(tmp_path, capsys):
    """-f LINK: the run lands in the link's target and the link stays a link (it was replaced
    by a folder, the target left empty); a link to nowhere is refused up front, and not
    followed by a mkdir."""
    import os

    ev = _load_evaluate()
    target, link = tmp_path / "target", tmp_path / "link"
    target.mkdir()
    link.symlink_to("target")
    assert ev.main([*ZERO, "-f", str(link)]) == 0
    assert link.is_symlink() and os.readlink(link) == "target"
    assert sorted(p.name for p in (target / "records").iterdir()) == ["zero_paper_zero.json"]
    # a second run replaces the first in the target, here with a trailing slash
    assert ev.main([*QUICK, "--policies", "random", "--sequences", "zero",
                    "-f", f"{link}/"]) == 0
    assert link.is_symlink()
    assert sorted(p.name for p in (target / "records").iterdir()) == ["random_paper_zero.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "target"]  # nothing hidden
    capsys.readouterr()
    dangling = tmp_path / "dangling"
    dangling.symlink_to("nowhere")
    for out in (dangling, dangling / "sub"):
        with pytest.raises(SystemExit) as e:
            ev.main([*ZERO, "-f", str(out)])
        assert e.value.code == 2
        assert _one_error_line(capsys) == (
            f"evaluate.py: error: -f: {dangling} is a symlink to {tmp_path / 'nowhere'}, which "
            f"does not exist; create it (mkdir -p {tmp_path / 'nowhere'}) or name another "
            "folder")
    assert dangling.is_symlink() and not (tmp_path / "nowhere").exists()


@pytest.mark.parametrize("form", [".", "./", "..", "CWD", "CWD/", "/", "HOME", "HOME/"])
@pytest.mark.no_float
def test_output_folder_cannot_be_the_current_folder(tmp_path, monkeypatch, capsys, form):
    """-f ., .., /, the current folder's absolute path, the home folder: refused before anything
    runs (the run was finished, then failed, leaving it in a hidden ..new-* folder inside)."""
    ev = _load_evaluate()
    cwd, home = tmp_path / "w" / "e", tmp_path / "home"
    cwd.mkdir(parents=True)
    home.mkdir()
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setattr(ev, "_run", lambda *a: pytest.fail("the run started"))
    out = form.replace("CWD", str(cwd)).replace("HOME", str(home))
    with pytest.raises(SystemExit) as e:
        ev.main([*ZERO, "-f", out])
    assert e.value.code == 2
    line = _one_error_line(capsys)
    assert line.startswith(f"evaluate.py: error: -f: {out.rstrip('/') or '/'} is ")
    what = {".": "the current folder", "..": "a folder holding the current folder",
            "/": "a folder holding the current folder", "HOME": "the home folder",
            "CWD": "the current folder"}[form.rstrip("/") or "/"]
    assert what in line and "use e.g. -f " in line
    assert list(cwd.iterdir()) == list(home.iterdir()) == []
    assert sorted(p.name for p in cwd.parent.iterdir()) == ["e"]


@pytest.mark.no_float
def test_results_are_never_left_hidden(tmp_path, capsys, monkeypatch):
    """A run that cannot be swapped in (a file appeared in the output folder meanwhile) is kept
    whole in a visible <name>.new with a one-line error, the intruder untouched; a failed run
    whose <name>.incomplete holds other files goes to a new <name>.incomplete-XXXX."""
    import shutil

    ev = _load_evaluate()
    out = tmp_path / "res"
    assert ev.main([*ZERO, "-f", str(out)]) == 0
    analyse = ev.analyse_records

    def intrude(recs):
        (out / "mine.txt").write_text("keep")
        return analyse(recs)

    monkeypatch.setattr(ev, "analyse_records", intrude)
    with pytest.raises(SystemExit) as e:
        ev.main([*QUICK, "--policies", "random", "--sequences", "zero", "-f", str(out)])
    assert str(e.value.code) == (
        f"evaluate.py: error: -f: cannot replace {out} by this run ({out} now holds files "
        f"evaluate.py does not write (mine.txt)); this run is in {tmp_path / 'res.new'}")
    assert (out / "mine.txt").read_text() == "keep"
    assert sorted(p.name for p in (out / "records").iterdir()) == ["zero_paper_zero.json"]
    assert (tmp_path / "res.new" / "report.txt").is_file()  # the whole run
    assert sorted(p.name for p in (tmp_path / "res.new" / "records").iterdir()) == \
        ["random_paper_zero.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res", "res.new"]
    (out / "mine.txt").unlink()
    shutil.rmtree(tmp_path / "res.new")
    (tmp_path / "res.incomplete").mkdir()
    (tmp_path / "res.incomplete" / "notes.txt").write_text("keep")
    monkeypatch.setattr(ev, "analyse_records", lambda recs: 1 / 0)
    capsys.readouterr()
    with pytest.raises(ZeroDivisionError):
        ev.main([*QUICK, "--policies", "random", "--sequences", "zero", "-f", str(out)])
    (kept,) = [p for p in tmp_path.iterdir() if p.name.startswith("res.incomplete-")]
    assert f"note: the records of the 1 group that finished are in {kept} (use --reuse " \
        f"{kept})" in capsys.readouterr().err
    assert (kept / "records" / "random_paper_zero.json").is_file()
    assert (tmp_path / "res.incomplete" / "notes.txt").read_text() == "keep"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


@pytest.mark.no_float
def test_stop_signals_are_held_back_in_deferred_steps():
    """eye_gym.cli: a stop signal inside signals_deferred() is raised as Stopped when the step
    is done, not in its middle; later signals are ignored until StopSignals exits, which puts
    the handlers back; a signal ignored on entry stays ignored."""
    import os
    import signal

    from eye_gym.cli import Stopped, StopSignals, signals_deferred

    before = signal.getsignal(signal.SIGTERM)
    steps = []
    with StopSignals() as stop:
        with pytest.raises(Stopped) as e:
            with signals_deferred():
                os.kill(os.getpid(), signal.SIGTERM)
                steps.append("after the signal")  # the handler has run by now: held back
                os.kill(os.getpid(), signal.SIGINT)  # ignored from the first signal on
                steps.append("done")
        assert steps == ["after the signal", "done"]
        assert e.value.signum == signal.SIGTERM and e.value.exit_status == 143
        assert e.value.signame == "SIGTERM" and isinstance(e.value, KeyboardInterrupt)
        assert stop.signum == signal.SIGTERM
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    assert signal.getsignal(signal.SIGTERM) is before
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with StopSignals():  # no deferral: raised where it lands
        with pytest.raises(Stopped):
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):  # Python runs the handler between two bytecodes
                pass
    old = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        with StopSignals():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, old)


SLOW_POLICY = """
import time

import numpy as np

from eye_gym.agents.base import ZeroPolicy


class SlowPolicy(ZeroPolicy):
    name = "slow"

    def act(self, obs):
        time.sleep(0.2)  # a group of 6 saccades takes about 100 s
        return np.zeros(6, np.float32)
"""

SLOW_EVALUATE = """
import sys

sys.path.insert(0, {root!r})
from eye_gym.agents import registry

# here, so that the --jobs workers (which import this script as __mp_main__) know it too
registry.POLICIES["slow"] = registry.PolicySpec("slow", "slowpolicy", "SlowPolicy", "baseline",
                                                "sleeps 0.2 s a step", default=False)
if __name__ == "__main__":
    from eye_gym.cli.evaluate import main

    raise SystemExit(main())
"""


@pytest.mark.parametrize("sig, group", [("SIGINT", True), ("SIGTERM", False)],
                         ids=["ctrl-c-to-the-job", "sigterm-to-the-process"])
@pytest.mark.no_float
def test_stop_signal_keeps_the_finished_groups(tmp_path, capsys, sig, group):
    """Ctrl-C (SIGINT to every process of the job, as a terminal sends it) or SIGTERM (to the
    main process) while a slow group runs and another has finished: exit 130 / 143 at once with
    one line saying where the finished group is, no traceback, the finished group in
    res.incomplete (and reusable), no hidden folder, and no worker left running (before: the
    finished group was lost, a worker ran on, tracebacks; SIGTERM left .res.new-*)."""
    import signal
    import sys

    from conftest import StoppableRun

    from eye_gym.evaluation import load_records

    bin_, work = tmp_path / "bin", tmp_path / "work"
    bin_.mkdir()
    work.mkdir()
    (bin_ / "slowpolicy.py").write_text(SLOW_POLICY)
    (bin_ / "slow_evaluate.py").write_text(SLOW_EVALUATE.format(root=str(ROOT)))
    run = StoppableRun([sys.executable, str(bin_ / "slow_evaluate.py"), "--quick", "--no-figures",
                        "--policies", "slow", "zero", "--sequences", "zero", "--jobs", "2",
                        "-f", "res"], cwd=work, logs=tmp_path / "logs")
    run.wait_for(lambda: any(work.glob(".res.new-*/records/zero_paper_zero.json")), 120,
                 "finished zero group")
    signum = getattr(signal, sig)
    run.send(signum, group)
    rc, seconds = run.finish(30)
    err = run.stderr()
    assert rc == 128 + signum and "Traceback" not in err, err
    assert seconds < 5.0  # measured 0.3-0.8 s (the slow group had about 100 s to go)
    kept = work / "res.incomplete"
    lines = [x for x in err.splitlines() if not x.startswith("  [")]  # not the progress lines
    assert lines == [f"evaluate.py: stopped by {sig}; the records of the 1 group that finished "
                     f"are in {kept} (use --reuse {kept})"], err
    assert sorted(p.name for p in work.iterdir()) == ["res.incomplete"]
    assert sorted(p.name for p in (kept / "records").iterdir()) == ["zero_paper_zero.json"]
    assert len(load_records(kept / "records" / "zero_paper_zero.json")) == 6
    assert run.left_behind() == []
    # the promise: the kept records serve --reuse
    assert _load_evaluate().main([*ZERO, "-f", str(tmp_path / "again"), "--reuse",
                                  str(kept)]) == 0
    assert f"reused 6 records of zero paper/zero from {kept / 'records'}" in \
        capsys.readouterr().out


def load_records_J(path: Path) -> float:
    from eye_gym.evaluation import load_records

    return next(r.J for r in load_records(path) if r.label == "R5")


@pytest.mark.parametrize("argv, names", [
    (["--env-kwargs", "badkey"], "--env-kwargs: expected KEY:VALUE, got 'badkey'"),
    (["--env-kwargs", "foo:1"], "'foo' is not a BioEye-v0 keyword argument; allowed: "
                                "control_dt_ms"),
    # one rule with train.py's: a value is a Python literal (a bare word was a string here and
    # an error there)
    (["--env-kwargs", "cost:nope"], "argument --env-kwargs: value of 'cost' must be a Python "
                                    "literal (quote strings: cost:'text'), got 'nope'"),
    (["--env-kwargs", "cost:'nope'"], "argument --env-kwargs: cost: unknown cost preset 'nope'"),
    (["--exp-id", "7", "--algo", "ppo"], "--exp-id 7: no run folder"),
    (["--jobs", "0"], "argument --jobs/-j: must be a whole number >= 1, got '0'"),
    (["--seed", "-1"], "argument --seed: must be a whole number >= 0, got '-1'"),
    (["--seed", "1.5"], "argument --seed: must be a whole number >= 0, got '1.5'"),
    (["--exp-id", "-1"], "argument --exp-id: must be a whole number >= 0, got '-1'"),
    (["--exp-id", "0", "--load-checkpoint", "-5"],
     "argument --load-checkpoint: must be a whole number >= 0, got '-5'"),
    (["--load-best"], "--load-best picks a model of a training run: give the run with --exp-id"),
    (["--load-checkpoint", "5"], "--load-checkpoint picks a model of a training run"),
    (["--exp-id", "0", "--load-best", "--load-checkpoint", "5"],
     "argument --load-checkpoint: not allowed with argument --load-best"),
    (["--allow-env-mismatch", "dt"], "argument --allow-env-mismatch: invalid choice: 'dt'"),
], ids=["no-colon", "unknown-key", "bare-word", "bad-cost", "missing-run", "jobs-0",
        "seed-negative", "seed-float", "exp-id-negative", "checkpoint-negative", "best-without-run",
        "checkpoint-without-run", "best-and-checkpoint", "unknown-condition"])
@pytest.mark.no_float
def test_cli_errors_are_one_line(tmp_path, capsys, argv, names):
    ev = _load_evaluate()
    with pytest.raises(SystemExit) as e:
        ev.main([*QUICK, "--policies", "zero", "-f", str(tmp_path / "o"), "--log-folder",
                 str(tmp_path), *argv])
    assert e.value.code == 2
    err = [x for x in capsys.readouterr().err.strip().splitlines() if not x.startswith("usage")
           and not x.startswith(" ")]
    assert len(err) == 1 and err[0].startswith("evaluate.py: error:") and names in err[0]
    assert not (tmp_path / "o").exists()


@pytest.mark.no_float
def test_unwritable_output_folder(tmp_path, capsys):
    ev = _load_evaluate()
    (tmp_path / "file").write_text("")
    with pytest.raises(SystemExit) as e:
        ev.main([*QUICK, "--policies", "zero", "-f", str(tmp_path / "file" / "out")])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"evaluate.py: error: -f: cannot write "
                                               f"{tmp_path / 'file' / 'out'}")


def test_jobs_2_equals_serial(tmp_path):
    import subprocess
    import sys

    # the serial run in a process of its own, as users run it: the plant's last bits can depend
    # on what ran before in the same process (this one has run other tests), so an in-process
    # serial run is no fair reference; the workers of --jobs 2 are fresh processes
    args = ["--quick", "--no-figures", "--no-progress", "--policies", "random", "zero"]
    subprocess.run([sys.executable, str(ROOT / "evaluate.py"), *args, "--jobs", "1", "-f",
                    str(tmp_path / "s")], check=True, capture_output=True, cwd=tmp_path)
    assert _load_evaluate().main([*args, "--jobs", "2", "-f", str(tmp_path / "p")]) == 0
    s, p = _saccade_J(tmp_path / "s"), _saccade_J(tmp_path / "p")
    # 2 policies x 2 sequences x 6 saccades, bit for bit; random is stateful, so this also
    # shows that every group gets a fresh policy in both modes (the full default run, 240
    # saccades of 5 policies, was checked the same way)
    assert len(s) == 24 and s == p


def test_gap_table_in_the_report(tmp_path, capsys, monkeypatch):
    ev = _load_evaluate()
    # a stand-in reference (the real plant-sqp takes seconds per saccade): the zero policy
    monkeypatch.setitem(registry.POLICIES, "plant-sqp", registry.PolicySpec(
        "plant-sqp", "eye_gym.agents.base", "ZeroPolicy", "optimal-control", ""))
    out = tmp_path / "o"
    assert ev.main([*QUICK, "--policies", "plant-sqp", "random", "-f", str(out)]) == 0
    text = capsys.readouterr().out
    assert "== optimality gap to plant-sqp" in text and "95% paired bootstrap CI" in text
    rows = list(csv.DictReader(open(out / "tables" / "optimality_gap.csv")))
    assert len(rows) == 4 and {r["starts"] for r in rows} == {"same", "own"}
    J = _saccade_J(out)
    for r in rows:
        j = [v for k, v in J.items() if k[0] == r["policy"] and k[1] == r["sequence"]]
        jr = [v for k, v in J.items() if k[0] == "plant-sqp" and k[1] == r["sequence"]]
        assert float(r["gap_of_means"]) == np.mean(j) / np.mean(jr) - 1  # measured deviation 0
        assert float(r["gap_ci_low"]) <= float(r["gap_of_means"]) <= float(r["gap_ci_high"])


def test_bootstrap_intervals():
    from eye_gym.analysis.stats import bootstrap_ci, gap_ci, iqm, iqm_ci, relative_gap

    rng = np.random.default_rng(5)
    j_ref = rng.lognormal(0.0, 0.6, 24)  # spread over goals, as J over a saccade set
    j = j_ref * (1.1 + 0.03 * rng.standard_normal(24))
    gap, lo, hi = gap_ci(j, j_ref)
    assert gap == np.mean(j) / np.mean(j_ref) - 1  # measured deviation 0
    # behavioural: the interval brackets the true 10% gap (measured 0.085 in [0.075, 0.094])
    assert lo < gap < hi and lo > 0.05 and hi < 0.15
    # pairing removes the goal-to-goal spread: far narrower than the unpaired interval
    _, ulo, uhi = bootstrap_ci((j, j_ref), relative_gap, paired=False)
    assert (hi - lo) < 0.08 * (uhi - ulo)  # measured 0.019 vs 0.73 (ratio 0.026)
    assert gap_ci(j, j_ref) == (gap, lo, hi)  # seeded: reproducible
    # each resample's mean / mean - 1: two sums of 24 positive terms, the product by 1.25, the
    # division and the subtraction (51 roundings of 1.25); measured 6.7e-16
    assert gap_ci(j_ref * 1.25, j_ref)[1:] == pytest.approx((0.25, 0.25), abs=51 * 1.25 * EPS)
    x = np.array([100.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, -50.0])
    assert iqm(x) == np.mean([2.0, 3.0, 4.0, 5.0])  # the middle half; exact: small integers
    q, qlo, qhi = iqm_ci(j)
    assert qlo < q < qhi and q == iqm(j)  # measured deviation 0
    with pytest.raises(ValueError, match="equal lengths"):
        gap_ci(j, j_ref[:10])


def test_seeds_pools_runs_and_saccades(tmp_path, capsys):
    """``evaluate.py seeds``: every run x saccade through the runner; the table's mean is the
    mean over the per-saccade rows, the ratio is to the reference CSV's J of the same saccades,
    and identical runs give identical per-seed means."""
    from eye_gym.agents.rl import SHIPPED_DIR

    ev = _load_evaluate()
    ship = SHIPPED_DIR / "ppo"
    ref = tmp_path / "ref.csv"
    with open(ref, "w", newline="") as fh:  # a reference that costs 2.0 on every saccade
        w = csv.writer(fh)
        w.writerow(["policy", "set", "sequence", "index", "J"])
        for i in range(24):
            w.writerow(["plant-sqp", "paper", "zero", i, 2.0])
    out = tmp_path / "seeds"
    assert ev.main(["seeds", "--runs", f"ppo={ship},{ship}", "--sets", "paper", "--sequences",
                    "zero", "--reference", str(ref), "-f", str(out), "--no-progress"]) == 0
    (row,) = list(csv.DictReader(open(out / "seeds_table.csv")))
    rows = list(csv.DictReader(open(out / "seeds_saccades.csv")))
    J = np.array([float(r["J"]) for r in rows])
    assert len(rows) == 48 and float(row["J_mean"]) == pytest.approx(J.mean(), rel=1e-12)
    assert float(row["ratio"]) == pytest.approx(J.mean() / 2.0, rel=1e-12)
    assert float(row["ratio_low"]) <= float(row["ratio"]) <= float(row["ratio_high"])
    a, b = row["per_seed_J_mean"].split(";")
    assert a == b
    with pytest.raises(SystemExit):
        ev.main(["seeds", "--runs", "ppo"])
    assert "NAME=DIR" in capsys.readouterr().err


@pytest.mark.no_float
def test_seeds_output_folder_is_checked_before_the_runs(tmp_path, capsys, monkeypatch):
    """evaluate.py seeds writes only at the end: a -f through a symlink to nowhere, or one that
    cannot be written, is an error before any run (it was a traceback after all of them)."""
    from eye_gym.agents.rl import SHIPPED_DIR
    from eye_gym.cli import seeds

    ev = _load_evaluate()
    monkeypatch.setattr(seeds, "load_run", lambda *a: pytest.fail("the runs started"))
    dangling = tmp_path / "dangling"
    dangling.symlink_to("nowhere")
    (tmp_path / "file").write_text("")
    for out, message in ((dangling, f"{dangling} is a symlink to {tmp_path / 'nowhere'}, "
                                    "which does not exist"),
                         (tmp_path / "file" / "x", f"cannot write to {tmp_path / 'file' / 'x'}")):
        with pytest.raises(SystemExit) as e:
            ev.main(["seeds", "--runs", f"ppo={SHIPPED_DIR / 'ppo'}", "-f", str(out)])
        assert e.value.code == 2
        last = capsys.readouterr().err.strip().splitlines()[-1]
        assert last.startswith("evaluate.py seeds: error: argument -f/--output-folder: ") and \
            message in last, last
    assert not (tmp_path / "nowhere").exists()


@pytest.mark.no_float
def test_evaluate_runs_one_thread_per_process_unless_told():
    """evaluate.py sets OMP / OpenBLAS / MKL to one thread before numpy is imported (its
    --jobs workers inherit it; measured: the main job 246 s with the default thread pools, 60 s
    with one), and leaves a value the user set alone."""
    import os
    import subprocess
    import sys

    code = ("import os, runpy; runpy.run_path('evaluate.py', run_name='not_main'); "
            "import numpy; "
            "print(os.environ['OMP_NUM_THREADS'], os.environ['OPENBLAS_NUM_THREADS'])")
    env = {k: v for k, v in os.environ.items()
           if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=120, check=True).stdout.split()
    assert out == ["1", "1"]
    env["OMP_NUM_THREADS"] = "2"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=120, check=True).stdout.split()
    assert out == ["2", "1"]


def test_rl_agent_outside_its_training_conditions(tmp_path, capsys):
    """``--env-kwargs control_dt_ms:1 u_max:3.0`` used to run ppo silently (J 1.27, exit 0):
    it is one error line naming each condition and the flag; with the flag it runs, and the
    report, run.json and the records name what was overridden."""
    pytest.importorskip("torch")
    from eye_gym.evaluation import load_records

    ev = _load_evaluate()
    args = [*QUICK, "--policies", "ppo", "--sequences", "zero", "--env-kwargs",
            "control_dt_ms:1", "u_max:3.0"]
    with pytest.raises(SystemExit) as e:
        ev.main([*args, "-f", str(tmp_path / "o")])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["evaluate.py: error: policy 'ppo' was trained under other conditions than "
                   "this run's env (--env-kwargs): control_dt_ms: trained 3.0, env 1.0; u_max: "
                   "trained 4.0, env 3.0; to run it anyway: --allow-env-mismatch control_dt_ms "
                   "u_max"]
    assert not (tmp_path / "o").exists()
    out = tmp_path / "ok"
    assert ev.main([*args, "-f", str(out), "--allow-env-mismatch", "control_dt_ms",
                    "u_max"]) == 0
    note = ("note: ppo played outside its training conditions (--allow-env-mismatch): "
            "control_dt_ms: trained 3.0, env 1.0; u_max: trained 4.0, env 3.0")
    assert note in (out / "report.txt").read_text()
    expected = {"control_dt_ms": {"trained": 3.0, "env": 1.0},
                "u_max": {"trained": 4.0, "env": 3.0}}
    assert json.loads((out / "run.json").read_text())["training_mismatch"] == {"ppo": expected}
    recs = load_records(out / "records" / "ppo_paper_zero.json")
    assert len(recs) == 6 and all(r.plan_info["training_mismatch"] == expected for r in recs)


def test_default_rl_agents_outside_their_conditions_are_skipped(capsys):
    """A default (not asked for) agent whose training conditions differ is skipped with a
    note saying why and how to run it; the others run."""
    from functools import partial

    ev = _load_evaluate()
    args = ev.build_parser().parse_args(["--env-kwargs", "u_max:3.0"])
    env = gym.make("BioEye-v0", u_max=3.0)
    pols = [(n, partial(registry.make_policy, n, rl={})) for n in ("zero", "ppo", "ppo-plan")]
    assert [n for n, _ in ev.check_training_conditions(args, pols, env)] == ["zero"]
    out = capsys.readouterr().out
    assert "note: skipping ppo: policy 'ppo' was trained under other conditions" in out
    assert "note: skipping ppo-plan:" in out and "--allow-env-mismatch u_max" in out
    args = ev.build_parser().parse_args(["--allow-env-mismatch", "u_max"])
    pols = [(n, partial(registry.make_policy, n, rl=ev.rl_kwargs(args, n)))
            for n in ("ppo", "ppo-plan", "ppo-bc")]
    assert len(ev.check_training_conditions(args, pols, env)) == 3
    assert all(f.keywords["rl"]["allow_mismatch"] == ("u_max",) for _, f in pols)


@pytest.mark.no_float
def test_load_best_without_a_best_model(tmp_path, capsys):
    """``--load-best`` on a run that saved no best model used to evaluate the final model
    with no note; as the zoo's enjoy.py it is an error naming what the run has."""
    ev = _load_evaluate()
    run = tmp_path / "ppo" / "BioEye-v0_1"
    run.mkdir(parents=True)
    (run / "BioEye-v0.zip").write_bytes(b"")
    (run / "rl_model_64_steps.zip").write_bytes(b"")
    with pytest.raises(SystemExit) as e:
        ev.main([*QUICK, "--algo", "ppo", "--exp-id", "1", "--load-best", "--log-folder",
                 str(tmp_path), "-f", str(tmp_path / "o")])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"evaluate.py: error: --load-best: the run {run} saved no best_model.zip "
                   "(it has BioEye-v0.zip, rl_model_64_steps.zip); drop --load-best for its "
                   "final model or use --load-checkpoint N"]
    (run / "BioEye-v0.zip").unlink()
    args = ev.build_parser().parse_args(["--algo", "ppo", "--exp-id", "1", "--log-folder",
                                         str(tmp_path)])
    with pytest.raises(ev.UsageError, match="saved no final model BioEye-v0.zip"):
        ev.rl_kwargs(args, "ppo")


def test_seeds_refuses_runs_of_other_conditions(tmp_path, capsys):
    """``evaluate.py seeds`` plays each run on the default env: a run trained at u_max 3 is
    one error line before any saccade, not a traceback at the first one."""
    pytest.importorskip("torch")
    import shutil

    from eye_gym.agents.rl import SHIPPED_DIR

    ev = _load_evaluate()
    run = tmp_path / "u3"
    shutil.copytree(SHIPPED_DIR / "ppo", run)
    meta = json.loads((run / "metadata.json").read_text())
    meta["env_kwargs"]["u_max"] = 3.0
    (run / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(SystemExit) as e:
        ev.main(["seeds", "--runs", f"ppo={run}", "-f", str(tmp_path / "o"), "--no-progress"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("evaluate.py seeds: error: argument --runs: ppo: ppo was trained "
                          "under other conditions than this env's: u_max: trained 3.0, env 4.0")


def test_seeds_loads_the_algorithm_its_metadata_records(tmp_path, capsys):
    """evaluate.py seeds guessed the algorithm from the agent's name ("ppo" in it, else sac):
    a SAC run named ppo-... was loaded as PPO and refused. It reads the run's metadata.json
    (algo and env); a run without one is one line."""
    pytest.importorskip("torch")
    import shutil

    from eye_gym.agents.rl import SHIPPED_DIR
    from eye_gym.cli import seeds

    run = tmp_path / "ppo-named-sac"
    shutil.copytree(SHIPPED_DIR / "sac", run)
    assert seeds.run_algo(run) == ("sac", "BioEye-v0")
    pol = seeds.load_run(run)
    assert type(pol.model).__name__ == "SAC" and pol.name == "sac"
    plan = tmp_path / "plan"
    shutil.copytree(SHIPPED_DIR / "ppo-plan", plan)
    assert seeds.run_algo(plan) == ("ppo", "BioEyePlan-v0")
    assert type(seeds.load_run(plan)).__name__ == "PlanPolicy"
    (run / "metadata.json").unlink()
    ev = _load_evaluate()
    with pytest.raises(SystemExit) as e:
        ev.main(["seeds", "--runs", f"ppo={run}", "-f", str(tmp_path / "o"), "--no-progress"])
    assert e.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"evaluate.py seeds: error: argument --runs: ppo: {run} has no metadata.json (a "
        "train.py run folder always has one: it records the run's algorithm, action map and "
        "conditions)")


@pytest.mark.no_float
def test_cold_start_schedule_compiles_each_kernel_set_once():
    """With 2 workers and plant-sqp, the adjoint's and the env's kernels are warmed up side by
    side first and the planners' groups go last (by weight among themselves); a run without an
    adjoint planner, or with one worker, keeps the plain longest-first order. Both warm-up
    parts run (compiling or loading from the cache) and an unknown part is an error."""
    from eye_gym.cli.evaluate import schedule
    from eye_gym.cli.workers import warm_kernels

    todo = [("plant-sqp", "paper", "zero"), ("plant-sqp", "paper", "continuous"),
            ("linear-qp", "paper", "zero"), ("zero", "paper", "zero")]
    parts, order = schedule(todo, 2)
    assert parts == ("adjoint", "env")
    assert order == todo[2:] + todo[:2]
    assert schedule(todo, 1) == ((), todo)
    assert schedule(todo[2:], 2) == ((), todo[2:])
    for part in parts:
        warm_kernels(part, {})
    with pytest.raises(ValueError, match="part must be one of"):
        warm_kernels("narx", {})
