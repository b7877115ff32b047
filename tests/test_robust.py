"""The robustness benchmark's driver (issue 22, item 4): a fixed, seeded plant set, every
controller through the one runner, J / oracle with CIs, the targets, the files and the CLI."""

import json

import pytest

from eye_gym.analysis.stats import relative_gap
from eye_gym.experiments import robust
from eye_gym.params import DEFAULT_PARAMS
from eye_gym.randomization import PRESETS


def test_the_plant_set_is_fixed_and_drawn_from_the_presets():
    a, b = robust.plant_set("orient", 3, seed=0), robust.plant_set("orient", 1, seed=0)
    assert a[0] == b[0]  # the first plant whatever the set's size
    assert len({p.digest() for p in a}) == 3 and DEFAULT_PARAMS not in a
    assert all(PRESETS["orient"].outside(p) == [] for p in a)
    stress = robust.plant_set("stress", 3, seed=0)
    assert all(PRESETS["stress"].outside(p) == [] for p in stress)
    assert any(PRESETS["orient"].outside(p) for p in stress)  # wider than the preset
    assert robust.plant_set("orient", 1, seed=1)[0] != a[0]
    with pytest.raises(ValueError, match=r"spec must be one of \('orient', 'stress'\)"):
        robust.plant_set("wide", 1)


def test_driver_on_one_plant_a_range_and_two_saccades(tmp_path):
    s = robust.run(tmp_path, n_plants=1, n_saccades=2, quick=True, jobs=1,
                   controllers=("oracle", "linear-qp", "ppo", "ppo-dr"), say=lambda m: None)
    by = {(r["controller"], r["range"]): r for r in s["table"]}
    assert set(by) == {(c, r) for c in ("oracle", "linear-qp", "ppo", "ppo-dr")
                       for r in ("orient", "stress")}
    for spec in ("orient", "stress"):
        o = by[("oracle", spec)]
        assert (o["J_over_oracle"], o["ci_low"], o["ci_high"]) == (1.0, 1.0, 1.0)
        ref = s["results"][(f"{spec}-0", "oracle", "paper", "zero")]
        for c in ("linear-qp", "ppo", "ppo-dr"):
            recs = s["results"][(f"{spec}-0", c, "paper", "zero")]
            assert [r.index for r in recs] == [r.index for r in ref]  # the same saccades
            row = by[(c, spec)]
            assert row["J_over_oracle"] == pytest.approx(
                1 + relative_gap([r.J for r in recs], [r.J for r in ref]), rel=1e-12)
            assert row["ci_low"] <= row["J_over_oracle"] <= row["ci_high"]
            assert 0.0 <= row["ended_fraction"] <= 1.0 and row["gaze_error_deg_mean"] >= 0
        # the env played the drawn plant; ppo-dr took the orient plant as inside its
        # distribution (no override), the stress one only allowed explicitly; both recorded
        dr = s["results"][(f"{spec}-0", "ppo-dr", "paper", "zero")][0]
        assert "plant" in dr.plan_info["training_mismatch"]
        assert dr.fingerprint["plant_digest"] == \
            robust.plant_set(spec, 1)[0].digest()
    nominal = {r["agent"]: r for r in s["nominal"]}
    assert nominal["ppo"]["n_saccades"] == nominal["ppo-dr"]["n_saccades"] == 24
    assert {t["met"] for t in s["targets"]} <= {True, False}
    for f in ("report.md", "summary.json", "table.csv"):
        assert (tmp_path / f).is_file()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["table"][0]["controller"] == "oracle" and "results" not in summary
    assert "| ppo-dr | orient |" in (tmp_path / "report.md").read_text()


def test_policy_factories_plan_on_the_nominal_model_and_the_oracle_on_the_plant():
    p = robust.plant_set("orient", 1)[0]
    oracle = robust.policy_factory("oracle", "orient", p)()
    assert oracle.planning_model == p
    for c in robust.OPEN_LOOP + ("plant-mpc",):
        assert robust.policy_factory(c, "orient", p, quick=True)().planning_model == \
            DEFAULT_PARAMS
    assert robust.policy_factory("ppo", "orient", p)().allow_mismatch == ("plant",)
    assert robust.policy_factory("ppo-dr", "orient", p)().allow_mismatch == ()
    with pytest.raises(ValueError, match="controller must be one of"):
        robust.policy_factory("sac", "orient", p)


@pytest.mark.parametrize("argv,message", [
    (["--controllers", "ppo"], "argument --controllers: must include 'oracle' (the reference)"),
    (["--plants", "0"], "argument --plants: must be >= 1, got 0"),
    (["--saccades", "7"], "argument --saccades: must be in 1..6, got 7"),
])
def test_cli_errors_are_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        robust.main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == f"python -m eye_gym.experiments.robust: error: {message}"
    assert not any("Traceback" in x for x in err)
