"""A DAgger teacher's label from any state: the warm re-plan against the cold optimum, same run.

    python benchmarks/bench_teacher.py [--saccades 6] [--steps 12] [--noise 0.1] [--seed 0]
        [--search "{'maxiter': 30}"]

Issue 20, item 2: ``optimal_plan(..., elapsed=, peak_speed=)`` from a state takes 1-3 s, which
makes DAgger (a label at every state the learner visits) unaffordable; warm-started from the
plan of the state it came from, a re-plan should need few iterations. Target: a label in
<= 0.1 s on one core, within 1 % of the cold optimum's J.

For each of ``--saccades`` saccades of the paper set (from primary position) it plays a *learner*:
the teacher's current label with Gaussian noise of ``--noise`` rad on every command (clipped to the
env's bound), so that from the second step on the states are off the teacher's own trajectory, as
DAgger's are. At each of the first ``--steps`` control steps it labels the state with
:func:`eye_gym.agents.plant_sqp.replan` (``TEACHER_SEARCH``) from the previous label shifted by one
sample (timed), and, at every third step, also with the cold :func:`optimal_plan` from the same
state (the anchor: its time and its J). It prints the label time (median, 90th percentile, max)
beside the cold solve's, and J_warm / J_cold - 1 at the checkpoints (mean, max, and how many are
within 1 %). Both solves run in this process on one core (BLAS and OpenMP threads set to 1).
"""

from __future__ import annotations

import argparse
import ast
import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import time  # noqa: E402

import numpy as np  # noqa: E402

from eye_gym.agents.plant_sqp import (  # noqa: E402
    TEACHER_SEARCH,
    env_episode_state,
    optimal_plan,
    replan,
)
from eye_gym.envs.bioeye import BioEyeEnv  # noqa: E402
from eye_gym.saccade_sets import paper_set  # noqa: E402


def cold(env: BioEyeEnv, st: dict) -> tuple[dict, float]:
    """The cold optimum of the rest of the episode from ``st``, and its seconds."""
    t = time.perf_counter()
    res = optimal_plan(env, env.goal_azel, st["state"], st["u_held"], elapsed=st["elapsed"],
                       peak_speed=st["peak_speed"])
    return res, time.perf_counter() - t


def run(n_saccades: int, steps: int, noise: float, seed: int, search: dict,
        first: int = 0) -> dict:
    env = BioEyeEnv()
    goals = [s.goal_azel for s in paper_set().saccades][first:first + n_saccades]
    warm_s, cold_s, ratios = [], [], []
    for i, goal in enumerate(goals, start=first):
        rng = np.random.default_rng([seed, i])  # the learner's noise of saccade i
        env.reset(seed=seed, options={"goal": tuple(goal), "start": "zero"})
        first, _ = cold(env, env_episode_state(env))
        plan, T_end = first["commands"], int(first["T"])
        for k in range(steps):
            u = np.clip(plan[0] + noise * rng.standard_normal(6), -env.u_max, env.u_max)
            _, _, terminated, truncated, _ = env.step(env.command_to_action(u))
            st = env_episode_state(env)
            if terminated or truncated or st["ended"]:
                break
            t = time.perf_counter()
            res = replan(env, plan[1:], T_end, st, **search)
            warm_s.append(time.perf_counter() - t)
            plan, T_end = res["commands"], st["elapsed"] + int(res["T"])
            if k % 3 == 0:
                ref, sec = cold(env, st)
                cold_s.append(sec)
                ratios.append(res["J"] / ref["J"] - 1.0)
                print(f"  goal ({goal[0]:+6.1f}, {goal[1]:+6.1f}) step {st['elapsed']:2d}: "
                      f"warm {warm_s[-1]:.3f} s J {res['J']:.5f} | cold {sec:.2f} s "
                      f"J {ref['J']:.5f} | warm / cold - 1 = {ratios[-1]:+.2%}", flush=True)
    w, c, r = np.array(warm_s), np.array(cold_s), np.array(ratios)
    return {"labels": len(w), "warm_median_s": float(np.median(w)),
            "warm_p90_s": float(np.percentile(w, 90)), "warm_max_s": float(w.max()),
            "cold_median_s": float(np.median(c)), "checkpoints": len(r),
            "gap_mean": float(r.mean()), "gap_max": float(r.max()),
            "within_1pct": int(np.sum(r <= 0.01))}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--saccades", type=int, default=6)
    p.add_argument("--steps", type=int, default=12, help="control steps labelled per saccade")
    p.add_argument("--noise", type=float, default=0.1, help="learner's command noise (rad)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--first", type=int, default=0, help="first saccade of the paper set")
    p.add_argument("--search", type=ast.literal_eval, default=TEACHER_SEARCH,
                   help="optimise arguments of the re-plan over REPLAN_SEARCH, a Python dict "
                        "(default TEACHER_SEARCH; {} is plant-mpc's re-plan)")
    a = p.parse_args(argv)
    out = run(a.saccades, a.steps, a.noise, a.seed, a.search, a.first)
    print(f"warm label (replan): median {out['warm_median_s']:.3f} s, 90th pct "
          f"{out['warm_p90_s']:.3f} s, max {out['warm_max_s']:.3f} s over {out['labels']} labels;"
          f" cold optimal_plan (anchor): median {out['cold_median_s']:.2f} s; ratio "
          f"{out['cold_median_s'] / out['warm_median_s']:.1f}x")
    print(f"J warm / J cold - 1 over {out['checkpoints']} checkpoints: mean "
          f"{out['gap_mean']:+.3%}, max {out['gap_max']:+.3%}; within 1 %: "
          f"{out['within_1pct']} of {out['checkpoints']}")


if __name__ == "__main__":
    main()
