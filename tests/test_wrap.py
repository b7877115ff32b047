"""Cables that wrap around the globe (issue 21 items 1): PlantParams.cable_path = "wrapped".

The geometry against an independent construction (explicit tangent points), the moment arm as
minus the length's gradient, continuity at the straight/wrapped transition, energy, the
pretension, the env kernels, the adjoint and the linearisation on the wrapped plant, and the
straight path's bits against the kernels of before the option existed.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from eye_gym import rotations as rot
from eye_gym.cost import CostParams
from eye_gym.envs.bioeye import BioEyeEnv
from eye_gym.envs.vector import BioEyeVectorEnv
from eye_gym.models import linear as LIN
from eye_gym.params import CABLES, DEFAULT_PARAMS, PlantParams
from eye_gym.plant import EyePlant
from eye_gym.plant import kernels as K
from eye_gym.plant.adjoint import cost_terms_grad, dead_zone_barrier_grad

DATA = Path(__file__).resolve().parent / "data"
WRAPPED = PlantParams(cable_path="wrapped")
PLANT_W = EyePlant(WRAPPED)


def random_quats(n: int, seed: int, max_deg: float = 45.0) -> np.ndarray:
    """``n`` orientations: random axes, angles uniform in [0, max_deg] (torsion included)."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    half = np.radians(rng.uniform(0.0, max_deg, n)) / 2
    return np.hstack([np.cos(half)[:, None], np.sin(half)[:, None] * axis])


def independent_path(E: np.ndarray, h: np.ndarray, a: float):
    """The shortest path E -> h outside the ball |x| < a, built from its tangent points in the
    plane through the centre, E and h (no formula shared with the kernels).

    Returns:
        (length (m), torque per unit tension at the tangent point T2 along T2 -> h, the same at
        E along E -> T1 (m), wraps (bool))
    """
    dvec = h - E
    t = np.clip(-(E @ dvec) / (dvec @ dvec), 0.0, 1.0)
    if np.linalg.norm(E + t * dvec) >= a:  # the segment clears the ball
        m = np.cross(E, dvec / np.linalg.norm(dvec))
        return np.linalg.norm(dvec), m, m, False
    x = E / np.linalg.norm(E)
    y = h - (h @ x) * x
    y /= np.linalg.norm(y)  # in-plane unit vector towards h
    phi_h = np.arctan2(h @ y, h @ x)  # polar angle of h in (0, pi]
    b1 = np.arccos(a / np.linalg.norm(E))  # tangent point of E, polar angle
    b2 = phi_h - np.arccos(a / np.linalg.norm(h))  # tangent point of h
    T1 = a * (np.cos(b1) * x + np.sin(b1) * y)
    T2 = a * (np.cos(b2) * x + np.sin(b2) * y)
    length = np.linalg.norm(T1 - E) + a * (b2 - b1) + np.linalg.norm(h - T2)
    m2 = np.cross(T2, (h - T2) / np.linalg.norm(h - T2))
    m1 = np.cross(E, (T1 - E) / np.linalg.norm(T1 - E))
    return length, m2, m1, True


