"""Episode set-up shared by the single and the batched env: starts, goals, pretension.

:class:`EyeRows` is the one reset path of :class:`~eye_gym.envs.bioeye.BioEyeEnv` (one row) and
:class:`~eye_gym.envs.vector.BioEyeVectorEnv` (one row per eye).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from eye_gym import rotations as rot
from eye_gym._jit import njit
from eye_gym.checks import real_vector
from eye_gym.envs import step_kernel as EK
from eye_gym.plant import EyePlant, NoEquilibriumError

BASE_START_MODES = ("zero", "random", "continuous", "chain")
START_MODES = BASE_START_MODES + ("mixture",)
DEFAULT_START_MIXTURE: dict[str, float] = {"zero": 0.25, "random": 0.25, "continuous": 0.5}
"""Weights of ``start_mode="mixture"``: each episode's start mode is drawn with these
probabilities from the eye's generator. The default covers the evaluation's starts: primary
position, resting eccentric starts (``random``, up to ``random_start_max_deg``) and starts
where the last saccade ended (``continuous``: its torsion included, at rest)."""
MAX_START_ROTATION_DEG = 90.0
"""deg: largest rotation angle of a start orientation from primary (torsion included); keeps
the rotation vector r = tan(rho/2) n of the observation finite (|r| <= 1)."""
START_FALLBACKS = ("", "nearest", "primary")
_FALLBACK_NAMES = np.array(START_FALLBACKS)
_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)
"""``info["start_fallback"]``: "" the start as asked, "nearest" the nearest feasible resting
orientation on the same gaze direction, "primary" primary position (see :class:`EyeRows`)."""
RESET_OPTIONS = ("goal", "start")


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


def draw_start_mode(rng: np.random.Generator, modes: tuple[str, ...], cdf: np.ndarray) -> str:
    """One of ``modes`` drawn with cumulative probabilities ``cdf`` from one uniform draw of
    ``rng``: the start draw of ``start_mode="mixture"`` (:meth:`EyeRows.reset`, for BioEye-v0
    and BioEyePlan-v0, single and batched)."""
    k = int(np.searchsorted(cdf, rng.random(), side="right"))
    return modes[min(k, len(modes) - 1)]


def check_start_mixture(mixture: Any, modes: tuple[str, ...] = BASE_START_MODES
                        ) -> tuple[tuple[str, ...], np.ndarray]:
    """Validated ``start_mixture``: (the modes of positive weight, their cumulative
    probabilities), in the order of ``modes`` whatever the dict's order, so that the same
    weights draw the same starts for the same seeds however the dict was written (metadata saved
    with sorted keys and read back, a yml). A mode of weight 0 is left out, so no rounding of
    the cumulative sum (its last entry can be 1 - 2^-53) ever draws it.

    Args:
        modes: the modes a mixture may name (BioEyePlan-v0 leaves out "chain").

    Raises:
        TypeError: not a dict of mode -> weight.
        ValueError: an unknown mode, a weight that is negative or not finite, or weights
            summing to 0.
    """
    allowed = f"a dict mapping modes of {modes} to weights >= 0 (not all 0)"
    if not isinstance(mixture, dict) or not mixture:
        raise TypeError(f"start_mixture must be {allowed}; got {mixture!r}")
    unknown = [k for k in mixture if k not in modes]
    if unknown:
        raise ValueError(f"start_mixture has unknown start modes {unknown}; allowed: {allowed}")
    w = real_vector(list(mixture.values()), "start_mixture weights", allowed)
    p = probabilities(w, "start_mixture", allowed, mixture)
    ordered = [m for m in modes if m in mixture]
    q = p[[list(mixture).index(m) for m in ordered]]
    keep = q > 0
    return tuple(m for m, k in zip(ordered, keep, strict=True) if k), np.cumsum(q[keep])


def probabilities(w: np.ndarray, name: str, allowed: str, given: Any) -> np.ndarray:
    """Weights ``w`` (finite, >= 0, not all 0) normalised to sum to 1: divided by their largest
    first, so that weights near float64's limit (1e308, whose sum overflows) keep their ratios.

    Raises:
        ValueError: a weight that is negative or not finite, or all 0; the message names
            ``name`` and shows ``given``.
    """
    if w.size == 0 or not np.all(np.isfinite(w)) or np.any(w < 0) or not w.max() > 0:
        raise ValueError(f"{name} must be {allowed}; got {given!r}")
    w = w / w.max()  # in [0, 1]: the sum below is at most len(w)
    return w / w.sum()


def check_in_range(az_el, range_deg: float, what: str) -> np.ndarray:
    """A finite (azimuth_deg, elevation_deg) pair within ``range_deg`` of primary.

    Raises:
        TypeError: not real numbers.
        ValueError: another shape, NaN/inf, or outside the range.
    """
    az_el = real_vector(az_el, what, "(azimuth_deg, elevation_deg)")
    if az_el.shape != (2,) or not np.all(np.isfinite(az_el)):
        raise ValueError(f"{what} must be (azimuth_deg, elevation_deg), finite, got "
                         f"{az_el.tolist()}")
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
    direction uniform; redrawn until it lies inside the oculomotor range.

    After ``max_tries`` draws outside it (only when the range barely admits the amplitudes), the
    goal is the gaze ``amp_range[0]`` deg from the start towards primary position, which lies
    inside whenever the start does and ``amp_range[0] <= range_deg``: a reset never fails."""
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
    g0 = np.array([gx, gy, gz])
    t = _PRIMARY_GAZE - float(g0 @ _PRIMARY_GAZE) * g0  # tangent at g0 towards primary
    nt = float(np.linalg.norm(t))
    t = t / nt if nt > 1e-12 else np.array([0.0, -1.0, 0.0])
    a = math.radians(lo)
    az, el = rot.gaze_to_azel(math.cos(a) * g0 + math.sin(a) * t)
    return np.array([float(az), float(el)])


