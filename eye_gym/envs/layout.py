"""The one named layout of BioEye-v0's observation vector and info block.

Every reader of an observation entry or an info array (the env's docstring table, the
observation bounds, the compiled step kernel, the info dicts of the single and the batched env,
the wrappers in ``eye_gym.agents.rl``) takes its indices from here, in the spirit of Gymnasium
Hopper-v5's ``observation_structure``::

    from eye_gym.envs.layout import OBS
    goal_yz = obs[OBS["goal"]]          # slice(6, 8)
    env.unwrapped.observation_structure  # {"rotvec": 3, "omega": 3, ...}

Changing an entry changes the observation space, so the shipped agents would need retraining.
The compiled kernel (:mod:`eye_gym.envs.step_kernel`) freezes these indices at compile time:
after editing this file, clear numba's cache (``__pycache__``) of that module.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

OMEGA_OBS_SCALE = 0.05
"""s: the observation's angular-velocity scaling (20 rad/s -> 1)."""
ROTVEC_BOUND = 1.5
"""rad/2: bound of the rotation-vector entries (|r| = 1.5 is a 112 deg rotation)."""
OMEGA_BOUND = 3.0
"""Bound of the scaled angular velocities (60 rad/s)."""


@dataclass(frozen=True)
class Entry:
    """One named block of a flat vector.

    Attributes:
        name: key (also the info dict key for info entries).
        start: first index.
        size: number of components.
        unit: physical unit or scaling of the stored values.
        low: lower bound of every component (observation entries).
        high: upper bound of every component.
        description: what the values are.
    """

    name: str
    start: int
    size: int
    unit: str
    low: float
    high: float
    description: str

    @property
    def slice(self) -> slice:
        return slice(self.start, self.start + self.size)

    @property
    def stop(self) -> int:
        return self.start + self.size


def chain_entries(rows: list[tuple[str, int, str, float, float, str]]) -> tuple[Entry, ...]:
    """Entries laid out back to back from index 0."""
    out, start = [], 0
    for name, size, unit, lo, hi, desc in rows:
        out.append(Entry(name, start, size, unit, lo, hi, desc))
        start += size
    return tuple(out)


OBS_ENTRIES: tuple[Entry, ...] = chain_entries([
    ("rotvec", 3, "rad/2", -ROTVEC_BOUND, ROTVEC_BOUND, "rotation vector r = tan(rho/2) n"),
    ("omega", 3, "0.05 * rad/s", -OMEGA_BOUND, OMEGA_BOUND, "angular velocity omega (eye frame)"),
    ("goal", 2, "rad/2", -1.0, 1.0, "goal (G_y, G_z) of x_G = (0, G_y, G_z)"),
    ("prev_action", 6, "normalised", -1.0, 1.0, "previous action (the held command)"),
    ("saccade_ended", 1, "0/1", 0.0, 1.0, "saccade ended (10%-of-peak rule)"),
    ("window_left", 1, "", 0.0, 1.0, "accuracy-window samples left / W"),
    ("peak_speed", 1, "0.05 * rad/s", 0.0, OMEGA_BOUND, "peak speed so far"),
    ("speed_to_peak", 1, "", 0.0, 1.0, "speed / peak speed so far (ends below 0.1)"),
    ("elapsed", 1, "", 0.0, 2.0, "samples elapsed / T_max"),
    ("start_yz", 2, "rad/2", -ROTVEC_BOUND, ROTVEC_BOUND, "start Listing coordinates (r_y, r_z)"),
])
"""The observation entries in order (the table of ``BioEyeEnv``'s docstring)."""

OBS: dict[str, slice] = {e.name: e.slice for e in OBS_ENTRIES}
"""Observation slice by name."""
OBS_SIZE: int = OBS_ENTRIES[-1].stop
OBSERVATION_STRUCTURE: dict[str, int] = {e.name: e.size for e in OBS_ENTRIES}
"""Entry sizes by name, as Hopper-v5's ``observation_structure``."""

INFO_ENTRIES: tuple[Entry, ...] = chain_entries([
    ("rotvec", 3, "rad/2", -np.inf, np.inf, "rotation vector (unclipped)"),
    ("quat", 4, "", -1.0, 1.0, "orientation quaternion (w, x, y, z)"),
    ("omega", 3, "rad/s", -np.inf, np.inf, "angular velocity (eye frame)"),
    ("motor_angles", 6, "rad", 0.0, np.inf, "motor angles applied (IR..SO)"),
    ("tension", 6, "N", -np.inf, np.inf, "cable tensions (<= 0: slack)"),
    ("elastic_torque", 3, "N m", -np.inf, np.inf,
     "net elastic torque of the cables (eye frame; the hold part of J_F)"),
])
"""The per-step physical quantities the step kernel writes into each workspace row; the info
dicts carry them under these names (plus ``slack = tension <= 0``)."""
INFO: dict[str, slice] = {e.name: e.slice for e in INFO_ENTRIES}
INFO_SIZE: int = INFO_ENTRIES[-1].stop


def observation_bounds() -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 arrays of the observation space, from :data:`OBS_ENTRIES`."""
    lo = np.empty(OBS_SIZE, np.float32)
    hi = np.empty(OBS_SIZE, np.float32)
    for e in OBS_ENTRIES:
        lo[e.slice] = e.low
        hi[e.slice] = e.high
    return lo, hi


_INFO_ITEMS = tuple(INFO.items())
_INFO_ITEMS_2D = tuple((k, (slice(None), s)) for k, s in _INFO_ITEMS)


def info_arrays(buf: np.ndarray) -> dict[str, np.ndarray]:
    """Named views of an info block ``buf`` ((INFO_SIZE,) or (N, INFO_SIZE)), plus ``slack``
    (kept cheap: the single env builds one per step)."""
    out = {k: buf[s] for k, s in (_INFO_ITEMS if buf.ndim == 1 else _INFO_ITEMS_2D)}
    out["slack"] = out["tension"] <= 0.0
    return out
