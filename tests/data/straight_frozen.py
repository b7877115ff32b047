"""Freeze the straight-cable plant's outputs (tests/data/straight_frozen.npz).

    .venv/bin/python tests/data/straight_frozen.py

Run once at commit 62d4cb0, before ``PlantParams.cable_path`` existed (issue 21; main at
d64eaf0, the branch's base after a rebase, gives the same file bit for bit), so that
``tests/test_wrap.py::test_straight_path_is_the_previous_kernel`` can check that the default
(straight) path still gives the previous kernels' bits. The file records the host (LLVM CPU
name, numba version) it was computed on: exact equality is asserted only there; elsewhere the
test compares to a few ulps (another CPU may contract multiply-adds differently).
"""

from __future__ import annotations

import os
from pathlib import Path

import llvmlite.binding as llvm
import numba
import numpy as np

from eye_gym import rotations as rot
from eye_gym.cost import CostParams
from eye_gym.plant import EyePlant
from eye_gym.plant import kernels as K
from eye_gym.plant.adjoint import cost_terms_grad

OUT = Path(__file__).resolve().parent / "straight_frozen.npz"
CASES = Path(__file__).resolve().parent / "plant-cases"


def inputs() -> dict[str, np.ndarray]:
    """The frozen inputs: orientations within ~35 deg, velocities and commands (one slack)."""
    rng = np.random.default_rng(20240521)
    n = 12
    az, el, tor = rng.uniform(-35, 35, n), rng.uniform(-35, 35, n), rng.uniform(-8, 8, n)
    Q = np.array([rot.quat_mul(rot.listing_quat(a, e),
                               [np.cos(np.radians(t) / 2), np.sin(np.radians(t) / 2), 0, 0])
                  for a, e, t in zip(az, el, tor, strict=True)])
    W = rng.normal(0.0, 3.0, (n, 3))
    W[0] = 0.0  # at rest: the dead-zone branch
    u0 = EyePlant().pretension()
    U = u0 + rng.normal(0.0, 0.5, (n, 6))
    U[3, 1] = -1.0  # a slack cable
    return {"Q": Q, "W": W, "U": U}


def outputs(plant_rk4: EyePlant, plant_ref: EyePlant, x: dict[str, np.ndarray]) -> dict:
    """Every kernel output the straight path feeds, from the inputs ``x``."""
    Q, W, U = x["Q"], x["W"], x["U"]
    P = plant_rk4.P
    n = len(Q)
    out = {"elastic": np.empty((n, 3)), "total": np.empty((n, 3)), "tension": np.empty((n, 6)),
           "rk4_1": np.empty((n, 10)), "rk4_3": np.empty((n, 10)), "ref": np.empty((n, 10))}
    for i in range(n):
        q, w, u = Q[i], W[i], U[i]
        out["elastic"][i] = K.elastic_torque(P, q[0], q[1], q[2], q[3], u)
        out["total"][i] = K.total_torque(P, q[0], q[1], q[2], q[3], w[0], w[1], w[2], u)
        K.tensions(P, K.initial_state(q), u, out["tension"][i])
        for key, integ, nsub in (("rk4_1", 1, 1), ("rk4_3", 1, 3), ("ref", 0, 1)):
            s = K.initial_state(q, w, (0.01, -0.02, 0.03))
            K.step(P, integ, nsub, s, u)
            out[key][i] = s
    U2 = np.loadtxt(CASES / "case2_commands.csv", delimiter=",")
    for key, plant in (("case2_rk4", plant_rk4), ("case2_ref", plant_ref)):
        tr = plant.rollout(U2)
        out[key] = np.hstack([tr.quat, tr.omega, tr.tension])
    # the adjoint: a 3-ms-control plan of 24 rows with every cost term on (J_F with torque)
    rng = np.random.default_rng(7)
    u0 = plant_rk4.pretension()
    Up = np.clip(u0 + rng.normal(0.0, 0.8, (24, 6)), 0.05, 4.0)
    s0 = K.initial_state(Q[1], W[1])
    C = CostParams(window=8, lambda_accuracy=1.0, lambda_energy=0.01, omega_scale=0.01,
                   torsion_weight=0.5, lambda_fixation=0.02, fixation_tension=6.5,
                   fixation_torque_weight=100.0).kernel_array(3.0)
    ja, je, jf, S, G = cost_terms_grad(P, 1, 1, 3, s0, Up, u0, 0.05, -0.08, 12, C, True)
    out["plan_U"] = Up
    out["plan_J"] = np.array([ja, je, jf])
    out["plan_S"] = S
    out["plan_G"] = G
    out["pretension"] = np.array([plant_rk4.pretension(q) for q in Q[1:4]])
    return out


def host() -> str:
    """The machine and toolchain that computed the file."""
    return f"{llvm.get_host_cpu_name()} numba {numba.__version__} numpy {np.__version__}"


TARGET_OVERRIDES = ("NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "NUMBA_OPT", "NUMBA_FASTMATH",
                    "NPY_DISABLE_CPU_FEATURES", "NPY_ENABLE_CPU_FEATURES", "OPENBLAS_CORETYPE")


def default_target() -> bool:
    """Whether the kernels compile for this host's own CPU with numba's and numpy's defaults,
    the condition the file was frozen under (CI's second run compiles for a generic CPU, whose
    multiply-adds round differently)."""
    return not any(os.environ.get(k) for k in TARGET_OVERRIDES)


def main() -> None:
    x = inputs()
    out = outputs(EyePlant(), EyePlant(integrator="reference"), x)
    np.savez_compressed(OUT, host=np.array(host()), **x, **out)
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes) on {host()}")


if __name__ == "__main__":
    main()
