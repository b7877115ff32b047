"""Shared test helpers: the authors' reference trajectories shipped in ``tests/data``, and a
command line run in a process group of its own, to be stopped by a signal."""

import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

os.environ.setdefault("MPLBACKEND", "Agg")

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
