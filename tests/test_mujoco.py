"""MuJoCo as an independent check of the plant (issue 21 item 2): eye_gym.plant.mjcf.

MuJoCo computes the same physics with its own code: the tendon paths (its sphere wrap), their
Jacobians, the rigid-body dynamics of a ball joint and its own RK4. The tests that build the
model need the optional ``mujoco`` package (``pip install eye_gym[mujoco]``; the dev extra
installs it) and skip only where it is not importable.
"""

from __future__ import annotations

import numpy as np
import pytest

from eye_gym import rotations as rot
from eye_gym.params import CABLES, PlantParams
from eye_gym.plant import EyePlant
from eye_gym.plant.mjcf import MujocoEye, mjcf

PATHS = ("straight", "wrapped")


def random_quats(n: int, seed: int, max_deg: float = 45.0) -> np.ndarray:
    """``n`` orientations: random axes, angles uniform in [0, max_deg] (torsion included)."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    half = np.radians(rng.uniform(0.0, max_deg, n)) / 2
    return np.hstack([np.cos(half)[:, None], np.sin(half)[:, None] * axis])


def test_mjcf_is_written_from_the_params_without_mujoco():
    """The document (no MuJoCo needed): six tendons E -> H, the globe in the path of each only
    when wrapped, spring lengths l0 - d and stiffness k / l0 written exactly."""
    p = PlantParams(cable_path="wrapped", cable_k=25.0)
    xml = mjcf(p)
    assert p.digest() in xml and 'integrator="RK4"' in xml
    assert xml.count("<spatial ") == 6 and xml.count('<geom geom="globe"/>') == 6
    assert mjcf(p.replace(cable_path="straight")).count('<geom geom="globe"/>') == 0
    free0 = p.rest_length - p.extra_length
    for m, c in enumerate(CABLES):
        assert f'springlength="0 {float(free0[m])!r}"' in xml
        assert f'stiffness="{25.0 / float(p.rest_length[m])!r}"' in xml
        assert f'name="E_{c}" pos="{" ".join(repr(float(v)) for v in p.eye_points[m])}"' in xml
    with pytest.raises(TypeError, match="params must be a PlantParams"):
        mjcf({"cable_k": 20.0})


@pytest.mark.parametrize("path", PATHS)
def test_lengths_and_moment_arms_agree_with_mujoco(path):
    """1,500 orientations within 45 deg (torsion included): MuJoCo's tendon lengths and minus
    its tendon Jacobian (per unit of eye-frame angular velocity) against ours."""
    pytest.importorskip("mujoco")
    p = PlantParams(cable_path=path)
    plant, mj = EyePlant(p), MujocoEye(p)
    dl = da = 0.0
    n_wrap = 0
    for q in random_quats(1500, 7):
        L, A = mj.geometry(q)
        ours_L, ours_A, _, arc = plant.cable_paths(q)
        n_wrap += int((arc > 0).sum())
        dl = max(dl, np.abs(L - ours_L).max())
        da = max(da, np.abs(A - ours_A).max())
    # lengths ~0.1 m (ulp 1.4e-17), arms ~0.04 m, some 30 operations; measured: straight
    # 5.6e-17 m and 2.8e-17 m, wrapped 5.6e-17 m and 3.5e-17 m (the issue asks for 1e-9 m)
    assert dl <= 4.5e-16 and da <= 4.5e-16
    assert (n_wrap > 3000) == (path == "wrapped")  # measured 4,458 wrapping cables of 9,000


def _pulse_step(plant: EyePlant, start, goal, T: int = 300, pulse_ms: int = 30,
                gain: float = 2.5):
    """A 300-ms pulse-step saccade: the pretension of the goal, preceded by ``gain`` times the
    change for ``pulse_ms`` ms; returns (start quaternion, commands (T, 6))."""
    q0 = rot.listing_quat(*start)
    u0, u1 = plant.pretension(q0), plant.pretension(rot.listing_quat(*goal))
    U = np.tile(u1, (T, 1))
    U[:pulse_ms] = u0 + gain * (u1 - u0)
    return q0, U


SACCADES = [((0, 0), (20, 0)), ((0, 0), (-20, 0)), ((0, 0), (0, 20)), ((0, 0), (0, -20)),
            ((10, -10), (-15, 15)), ((-20, 5), (15, -10))]


@pytest.mark.parametrize("params", [
    PlantParams(deadzone=False),
    PlantParams(cable_path="wrapped", deadzone=False),
    # other parameters, anisotropic damping included: the model is written from them
    PlantParams(cable_path="wrapped", deadzone=False, damping=(0.03, 0.04, 0.05),
                eye_radius=0.0385, cable_k=25.0),
], ids=["straight", "wrapped", "wrapped-other-params"])
def test_saccades_agree_with_mujoco(params):
    """Six 300-ms pulse-step saccades (horizontal, vertical, oblique; peak speeds 75-1100
    deg/s), dead zone off: our RK4 at 1 ms against mj_step (MuJoCo's RK4 at 1 ms, its ball
    joint's quaternion and body-frame angular velocity)."""
    pytest.importorskip("mujoco")
    plant, mj = EyePlant(params), MujocoEye(params)
    worst_deg = worst_w = 0.0
    for start, goal in SACCADES:
        q0, U = _pulse_step(plant, start, goal)
        tr = plant.rollout(U, q0)
        q, w = mj.rollout(U, q0)
        assert np.degrees(tr.speed.max()) > 70.0  # a saccade, not a drift
        worst_deg = max(worst_deg, rot.quat_angle_deg(tr.quat, q).max())
        worst_w = max(worst_w, np.abs(tr.omega - w).max())
    # measured (deg, rad/s): straight 1.9e-8, 2.7e-8; wrapped 3.2e-8, 4.7e-8; other params
    # 5.6e-8, 9.8e-8: the two RK4 variants' (quaternion as 4-vector vs exponential map)
    # truncation errors, not rounding; the issue asks for 1e-3 deg
    assert worst_deg <= 2e-7 and worst_w <= 3e-7
