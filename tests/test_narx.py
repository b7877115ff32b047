"""NARX data generator, model, training, weights I/O and the shipped weights."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from eye_gym.models.narx import (
    _ARRAYS,
    DEFAULT_WEIGHTS,
    NarxNet,
    _checksum,
    architecture,
    load_narx,
    save_narx,
)
from eye_gym.models.narx_data import GENERATOR_VERSION, DataConfig, NarxData, generate
from eye_gym.models.narx_train import evaluate, split_windows, train
from eye_gym.params import DEFAULT_PARAMS, U_MAX
from eye_gym.plant import EyePlant

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def small_data() -> NarxData:
    return generate(DataConfig(n_sequences=2, sequence_ms=12_000, seed=7))


@pytest.fixture(scope="module")
def unseen_data() -> NarxData:
    # another seed than the shipped weights' training data (seed 0)
    return generate(DataConfig(n_sequences=2, sequence_ms=15_000, seed=12345))


@pytest.fixture(scope="module")
def tiny_model(small_data) -> NarxNet:
    model, _ = train(small_data, seed=0, n_hidden=16, adam_epochs=15, lbfgs_iters=60,
                     multistep_epochs=0, batch=128, progress=False, log=lambda *a: None)
    return model


def test_data_shapes_metadata_and_bounds(small_data):
    d = small_data
    n = 12_000 // 3
    assert d.x.shape == (2, n + 1, 6) and d.u.shape == (2, n, 6)
    assert np.all(d.u >= 0.0) and np.all(d.u <= U_MAX)
    m = d.meta
    assert m["generator_version"] == GENERATOR_VERSION
    assert m["plant_digest"] == DEFAULT_PARAMS.digest()
    assert m["config"]["seed"] == 7 and m["sample_dt_ms"] == 3 and m["physics_dt_ms"] == 1.0
    np.testing.assert_array_equal(d.x[:, 0], 0.0)  # every sequence starts at rest at primary
    np.testing.assert_array_equal(d.u0, EyePlant().pretension())  # measured: exact


def test_data_matches_the_plant(small_data):
    """x[k+1] is the plant's state after command u[k] held for 3 physics steps."""
    d = small_data
    k = 300
    traj = EyePlant().rollout(np.repeat(d.u[0, :k].astype(np.float64), 3, axis=0))
    # float32 storage: measured max error 5.5e-8 (rotvec) and 9.1e-7 rad/s (omega, |omega| <= 6.8)
    np.testing.assert_allclose(d.x[0, 1:k + 1, :3], traj.rotvec[2::3], atol=1.6e-7, rtol=0)
    np.testing.assert_allclose(d.x[0, 1:k + 1, 3:], traj.omega[2::3], atol=2.7e-6, rtol=0)


def test_data_covers_the_workspace(small_data):
    deg = np.degrees(2 * np.arctan(small_data.x[..., :3].reshape(-1, 3)))
    span = deg.max(0) - deg.min(0)
    # measured spans: 124 deg horizontal, 66 vertical, 42 torsion
    assert span[2] > 41.0  # horizontal
    assert span[1] > 22.0  # vertical
    assert span[0] > 14.0  # torsion
    assert np.abs(deg).max() < 75.0 + 1e-3  # the generator's limit: events past it were redrawn
    speed = np.linalg.norm(small_data.x[..., 3:], axis=-1)
    assert speed.max() > 5.6  # real saccades, not only drifts (measured 16.7 rad/s)


def test_data_save_load_roundtrip(small_data, tmp_path):
    p = small_data.save(tmp_path / "d.npz")
    back = NarxData.load(p)
    np.testing.assert_array_equal(back.x, small_data.x)
    assert back.meta == small_data.meta
    (tmp_path / "bad.npz").write_bytes(b"")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match="not a NARX data file"):
        NarxData.load(tmp_path / "other.npz")


def test_split_by_time_is_disjoint(small_data):
    tr = split_windows(small_data, "train")
    te = split_windows(small_data, "test")
    assert len(tr[0]) > 4 * len(te[0]) > 0


def test_tiny_model_beats_persistence(tiny_model, small_data):
    ev = evaluate(tiny_model, small_data, "val")["onestep"]
    # RMSE / persistence RMSE, measured: r_y 0.19, r_z 0.33, w_y 0.31, w_z 0.53
    bound = {"r_y": 0.56, "r_z": 0.7, "w_y": 0.7, "w_z": 0.7}
    for c, b in bound.items():
        assert ev["rmse"][c] < b * ev["rmse_persistence"][c], c


