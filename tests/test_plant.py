"""The plant against the authors' simulator, conservation laws, equilibria, slack, time constant."""

import numpy as np
import pytest
from conftest import EPS, load_case, rollout_rounding, tension_rounding, torque_rounding
from scipy.optimize import curve_fit

from eye_gym import rotations as rot
from eye_gym.params import DEFAULT_PARAMS, PlantParams
from eye_gym.plant import EyePlant, NoEquilibriumError, PlantState

AUTHORS_PRETENSION = np.array([2.01893712481317, 1.96299387485996, 1.98106292418320,
                               2.03700617391867, 1.97146423659847, 2.02853581254045])


# max |ours - authors'| (quaternion, omega rad/s): measured 0 (case 1) and 8.9e-16, 8.9e-15
# (case 2). Case 1 holds the eye at rest in the dead zone: no state ever changes, in both
# simulators (exact). Case 2 moves: both simulators' round-off over its 400 steps, of |q| = 1
# and of the largest |omega| (rollout_rounding, twice: 7e-13 and 1.3e-11 rad/s)
@pytest.mark.parametrize("case", [1, 2])
def test_reference_integrator_reproduces_authors_simulator(case):
    U, ref, _ = load_case(case)
    traj = EyePlant(integrator="reference").rollout(U)
    n, moving = len(U), case != 1
    tol_q = 2 * rollout_rounding(n) if moving else 0.0
    tol_w = 2 * rollout_rounding(n, np.abs(ref[:, 4:]).max()) if moving else 0.0
    assert np.abs(traj.quat - ref[:, :4]).max() <= tol_q
    assert np.abs(traj.omega - ref[:, 4:]).max() <= tol_w


# largest angle (deg) to the converged solution: RK4 measured 0 (case 1) and 5.0e-4 (case 2)
@pytest.mark.parametrize("case, tol_deg", [(1, 0.0), (2, 1.5e-3)])
def test_default_integrator_tracks_converged_solution(case, tol_deg):
    U, _, conv = load_case(case)
    traj = EyePlant().rollout(U)
    assert rot.quat_angle_deg(traj.quat, conv[:, :4]).max() <= tol_deg
    # the reference Euler is off by 0.052 deg on case 2 (eye-plant.md: about 0.05 deg): the
    # default is the better integrator
    if case == 2:
        ref_traj = EyePlant(integrator="reference").rollout(U)
        assert rot.quat_angle_deg(ref_traj.quat, conv[:, :4]).max() > 0.02


def test_case2_ends_about_30_deg_right():
    U, _, conv = load_case(2)
    az, el = rot.gaze_to_azel(EyePlant().rollout(U).gaze[-1])
    az_c, el_c = rot.gaze_to_azel(rot.gaze_direction(conv[-1, :4]))
    assert abs(az_c - 30.507) < 1e-3 and abs(el_c - 0.408) < 1e-3  # the data: ~30 deg right
    # measured |ours - converged|: 1.9e-4 deg azimuth, 3.0e-6 deg elevation
    assert abs(az - az_c) < 5.8e-4 and abs(el - el_c) < 9e-6


@pytest.mark.parametrize("method", ["active-set", "slsqp"])
def test_pretension_at_primary_matches_authors(method):
    u = EyePlant().pretension(method=method)
    assert np.abs(u - AUTHORS_PRETENSION).max() < 7.5e-8  # rad, measured 2.5e-8 (both methods)
    f = EyePlant().tension([1, 0, 0, 0], u)
    # eye-plant.md gives the tensions to 0.01 N; measured max deviation 0.0035 N
    np.testing.assert_allclose(f, [6.40, 6.34, 6.39, 5.82, 6.89, 7.07], atol=0.0105, rtol=0)


def _undamped(**kw):
    return PlantParams(damping=(0.0, 0.0, 0.0), deadzone=False, **kw)


def test_energy_conserved_without_damping():
    plant = EyePlant(_undamped())
    u = plant.pretension() + np.array([0.0, -0.2, 0.05, 0.2, 0.0, -0.05])
    traj = plant.rollout(np.tile(u, (1000, 1)))
    E = np.array([plant.energy(q, w, u) for q, w in zip(traj.quat, traj.omega, strict=True)])
    E0 = plant.energy([1, 0, 0, 0], [0, 0, 0], u)
    assert traj.speed.max() > 1.0  # it really moves
    assert np.abs(E - E0).max() / E0 < 2.2e-11  # measured 7.4e-12