def test_wrapped_geometry_matches_an_independent_construction():
    """2,000 orientations: lengths and moment arms of the kernels against explicit tangent
    points; the moment arm is the same taken at the insertion or at the tangent point (the
    frictionless globe exerts no torque)."""
    p = WRAPPED
    dl = dm = dm1 = 0.0
    n_wrap = np.zeros(6, int)
    Q = random_quats(2000, 1)
    for q in Q:
        L, A, D, arc = PLANT_W.cable_paths(q)
        h = p.head_points @ rot.quat_to_matrix(q)
        for m in range(6):
            length, m2, m1, wraps = independent_path(p.eye_points[m], h[m], p.eye_radius)
            assert wraps == (arc[m] > 0.0)
            n_wrap[m] += wraps
            dl = max(dl, abs(L[m] - length))
            dm = max(dm, np.abs(A[:, m] - m2).max())
            dm1 = max(dm1, np.abs(A[:, m] - m1).max())
        # measured 4.4e-16 and 2.1e-17 m
        np.testing.assert_allclose(np.linalg.norm(D, axis=1), 1.0, rtol=0, atol=1.1e-15)
        np.testing.assert_allclose(np.cross(p.eye_points, D).T, A, rtol=0, atol=1.1e-16)
    # lengths ~0.1 m (ulp 1.4e-17), arms ~0.04 m; measured 4.2e-17 m, 2.1e-17 m, 2.1e-17 m
    assert dl < 4.5e-16 and dm < 2.2e-16 and dm1 < 2.2e-16
    # measured wrapping cables per 2,000: IR 1409, MR 712, SR 1101, LR 1991, IO 388, SO 415
    assert n_wrap[3] >= 0.99 * len(Q) and (n_wrap > 300).all()


def test_straight_params_give_straight_paths():
    """Where no cable meets the globe (a small globe) the wrapped plant is the straight one."""
    small = dict(eye_radius=0.01)
    ps, pw = EyePlant(PlantParams(**small)), EyePlant(PlantParams(cable_path="wrapped", **small))
    for q in random_quats(50, 2):
        Ls, As, Ds, _ = ps.cable_paths(q)
        Lw, Aw, Dw, arc = pw.cable_paths(q)
        assert (arc < 0).all()
        np.testing.assert_allclose(Lw, Ls, rtol=0, atol=1.1e-16)  # measured 2.8e-17 m
        np.testing.assert_allclose(Aw, As, rtol=0, atol=5.6e-17)  # measured 1.4e-17 m
        np.testing.assert_allclose(Dw, Ds, rtol=0, atol=6.7e-16)  # measured 2.2e-16
    # measured 0 m (the kernels' path length against numpy's norm)
    np.testing.assert_allclose(pw.params.rest_length, ps.params.rest_length, rtol=0,
                               atol=1.1e-16)
    U = np.tile(ps.pretension(), (200, 1))
    U[:30, 3] += 0.9
    U[:30, 1] -= 0.9
    ts, tw = ps.rollout(U), pw.rollout(U)
    assert np.abs(ts.quat - tw.quat).max() < 1e-15  # measured 2.2e-16


def _rotated(q: np.ndarray, axis: int, angle: float) -> np.ndarray:
    """R(q) exp(angle e_axis^): a rotation about the eye-frame axis."""
    v = np.zeros(3)
    v[axis] = np.sin(angle / 2)
    return rot.quat_mul(q, np.r_[np.cos(angle / 2), v])


def test_moment_arm_is_minus_the_length_gradient():
    """The torque per unit tension is -dL/d(eye rotation) (central differences, 300
    orientations): the cable's force is conservative and the arm is the right one."""
    worst = 0.0
    eps = 1e-6
    for q in random_quats(300, 3):
        A = PLANT_W.moment_arms(q)
        for j in range(3):
            g = (PLANT_W.cable_lengths(_rotated(q, j, eps))
                 - PLANT_W.cable_lengths(_rotated(q, j, -eps))) / (2 * eps)
            worst = max(worst, np.abs(g + A[j]).max())
    assert worst < 1e-10  # m; measured 2.3e-11 (difference rounding 1e-17 / 1e-6 and eps^2)


