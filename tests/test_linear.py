"""The linearised plant (eye_gym.models.linear): Jacobians, discretisation, prediction."""

import numpy as np
import pytest
from conftest import EPS, torque_rounding

from eye_gym import rotations as rot
from eye_gym.models import linear as L
from eye_gym.plant import EyePlant

PLANT = EyePlant()
SMOOTH = EyePlant(PLANT.params.replace(deadzone=False))
SITES = [(1.0, 0.0, 0.0, 0.0), rot.listing_quat(30.0, 0.0), rot.listing_quat(-15.0, 12.0)]


def _rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


@pytest.mark.parametrize("quat", SITES)
def test_analytic_matches_finite_differences_of_compiled_plant(quat):
    u = PLANT.pretension(quat)
    A1, B1, c1 = L.continuous_matrices(PLANT, quat, u, "analytic")
    A2, B2, c2 = L.continuous_matrices(PLANT, quat, u, "fd")
    # central differences (eps = 1e-6) of I^-1 tau: each acceleration's rounding is a torque's
    # (torque_rounding) over the smallest inertia, twice over 2 eps; the truncation (eps^2 / 6
    # times a third derivative of the geometry's size) is ~1e-12 relative. Measured maxima over
    # the 3 sites: A 1.9e-10, B 3.4e-10 (relative), c 5.6e-12 (1/s^2)
    f = PLANT.tension(quat, u)
    acc = torque_rounding(PLANT.params, f) / PLANT.params.inertia.min()  # 9e-11 rad/s^2
    assert _rel(A1, A2) < acc / 1e-6 / np.abs(A2).max() + 1e-11
    assert _rel(B1, B2) < acc / 1e-6 / np.abs(B2).max() + 1e-11
    # structure: eta' = delta omega (exact: the local state's own entries), damping -D/I
    # (the difference of +/- eps of a linear term: 4 roundings; measured 1.7e-16 relative),
    # equilibrium -> no drift but the torque's rounding
    np.testing.assert_array_equal(A2[:3, 3:], np.eye(3))
    np.testing.assert_array_equal(A2[:3, :3], 0.0)
    np.testing.assert_allclose(np.diag(A2[3:, 3:]), -PLANT.params.damping / PLANT.params.inertia,
                               rtol=4 * EPS, atol=0)
    assert np.abs(c1).max() < acc


def test_stiffness_at_primary_matches_reference():
    u = PLANT.pretension()
    K_eta, K_u = L.torque_jacobians(PLANT, (1, 0, 0, 0), u)
    ref = np.array([[0.639, 0.070, 0.007], [0.070, 0.659, -0.010], [0.007, -0.010, 0.084]])
    # eye-plant.md: passive stiffness to 0.001 N m/rad; measured max deviation 3.2e-4
    np.testing.assert_allclose(-K_eta, ref, atol=9.5e-4, rtol=0)
    # rightward gaze = negative z rotation: pulling LR (index 3) turns the eye towards -z
    assert K_u[2, 3] < 0 < K_u[2, 1]


def test_zoh_matches_fine_euler_of_continuous_model():
    m = L.linearize(PLANT, SITES[1], dt_ms=3.0)
    n = 2 ** 16
    M = np.zeros((13, 13))
    M[:6, :6], M[:6, 6:12], M[:6, 12] = m.A, m.B, m.c
    E = np.linalg.matrix_power(np.eye(13) + M * (m.dt_s / n), n)
    assert _rel(E[:6, :6], m.Ad) < 5.8e-6  # measured 1.94e-6 (the Euler product's own error)
    assert _rel(E[:6, 6:12], m.Bd) < 5.8e-6  # measured 1.94e-6


def test_linear_prediction_close_to_plant_for_small_perturbation():
    m1 = L.linearize(PLANT, (1, 0, 0, 0), dt_ms=1.0)
    eta0 = np.radians(0.3) * np.array([0.2, -0.6, 0.77]) / np.linalg.norm([0.2, -0.6, 0.77])
    assert L.free_response_error(SMOOTH, m1, eta0=eta0, horizon_ms=200) < 1.7e-3  # meas. 5.7e-4
    # small pulse-step of the horizontal pair, command held 3 ms per row on both models
    m3 = L.linearize(PLANT, (1, 0, 0, 0), dt_ms=3.0)
    du = np.zeros((40, 6))
    du[:8, 3], du[:8, 1] = 0.02, -0.02
    du[8:, 3], du[8:, 1] = 0.008, -0.008
    U = m3.u_bar + du
    xi = m3.simulate(U)
    traj = SMOOTH.rollout(np.repeat(U, 3, axis=0))
    r_nl = traj.rotvec[2::3]
    r_lin = m3.to_rotvec(xi[:, :3])
    # relative to the peak, measured 2.9e-4 (rotvec) and 2.2e-4 (omega)
    assert np.abs(r_lin - r_nl).max() < 8.6e-4 * np.abs(r_nl).max()
    assert np.abs(xi[:, 3:] - traj.omega[2::3]).max() < 6.5e-4 * np.abs(traj.omega).max()


def test_local_global_round_trip_and_rotvec_jacobian():
    m = L.linearize(PLANT, SITES[2], dt_ms=3.0)
    rng = np.random.default_rng(1)
    eta = rng.normal(scale=0.2, size=(5, 3))
    back = m.local_state(m.to_quat(eta))[:, :3]
    # exp and log maps and two quaternion products: about 32 roundings of unit-size values;
    # measured 1.1e-16
    np.testing.assert_allclose(back, eta, atol=32 * EPS, rtol=0)
    eps = 1e-6
    J = np.stack([(m.to_rotvec(eps * e) - m.to_rotvec(-eps * e)) / (2 * eps) for e in np.eye(3)],
                 axis=1)
    # the same 32 roundings of r (|r| < 1) over 2 eps, twice; measured 1.1e-11
    np.testing.assert_allclose(J, m.dr_deta, atol=32 * EPS / eps, rtol=0)
    m0 = L.linearize(PLANT, dt_ms=3.0)
    # exact: at primary the formula's entries are zeros and halves
    np.testing.assert_array_equal(m0.dr_deta, 0.5 * np.eye(3))  # at primary r = eta / 2


def test_table1_search_gives_finite_orientation_limit():
    m1 = L.linearize(PLANT, (1, 0, 0, 0), dt_ms=1.0)
    lim = L.max_perturbation(SMOOTH, m1, np.array([0.0, 0.0, 1.0]), "orientation",
                             coarse_step=2.0, tol=0.05)
    assert 4.4 < lim < 40.0  # measured 13.33 deg
    eta_lim = np.radians(lim) * np.array([0.0, 0.0, 1.0])
    # the search's own threshold (tol): measured 0.044 at 0.9 lim
    assert L.free_response_error(SMOOTH, m1, eta0=0.9 * eta_lim) <= 0.05


def test_bad_input_raises():
    with pytest.raises(ValueError):
        L.linearize(PLANT, method="spline")
    with pytest.raises(ValueError):
        L.continuous_matrices(PLANT, (1, 0, 0, 0), np.zeros(5))
    with pytest.raises(ValueError):
        L.discretise(np.eye(6), np.eye(6), np.zeros(6), 0.0)
