"""Episode set-up shared by the single and the batched env: starts, goals, pretension."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from eye_gym import rotations as rot
from eye_gym.plant import EyePlant

START_MODES = ("zero", "random", "continuous", "chain")


class PretensionCache:
    """Pretension (Eq. 22) per start orientation; primary position is solved once."""

    def __init__(self, plant: EyePlant, theta: float, u_max: float) -> None:
        self.plant = plant
        self.theta = theta
        self.u_max = u_max
        self._primary = plant.pretension((1.0, 0.0, 0.0, 0.0), theta=theta, u_max=u_max)
        self._primary.setflags(write=False)

    @property
    def primary(self) -> np.ndarray:
        """The (read-only) pretension at primary position."""
        return self._primary

    def __call__(self, quat: np.ndarray) -> np.ndarray:
        q = rot.quat_canonical(np.asarray(quat, float))
        if q[0] == 1.0 and not q[1:].any():
            return self._primary.copy()
        return self.plant.pretension(q, theta=self.theta, u_max=self.u_max)


PRIMARY_QUAT = np.array([1.0, 0.0, 0.0, 0.0])
"""Primary position (identity orientation); read-only, copy before writing."""
PRIMARY_QUAT.setflags(write=False)
_PRIMARY_GAZE = np.array([1.0, 0.0, 0.0])


def eccentricity_deg(gaze: np.ndarray) -> float:
    """Angle (deg) between a gaze direction and primary gaze (+x)."""
    return float(rot.angle_between_deg(np.asarray(gaze, float), _PRIMARY_GAZE))


def check_in_range(az_el, range_deg: float, what: str) -> np.ndarray:
    az_el = np.asarray(az_el, float).ravel()
    if az_el.shape != (2,) or not np.all(np.isfinite(az_el)):
        raise ValueError(f"{what} must be (azimuth_deg, elevation_deg), got {az_el.tolist()}")
    ecc = eccentricity_deg(rot.azel_to_gaze(*az_el))
    if ecc > range_deg + 1e-9:
        raise ValueError(
            f"{what} (azimuth {az_el[0]:.2f}, elevation {az_el[1]:.2f}) deg is {ecc:.1f} deg from "
            f"primary position, outside the oculomotor range of {range_deg:g} deg")
    return az_el


@njit(cache=True)
def _offset(gx, gy, gz, amplitude_deg, direction_deg):
    """Unit gaze ``amplitude_deg`` from (gx, gy, gz) along the great circle leaving it in
    ``direction_deg`` (0 = rightward, 90 = up) of its tangent plane."""
    # rightward tangent e_h = g x z, upward e_v = e_h x g
    hx, hy = gy, -gx
    n = math.hypot(hx, hy)
    if n > 1e-9:
        hx, hy = hx / n, hy / n
    else:
        hx, hy = 0.0, -1.0
    vx, vy, vz = hy * gz, -hx * gz, hx * gy - hy * gx
    A = math.radians(amplitude_deg)
    ph = math.radians(direction_deg)
    ca, sa, cp, sp = math.cos(A), math.sin(A), math.cos(ph), math.sin(ph)
    ox = ca * gx + sa * (cp * hx + sp * vx)
    oy = ca * gy + sa * (cp * hy + sp * vy)
    oz = ca * gz + sa * sp * vz
    s = math.sqrt(ox * ox + oy * oy + oz * oz)
    return ox / s, oy / s, oz / s


@njit(cache=True)
def _goal_draw(gx, gy, gz, amplitude_deg, direction_deg):
    """(eccentricity, azimuth, elevation) deg of the offset gaze: the hot part of a reset."""
    ox, oy, oz = _offset(gx, gy, gz, amplitude_deg, direction_deg)
    return (math.degrees(math.atan2(math.hypot(oy, oz), ox)), math.degrees(math.atan2(-oy, ox)),
            math.degrees(math.atan2(oz, math.hypot(ox, oy))))


def offset_gaze(gaze: np.ndarray, amplitude_deg: float, direction_deg: float) -> np.ndarray:
    """Gaze ``amplitude_deg`` away from ``gaze`` in ``direction_deg`` (0 = rightward, 90 = up),
    exactly: along the great circle leaving ``gaze`` in that direction of its tangent plane."""
    g = np.asarray(gaze, float)
    return np.array(_offset(g[0], g[1], g[2], float(amplitude_deg), float(direction_deg)))


def sample_goal(rng: np.random.Generator, start_quat: np.ndarray, amp_range: tuple[float, float],
                range_deg: float, max_tries: int = 1000) -> np.ndarray:
    """Goal (azimuth, elevation) deg: amplitude uniform in ``amp_range`` deg from the start gaze,
    direction uniform; redrawn until it lies inside the oculomotor range."""
    if start_quat[0] == 1.0:  # primary position (the common case): gaze +x
        gx, gy, gz = 1.0, 0.0, 0.0
    else:
        g0 = rot.gaze_direction(start_quat)
        gx, gy, gz = float(g0[0]), float(g0[1]), float(g0[2])
    lo, hi = amp_range
    for _ in range(max_tries):
        amp = rng.uniform(lo, hi)
        direction = rng.uniform(0.0, 360.0)
        ecc, az, el = _goal_draw(gx, gy, gz, amp, direction)
        if ecc <= range_deg:
            return np.array([az, el])
    raise RuntimeError("could not draw a goal inside the oculomotor range")


def sample_start(rng: np.random.Generator, max_deg: float) -> np.ndarray:
    """A resting eccentric orientation in Listing's plane, uniform over the disc of gaze
    eccentricities up to ``max_deg``."""
    ecc = max_deg * np.sqrt(rng.uniform())
    direction = rng.uniform(0.0, 360.0)
    g = offset_gaze(np.array([1.0, 0.0, 0.0]), ecc, direction)
    az, el = rot.gaze_to_azel(g)
    return rot.listing_quat(az, el)


def resolve_start(start, rng, last_quat, max_deg: float) -> np.ndarray:
    """Start quaternion from a mode name, an (azimuth, elevation) pair or a quaternion."""
    if isinstance(start, str):
        if start == "zero":
            return np.array([1.0, 0.0, 0.0, 0.0])
        if start == "random":
            return sample_start(rng, max_deg)
        if start == "continuous":
            return np.array([1.0, 0.0, 0.0, 0.0]) if last_quat is None else last_quat.copy()
        if start == "chain":
            raise ValueError("start 'chain' is supported by the single env only")
        raise ValueError(
            f"start must be one of {START_MODES}, (az, el) or a quaternion; got {start!r}")
    a = np.asarray(start, float).ravel()
    if a.shape == (2,):
        return rot.listing_quat(a[0], a[1])
    if a.shape == (4,) and np.all(np.isfinite(a)) and np.linalg.norm(a) > 0:
        return rot.quat_canonical(a)
    raise ValueError(f"start must be one of {START_MODES}, (az, el) or a quaternion; got {start!r}")
