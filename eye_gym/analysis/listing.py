"""Listing's plane: fit, rotation into Listing's coordinates, torsion per amplitude bin.

* **Fit** (paper Section II-A): least squares r_x = a r_y + b r_z + c over all samples of all
  saccades of a set (rotation vectors in rad/2).
* **Listing's coordinates**: the change of reference frame Q that turns the plane's normal
  n = (1, -a, -b) into the x axis. Under a change of frame a rotation vector rotates like a
  vector (R -> Q R Q^T gives r -> Q r), so the plane maps to r_x = const. Q = R_y(beta) R_z(alpha)
  with alpha = atan(a) (the rotation about z that the paper reports: 1.45 / 2.15 deg for its
  linear controller, 15.2 / 18.11 deg for its nonlinear one) and beta = atan2(-b, sqrt(1 + a^2))
  (about y, the tilt in the xz view). ``tilt_deg`` is the angle between n and the x axis.
* **Torsion in Listing's coordinates**: the signed distance of each sample from the fitted
  plane, (r_x - a r_y - b r_z - c) / |n| (rad/2), shown in degrees as 2 atan(.). A set that lies
  exactly in any plane has zero torsion everywhere in its own Listing coordinates.
* **Table III**: per bin of target amplitude (< 10, 10-20, 20-35 deg), the STD (``np.std`` over
  all samples of the bin's saccades) and the maximum absolute value of that torsion (deg).
* **Populations** (:data:`POPULATIONS`, :func:`population_tables`): the fit and the table are
  made twice. ``"end"`` (primary): the end orientation of each saccade (the last sample of its
  record, the fixation held after the accuracy window), one per saccade: Listing's law is a law
  of fixations. ``"trajectory"``: every sample of every saccade with its start (the paper's
  Table III, which pools the movements too); its many samples near the start dilute the bins.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from eye_gym import rotations as rot

AMPLITUDE_BINS_DEG: tuple[tuple[float, float], ...] = ((0.0, 10.0), (10.0, 20.0), (20.0, 35.0))
"""Table III's amplitude bins (deg), lower bound inclusive."""


@dataclass(frozen=True)
class ListingFit:
    """Least-squares plane r_x = a r_y + b r_z + c and the rotation into Listing's coordinates.

    Attributes: ``a``, ``b`` (dimensionless), ``c`` (rad/2), ``rotation_z_deg`` = atan(a),
    ``rotation_y_deg`` = atan2(-b, sqrt(1 + a^2)), ``tilt_deg`` (angle of the plane normal from x),
    ``rms_deg`` (RMS distance of the samples from the plane, deg), ``r2`` of the fit (NaN when
    r_x does not vary), ``n`` samples.
    """

    a: float
    b: float
    c: float
    rotation_z_deg: float
    rotation_y_deg: float
    tilt_deg: float
    rms_deg: float
    r2: float
    n: int

    @property
    def normal(self) -> np.ndarray:
        n = np.array([1.0, -self.a, -self.b])
        return n / np.linalg.norm(n)

    def rotation_matrix(self) -> np.ndarray:
        """Q = R_y(beta) R_z(alpha): head frame -> Listing's frame (Q @ normal = e_x)."""
        al = np.radians(self.rotation_z_deg)
        be = np.radians(self.rotation_y_deg)
        Rz = np.array([[np.cos(al), -np.sin(al), 0.0], [np.sin(al), np.cos(al), 0.0],
                       [0.0, 0.0, 1.0]])
        Ry = np.array([[np.cos(be), 0.0, np.sin(be)], [0.0, 1.0, 0.0],
                       [-np.sin(be), 0.0, np.cos(be)]])
        return Ry @ Rz

    def to_listing(self, rotvec: np.ndarray) -> np.ndarray:
        """Rotation vectors (.., 3) in Listing's coordinates (Q r, offset c removed from x)."""
        r = np.asarray(rotvec, float) @ self.rotation_matrix().T
        return r - np.array([self.c / np.linalg.norm([1.0, self.a, self.b]), 0.0, 0.0])

    def torsion_deg(self, rotvec: np.ndarray) -> np.ndarray:
        """Signed torsion (deg) of rotation vectors relative to the fitted plane."""
        r = np.asarray(rotvec, float)
        d = (r[..., 0] - self.a * r[..., 1] - self.b * r[..., 2] - self.c) / \
            np.linalg.norm([1.0, self.a, self.b])
        return rot.rotvec_to_deg(d)

    def primary_gaze(self) -> np.ndarray:
        """The primary direction of the fitted plane (unit gaze vector, head frame).

        Half-angle rule (exact in rotation-vector coordinates): orientations that obey
        Listing's law about a primary position P, written as rotation vectors from a reference
        R_0 in the set (here straight ahead, identity), lie in a plane whose normal bisects the
        reference gaze (x) and P's gaze. So P's gaze is x turned towards the normal by twice the
        tilt (NaN for a NaN fit); its azimuth is about twice ``rotation_z_deg``."""
        n = self.normal
        x = np.array([1.0, 0.0, 0.0])
        axis = np.cross(x, n)
        s = float(np.linalg.norm(axis))
        if not np.isfinite(s):
            return np.full(3, np.nan)
        if s < 1e-15:
            return x
        return rot.rotate(rot.axis_angle_to_quat(axis / s, 2.0 * np.radians(self.tilt_deg)), x)

    @property
    def primary_azel_deg(self) -> tuple[float, float]:
        """(azimuth, elevation) deg of :meth:`primary_gaze` (rightward, upward positive)."""
        az, el = rot.gaze_to_azel(self.primary_gaze())
        return float(az), float(el)

    def to_dict(self) -> dict:
        return asdict(self)


