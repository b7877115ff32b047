"""System identification on hidden perturbed plants: the recovery table of ``docs/sysid.md``.

    python benchmarks/bench_sysid.py [--plants 3] [--seed 0] [--duration-s 20] [--noise-deg 0.03]

Draws ``--plants`` hidden plants (every component of the inertia and the damping, the cable
constant, the spindle radius and both dead-zone thresholds of the nominal plant times an
independent factor uniform in [0.75, 1.25]), records ``--duration-s`` of
:func:`eye_gym.sysid.excitation_commands` on each with ``--noise-deg`` of measurement noise per
axis, fits from the nominal plant (:func:`eye_gym.sysid.fit_plant`, defaults) and prints, per
plant: each identifiable combination (true, fitted, relative error), the fields with the scale
fixed at the true cable constant, the residual, the fit's time, and the free-run error of the
fitted plant against the hidden one on 3 s of fresh commands (another seed) from rest, with
the nominal plant's beside it.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from eye_gym import sysid
from eye_gym.params import DEFAULT_PARAMS, PlantParams

FIELDS = ("inertia", "damping", "cable_k", "spindle_radius", "deadzone_omega", "deadzone_torque")


def hidden_plants(n: int, seed: int, spread: float = 0.25) -> list[PlantParams]:
    """``n`` plants: every fitted field of the nominal plant times U[1 - spread, 1 + spread]."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        ch = {f: getattr(DEFAULT_PARAMS, f)
              * rng.uniform(1 - spread, 1 + spread, np.shape(getattr(DEFAULT_PARAMS, f)))
              for f in FIELDS}
        out.append(DEFAULT_PARAMS.replace(**{f: v if np.ndim(v) else float(v)
                                             for f, v in ch.items()}))
    return out


def _v(x) -> list[float]:
    return [float(v) for v in np.atleast_1d(x)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plants", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration-s", type=float, default=20.0)
    ap.add_argument("--noise-deg", type=float, default=0.03)
    a = ap.parse_args()
    U = sysid.excitation_commands(int(round(a.duration_s * 1000)), seed=a.seed + 1)
    worst = 0.0
    print(f"{a.duration_s:g} s of excitation per plant, noise {a.noise_deg:g} deg per axis "
          f"(error-angle rms {np.sqrt(3) * a.noise_deg:.3f} deg); fit from the nominal plant, "
          f"cable_k anchored")
    for i, true in enumerate(hidden_plants(a.plants, a.seed)):
        name = chr(ord("A") + i)
        rec = sysid.simulate_recording(true, U, a.noise_deg, seed=a.seed + 100 + i)
        t = time.perf_counter()
        res = sysid.fit_plant(rec, DEFAULT_PARAMS)
        el = time.perf_counter() - t
        print(f"\nplant {name}: residual rms {res.rms_deg:.4f} deg (free run "
              f"{res.free_run_rms_deg:.4f}), {res.iterations} Gauss-Newton steps, {res.rounds} "
              f"rounds, {el:.1f} s")
        print("| combination | true | fitted | rel. error |")
        print("|---|---|---|---|")
        want, got = sysid.identifiable(true), res.identifiable
        for k in want:
            for j, (w, g) in enumerate(zip(_v(want[k]), _v(got[k]), strict=True)):
                lab = k if len(_v(want[k])) == 1 else f"{k}[{'xyz'[j]}]"
                rel = g / w - 1.0
                worst = max(worst, abs(rel))
                print(f"| {lab} | {w:.6g} | {g:.6g} | {100 * rel:+.3f} % |")
        scaled = sysid.rescale(res.params, true.cable_k / res.params.cable_k)
        print(f"fields with k at the true {true.cable_k:.5g} N:")
        print("| field | nominal | true | fitted | rel. error |")
        print("|---|---|---|---|---|")
        for f in FIELDS:
            for j, (n0, w, g) in enumerate(zip(_v(getattr(DEFAULT_PARAMS, f)),
                                               _v(getattr(true, f)), _v(getattr(scaled, f)),
                                               strict=True)):
                lab = f if np.ndim(getattr(true, f)) == 0 else f"{f}[{'xyz'[j]}]"
                print(f"| {lab} | {n0:.5g} | {w:.5g} | {g:.5g} | {100 * (g / w - 1):+.3f} % |")
        Uf = sysid.excitation_commands(3000, seed=a.seed + 1000 + i)
        e_fit = sysid.free_run_error_deg(true, res.params, Uf)
        e_nom = sysid.free_run_error_deg(true, DEFAULT_PARAMS, Uf)
        print(f"free run on 3 s of fresh commands from rest: fitted max {e_fit.max():.4f} deg "
              f"(first 300 ms {e_fit[:300].max():.4f}), nominal max {e_nom.max():.3f} deg")
    print(f"\nlargest relative error of an identifiable combination: {100 * worst:.3f} %")


if __name__ == "__main__":
    main()
