"""Shared test helpers: the authors' reference trajectories shipped in ``tests/data``."""

import os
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