def sample_start(rng: np.random.Generator, max_deg: float) -> np.ndarray:
    """A resting eccentric orientation in Listing's plane, uniform over the disc of gaze
    eccentricities up to ``max_deg``."""
    ecc = max_deg * np.sqrt(rng.uniform())
    direction = rng.uniform(0.0, 360.0)
    g = offset_gaze(np.array([1.0, 0.0, 0.0]), ecc, direction)
    az, el = rot.gaze_to_azel(g)
    return rot.listing_quat(az, el)


def start_problem(q: np.ndarray, range_deg: float) -> str | None:
    """Why the unit quaternion ``q`` is no valid start (None if it is one): gaze beyond
    ``range_deg`` from primary, or a rotation beyond :data:`MAX_START_ROTATION_DEG`."""
    ecc = eccentricity_deg(rot.gaze_direction(q))
    if not ecc <= range_deg + 1e-9:
        return (f"its gaze is {ecc:.1f} deg from primary, outside the oculomotor range of "
                f"{range_deg:g} deg")
    angle = math.degrees(2.0 * math.atan2(math.sqrt(q[1] ** 2 + q[2] ** 2 + q[3] ** 2), abs(q[0])))
    if not angle <= MAX_START_ROTATION_DEG:
        return (f"it is a {angle:.1f} deg rotation from primary (torsion included), more than "
                f"{MAX_START_ROTATION_DEG:g} deg")
    return None


def parse_start(start: Any, range_deg: float) -> str | np.ndarray:
    """A validated ``options["start"]``: a mode name, or the unit quaternion of an
    ``(azimuth_deg, elevation_deg)`` pair or of a quaternion (w, x, y, z).

    Raises:
        ValueError: an unknown name, a wrong shape, NaN/inf, a zero quaternion, or a start
            beyond the oculomotor range or :data:`MAX_START_ROTATION_DEG`.
        TypeError: a value that is neither a string nor real numbers.
    """
    allowed = f"one of {START_MODES}, (azimuth_deg, elevation_deg) or a quaternion (w, x, y, z)"
    if isinstance(start, str):
        if start not in START_MODES:
            raise ValueError(f"options['start'] must be {allowed}; got {start!r}")
        return start
    a = real_vector(start, "options['start']", allowed)
    if a.shape not in ((2,), (4,)) or not np.all(np.isfinite(a)):
        raise ValueError(f"options['start'] must be {allowed}, finite; got {a.tolist()}")
    if a.shape == (2,):
        q = rot.listing_quat(a[0], a[1])
    else:
        n = float(np.linalg.norm(a))
        if not 1e-6 < n < 1e6:
            raise ValueError(f"options['start'] quaternion must have a norm in (1e-6, 1e6) "
                             f"(it is normalised); got {a.tolist()}")
        q = rot.quat_canonical(a)
    why = start_problem(q, range_deg)
    if why is not None:
        raise ValueError(f"options['start'] {a.tolist()} is not a valid start: {why}")
    return q


