"""Shared test helpers: the authors' reference trajectories shipped in ``tests/data``, the
rounding tolerances of the suite, derived from the arithmetic (:data:`EPS` and the bounds below),
and a command line run in a process group of its own, to be stopped by a signal."""

import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from eye_gym._mujoco import select_gl_backend
from eye_gym.params import PlantParams

os.environ.setdefault("MPLBACKEND", "Agg")
# MuJoCo fixes its OpenGL backend (MUJOCO_GL) when first imported: choose it as eye_gym's renderer
# does (egl, then osmesa, headless) before a test imports mujoco (tests/test_mujoco.py does)
select_gl_backend()

DATA = Path(__file__).resolve().parent / "data"
CASES = DATA / "plant-cases"
"""Trajectories of the authors' simulator (copied verbatim; see tests/data/README.md)."""

CASE_ROWS = {1: 300, 2: 400}


def load_case(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference case ``n``: commands (T, 6) rad, the simulator's states at 1 ms (T, 7) and the
    converged states at 10 us (T, 7); state columns q_w, q_x, q_y, q_z, w_x, w_y, w_z.

    Raises:
        FileNotFoundError: if the shipped data are missing (a broken checkout, never a skip).
    """
    U = np.loadtxt(CASES / f"case{n}_commands.csv", delimiter=",")
    ref = np.loadtxt(CASES / f"case{n}_states_sub1.csv", delimiter=",")
    conv = np.loadtxt(CASES / f"case{n}_states_sub100.csv", delimiter=",")
    T = CASE_ROWS[n]
    assert U.shape == (T, 6) and ref.shape == conv.shape == (T, 7), (U.shape, ref.shape)
    return U, ref, conv


class StoppableRun:
    """A command started in a session (so a process group) of its own, its output in files, to
    be stopped mid-run as a terminal (Ctrl-C: SIGINT to the whole group) or ``kill PID`` would,
    and checked for processes left behind."""

    def __init__(self, cmd: list[str], cwd: Path, logs: Path, env: dict | None = None) -> None:
        logs.mkdir(parents=True, exist_ok=True)
        self.out, self.err = logs / "stdout", logs / "stderr"
        with open(self.out, "w") as o, open(self.err, "w") as e:
            self.proc = subprocess.Popen(cmd, cwd=cwd, stdout=o, stderr=e, env=env,
                                         start_new_session=True)
        self.stopped_at: float | None = None

    def stderr(self) -> str:
        return self.err.read_text()

    def wait_for(self, ready: Callable[[], bool], timeout: float, what: str) -> None:
        """Poll ``ready`` until it holds; fails if the command ends or ``timeout`` s pass."""
        t0 = time.monotonic()
        while not ready():
            assert self.proc.poll() is None, f"ended before {what}: {self.stderr()}"
            assert time.monotonic() - t0 < timeout, f"no {what} in {timeout} s: {self.stderr()}"
            time.sleep(0.05)

    def send(self, sig: int, group: bool) -> None:
        self.stopped_at = time.monotonic()
        (os.killpg if group else os.kill)(self.proc.pid, sig)

    def finish(self, timeout: float) -> tuple[int, float]:
        """(exit status, seconds from the signal to the exit); kills the group after timeout."""
        try:
            rc = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            raise AssertionError(f"still running {timeout} s after the signal: "
                                 f"{self.stderr()}") from None
        return rc, time.monotonic() - (self.stopped_at or 0.0)

    def left_behind(self, timeout: float = 5.0) -> list[int]:
        """Live processes of the group (workers, a fork server), polled until there are none
        or ``timeout`` s pass (a fork server exits when it sees its parent gone). Zombies do
        not count: an orphan's is reaped by whoever adopts it, which may never happen here."""
        t0 = time.monotonic()
        while True:
            left = _group_members(self.proc.pid)
            if not left or time.monotonic() - t0 > timeout:
                return left
            time.sleep(0.1)


def _group_members(pgid: int) -> list[int]:
    """Live (not zombie) processes of process group ``pgid``."""
    proc = Path("/proc")
    if not proc.is_dir():  # no /proc: signal 0 to the group (counts zombies too)
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return []
        return [pgid]
    left = []
    for d in proc.iterdir():
        if not d.name.isdigit():
            continue
        try:  # fields after "(comm)": state, ppid, pgrp
            state, _, pgrp = (d / "stat").read_text().rsplit(")", 1)[1].split()[:3]
        except (OSError, ValueError):
            continue
        if int(pgrp) == pgid and state != "Z":
            left.append(int(d.name))
    return left


EPS = float(np.finfo(np.float64).eps)
"""2.2e-16: the spacing of float64 numbers at 1. Rounding tolerances in the tests are written as
(number of roundings) x EPS x (magnitude of the values involved), derived from the arithmetic of
both sides, never from one machine's measured deviation: that differs between CPUs (AVX2 vs
AVX-512 kernels of numpy and OpenBLAS, numba's target CPU and its FMA contraction, BLAS threads).
Exact equality is kept only where the same code computes both sides on one machine."""

Q_NORMALISE = 4 * EPS
"""Change of a unit quaternion's components by one more normalisation (the envs' and
quat_canonical's q / |q|): its norm (4 squares, 3 sums, a root: 3 half-ulps) is off 1 by that
and by the input's own normalisation error, and the division adds half an ulp."""


def return_rtol(n_steps: int) -> float:
    """Relative difference of an episode's return (the env's rewards summed) and -J of
    episode_cost or of a planner's cost on the same trajectory: the return is a running sum of
    n rewards of one sign (n roundings), J sums the same per-sample terms in another order, and
    the env's duration rewards are differences of J_D (each within 3 roundings of J_D <= 1)
    that telescope to J_D(T): 4 n EPS in all (1.8e-14 at 20 steps)."""
    return 4 * n_steps * EPS


def tension_rounding(params: PlantParams, u_max: float = 4.0) -> float:
    """Rounding bound (N) of one cable tension, or of the difference of two computations of it
    (numpy, or the compiled kernel in another context with other FMA contractions).

    A tension is k (length + extra length + r u - l0) / l0: a difference of lengths, the cable's
    own from a rotation matrix, a difference of points and a square root (about 16 roundings of
    half an ulp, i.e. 8 EPS, of the sum of those lengths, < 0.5 m for the defaults), scaled by
    k / l0 (<= 146 N/m): 1.3e-13 N, where the tension itself is about 6 N.
    """
    p = params
    lengths = (np.linalg.norm(p.head_points, axis=1).max()
               + np.linalg.norm(p.eye_points, axis=1).max() + p.extra_length.max()
               + p.spindle_radius * u_max + p.rest_length.max())
    return float(8 * EPS * lengths * p.cable_k / p.rest_length.min())


def torque_rounding(params: PlantParams, tension: np.ndarray) -> float:
    """Rounding bound (N m) of a net elastic torque that vanishes (an equilibrium's residual),
    or of the difference of two computations of the same torque: each of the six terms
    e x (f d / |d|) carries its tension's rounding (:func:`tension_rounding`) times the lever
    |e| (4 cm), and 16 EPS of |e| f for the directions, the cross products, the sum and a
    backward-stable solve of the equilibrium (3.6e-14 N m at 6.5 N tensions)."""
    e = float(np.linalg.norm(params.eye_points, axis=1).max())
    f = np.abs(np.asarray(tension, float))
    return float(e * (len(f) * tension_rounding(params) + 16 * EPS * f.sum()))


def rollout_rounding(n_steps: int, scale: float = 1.0) -> float:
    """Bound on the rounding of a state (or a quantity of size ``scale`` computed from it)
    after ``n_steps`` integration steps, or on the difference of two computations of the same
    trajectory (another simulator, compilation or stage combination): each step adds about 16
    roundings (8 EPS) of the state's size, and the damped plant carries them forward without
    amplifying them, so they add up linearly (a stable integrator's round-off)."""
    return 8 * EPS * n_steps * scale
