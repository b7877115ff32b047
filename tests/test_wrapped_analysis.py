"""The paper's analysis on the wrapped-cable plant (issue 21, item 3): the wrapped plant's NARX
weights and how narx-sqp picks them, plant parameters as an env keyword dict (the command
lines' way to name the wrapped plant), linear-qp's linearisation of the wrapped plant, and the
experiment driver ``eye_gym.experiments.wrapped`` on a 2-saccade subset."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import torque_rounding

from eye_gym import rotations as rot
from eye_gym.envs import BioEyeEnv
from eye_gym.models import linear as LIN
from eye_gym.models.narx import (
    DEFAULT_WEIGHTS,
    SHIPPED_WEIGHTS,
    default_weights,
    load_narx,
    stored_plant_digest,
)
from eye_gym.models.narx_data import DIFFERENTIALS_RAD, DataConfig, generate
from eye_gym.models.narx_train import evaluate
from eye_gym.params import DEFAULT_PARAMS, PlantParams
from eye_gym.plant import EyePlant

torch.set_num_threads(1)

WRAPPED = PlantParams(cable_path="wrapped")


def test_shipped_narx_weights_are_chosen_by_plant_digest():
    """Each plant's shipped weights load on it and on no other plant; without a path
    load_narx (and so narx-sqp) takes the weights of the plant asked for."""
    assert stored_plant_digest(SHIPPED_WEIGHTS["wrapped"]) == WRAPPED.digest()
    assert stored_plant_digest(DEFAULT_WEIGHTS) == DEFAULT_PARAMS.digest()
    assert default_weights(WRAPPED) == SHIPPED_WEIGHTS["wrapped"]
    assert default_weights(None) == default_weights(DEFAULT_PARAMS) == DEFAULT_WEIGHTS
    assert load_narx(plant_params=WRAPPED).meta["plant_digest"] == WRAPPED.digest()
    assert load_narx().meta["plant_digest"] == DEFAULT_PARAMS.digest()
    for path, params in ((SHIPPED_WEIGHTS["wrapped"], DEFAULT_PARAMS),
                         (DEFAULT_WEIGHTS, WRAPPED)):
        with pytest.raises(ValueError, match=f"were trained on plant parameters "
                                             f"{stored_plant_digest(path)}, not on these "
                                             f"\\({params.digest()}\\)"):
            load_narx(path, plant_params=params)
    # a plant no shipped weights were trained on: refused, naming what is shipped
    other = WRAPPED.replace(cable_k=21.0)
    assert default_weights(other) == DEFAULT_WEIGHTS
    with pytest.raises(ValueError, match=f"the shipped weights cover straight "
                                         f"\\({DEFAULT_PARAMS.digest()}\\), wrapped "
                                         f"\\({WRAPPED.digest()}\\)"):
        load_narx(plant_params=other)
    meta = load_narx(plant_params=WRAPPED).meta
    assert meta["cable_path"] == "wrapped"
    assert meta["data"]["config"]["differential_rad"] == list(DIFFERENTIALS_RAD["wrapped"])
    assert meta["command"].startswith("python -m eye_gym.models.narx_train --cable-path wrapped")
    assert SHIPPED_WEIGHTS["wrapped"].stat().st_size < 100_000  # 67,852 bytes


def test_narx_sqp_picks_the_weights_of_the_env_plant():
    """narx-sqp (no weights given) plans with the wrapped weights on the wrapped plant and the
    straight ones on the straight plant, switching when the env's plant changes."""
    from eye_gym.agents.narx_sqp import NarxSQPPolicy

    pol = NarxSQPPolicy()
    for params, path in ((WRAPPED, SHIPPED_WEIGHTS["wrapped"]), (None, DEFAULT_WEIGHTS),
                         (WRAPPED, SHIPPED_WEIGHTS["wrapped"])):
        model = pol.model_for(BioEyeEnv(plant_params=params))
        ref = load_narx(path, check_plant=False)
        for k, v in ref.state_dict().items():
            torch.testing.assert_close(model.state_dict()[k], v, rtol=0, atol=0)  # same file


