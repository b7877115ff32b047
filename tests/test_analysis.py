"""The analysis suite on synthetic trajectories with known answers, and the saccade sets."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import EPS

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


def straightness_tol(n: int) -> float:
    """Deviation from +1 of the correlation (np.corrcoef) of two proportional profiles of n
    samples: its covariance and two variances are sums of n same-sign products (each within
    n EPS relative), the square root and the division add 2 roundings; the data's own rounding
    (v_z = k v_y only to a few ulps) enters 1 - rho to second order only."""
    return 2 * (n + 2) * EPS


def lstsq_error_bound(X: np.ndarray, x: np.ndarray, dy: np.ndarray) -> float:
    """First-order bound on |x_computed - x| (2-norm) of the least-squares solve of X x = y
    for data y on the model up to the rounding dy: a backward-stable solver (LAPACK's SVD,
    behind np.linalg.lstsq and np.polyfit) solves a problem whose matrix is off by at most
    m n EPS |X|; both perturbations reach x through the pseudo-inverse, 1 / sigma_min(X)."""
    m, n = X.shape
    sv = np.linalg.svd(X, compute_uv=False)
    return float((np.linalg.norm(dy) + m * n * EPS * sv[0] * np.linalg.norm(x)) / sv[-1])


def test_straight_oblique_saccade_known_answers():
    goal = (15.0, 10.0)
    quat, omega = fixed_axis_saccade(goal)
    m = saccade_metrics((1, 0, 0, 0), quat, omega, goal, DT, CostParams())
    assert m["oblique"]
    # measured values in the comments
    # measured 1 - 2.2e-16 (AVX2 and generic numba) or 1.0 (AVX-512): BLAS sums in corrcoef
    assert m["straightness"] == pytest.approx(1.0, abs=straightness_tol(m["T"]))
    amp = float(rot.angle_between_deg(np.array([1.0, 0, 0]), rot.azel_to_gaze(*goal)))
    # exact: the same function on the same two vectors (the start gaze is exactly (1, 0, 0))
    assert m["target_amplitude_deg"] == amp
    # the last gaze (listing_rotvec -> axis-angle -> quaternion -> gaze) against azel_to_gaze:
    # about 32 roundings of unit-size values in all, an angle of up to 32 EPS rad;
    # measured 3.6e-15 deg
    assert m["final_error_deg"] == pytest.approx(0.0, abs=np.degrees(32 * EPS))
    # the end sample is the cost module's rule
    T = saccade_end(np.linalg.norm(omega, axis=1), DT, CostParams())
    assert m["T"] == T and m["duration_ms"] == T * DT
    assert m["ended"]
    # symmetric profile: peak at mid-saccade (sample 10 of 3 ms; its neighbours are slower by
    # far more than rounding)
    assert m["accel_time_ms"] == 30.0
    # exact: the same norm of the same rows, times the same constant 180 / pi
    assert m["peak_velocity_deg_s"] == np.degrees(np.max(np.linalg.norm(omega[:T], axis=1)))
    # exact: the Listing goal's r_x is 0, so every quaternion's x component is 0 * sin(.)
    assert m["torsion_max_deg"] == 0.0
    # the 10% rule ends before the goal is reached: error small (measured 0.0208 deg)
    assert 0 < m["abs_error_deg"] < 0.062
    assert m["rel_error"] == m["abs_error_deg"] / amp  # exact: the metric's own division


def test_straightness_sign_and_cardinal():
    # down-left: both components negative, still a straight saccade
    quat, omega = fixed_axis_saccade((-12.0, -12.0))
    m = saccade_metrics((1, 0, 0, 0), quat, omega, (-12.0, -12.0), DT)
    # measured 1 - 1.1e-16 (AVX2) or 1.0 (AVX-512)
    assert m["straightness"] == pytest.approx(1.0, abs=straightness_tol(m["T"]))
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
    # r_x is a * ry + b * rz + c to 4 roundings of the terms' magnitudes
    X = np.column_stack([ry, rz, np.ones_like(ry)])
    dy = 4 * EPS * (np.abs(a * ry) + np.abs(b * rz) + abs(c))
    err = lstsq_error_bound(X, np.array([a, b, c]), dy)  # 1.4e-13
    # measured 0 (a; 1.4e-17 with SSE-only numpy), 1.4e-17 (b), 6.3e-18 (c)
    assert abs(fit.a - a) <= err and abs(fit.b - b) <= err and abs(fit.c - c) <= err
    # atan (slope 1 / (1 + a^2)) and degrees: measured 0 deg
    assert fit.rotation_z_deg == pytest.approx(2.0, abs=np.degrees(err + 4 * EPS))
    # a residual is r_x's rounding, X's row (|.|_1 <= 1.5) times the coefficients' error and
    # the rounding of that product; measured RMS 7.5e-16 deg
    resid_max = 8 * EPS * np.abs(r[:, 0]).max() + 1.5 * err
    assert fit.rms_deg == pytest.approx(0.0, abs=np.degrees(2 * resid_max))
    # the rotation maps the plane normal onto x (3x3 products of cosines and sines of the
    # fitted angles: about 8 roundings of unit-size values; measured 2.2e-16) and the data
    # onto r_x = 0 (measured 1.4e-17), so their torsion is 0 (measured 1.2e-15 deg)
    np.testing.assert_allclose(fit.rotation_matrix() @ fit.normal, [1, 0, 0], atol=8 * EPS,
                               rtol=0)
    np.testing.assert_allclose(fit.to_listing(r)[:, 0], 0.0,
                               atol=resid_max + 8 * EPS * 0.55)  # |r|_1 <= 0.55
    np.testing.assert_allclose(fit.torsion_deg(r), 0.0, atol=np.degrees(2 * resid_max))
    # pure z rotation: the y angle is zero (measured 6.6e-16 deg; z angle 8.9e-16 deg off)
    fz = fit_listing_plane(np.column_stack([a * ry, ry, rz]))
    err_z = lstsq_error_bound(X, np.array([a, 0.0, 0.0]), 2 * EPS * np.abs(a * ry))
    assert fz.rotation_y_deg == pytest.approx(0.0, abs=np.degrees(err_z + 4 * EPS))
    assert fz.rotation_z_deg == pytest.approx(2.0, abs=np.degrees(err_z + 4 * EPS))


def test_planar_set_has_zero_torsion_std_and_noise_is_measured():
    sacc = [fixed_axis_saccade(g)[0] for g in ((5, 0), (0, 12), (15, 15), (-20, 10))]
    amps = [5.0, 12.0, 21.0, 22.0]
    r_all = [rot.quat_to_rotvec(q) for q in sacc]
    fit = fit_listing_plane(np.concatenate(r_all))
    assert fit.a == 0.0 and fit.b == 0.0  # exact
    rows = torsion_table([fit.torsion_deg(r) for r in r_all], amps)
    assert [r["n_saccades"] for r in rows] == [1, 1, 2, 0]
    # exact: every r_x is 0 (see above), so the fit, the torsions and their std are sums and
    # products of exact zeros
    for row in rows[:3]:
        assert row["std_deg"] == 0.0 and row["max_deg"] == 0.0
    # add a known torsion of +/- 1 deg to one saccade: its bin shows it, the others do not
    r_noisy = [r.copy() for r in r_all]
    tor = np.tan(np.radians(1.0) / 2) * np.where(np.arange(len(r_noisy[0])) % 2, 1, -1)
    r_noisy[0][:, 0] = tor
    rows = torsion_table([rot.rotvec_to_deg(r[:, 0]) for r in r_noisy], amps)
    # radians, tan, arctan and degrees (libm or numpy's SIMD kernels): a few ulps of 1 deg,
    # and the std of +/- that value adds the mean's and the root's roundings; measured exact
    assert rows[0]["max_deg"] == pytest.approx(1.0, abs=8 * EPS)
    assert rows[0]["std_deg"] == pytest.approx(1.0, abs=(len(tor) + 8) * EPS)
    assert rows[1]["std_deg"] == 0.0  # exact: zeros


def test_main_sequence_fits_recover_known_parameters():
    A = np.linspace(3, 32, 15)
    D = 2.5 * A + 20.0
    d = fit_duration(A, D)
    # polyfit is a least-squares solve: its error bound (5.9e-12 here), data exact to 2
    # roundings; measured a 0 or 4.4e-16 (AVX2) off, b 7.1e-15 ms off
    err = lstsq_error_bound(np.vander(A, 2), np.array([2.5, 20.0]), 2 * EPS * D)
    assert d["a_ms_per_deg"] == pytest.approx(2.5, abs=err)
    assert d["b_ms"] == pytest.approx(20.0, abs=err)
    # 1 - R^2 = SS_res / SS_tot <= m (err (1 + max A))^2 / SS_tot ~ 1e-25, far below an ulp
    # of 1: R^2 is 1 to the rounding of the subtraction (measured exact)
    assert d["r2"] == pytest.approx(1.0, abs=EPS)
    V = 550.0 * (1 - np.exp(-A / 8.0))
    v = fit_peak_velocity(A, V)
    # curve_fit converges quadratically on this zero-residual problem, to its rounding floor:
    # the pseudo-inverse of the Jacobian (d V / d (eta, c)) times the rounding of the data and
    # of the model at the solution (exp and 3 more operations each: 2 x 4 EPS |V|): 1.7e-12;
    # measured rel 2.1e-16 (eta), 2.2e-16 (c)
    e = np.exp(-A / 8.0)
    Jac = np.column_stack([1.0 - e, -550.0 * A / 64.0 * e])
    err_v = 2 * np.linalg.norm(4 * EPS * V) / np.linalg.svd(Jac, compute_uv=False)[-1]
    assert v["eta_deg_s"] == pytest.approx(550.0, abs=err_v)
    assert v["c_deg"] == pytest.approx(8.0, abs=err_v)
    assert v["r2"] == pytest.approx(1.0, abs=EPS)  # as above; measured exact
    few = fit_peak_velocity([5.0, 10.0], [100.0, 200.0])
    assert np.isnan(few["eta_deg_s"]) and "error" in few


def test_vpk_d_slope():
    A = np.linspace(5, 30, 8)
    D = 2.2 * A + 21
    V = 2 * A / (D * 1e-3)  # triangular profile: Vpk D = 2 A
    vd = fit_vpk_d(A, V, D)
    # Vpk D = 2 A to the 6 roundings of V, D and their product; polyfit's lstsq error bound
    # (4.5e-13); measured: slope 1.1e-15 off, offset 1.05e-14 deg
    err = lstsq_error_bound(np.vander(A, 2), np.array([2.0, 0.0]), 6 * EPS * 2 * A)
    assert vd["slope"] == pytest.approx(2.0, abs=err)
    assert vd["offset_deg"] == pytest.approx(0.0, abs=err)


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
    # pulse and step: one rounding of u_hold + 0.8 (|.| < 3 rad, half an ulp: 1.5 EPS) and an
    # exact subtraction (Sterbenz); their ratio adds their relative errors and one rounding;
    # measured: pulse and step within 2.2e-16 rad, ratio 4.4e-15
    assert lr["pulse_rad"] == pytest.approx(0.8, abs=1.5 * EPS)
    assert lr["step_rad"] == pytest.approx(0.2, abs=1.5 * EPS)
    assert lr["pulse_duration_ms"] == Tp * DT  # exact: whole samples
    assert lr["pulse_over_saccade_duration"] == Tp / 15  # exact: the same division
    assert lr["pulse_over_step"] == pytest.approx(
        4.0, abs=4.0 * (1.5 * EPS / 0.8 + 1.5 * EPS / 0.2 + EPS))
    rows = pairing_by_direction([0.0, 2.0], [p, p])
    assert len(rows) == 1 and rows[0]["direction"] == "R"
    assert rows[0]["agonists"] == "LR" and rows[0]["antagonists"] == "MR"
    assert rows[0]["reciprocal_MR-LR"] and not rows[0]["reciprocal_IR-SR"]
    assert rows[0]["role_consistency"] == 1.0


def test_pulling_directions_horizontal_recti():
    pd = pulling_directions()
    d = pd["directions"]
    # a normalised vector's norm: the normalisation's norm (4 squares, 3 sums, a root: 3 EPS),
    # its division (1 EPS / 2) and this norm again; measured exact, 1.1e-16 after other files
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, rtol=0, atol=8 * EPS)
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
    # paired: a constant ratio has no spread; each resample's ratio of means is 1.1 to the
    # rounding of two 72-term sums of positive values (2 x 72 EPS relative); measured 4e-16
    assert est2 == pytest.approx(1.1, rel=150 * EPS) and hi2 - lo2 <= 2 * 1.1 * 150 * EPS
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