def test_angular_momentum_conserved_without_cables():
    plant = EyePlant(_undamped())
    u = np.full(6, -10.0)  # every cable slack: a free rigid body
    state = PlantState(np.array([1.0, 0, 0, 0]), np.array([3.0, -2.0, 5.0]), np.zeros(3))
    traj = plant.rollout(np.tile(u, (1000, 1)), state)
    assert traj.slack.all()
    I = DEFAULT_PARAMS.inertia
    L = np.einsum("tij,tj->ti", rot.quat_to_matrix(traj.quat), I * traj.omega)
    L0 = I * state.omega
    assert np.abs(L - L0).max() / np.linalg.norm(L0) < 1.4e-12  # measured 4.6e-13


@pytest.mark.parametrize("azel", [(0.0, 0.0), (20.0, 0.0), (14.0, 14.0), (0.0, -20.0)])
@pytest.mark.parametrize("deadzone", [True, False])
def test_pretension_holds_eye_still(azel, deadzone):
    plant = EyePlant(PlantParams(deadzone=deadzone))
    q = rot.listing_quat(*azel)
    u = plant.pretension(q)
    # measured maxima over the 8 cases: torque 2.6e-15 N m, pair sum 4.4e-15 rad below 2 theta,
    # drift 2.9e-13 deg in 1 s; the margin constraint is inactive (min tension 4.9 N). Bounds:
    # an equilibrium's rounding (3-4e-14 N m), a backward-stable solve's 16 EPS of the pair's
    # |u_a| + |u_b| = 4 rad, and the drift of that torque over the softest stiffness
    # (0.084 N m/rad) plus the rollout's own round-off over 1000 steps
    f = plant.tension(q, u)
    tau_tol = torque_rounding(plant.params, f)
    assert np.abs(plant.elastic_torque(q, u)).max() < tau_tol
    assert f.min() >= 0.1
    for a, b in ((1, 3), (0, 2), (4, 5)):
        assert u[a] + u[b] >= 4.0 - 16 * EPS * 4.0
    traj = plant.rollout(np.tile(u, (1000, 1)), PlantState.at_rest(q))
    drift_rad = 2 * (tau_tol / 0.084 + rollout_rounding(1000))
    assert rot.quat_angle_deg(traj.quat, q).max() < np.degrees(drift_rad)


def _pretension_module():
    import sys

    import eye_gym.plant.pretension  # noqa: F401  (the package re-exports the function's name)

    return sys.modules["eye_gym.plant.pretension"]


def test_certified_pretension_equals_slsqp(monkeypatch):
    """The certified working-set solve is the SLSQP + polish optimum, and raises exactly where it
    raises, at random orientations within the 40 deg range (10 deg torsion either way), theta in
    [0.5, 2.5] rad and u_max 4 or 3.2 rad (so the motor bounds and infeasibility occur)."""
    mod = _pretension_module()
    calls = {"dual": 0, "slsqp": 0}
    dual, minimize = mod._dual_active_set, mod.minimize

    def counted_dual(*a):
        calls["dual"] += 1
        return dual(*a)

    def counted_minimize(*a, **kw):
        calls["slsqp"] += 1
        return minimize(*a, **kw)

    monkeypatch.setattr(mod, "_dual_active_set", counted_dual)
    monkeypatch.setattr(mod, "minimize", counted_minimize)
    plant = EyePlant()
    rng = np.random.default_rng(0)
    worst, n_infeasible, fast_slsqp, n_dual_feasible = 0.0, 0, 0, 0
    for _ in range(400):
        ecc, ang = 40.0 * np.sqrt(rng.uniform()), np.radians(rng.uniform(0.0, 360.0))
        half = np.radians(rng.uniform(-10.0, 10.0)) / 2
        q = rot.quat_mul(rot.listing_quat(ecc * np.cos(ang), ecc * np.sin(ang)),
                         np.array([np.cos(half), np.sin(half), 0.0, 0.0]))
        kw = dict(theta=rng.uniform(0.5, 2.5), u_max=float(rng.choice([4.0, 3.2])))
        before = dict(calls)
        try:
            fast, fast_err = plant.pretension(q, **kw), None
        except NoEquilibriumError as e:
            fast, fast_err = None, str(e)
        used_slsqp = calls["slsqp"] > before["slsqp"]
        used_dual = calls["dual"] > before["dual"]
        try:
            ref, ref_err = plant.pretension(q, method="slsqp", **kw), None
        except NoEquilibriumError as e:
            ref, ref_err = None, str(e)
        assert fast_err == ref_err  # both raise, with the same message, or neither
        if ref is None:
            n_infeasible += 1
            continue
        fast_slsqp += used_slsqp
        n_dual_feasible += used_dual
        worst = max(worst, float(np.abs(fast - ref).max()))
    assert worst < 3e-11  # rad, measured 1.26e-11 (the same over 3,000 such cases)
    # measured: 23 infeasible, 41 feasible ones solved by the dual active-set method (the start
    # working set failed there), and no feasible case fell back to SLSQP
    assert n_infeasible >= 10 and n_dual_feasible >= 20 and fast_slsqp == 0


