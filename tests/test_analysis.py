"""The analysis suite on synthetic trajectories with known answers, and the saccade sets."""

from __future__ import annotations

import numpy as np
import pytest

from eye_gym import rotations as rot
from eye_gym.analysis.listing import fit_listing_plane, torsion_table
from eye_gym.analysis.main_sequence import fit_duration, fit_peak_velocity, fit_vpk_d
from eye_gym.analysis.metrics import saccade_metrics
from eye_gym.analysis.pairing import pairing_by_direction, pulling_directions, pulse_step
from eye_gym.cost import CostParams, saccade_end
from eye_gym.saccade_sets import (
    DIRECTIONS_DEG,
    get_set,
    heldout_set,
    oculomotor_set,
    paper_set,
)

DT = 3.0


def fixed_axis_saccade(goal_azel, duration_ms=60.0, n_after=20, dt=DT):
    """A single-axis rotation from primary to the Listing goal with a minimum-jerk angle
    profile: its rotation vector moves on a straight line."""
    r_goal = rot.listing_rotvec(*goal_azel)
    axis = r_goal / np.linalg.norm(r_goal)
    theta_goal = 2 * np.arctan(np.linalg.norm(r_goal))
    n = int(duration_ms / dt) + n_after
    t = np.arange(1, n + 1) * dt
    s = np.clip(t / duration_ms, 0, 1)
    theta = theta_goal * (10 * s**3 - 15 * s**4 + 6 * s**5)
    theta_dot = theta_goal * (30 * s**2 - 60 * s**3 + 30 * s**4) / (duration_ms * 1e-3)
    quat = rot.axis_angle_to_quat(np.tile(axis, (n, 1)), theta)
    omega = theta_dot[:, None] * axis[None]  # fixed axis: the same in eye and head frame
    return quat, omega


def test_straight_oblique_saccade_known_answers():
    goal = (15.0, 10.0)
    quat, omega = fixed_axis_saccade(goal)
    m = saccade_metrics((1, 0, 0, 0), quat, omega, goal, DT, CostParams())
    assert m["oblique"]
    # measured values in the comments; "exact" = measured 0
    assert m["straightness"] == 1.0  # exact
    amp = float(rot.angle_between_deg(np.array([1.0, 0, 0]), rot.azel_to_gaze(*goal)))
    assert m["target_amplitude_deg"] == amp  # exact
    assert m["final_error_deg"] == pytest.approx(0.0, abs=1.1e-14)  # measured 3.6e-15 deg
    # the end sample is the cost module's rule
    T = saccade_end(np.linalg.norm(omega, axis=1), DT, CostParams())
    assert m["T"] == T and m["duration_ms"] == T * DT
    assert m["ended"]
    # symmetric profile: peak at mid-saccade
    assert m["accel_time_ms"] == 30.0  # exact
    assert m["peak_velocity_deg_s"] == np.degrees(np.max(np.linalg.norm(omega[:T], axis=1)))
    assert m["torsion_max_deg"] == 0.0  # exact
    # the 10% rule ends before the goal is reached: error small (measured 0.0208 deg)
    assert 0 < m["abs_error_deg"] < 0.062
    assert m["rel_error"] == m["abs_error_deg"] / amp  # exact


def test_straightness_sign_and_cardinal():
    # down-left: both components negative, still a straight saccade
    quat, omega = fixed_axis_saccade((-12.0, -12.0))
    m = saccade_metrics((1, 0, 0, 0), quat, omega, (-12.0, -12.0), DT)
    assert m["straightness"] == 1.0  # exact
    quat, omega = fixed_axis_saccade((20.0, 0.0))
    m = saccade_metrics((1, 0, 0, 0), quat, omega, (20.0, 0.0), DT)
    assert not m["oblique"] and np.isnan(m["straightness"])


def test_curved_saccade_has_low_straightness():
    # horizontal first, then vertical: component velocities do not overlap
    qa, wa = fixed_axis_saccade((15.0, 0.0), n_after=0)
    r1 = rot.listing_rotvec(15.0, 0.0)
    # second leg: rotate on from the first leg's end about the head-fixed y axis
    qb_rel, wb = fixed_axis_saccade((0.0, 15.0), n_after=20)
    qb = rot.quat_mul(qb_rel, rot.rotvec_to_quat(r1))
    quat = np.vstack([qa, qb])
    omega = np.vstack([wa, wb])
    goal = rot.gaze_to_azel(rot.gaze_direction(quat[-1]))
    m = saccade_metrics((1, 0, 0, 0), quat, omega, (float(goal[0]), float(goal[1])), DT,
                        CostParams(min_peak_speed=100.0))  # one end at the very end
    assert m["oblique"]
    assert m["straightness"] < -0.1  # measured -0.31


