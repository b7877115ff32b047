"""The paper's saccade cost (Section VI), the saccade-end rule and nothing else.

One source of truth: the env's reward, every controller and the evaluation call the functions
here. The per-sample primitives are compiled so that the env's step kernel uses the very same
code as :func:`episode_cost`.

Sample convention (a control period ``dt_ms``): command ``u_k`` (k = 0, 1, ...) is applied from
state ``x_k`` and yields state ``x_{k+1}``; sample n = k + 1 is the state after command k.
``u_{-1}`` is the command held before the saccade (the pretension).

* Saccade end ``T`` (samples): the first sample n at which the eye speed |omega| falls below
  ``end_fraction`` (10%) of the peak speed so far, counted only once that peak exceeds
  ``min_peak_speed`` (a guard against fixational jitter and slow drifts); ``T = T_max`` (210 ms)
  if that never happens first. This is the paper's 10%-of-peak rule (Section VI), made causal.
* ``J_D(T) = 1 - 1 / (1 + beta T)``, T in ms, beta in 1/ms.
* ``J_A = sum_{n=T+1..T+W} [e_pos(r_n) + omega_scale^2 |omega_n|^2]``, r the rotation vector
  (rad/2), omega (rad/s). The paper adds rad/2 and rad/s unweighted; ``omega_scale`` (s) makes
  that relative weight explicit. The velocity part is always 3-D (a fixation is still). The
  position part ``e_pos`` is set by ``accuracy``:

  - ``"rotvec"`` (default): ``torsion_weight r_x^2 + (r_y - G_y)^2 + (r_z - G_z)^2``, i.e.
    ``|x_G - x|^2`` with ``x = (r, omega_scale omega)`` and ``x_G = (0, G_y, G_z, 0, 0, 0)``
    at ``torsion_weight = 1``: the paper's 3-D zero-torsion goal. ``torsion_weight = 0``
    (preset ``"rotvec-2d"``) drops r_x but is **not** torsion free: two orientations with the
    same line of sight and different torsion differ in (r_y, r_z) too (at 31.5 deg, 5 deg of
    torsion about the goal's line of sight costs 7 % of the 3-D penalty), and r_x at fixed
    (r_y, r_z) moves the gaze (0.26 deg per deg of torsion there). Kept for comparison.
  - ``"gaze"`` (presets ``"gaze-2d"``, ``"gaze-2d-fixation"``): a line-of-sight accuracy,
    ``e_pos = |g - t|^2 / 4 = (1 - g . t) / 2 = sin^2(delta / 2)``, with ``g = R(r) e_x`` the
    gaze of the sample, ``t`` the gaze of the goal's rotation vector (0, G_y, G_z) and delta
    the angle between them. Rotations about the line of sight leave it unchanged; for a small
    gaze error it is (delta/2)^2, what the 3-D term charges for the same error at primary
    position (|dr| = delta / 2), so the calibrated weights carry over. ``torsion_weight`` must
    be 0 with it (the term prices no torsion). This is the 2-D accuracy of the authors'
    earlier work (Akhil 2021) and of the paper's further-study item.
* ``J_E = sum_{k=0..T+W-1} |u_k - u_{k-1}|^2`` (rad^2). The paper writes the sum to T; the W
  window commands are counted too, so that nothing the controller does goes unpriced and the
  env's per-step energy reward sums to exactly this.
* ``J_F = sum_{n=T+1..T+W} [sum_m (f_{m,n} - f_0)^2 + w_tau |tau_n|^2]`` (N^2): the
  fixation cost of the accuracy window, a force part and a hold part (docs/fixation.md).

  - Force part: the six cable tensions ``f_n`` (N; sample n: the state after command n-1, with
    that command, as the env's ``info["tension"]``) relative to the resting tension level
    ``f_0 = fixation_tension``. Why a level f_0 and not the plain total force sum f^2: at
    primary position u = 0 leaves every cable exactly at its rest length (f = 0, an
    equilibrium), and elsewhere sum f^2 is lowered by unwinding cables until they go slack, so
    it favours a slack, uncontrolled eye rather than choosing a tensioned hold. In the authors'
    earlier eye (Akhil 2021) each motor drove an agonist-antagonist pair, so the co-contraction
    was fixed by the coupling and the fixation force was the change from the resting balance;
    f - f_0 is that change for six free cables. A single scalar f_0 (not Eq. (22)'s tension
    pattern) leaves the pattern across cables, the torsion and the primary position to the
    optimisation.
  - Hold part: ``tau_n`` (N m, eye frame) is the cables' net elastic torque at the same state
    and command, :func:`eye_gym.plant.kernels.elastic_torque` (no viscosity, no dead zone).
    A fixation is an equilibrium: once on target the eye has zero velocity (J_A prices it) and
    zero acceleration, and at zero velocity the acceleration is I^-1 tau. The force part alone
    rewards relaxing the cables towards f_0 off equilibrium, a hold that drifts away after the
    window; the hold part prices that. ``w_tau = fixation_torque_weight`` (1/m^2: N^2 per
    (N m)^2), i.e. a torque tau costs as much as a tension deviation of |tau| / rho with the
    lever arm rho = w_tau^-1/2 (3.2 mm by default: a 5 mN m torque, the dead zone's edge, costs
    2.5 N^2, against about 7 N^2 of force part at a 30 deg fixation). On the overdamped plant
    tau = D omega + I alpha (+ the gyroscopic term), so the hold part prices the velocity and
    acceleration left in the window, the paper's "zero velocity and acceleration" once on
    target; at the last window sample it is the torque of the held command. At an equilibrium
    (tau = 0) J_F is the force part alone, so the static optimum
    (:func:`eye_gym.plant.pretension.fixation_hold`) is unchanged;
    ``fixation_torque_weight = 0`` is the force part alone (the J_F before the hold part).

  Weight ``lambda_fixation`` (1/N^2 per sample), 0 in every preset but ``"gaze-2d-fixation"``
  and ``"rotvec-2d-fixation"``.
* ``J = lambda_A J_A + lambda_D J_D + lambda_E J_E + lambda_F J_F``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from eye_gym._jit import njit
from eye_gym.checks import integer_arg, real_arg

MAX_T_MAX_MS = 1000.0
"""Largest ``t_max_ms`` (ms): five times the paper's 210 ms and far beyond any saccade (human
ones last < 150 ms). The planners hold arrays of the T_max + W samples of an episode
(linear-qp needs about 10 kB per ms of T_max, measured from 210 to 30,000 ms: 1e6 ms took 10 GB
and 75 s for one saccade, 1e7 ms a MemoryError); with this bound a plan needs ~10 MB."""
MAX_WINDOW = 1000
"""Largest accuracy window W (samples; the paper's is 5): with :data:`MAX_T_MAX_MS` an episode
has at most 2000 control samples at 1 ms."""
MAX_COST_CONSTANT = 1e9
"""Largest value of every other constant of :class:`CostParams` (weights, beta, omega_scale,
...): far beyond any useful weight (the calibrated ones are 0.04-100), and small enough that
every cost term and J stay finite: a sample's term is a product of at most three such constants
with plant quantities (|omega| <= 1000 rad/s, tensions, angles), below ~1e37 over 2000
samples, where a weight of 1e308 overflows the reward to inf."""


@dataclass(frozen=True)
class CostParams:
    """Weights and constants of the saccade cost.

    | field | default | unit | allowed | meaning |
    |---|---|---|---|---|
    | ``lambda_accuracy`` | 100.0 | 1/(rad/2)^2 | [0, 1e9] | weight of J_A |
    | ``lambda_duration`` | 1.0 | | [0, 1e9] | weight of J_D |
    | ``lambda_energy`` | 0.04 | 1/rad^2 | [0, 1e9] | weight of J_E |
    | ``beta`` | 0.06 | 1/ms | [0, 1e9] | hyperbolic discount rate of J_D |
    | ``omega_scale`` | 0.02 | s | [0, 1e9] | weight of omega inside the accuracy error |
    | ``window`` | 5 | samples | 1-1000, whole | W, accuracy window after T (paper: 5) |
    | ``t_max_ms`` | 210 | ms | (0, 1000] | T_max (paper: 210 ms) |
    | ``end_fraction`` | 0.1 | | (0, 1) | saccade ends below this fraction of the peak speed |
    | ``min_peak_speed`` | 0.5 | rad/s | [0, 1e9] | peak speed below which no end is declared |
    | ``torsion_weight`` | 1.0 | | [0, 1e9] | weight of r_x^2 in the rotvec J_A (0 with gaze) |
    | ``accuracy`` | ``"rotvec"`` | | ``"rotvec"``, ``"gaze"`` | J_A's position part |
    | ``lambda_fixation`` | 0.0 | 1/N^2 | [0, 1e9] | weight of J_F, per N^2 of each window sample |
    | ``fixation_tension`` | 6.5 | N | [0, 1e9] | f_0, the resting tension level of J_F |
    | ``fixation_torque_weight`` | 1e5 | 1/m^2 | [0, 1e9] | w_tau, weight of the hold torque |

    Every field is checked at construction (so every entry point: presets, dicts, env
    arguments, :func:`parse_cost_spec`): a value that is not a real number (a bool, a string,
    None) is a ``TypeError``, one outside its range (NaN and inf included) or a ``window`` that
    is not a whole number a ``ValueError``. The upper bounds keep an episode and the planners'
    arrays small (:data:`MAX_T_MAX_MS`, :data:`MAX_WINDOW`: linear-qp needs ~10 kB per ms of
    T_max) and every cost finite (:data:`MAX_COST_CONSTANT`).

    The defaults are the calibration of ``docs/calibration.md``: with them the linear-QP
    controller played on our plant gives a human main sequence (D = 2.28 A + 23 ms, peak
    velocities saturating near 500-650 deg/s); its 22 deg rightward saccade has its cost minimum
    at T = 81 ms. The paper's Fig. 7 minimum at 147 ms is reproduced by the preset
    ``"paper-fig7"`` instead, at the price of a slow main sequence (D = 3.8 A + 50 ms): on this
    plant the two targets exclude each other. The paper's own weight rows are the presets
    ``"paper-linear"`` and ``"paper-nonlinear"`` (Table II; with this beta and omega_scale, since
    the paper gives neither).

    ``fixation_tension``'s 6.5 N is the mean of the six cable tensions of Eq. (22)'s pretension
    at primary position (6.48 N with theta = 2 rad; ``tests/test_fixation.py``), so the resting
    co-contraction of J_F is the level the env's start already holds.
    """

    lambda_accuracy: float = 100.0
    lambda_duration: float = 1.0
    lambda_energy: float = 0.04
    beta: float = 0.06
    omega_scale: float = 0.02
    window: int = 5
    t_max_ms: float = 210.0
    end_fraction: float = 0.1
    min_peak_speed: float = 0.5
    torsion_weight: float = 1.0
    lambda_fixation: float = 0.0
    fixation_tension: float = 6.5
    fixation_torque_weight: float = 1e5
    accuracy: str = "rotvec"

    def __post_init__(self) -> None:
        for f in _BOUNDED_FIELDS:
            v = real_arg(f"CostParams.{f}", getattr(self, f),
                         f"in [0, {MAX_COST_CONSTANT:g}]",
                         lambda x: 0.0 <= x <= MAX_COST_CONSTANT)
            object.__setattr__(self, f, v)
        object.__setattr__(self, "window", integer_arg(
            "CostParams.window", self.window, f"of samples in [1, {MAX_WINDOW}]",
            lambda n: 1 <= n <= MAX_WINDOW))
        object.__setattr__(self, "t_max_ms", real_arg(
            "CostParams.t_max_ms", self.t_max_ms, f"in (0, {MAX_T_MAX_MS:g}] ms",
            lambda x: 0.0 < x <= MAX_T_MAX_MS))
        object.__setattr__(self, "end_fraction", real_arg(
            "CostParams.end_fraction", self.end_fraction, "in (0, 1)", lambda x: 0.0 < x < 1.0))
        if not isinstance(self.accuracy, str) or self.accuracy not in ACCURACY_MODES:
            raise ValueError(f"CostParams.accuracy must be one of {ACCURACY_MODES}, got "
                             f"{self.accuracy!r}")
        if self.accuracy == "gaze" and self.torsion_weight != 0.0:
            raise ValueError(f"CostParams.torsion_weight must be 0 with accuracy='gaze' (the "
                             f"line-of-sight accuracy prices no torsion), got "
                             f"{self.torsion_weight}")

    def replace(self, **changes) -> CostParams:
        return dataclasses.replace(self, **changes)

    def t_max_steps(self, dt_ms: float) -> int:
        """T_max in samples of ``dt_ms`` (rounded down, at least 1)."""
        return max(1, int(np.floor(self.t_max_ms / dt_ms + 1e-9)))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def kernel_array(self, dt_ms: float) -> np.ndarray:
        """The cost in the one packed form that every compiled kernel takes: a float64 array
        in the order of :data:`KERNEL_LAYOUT`, read with the named indices ``C_*`` of this
        module (numba freezes them at compile time). ``dt_ms`` is the control period (ms); it
        sets the ``t_max_steps`` and ``dt_ms`` entries, which only the env's kernel reads."""
        vals = {"t_max_steps": self.t_max_steps(dt_ms), "dt_ms": float(dt_ms),
                "accuracy_mode": ACCURACY_MODES.index(self.accuracy)}
        return np.array([vals[k] if k in vals else getattr(self, k) for k in KERNEL_LAYOUT],
                        dtype=np.float64)


KERNEL_LAYOUT: tuple[str, ...] = (
    "lambda_accuracy", "lambda_duration", "lambda_energy", "beta", "omega_scale", "window",
    "t_max_steps", "end_fraction", "min_peak_speed", "dt_ms", "torsion_weight",
    "lambda_fixation", "fixation_tension", "fixation_torque_weight", "accuracy_mode")
"""The entries of :meth:`CostParams.kernel_array`: the fields of that name, ``t_max_steps``
(T_max in samples of the period), ``dt_ms`` (the control period, ms) and ``accuracy_mode``
(the index of ``accuracy`` in :data:`ACCURACY_MODES`: :data:`ACC_ROTVEC` or
:data:`ACC_GAZE`)."""

N_KERNEL = len(KERNEL_LAYOUT)
(C_LA, C_LD, C_LE, C_BETA, C_OS, C_W, C_TMAX, C_FRAC, C_MINPK, C_DT, C_TW, C_LF, C_F0,
 C_WT, C_ACC) = range(N_KERNEL)

ACCURACY_MODES: tuple[str, ...] = ("rotvec", "gaze")
"""The values of ``CostParams.accuracy`` (module docstring); their index is the kernel code."""
ACC_ROTVEC, ACC_GAZE = 0, 1


_BOUNDED_FIELDS = ("lambda_accuracy", "lambda_duration", "lambda_energy", "beta", "omega_scale",
                   "min_peak_speed", "torsion_weight", "lambda_fixation", "fixation_tension",
                   "fixation_torque_weight")


REWARD_TERMS: tuple[str, ...] = ("duration", "accuracy", "energy", "fixation")
"""The cost terms in their order: the env's ``info["reward_<term>"]``, :meth:`CostTerms.weighted`
and the columns of a record's per-step rewards."""

FIXATION_WEIGHT = 0.01
"""1/N^2: ``lambda_fixation`` of the ``"gaze-2d-fixation"`` preset (docs/fixation.md: at a
30 deg fixation J_F is about 35 N^2, so lambda_F J_F ~ 0.35, of the order of the other terms;
the sensitivity runs use 1/3 and 3 times it)."""

PRESETS: dict[str, CostParams] = {
    "default": CostParams(),
    # Table II of the paper (lambda_A / lambda_D / lambda_E)
    "paper-linear": CostParams(lambda_accuracy=0.33, lambda_duration=1.00, lambda_energy=0.67),
    "paper-nonlinear": CostParams(lambda_accuracy=1.00, lambda_duration=0.04, lambda_energy=0.002),
    # reproduces the 147 ms cost minimum of the 22 deg saccade (Fig. 7 bottom), docs/calibration.md
    "paper-fig7": CostParams(lambda_energy=0.55, beta=0.004),
    # 2-D line-of-sight accuracy, torsion free (issue 23; docs/listing.md)
    "gaze-2d": CostParams(accuracy="gaze", torsion_weight=0.0),
    # gaze-2d plus the fixation-force cost J_F (issue 12 item 3; docs/fixation.md)
    "gaze-2d-fixation": CostParams(accuracy="gaze", torsion_weight=0.0,
                                   lambda_fixation=FIXATION_WEIGHT),
    # the rotation-vector accuracy without r_x (issue 12's "gaze-2d"): NOT torsion free, kept
    # for comparison (docs/listing.md)
    "rotvec-2d": CostParams(torsion_weight=0.0),
    "rotvec-2d-fixation": CostParams(torsion_weight=0.0, lambda_fixation=FIXATION_WEIGHT),
}


def get_cost(cost: CostParams | str | dict | None) -> CostParams:
    """A :class:`CostParams` from an instance, a preset name, a dict of fields, or None."""
    if cost is None:
        return PRESETS["default"]
    if isinstance(cost, CostParams):
        return cost
    if isinstance(cost, str):
        if cost not in PRESETS:
            raise ValueError(f"unknown cost preset {cost!r}; choose from {sorted(PRESETS)}")
        return PRESETS[cost]
    if isinstance(cost, dict):
        return CostParams(**cost)
    raise TypeError(f"cost must be CostParams, a preset name or a dict, got {type(cost).__name__}")


def parse_cost_spec(spec: str) -> CostParams:
    """``PRESET`` or ``PRESET:field=value[,field=value]`` (e.g.
    ``"gaze-2d-fixation:lambda_fixation=0.003"``) -> :class:`CostParams`: a preset with some
    fields changed, as the analysis CLIs take it.

    Raises:
        ValueError: an unknown preset or field, or a value that is not a number.
    """
    name, _, mods = str(spec).partition(":")
    cost = get_cost(name)
    if not mods:
        return cost
    fields = cost.to_dict()
    changes = {}
    for item in mods.split(","):
        key, eq, val = item.partition("=")
        if not eq or key not in fields:
            raise ValueError(f"bad cost modifier {item!r} in {spec!r}: use field=value with a "
                             f"field of CostParams ({sorted(fields)})")
        if isinstance(fields[key], str):  # a named mode (accuracy)
            changes[key] = val
            continue
        try:
            changes[key] = float(val)
        except ValueError:
            raise ValueError(f"bad value {val!r} for {key} in {spec!r}: a number") from None
    return cost.replace(**changes)


# --- compiled per-sample primitives (used by the env kernel too) ---------------------------

@njit(cache=True, inline="always")
def duration_cost(t_ms, beta):
    """J_D(t) = 1 - 1 / (1 + beta t)."""
    return 1.0 - 1.0 / (1.0 + beta * t_ms)


@njit(cache=True, inline="always")
def accuracy_sample(rx, ry, rz, wx, wy, wz, gy, gz, omega_scale):
    """|x_G - x|^2 for one sample, x = (r, omega_scale * omega)."""
    s2 = omega_scale * omega_scale
    return (rx * rx + (ry - gy) * (ry - gy) + (rz - gz) * (rz - gz)
            + s2 * (wx * wx + wy * wy + wz * wz))


@njit(cache=True, inline="always")
def weighted_accuracy_sample(rx, ry, rz, wx, wy, wz, gy, gz, omega_scale, torsion_weight):
    """:func:`accuracy_sample` with the torsion term r_x^2 weighted by ``torsion_weight``
    (1: equal to it exactly)."""
    s2 = omega_scale * omega_scale
    return (torsion_weight * (rx * rx) + (ry - gy) * (ry - gy) + (rz - gz) * (rz - gz)
            + s2 * (wx * wx + wy * wy + wz * wz))


@njit(cache=True, inline="always")
def gaze_of_rotvec(rx, ry, rz):
    """The gaze ``R(r) e_x`` (unit vector, head frame) of a rotation vector r (rad/2): the first
    column of R for the quaternion (1, r) / sqrt(1 + |r|^2), exactly scale-free."""
    n2 = 1.0 + rx * rx + ry * ry + rz * rz
    return (1.0 + rx * rx - ry * ry - rz * rz) / n2, 2.0 * (rx * ry + rz) / n2, \
        2.0 * (rx * rz - ry) / n2


@njit(cache=True, inline="always")
def gaze_error(rx, ry, rz, gy, gz):
    """``|g - t|^2 / 4 = sin^2(delta / 2)``: the gaze g of r against the gaze t of the goal's
    rotation vector (0, G_y, G_z) (delta the angle between them)."""
    ax, ay, az = gaze_of_rotvec(rx, ry, rz)
    tx, ty, tz = gaze_of_rotvec(0.0, gy, gz)
    dx, dy, dz = ax - tx, ay - ty, az - tz
    return 0.25 * (dx * dx + dy * dy + dz * dz)


@njit(cache=True, inline="always")
def gaze_error_grad(rx, ry, rz, gy, gz):
    """d :func:`gaze_error` / d r (3 values): with g = N(r) / n2, n2 = 1 + |r|^2 and e = g - t,
    d/dr_j = e . (dN/dr_j - 2 r_j g) / (2 n2)."""
    n2 = 1.0 + rx * rx + ry * ry + rz * rz
    ax, ay, az = gaze_of_rotvec(rx, ry, rz)
    tx, ty, tz = gaze_of_rotvec(0.0, gy, gz)
    ex, ey, ez = ax - tx, ay - ty, az - tz
    eg = ex * ax + ey * ay + ez * az
    h = 1.0 / n2  # dN/dr_x = 2 (rx, ry, rz), dN/dr_y = 2 (-ry, rx, -1), dN/dr_z = 2 (-rz, 1, rx)
    dx = h * ((ex * rx + ey * ry + ez * rz) - rx * eg)
    dy = h * ((-ex * ry + ey * rx - ez) - ry * eg)
    dz = h * ((-ex * rz + ey + ez * rx) - rz * eg)
    return dx, dy, dz


def gaze_jacobian(rotvec) -> np.ndarray:
    """d(R(r) e_x) / dr (3, 3) at a rotation vector r (rad/2), the derivative of
    :func:`gaze_of_rotvec`: column j is (dN/dr_j - 2 r_j g) / n2. It has rank 2; its null
    direction is the rotation-vector direction of a torsion about the gaze g (the linearisation
    of the ``"gaze"`` accuracy in :mod:`eye_gym.agents.linear_qp`)."""
    rx, ry, rz = (float(v) for v in np.asarray(rotvec, float).ravel()[-3:])
    n2 = 1.0 + rx * rx + ry * ry + rz * rz
    g = np.array(gaze_of_rotvec(rx, ry, rz))
    dN = 2.0 * np.array([[rx, -ry, -rz], [ry, rx, 1.0], [rz, -1.0, rx]])  # column j: dN/dr_j
    return (dN - 2.0 * np.outer(g, [rx, ry, rz])) / n2


@njit(cache=True, inline="always")
def window_accuracy(rx, ry, rz, wx, wy, wz, gy, gz, C):
    """J_A of one window sample under the packed cost ``C`` (:meth:`CostParams.kernel_array`):
    the position part of its accuracy mode plus the 3-D velocity part; the ``"rotvec"`` mode is
    :func:`weighted_accuracy_sample` itself (bit for bit)."""
    if C[C_ACC] == ACC_GAZE:
        s2 = C[C_OS] * C[C_OS]
        return gaze_error(rx, ry, rz, gy, gz) + s2 * (wx * wx + wy * wy + wz * wz)
    return weighted_accuracy_sample(rx, ry, rz, wx, wy, wz, gy, gz, C[C_OS], C[C_TW])


@njit(cache=True, inline="always")
def energy_sample(u, u_prev):
    """|u_k - u_{k-1}|^2 (rad^2)."""
    e = 0.0
    for m in range(u.shape[0]):
        d = u[m] - u_prev[m]
        e += d * d
    return e


@njit(cache=True, inline="always")
def fixation_sample(tension, f0, tx, ty, tz, w_tau):
    """J_F of one sample (N^2): sum_m (f_m - f_0)^2 of its cable tensions (N) plus
    w_tau |tau|^2 of its elastic torque tau = (tx, ty, tz) (N m), w_tau in 1/m^2."""
    e = 0.0
    for m in range(tension.shape[0]):
        d = tension[m] - f0
        e += d * d
    return e + w_tau * (tx * tx + ty * ty + tz * tz)


@njit(cache=True, inline="always")
def end_update(speed, peak, min_peak, fraction):
    """One sample of the causal saccade-end rule: returns (new peak so far, ended now)."""
    if speed > peak:
        peak = speed
    ended = peak >= min_peak and speed < fraction * peak
    return peak, ended


# --- whole trajectories -----------------------------------------------------------------------

def saccade_end(speed: np.ndarray, dt_ms: float, cost: CostParams | None = None) -> int:
    """Saccade end T in samples (1-based: sample n is ``speed[n-1]``), capped at T_max.

    Args:
        speed: eye speed |omega| (rad/s) after each command, (n,).
        dt_ms: sample period (ms).
    """
    cost = get_cost(cost)
    t_max = cost.t_max_steps(dt_ms)
    peak = 0.0
    for n in range(1, min(len(speed), t_max) + 1):
        peak, ended = end_update(float(speed[n - 1]), peak, cost.min_peak_speed,
                                 cost.end_fraction)
        if ended:
            return n
    return t_max


@dataclass(frozen=True)
class CostTerms:
    """The cost of one saccade: raw terms J_*, the weighted total J and the end sample T."""

    J_duration: float
    J_accuracy: float
    J_energy: float
    J: float
    T: int
    T_ms: float
    J_fixation: float = 0.0

    def weighted(self, cost: CostParams) -> dict[str, float]:
        return {"duration": cost.lambda_duration * self.J_duration,
                "accuracy": cost.lambda_accuracy * self.J_accuracy,
                "energy": cost.lambda_energy * self.J_energy,
                "fixation": cost.lambda_fixation * self.J_fixation}

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _window_rows(name: str, values, cols: int, n_min: int, unit: str) -> np.ndarray:
    """``values`` as a float array (n >= n_min, cols), or a ValueError naming ``name``."""
    a = np.asarray(values, float)
    if a.ndim != 2 or a.shape[1] != cols or len(a) < n_min:
        raise ValueError(f"episode_cost: {name} must be (n >= T + W = {n_min}, {cols}) {unit}, "
                         f"got shape {a.shape}")
    return a


def episode_cost(rotvec: np.ndarray, omega: np.ndarray, commands: np.ndarray,
                 u_prev: np.ndarray, goal: np.ndarray, dt_ms: float,
                 cost: CostParams | str | None = None, T: int | None = None,
                 tension: np.ndarray | None = None,
                 torque: np.ndarray | None = None) -> CostTerms:
    """Paper cost of a sampled trajectory (with J_F where ``lambda_fixation`` > 0).

    Args:
        rotvec: (n, 3) rotation vectors (rad/2) after each command.
        omega: (n, 3) angular velocities (rad/s, eye frame) after each command.
        commands: (n, 6) motor angles (rad), row k = u_k.
        u_prev: (6,) command held before the saccade (u_{-1}).
        goal: (2,) goal (G_y, G_z) or (3,) goal rotation vector whose x part is ignored
            (the paper's goal has zero torsion).
        dt_ms: sample period (ms).
        T: saccade end in samples; ``None`` applies the saccade-end rule.
        tension: (n, 6) cable tensions (N) at each sample (the env's ``info["tension"]``,
            :attr:`eye_gym.plant.Trajectory.tension`); needed only when ``lambda_fixation`` > 0
            (J_F is 0 without it otherwise).
        torque: (n, 3) elastic torques (N m, eye frame) at the same samples, state and command
            (:meth:`eye_gym.plant.EyePlant.elastic_torques`); needed only when
            ``lambda_fixation`` and ``fixation_torque_weight`` are both > 0.

    Raises:
        ValueError: a trajectory shorter than T + W samples, or ``lambda_fixation`` > 0
            without ``tension`` or (with ``fixation_torque_weight`` > 0) ``torque``, or with
            too few rows.
    """
    cost = get_cost(cost)
    rotvec = np.asarray(rotvec, float)
    omega = np.asarray(omega, float)
    commands = np.asarray(commands, float)
    g = np.asarray(goal, float).ravel()
    gy, gz = (g[0], g[1]) if g.size == 2 else (g[1], g[2])
    if T is None:
        T = saccade_end(np.linalg.norm(omega, axis=1), dt_ms, cost)
    W = cost.window
    if len(rotvec) < T + W or len(commands) < T + W:
        raise ValueError(f"trajectory has {len(rotvec)} samples; the cost needs T + W = {T + W}")
    J_D = float(duration_cost(T * dt_ms, cost.beta))
    J_A = 0.0
    C = cost.kernel_array(dt_ms)
    for n in range(T + 1, T + W + 1):
        r, w = rotvec[n - 1], omega[n - 1]
        J_A += window_accuracy(r[0], r[1], r[2], w[0], w[1], w[2], gy, gz, C)
    J_E = 0.0
    prev = np.asarray(u_prev, float)
    for k in range(T + W):
        J_E += energy_sample(commands[k], prev)
        prev = commands[k]
    J = cost.lambda_accuracy * J_A + cost.lambda_duration * J_D + cost.lambda_energy * J_E
    J_F = 0.0
    if cost.lambda_fixation > 0.0:  # skipped at 0: the other presets' J stays bit-identical
        if tension is None:
            raise ValueError(f"episode_cost: tension (n, 6) N is needed with lambda_fixation = "
                             f"{cost.lambda_fixation} > 0")
        ten = _window_rows("tension", tension, 6, T + W, "N")
        w_tau = cost.fixation_torque_weight
        tau = np.zeros((len(ten), 3))
        if w_tau > 0.0:
            if torque is None:
                raise ValueError(f"episode_cost: torque (n, 3) N m is needed with "
                                 f"fixation_torque_weight = {w_tau} > 0")
            tau = _window_rows("torque", torque, 3, T + W, "N m")
        for n in range(T + 1, T + W + 1):
            t = tau[n - 1]
            J_F += fixation_sample(ten[n - 1], cost.fixation_tension, t[0], t[1], t[2], w_tau)
        J = J + cost.lambda_fixation * J_F
    return CostTerms(J_D, float(J_A), float(J_E), float(J), int(T), float(T * dt_ms),
                     float(J_F))
