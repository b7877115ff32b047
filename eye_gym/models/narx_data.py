"""Training data for the NARX forward model (paper Section VII-B, Fig. 9).

Random saccade sequences on the true plant: each sequence is a chain of random *pulse-step*
events around the primary-position pretension ``u0`` (Eq. 22), simulated at 1 ms with the
compiled plant (:func:`eye_gym.plant.kernels.rollout_kernel`) and down-sampled to the control
period (3 ms, like the paper and like the env).

One event (all durations whole control periods, so a command is held over each 3-ms period):

* step level ``u_step = u0 + D d + C c + jitter``: an antagonist differential ``d`` per pair
  (``DataConfig.differential_rad``; straight cables: MR-LR horizontal up to +/-0.5 rad, IR-SR
  vertical and IO-SO torsional up to +/-1 rad), a common-mode co-contraction ``c`` per pair
  (+/-0.3 rad) and per-motor jitter (0.03 rad);
* a pulse before it (probability 0.85) of 1-20 periods (3-60 ms):
  ``u_pulse = u_step + g (u_step - u_step_prev)`` with overshoot gain ``g`` in [0, 3], sometimes
  with per-motor noise, so that saturated commands (0 and 3 rad) and slack cables occur, as in
  the optimal controllers' pulses;
* a hold of 10-250 periods (30-750 ms); commands clipped to [0, u_max].

An event that would carry the eye beyond ``max_angle_deg`` (75 deg) from primary is redrawn with
a smaller pulse (a flip through 180 deg would make the rotation vector blow up).

Sample convention (the same as :mod:`eye_gym.cost` and the env): ``u[k]`` is applied from state
``x[k]`` for one control period and yields ``x[k + 1]``; ``x`` is (r, omega), r the rotation vector
(rad/2), omega (rad/s, eye frame).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from eye_gym.params import U_MAX
from eye_gym.plant import EyePlant
from eye_gym.plant import kernels as K

GENERATOR_VERSION = "narx-data-1"
"""Bumped whenever the command generator changes (stored in every data file)."""

DIFFERENTIALS_RAD: dict[str, tuple[float, float, float]] = {
    "straight": (0.5, 1.0, 1.0),
    "wrapped": (1.25, 1.3, 1.0),
}
"""``PlantParams.cable_path`` -> the largest antagonist differential (rad) of the MR-LR, IR-SR
and IO-SO pairs (:attr:`DataConfig.differential_rad`) for data that cover the same orientations.
The straight plant's were chosen for it (1st-99th percentile of the data: horizontal -48..+61,
vertical +/-33, torsion +/-18 deg). The wrapped eye needs far larger horizontal differentials
for the same gaze (the Eq. (22) pretension's LR - MR at 30 deg right / left: +1.05 / -1.91 rad
wrapped, +0.56 / -0.15 straight; the wrapped LR keeps its full moment arm ``eye_radius``): with
the straight ranges its data reach only +/-20 deg horizontally (4 x 30 s, seed 0). The wrapped
ranges were picked from 4 x 30-s probes (1.5/2.0/2.5 x the horizontal range, 1.2-1.3 x the
vertical) as the smallest with comparable coverage; the full wrapped set (20 x 1e5 ms, seed 0)
covers horizontal -48..+46, vertical -32..+32, torsion -20..+20 deg, and 12 % of its commands
sit at a bound of [0, 3] rad (straight: 4 %)."""


@dataclass(frozen=True)
class DataConfig:
    """Size and sampling of a NARX data set.

    | field | default | unit | meaning |
    |---|---|---|---|
    | ``n_sequences`` | 20 | | independent sequences, each from rest at primary |
    | ``sequence_ms`` | 100000 | ms | length of each (20 x 1e5 ms = the paper's 2e6 ms) |
    | ``dt_ms`` | 3 | ms | sampling (= control) period; physics at 1 ms |
    | ``seed`` | 0 | | seed of ``numpy.random.default_rng`` (sequence i uses child i) |
    | ``u_max`` | 3 | rad | upper motor bound |
    | ``max_angle_deg`` | 75 | deg | largest excursion from primary an event may cause |
    | ``integrator`` | "rk4" | | plant integrator |
    | ``differential_rad`` | (0.5, 1, 1) | rad | largest antagonist differential of MR-LR, IR-SR, |
    |  |  |  | IO-SO (:data:`DIFFERENTIALS_RAD` per cable path) |
    """

    n_sequences: int = 20
    sequence_ms: int = 100_000
    dt_ms: int = 3
    seed: int = 0
    u_max: float = U_MAX
    max_angle_deg: float = 75.0
    integrator: str = "rk4"
    differential_rad: tuple[float, float, float] = DIFFERENTIALS_RAD["straight"]

    def __post_init__(self) -> None:
        d = tuple(float(v) for v in self.differential_rad)
        if len(d) != 3 or not all(np.isfinite(v) and v >= 0 for v in d):
            raise ValueError(f"differential_rad must be 3 finite values >= 0 (rad), got "
                             f"{self.differential_rad!r}")
        object.__setattr__(self, "differential_rad", d)
        if self.n_sequences < 1:
            raise ValueError(f"n_sequences must be >= 1, got {self.n_sequences}")
        if self.dt_ms < 1 or int(self.dt_ms) != self.dt_ms:
            raise ValueError(f"dt_ms must be a whole number of ms >= 1, got {self.dt_ms}")
        if self.sequence_ms < 10 * self.dt_ms:
            raise ValueError(f"sequence_ms must be >= 10 periods, got {self.sequence_ms}")
        if not 0 < self.u_max:
            raise ValueError("u_max must be positive")

    @property
    def n_samples(self) -> int:
        """Control periods per sequence."""
        return int(self.sequence_ms // self.dt_ms)


@dataclass
class NarxData:
    """A data set: ``x`` (S, n + 1, 6) states (r rad/2, omega rad/s), ``u`` (S, n, 6) commands
    (rad), ``u0`` (6,) the pretension the sequences start from, ``meta`` the provenance."""

    x: np.ndarray
    u: np.ndarray
    u0: np.ndarray
    meta: dict

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, x=self.x, u=self.u, u0=self.u0,
                            meta=np.array(json.dumps(self.meta)))
        return path

    @classmethod
    def load(cls, path: str | Path) -> NarxData:
        with np.load(path, allow_pickle=False) as z:
            missing = {"x", "u", "u0", "meta"} - set(z.files)
            if missing:
                raise ValueError(f"{path} is not a NARX data file (missing {sorted(missing)})")
            meta = json.loads(str(z["meta"]))
            return cls(z["x"], z["u"], z["u0"], meta)


def _draw_event(rng: np.random.Generator, u0: np.ndarray, u_prev_step: np.ndarray,
                u_max: float, shrink: float, differential: tuple[float, float, float]
                ) -> tuple[np.ndarray, np.ndarray, int, int]:
    """(pulse level, step level, pulse periods, hold periods) of one random pulse-step."""
    d = rng.uniform(-1.0, 1.0, 3) * np.array(differential) * shrink  # MR-LR, IR-SR, IO-SO
    c = rng.uniform(-0.3, 0.3, 3)
    step = u0.copy()
    # (agonist, antagonist) per pair: +d on LR/SR/SO, -d on MR/IR/IO
    for (ag, an), dp, cp in zip(((3, 1), (2, 0), (5, 4)), d, c, strict=True):
        step[ag] += dp + cp
        step[an] += -dp + cp
    step = np.clip(step + rng.normal(0.0, 0.03, 6), 0.0, u_max)
    n_pulse = 0
    pulse = step
    if rng.uniform() < 0.85:
        n_pulse = int(rng.integers(1, 21))
        g = rng.uniform(0.0, 3.0) * shrink
        pulse = step + g * (step - u_prev_step)
        if rng.uniform() < 0.3:
            pulse = pulse + rng.normal(0.0, 0.3, 6) * shrink
        pulse = np.clip(pulse, 0.0, u_max)
    n_hold = int(rng.integers(10, 251))
    return pulse, step, n_pulse, n_hold


def _run(plant: EyePlant, s: np.ndarray, U: np.ndarray, m: int):
    """Simulate commands ``U`` (n, 6), each held ``m`` physics steps, from a copy of ``s``:
    (final state, rotation vectors (n m, 3), omega (n m, 3)) at 1 ms."""
    U1 = np.repeat(U, m, axis=0)
    q = np.empty((len(U1), 4))
    w = np.empty((len(U1), 3))
    f = np.empty((len(U1), 6))
    s_new = s.copy()
    K.rollout_kernel(plant.P, plant.integ_id, plant.substeps, s_new, U1, q, w, f)
    return s_new, q[:, 1:] / q[:, :1], w


def _simulate_sequence(plant: EyePlant, cfg: DataConfig, u0: np.ndarray, rng: np.random.Generator
                       ) -> tuple[np.ndarray, np.ndarray, int, int, list[int]]:
    """One sequence: states (n + 1, 6), commands (n, 6) at the sampling period, the number of
    redrawn events and of restarts, and the samples where a (re)start at rest begins."""
    n, m = cfg.n_samples, cfg.dt_ms
    x = np.empty((n + 1, 6))
    u = np.empty((n, 6))
    x[0] = 0.0
    s = K.initial_state()
    u_step_prev = u0.copy()
    k = 0
    n_redrawn = 0
    max_r = np.tan(np.radians(cfg.max_angle_deg) / 2.0)
    n_restarts = 0
    starts = [0]
    while k < n:
        shrink = 1.0
        accepted = False
        for _attempt in range(6):
            pulse, step, n_p, n_h = _draw_event(rng, u0, u_step_prev, cfg.u_max, shrink,
                                                     cfg.differential_rad)
            n_ev = min(n_p + n_h, n - k)
            U = np.empty((n_ev, 6))
            U[:n_p] = pulse
            U[n_p:] = step
            s_try, r, w = _run(plant, s, U, m)
            if np.max(np.linalg.norm(r, axis=1)) <= max_r:
                accepted = True
                break
            n_redrawn += 1
            shrink *= 0.5
        if not accepted:  # hold the pretension: the eye relaxes towards primary
            n_ev = min(50, n - k)
            U = np.tile(u0, (n_ev, 1))
            step = u0.copy()
            s_try, r, w = _run(plant, s, U, m)
            if np.max(np.linalg.norm(r, axis=1)) > max_r:
                # rare: restart at rest at primary; windows must not cross this sample
                n_restarts += 1
                s = K.initial_state()
                x[k] = 0.0
                starts.append(k)
                s_try, r, w = _run(plant, s, U, m)
        s = s_try
        u[k:k + n_ev] = U
        x[k + 1:k + n_ev + 1, :3] = r[m - 1::m]
        x[k + 1:k + n_ev + 1, 3:] = w[m - 1::m]
        k += n_ev
        u_step_prev = step
    return x, u, n_redrawn, n_restarts, starts


def generate(cfg: DataConfig | None = None, plant: EyePlant | None = None,
             progress: bool = False) -> NarxData:
    """Generate a NARX data set on the true plant (see the module docstring).

    Args:
        cfg: sizes, sampling and seed (default :class:`DataConfig`: 20 x 1e5 ms at 3 ms).
        plant: the plant (default ``EyePlant(integrator=cfg.integrator)``).
        progress: show a tqdm bar over sequences.
    """
    cfg = DataConfig() if cfg is None else cfg
    plant = EyePlant(integrator=cfg.integrator) if plant is None else plant
    t0 = time.perf_counter()
    u0 = plant.pretension()
    children = np.random.SeedSequence(cfg.seed).spawn(cfg.n_sequences)
    xs, us, redrawn, restarts, starts = [], [], 0, 0, []
    it = range(cfg.n_sequences)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="NARX data", unit="seq")
    for i in it:
        x, u, nr, ns, st = _simulate_sequence(plant, cfg, u0, np.random.default_rng(children[i]))
        xs.append(x.astype(np.float32))
        us.append(u.astype(np.float32))
        redrawn += nr
        restarts += ns
        starts.append(st)
    meta = {
        "generator_version": GENERATOR_VERSION,
        "plant_digest": plant.params.digest(),
        "integrator": plant.integrator,
        "substeps": plant.substeps,
        "config": json.loads(json.dumps(asdict(cfg))),  # as a file holds it (lists)
        "physics_dt_ms": plant.dt * 1000.0,
        "sample_dt_ms": cfg.dt_ms,
        "total_ms": cfg.n_sequences * cfg.n_samples * cfg.dt_ms,
        "events_redrawn": int(redrawn),
        "restarts": int(restarts),
        "segment_starts": starts,
        "generation_s": round(time.perf_counter() - t0, 2),
        "layout": "x[s, k] = (r_x, r_y, r_z [rad/2], w_x, w_y, w_z [rad/s]) after k periods; "
                  "u[s, k] (IR..SO, rad) held from x[s, k] to x[s, k+1]",
    }
    return NarxData(np.stack(xs), np.stack(us), u0.astype(np.float64), meta)


def coverage_deg(data: NarxData) -> dict[str, list[float]]:
    """1st/99th percentile and extremes of each rotation-vector component in degrees
    (2 atan(r), the paper's Fig. 9 axes)."""
    deg = np.degrees(2.0 * np.arctan(data.x[..., :3].reshape(-1, 3).astype(np.float64)))
    out = {}
    for j, name in enumerate(("torsion_x", "vertical_y", "horizontal_z")):
        v = deg[:, j]
        out[name] = [float(np.min(v)), float(np.percentile(v, 1)), float(np.percentile(v, 99)),
                     float(np.max(v))]
    return out


def plot_coverage(data: NarxData, path: str | Path, window_ms: int = 3000,
                  max_points: int = 60000) -> Path:
    """Fig. 9-style figure: commands over ``window_ms`` and the (x, y) and (y, z) coverage."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dt = data.meta["sample_dt_ms"]
    n = int(window_ms // dt)
    t = np.arange(n) * dt
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    for m, name in enumerate(("IR", "MR", "SR", "LR", "IO", "SO")):
        ax[0].step(t, data.u[0, :n, m], where="post", lw=0.8, label=name)
    ax[0].set(xlabel="time (ms)", ylabel="motor angle (rad)", ylim=(-0.05, 3.05),
              title=f"random motor commands ({window_ms} ms)")
    ax[0].legend(ncol=3, fontsize=7)
    deg = np.degrees(2.0 * np.arctan(data.x[..., :3].reshape(-1, 3).astype(np.float64)))
    rng = np.random.default_rng(0)
    idx = rng.choice(len(deg), size=min(max_points, len(deg)), replace=False)
    d = deg[idx]
    ax[1].scatter(d[:, 0], d[:, 1], s=0.3, alpha=0.3)
    ax[1].set(xlabel="r_x torsion (deg)", ylabel="r_y vertical (deg)", title="(x, y) plane")
    ax[2].scatter(d[:, 2], d[:, 1], s=0.3, alpha=0.3)
    ax[2].set(xlabel="r_z horizontal (deg, + = leftward)", ylabel="r_y vertical (deg)",
              title="(z, y) plane")
    for a in ax[1:]:
        a.set_aspect("equal", adjustable="datalim")
        a.grid(alpha=0.3)
    total_s = data.meta["total_ms"] / 1000.0
    fig.suptitle(f"NARX training data: {total_s:.0f} s on the true plant, sampled at {dt} ms "
                 f"(sub-sample of {len(d)} points shown)")
    fig.tight_layout()
    from eye_gym.plotting import save_figure

    return save_figure(fig, path, dpi=110)