def test_transition_is_continuous_in_length_slope_and_torque():
    """At the orientation where a cable first touches the globe (its arc angle crosses 0) the
    length is C1 and the moment arm continuous; located by bisection on rotations about the
    eye's y and z axes from primary, every cable that crosses within 45 deg."""
    n_cross = 0
    for axis in (1, 2):
        for sign in (1.0, -1.0):
            def arc(t, axis=axis, sign=sign):
                return PLANT_W.cable_paths(_rotated(np.r_[1.0, 0, 0, 0], axis, sign * t))[3]

            ts = np.radians(np.linspace(0.0, 45.0, 91))
            arcs = np.array([arc(t) for t in ts])
            for m in range(6):
                k = np.flatnonzero(np.diff(np.sign(arcs[:, m])) != 0)
                if len(k) == 0:
                    continue
                lo, hi = ts[k[0]], ts[k[0] + 1]
                for _ in range(60):
                    mid = 0.5 * (lo + hi)
                    if np.sign(arc(mid)[m]) == np.sign(arcs[k[0], m]):
                        lo = mid
                    else:
                        hi = mid
                n_cross += 1
                q0 = _rotated(np.r_[1.0, 0, 0, 0], axis, sign * lo)
                d = 1e-5  # rad, either side of the crossing
                qs = [_rotated(q0, axis, sign * s * d) for s in (-2, -1, 1, 2)]
                L = np.array([PLANT_W.cable_lengths(x)[m] for x in qs])
                arms = np.array([PLANT_W.moment_arms(x)[:, m] for x in qs])
                # one-sided slopes (~0.035 m/rad) agree to O(d): measured <= 9.3e-8 m/rad
                slope_lo, slope_hi = (L[1] - L[0]) / d, (L[3] - L[2]) / d
                assert abs(slope_hi - slope_lo) < 4e-7
                # the moment arm changes across the crossing as over any step d: measured
                # <= 1.6e-7 m (<= 8.9e-8 m over the step before it)
                assert np.abs(arms[2] - arms[1]).max() < 6e-7
    assert n_cross >= 6  # measured 6: IR, IO, SR, SO (vertical), MR, LR (horizontal)


def test_energy_conserved_without_damping():
    """Undamped wrapped plant: kinetic + elastic energy is constant (the torque is the
    gradient of the cable energies through the wrapped lengths). Between transitions RK4 keeps
    it as well as on the straight plant; a step in which a cable meets or leaves the globe
    (the stiffness jumps there) costs RK4 its order there: ~1e-8 of the energy at 1 ms."""
    plant = EyePlant(WRAPPED.replace(damping=(0.0, 0.0, 0.0), deadzone=False))
    u = plant.pretension() + np.array([0.0, -0.2, 0.05, 0.2, 0.0, -0.05])
    traj = plant.rollout(np.tile(u, (1000, 1)))
    E = np.array([plant.energy(q, w, u) for q, w in zip(traj.quat, traj.omega, strict=True)])
    E0 = plant.energy([1, 0, 0, 0], [0, 0, 0], u)
    assert traj.speed.max() > 1.0
    arcs = np.array([plant.cable_paths(q)[3] for q in traj.quat])
    crossing = (np.diff(np.sign(arcs), axis=0) != 0).any(axis=1)  # step t -> t + 1
    assert crossing.sum() >= 10  # measured 21 (MR and SR)
    dE = np.abs(np.diff(E)) / E0
    # measured: per step 1.8e-13 between transitions (the straight plant on this motion:
    # 1.0e-13), 1.4e-8 in a crossing step (1.6e-10 at 8 substeps); drift 2.1e-8
    assert dE[~crossing].max() < 5.5e-13
    assert dE[crossing].max() < 4.5e-8
    assert np.abs(E - E0).max() / E0 < 6e-8


@pytest.mark.parametrize("azel", [(0.0, 0.0), (20.0, 10.0), (-25.0, -15.0)])
def test_pretension_holds_the_wrapped_eye_still(azel):
    q = rot.listing_quat(*azel)
    u = PLANT_W.pretension(q)
    np.testing.assert_allclose(PLANT_W.elastic_torque(q, u), 0.0, atol=2e-15)  # meas. 6.6e-16
    assert PLANT_W.tension(q, u).min() >= 0.1
    u2 = PLANT_W.pretension(q, method="slsqp")
    assert np.abs(u - u2).max() < 5e-14  # rad, measured 1.3e-14
    traj = EyePlant(WRAPPED.replace(deadzone=False)).rollout(np.tile(u, (300, 1)), q)
    # measured 1.0e-13 deg in 300 ms (the torque's 6.6e-16 N m residual)
    assert rot.quat_angle_deg(traj.quat, np.tile(q, (300, 1))).max() < 5e-13