def test_wrapped_narx_predicts_unseen_wrapped_data():
    """The shipped wrapped weights on wrapped-plant data of another seed than their training
    data's: as accurate as the straight weights on straight data (tests/test_narx.py)."""
    data = generate(DataConfig(n_sequences=2, sequence_ms=15_000, seed=12345,
                               differential_rad=DIFFERENTIALS_RAD["wrapped"]), EyePlant(WRAPPED))
    assert data.meta["plant_digest"] == WRAPPED.digest()
    ev = evaluate(load_narx(plant_params=WRAPPED), data, "test")
    # 1 - R^2 within 3x of the values measured (rounded up); the straight weights on
    # straight data: tests/test_narx.py::UNEXPLAINED
    for c, m in dict(r_x=6.7e-3, r_y=1.3e-3, r_z=1.9e-3, w_x=1.5e-2, w_y=4.2e-3,
                     w_z=5.4e-3).items():
        assert 1.0 - ev["onestep"]["r2_increment"][c] < 3.0 * m, c
    for c, m in dict(r_x=2.2e-3, r_y=3.7e-4, r_z=8.4e-4, w_x=1.9e-2, w_y=3.0e-3,
                     w_z=3.4e-3).items():
        assert 1.0 - ev["free_run"]["300ms"]["r2"][c] < 3.0 * m, c
    assert ev["free_run"]["300ms"]["final_abs_err_deg_median"] < 2.2  # measured 0.71 deg


def test_wrapped_data_cover_the_straight_datas_range():
    """With the straight plant's command ranges the wrapped eye stays within about 20 deg
    horizontally (it needs about 3x the MR-LR differential for the same gaze); the wrapped
    ranges of DIFFERENTIALS_RAD bring its coverage to the straight data's."""
    from eye_gym.models.narx_data import coverage_deg

    cfg = {"n_sequences": 2, "sequence_ms": 30_000, "seed": 3}
    plant = EyePlant(WRAPPED)
    narrow = coverage_deg(generate(DataConfig(**cfg), plant))
    wide = coverage_deg(generate(DataConfig(**cfg, differential_rad=DIFFERENTIALS_RAD["wrapped"]),
                                 plant))
    straight = coverage_deg(generate(DataConfig(**cfg), EyePlant()))
    h = [c["horizontal_z"][2] - c["horizontal_z"][1] for c in (narrow, wide, straight)]
    # 1st-99th percentile spans, measured 41, 89 and 103 deg
    assert h[0] < 0.5 * h[2] and h[1] > 0.75 * h[2], h
    with pytest.raises(ValueError, match=r"differential_rad must be 3 finite values >= 0"):
        DataConfig(differential_rad=(0.5, -1.0, 1.0))


def test_plant_params_as_an_env_keyword_dict():
    """BioEye-v0 takes plant_params as a dict of PlantParams fields, the way a command line's
    --env-kwargs (a Python literal, one rule for train.py and evaluate.py) names the wrapped
    plant; the batched env, the conditions and the recorded digest see the same plant."""
    import gymnasium as gym

    from eye_gym.agents.rl.conditions import env_conditions
    from eye_gym.cli.args import UsageError, parse_kwargs

    kw = parse_kwargs(["plant_params:{'cable_path': 'wrapped'}"])
    assert kw == {"plant_params": {"cable_path": "wrapped"}}
    env = BioEyeEnv(**kw)
    assert env.plant.params == WRAPPED and env.plant.params.digest() == WRAPPED.digest()
    assert env_conditions(env)["plant"] == WRAPPED.digest() != DEFAULT_PARAMS.digest()
    venv = gym.make_vec("BioEye-v0", num_envs=2, vectorization_mode="vector_entry_point", **kw)
    assert venv.unwrapped.plant.params == WRAPPED
    venv.close()
    # the same trajectory as a PlantParams object gives
    a = BioEyeEnv(plant_params=WRAPPED)
    b = BioEyeEnv(**kw)
    for e in (a, b):
        e.reset(seed=0, options={"goal": (20.0, 5.0)})
    act = np.full(6, 0.3, np.float32)
    np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])  # the same code: exact
    assert BioEyeEnv(plant_params={}).plant.params == DEFAULT_PARAMS
    with pytest.raises(TypeError, match=r"plant_params: PlantParams has no field\(s\) "
                                        r"\['cable'\]; allowed: inertia, damping"):
        BioEyeEnv(plant_params={"cable": "wrapped"})
    with pytest.raises(ValueError, match=r"plant_params: PlantParams.cable_path must be one of "
                                         r"\('straight', 'wrapped'\), got 'curved'"):
        BioEyeEnv(plant_params={"cable_path": "curved"})
    with pytest.raises(TypeError, match="plant_params must be a PlantParams, a dict of its "
                                        "fields or None, got str"):
        BioEyeEnv(plant_params="wrapped")
    with pytest.raises(UsageError, match=r"argument --env-kwargs: plant_params: PlantParams "
                                         r"has no field\(s\) \['cable'\]"):
        parse_kwargs(["plant_params:{'cable': 'wrapped'}"])
    with pytest.raises(TypeError, match="needs a mapping of field names to values, got list"):
        PlantParams.from_dict([("cable_path", "wrapped")])


