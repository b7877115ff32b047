"""Speed of the Eq. (22) pretension solve, against the SLSQP + polish path in the same run.

    python benchmarks/bench_pretension.py [--n 2000] [--seed 0]

At ``--n`` random orientations within the 40 deg oculomotor range (Listing's law, as the env's
"random" starts) with the env's theta = 2 rad and u_max = 4 rad, it times
``pretension(method="active-set")`` (the default: a certified working-set solve) and the anchor
``pretension(method="slsqp")``, and prints the mean time per solve, the ratio, the largest
difference between the two answers and how many solves needed the dual active-set method or
SLSQP.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import eye_gym.plant.pretension  # noqa: F401  (the package re-exports the function's name)
from eye_gym import rotations as rot
from eye_gym.plant import EyePlant, NoEquilibriumError

MOD = sys.modules["eye_gym.plant.pretension"]


def orientations(n: int, seed: int, range_deg: float = 40.0) -> list[np.ndarray]:
    """``n`` Listing orientations, gaze uniform over the disc of radius ``range_deg`` (deg)."""
    rng = np.random.default_rng(seed)
    ecc = range_deg * np.sqrt(rng.uniform(size=n))
    ang = rng.uniform(0.0, 2 * np.pi, n)
    return [rot.listing_quat(e * np.cos(a), e * np.sin(a)) for e, a in zip(ecc, ang, strict=True)]


def solve_all(plant: EyePlant, qs: list[np.ndarray], method: str) -> tuple[list, float]:
    """Answers (None where infeasible) and the mean seconds per solve."""
    out = []
    t = time.perf_counter()
    for q in qs:
        try:
            out.append(plant.pretension(q, method=method))
        except NoEquilibriumError:
            out.append(None)
    return out, (time.perf_counter() - t) / len(qs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="orientations")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.n < 1:
        ap.error(f"--n must be >= 1, got {args.n}")
    plant = EyePlant()
    qs = orientations(args.n, args.seed)
    solve_all(plant, qs[:50], "active-set")  # warm-up (imports, caches)
    calls = {"dual": 0, "slsqp": 0}
    dual, minimize = MOD._dual_active_set, MOD.minimize

    def counted_dual(*a):
        calls["dual"] += 1
        return dual(*a)

    def counted_minimize(*a, **kw):
        calls["slsqp"] += 1
        return minimize(*a, **kw)

    fast, t_fast = solve_all(plant, qs, "active-set")  # timed without the counters
    MOD._dual_active_set, MOD.minimize = counted_dual, counted_minimize
    try:
        solve_all(plant, qs, "active-set")
    finally:
        MOD._dual_active_set, MOD.minimize = dual, minimize
    ref, t_ref = solve_all(plant, qs, "slsqp")
    same_raise = all((a is None) == (b is None) for a, b in zip(fast, ref, strict=True))
    diff = max((float(np.abs(a - b).max()) for a, b in zip(fast, ref, strict=True)
                if a is not None and b is not None), default=0.0)
    print(f"{args.n} orientations within 40 deg (theta 2 rad, u_max 4 rad), "
          f"{sum(a is None for a in ref)} infeasible")
    print(f"active-set (default): {t_fast * 1e6:8.1f} us per solve "
          f"({calls['dual']} used the dual active-set method, {calls['slsqp']} SLSQP)")
    print(f"slsqp + polish (anchor): {t_ref * 1e6:8.1f} us per solve")
    print(f"speed-up: {t_ref / t_fast:.1f}x; max |active-set - slsqp| = {diff:.2e} rad; "
          f"same infeasible set: {same_raise}")


if __name__ == "__main__":
    main()