@njit(cache=True)
def _end_metrics_kernel(end_quat, start_quat, goal_azel, err, ok):
    """Row-wise kernel of :func:`end_metrics` (compiled: the single env calls it at every
    episode end, the batched env for all eyes that finished in a step)."""
    for i in range(end_quat.shape[0]):
        az, el = math.radians(goal_azel[i, 0]), math.radians(goal_azel[i, 1])
        g = (math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az), math.sin(el))
        ang = np.empty(2)
        for j in range(2):
            q = end_quat[i] if j == 0 else start_quat[i]
            w, x, y, z = q[0], q[1], q[2], q[3]
            n2 = w * w + x * x + y * y + z * z
            # gaze: first column of R(q)
            a0, a1, a2 = (n2 - 2 * (y * y + z * z)) / n2, 2 * (x * y + w * z) / n2, \
                2 * (x * z - w * y) / n2
            c0, c1, c2 = a1 * g[2] - a2 * g[1], a2 * g[0] - a0 * g[2], a0 * g[1] - a1 * g[0]
            ang[j] = math.degrees(math.atan2(math.sqrt(c0 * c0 + c1 * c1 + c2 * c2),
                                             a0 * g[0] + a1 * g[1] + a2 * g[2]))
        err[i] = ang[0]
        ok[i] = ang[0] <= max(1.0, 0.15 * ang[1])