def test_pretension_geometry_matches_the_plant():
    """The solver's one-matrix geometry equals the plant's moment arms and taut tensions."""
    mod = _pretension_module()
    plant = EyePlant()
    q = rot.quat_normalize(np.array([0.9, 0.1, -0.2, 0.3]))
    u = plant.pretension(rot.listing_quat(10.0, 5.0))
    c, g, A = mod._geometry(plant, q)
    # the same formulas written twice: the directions' rotation, difference and normalisation
    # (about 16 EPS relative) times the lever |e| = 4 cm, and a tension's rounding;
    # measured: 0 N m/N and 2.2e-15 N (tensions 2.7-9.7 N)
    assert np.abs(A - plant.moment_arms(q)).max() < 32 * EPS * 0.04
    assert np.abs(c + g * u - plant.tension(q, u)).max() < tension_rounding(plant.params)
    with pytest.raises(ValueError, match="method must be one of .*'slsqp'.*got 'qp'"):
        plant.pretension(method="qp")


def test_no_equilibrium_is_a_clear_error():
    plant = EyePlant()
    with pytest.raises(NoEquilibriumError, match="no tensioned equilibrium"):
        plant.pretension(rot.listing_quat(0.0, 60.0))  # feasible only to ~52 deg upward
    with pytest.raises(NoEquilibriumError):
        plant.pretension(rot.listing_quat(0.0, 35.0), u_max=3.0)  # SR would need > 3 rad


def test_slack_cable_exerts_no_force():
    plant = EyePlant()
    u = plant.pretension().copy()
    q = rot.listing_quat(10.0, 5.0)
    u[1] = -0.5  # MR unwound far below its pretension: slack
    f = plant.tension(q, u)
    assert f[1] == 0.0 and (np.delete(f, 1) > 0).all()
    tau = plant.elastic_torque(q, u)
    u2 = u.copy()
    u2[1] = -1.0  # slacker still: nothing changes
    np.testing.assert_array_equal(plant.elastic_torque(q, u2), tau)
    expected = plant.moment_arms(q) @ f
    # two computations of one torque; measured 9.7e-17 N m
    np.testing.assert_allclose(tau, expected, atol=torque_rounding(plant.params, f), rtol=0)


