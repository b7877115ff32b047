"""Long run of the native batched env under random actions, per start mode (issue 9).

    nice python benchmarks/bench_longrun.py [--steps 50_000_000] [--modes zero random ...]

For each start mode: ``--steps`` env-steps of uniform random actions in ``BioEyeVectorEnv``
(``--num-envs`` eyes, next-step autoreset), counting exceptions raised by ``step`` (the env is
reset after one, so the run goes on), non-finite observations or rewards, observations outside
the observation space, and start fallbacks; the resident memory (RSS) is printed at the start,
every ``--report-s`` seconds and at the end, so that a leak shows as a trend. The anchor is the
same run's "zero" mode rate (no pretension solves at reset).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from eye_gym.envs.episode import START_MODES
from eye_gym.envs.vector import BioEyeVectorEnv


def rss_mib() -> float:
    """Resident set size of this process (MiB), from /proc."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def run_mode(mode: str, steps: int, num_envs: int, seed: int, report_s: float) -> dict:
    venv = BioEyeVectorEnv(num_envs, start_mode=mode)
    venv.reset(seed=seed)
    rng = np.random.default_rng(seed)
    lo, hi = venv.single_observation_space.low, venv.single_observation_space.high
    n_calls = max(1, steps // num_envs)
    counts = dict(exceptions=0, nonfinite=0, out_of_bounds=0, episodes=0, fallbacks=0)
    rss0 = rss_mib()
    t0 = last = time.perf_counter()
    print(f"[{mode}] start: RSS {rss0:.1f} MiB, {n_calls * num_envs:,} env-steps", flush=True)
    for k in range(n_calls):
        a = rng.uniform(-1.0, 1.0, (num_envs, 6)).astype(np.float32)
        try:
            obs, rew, term, _, info = venv.step(a)
        except Exception as e:  # counted, never expected
            counts["exceptions"] += 1
            print(f"[{mode}] step {k}: {type(e).__name__}: {e}", flush=True)
            venv.reset()
            continue
        bad = ~np.isfinite(obs).all(axis=1) | ~np.isfinite(rew)
        counts["nonfinite"] += int(bad.sum())
        counts["out_of_bounds"] += int(((obs < lo) | (obs > hi)).any(axis=1).sum())
        counts["episodes"] += int(term.sum())
        if "start_fallback" in info:
            counts["fallbacks"] += int((info["start_fallback"][info["_start_fallback"]]
                                        != "").sum())
        now = time.perf_counter()
        if now - last > report_s:
            last = now
            print(f"[{mode}] {(k + 1) * num_envs:,} env-steps, "
                  f"{(k + 1) * num_envs / (now - t0):,.0f}/s, RSS {rss_mib():.1f} MiB, {counts}",
                  flush=True)
    dt = time.perf_counter() - t0
    out = dict(mode=mode, env_steps=n_calls * num_envs, seconds=dt,
               rate=n_calls * num_envs / dt, rss_start=rss0, rss_end=rss_mib(), **counts)
    print(f"[{mode}] end: {out}", flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=50_000_000, help="env-steps per start mode")
    ap.add_argument("--modes", nargs="+", default=list(START_MODES), choices=START_MODES)
    ap.add_argument("--num-envs", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--report-s", type=float, default=30.0, help="seconds between progress lines")
    args = ap.parse_args()
    if args.steps < 1 or args.num_envs < 1:
        ap.error(f"--steps and --num-envs must be >= 1, got {args.steps}, {args.num_envs}")
    rows = [run_mode(m, args.steps, args.num_envs, args.seed, args.report_s) for m in args.modes]
    print("\n| start mode | env-steps | episodes | fallbacks | exceptions | non-finite | "
          "outside bounds | env-steps/s | RSS start -> end (MiB) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['mode']} | {r['env_steps']:,} | {r['episodes']:,} | {r['fallbacks']:,} | "
              f"{r['exceptions']} | {r['nonfinite']} | {r['out_of_bounds']} | {r['rate']:,.0f} | "
              f"{r['rss_start']:.1f} -> {r['rss_end']:.1f} |")


if __name__ == "__main__":
    main()
