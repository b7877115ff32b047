"""Speed of the plant and BioEye-v0, each against an anchor measured in the same run.

    python benchmarks/bench_plant_env.py [--quick]

1. single env through gymnasium.make (3 ms control, default wrappers) vs Pendulum-v1;
2. the native batched env (one compiled call per step, autoresets included) on one core vs the
   bare RK4 plant kernel holding commands (the arithmetic limit);
3. plant.rollout of 2,000,000 ms vs the same commands with the reference integrator.
Also prints the integrators' accuracy on the authors' reference case 2.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from eye_gym import ENV_ID
from eye_gym import rotations as rot
from eye_gym.plant import EyePlant
from eye_gym.plant import kernels as K


def steps_per_s(env_id: str, n: int, seed: int = 0) -> float:
    env = gym.make(env_id)
    env.reset(seed=seed)
    acts = np.random.default_rng(seed).uniform(-1, 1, (n, *env.action_space.shape))
    acts = acts.astype(np.float32)
    for a in acts[:1000]:  # warm-up (compilation, caches)
        if env.step(a)[2]:
            env.reset()
    t = time.perf_counter()
    for a in acts:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return n / (time.perf_counter() - t)


def best_of(f, repeats: int = 3) -> float:
    return max(f() for _ in range(repeats))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps (noisier)")
    args = ap.parse_args()
    n = 20_000 if args.quick else 100_000

    print("== 1. single env, gymnasium.make, random actions (best of 3) ==")
    bio = best_of(lambda: steps_per_s(ENV_ID, n))
    pen = best_of(lambda: steps_per_s("Pendulum-v1", n))
    print(f"{ENV_ID}   {bio:10,.0f} steps/s")
    print(f"Pendulum-v1 {pen:10,.0f} steps/s   (anchor)   ratio {bio / pen:.2f}  target >= 1")

    print("== 2. native batched env (vector_entry_point), one core ==")
    N = 1024
    venv = gym.make_vec(ENV_ID, num_envs=N, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    A = rng.uniform(-1, 1, (50, N, 6)).astype(np.float32)
    for a in A[:5]:
        venv.step(a)
    steps = 300 if not args.quick else 100
    t = time.perf_counter()
    for k in range(steps):
        venv.step(A[k % 50])
    batched = steps * N / (time.perf_counter() - t)
    plant = EyePlant()
    S = np.tile(K.initial_state(), (N, 1))
    U = np.tile(plant.pretension(), (N, 1)) + rng.uniform(-0.3, 0.3, (N, 6))
    K.batch_hold_kernel(plant.P, plant.integ_id, 1, S, U, 3)
    t = time.perf_counter()
    for _ in range(steps):
        K.batch_hold_kernel(plant.P, plant.integ_id, 1, S, U, 3)
    bare = steps * N / (time.perf_counter() - t)
    print(f"batched env {batched:10,.0f} env-steps/s (N={N}, autoresets included)  "
          "target >= 500,000")
    print(f"bare plant  {bare:10,.0f} control steps/s (anchor: 3 RK4 steps, no reward/obs)  "
          f"ratio {batched / bare:.2f}")

    print("== 3. plant.rollout of 2,000,000 ms ==")
    T = 2_000_000
    Ur = np.tile(plant.pretension(), (T, 1)) + rng.uniform(-0.3, 0.3, (T, 6))
    plant.rollout(Ur[:10])
    t = time.perf_counter()
    plant.rollout(Ur)
    t_rk4 = time.perf_counter() - t
    ref = EyePlant(integrator="reference")
    ref.rollout(Ur[:10])
    t = time.perf_counter()
    ref.rollout(Ur)
    t_ref = time.perf_counter() - t
    print(f"rk4 (default) {t_rk4:6.2f} s   target < 5 s")
    print(f"reference     {t_ref:6.2f} s   (anchor: 1 torque evaluation per ms instead of 4)")

    cases = Path(__file__).resolve().parents[2] / "shared" / "reference" / "plant-cases"
    if cases.exists():
        print("== accuracy on the authors' case 2 (400 ms pulse-step) ==")
        U2 = np.loadtxt(cases / "case2_commands.csv", delimiter=",")
        sub1 = np.loadtxt(cases / "case2_states_sub1.csv", delimiter=",")
        conv = np.loadtxt(cases / "case2_states_sub100.csv", delimiter=",")
        tr_ref = ref.rollout(U2)
        tr_rk4 = plant.rollout(U2)
        dq = np.abs(tr_ref.quat - sub1[:, :4]).max()
        dw = np.abs(tr_ref.omega - sub1[:, 4:]).max()
        print(f"reference vs authors' simulator: max |dq| {dq:.1e}, max |domega| {dw:.1e} rad/s")
        e_ref = rot.quat_angle_deg(tr_ref.quat, conv[:, :4]).max()
        e_rk4 = rot.quat_angle_deg(tr_rk4.quat, conv[:, :4]).max()
        print(f"reference vs converged: {e_ref:.4f} deg")
        print(f"rk4       vs converged: {e_rk4:.5f} deg")


if __name__ == "__main__":
    main()