def test_listing_plane_fit_recovers_tilt_and_rotation():
    rng = np.random.default_rng(0)
    a, b, c = np.tan(np.radians(2.0)), -0.05, 0.001
    ry, rz = rng.uniform(-0.25, 0.25, (2, 500))
    r = np.column_stack([a * ry + b * rz + c, ry, rz])
    fit = fit_listing_plane(r)
    # tolerances 3x the measured rounding errors in the comments (exact = measured 0)
    assert fit.a == a  # exact
    assert fit.b == pytest.approx(b, abs=4.2e-17)  # 1.4e-17
    assert fit.c == pytest.approx(c, abs=1.9e-17)  # 6.3e-18
    assert fit.rotation_z_deg == 2.0  # exact
    assert fit.rms_deg == pytest.approx(0.0, abs=2.3e-15)  # 7.5e-16 deg
    # the rotation maps the plane normal onto x and the data onto r_x = 0
    np.testing.assert_allclose(fit.rotation_matrix() @ fit.normal, [1, 0, 0], atol=6.7e-16,
                               rtol=0)  # 2.2e-16
    np.testing.assert_allclose(fit.to_listing(r)[:, 0], 0.0, atol=4.2e-17)  # 1.4e-17
    np.testing.assert_allclose(fit.torsion_deg(r), 0.0, atol=3.7e-15)  # 1.2e-15 deg
    # pure z rotation: the y angle is zero
    fz = fit_listing_plane(np.column_stack([a * ry, ry, rz]))
    assert fz.rotation_y_deg == pytest.approx(0.0, abs=2e-15)  # 6.6e-16 deg
    assert fz.rotation_z_deg == pytest.approx(2.0, abs=2.7e-15)  # 8.9e-16 deg


def test_planar_set_has_zero_torsion_std_and_noise_is_measured():
    sacc = [fixed_axis_saccade(g)[0] for g in ((5, 0), (0, 12), (15, 15), (-20, 10))]
    amps = [5.0, 12.0, 21.0, 22.0]
    r_all = [rot.quat_to_rotvec(q) for q in sacc]
    fit = fit_listing_plane(np.concatenate(r_all))
    assert fit.a == 0.0 and fit.b == 0.0  # exact
    rows = torsion_table([fit.torsion_deg(r) for r in r_all], amps)
    assert [r["n_saccades"] for r in rows] == [1, 1, 2, 0]
    for row in rows[:3]:
        assert row["std_deg"] == 0.0 and row["max_deg"] == 0.0  # exact
    # add a known torsion of +/- 1 deg to one saccade: its bin shows it, the others do not
    r_noisy = [r.copy() for r in r_all]
    tor = np.tan(np.radians(1.0) / 2) * np.where(np.arange(len(r_noisy[0])) % 2, 1, -1)
    r_noisy[0][:, 0] = tor
    rows = torsion_table([rot.rotvec_to_deg(r[:, 0]) for r in r_noisy], amps)
    assert rows[0]["std_deg"] == 1.0 and rows[0]["max_deg"] == 1.0  # exact
    assert rows[1]["std_deg"] == 0.0  # exact


def test_main_sequence_fits_recover_known_parameters():
    A = np.linspace(3, 32, 15)
    d = fit_duration(A, 2.5 * A + 20.0)
    # measured: a exact, b 7.1e-15 ms off, R^2 exact
    assert d["a_ms_per_deg"] == 2.5 and d["b_ms"] == pytest.approx(20.0, abs=2.2e-14)
    assert d["r2"] == 1.0
    V = 550.0 * (1 - np.exp(-A / 8.0))
    v = fit_peak_velocity(A, V)
    assert v["eta_deg_s"] == pytest.approx(550.0, rel=6.2e-16)  # measured 2.1e-16
    assert v["c_deg"] == pytest.approx(8.0, rel=6.7e-16)  # measured 2.2e-16
    assert v["r2"] == 1.0  # exact
    few = fit_peak_velocity([5.0, 10.0], [100.0, 200.0])
    assert np.isnan(few["eta_deg_s"]) and "error" in few


def test_vpk_d_slope():
    A = np.linspace(5, 30, 8)
    D = 2.2 * A + 21
    V = 2 * A / (D * 1e-3)  # triangular profile: Vpk D = 2 A
    vd = fit_vpk_d(A, V, D)
    # measured: slope 1.1e-15 off, offset 1.05e-14 deg
    assert vd["slope"] == pytest.approx(2.0, abs=3.3e-15)
    assert vd["offset_deg"] == pytest.approx(0.0, abs=3.2e-14)