@pytest.mark.parametrize("seed", [0, 1])
def test_linearisation_of_the_wrapped_plant_at_random_orientations(seed: int):
    """linear-qp's analytic Jacobians of the wrapped plant (closed forms of the wrapped path
    geometry) against central differences of the compiled plant at random orientations in
    Listing's plane within 35 deg, where different cables wrap."""
    plant = EyePlant(WRAPPED)
    rng = np.random.default_rng(seed)
    wraps = set()
    for az, el in rng.uniform(-35.0, 35.0, (6, 2)):
        q = rot.listing_quat(az, el)
        u = plant.pretension(q)
        A1, B1, _ = LIN.continuous_matrices(plant, q, u, "analytic")
        A2, B2, _ = LIN.continuous_matrices(plant, q, u, "fd")
        # central differences (eps = 1e-6) of I^-1 tau, bounded as the straight plant's
        # (tests/test_linear.py): a torque's rounding over the smallest inertia, over 2 eps,
        # twice, plus the ~1e-12 truncation; measured maxima 1.7e-10 (A), 2.9e-10 (B)
        acc = torque_rounding(WRAPPED, plant.tension(q, u)) / WRAPPED.inertia.min()
        assert np.abs(A1 - A2).max() / np.abs(A2).max() < acc / 1e-6 / np.abs(A2).max() + 1e-11
        assert np.abs(B1 - B2).max() / np.abs(B2).max() < acc / 1e-6 / np.abs(B2).max() + 1e-11
        wraps.add(tuple(plant.cable_paths(q)[3] > 0.0))
    assert len(wraps) > 1  # measured 5 different sets of wrapping cables per seed


# --- the experiment driver ----------------------------------------------------------------------

