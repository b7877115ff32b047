"""System identification (eye_gym.sysid): the parameter Jacobian of the adjoint, recovery of
hidden perturbed plants from noisy recordings, and the recording format."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import rollout_rounding

from eye_gym import rotations as rot
from eye_gym import sysid
from eye_gym.params import DEFAULT_PARAMS
from eye_gym.plant import EyePlant
from eye_gym.plant import kernels as K
from eye_gym.plant.adjoint import N_PARAM_SLOTS, param_vjp, rollout_jacobian

NOISE_DEG = 0.03
"""Measurement noise of the synthetic recordings: the std (deg) of each component of the
error rotation (the error angle's rms is sqrt(3) x this, 0.052 deg)."""

HIDDEN = {
    "A": {"inertia": (1.20, 0.85, 1.10), "damping": (0.80, 1.15, 1.05), "cable_k": 1.20,
          "spindle_radius": 0.90, "deadzone_omega": 1.20, "deadzone_torque": 0.85},
    "B": {"inertia": (0.78, 1.22, 0.90), "damping": (1.25, 0.82, 1.10), "cable_k": 0.80,
          "spindle_radius": 1.15, "deadzone_omega": 0.80, "deadzone_torque": 1.25},
}
"""Hidden plants: every fitted field of the nominal plant times these factors (up to 25 %)."""


def hidden_plant(name: str):
    f = HIDDEN[name]
    return DEFAULT_PARAMS.replace(**{k: getattr(DEFAULT_PARAMS, k) * np.asarray(v)
                                     for k, v in f.items()})


def _moving_case(n_steps: int = 120, cable_path: str = "straight"):
    """A perturbed plant (dead zone on) on a moving trajectory with changing commands, away
    from the dead zone and from slack-cable kinks (where the derivatives are one-sided)."""
    p = hidden_plant("A").replace(cable_path=cable_path)
    plant = EyePlant(p)
    u0 = plant.pretension()
    rng = np.random.default_rng(3)
    U = np.repeat(u0 + rng.normal(0.0, 0.15, (n_steps // 10, 6)), 10, axis=0)
    s0 = K.initial_state(rot.rotvec_to_quat(np.array([0.02, -0.05, 0.08])), (0.3, -0.8, 1.1))
    return plant, s0, np.ascontiguousarray(np.clip(U, 0.0, 3.0))


@pytest.mark.parametrize("cable_path", ["straight", "wrapped"])
def test_rollout_jacobian_matches_central_differences(cable_path):
    plant, s0, U = _moving_case(cable_path=cable_path)
    Y, S = rollout_jacobian(plant.P, plant.substeps, s0, U)
    # the forward pass is the plant's own rollout
    q, w = np.empty((len(U), 4)), np.empty((len(U), 3))
    K.rollout_kernel(plant.P, plant.integ_id, plant.substeps, s0.copy(), U, q, w,
                     np.empty((len(U), 6)))
    # two compilations of the same RK4 steps: rounding of 120 steps; measured 2.2e-16 (q),
    # 1.3e-15 rad/s (omega, up to 1.5 rad/s)
    assert np.abs(Y[1:, :4] - q).max() <= rollout_rounding(len(U))
    assert np.abs(Y[1:, 4:] - w).max() <= rollout_rounding(len(U), np.abs(w).max())
    worst = 0.0
    for c in range(N_PARAM_SLOTS + 7):
        P1, P2, a, b = plant.P.copy(), plant.P.copy(), s0.copy(), s0.copy()
        if c < N_PARAM_SLOTS:
            h = 1e-6 * abs(plant.P[c])
            P1[c] += h
            P2[c] -= h
        else:
            h = 1e-6
            a[c - N_PARAM_SLOTS] += h
            b[c - N_PARAM_SLOTS] -= h
        fd = (rollout_jacobian(P1, 1, a, U)[0] - rollout_jacobian(P2, 1, b, U)[0]) / (2 * h)
        col = S[:, :, c]
        worst = max(worst, np.abs(col - fd).max() / np.abs(fd).max())
    # a central difference at a relative step of 1e-6 has truncation ~1e-12 and rounding of
    # ~(the states' rounding, rollout_rounding(120) ~ 2e-13) / 2e-6 ~ 1e-7 relative to a
    # column's largest entry (the inertia's columns, whose step is 5e-10 absolute, are the
    # worst); measured 1.1e-7 (straight), 9.4e-8 (wrapped)
    assert worst <= 1e-6


def test_param_vjp_is_the_contracted_jacobian():
    plant, s0, U = _moving_case()
    _, S = rollout_jacobian(plant.P, plant.substeps, s0, U)
    C = np.random.default_rng(5).normal(size=(len(U) + 1, 7))
    g0, gP = param_vjp(plant.P, plant.substeps, s0, U, C)
    ref = np.einsum("ni,nic->c", C, S)
    got = np.concatenate([gP, g0])
    # the same products summed in another order: a few ulps of the largest term times the
    # 121 x 7 terms; measured 4.1e-16 relative
    scale = np.abs(np.einsum("ni,nic->nc", np.abs(C), np.abs(S))).sum(axis=0)
    assert np.all(np.abs(got - ref) <= 1e-12 * scale)


def test_rescaled_plant_moves_identically():
    """The scale that orientation data leave free: I, D, k and tau_dz times one factor."""
    p = hidden_plant("B")
    U = sysid.excitation_commands(3000, seed=4, params=p)
    a = EyePlant(p).rollout(U)
    b = EyePlant(sysid.rescale(p, 1.37)).rollout(U)
    # the same steps with every torque and inertia x 1.37: rounding of 3000 steps
    # (8 eps x 3000 ~ 5e-12 rad); measured 4.4e-15 deg
    assert rot.quat_angle_deg(a.quat, b.quat).max() <= math.degrees(8 * 2.2e-16 * 3000)
    ia, ib = sysid.identifiable(p), sysid.identifiable(sysid.rescale(p, 1.37))
    for k in ia:
        np.testing.assert_allclose(ib[k], ia[k], rtol=1e-14)


def test_excitation_stays_in_range_on_a_perturbed_plant():
    """The excitation is checked on the nominal plant and on spindles +-25 %: on a plant with
    larger spindles (and a stiffer cable), the nominal check alone let the co-contraction
    make the straight-cable eye unstable."""
    P = DEFAULT_PARAMS
    p = P.replace(inertia=P.inertia * [0.764, 0.812, 1.085], cable_k=P.cable_k * 1.249,
                  damping=P.damping * [1.074, 1.058, 0.942],
                  spindle_radius=P.spindle_radius * 1.24)
    U = sysid.excitation_commands(8000, seed=1)
    primary = np.array([1.0, 0.0, 0.0, 0.0])
    # within the 25 deg it was checked to on nearby plants; measured 24.0 (the nominal plant
    # 15.4); with the nominal check alone (margin=0) 164 deg
    assert rot.quat_angle_deg(EyePlant(p).rollout(U).quat, primary).max() <= 25.0
    U0 = sysid.excitation_commands(8000, seed=1, margin=0.0)
    assert rot.quat_angle_deg(EyePlant(P).rollout(U0).quat, primary).max() <= 25.0


@pytest.fixture(scope="module", params=sorted(HIDDEN))
def fitted(request):
    """A fit from the nominal plant to 8 s of excitation played on a hidden plant."""
    true = hidden_plant(request.param)
    U = sysid.excitation_commands(8000, seed=1)
    rec = sysid.simulate_recording(true, U, NOISE_DEG, seed=2)
    return true, sysid.fit_plant(rec, DEFAULT_PARAMS, segment_ms=300.0)


def test_fit_recovers_the_identifiable_combinations(fitted):
    true, res = fitted
    assert res.anchor == "cable_k"  # the scale: k held at its initial (nominal) value
    assert res.params.cable_k == DEFAULT_PARAMS.cable_k
    want, got = sysid.identifiable(true), res.identifiable
    for k in want:
        rel = np.abs(np.asarray(got[k]) / np.asarray(want[k]) - 1.0)
        # the 2 %; measured (A, B): I/k 0.19 %, 0.54 %; D/k 0.06 %, 0.06 %;
        # r 0.002 %, 0.04 %; tau_dz/k 0.12 %, 0.03 %; omega_dz 0.36 %, 0.39 %
        assert rel.max() <= 0.02, (k, got[k], want[k])
    # the fitted model explains the data to the noise: sqrt(3) x 0.03 deg = 0.052 deg;
    # measured 0.0518, 0.0518
    assert res.rms_deg <= 1.05 * math.sqrt(3) * NOISE_DEG
    # rescaled to the true scale, the fit is the hidden plant's fields themselves
    c = true.cable_k / res.params.cable_k
    q = sysid.rescale(res.params, c)
    np.testing.assert_allclose(q.inertia, true.inertia, rtol=0.02)
    np.testing.assert_allclose(q.damping, true.damping, rtol=0.02)


def test_fitted_plant_free_runs_on_fresh_commands(fitted):
    """Commands not used in the fit (another seed), from rest: every 300-ms window of a 3-s
    free run within 0.1 deg of the hidden plant (the issue's target)."""
    true, res = fitted
    U = sysid.excitation_commands(3000, seed=99)
    err = sysid.free_run_error_deg(true, res.params, U)
    assert err.max() <= 0.1  # measured 0.0052 (A), 0.021 (B) deg
    # and the nominal plant is far off: the test can fail
    assert sysid.free_run_error_deg(true, DEFAULT_PARAMS, U).max() > 1.0  # measured 2.3, 5.5


def test_fit_of_a_plant_without_dead_zone_is_fast_and_exact():
    """Without measurement noise the smooth fit converges to the plant itself."""
    true = hidden_plant("A").replace(deadzone=False)
    rec = sysid.simulate_recording(true, sysid.excitation_commands(2000, seed=7), 0.0)
    res = sysid.fit_plant(rec, DEFAULT_PARAMS.replace(deadzone=False),
                          ("inertia", "damping", "cable_k", "spindle_radius"), segment_ms=300)
    want, got = sysid.identifiable(true), res.identifiable
    for k in ("inertia/cable_k", "damping/cable_k", "spindle_radius"):
        # Gauss-Newton stops at a relative cost drop of 1e-8 (steps < 1e-4 in log):
        # on exact data it lands on the plant; measured 2.2e-15
        np.testing.assert_allclose(got[k], want[k], rtol=1e-6)


# --- the recording format ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def recording():
    U = sysid.excitation_commands(400, seed=11)
    rec = sysid.simulate_recording(hidden_plant("A"), U, NOISE_DEG, seed=12)
    q = rec.quat.copy()
    q[5] = np.nan  # a dropped sample
    return sysid.Recording(rec.commands, q, dt=rec.dt, source="test")


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_recording_round_trip(tmp_path, recording, suffix):
    path = sysid.save_recording(tmp_path / f"rec{suffix}", recording)
    back = sysid.load_recording(path)
    assert back.source == str(path)
    np.testing.assert_array_equal(back.commands, recording.commands)  # %.17g: exact
    np.testing.assert_array_equal(back.observed, recording.observed)
    # renormalised on load: a few ulps; measured 1.1e-16
    np.testing.assert_allclose(back.quat[back.observed], recording.quat[recording.observed],
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(back.time, recording.time, rtol=0, atol=1e-15)


def _write_csv(path, names, rows):
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        for r in rows:
            f.write(",".join(repr(float(x)) for x in r) + "\n")
    return path


@pytest.mark.parametrize("time_col", ["time_s", "time_ms"])
@pytest.mark.parametrize("orient", ["quat", "rotvec"])
def test_csv_variants_read_alike(tmp_path, recording, time_col, orient):
    """ms or s, quaternion or rotation vector, extra columns in any order."""
    t = recording.time * (1e3 if time_col == "time_ms" else 1.0)
    if orient == "quat":
        o, names = recording.quat, sysid.QUAT_COLUMNS
    else:
        o = np.full((len(recording), 3), np.nan)
        seen = recording.observed
        o[seen] = rot.quat_to_rotvec(recording.quat[seen])
        names = sysid.ROTVEC_COLUMNS
    cols = [*names, "motor_current", time_col, *sysid.COMMAND_COLUMNS[::-1]]
    data = np.column_stack([o, np.zeros(len(t)), t, recording.commands[:, ::-1]])
    back = sysid.load_recording(_write_csv(tmp_path / "log.csv", cols, data))
    np.testing.assert_array_equal(back.commands, recording.commands)
    np.testing.assert_array_equal(back.observed, recording.observed)
    # the rotation vector's conversion: a few ulps; measured 2.2e-16
    q = back.quat[back.observed] * np.sign(back.quat[back.observed][:, :1])
    np.testing.assert_allclose(q, recording.quat[recording.observed], rtol=0, atol=1e-14)


def test_npz_variants(tmp_path, recording):
    path = tmp_path / "log.npz"
    r = rot.quat_to_rotvec(recording.quat[recording.observed])
    rv = np.full((len(recording), 3), np.nan)
    rv[recording.observed] = r
    np.savez(path, time_ms=recording.time * 1e3, u=recording.commands, r=rv)
    back = sysid.load_recording(path)
    np.testing.assert_array_equal(back.commands, recording.commands)
    np.testing.assert_array_equal(back.observed, recording.observed)


def test_slower_log_holds_each_command(tmp_path, recording):
    """A 2-ms log: each command held over two grid steps, every other orientation observed."""
    U, q = recording.commands[::2], recording.quat[::2]
    t = np.arange(len(U)) * 2e-3
    names = ("time_s", *sysid.COMMAND_COLUMNS, *sysid.QUAT_COLUMNS)
    back = sysid.load_recording(_write_csv(tmp_path / "slow.csv", names,
                                           np.column_stack([t, U, q])))
    assert len(back) == 2 * len(U)
    np.testing.assert_array_equal(back.commands[1::2], U)
    assert not back.observed[1::2].any()


def _bad(tmp_path, names, rows, name="bad.csv"):
    return _write_csv(tmp_path / name, names, rows)


def test_malformed_files_are_refused_with_the_file_and_the_fault(tmp_path, recording):
    names = ["time_s", *sysid.COMMAND_COLUMNS, *sysid.QUAT_COLUMNS]
    good = np.column_stack([recording.time, recording.commands, recording.quat])[:50]
    cases = []
    p = _bad(tmp_path, [n for n in names if n != "u_SR"], np.delete(good, 3, axis=1), "m.csv")
    cases.append((p, r"missing motor-angle columns \['u_SR'\]"))
    t = good.copy()
    t[20, 0] += 0.4e-3
    cases.append((_bad(tmp_path, names, t, "t.csv"), r"row 20 .* off the log's uniform grid"))
    t = good.copy()
    t[30, 0] = t[29, 0]
    cases.append((_bad(tmp_path, names, t, "inc.csv"), "strictly increasing; row 30"))
    t = good.copy()
    t[7, 3] = np.nan
    cases.append((_bad(tmp_path, names, t, "nan.csv"), "row 7 has a motor angle that is not"))
    t = good.copy()
    t[9, 8] = np.nan
    cases.append((_bad(tmp_path, names, t, "half.csv"), "row 9 is partly NaN"))
    t = good.copy()
    t[:, 1:7] = np.degrees(t[:, 1:7])
    cases.append((_bad(tmp_path, names, t, "deg.csv"), "are they in degrees"))
    t = good.copy()
    t[:, 0] *= 1e3
    cases.append((_bad(tmp_path, names, t, "ms.csv"), "is the column in ms"))
    cases.append((_bad(tmp_path, names[:-1], good[:, :-1], "q3.csv"),
                  "incomplete orientation columns"))
    (tmp_path / "x.txt").write_text("time_s\n0\n")
    cases.append((tmp_path / "x.txt", "unknown format '.txt'"))
    cases.append((tmp_path / "absent.csv", "no such file"))
    np.savez(tmp_path / "shape.npz", time_s=good[:, 0], u=good[:, 1:5])
    cases.append((tmp_path / "shape.npz", r"array 'u' must have shape \(N, 6\)"))
    for path, msg in cases:
        with pytest.raises(ValueError, match=msg) as e:
            sysid.load_recording(path)
        assert str(path) in str(e.value)


def test_fit_arguments_are_checked(recording):
    with pytest.raises(ValueError, match="fit must name one or more of"):
        sysid.fit_plant(recording, fit=("mass",))
    with pytest.raises(ValueError, match="anchor must be one of"):
        sysid.fit_plant(recording, anchor="radius")
    with pytest.raises(TypeError, match="initial must be a PlantParams"):
        sysid.fit_plant(recording, initial={"cable_k": 20.0})
    with pytest.raises(ValueError, match="initial.deadzone is False"):
        sysid.fit_plant(recording, DEFAULT_PARAMS.replace(deadzone=False))


def test_cli_simulate_then_fit(tmp_path, capsys):
    cmd = tmp_path / "cmd.csv"
    assert sysid.main(["excite", "--out", str(cmd), "--duration-s", "1", "--seed", "3"]) == 0
    rec = tmp_path / "rec.npz"
    assert sysid.main(["simulate", "--commands", str(cmd), "--out", str(rec)]) == 0
    out = tmp_path / "fit.json"
    assert sysid.main(["fit", str(rec), "--fit", "spindle_radius", "--quiet",
                       "--out", str(out)]) == 0
    assert "spindle_radius" in capsys.readouterr().out
    import json

    d = json.loads(out.read_text())
    # data from the nominal plant: r stays at its value up to the noise; measured 1e-4
    assert abs(d["params"]["spindle_radius"] / DEFAULT_PARAMS.spindle_radius - 1) < 2e-3
    assert sysid.main(["fit", str(tmp_path / "none.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("python -m eye_gym.sysid: error: recording")


def test_arrow_solve_is_the_dense_solve():
    """The Schur-complement solve of the normal equations (shared parameters + one 6 x 6 block
    per segment) against a dense solve of the same system."""
    rng = np.random.default_rng(0)
    ng, n_seg = 7, 12
    n = ng + 6 * n_seg
    J = rng.normal(size=(40 * n_seg, n))
    for i in range(n_seg):  # each segment's rows see the shared parameters and its own block
        rows = slice(40 * i, 40 * i + 40)
        keep = np.r_[np.arange(ng), ng + 6 * i + np.arange(6)]
        mask = np.ones(n, bool)
        mask[keep] = False
        J[rows, mask] = 0.0
    A = J.T @ J + np.eye(n)
    g = rng.normal(size=n)
    x, S = sysid._solve_arrow(A, g, ng)
    # both solve a well-conditioned system (cond 41): rounding ~1e2 eps; measured 4.2e-17
    np.testing.assert_allclose(x, np.linalg.solve(A, g), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.inv(S), np.linalg.inv(A)[:ng, :ng], rtol=0,
                               atol=1e-12)