def end_metrics(end_quat: np.ndarray, start_quat: np.ndarray,
                goal_azel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(gaze_error_deg, is_success)`` of finished saccades (rows of the (k, 4), (k, 4) and
    (k, 2) arrays): the angle between the final gaze and the goal; success = within 15% of the
    amplitude (humans undershoot by about 10%) or 1 deg."""
    k = end_quat.shape[0]
    err, ok = np.empty(k), np.empty(k, np.bool_)
    _end_metrics_kernel(np.ascontiguousarray(end_quat, float),
                        np.ascontiguousarray(start_quat, float),
                        np.ascontiguousarray(goal_azel, float), err, ok)
    return err, ok


class EyeRows:
    """Workspace rows of N eyes and the one reset path of the single and the batched env.

    Row ``i`` holds eye ``i``'s plant state, pretension, goal and episode status (columns of
    :mod:`eye_gym.envs.step_kernel`); ``OBS[i]`` its observation. :meth:`reset` starts the
    next episode; :meth:`end_episodes` gives the metrics of terminated ones.

    Carry-over: a "continuous" or "chain" start begins where the eye is when :meth:`reset` is
    called, i.e. the row's current state and held command, whether the last episode
    terminated, was truncated (a ``TimeLimit`` wrapper, ``max_episode_steps``; the env cannot
    see it, so nothing is stored at the episode end: the state is read at the reset), or was
    cut short by calling ``reset()``; before the first reset nothing is carried ("zero").

    Fallback: a drawn or carried start ("random", "continuous", "chain") that is not a valid
    start (gaze beyond the oculomotor range, a rotation beyond :data:`MAX_START_ROTATION_DEG`,
    or no tensioned equilibrium there) is replaced by the resting Listing orientation on the
    same gaze direction at the largest eccentricity, among ``min(ecc, range)`` times
    1, 3/4, 1/2 and 1/4, where Eq. (22) has a solution ("nearest"), else by primary position
    ("primary"); a "chain" start then rests there with its pretension re-solved.
    ``start_fallback[i]`` says which (:data:`START_FALLBACKS`). An explicit
    ``options["start"]`` is never replaced: it is validated by :func:`parse_start` and an
    infeasible one raises ``ValueError``.

    Args:
        plant: the eye plant (its packed parameters are used by the kernels).
        cost_vector: the cost constants of :func:`step_kernel.cost_vector`.
        n: number of rows (eyes).
        pretension: the Eq. (22) solver with its primary-position cache.
        start_mode: the default start, one of :data:`START_MODES`.
        start_mixture: mode -> weight of ``start_mode="mixture"`` (None:
            :data:`DEFAULT_START_MIXTURE`).

    Attributes:
        episode_start_mode: per row, the start mode of its current episode (``"zero"``,
            ``"random"``, ``"continuous"`` or ``"chain"``, the mixture's draw for
            ``"mixture"``), or ``"given"`` for an explicit orientation; ``""`` before the first
            reset.
        random_start_max_deg: eccentricity limit (deg) of "random" starts.
        goal_amplitude_deg: (low, high) deg amplitude range of drawn goals.
        oculomotor_range_deg: largest gaze eccentricity (deg) of starts and goals.
    """

    def __init__(self, plant: EyePlant, cost_vector: np.ndarray, n: int, pretension:
                 PretensionCache, start_mode: str, random_start_max_deg: float,
                 goal_amplitude_deg: tuple[float, float], oculomotor_range_deg: float,
                 start_mixture: dict[str, float] | None = None) -> None:
        self.plant = plant
        self.C = cost_vector
        self.n = int(n)
        self.pretension = pretension
        self.start_mode = start_mode
        mixture = DEFAULT_START_MIXTURE if start_mixture is None else start_mixture
        self._mix_modes, self._mix_cdf = check_start_mixture(mixture)
        self.start_mixture = dict(mixture)
        self.episode_start_mode = np.full(n, "", dtype=f"<U{max(map(len, START_MODES))}")
        self.random_start_max_deg = float(random_start_max_deg)
        self.goal_amplitude_deg = goal_amplitude_deg
        self.oculomotor_range_deg = float(oculomotor_range_deg)
        self.WS = np.zeros((n, EK.W_SIZE))
        self.OBS = np.zeros((n, EK.OBS_SIZE), np.float32)
        self.has_eye = np.zeros(n, np.bool_)  # row i holds an eye (it has been reset)
        self.goal_azel = np.zeros((n, 2))
        self.start_quat = np.tile(PRIMARY_QUAT, (n, 1))
        self.fallback_code = np.zeros(n, np.int8)  # index into START_FALLBACKS

    @property
    def start_fallback(self) -> np.ndarray:
        """Per row, the :data:`START_FALLBACKS` entry of the current episode's start."""
        return _FALLBACK_NAMES[self.fallback_code]

    def with_rows(self, n: int) -> EyeRows:
        """A fresh set of ``n`` rows with the same configuration."""
        return EyeRows(self.plant, self.C, n, self.pretension, self.start_mode,
                       self.random_start_max_deg, self.goal_amplitude_deg,
                       self.oculomotor_range_deg, self.start_mixture)

    def check_options(self, options: dict | None, extra: tuple[str, ...] = ()) -> dict:
        """Validated reset options: ``goal`` as (azimuth, elevation), ``start`` through
        :func:`parse_start`; unknown keys (other than ``extra``) raise ``ValueError``."""
        if options is None:
            return {}
        if not isinstance(options, dict):
            raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
        out = dict(options)
        unknown = set(out) - set(RESET_OPTIONS) - set(extra)
        if unknown:
            raise ValueError(f"unknown reset options {sorted(map(str, unknown))}; allowed: "
                             f"{sorted(RESET_OPTIONS + tuple(extra))}")
        if out.get("goal") is not None:
            out["goal"] = check_in_range(out["goal"], self.oculomotor_range_deg,
                                         "options['goal']")
        if out.get("start") is not None:
            out["start"] = parse_start(out["start"], self.oculomotor_range_deg)
        return out

    def end_episodes(self, rows: np.ndarray | int) -> tuple[np.ndarray, np.ndarray]:
        """``(gaze_error_deg, is_success)`` (:func:`end_metrics`) of the episodes of ``rows``
        (indices or a mask) that have just terminated."""
        w = self.WS[rows].reshape(-1, EK.W_SIZE)
        return end_metrics(w[:, EK.W_INFO + EK.I_QUAT:EK.W_INFO + EK.I_QUAT + 4],
                           self.start_quat[rows].reshape(-1, 4),
                           self.goal_azel[rows].reshape(-1, 2))

    def carried_start_problem(self, i: int, mode: str) -> str | None:
        """Why row ``i``'s next ``mode`` ("continuous"/"chain") start would fall back (the
        carried state, where the eye is now, is no valid start), or None: it would be used as
        it is."""
        if mode not in ("continuous", "chain") or not self.has_eye[i]:
            return None
        state = self.WS[i, EK.W_S:EK.W_S + 10]
        q = state[:4]
        if not np.any(q != 0.0) or not np.all(np.isfinite(state)):
            return f"the last episode ended in an invalid state {state.tolist()}"
        q = rot.quat_canonical(q)
        why = start_problem(q, self.oculomotor_range_deg)
        if why is None and mode == "continuous" and self._solve(q) is None:
            why = "there is no tensioned equilibrium there (Eq. 22)"
        return None if why is None else f"the last episode ended where {why}"

    def _solve(self, q: np.ndarray) -> np.ndarray | None:
        """Pretension at ``q``, or None where it has no solution."""
        try:
            u = self.pretension(q)
        except NoEquilibriumError:
            return None
        return u if np.all(np.isfinite(u)) else None

    def _fallback(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """The documented replacement of an invalid drawn or carried start ``q``."""
        if np.all(np.isfinite(q)):
            g = rot.gaze_direction(q)
            ecc = min(eccentricity_deg(g), self.oculomotor_range_deg)
            # direction of g seen from primary: rightward (-y) and upward (z) tangent parts
            norm = math.hypot(g[1], g[2])
            if norm > 1e-9 and ecc > 1e-9:
                for f in (1.0, 0.75, 0.5, 0.25):
                    # the Listing orientation whose gaze is ecc * f from primary, same direction
                    gf = offset_gaze(_PRIMARY_GAZE, f * ecc, math.degrees(math.atan2(g[2], -g[1])))
                    qn = rot.quat_canonical(
                        rot.listing_quat(*(float(x) for x in rot.gaze_to_azel(gf))))
                    if start_problem(qn, self.oculomotor_range_deg) is None:
                        u = self._solve(qn)
                        if u is not None:
                            return qn, u, 1  # "nearest"
        return PRIMARY_QUAT, self.pretension.primary, 2  # "primary"

    def reset(self, i: int, rng: np.random.Generator, start: str | np.ndarray | None = None,
              goal: np.ndarray | None = None) -> None:
        """Start row ``i``'s next episode: start, goal, pretension, workspace and observation.

        Args:
            i: the row.
            rng: the eye's generator (random starts and goals).
            start: a mode name or a quaternion validated by :meth:`check_options`; None:
                ``start_mode``.
            goal: (azimuth, elevation) deg validated by :meth:`check_options`; None: drawn.

        Raises:
            ValueError: an explicit ``start`` quaternion without a tensioned equilibrium.
        """
        start = self.start_mode if start is None else start
        if isinstance(start, str) and start == "mixture":
            start = draw_start_mode(rng, self._mix_modes, self._mix_cdf)
        chain = False
        fallback = 0
        if isinstance(start, str):
            carried = start in ("continuous", "chain") and self.has_eye[i]
            if start == "random":
                q0 = sample_start(rng, self.random_start_max_deg)
            elif carried:  # where the eye is now (copies: the row is overwritten below)
                carry_state = self.WS[i, EK.W_S:EK.W_S + 10].copy()
                carry_command = self.WS[i, EK.W_INFO + EK.I_U:EK.W_INFO + EK.I_U + 6].copy()
                q0 = carry_state[:4]
                q0 = rot.quat_canonical(q0) if np.any(q0 != 0.0) else np.full(4, np.nan)
                chain = start == "chain"
            else:  # "zero", or nothing carried yet
                q0 = PRIMARY_QUAT
        else:
            q0 = start
        if q0 is not PRIMARY_QUAT and not chain:
            q0 = rot.quat_canonical(q0)
        if q0 is PRIMARY_QUAT:  # the common case, kept cheap (RL resets every ~20-75 steps)
            u_hold = self.pretension.primary
        else:
            ok = bool(np.all(np.isfinite(q0))) and \
                start_problem(q0, self.oculomotor_range_deg) is None  # see carried_start_problem
            if chain and ok and np.all(np.isfinite(carry_state)):
                u_hold = carry_command
            else:
                chain = False
                u_hold = self._solve(q0) if ok else None
                if u_hold is None:
                    if not isinstance(start, str):
                        raise ValueError(f"options['start'] {np.round(q0, 6).tolist()} is not a "
                                         "valid start: no tensioned equilibrium there (Eq. 22)")
                    q0, u_hold, fallback = self._fallback(q0)
        if goal is None:
            goal = sample_goal(rng, q0, self.goal_amplitude_deg, self.oculomotor_range_deg)
        self.goal_azel[i] = goal
        self.start_quat[i] = q0
        self.fallback_code[i] = fallback
        self.episode_start_mode[i] = start if isinstance(start, str) else "given"
        g = rot.listing_rotvec(goal[0], goal[1])
        w = self.WS[i]
        EK.reset_row(self.plant.P, w, q0, u_hold, g[1:],
                     _ZERO3 if q0 is PRIMARY_QUAT else q0[1:] / q0[0], self.C, self.OBS[i])
        self.has_eye[i] = True
        if chain:  # the full plant state and the last command carry over
            w[EK.W_S + 4:EK.W_S + 10] = carry_state[4:10]
            EK.write_outputs(w, w[EK.W_INFO + EK.I_U:EK.W_INFO + EK.I_U + 6], self.C,
                             self.OBS[i])
