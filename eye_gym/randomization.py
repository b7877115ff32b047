"""Domain randomisation of the eye: ranges of plant parameters, motor latency and sensor noise.

A :class:`PlantRandomization` is data: the half-widths of the per-episode draws around a
nominal :class:`~eye_gym.params.PlantParams`, the range of the motor latency, the observation
noise and the range of the observation delay. :meth:`PlantRandomization.draw` turns one into a
:class:`PlantDraw` (a valid drawn plant plus its latency, noise and delay) from a NumPy
generator; BioEye-v0 (``plant_randomization=...``) calls it once per episode from the eye's
generator, and a benchmark or a system identification can call it to make a fixed, seeded set
of perturbed plants::

    from eye_gym.randomization import PRESETS
    rng = np.random.default_rng(0)
    plants = [PRESETS["orient"].draw(rng).params for _ in range(20)]

The presets (:data:`PRESETS`, ``docs/sim2real.md``) are engineering estimates of how far a built
ORIENT eye may differ from the model, not measurements: no data of a real build were available.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from eye_gym.checks import integer_arg, real_arg
from eye_gym.params import DEFAULT_PARAMS, PlantParams

RELATIVE_FIELDS: tuple[str, ...] = ("inertia", "damping", "cable_k", "spindle_radius",
                                    "deadzone")
"""Fields of :class:`PlantRandomization` that are relative half-widths (factor 1 +/- x)."""
MAX_POINT_OFFSET_MM = 5.0
"""Largest half-width (mm) of the insertion and routing point offsets (the globe's radius is
39.5 mm; a larger error is no assembly tolerance but another eye)."""
MAX_LATENCY_MS = 50
"""Largest motor latency (ms): a quarter of T_max (210 ms)."""
MAX_OBS_DELAY_STEPS = 20
"""Largest observation delay (control steps)."""
MAX_OBS_NOISE_DEG = 10.0
"""Largest SD (deg) of the orientation reading."""
MAX_OBS_NOISE_DEG_S = 1000.0
"""Largest SD (deg/s) of the angular-velocity reading (a fast saccade peaks near 600 deg/s)."""
N_DRAWS = 3 + 3 + 1 + 1 + 2 + 18 + 18 + 2
"""Uniform draws of one :meth:`PlantRandomization.draw` (one ``rng.random`` call)."""

_RELATIVE_OPEN = ("inertia", "cable_k", "spindle_radius")
"""Relative fields whose factor must stay positive (half-width < 1); damping and the dead
zone may reach 0 (half-width <= 1)."""


@dataclass(frozen=True)
class PlantRandomization:
    """Ranges of the per-episode draws of a randomised eye (``docs/sim2real.md``).

    | field | default | unit | draw (independent, uniform) | allowed |
    |---|---|---|---|---|
    | ``inertia`` | 0 | relative | each principal moment x (1 + U(-x, x)) | [0, 1) |
    | ``damping`` | 0 | relative | each axis's damping x (1 + U(-x, x)) | [0, 1] |
    | ``cable_k`` | 0 | relative | the cable constant x (1 + U(-x, x)) | [0, 1) |
    | ``spindle_radius`` | 0 | relative | the spindle radius x (1 + U(-x, x)) | [0, 1) |
    | ``deadzone`` | 0 | relative | each dead-zone threshold x (1 + U(-x, x)) | [0, 1] |
    | ``insertion_mm`` | 0 | mm | each coordinate of each insertion point + U(-x, x) | [0, 5] |
    | ``routing_mm`` | 0 | mm | each coordinate of each routing point + U(-x, x) | [0, 5] |
    | ``latency_ms`` | (0, 0) | ms | motor latency, whole, in [low, high] | 0..50 |
    | ``obs_noise_deg`` | 0 | deg | SD of the orientation reading's noise, per axis | [0, 10] |
    | ``obs_noise_deg_s`` | 0 | deg/s | SD of the angular-velocity noise, per axis | [0, 1000] |
    | ``obs_delay_steps`` | (0, 0) | steps | observation delay (control steps), whole | 0..20 |

    The rest lengths follow the drawn points (each cable is cut so that it is just taut at
    primary position with its motor at 0, as the model's cables are), and the pretension of
    Eq. (22) is solved on the drawn plant. A wrapped plant's insertion point drawn inside the
    globe (``cable_path="wrapped"`` needs ``|E| >= eye_radius``) is moved radially onto its
    surface. The noise and the delay are settings of the sensor, not draws: the SDs are
    fixed, the delay and the latency are drawn.

    Every field is checked at construction: a value that is not a number is a ``TypeError``,
    one outside its range (NaN included) or a latency or delay range that is not whole numbers
    with low <= high a ``ValueError`` naming the field. :meth:`draw` consumes the same number
    of draws from its generator whatever the ranges are (zeros included), in a fixed order
    (:meth:`draw`), so the same seed gives the same plants under any spec of the same shape.
    """

    inertia: float = 0.0
    damping: float = 0.0
    cable_k: float = 0.0
    spindle_radius: float = 0.0
    deadzone: float = 0.0
    insertion_mm: float = 0.0
    routing_mm: float = 0.0
    latency_ms: tuple[int, int] = (0, 0)
    obs_noise_deg: float = 0.0
    obs_noise_deg_s: float = 0.0
    obs_delay_steps: tuple[int, int] = (0, 0)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for f in RELATIVE_FIELDS:
            if f in _RELATIVE_OPEN:
                v = real_arg(f"plant_randomization.{f}", getattr(self, f),
                             "in [0, 1) (relative half-width: factor 1 +/- x stays > 0)",
                             lambda x: 0.0 <= x < 1.0)
            else:
                v = real_arg(f"plant_randomization.{f}", getattr(self, f),
                             "in [0, 1] (relative half-width: factor 1 +/- x stays >= 0)",
                             lambda x: 0.0 <= x <= 1.0)
            set_(self, f, v)
        for f in ("insertion_mm", "routing_mm"):
            set_(self, f, real_arg(f"plant_randomization.{f}", getattr(self, f),
                                   f"in [0, {MAX_POINT_OFFSET_MM:g}] mm",
                                   lambda x: 0.0 <= x <= MAX_POINT_OFFSET_MM))
        set_(self, "obs_noise_deg", real_arg(
            "plant_randomization.obs_noise_deg", self.obs_noise_deg,
            f"in [0, {MAX_OBS_NOISE_DEG:g}] deg", lambda x: 0.0 <= x <= MAX_OBS_NOISE_DEG))
        set_(self, "obs_noise_deg_s", real_arg(
            "plant_randomization.obs_noise_deg_s", self.obs_noise_deg_s,
            f"in [0, {MAX_OBS_NOISE_DEG_S:g}] deg/s", lambda x: 0.0 <= x <= MAX_OBS_NOISE_DEG_S))
        set_(self, "latency_ms", _whole_range("latency_ms", self.latency_ms, MAX_LATENCY_MS,
                                              "ms"))
        set_(self, "obs_delay_steps", _whole_range("obs_delay_steps", self.obs_delay_steps,
                                                   MAX_OBS_DELAY_STEPS, "control steps"))

    # -- what the spec changes -----------------------------------------------------------------
    @property
    def varies_plant(self) -> bool:
        """Whether draws change the plant parameters (else only latency and sensing)."""
        return any(getattr(self, f) > 0.0 for f in RELATIVE_FIELDS + ("insertion_mm",
                                                                      "routing_mm"))

    @property
    def senses(self) -> bool:
        """Whether the observation differs from the true state (noise or delay)."""
        return self.obs_noise_deg > 0.0 or self.obs_noise_deg_s > 0.0 \
            or self.obs_delay_steps[1] > 0

    @property
    def is_null(self) -> bool:
        """Whether every range is 0: no randomisation at all."""
        return not self.varies_plant and not self.senses and self.latency_ms[1] == 0

    def without_sensing(self) -> PlantRandomization:
        """This spec with no observation noise and no observation delay (the plan env's: its
        observation, the commanded start and the goal, is no sensor reading)."""
        return self.replace(obs_noise_deg=0.0, obs_noise_deg_s=0.0, obs_delay_steps=(0, 0))

    def replace(self, **changes) -> PlantRandomization:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields as JSON values (floats, ranges as lists of two ints): the record an
        agent's metadata stores and compares (``eye_gym.agents.rl.conditions``)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    # -- the draw ------------------------------------------------------------------------------
    def draw(self, rng: np.random.Generator, nominal: PlantParams | None = None) -> PlantDraw:
        """One perturbed eye drawn from ``rng`` around ``nominal`` (None: the authors'
        simulator, :data:`eye_gym.params.DEFAULT_PARAMS`).

        Order of the draws (fixed; a change would change every seeded set): one call of
        ``rng.random(48)``, u in [0, 1), whatever the ranges (so the generator moves on by
        the same amount under every spec): v = 2 u - 1 for inertia (3), damping (3), cable
        constant, spindle radius, dead zone (omega, torque), insertion points (6 x 3, row
        major) and routing points (6 x 3); then the latency ``low + floor(u (high - low +
        1))`` ms and the observation delay likewise. A factor is ``1 + x v`` (exactly 1
        where the half-width ``x`` is 0, so those fields keep the nominal bits).

        Raises:
            TypeError: ``nominal`` is not a PlantParams.
        """
        p = DEFAULT_PARAMS if nominal is None else nominal
        if not isinstance(p, PlantParams):
            raise TypeError(f"nominal must be a PlantParams or None, got {type(p).__name__}")
        u = rng.random(N_DRAWS)
        v = 2.0 * u[:N_DRAWS - 2] - 1.0
        f_inertia = 1.0 + self.inertia * v[0:3]
        f_damping = 1.0 + self.damping * v[3:6]
        f_k = 1.0 + self.cable_k * v[6]
        f_r = 1.0 + self.spindle_radius * v[7]
        f_dzw = 1.0 + self.deadzone * v[8]
        f_dzt = 1.0 + self.deadzone * v[9]
        d_e = 1e-3 * self.insertion_mm * v[10:28].reshape(6, 3)
        d_h = 1e-3 * self.routing_mm * v[28:46].reshape(6, 3)
        latency = _whole_draw(u[N_DRAWS - 2], self.latency_ms)
        delay = _whole_draw(u[N_DRAWS - 1], self.obs_delay_steps)
        e = p.eye_points + d_e
        if p.cable_path == "wrapped":
            e = _onto_globe(e, p.eye_radius)
        h = p.head_points + d_h
        params = p.replace(
            inertia=p.inertia * f_inertia, damping=np.maximum(p.damping * f_damping, 0.0),
            cable_k=p.cable_k * f_k, spindle_radius=p.spindle_radius * f_r,
            deadzone_omega=max(p.deadzone_omega * f_dzw, 0.0),
            deadzone_torque=max(p.deadzone_torque * f_dzt, 0.0),
            eye_points=e, head_points=h) if self.varies_plant else p
        return PlantDraw(params, latency, float(self.obs_noise_deg), float(self.obs_noise_deg_s),
                         delay, {
                             "inertia_factor": f_inertia, "damping_factor": f_damping,
                             "cable_k_factor": f_k, "spindle_radius_factor": f_r,
                             "deadzone_omega_factor": f_dzw, "deadzone_torque_factor": f_dzt,
                             "insertion_offset_mm": 1e3 * (params.eye_points - p.eye_points),
                             "routing_offset_mm": 1e3 * (params.head_points - p.head_points)})

    def outside(self, params: PlantParams, nominal: PlantParams | None = None,
                latency_ms: int = 0, obs_delay_steps: int = 0) -> list[str]:
        """Why ``params`` (with a motor latency and an observation delay) is not a plant this
        spec can draw around ``nominal`` (None: the authors' simulator): one line per field
        outside its range, empty when every field is inside (the support of :meth:`draw`).

        A relative field's factor (drawn / nominal, per axis) must lie in [1 - x, 1 + x], a
        point's offset per coordinate in [-x, x] mm, each within a few ulps of the quantities
        (the draws' own rounding: 8 eps relative, of the point coordinates for the offsets);
        a field the spec does not draw (``extra_length``, ``eye_radius``, ``dt``,
        ``cable_path``, ...) must equal the nominal one exactly, a relative field of nominal 0
        must stay 0; the latency and the delay must lie in their ranges. A sensor noise below
        the spec's (a plain env has none) is no reason: the SDs are settings, not draws.
        Conservative for wrapped plants: an insertion point the draw moved onto the globe is
        checked at its moved place, so it may be reported although the spec drew it.
        """
        p = DEFAULT_PARAMS if nominal is None else nominal
        tol = 8.0 * np.finfo(float).eps
        out: list[str] = []
        factors = {"inertia": (params.inertia, p.inertia, self.inertia),
                   "damping": (params.damping, p.damping, self.damping),
                   "cable_k": (params.cable_k, p.cable_k, self.cable_k),
                   "spindle_radius": (params.spindle_radius, p.spindle_radius,
                                      self.spindle_radius),
                   "deadzone_omega": (params.deadzone_omega, p.deadzone_omega, self.deadzone),
                   "deadzone_torque": (params.deadzone_torque, p.deadzone_torque,
                                       self.deadzone)}
        for name, (a, b, x) in factors.items():
            a, b = np.atleast_1d(np.asarray(a, float)), np.atleast_1d(np.asarray(b, float))
            zero = b == 0.0
            f = np.where(zero, 1.0, a / np.where(zero, 1.0, b))
            bad = (zero & (a != 0.0)) | (np.abs(f - 1.0) > x * (1.0 + tol) + tol)
            if bad.any():
                out.append(f"{name}: factor {np.round(f, 6).tolist()} of the nominal, allowed "
                           f"1 +/- {x:g}")
        for name, a, b, x in (("eye_points", params.eye_points, p.eye_points,
                               self.insertion_mm),
                              ("head_points", params.head_points, p.head_points,
                               self.routing_mm)):
            d = 1e3 * (np.asarray(a) - np.asarray(b))
            if np.any(np.abs(d) > x * (1.0 + tol) + 1e3 * tol * np.abs(np.asarray(b)).max()):
                out.append(f"{name}: offsets up to {np.abs(d).max():.4g} mm, allowed +/- {x:g} "
                           f"mm per coordinate")
        drawn = {"inertia", "damping", "cable_k", "spindle_radius", "deadzone_omega",
                 "deadzone_torque", "eye_points", "head_points"}
        for f in dataclasses.fields(PlantParams):
            if f.name not in drawn and not np.array_equal(getattr(params, f.name),
                                                          getattr(p, f.name)):
                out.append(f"{f.name}: {getattr(params, f.name)!r}, the spec draws none "
                           f"(nominal {getattr(p, f.name)!r})")
        for name, v, (lo, hi) in (("latency_ms", latency_ms, self.latency_ms),
                                  ("obs_delay_steps", obs_delay_steps, self.obs_delay_steps)):
            if not lo <= v <= hi:
                out.append(f"{name}: {v}, allowed [{lo}, {hi}]")
        return out

    def corners(self, nominal: PlantParams | None = None) -> list[PlantParams]:
        """The stiffest plants of the ranges, for the integrator's stability check: every
        inertia at its low end, the cable constant and the spindle radius at their high ends,
        the damping at either end (the fast modes grow with k r^2 / I and with D / I), the
        points nominal."""
        p = DEFAULT_PARAMS if nominal is None else nominal
        out = []
        for fd in (1.0 - self.damping, 1.0 + self.damping):
            out.append(p.replace(inertia=p.inertia * (1.0 - self.inertia),
                                 damping=p.damping * fd, cable_k=p.cable_k * (1.0 + self.cable_k),
                                 spindle_radius=p.spindle_radius * (1.0 + self.spindle_radius)))
        return out


def _whole_range(name: str, value: Any, top: int, unit: str) -> tuple[int, int]:
    allowed = f"(low, high) whole {unit} with 0 <= low <= high <= {top}"
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise TypeError(f"plant_randomization.{name} must be {allowed}, got {value!r}") from None
    lo = integer_arg(f"plant_randomization.{name} low", lo, allowed, lambda n: 0 <= n <= top)
    hi = integer_arg(f"plant_randomization.{name} high", hi, allowed, lambda n: lo <= n <= top)
    return lo, hi


def _whole_draw(u: float, bounds: tuple[int, int]) -> int:
    """The whole number in [low, high] of a uniform ``u`` in [0, 1), each equally likely."""
    lo, hi = bounds
    return lo + min(int(u * (hi - lo + 1)), hi - lo)


def _onto_globe(points: np.ndarray, radius: float) -> np.ndarray:
    """Points inside the sphere of ``radius`` moved radially onto it (just outside: the
    rounding of the scaling could leave one a few ulps inside)."""
    r = np.linalg.norm(points, axis=1)
    inside = r < radius
    if not inside.any():
        return points
    out = points.copy()
    out[inside] *= (radius / r[inside] * (1.0 + 4.0 * np.finfo(float).eps))[:, None]
    return out


@dataclass(frozen=True)
class PlantDraw:
    """One drawn eye (:meth:`PlantRandomization.draw`).

    Attributes:
        params: the drawn plant parameters (valid: a :class:`PlantParams`).
        latency_ms: motor latency (whole ms) between the command issued and the one played.
        obs_noise_deg: SD (deg) of the orientation reading's noise, per axis.
        obs_noise_deg_s: SD (deg/s) of the angular-velocity reading's noise, per axis.
        obs_delay_steps: observation delay (whole control steps).
        factors: the relative factors and offsets drawn (keys of :meth:`info`).
    """

    params: PlantParams
    latency_ms: int
    obs_noise_deg: float
    obs_noise_deg_s: float
    obs_delay_steps: int
    factors: dict[str, Any]

    def info(self) -> dict[str, Any]:
        """``info["plant_draw"]`` of an env: the factors (``*_factor``: drawn / nominal, (3,)
        per axis for inertia and damping, else scalars), the point offsets
        (``insertion_offset_mm``, ``routing_offset_mm``: (6, 3) mm, drawn - nominal), and
        ``latency_ms``, ``obs_delay_steps``, ``obs_noise_deg``, ``obs_noise_deg_s``."""
        out = {k: (v.copy() if isinstance(v, np.ndarray) else float(v))
               for k, v in self.factors.items()}
        out.update(latency_ms=self.latency_ms, obs_delay_steps=self.obs_delay_steps,
                   obs_noise_deg=self.obs_noise_deg, obs_noise_deg_s=self.obs_noise_deg_s)
        return out


DRAW_INFO_FIELDS: dict[str, tuple[tuple[int, ...], type]] = {
    "inertia_factor": ((3,), float), "damping_factor": ((3,), float),
    "cable_k_factor": ((), float), "spindle_radius_factor": ((), float),
    "deadzone_omega_factor": ((), float), "deadzone_torque_factor": ((), float),
    "insertion_offset_mm": ((6, 3), float), "routing_offset_mm": ((6, 3), float),
    "latency_ms": ((), int), "obs_delay_steps": ((), int),
    "obs_noise_deg": ((), float), "obs_noise_deg_s": ((), float),
}
"""Keys of :meth:`PlantDraw.info` (``info["plant_draw"]``) -> (shape, dtype) of one eye's
value (the batched env stacks them, (N, *shape))."""


PRESETS: dict[str, PlantRandomization] = {
    # engineering estimates of a built ORIENT eye (no measured data): reasons in sim2real.md
    "orient": PlantRandomization(inertia=0.2, damping=0.3, cable_k=0.25, spindle_radius=0.05,
                                 deadzone=0.5, insertion_mm=1.0, routing_mm=1.0,
                                 latency_ms=(0, 4), obs_noise_deg=0.1, obs_noise_deg_s=1.0,
                                 obs_delay_steps=(0, 1)),
    # about twice as wide: a robustness test beyond what a careful build should differ by
    "stress": PlantRandomization(inertia=0.4, damping=0.6, cable_k=0.5, spindle_radius=0.1,
                                 deadzone=1.0, insertion_mm=2.0, routing_mm=2.0,
                                 latency_ms=(0, 8), obs_noise_deg=0.3, obs_noise_deg_s=5.0,
                                 obs_delay_steps=(0, 2)),
}
"""Named randomisations (``docs/sim2real.md`` gives each range's reason)."""


def get_randomization(value: Any) -> PlantRandomization | None:
    """The ``plant_randomization`` of an env argument: None (none), a name of :data:`PRESETS`,
    a :class:`PlantRandomization` or a dict of its fields. A spec whose every range is 0 is
    None (no randomisation: the env is the nominal one, bit for bit).

    Raises:
        ValueError: an unknown preset, an unknown field or a value out of its range.
        TypeError: another type, or a value that is not a number.
    """
    if value is None:
        return None
    if isinstance(value, str):
        if value not in PRESETS:
            raise ValueError(f"plant_randomization must be None, one of {sorted(PRESETS)}, a "
                             f"PlantRandomization or a dict of its fields; got {value!r}")
        spec = PRESETS[value]
    elif isinstance(value, PlantRandomization):
        spec = value
    elif isinstance(value, dict):
        names = {f.name for f in dataclasses.fields(PlantRandomization)}
        unknown = sorted(str(k) for k in value if k not in names)
        if unknown:
            raise ValueError(f"plant_randomization has unknown fields {unknown}; allowed: "
                             f"{sorted(names)}")
        spec = PlantRandomization(**value)
    else:
        raise TypeError(f"plant_randomization must be None, one of {sorted(PRESETS)}, a "
                        f"PlantRandomization or a dict of its fields; got "
                        f"{type(value).__name__}")
    return None if spec.is_null else spec


def check_randomization_stable(spec: PlantRandomization, plant, theta: float,
                               u_max: float) -> None:
    """Raise unless the plant's integrator is stable on every corner of ``spec``'s ranges
    (:meth:`PlantRandomization.corners` around ``plant``'s parameters, each at rest at primary
    position with its Eq. (22) pretension; :meth:`eye_gym.plant.EyePlant.check_integration_stable`):
    the draws lie inside, where the modes are slower.

    Raises:
        eye_gym.plant.plant.IntegrationDivergedError: a corner is too stiff for the physics
            step (the message names the spec and the corner's parameters).
        ValueError: a corner has no pretension at primary position.
    """
    from eye_gym.plant import EyePlant, NoEquilibriumError

    if not spec.varies_plant:
        return
    for corner in spec.corners(plant.params):
        p = EyePlant(corner, integrator=plant.integrator, substeps=plant.substeps)
        try:
            u = p.pretension(theta=theta, u_max=u_max)
        except NoEquilibriumError:
            raise ValueError(f"plant_randomization {spec}: its stiffest corner {corner} has no "
                             f"pretension at primary position (Eq. 22); allowed: narrower "
                             f"ranges") from None
        p.check_integration_stable(u, what=f"plant_randomization {spec}: the corner")


def latency_steps(latency_ms: int, dt_s: float) -> int:
    """The physics steps (``dt_s``) of a latency of ``latency_ms`` ms.

    Raises:
        ValueError: the latency is not a whole number of physics steps.
    """
    dt_ms = dt_s * 1000.0
    n = latency_ms / dt_ms
    k = int(round(n))
    if abs(n - k) > 1e-9 * max(n, 1.0):
        raise ValueError(f"plant_randomization.latency_ms: {latency_ms} ms is not a whole number "
                         f"of physics steps (PlantParams.dt = {dt_ms:g} ms); allowed: a latency "
                         f"range whose every whole ms is a multiple of dt")
    return k
