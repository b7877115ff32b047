"""Our plant step against ``mujoco.mj_step`` on the same model, in the same run, both cable paths.

    python benchmarks/bench_mujoco.py [--quick]

Both integrate the same eye (eye_gym.plant.mjcf) with RK4 at 1 ms, one command per step (the
default plant's conditions; dead zone off, which MuJoCo lacks). Per path it times

* ``EyePlant.rollout``: T steps in one compiled call (how the env and the optimisers run it);
* ``EyePlant.step`` called once per step from Python (validation and dispatch included);
* ``mj_step`` called once per step from Python with the command's spring lengths set before
  each (what the MuJoCo model needs to play commands), and ``mj_step`` alone, command held.

It prints microseconds per step and the ratios to ``mj_step`` alone, and the largest orientation
difference between the two rollouts (deg) as a check that both ran the same saccade.
Needs the optional ``mujoco`` package (``pip install eye_gym[mujoco]``).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from eye_gym import rotations as rot
from eye_gym.params import PlantParams
from eye_gym.plant import EyePlant
from eye_gym.plant.mjcf import MujocoEye


def best_of(f, repeats: int = 5) -> float:
    """Smallest wall time (s) of ``repeats`` calls of ``f``."""
    out = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        out = min(out, time.perf_counter() - t)
    return out


def commands(plant: EyePlant, T: int) -> tuple[np.ndarray, np.ndarray]:
    """Repeated 300-ms pulse-step saccades between (-15, -10) and (15, 10) deg, T rows."""
    qa, qb = rot.listing_quat(-15.0, -10.0), rot.listing_quat(15.0, 10.0)
    ua, ub = plant.pretension(qa), plant.pretension(qb)
    one = np.tile(ub, (300, 1))
    one[:30] = ua + 2.5 * (ub - ua)
    back = np.tile(ua, (300, 1))
    back[:30] = ub + 2.5 * (ua - ub)
    U = np.tile(np.vstack([one, back]), (T // 600 + 1, 1))[:T]
    return qa, U


def bench_path(path: str, T: int) -> None:
    """Time and print one cable path."""
    p = PlantParams(cable_path=path, deadzone=False)
    plant, mj = EyePlant(p), MujocoEye(p)
    q0, U = commands(plant, T)
    plant.rollout(U[:10], q0)  # compile
    t_roll = best_of(lambda: plant.rollout(U, q0)) / T

    def ours_loop():
        s = np.r_[q0, np.zeros(6)]
        for u in U:
            plant.step(s, u)

    m, d, mj_step = mj.model, mj.data, mj.mujoco.mj_step

    def mj_cmd():
        mj.set_state(q0)
        for u in U:
            mj.set_command(u)
            mj_step(m, d)

    def mj_hold():
        mj.set_state(q0)
        mj.set_command(U[0])
        for _ in range(T):
            mj_step(m, d)

    t_loop = best_of(ours_loop, 3) / T
    t_mjc = best_of(mj_cmd, 3) / T
    t_mjh = best_of(mj_hold, 3) / T
    tr = plant.rollout(U[:3000], q0)
    q, _ = mj.rollout(U[:3000], q0)
    dev = rot.quat_angle_deg(tr.quat, q).max()
    print(f"== {path} ==")
    for name, t in (("EyePlant.rollout (compiled loop)  ", t_roll),
                    ("EyePlant.step from Python         ", t_loop),
                    ("mj_step + set_command from Python ", t_mjc)):
        print(f"  {name} {1e6 * t:8.3f} us   {t / t_mjh:6.3f} x mj_step")
    print(f"  mj_step alone, command held        {1e6 * t_mjh:8.3f} us   (anchor)")
    print(f"  ours vs MuJoCo over 3 s of saccades: max {dev:.1e} deg")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps (noisier)")
    args = ap.parse_args()
    T = 6_000 if args.quick else 30_000
    print(f"RK4 at 1 ms, {T} steps of pulse-step saccades, best of 5 (loops: 3), "
          "microseconds per step")
    for path in ("straight", "wrapped"):
        bench_path(path, T)


if __name__ == "__main__":
    main()
