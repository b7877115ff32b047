"""Physical parameters of the cable-driven eye: one immutable, documented object.

Every default is a number of the authors' own MATLAB simulator of the ORIENT eye
(``akhilj95/Orient-eye-simulator``, files ``physics.m`` and ``eye_torque.m``) as transcribed in
``shared/reference/eye-plant.md``. The paper (arXiv 2203.00488, Eqs. (1)-(5)) gives the equations
but not the numbers.

Frames: head-fixed, right eye, right-handed; x forward (primary gaze, torsion axis), y left
(medial side), z up. Cable order everywhere: IR, MR, SR, LR, IO, SO.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from eye_gym.checks import is_real_number, real_array

CABLES: tuple[str, ...] = ("IR", "MR", "SR", "LR", "IO", "SO")
"""Motor / cable order used by every array in the package."""

CABLE_PATHS: tuple[str, ...] = ("straight", "wrapped")
"""The values of :attr:`PlantParams.cable_path`."""

PRIMARY_PATH_LENGTH: dict[str, Callable[[PlantParams], np.ndarray]] = {}
"""``cable_path`` -> the (6,) path lengths E -> H (m) at primary position (R = I), for the
paths that are not straight: registered by :mod:`eye_gym.plant.kernels`, which owns the path
geometry (one source for it, and no import of the plant from its parameters; ``import eye_gym``
loads the kernels)."""

ANTAGONIST_PAIRS: tuple[tuple[int, int], ...] = ((1, 3), (0, 2), (4, 5))
"""Index pairs (MR-LR, IR-SR, IO-SO) of agonist-antagonist cables."""

_E_DEFAULT = (
    (-0.0020, -0.0014, -0.0400),  # IR
    (0.0077, 0.0393, 0.0000),  # MR
    (-0.0020, 0.0008, 0.0400),  # SR
    (0.0077, -0.0393, 0.0000),  # LR
    (-0.0112, -0.0014, -0.0383),  # IO
    (-0.0118, -0.0012, 0.0381),  # SO
)
_H_DEFAULT = (
    (-0.1001, 0.0407, -0.0078),  # IR
    (-0.1001, 0.0516, 0.0035),  # MR
    (-0.1001, 0.0407, 0.0149),  # SR
    (-0.1001, 0.0296, 0.0035),  # LR
    (0.0450, 0.0375, -0.0620),  # IO
    (0.0450, 0.0375, 0.0620),  # SO
)


def _frozen(a, shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = real_array(a, f"PlantParams.{name}", f"an array of shape {shape}")
    if arr.shape != shape:
        raise ValueError(f"PlantParams.{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"PlantParams.{name} must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class PlantParams:
    """Parameters of the 6-cable eye plant (SI units).

    | field | default | unit | meaning |
    |---|---|---|---|
    | ``inertia`` | (4.759e-4, 4.316e-4, 3.956e-4) | kg m^2 | principal moments, eye frame x, y, z |
    | ``damping`` | (0.04, 0.04, 0.04) | N m s/rad | viscous damping D (diagonal) |
    | ``cable_k`` | 20 | N | cable constant: tension = k * stretch / rest length |
    | ``spindle_radius`` | 0.024 | m | motor spindle radius r |
    | ``extra_length`` | 0.04 recti, 0.065 obliques | m | cable length d, spindle to routing point |
    | ``eye_points`` | see eye-plant.md | m | insertion points E (6, 3), eye frame |
    | ``head_points`` | see eye-plant.md | m | routing points H (6, 3), head frame |
    | ``eye_radius`` | 0.0395 | m | globe radius a: drawing, and the sphere a wrapped cable avoids |
    | ``deadzone_omega`` | 0.01 | rad/s | static friction: every abs(omega_i) below this ... |
    | ``deadzone_torque`` | 0.005 | N m | ... and every abs(tau_i) below this -> total torque 0 |
    | ``deadzone`` | True | | switch the static-friction dead zone on/off |
    | ``dt`` | 1e-3 | s | physics step, one motor-command row per step |
    | ``cable_path`` | ``"straight"`` | | cable route from insertion E to routing point H |

    ``cable_path`` (issue 21; :data:`CABLE_PATHS`):

    * ``"straight"`` (default): the segment E -> H, the authors' simulator and the paper's model;
      it may cut through the globe (the lateral rectus does at every orientation).
    * ``"wrapped"``: the shortest path from E to H that does not enter the ball of radius
      ``eye_radius`` about the eye's centre: straight where the segment clears the ball, else,
      in the plane through the centre, E and H, a tangent segment from E to the sphere, the
      great-circle arc, and the tangent segment to H. The cable is frictionless on the globe (the
      contact forces are radial and exert no torque), so the torque is the tension times the
      moment arm ``eye_radius * n`` (n the unit normal of that plane), the same as the tension
      acting at E along the first tangent segment. Every insertion point must lie on or outside
      the sphere (``|E| >= eye_radius``; the defaults lie 0.40-0.57 mm outside, so each wrapped
      cable leaves its insertion on a tangent of 5.7-6.8 mm that meets the globe 8-10 deg away) and
      every routing point outside it; anything else is a ValueError. Where E, the centre and H
      are collinear (the plane is undefined: the cable could wrap either side) a wrapping cable
      exerts no torque (the average of both sides); a measure-zero set, 63 deg or more from
      primary position for the defaults. :meth:`eye_gym.plant.EyePlant.cable_lengths` and
      :meth:`~eye_gym.plant.EyePlant.moment_arms` give either path's geometry.

    Source for every default: the authors' simulator (``physics.m``, ``eye_torque.m``) via
    ``shared/reference/eye-plant.md``. The object is immutable; use :meth:`replace` for variants.
    """

    inertia: np.ndarray = field(default=(0.0004759, 0.0004316, 0.0003956))
    damping: np.ndarray = field(default=(0.04, 0.04, 0.04))
    cable_k: float = 20.0
    spindle_radius: float = 0.024
    extra_length: np.ndarray = field(default=(0.04, 0.04, 0.04, 0.04, 0.065, 0.065))
    eye_points: np.ndarray = field(default=_E_DEFAULT)
    head_points: np.ndarray = field(default=_H_DEFAULT)
    eye_radius: float = 0.0395
    deadzone_omega: float = 0.01
    deadzone_torque: float = 0.005
    deadzone: bool = True
    dt: float = 1e-3
    cable_path: str = "straight"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "inertia", _frozen(self.inertia, (3,), "inertia"))
        set_(self, "damping", _frozen(self.damping, (3,), "damping"))
        set_(self, "extra_length", _frozen(self.extra_length, (6,), "extra_length"))
        set_(self, "eye_points", _frozen(self.eye_points, (6, 3), "eye_points"))
        set_(self, "head_points", _frozen(self.head_points, (6, 3), "head_points"))
        for name in ("cable_k", "spindle_radius", "eye_radius", "deadzone_omega",
                     "deadzone_torque", "dt"):
            v = getattr(self, name)
            if not is_real_number(v):
                raise TypeError(f"PlantParams.{name} must be a real number, got {v!r}")
            v = float(v)
            if not np.isfinite(v):
                raise ValueError(f"PlantParams.{name} must be finite, got {v}")
            set_(self, name, v)
        if np.any(self.inertia <= 0):
            raise ValueError(f"PlantParams.inertia must be positive, got {self.inertia.tolist()}")
        if np.any(self.damping < 0):
            raise ValueError(f"PlantParams.damping must be >= 0, got {self.damping.tolist()}")
        if self.cable_k <= 0:
            raise ValueError(
                f"PlantParams.cable_k (stiffness) must be positive, got {self.cable_k}")
        if self.spindle_radius <= 0 or self.eye_radius <= 0:
            raise ValueError("PlantParams.spindle_radius and eye_radius must be positive")
        if np.any(self.extra_length < 0):
            raise ValueError("PlantParams.extra_length must be >= 0")
        if self.dt <= 0 or self.dt > 0.01:
            raise ValueError(f"PlantParams.dt must be in (0, 0.01] s, got {self.dt}")
        if self.deadzone_omega < 0 or self.deadzone_torque < 0:
            raise ValueError("PlantParams dead-zone thresholds must be >= 0")
        if np.any(np.linalg.norm(self.head_points - self.eye_points, axis=1) < 1e-6):
            raise ValueError("PlantParams: a head point coincides with its eye insertion point")
        if not isinstance(self.deadzone, (bool, np.bool_)):
            raise TypeError(f"PlantParams.deadzone must be a bool, got {self.deadzone!r}")
        set_(self, "deadzone", bool(self.deadzone))
        if not isinstance(self.cable_path, str) or self.cable_path not in CABLE_PATHS:
            raise ValueError(
                f"PlantParams.cable_path must be one of {CABLE_PATHS}, got {self.cable_path!r}")
        if self.cable_path == "wrapped":
            a = self.eye_radius
            for name, pts in (("eye_points", self.eye_points), ("head_points", self.head_points)):
                r = np.linalg.norm(pts, axis=1)
                # insertions may lie on the sphere (tangent length 0); head points must clear it
                bad = r < a if name == "eye_points" else r <= a
                if bad.any():
                    m = int(np.flatnonzero(bad)[0])
                    where = "on or outside" if name == "eye_points" else "outside"
                    raise ValueError(
                        f"PlantParams.{name}: with cable_path='wrapped' every point must lie "
                        f"{where} the globe (distance from the centre vs eye_radius {a:g} m), "
                        f"got {r[m]:.6g} m for {CABLES[m]}")

    # -- derived quantities ------------------------------------------------------------------
    @property
    def rest_length(self) -> np.ndarray:
        """Unstretched cable lengths l0 (m): the path length E -> H at R = I (``|H - E|`` for
        the straight path, the wrapped path's length for ``"wrapped"``) + d, motor angle 0."""
        if self.cable_path == "straight":
            return np.linalg.norm(self.head_points - self.eye_points, axis=1) + self.extra_length
        cached = self.__dict__.get("_wrapped_rest")
        if cached is None:  # once per object (the parameters are immutable)
            cached = PRIMARY_PATH_LENGTH[self.cable_path](self) + self.extra_length
            cached.setflags(write=False)
            object.__setattr__(self, "_wrapped_rest", cached)
        return cached.copy()

    def replace(self, **changes) -> PlantParams:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> PlantParams:
        """Parameters from a mapping of field names to values (the others take their
        defaults): ``PlantParams.from_dict({"cable_path": "wrapped"})``, or the output of
        :meth:`to_dict`.

        Raises:
            TypeError: not a mapping, or a key that is not a field (naming it and the fields).
            ValueError: a value the fields' checks reject.
        """
        if not isinstance(d, Mapping):
            raise TypeError(f"PlantParams.from_dict needs a mapping of field names to values, "
                            f"got {type(d).__name__}")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = [k for k in d if k not in names]
        if unknown:
            raise TypeError(f"PlantParams has no field(s) {unknown}; allowed: "
                            f"{', '.join(names)}")
        return cls(**d)

    def digest(self) -> str:
        """Short stable hash of every parameter (stored with trained artefacts).

        ``cable_path`` enters only when it is not the default ``"straight"``: the straight plant
        hashes as it did before the field existed (issue 21), so the artefacts shipped before
        it still load, and a wrapped plant never shares a straight plant's digest."""
        d = self.to_dict()
        if d["cable_path"] == "straight":
            del d["cable_path"]
        blob = json.dumps(d, sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def __eq__(self, other: object) -> bool:
        return isinstance(other, PlantParams) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(self.digest())


DEFAULT_PARAMS = PlantParams()
"""The reference simulator's parameters."""

U_MAX: float = 3.0
"""Upper motor angle (rad) of the paper's NARX training data, range [0, 3] rad (Fig. 9)."""

MOTOR_MAX: float = 4.0
"""Upper motor angle (rad) of the env and the pretension solver. [0, 3] rad lies inside; the
headroom is needed because with theta = 2 rad the Eq. (22) pretension needs SR above 3 rad beyond
about 29 deg upward gaze (and IR beyond 28 deg downward); with 4 rad it exists to >= 52 deg
eccentricity in every direction."""
