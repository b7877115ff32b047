"""Fixed saccade sets for evaluation: the paper's 24 targets, an oculomotor-range grid and a
held-out set.

The paper (arXiv 2203.00488, Section VII-A and Fig. 7 top) describes "24 different target
locations in horizontal, vertical and oblique directions with amplitudes between 5 and 33
degrees from straight-ahead" but does not print the list. :func:`paper_set` defines one that
matches that description and contains every saccade the paper shows individually:

* 8 directions (0, 45, ..., 315 deg; 0 = rightward, 90 = upward) x 3 rings;
* the rings are component magnitudes m = 5, 11.3 and 22.6 deg: cardinal targets at
  (azimuth, elevation) = (+/-m, 0) or (0, +/-m), oblique targets at (+/-m, +/-m).
  Amplitudes from primary: 5, 11.3, 22.6 deg (cardinal) and 7.1, 16.0, 31.5 deg (oblique), so
  the set spans 5 to 31.5 deg and has 8 targets in each of Table III's bins (< 10, 10-20,
  20-35 deg). It holds the 22.6 deg rightward and upward saccades (Fig. 7 bottom, Fig. 14) and
  the [22.6, 22.6] deg oblique one (Fig. 15).

Sequences (:data:`SEQUENCES`):

* ``"zero"``: every saccade from primary position (the paper's zero-initial sequence);
* ``"continuous"``: the first from the saccade's own start (primary for the paper set), each
  later one from where the previous ended (the paper's continuous sequence). The paper does not
  give its order; ours is the list order: ring by ring from small to large, counter-clockwise
  from rightward, so consecutive saccades are 4 to 24 deg long;
* ``"given"``: each saccade from its own start specification (the oculomotor grid).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from eye_gym import rotations as rot

SEQUENCES: tuple[str, ...] = ("zero", "continuous", "given")

PAPER_RINGS_DEG: tuple[float, ...] = (5.0, 11.3, 22.6)
"""Component magnitudes (deg) of the paper set's three rings."""

DIRECTIONS_DEG: tuple[int, ...] = (0, 45, 90, 135, 180, 225, 270, 315)


@dataclass(frozen=True)
class Saccade:
    """One saccade of a set.

    Attributes:
        goal_azel: goal (azimuth deg rightward +, elevation deg up +).
        start: ``"zero"`` (primary position) or a resting start (azimuth, elevation) deg in
            Listing's plane (zero torsion).
        label: short human-readable name, unique inside a set.
    """

    goal_azel: tuple[float, float]
    start: str | tuple[float, float] = "zero"
    label: str = ""

    @property
    def start_azel(self) -> tuple[float, float]:
        return (0.0, 0.0) if self.start == "zero" else (float(self.start[0]), float(self.start[1]))

    @property
    def amplitude_deg(self) -> float:
        """Angle (deg) between the start gaze and the goal gaze."""
        g0 = rot.azel_to_gaze(*self.start_azel)
        g1 = rot.azel_to_gaze(*self.goal_azel)
        return float(rot.angle_between_deg(g0, g1))

    @property
    def eccentricity_deg(self) -> float:
        """Angle (deg) between primary gaze and the goal gaze."""
        return float(rot.angle_between_deg(np.array([1.0, 0.0, 0.0]),
                                           rot.azel_to_gaze(*self.goal_azel)))

    def to_dict(self) -> dict:
        return {"goal_azel": list(self.goal_azel),
                "start": self.start if isinstance(self.start, str) else list(self.start),
                "label": self.label}


@dataclass(frozen=True)
class SaccadeSet:
    """A named list of saccades and the sequences it is meant to be run in."""

    name: str
    saccades: tuple[Saccade, ...]
    sequences: tuple[str, ...]
    description: str = ""

    def __len__(self) -> int:
        return len(self.saccades)

    def __iter__(self):
        return iter(self.saccades)


def _direction_label(direction_deg: float) -> str:
    names = {0: "R", 45: "RU", 90: "U", 135: "LU", 180: "L", 225: "LD", 270: "D", 315: "RD"}
    return names.get(int(round(direction_deg)) % 360, f"{direction_deg:.0f}deg")


def paper_set() -> SaccadeSet:
    """The paper's 24 targets (module docstring), all from primary position."""
    out = []
    for m in PAPER_RINGS_DEG:
        for d in DIRECTIONS_DEG:
            ph = np.radians(d)
            # cardinal: magnitude m along the axis; oblique: m in both components
            az = m * float(np.sign(np.round(np.cos(ph), 6)))
            el = m * float(np.sign(np.round(np.sin(ph), 6)))
            out.append(Saccade((az, el), "zero", f"{_direction_label(d)}{m:g}"))
    return SaccadeSet("paper", tuple(out), ("zero", "continuous"),
                      "24 targets: 8 directions x component magnitudes 5, 11.3, 22.6 deg")