def test_slow_horizontal_time_constant_matches_linearisation():
    params = PlantParams(deadzone=False)
    plant = EyePlant(params)
    u0 = plant.pretension()
    # horizontal stiffness K_zz by central differences of the elastic torque about z
    h = 1e-6
    tz = [plant.elastic_torque(rot.axis_angle_to_quat([0, 0, 1], s * h), u0)[2] for s in (1, -1)]
    K_zz = -(tz[0] - tz[1]) / (2 * h)
    tau_lin = params.damping[2] / K_zz
    assert tau_lin == pytest.approx(0.47, abs=0.005)  # eye-plant.md: 0.47 s; measured 0.4744
    u = u0 + np.array([0, -0.01, 0, 0.01, 0, 0])
    traj = plant.rollout(np.tile(u, (3000, 1)))
    t = traj.time
    y = np.degrees(2 * np.arctan(-traj.rotvec[:, 2]))
    sel = t > 0.05  # past the fast (I/D ~ 10 ms) phase
    (A, tau, c), _ = curve_fit(lambda t, A, tau, c: A * (1 - np.exp(-t / tau)) + c, t[sel], y[sel],
                               p0=(1.0, 0.5, 0.0))
    assert abs(tau - tau_lin) / tau_lin < 0.10  # measured 0.038 (fit 0.456 s)


def test_rollout_api_shapes_and_state_convention():
    plant = EyePlant()
    u0 = plant.pretension()
    U = np.tile(u0, (50, 1))
    U[:10, 3] += 0.5
    U[:10, 1] -= 0.5
    tr = plant.rollout(U)
    assert tr.quat.shape == (50, 4) and tr.rotvec.shape == (50, 3) and tr.omega.shape == (50, 3)
    assert tr.tension.shape == (50, 6) and tr.slack.shape == (50, 6) and tr.slack.dtype == bool
    assert (tr.quat[:, 0] >= 0).all()
    np.testing.assert_array_equal(tr.rotvec, tr.quat[:, 1:] / tr.quat[:, :1])
    # continuing from final_state equals one long rollout
    a = plant.rollout(U[:20])
    b = plant.rollout(U[20:], a.final_state)
    np.testing.assert_array_equal(np.vstack([a.quat, b.quat]), tr.quat)
    # the single-step call uses the same kernel
    s = plant._state_vector(None)
    for row in U[:5]:
        plant.step(s, row)
    np.testing.assert_array_equal(s[4:7], tr.omega[4])


def test_bad_input_is_rejected():
    plant = EyePlant()
    with pytest.raises(ValueError, match="shape"):
        plant.rollout(np.zeros((10, 5)))
    with pytest.raises(ValueError, match="NaN"):
        plant.rollout(np.full((3, 6), np.nan))
    with pytest.raises(ValueError, match="integrator"):
        EyePlant(integrator="euler")
    with pytest.raises(ValueError, match="substeps"):
        EyePlant(substeps=0)
    with pytest.raises(TypeError, match="substeps"):
        EyePlant(substeps=2.5)
    with pytest.raises(ValueError, match="non-zero"):
        PlantState.at_rest((0.0, 0.0, 0.0, 0.0))


@pytest.mark.parametrize("bad, msg", [
    (dict(inertia=(0.0, 1e-4, 1e-4)), "inertia"),
    (dict(cable_k=-1.0), "stiffness"),
    (dict(eye_points=np.full((6, 3), np.nan)), "eye_points"),
    (dict(head_points=np.zeros((5, 3))), "head_points"),
    (dict(damping=(-0.1, 0.0, 0.0)), "damping"),
])
def test_invalid_parameters_fail_at_construction(bad, msg):
    with pytest.raises(ValueError, match=msg):
        PlantParams(**bad)


def test_params_are_immutable_and_hashable():
    p = PlantParams()
    with pytest.raises(Exception):  # noqa: B017  frozen dataclass
        p.cable_k = 1.0
    with pytest.raises(ValueError):
        p.inertia[0] = 1.0
    assert p == PlantParams() and p.digest() == PlantParams().digest()
    assert p.replace(cable_k=21.0).digest() != p.digest()
    # eye-plant.md rounds to 0.1 mm; measured max deviation 4.4e-5 m
    np.testing.assert_allclose(p.rest_length, [0.1515, 0.1486, 0.1488, 0.1680, 0.1373, 0.1378],
                               atol=1e-4, rtol=0)


