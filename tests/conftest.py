import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT.parent / "shared" / "reference" / "plant-cases"


def load_case(n: int):
    if not CASES.exists():
        pytest.skip(f"reference plant cases not found at {CASES}")
    U = np.loadtxt(CASES / f"case{n}_commands.csv", delimiter=",")
    ref = np.loadtxt(CASES / f"case{n}_states_sub1.csv", delimiter=",")
    conv = np.loadtxt(CASES / f"case{n}_states_sub100.csv", delimiter=",")
    return U, ref, conv