def oculomotor_set(seed: int = 0, n: int = 48, max_ecc_deg: float = 30.0,
                   amplitude_deg: tuple[float, float] = (4.0, 30.0)) -> SaccadeSet:
    """A grid of starts and goals across the oculomotor range (main sequence and Listing
    statistics, as the authors' follow-up paper does).

    Starts: primary and the 8 directions at 10 and 20 deg eccentricity (17 starts). Each start
    gets goals in evenly spread directions (offset per start, so directions are not repeated)
    with amplitudes drawn from ``amplitude_deg``; a goal beyond ``max_ecc_deg`` from primary is
    redrawn. Deterministic for a given ``seed``.
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    from eye_gym.envs.episode import eccentricity_deg, offset_gaze

    rng = np.random.default_rng(seed)
    starts: list[tuple[float, float]] = [(0.0, 0.0)]
    for ecc in (10.0, 20.0):
        for d in DIRECTIONS_DEG:
            g = offset_gaze(np.array([1.0, 0.0, 0.0]), ecc, d)
            az, el = rot.gaze_to_azel(g)
            starts.append((round(float(az), 3) + 0.0, round(float(el), 3) + 0.0))
    out = []
    golden = 137.50776405
    for i in range(n):
        s = starts[i % len(starts)]
        g0 = rot.azel_to_gaze(*s)
        for _ in range(1000):
            amp = rng.uniform(*amplitude_deg)
            direction = (i * golden + rng.uniform(-10.0, 10.0)) % 360.0
            g = offset_gaze(g0, amp, direction)
            if eccentricity_deg(g) <= max_ecc_deg:
                break
        else:  # pragma: no cover - the ranges above always admit a goal
            raise RuntimeError("could not draw an oculomotor-set goal")
        az, el = rot.gaze_to_azel(g)
        start = "zero" if s == (0.0, 0.0) else s
        out.append(Saccade((round(float(az), 3), round(float(el), 3)), start, f"grid{i:02d}"))
    return SaccadeSet("oculomotor", tuple(out), ("given",),
                      f"{n} saccades from 17 starts (0, 10, 20 deg eccentric), amplitudes "
                      f"{amplitude_deg[0]:g}-{amplitude_deg[1]:g} deg, goals <= {max_ecc_deg:g} "
                      "deg from primary")


def heldout_set(seed: int = 2024, n: int = 24, amplitude_deg: tuple[float, float] = (6.0, 30.0),
                min_direction_gap_deg: float = 10.0) -> SaccadeSet:
    """Goals never used in training or evaluation callbacks: from primary position, amplitude
    uniform in ``amplitude_deg``, direction uniform but at least ``min_direction_gap_deg`` away
    from the paper set's 8 directions, and no amplitude within 0.5 deg of a paper-set one.
    Deterministic for a given ``seed`` (default 2024; training code must not use these goals).
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    from eye_gym.envs.episode import offset_gaze

    paper_amps = np.array([s.amplitude_deg for s in paper_set()])
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        amp = rng.uniform(*amplitude_deg)
        direction = rng.uniform(0.0, 360.0)
        gap = abs((direction + 22.5) % 45.0 - 22.5)
        if gap < min_direction_gap_deg or np.min(np.abs(paper_amps - amp)) < 0.5:
            continue
        g = offset_gaze(np.array([1.0, 0.0, 0.0]), amp, direction)
        az, el = rot.gaze_to_azel(g)
        out.append(Saccade((round(float(az), 3), round(float(el), 3)), "zero",
                           f"held{len(out):02d}"))
    return SaccadeSet("heldout", tuple(out), ("zero", "continuous"),
                      f"{n} random goals (seed {seed}), amplitudes {amplitude_deg[0]:g}-"
                      f"{amplitude_deg[1]:g} deg, directions >= {min_direction_gap_deg:g} deg "
                      "from the paper set's")


SETS = {"paper": paper_set, "oculomotor": oculomotor_set, "heldout": heldout_set}


def get_set(name: str, seed: int | None = None) -> SaccadeSet:
    """A set by name (``paper``, ``oculomotor``, ``heldout``); ``seed`` for the random ones
    (None: each set's default)."""
    if name not in SETS:
        raise ValueError(f"unknown saccade set {name!r}; choose from {sorted(SETS)}")
    if name == "paper" or seed is None:
        return SETS[name]()
    return SETS[name](seed=seed)


QUICK_LABELS: tuple[str, ...] = ("R5", "U11.3", "RU11.3", "R22.6", "U22.6", "RU22.6")
"""The paper-set saccades of a quick run (``evaluate.py --quick``; other sets: their first 6)."""


def quick_subset(s: SaccadeSet) -> SaccadeSet:
    """6 saccades of ``s``: :data:`QUICK_LABELS` of the paper set, the first 6 of another."""
    if s.name == "paper":
        items = tuple(x for x in s.saccades if x.label in QUICK_LABELS)
    else:
        items = s.saccades[:6]
    return SaccadeSet(s.name, items, s.sequences, s.description + " (quick subset)")


def sequences_for(s: SaccadeSet, requested) -> list[str]:
    """The sequences ``s`` is run in of those ``requested``: a set of given starts (the
    oculomotor grid) always runs ``"given"``, the others the requested ones they allow."""
    if s.sequences == ("given",):
        return ["given"]
    return [q for q in requested if q in s.sequences]