def test_rest_length_is_the_primary_path_plus_d():
    np.testing.assert_allclose(WRAPPED.rest_length - WRAPPED.extra_length,  # measured 1.4e-17 m
                               PLANT_W.cable_lengths((1.0, 0.0, 0.0, 0.0)), rtol=0, atol=5.6e-17)
    extra = WRAPPED.rest_length - DEFAULT_PARAMS.rest_length
    # at primary IR (5.7 deg), SR (0.7 deg) and LR (40 deg) lie on the globe: longer paths
    assert (extra[[0, 2, 3]] > 0).all() and (extra[[1, 4, 5]] == 0).all()
    assert 3.0e-3 < extra[3] < 3.2e-3  # m, LR; measured 3.07 mm


def test_env_kernels_run_the_wrapped_plant():
    """BioEye-v0 on the wrapped plant: its trajectory is EyePlant(wrapped).rollout of the
    commands it played (the same compiled step, bit for bit) and differs from the straight
    plant's; the batched env equals single envs."""
    env = BioEyeEnv(plant_params=WRAPPED)
    env.reset(seed=0, options={"goal": (15.0, 5.0), "start": "zero"})
    rng = np.random.default_rng(4)
    played, quat = [], []
    for _ in range(25):
        _, _, done, _, info = env.step(rng.uniform(-1, 1, 6).astype(np.float32))
        played.append(info["motor_angles"])
        quat.append(info["quat"])
        if done:
            break
    U = np.repeat(np.array(played), env.n_ms, axis=0)
    # the same step kernel; compiled apart, it may contract multiply-adds differently
    np.testing.assert_allclose(PLANT_W.rollout(U).quat[env.n_ms - 1::env.n_ms], np.array(quat),
                               rtol=0, atol=1.1e-15)  # measured 0
    assert np.abs(EyePlant().rollout(U).quat[env.n_ms - 1::env.n_ms] - quat).max() > 1e-3

    N = 3
    venv = BioEyeVectorEnv(num_envs=N, plant_params=WRAPPED)
    singles = [BioEyeEnv(plant_params=WRAPPED) for _ in range(N)]
    obs, _ = venv.reset(seed=5)
    for i, e in enumerate(singles):
        np.testing.assert_array_equal(obs[i], e.reset(seed=5 + i)[0])
    for _ in range(15):
        a = rng.uniform(-1, 1, (N, 6)).astype(np.float32)
        obs, rew, term, _, _ = venv.step(a)
        for i, e in enumerate(singles):
            o, r, t, _, _ = e.step(a[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rew[i] == r
        if term.any():
            break


def test_adjoint_gradient_of_the_wrapped_plant_matches_central_differences():
    """plant-sqp's gradient (every cost term: accuracy, energy and the fixation cost with its
    torque part) on the wrapped plant, 6 random plans, against central differences along 12
    random directions each (cheaper than every entry; any wrong entry shows in all of them)."""
    env = BioEyeEnv(plant_params=WRAPPED)
    p, c = env.plant, env.cost
    C = CostParams(window=c.window, lambda_accuracy=1.0, lambda_energy=0.01,
                   omega_scale=c.omega_scale, torsion_weight=0.5, lambda_fixation=0.02,
                   fixation_tension=6.5, fixation_torque_weight=100.0).kernel_array(
                       env.control_dt_ms)
    rng = np.random.default_rng(11)

    def J(U, s0, gy, gz, T, grad):
        ja, je, jf, _, G = cost_terms_grad(p.P, p.integ_id, p.substeps, env.n_ms, s0, U,
                                           env.u_hold, gy, gz, T, C, grad)
        return ja + 0.01 * je + 0.02 * jf, G

    worst = 0.0
    eps = 1e-6
    for goal in [(10.0, 0.0), (-16.0, 11.3), (0.0, -22.6)]:
        env.reset(options={"goal": goal, "start": "zero"})
        s0 = env.start_state.to_vector()
        gy, gz = env.goal_rotvec[1], env.goal_rotvec[2]
        for _ in range(2):
            T = int(rng.integers(5, 25))
            U = np.clip(env.u_hold + rng.normal(0.0, 1.2, (T + c.window + 2, 6)), 0.05,
                        env.u_max)
            G = J(U, s0, gy, gz, T, True)[1]
            for _ in range(12):
                v = rng.normal(size=U.shape)
                fd = (J(U + eps * v, s0, gy, gz, T, False)[0]
                      - J(U - eps * v, s0, gy, gz, T, False)[0]) / (2 * eps)
                worst = max(worst, abs(np.sum(G * v) - fd) / (np.linalg.norm(G)
                                                             * np.linalg.norm(v)))
    assert worst <= 5e-10  # measured 9.4e-11 (relative to |G| |v|)


def test_dead_zone_barrier_gradient_of_the_wrapped_plant():
    """The torque rows of plant-sqp's dead-zone barrier differentiate the wrapped torque."""
    env = BioEyeEnv(plant_params=WRAPPED)
    env.reset(options={"goal": (10.0, 0.0), "start": "zero"})
    p = env.plant
    rng = np.random.default_rng(2)
    U = np.clip(env.u_hold + rng.normal(0.0, 0.5, (20, 6)), 0.05, env.u_max)
    s0 = env.start_state.to_vector()
    steps, stages = np.array([10, 30, 59, 44]), np.array([0, 1, 3, 2])
    comps = np.array([3, 4, 5, 3])
    a = np.array([1.0, 1.0, 1.0, 1.0])
    b = np.full(4, -1e-9)

    def B(X, grad=False):
        return dead_zone_barrier_grad(p.P, p.substeps, env.n_ms, s0, X, steps, stages, comps,
                                      a, b, 1e-3, grad)

    _, m_min, G = B(U, True)
    assert m_min > 0
    eps = 1e-6
    fd = np.zeros_like(U)
    for k in range(U.shape[0]):
        for m in range(6):
            Up, Um = U.copy(), U.copy()
            Up[k, m] += eps
            Um[k, m] -= eps
            fd[k, m] = (B(Up)[0] - B(Um)[0]) / (2 * eps)
    assert np.abs(G - fd).max() / np.abs(fd).max() <= 4e-9  # measured 8.7e-10


@pytest.mark.parametrize("quat", [(1.0, 0.0, 0.0, 0.0), rot.listing_quat(30.0, 0.0),
                                  rot.listing_quat(-15.0, 12.0)])
def test_linearisation_of_the_wrapped_plant(quat):
    """linear-qp's analytic Jacobians (torque and tension) on the wrapped plant against central
    differences of the compiled plant."""
    u = PLANT_W.pretension(quat)
    A1, B1, _ = LIN.continuous_matrices(PLANT_W, quat, u, "analytic")
    A2, B2, _ = LIN.continuous_matrices(PLANT_W, quat, u, "fd")
    assert np.abs(A1 - A2).max() / np.abs(A2).max() < 5e-10  # measured 1.5e-10
    assert np.abs(B1 - B2).max() / np.abs(B2).max() < 1e-9  # measured 3.2e-10
    q = np.asarray(quat, float)
    f, F_eta, _ = LIN.tension_jacobian(PLANT_W, q, u)
    np.testing.assert_allclose(f, PLANT_W.tension(q, u), rtol=0, atol=1.8e-14)  # meas. 6.2e-15
    eps = 1e-6
    for j in range(3):
        d = (PLANT_W.tension(_rotated(q, j, eps), u)
             - PLANT_W.tension(_rotated(q, j, -eps), u)) / (2 * eps)
        assert np.abs(d - F_eta[:, j]).max() < 6e-9  # N/rad, measured <= 1.8e-9


def test_cable_path_in_params_and_digest():
    """The straight digest is the one every shipped artefact records (unchanged by the new
    field); a wrapped plant has its own; bad values name the field and what is allowed."""
    straight = PlantParams(cable_path="straight")
    assert straight == DEFAULT_PARAMS and straight.digest() == DEFAULT_PARAMS.digest()
    data = Path(__file__).resolve().parents[1] / "eye_gym" / "data"
    shipped = {f.parent.name: json.loads(f.read_text())["plant_digest"]
               for f in data.glob("agents/*/metadata.json")}
    for f in data.glob("narx/narx_*.json"):
        shipped[f.stem] = json.loads(f.read_text())["plant_digest"]
    wrapped = {"ppo-wrapped", "narx_wrapped"}  # trained on the wrapped plant (docs/wrapped.md)
    assert {k for k, v in shipped.items() if v == WRAPPED.digest()} == wrapped
    assert {v for k, v in shipped.items() if k not in wrapped} == {DEFAULT_PARAMS.digest()}
    assert WRAPPED.digest() != DEFAULT_PARAMS.digest() and WRAPPED != DEFAULT_PARAMS
    assert PlantParams.from_dict(WRAPPED.to_dict()) == WRAPPED
    assert WRAPPED.to_dict()["cable_path"] == "wrapped"
    with pytest.raises(ValueError, match=r"cable_path must be one of \('straight', "
                                         r"'wrapped'\), got 'curved'"):
        PlantParams(cable_path="curved")
    with pytest.raises(ValueError, match="cable_path must be one of"):
        PlantParams(cable_path=1)
    E = np.array(DEFAULT_PARAMS.eye_points)
    E[4] *= 0.98  # IO 0.8 mm inside the globe: fine straight, an error wrapped
    PlantParams(eye_points=E)
    with pytest.raises(ValueError, match=r"eye_points: with cable_path='wrapped' every point "
                                         r"must lie on or outside the globe .* for IO"):
        PlantParams(eye_points=E, cable_path="wrapped")
    H = np.array(DEFAULT_PARAMS.head_points)
    H[5] *= 0.3 / np.linalg.norm(H[5]) * 0.1  # SO's routing point 30 mm from the centre
    with pytest.raises(ValueError, match=r"head_points: .* outside the globe .* got 0.03 m for SO"):
        PlantParams(cable_path="wrapped", head_points=H)
    # an insertion exactly on the sphere: tangent length 0, the path starts on the globe
    r = np.linalg.norm(DEFAULT_PARAMS.eye_points, axis=1)
    on = EyePlant(PlantParams(cable_path="wrapped", eye_radius=float(r.min())))  # SO on it
    L, A, D, arc = on.cable_paths(rot.listing_quat(0.0, 30.0))
    assert arc[5] > 0 and on.P[K._TE + 5] == 0.0  # SO wraps, from a zero-length tangent
    assert np.isfinite(L).all() and np.isfinite(A).all() and np.isfinite(D).all()
    # it leaves its insertion along the globe: its direction is tangent to the sphere
    assert abs(D[5] @ DEFAULT_PARAMS.eye_points[5]) < 1e-17  # m, measured 2.4e-18


COST_ROUNDING = ("plan_J",)
"""Frozen outputs computed by the cost module's arithmetic rather than the plant's."""


def test_straight_path_is_the_previous_kernel(tmp_path):
    """The default (straight) plant gives the outputs of the kernels before cable_path existed
    (tests/data/straight_frozen.npz, written by tests/data/straight_frozen.py at 62d4cb0): torques,
    tensions, every integrator's step, case-2 rollouts, the adjoint's cost, states and gradient, and
    the pretension. Bit for bit on the machine and toolchain that froze them, compiled afresh for
    that CPU (no NUMBA_CPU_NAME or NPY_DISABLE_CPU_FEATURES override: CI's generic run skips this
    part) in a fresh numba cache in a subprocess (a kernel loaded from the cache is linked without
    cross-function optimisation, and its multiply-adds may round differently, so only a fresh
    compile is the frozen file's condition). Everywhere, in this process, to 1e-12 relative (~5000
    ulps: no change of the model is that small). The adjoint's cost value (``plan_J``) is the cost
    module's arithmetic, not the plant's: the packed cost of the compiled kernels (issue 23) rounds
    it differently in the last bits (the kernels are compiled with fastmath), so it is held to the
    1e-12 only."""
    sys.path.insert(0, str(DATA))
    try:
        import straight_frozen as sf
    finally:
        sys.path.remove(str(DATA))
    d = np.load(DATA / "straight_frozen.npz")
    x = {k: d[k] for k in ("Q", "W", "U")}
    out = sf.outputs(EyePlant(), EyePlant(integrator="reference"), x)
    for k, v in out.items():
        np.testing.assert_allclose(v, d[k], rtol=1e-12, atol=1e-12 * np.abs(d[k]).max(),
                                   err_msg=k)
    if str(d["host"]) != sf.host() or not sf.default_target():
        return
    code = (f"import sys; sys.path.insert(0, {str(DATA)!r}); import numpy as np; "
            "import straight_frozen as sf; from eye_gym.plant import EyePlant; "
            f"d = np.load({str(DATA / 'straight_frozen.npz')!r}); "
            "x = {k: d[k] for k in ('Q', 'W', 'U')}; "
            "out = sf.outputs(EyePlant(), EyePlant(integrator='reference'), x); "
            f"bad = [k for k, v in out.items() if k not in {COST_ROUNDING!r} "
            "and not np.array_equal(v, d[k])]; "
            "print('differ:', bad); sys.exit(1 if bad else 0)")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       cwd=Path(__file__).resolve().parents[1], timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr[-2000:]


def test_wrapping_statistics_in_listings_plane():
    """The issue's independent model: in Listing's plane within 40 deg the straight LR cable
    passes through the globe at every orientation and the others at some; the wrapped path is
    longer by up to ~16 mm (LR) and 1-4 mm for the others."""
    ps = EyePlant()
    az, el = np.meshgrid(np.linspace(-40, 40, 41), np.linspace(-40, 40, 41))
    keep = np.hypot(az, el) <= 40.0
    through = np.zeros(6)
    extra = np.zeros(6)
    for a, e in zip(az[keep], el[keep], strict=True):
        q = rot.listing_quat(a, e)
        arc = PLANT_W.cable_paths(q)[3]
        through += arc > 0
        extra = np.maximum(extra, PLANT_W.cable_lengths(q) - ps.cable_lengths(q))
    frac = dict(zip(CABLES, through / keep.sum(), strict=True))
    # measured on this 2-deg grid (1257 orientations): IR 0.60, MR 0.40, SR 0.52, LR 1, IO 0.26,
    # SO 0.27 (the issue: IR 0.59, SR 0.51, MR 0.43, IO 0.30, SO 0.30)
    assert frac["LR"] == 1.0 and all(0.2 < frac[c] < 0.7 for c in CABLES if c != "LR")
    # measured max extra length: LR 16.3 mm, the others 0.7-3.6 mm (the issue: 16.1, 1-4 mm)
    assert 15.5e-3 < extra[3] < 17e-3 and (0.5e-3 < np.delete(extra, 3)).all()
    assert (np.delete(extra, 3) < 4.5e-3).all()