def test_pulse_step_pairing_on_synthetic_command():
    u_hold = np.array([2.0, 1.96, 1.98, 2.04, 1.97, 2.03])
    n, Tp = 40, 12
    U = np.tile(u_hold, (n, 1))
    U[:Tp, 3] += 0.8   # LR pulse
    U[Tp:, 3] += 0.2   # LR step
    U[:Tp, 1] -= 0.8   # MR anti-pulse
    U[Tp:, 1] -= 0.2   # MR anti-step
    U[:, 0] += 0.001   # IR: negligible
    p = pulse_step(U, u_hold, T=15, dt_ms=DT)
    roles = {x["motor"]: x["role"] for x in p}
    assert roles == {"IR": "held", "MR": "antagonist", "SR": "held", "LR": "agonist",
                     "IO": "held", "SO": "held"}
    lr = p[3]
    # measured: pulse and step within 2.2e-16 rad, ratio 4.4e-15, the rest exact
    assert lr["pulse_rad"] == pytest.approx(0.8, abs=6.7e-16)
    assert lr["step_rad"] == pytest.approx(0.2, abs=6.7e-16)
    assert lr["pulse_duration_ms"] == Tp * DT
    assert lr["pulse_over_saccade_duration"] == Tp / 15
    assert lr["pulse_over_step"] == pytest.approx(4.0, abs=1.4e-14)
    rows = pairing_by_direction([0.0, 2.0], [p, p])
    assert len(rows) == 1 and rows[0]["direction"] == "R"
    assert rows[0]["agonists"] == "LR" and rows[0]["antagonists"] == "MR"
    assert rows[0]["reciprocal_MR-LR"] and not rows[0]["reciprocal_IR-SR"]
    assert rows[0]["role_consistency"] == 1.0


def test_pulling_directions_horizontal_recti():
    pd = pulling_directions()
    d = pd["directions"]
    # measured: exact alone, 1.1e-16 (1 ulp) when run after the other test files
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, rtol=0, atol=3.3e-16)
    # LR turns the eye rightward (negative z), MR leftward (positive z): mostly horizontal
    # (measured z components -0.99979 and 0.99989)
    assert d[3, 2] < -0.9993 and d[1, 2] > 0.9996


def test_paper_set_matches_description():
    s = paper_set()
    assert len(s) == 24 and len({x.goal_azel for x in s}) == 24
    amps = np.array([x.amplitude_deg for x in s])
    assert amps.min() == 5.0 and amps.max() == pytest.approx(31.5354, abs=1e-4)  # measured
    # 8 in each of Table III's bins; 8 directions x 3 rings
    assert [int(np.sum((amps >= lo) & (amps < hi))) for lo, hi in ((0, 10), (10, 20),
                                                                   (20, 35))] == [8, 8, 8]
    dirs = {round(np.degrees(np.arctan2(x.goal_azel[1], x.goal_azel[0]))) % 360 for x in s}
    assert dirs == set(DIRECTIONS_DEG)
    labels = {x.label for x in s}
    assert {"R22.6", "U22.6", "RU22.6"} <= labels
    assert all(x.start == "zero" for x in s)
    assert s.sequences == ("zero", "continuous")


def test_oculomotor_and_heldout_sets():
    o1, o2 = oculomotor_set(seed=3), oculomotor_set(seed=3)
    assert o1 == o2 and oculomotor_set(seed=4) != o1
    assert 40 <= len(o1) <= 60
    assert all(x.eccentricity_deg <= 30.0 + 1e-6 for x in o1)
    assert len({x.start for x in o1}) == 17
    h = heldout_set()
    assert h == heldout_set() and len(h) == 24
    paper_goals = {x.goal_azel for x in paper_set()}
    for x in h:
        assert x.goal_azel not in paper_goals
        d = np.degrees(np.arctan2(x.goal_azel[1], x.goal_azel[0]))
        assert abs((d + 22.5) % 45 - 22.5) >= 5.0  # direction away from the paper set's
    assert get_set("heldout") == h
    with pytest.raises(ValueError, match="unknown saccade set"):
        get_set("nope")


def test_stratified_ci_covers_the_estimate_and_shrinks_with_agreeing_seeds():
    from eye_gym.analysis.stats import stratified_ci

    rng = np.random.default_rng(0)
    base = rng.uniform(0.7, 1.2, 24)  # per-saccade costs
    noisy = base * rng.uniform(0.8, 1.4, (3, 24))  # three seeds that disagree
    same = np.tile(base * 1.1, (3, 1))  # three identical seeds
    est, lo, hi = stratified_ci(noisy, base, "ratio")
    assert lo < est < hi and est == noisy.mean() / base.mean()
    est2, lo2, hi2 = stratified_ci(same, base, "ratio")
    # paired: a constant ratio has no spread (measured width 4e-16)
    assert est2 == pytest.approx(1.1) and hi2 - lo2 < 1e-12
    e3, l3, h3 = stratified_ci(noisy, statistic="iqm")
    assert l3 < e3 < h3
    with pytest.raises(ValueError, match="J_ref"):
        stratified_ci(noisy, None, "ratio")