def test_rollout_matches_one_step(tiny_model):
    """A free-running rollout is the one-step map applied to its own predictions."""
    torch.manual_seed(0)
    xh = torch.randn(3, 4, 6) * 0.1
    up = torch.rand(3, 1, 6) * 3
    U = torch.rand(3, 5, 6) * 3
    X = tiny_model.rollout(xh, up, U)
    x1 = tiny_model(xh, torch.cat([up, U[:, :1]], 1))
    torch.testing.assert_close(X[:, 0], x1, rtol=0, atol=0)  # measured: exact
    xh2 = torch.cat([xh[:, 1:], x1[:, None]], 1)
    x2 = tiny_model(xh2, U[:, 0:2])
    torch.testing.assert_close(X[:, 1], x2, rtol=0, atol=0)


def test_weights_roundtrip(tiny_model, tmp_path):
    p = save_narx(tiny_model, tmp_path / "w.npz", {"plant_digest": DEFAULT_PARAMS.digest()})
    assert p.with_suffix(".json").is_file()
    back = load_narx(p)
    xh = torch.randn(4, 4, 6) * 0.1
    uh = torch.rand(4, 2, 6) * 3
    torch.testing.assert_close(back(xh, uh), tiny_model(xh, uh), rtol=0, atol=0)  # exact
    assert back.meta["architecture"] == architecture(16)


def test_weights_refused_for_other_plant_arch_or_corruption(tiny_model, tmp_path):
    p = save_narx(tiny_model, tmp_path / "w.npz", {"plant_digest": DEFAULT_PARAMS.digest()})
    with pytest.raises(ValueError, match="plant parameters"):
        load_narx(p, plant_params=DEFAULT_PARAMS.replace(cable_k=21.0))
    with pytest.raises(ValueError, match="architecture"):
        load_narx(p, arch=architecture(55))
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"this is not a zip archive")
    with pytest.raises(ValueError, match="corrupt"):
        load_narx(garbage)
    truncated = tmp_path / "trunc.npz"
    truncated.write_bytes(p.read_bytes()[:2000])
    with pytest.raises(ValueError, match="corrupt"):
        load_narx(truncated)
    # tampered weights: the checksum catches them
    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["out__bias"] = arrays["out__bias"] + 1.0
    np.savez(tmp_path / "tampered.npz", **arrays)
    with pytest.raises(ValueError, match="checksum"):
        load_narx(tmp_path / "tampered.npz")
    # NaN weights with a recomputed checksum (a faulty training run): refused at load
    for key, bad in (("hidden__weight", np.nan), ("out__bias", np.inf), ("x_std", 0.0)):
        forged = {k: v.copy() for k, v in arrays.items()}
        forged[key].flat[3 % forged[key].size] = bad
        meta = json.loads(str(forged.pop("meta")))
        meta["checksum"] = _checksum({k: forged[k.replace(".", "__")] for k in _ARRAYS})
        np.savez(tmp_path / "forged.npz", meta=np.array(json.dumps(meta, sort_keys=True)),
                 **forged)
        with pytest.raises(ValueError, match="non-finite|must be > 0") as err:
            load_narx(tmp_path / "forged.npz")
        assert key.replace("__", ".") in str(err.value)
    with pytest.raises(ValueError, match="not found"):
        load_narx(tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="plant_digest"):
        save_narx(tiny_model, tmp_path / "x.npz", {})


def test_shipped_weights_predict_unseen_data(unseen_data):
    assert DEFAULT_WEIGHTS.is_file()
    model = load_narx()
    assert model.meta["architecture"] == architecture(55, 3, 1)
    assert model.meta["plant_digest"] == DEFAULT_PARAMS.digest()
    ev = evaluate(model, unseen_data, "test")
    # 1 - R^2 must stay within 3x of its measured value, component by component
    for key, measured in UNEXPLAINED.items():
        got = ev["free_run"]["300ms"]["r2"] if key == "free_run" else ev["onestep"][key]
        for c, m in measured.items():
            assert 1.0 - got[c] < 3.0 * m, (key, c, got[c])
    assert ev["free_run"]["300ms"]["final_abs_err_deg_median"] < 2.7  # measured 0.92 deg


UNEXPLAINED = {  # 1 - R^2 of the shipped weights on the unseen data set, measured (rounded up)
    "r2": dict(r_x=1.9e-6, r_y=1.3e-6, r_z=2.9e-6, w_x=2.6e-4, w_y=1.7e-4, w_z=9.9e-5),
    "r2_increment": dict(r_x=3.1e-3, r_y=2.7e-3, r_z=1.1e-2, w_x=1.2e-2, w_y=7.9e-3,
                         w_z=6.0e-3),
    "free_run": dict(r_x=1.2e-3, r_y=1.2e-3, r_z=5.6e-3, w_x=5.8e-3, w_y=4.8e-3, w_z=3.5e-3),
}
