"""Training throughput (env steps/s) of PPO and SAC: the batched SB3 VecEnv
(:class:`eye_gym.agents.rl.vec_env.BioEyeBatchedVecEnv`) against ``DummyVecEnv`` of 8 single
envs, all in one run, with the bare batched env stepped with random actions as the anchor.

    OMP_NUM_THREADS=1 python benchmarks/bench_rl_throughput.py [--rollouts 2] [--sac-steps N]

PPO rows share every algorithm setting (hyperparams/ppo.yml with a rollout of 16384 steps and
minibatches of 4096, so each row does the same gradient work per env step); only the VecEnv
and the split of the rollout into eyes x n_steps differ. The "shipped" row is ppo.yml as is.
Each model is the one the zoo builds from the yml (:func:`eye_gym.agents.rl.zoo.zoo_model`, the
manager's public ``setup_experiment``), on default-argument eyes.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def bare_batched_rate(n: int = 256, seconds: float = 2.0) -> float:
    """Env steps/s of the native batched env (same-step autoreset), random actions."""
    import numpy as np
    from gymnasium.vector import AutoresetMode

    from eye_gym.envs.vector import BioEyeVectorEnv

    env = BioEyeVectorEnv(n, autoreset_mode=AutoresetMode.SAME_STEP)
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-1, 1, (64, n, 6)).astype(np.float32)
    k, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        env.step(acts[k % 64])
        k += 1
    return k * n / (time.perf_counter() - t0)


ROOT = Path(__file__).resolve().parent.parent


def zoo_model(algo: str, kind: str, n: int, log_folder: str, **overrides):
    """The model the zoo builds from ``hyperparams/<algo>.yml`` (its normalisation, its
    shaping for SAC), on ``n`` default BioEye-v0 eyes (``env_kwargs`` {}, as the rows of this
    benchmark have always run) in the batched VecEnv or the zoo's DummyVecEnv."""
    from eye_gym import ENV_ID
    from eye_gym.agents.rl.zoo import zoo_model as build

    hp = {"n_envs": n, "env_kwargs": {}, **overrides}
    if kind != "batched":
        hp["vec_env_wrapper"] = None  # the zoo's DummyVecEnv
    return build(algo, ROOT / "hyperparams" / f"{algo}.yml", ENV_ID, log_folder, hp, seed=0)


def ppo_rate(kind: str, n: int, n_steps: int, batch_size: int, rollouts: int) -> float:
    import tempfile

    import torch

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        model = zoo_model("ppo", kind, n, tmp, n_steps=n_steps, batch_size=batch_size)
        t0 = time.perf_counter()
        model.learn(rollouts * n * n_steps)
        return model.num_timesteps / (time.perf_counter() - t0)


def sac_rate(kind: str, n: int, steps: int, gradient_steps: int, batch_size: int) -> float:
    import tempfile

    import torch

    from eye_gym.agents.rl.artifacts import read_zoo_config

    torch.set_num_threads(1)
    from eye_gym import ENV_ID

    starts = read_zoo_config(ROOT / "hyperparams" / "sac.yml")[ENV_ID]["learning_starts"]
    with tempfile.TemporaryDirectory() as tmp:
        model = zoo_model("sac", kind, n, tmp, gradient_steps=gradient_steps,
                          batch_size=batch_size, learning_starts=min(starts, steps // 4))
        t0 = time.perf_counter()
        model.learn(steps)
        return model.num_timesteps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rollouts", type=int, default=2, help="PPO rollouts of 16384 steps per row")
    p.add_argument("--eyes", type=int, default=256, help="eyes of the batched rows (>= 256)")
    p.add_argument("--sac-steps", type=int, default=60_000)
    p.add_argument("--sac-eyes", type=int, default=256)
    p.add_argument("--sac-gradient-steps", type=int, default=2)
    p.add_argument("--sac-batch", type=int, default=256)
    a = p.parse_args()
    rollout = 16384
    print(f"anchor: bare BioEyeVectorEnv({a.eyes}), random actions: "
          f"{bare_batched_rate(a.eyes):,.0f} env steps/s")
    rows = []
    d8 = ppo_rate("dummy", 8, rollout // 8, 4096, a.rollouts)
    rows.append(("PPO", "DummyVecEnv", 8, f"n_steps {rollout // 8}, batch 4096", d8))
    bN = ppo_rate("batched", a.eyes, rollout // a.eyes, 4096, a.rollouts)
    rows.append(("PPO", "batched", a.eyes, f"n_steps {rollout // a.eyes}, batch 4096", bN))
    sh = ppo_rate("dummy", 8, 256, 256, max(1, a.rollouts * rollout // 2048 // 4))
    rows.append(("PPO", "DummyVecEnv", 8, "ppo.yml as shipped (n_steps 256, batch 256)", sh))
    s8 = sac_rate("dummy", 8, 4000, 1, 256)
    rows.append(("SAC", "DummyVecEnv", 8, "sac.yml as shipped (gradient_steps 1, batch 256)",
                 s8))
    sN = sac_rate("batched", a.sac_eyes, a.sac_steps, a.sac_gradient_steps, a.sac_batch)
    rows.append(("SAC", "batched", a.sac_eyes,
                 f"gradient_steps {a.sac_gradient_steps}, batch {a.sac_batch}", sN))
    print("\n| algo | VecEnv | eyes | settings | env steps/s |\n|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]} | {r[4]:,.0f} |")
    print(f"\nPPO batched / DummyVecEnv(8), same settings: {bN / d8:.1f}x")
    print(f"SAC batched / DummyVecEnv(8) as shipped: {sN / s8:.1f}x")


if __name__ == "__main__":
    main()