def fit_listing_plane(rotvec: np.ndarray) -> ListingFit:
    """Least-squares fit of r_x = a r_y + b r_z + c to rotation vectors (N, 3) rad/2."""
    r = np.asarray(rotvec, float).reshape(-1, 3)
    if len(r) < 3 or not np.all(np.isfinite(r)):
        raise ValueError("Listing's-plane fit needs at least 3 finite rotation vectors")
    X = np.column_stack([r[:, 1], r[:, 2], np.ones(len(r))])
    # an ill-posed fit (all samples on a line) gets the minimum-norm solution from lstsq
    coef, *_ = np.linalg.lstsq(X, r[:, 0], rcond=None)
    a, b, c = (float(x) for x in coef)
    resid = r[:, 0] - X @ coef
    ss_tot = float(np.sum((r[:, 0] - r[:, 0].mean()) ** 2))
    r2 = 1.0 - float(np.sum(resid**2)) / ss_tot if ss_tot > 1e-24 else float("nan")
    norm = float(np.linalg.norm([1.0, a, b]))
    return ListingFit(
        a=a, b=b, c=c,
        rotation_z_deg=float(np.degrees(np.arctan(a))),
        rotation_y_deg=float(np.degrees(np.arctan2(-b, np.hypot(1.0, a)))),
        tilt_deg=float(np.degrees(np.arccos(1.0 / norm))),
        rms_deg=float(np.sqrt(np.mean(rot.rotvec_to_deg(resid / norm) ** 2))),
        r2=r2, n=len(r))


def torsion_table(torsion_per_saccade: Sequence[np.ndarray], amplitudes_deg: Sequence[float],
                  bins: Sequence[tuple[float, float]] = AMPLITUDE_BINS_DEG) -> list[dict]:
    """Table III rows: torsion STD and max |torsion| (deg) over all samples of the saccades
    whose amplitude falls in each bin; a last row counts saccades outside every bin.

    Args:
        torsion_per_saccade: per saccade, its torsion samples (deg).
        amplitudes_deg: per saccade, the amplitude used for binning (deg).
    """
    if len(torsion_per_saccade) != len(amplitudes_deg):
        raise ValueError("one amplitude per saccade is needed")
    amps = np.asarray(amplitudes_deg, float)
    rows = []
    used = np.zeros(len(amps), bool)
    for lo, hi in bins:
        sel = (amps >= lo) & (amps < hi)
        used |= sel
        if np.any(sel):
            t = np.concatenate([np.asarray(torsion_per_saccade[i], float)
                                for i in np.flatnonzero(sel)])
            std, mx = float(np.std(t)), float(np.max(np.abs(t)))
        else:
            std = mx = float("nan")
        rows.append({"bin": bin_label(lo, hi), "lo_deg": lo, "hi_deg": hi,
                     "n_saccades": int(sel.sum()), "std_deg": std, "max_deg": mx})
    rows.append({"bin": "outside", "lo_deg": float("nan"), "hi_deg": float("nan"),
                 "n_saccades": int((~used).sum()), "std_deg": float("nan"),
                 "max_deg": float("nan")})
    return rows


