"""Orientation conversions, all in one place. Never Euler angles.

Conventions (head frame: x forward, y left, z up; see :mod:`eye_gym.params`):

* quaternion ``q = (w, x, y, z)``, scalar first, unit norm, canonical sign ``w >= 0``; it rotates
  eye-frame vectors into the head frame (``v_head = R(q) v_eye``).
* rotation vector ``r = tan(rho / 2) n`` (the paper's state, unit "rad/2"): ``r = q_vec / q_w``.
* axis-angle ``(n, rho)`` with ``rho`` in rad.
* gaze: the eye's x axis in the head frame; azimuth (deg, rightward positive, i.e. towards -y)
  and elevation (deg, upward positive): ``g = (cos el cos az, -cos el sin az, sin el)``.

All functions accept arrays with the component axis last and broadcast over leading axes.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "quat_mul", "quat_conj", "quat_normalize", "quat_canonical", "quat_to_rotvec",
    "rotvec_to_quat", "quat_to_axis_angle", "axis_angle_to_quat", "quat_to_matrix",
    "matrix_to_quat", "rotate", "gaze_direction", "gaze_to_azel", "azel_to_gaze",
    "listing_rotvec", "listing_quat", "rotvec_to_deg", "angle_between_deg", "quat_angle_deg",
]


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b``."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


def quat_conj(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_canonical(q: np.ndarray) -> np.ndarray:
    """Unit quaternion with ``w >= 0`` (the reference simulator's sign convention)."""
    q = np.asarray(q, float)
    if q.ndim == 1:  # fast path for the env's reset
        n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        return q / (n if q[0] >= 0 else -n)
    q = quat_normalize(q)
    return np.where(q[..., :1] < 0, -q, q)


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector ``tan(rho/2) n`` (rad/2). Undefined at rho = 180 deg (w = 0)."""
    q = quat_canonical(q)
    return q[..., 1:] / q[..., :1]


def rotvec_to_quat(r: np.ndarray) -> np.ndarray:
    r = np.asarray(r, float)
    w = np.ones(r.shape[:-1] + (1,))
    return quat_normalize(np.concatenate([w, r], axis=-1))


def quat_to_axis_angle(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit axis ``n`` (x axis where the angle is 0) and angle ``rho`` in [0, pi] rad."""
    q = quat_canonical(q)
    s = np.linalg.norm(q[..., 1:], axis=-1)
    rho = 2.0 * np.arctan2(s, q[..., 0])
    safe = np.where(s > 1e-300, s, 1.0)[..., None]
    n = np.where(s[..., None] > 1e-300, q[..., 1:] / safe, np.array([1.0, 0.0, 0.0]))
    return n, rho


def axis_angle_to_quat(n: np.ndarray, rho: np.ndarray) -> np.ndarray:
    n = np.asarray(n, float)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(rho, float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * n], axis=-1)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=-2)


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Quaternion (w >= 0) of a rotation matrix (Shepperd's method, stable for all angles)."""
    R = np.asarray(R, float)
    flat = R.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for i, m in enumerate(flat):
        tr = np.trace(m)
        if tr > 0:
            s = 2.0 * np.sqrt(1.0 + tr)
            out[i] = (0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s,
                      (m[1, 0] - m[0, 1]) / s)
        else:
            k = int(np.argmax(np.diag(m)))
            j, l_ = (k + 1) % 3, (k + 2) % 3
            s = 2.0 * np.sqrt(1.0 + m[k, k] - m[j, j] - m[l_, l_])
            v = np.empty(3)
            v[k] = 0.25 * s
            v[j] = (m[j, k] + m[k, j]) / s
            v[l_] = (m[l_, k] + m[k, l_]) / s
            out[i] = ((m[l_, j] - m[j, l_]) / s, *v)
    return quat_canonical(out.reshape(R.shape[:-2] + (4,)))


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate eye-frame vectors ``v`` into the head frame."""
    return np.einsum("...ij,...j->...i", quat_to_matrix(q), np.asarray(v, float))


def gaze_direction(q: np.ndarray) -> np.ndarray:
    """Unit gaze vector (the eye's x axis) in the head frame."""
    q = np.asarray(q, float)
    if q.ndim == 1:  # fast path: first column of R(q)
        w, x, y, z = (float(v) for v in q / math.sqrt(float(q @ q)))
        return np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])
    return quat_to_matrix(q)[..., :, 0]


def gaze_to_azel(g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth (deg, rightward +) and elevation (deg, upward +) of a gaze vector."""
    g = np.asarray(g, float)
    az = np.degrees(np.arctan2(-g[..., 1], g[..., 0]))
    el = np.degrees(np.arctan2(g[..., 2], np.hypot(g[..., 0], g[..., 1])))
    return az, el


def azel_to_gaze(az_deg, el_deg) -> np.ndarray:
    az = np.radians(np.asarray(az_deg, float))
    el = np.radians(np.asarray(el_deg, float))
    return np.stack([np.cos(el) * np.cos(az), -np.cos(el) * np.sin(az), np.sin(el)], axis=-1)


def listing_rotvec(az_deg, el_deg) -> np.ndarray:
    """Zero-torsion rotation vector (r_x = 0) whose gaze points at (azimuth, elevation).

    This is the paper's goal ``x_G = (0, G_y, G_z)``: the single rotation from primary position
    about an axis in the y-z plane (Listing's plane of the laboratory frame).
    """
    if np.ndim(az_deg) == 0 and np.ndim(el_deg) == 0:  # fast path for the env's reset
        az, el = math.radians(float(az_deg)), math.radians(float(el_deg))
        gx, gy, gz = math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az), math.sin(el)
        s = math.hypot(gy, gz)
        if s < 1e-300:
            return np.zeros(3)
        t = math.tan(0.5 * math.atan2(s, gx)) / s
        return np.array([0.0, -gz * t, gy * t])
    g = azel_to_gaze(az_deg, el_deg)
    rho = np.arccos(np.clip(g[..., 0], -1.0, 1.0))
    axis = np.stack([np.zeros_like(rho), -g[..., 2], g[..., 1]], axis=-1)
    s = np.linalg.norm(axis, axis=-1, keepdims=True)
    axis = np.where(s > 1e-300, axis / np.where(s > 1e-300, s, 1.0), 0.0)
    return np.tan(rho / 2.0)[..., None] * axis


def listing_quat(az_deg, el_deg) -> np.ndarray:
    return rotvec_to_quat(listing_rotvec(az_deg, el_deg))


def rotvec_to_deg(r: np.ndarray) -> np.ndarray:
    """Per-component degrees of a rotation vector, 2 atan(r) 180/pi (the paper's plots)."""
    return np.degrees(2.0 * np.arctan(np.asarray(r, float)))


def angle_between_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (deg) between unit vectors, accurate for small angles."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    if a.ndim == 1 and b.ndim == 1:  # fast path
        cx = a[1] * b[2] - a[2] * b[1]
        cy = a[2] * b[0] - a[0] * b[2]
        cz = a[0] * b[1] - a[1] * b[0]
        return math.degrees(math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), float(a @ b)))
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)))


def quat_angle_deg(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Rotation angle (deg) of the relative rotation between two orientations."""
    _, rho = quat_to_axis_angle(quat_mul(quat_conj(q1), q2))
    return np.degrees(rho)