def _listing_set(primary_azel, n, rng, max_deg=40.0):
    """n orientations that obey Listing's law about the primary position of gaze
    ``primary_azel`` (deg): R = Q P, Q about an axis normal to P's gaze (head frame)."""
    P = rot.listing_quat(*primary_azel)
    gP = rot.gaze_direction(P)
    out = []
    for _ in range(n):
        a = np.cross(gP, rng.normal(size=3))
        out.append(rot.quat_mul(rot.axis_angle_to_quat(a / np.linalg.norm(a),
                                                       np.radians(rng.uniform(-max_deg, max_deg))),
                                P))
    return rot.quat_to_rotvec(np.array(out))


def test_primary_position_by_the_half_angle_rule():
    """A set obeying Listing's law about a primary position 12 deg right and 7 deg down, in
    rotation vectors from straight ahead: a plane through the origin whose normal bisects x and
    the primary gaze, so the fitted primary gaze is that position (to rounding) and the plane's
    rotation about z is about half its azimuth; the fit is the same in every parametrisation."""
    from eye_gym.analysis.listing import PARAMETRISATIONS, parametrisation_check

    rng = np.random.default_rng(3)
    r = _listing_set((12.0, -7.0), 200, rng)
    fit = fit_listing_plane(r)
    assert fit.rms_deg < 1e-12  # measured 1.9e-15
    az, el = fit.primary_azel_deg
    assert az == pytest.approx(12.0, abs=1e-11) and el == pytest.approx(-7.0, abs=1e-11)  # 7e-14
    assert fit.rotation_z_deg == pytest.approx(5.98, abs=0.01)  # measured 5.977
    rz = parametrisation_check(r)
    assert list(rz) == list(PARAMETRISATIONS)
    assert max(rz.values()) - min(rz.values()) < 1e-11  # measured 8e-15
    assert fit_listing_plane(np.column_stack([0.0 * r[:, 1], r[:, 1:]])).primary_azel_deg == (0, 0)
    # a twisted (Donders, not Listing) set: torsion quadratic in the gaze; the planes fitted
    # in the three parametrisations then disagree, so the check can tell coordinates apart
    rt = r.copy()
    rt[:, 0] += 2.0 * rt[:, 1] * rt[:, 2] + 0.05 * rt[:, 2]
    rz = parametrisation_check(rt)
    assert max(rz.values()) - min(rz.values()) > 0.1  # measured 0.48 deg


def test_population_tables_end_orientations_and_trajectory_samples():
    """The end population takes one orientation per saccade, the last; the trajectory
    population every sample. Saccades whose paths wobble in torsion but which end on a plane
    have zero end-orientation torsion and a non-zero trajectory torsion, each labelled."""
    from eye_gym.analysis.listing import POPULATIONS, population_tables

    rng = np.random.default_rng(4)
    ends = _listing_set((0.0, 0.0), 12, rng, max_deg=30.0)  # Listing's plane r_x = 0
    paths, amps = [], []
    for e in ends:
        s = np.linspace(0.0, 1.0, 20)[:, None] * e
        s[1:-1, 0] += 0.01 * np.sin(np.linspace(0, np.pi, 20))[1:-1]  # torsion mid-flight
        paths.append(s)
        amps.append(float(rot.rotvec_to_deg(np.linalg.norm(e))))
    pops = population_tables(paths, amps)
    assert list(pops) == list(POPULATIONS) == ["end", "trajectory"]
    assert pops["end"]["label"] == "end orientations"
    assert pops["trajectory"]["label"] == "trajectory samples"
    assert pops["end"]["listing"]["n"] == 12 and pops["trajectory"]["listing"]["n"] == 240
    for row in pops["end"]["torsion_listing"][:3]:
        if row["n_saccades"]:
            assert row["max_deg"] < 1e-12  # measured 0
    assert max(r["max_deg"] for r in pops["trajectory"]["torsion_listing"][:3]
               if r["n_saccades"]) > 0.5  # measured 0.69 deg
    one = population_tables(paths[:2], amps[:2])  # two end orientations: no plane to fit
    assert np.isnan(one["end"]["listing"]["a"]) and one["trajectory"]["listing"]["n"] == 40