def bin_label(lo: float, hi: float) -> str:
    return f"<{hi:g}" if lo <= 0 else f"{lo:g}-{hi:g}"


POPULATIONS: dict[str, str] = {"end": "end orientations", "trajectory": "trajectory samples"}
"""The two populations of every Listing's-plane fit and torsion table, primary first, with the
label that every table and figure prints (module docstring)."""


def nan_fit(n: int) -> ListingFit:
    """The fit of a population too small to fit (fewer than 3 orientations): all NaN."""
    nan = float("nan")
    return ListingFit(nan, nan, nan, nan, nan, nan, nan, nan, int(n))


def population_tables(rotvec_per_saccade: Sequence[np.ndarray],
                      amplitudes_deg: Sequence[float]) -> dict[str, dict]:
    """Listing's plane and Table III of both populations.

    Args:
        rotvec_per_saccade: per saccade, its rotation vectors (n_i, 3) rad/2, the start first
            and the end orientation last.
        amplitudes_deg: per saccade, the amplitude used for binning (deg).

    Returns:
        ``{"end": ..., "trajectory": ...}`` (:data:`POPULATIONS`), each a dict with ``label``,
        ``listing`` (:class:`ListingFit` as a dict, NaN where fewer than 3 orientations),
        ``primary_azel_deg`` (:meth:`ListingFit.primary_azel_deg`),
        ``rotation_z_by_parametrisation`` (:func:`parametrisation_check`),
        ``torsion_listing`` (:func:`torsion_table` of the torsion relative to that population's
        own plane) and ``torsion_lab`` (of the lab-frame torsion 2 atan r_x).
    """
    per = {"end": [np.asarray(r, float).reshape(-1, 3)[-1:] for r in rotvec_per_saccade],
           "trajectory": [np.asarray(r, float).reshape(-1, 3) for r in rotvec_per_saccade]}
    out = {}
    for name, rs in per.items():
        allr = np.concatenate(rs) if rs else np.zeros((0, 3))
        fit = fit_listing_plane(allr) if len(allr) >= 3 else nan_fit(len(allr))
        out[name] = {"label": POPULATIONS[name], "listing": fit.to_dict(),
                     "primary_azel_deg": list(fit.primary_azel_deg),
                     "rotation_z_by_parametrisation": parametrisation_check(allr),
                     "torsion_listing": torsion_table([fit.torsion_deg(r) for r in rs],
                                                      amplitudes_deg),
                     "torsion_lab": torsion_table([rot.rotvec_to_deg(r[:, 0]) for r in rs],
                                                  amplitudes_deg)}
    return out


PARAMETRISATIONS: tuple[str, ...] = ("rotation vector tan(rho/2) n", "quaternion sin(rho/2) n",
                                     "rotation angle rho n")


def parametrisation_check(rotvec: np.ndarray) -> dict[str, float]:
    """The plane's rotation about z (deg) fitted in three parametrisations of the same
    orientations (:data:`PARAMETRISATIONS`): the rotation vector (the fit's own), the quaternion
    vector part and the rotation-angle vector. A set that obeys Listing's law lies in one plane
    through the origin in all three (every rotation axis lies in it), so a rotation that differs
    between them is an artefact of the coordinates, not of the orientations. NaN with fewer
    than 3 orientations."""
    r = np.asarray(rotvec, float).reshape(-1, 3)
    if len(r) < 3:
        return dict.fromkeys(PARAMETRISATIONS, float("nan"))
    n, rho = rot.quat_to_axis_angle(rot.rotvec_to_quat(r))
    vecs = (r, np.sin(rho / 2)[:, None] * n, rho[:, None] * n)
    return {name: fit_listing_plane(v).rotation_z_deg
            for name, v in zip(PARAMETRISATIONS, vecs, strict=True)}
