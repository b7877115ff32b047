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
from dataclasses import dataclass, field

import numpy as np

from eye_gym.checks import is_real_number, real_array

CABLES: tuple[str, ...] = ("IR", "MR", "SR", "LR", "IO", "SO")
"""Motor / cable order used by every array in the package."""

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
    | ``eye_radius`` | 0.0395 | m | globe radius (drawing only: straight cables, no wrapping) |
    | ``deadzone_omega`` | 0.01 | rad/s | static friction: every abs(omega_i) below this ... |
    | ``deadzone_torque`` | 0.005 | N m | ... and every abs(tau_i) below this -> total torque 0 |
    | ``deadzone`` | True | | switch the static-friction dead zone on/off |
    | ``dt`` | 1e-3 | s | physics step, one motor-command row per step |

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

    # -- derived quantities ------------------------------------------------------------------
    @property
    def rest_length(self) -> np.ndarray:
        """Unstretched cable lengths l0 (m): |H - E| + d at R = I, motor angle 0."""
        return np.linalg.norm(self.head_points - self.eye_points, axis=1) + self.extra_length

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
    def from_dict(cls, d: dict) -> PlantParams:
        return cls(**d)

    def digest(self) -> str:
        """Short stable hash of every parameter (stored with trained artefacts)."""
        blob = json.dumps(self.to_dict(), sort_keys=True).encode()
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