def test_step_never_writes_past_the_state():
    """Issue 9 item 1: a short, 2-D, int, strided or zero-quaternion state is rejected before
    the compiled kernel sees it; the caller's memory is untouched."""
    plant = EyePlant()
    u = plant.pretension() + 0.3
    big = np.full(16, 7.0)
    big[0] = 1.0
    with pytest.raises(ValueError, match=r"state must be a plant state vector of shape \(10,\)"):
        plant.step(big[:4], u, 5)
    np.testing.assert_array_equal(big[1:], 7.0)  # the repro of the issue wrote big[4:7]
    with pytest.raises(ValueError, match="shape"):
        plant.step(np.zeros((4, 11)), u)
    with pytest.raises(TypeError, match="float64"):
        plant.step(np.r_[1, np.zeros(9, int)], u)
    with pytest.raises(TypeError, match="float64"):
        plant.step([1.0] + [0.0] * 9, u)
    zero = np.zeros(10)
    with pytest.raises(ValueError, match="non-zero quaternion"):
        plant.step(zero, u)
    np.testing.assert_array_equal(zero, 0.0)
    for bad, msg in ((np.nan, "finite"), (2e3, "1000 rad/s")):
        s = np.r_[1.0, np.zeros(9)]
        s[5] = bad
        with pytest.raises(ValueError, match=msg):
            plant.step(s, u)
    ro = np.r_[1.0, np.zeros(9)]
    ro.setflags(write=False)
    with pytest.raises(ValueError, match="writable"):
        plant.step(ro, u)
    with pytest.raises(TypeError, match="n_steps"):
        plant.step(np.r_[1.0, np.zeros(9)], u, 2.5)
    # a strided view is integrated correctly and written back in place, its gaps untouched
    buf = np.full(20, -1.0)
    view = buf[::2]
    view[:] = np.r_[1.0, np.zeros(9)]
    plant.step(view, u, 5)
    ref = plant.step(np.r_[1.0, np.zeros(9)], u, 5)
    np.testing.assert_array_equal(view, ref)
    np.testing.assert_array_equal(buf[1::2], -1.0)


def test_huge_commands_and_bad_quaternions_are_errors():
    """Issue 9 item 4: 1e6-rad commands gave a NaN trajectory and a NaN or zero quaternion gave
    the pretension [2]*6; both are now a ValueError naming the argument and the allowed range."""
    plant = EyePlant()
    U = np.tile(plant.pretension(), (300, 1))
    U[:, 3] = 1e6
    with pytest.raises(ValueError, match=r"commands .* within \+/-100 rad"):
        plant.rollout(U)
    U[:, 3] = 100.0  # the limit itself: finite
    assert np.isfinite(plant.rollout(U).omega).all()
    with pytest.raises(ValueError, match="command"):
        plant.step(np.r_[1.0, np.zeros(9)], np.full(6, -1e6))
    with pytest.raises(TypeError, match="real numbers"):
        plant.rollout(np.full((3, 6), 1 + 1j))  # numpy would drop the imaginary part
    for q, msg in (((np.nan, 0, 0, 0), "finite"), ((0, 0, 0, 0), "non-zero"),
                   ((1, 0, 0), r"\(4,\)")):
        with pytest.raises(ValueError, match=msg):
            plant.pretension(q)
        with pytest.raises(ValueError, match=msg):
            plant.rollout(np.zeros((2, 6)), q)
        with pytest.raises(ValueError, match=msg):
            plant.tension(q, np.zeros(6))
    for kw in (dict(theta=np.nan), dict(margin=0.0), dict(u_max=np.inf)):
        with pytest.raises(ValueError, match=next(iter(kw))):
            plant.pretension(**kw)
    with pytest.raises(ValueError, match="omega"):
        plant.total_torque((1, 0, 0, 0), (np.inf, 0, 0), np.zeros(6))
    with pytest.raises(ValueError, match="state.quat"):
        plant.rollout(np.zeros((2, 6)), PlantState(np.zeros(4), np.zeros(3), np.zeros(3)))


@pytest.mark.parametrize("field", ["inertia", "damping", "extra_length", "cable_k",
                                   "spindle_radius", "eye_radius", "deadzone_omega",
                                   "deadzone_torque", "dt", "eye_points", "head_points"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_every_parameter_rejects_nan_and_inf(field, bad):
    value = np.array(getattr(DEFAULT_PARAMS, field), dtype=float)
    value.flat[0] = bad
    with pytest.raises(ValueError, match=field):
        PlantParams(**{field: value if value.ndim else float(value)})
