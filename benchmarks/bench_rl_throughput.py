"""Training throughput (env steps/s) of PPO and SAC with the shipped hyperparameters, against
the anchor of the bare env stepped with random actions in the same run.

    OMP_NUM_THREADS=1 python benchmarks/bench_rl_throughput.py [--steps-ppo N] [--steps-sac N]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def bare_env_rate(seconds: float = 2.0) -> float:
    import gymnasium as gym
    import numpy as np

    import eye_gym  # noqa: F401

    env = gym.make("BioEye-v0")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (4096, 6)).astype(np.float32)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, term, _, _ = env.step(acts[n % 4096])
        n += 1
        if term:
            env.reset()
    return n / (time.perf_counter() - t0)


def algo_rate(algo: str, steps: int) -> float:
    import torch

    torch.set_num_threads(1)
    import train
    from agents.rl import algo_class

    run, kwargs = train.split_hyperparams(train.load_hyperparams(algo, train.ENV_ID))
    gamma = float(kwargs.get("gamma", 0.99))
    env, _ = train.make_envs(train.ENV_ID, run["n_envs"], 0, {}, None, "dummy",
                             run["env_wrapper"], run["normalize"], run["normalize_kwargs"], gamma)
    model = algo_class(algo)(run["policy"], env, seed=0, device="cpu", **kwargs)
    t0 = time.perf_counter()
    model.learn(steps)
    return model.num_timesteps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps-ppo", type=int, default=50_000)
    p.add_argument("--steps-sac", type=int, default=10_000)
    a = p.parse_args()
    print(f"anchor: bare BioEye-v0, random actions: {bare_env_rate():,.0f} env steps/s")
    print(f"PPO (hyperparams/ppo.yml): {algo_rate('ppo', a.steps_ppo):,.0f} env steps/s")
    print(f"SAC (hyperparams/sac.yml): {algo_rate('sac', a.steps_sac):,.0f} env steps/s "
          "(includes learning_starts random steps)")


if __name__ == "__main__":
    main()