def test_wrapped_experiment_driver_on_two_saccades(tmp_path, monkeypatch):
    """The driver on 2 paper saccades from primary, both plants, linear-qp and narx-sqp, with
    linear-qp standing in for the slow plant-sqp reference: its records are run_set's for the
    same policies (narx-sqp with each plant's shipped weights), the gaps and the claim rows are
    the analysis suite's numbers, and the report and tables are written."""
    from eye_gym.agents import registry
    from eye_gym.agents.linear_qp import LinearQPPolicy
    from eye_gym.agents.narx_sqp import NarxSQPPolicy
    from eye_gym.analysis.stats import relative_gap
    from eye_gym.experiments import wrapped as W
    from eye_gym.runner import run_set

    monkeypatch.setitem(registry.POLICIES, "plant-sqp", registry.PolicySpec(
        "plant-sqp", "eye_gym.agents.linear_qp", "LinearQPPolicy", "optimal-control",
        "stand-in reference (linear-qp)"))
    sets = W.study_sets(("paper",), ("R5", "RU11.3"))
    s = W.run(tmp_path / "out", sets=sets, sequences=("zero",),
              controllers=("linear-qp", "narx-sqp", "plant-sqp"), records=tmp_path / "rec",
              table_one=False, say=lambda _: None)
    assert set(s["results"]) == {(p, n, "paper", "zero") for p in ("straight", "wrapped")
                                 for n in ("linear-qp", "narx-sqp", "plant-sqp", W.FD_CHECK)}
    for plant in ("straight", "wrapped"):  # the linearisation by central differences
        J = np.array([r.J for r in s["results"][(plant, "linear-qp", "paper", "zero")]])
        J_fd = np.array([r.J for r in s["results"][(plant, W.FD_CHECK, "paper", "zero")]])
        # central differences' truncation and rounding; measured <= 3.3e-9 (fd_check.csv)
        assert np.abs(J_fd - J).max() < 1e-7
    for plant, params in (("straight", None), ("wrapped", WRAPPED)):
        env = BioEyeEnv(plant_params=params)
        for name, pol in (("linear-qp", LinearQPPolicy()),
                          ("narx-sqp", NarxSQPPolicy(weights=SHIPPED_WEIGHTS[plant]))):
            ref = run_set(env, pol, sets[0], "zero", progress=False)
            got = s["results"][(plant, name, "paper", "zero")]
            assert [r.J for r in got] == [r.J for r in ref]  # the same code: exact
            np.testing.assert_array_equal(got[-1].commands, ref[-1].commands)
            assert got[0].fingerprint["plant_digest"] == (params or DEFAULT_PARAMS).digest()
    gaps = {(r["plant"], r["policy"], r["reference"]): r for r in s["gaps"]}
    # the stand-in reference is linear-qp itself: a gap of exactly 0 on both plants
    assert gaps[("wrapped", "linear-qp", "plant-sqp")]["gap_of_means"] == 0.0
    (c,) = s["claim"]
    for plant in ("straight", "wrapped"):
        J = [r.J for r in s["results"][(plant, "narx-sqp", "paper", "zero")]]
        Jr = [r.J for r in s["results"][(plant, "plant-sqp", "paper", "zero")]]
        assert c[f"narx_sqp_gap_{plant}"] == gaps[(plant, "narx-sqp", "plant-sqp")][
            "gap_of_means"] == float(relative_gap(np.array(J), np.array(Jr)))
    assert c["narx_sqp_growth"] == c["narx_sqp_gap_wrapped"] - c["narx_sqp_gap_straight"]
    assert c["linear_qp_growth"] == 0.0 and c["difference"] == c["narx_sqp_growth"]
    assert c["n"] == 2 and c["group"] == "paper/zero"
    # the plants: each pretension holds its plant still at primary (zero elastic torque)
    for p in s["plants"]:
        plant = EyePlant(W.plant_params(p["plant"]))
        q0, u0 = np.array([1.0, 0, 0, 0]), np.array(p["pretension_rad"])
        tau = plant.elastic_torque(q0, u0)
        # an equilibrium's residual (conftest.torque_rounding, 3.6e-14 N m); measured
        # 6.2e-17 (straight) and 6.6e-16 N m (wrapped)
        assert np.abs(tau).max() < torque_rounding(plant.params, plant.tension(q0, u0))
        np.testing.assert_array_equal(p["tension_N"], plant.tension(q0, u0))
    wrapped = next(p for p in s["plants"] if p["plant"] == "wrapped")
    assert "LR" in wrapped["wrapping_at_primary"]
    assert {n["plant"]: n["plant_digest"] for n in s["narx"]} == {
        "straight": DEFAULT_PARAMS.digest(), "wrapped": WRAPPED.digest()}
    text = (tmp_path / "out" / "report.md").read_text()
    assert "| narx-sqp | wrapped |" in text and "## The Conclusion's claim" in text
    for f in ("summary.json", "table.csv", "gaps.csv", "claim.csv", "model_error.csv"):
        assert (tmp_path / "out" / f).is_file(), f
    # a second run reuses every record (matching fingerprints) and gives the same numbers
    s2 = W.run(None, sets=sets, sequences=("zero",), controllers=("linear-qp", "narx-sqp",
                                                                   "plant-sqp"),
               records=tmp_path / "rec", reuse=True, table_one=False, say=lambda _: None)
    assert s2["claim"] == s["claim"]
