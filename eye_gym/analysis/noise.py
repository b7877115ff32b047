"""Monte Carlo evaluation of open-loop plans under signal-dependent motor noise (issue 12).

    python -m eye_gym.analysis.noise [--repeats 50] [--noise human] [--out docs/results/noise]
    python -m eye_gym.analysis.noise --calibrate --noise 0.3 [--repeats 20]

For every saccade of the paper set (zero-initial) each controller plans once (its plan does not
depend on the noise draws: the plan is made at reset) and the plan is played ``repeats`` times in
``BioEyeEnv(motor_noise=...)``, repeat j of saccade i seeded ``SEED0 + 1000 i + j``. Every
played saccade is scored by :func:`eye_gym.analysis.tables.record_metrics` (the one set of
metrics: 10%-rule end, amplitude, acceleration time, skewness = acceleration-time fraction) and
the main sequence by :func:`eye_gym.analysis.tables.main_sequence_of`.

Per saccade (over the repeats):

* endpoint: the gaze at the saccade end T; its mean (azimuth, elevation) and its scatter, the
  SD along the saccade direction (``sd_along_pct``, the amplitude SD, % of the target amplitude)
  and across it (``sd_across_pct``);
* undershoot (%) = 100 (1 - mean amplitude / target amplitude): positive when the eye falls
  short (the movement made, as :mod:`eye_gym.analysis.metrics` defines amplitude);
* mean acceleration time (ms) and acceleration-time fraction (skewness), duration, peak speed.

Writes ``saccades.csv`` (per saccade and controller), ``summary.json`` (tables, targets, main
sequences, the human and paper references), ``report.txt`` and the figures.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from eye_gym import rotations as rot
from eye_gym.agents.base import OpenLoopPolicy
from eye_gym.agents.rl.conditions import describe, records_mismatch
from eye_gym.analysis.figures import _new, save_figure
from eye_gym.analysis.tables import PAPER, main_sequence_of, record_metrics
from eye_gym.envs import BioEyeEnv
from eye_gym.noise import HUMAN_MOTOR_NOISE, motor_noise_coefficient
from eye_gym.runner import run_saccade
from eye_gym.saccade_sets import paper_set

SEED0 = 12_000
CONTROLLERS = ("linear-qp", "minvar-qp", "plant-sqp", "minvar-sqp", "ppo", "ppo-noise")
"""The controllers of the default run: the open-loop planners without and with the noise in their
cost (linear model, true plant), and the closed-loop PPO trained without and under the noise."""
HUMAN_SCATTER_PCT = 5.5
"""Human endpoint scatter used for the "human" calibration: SD of saccade size = 5-6% of the
target eccentricity (Kowler & Blaser 1995, Vision Res 35:1741; literature, not measured here);
we aim at the middle, 5.5%, for linear-qp's mean ``sd_along_pct`` over the paper set."""
HUMAN = {
    "endpoint_sd_pct": {"value": (5.0, 6.0), "source": "Kowler & Blaser 1995, Vision Res "
                        "35:1741 (SD of saccade size, % of eccentricity)"},
    "undershoot_pct": {"value": 10.0, "source": PAPER["human_undershoot"]["source"]},
    "accel_time_ms": {"value": PAPER["human_accel_time_ms"]["range"],
                      "source": "Van Opstal & Van Gisbergen 1987 (" +
                      PAPER["human_accel_time_ms"]["source"] + "): nearly constant"},
}
TARGETS = {"undershoot_pct_ge20": 5.0, "accel_growth_ms_5_30": 10.0, "accel_fraction_30": 0.40}


class _Replay(OpenLoopPolicy):
    """Plays a fixed command plan (rad) open loop."""

    def __init__(self, name: str, commands: np.ndarray) -> None:
        super().__init__()
        self.name = name
        self._U = np.asarray(commands, float)

    def plan(self, env) -> np.ndarray:
        return self._U


def _policy(name: str):
    """The policy ``name``; a trained agent may play at another motor noise than it was trained
    at (the point of the study: ppo was trained without noise), which its records then say
    (``plan_info["training_mismatch"]``, the report's notes)."""
    from eye_gym.agents.registry import make_policy

    return make_policy(name, rl={"allow_mismatch": ("motor_noise",)})


def _endpoint(rec, T: int) -> np.ndarray:
    """Gaze (unit vector) at the end sample T (T >= 1: row T - 1 of the record)."""
    return rot.gaze_direction(rec.quat[T - 1])


def saccade_stats(recs: Sequence, metrics: Sequence[dict]) -> dict:
    """Statistics over the noisy repeats of one saccade (module docstring)."""
    g_start = rot.gaze_direction(recs[0].start_quat)
    g_goal = rot.azel_to_gaze(*recs[0].goal_azel)
    A = float(rot.angle_between_deg(g_start, g_goal))
    # orthonormal tangent frame at the goal: "along" the saccade, "across" it (deg)
    along = g_goal - g_start
    along -= (along @ g_goal) * g_goal
    along /= np.linalg.norm(along)
    across = np.cross(g_goal, along)
    P = np.array([_endpoint(r, m["T"]) for r, m in zip(recs, metrics, strict=True)])
    ea = np.degrees(P @ along)
    ec = np.degrees(P @ across)
    az, el = rot.gaze_to_azel(P.mean(axis=0) / np.linalg.norm(P.mean(axis=0)))
    amp = np.array([m["amplitude_deg"] for m in metrics])
    acc = np.array([m["accel_time_ms"] for m in metrics])
    frac = np.array([m["skewness"] for m in metrics])
    return {
        "label": recs[0].label, "target_amplitude_deg": A,
        "goal_az_deg": float(recs[0].goal_azel[0]), "goal_el_deg": float(recs[0].goal_azel[1]),
        "n": len(recs), "mean_end_az_deg": float(az), "mean_end_el_deg": float(el),
        "sd_along_pct": float(100 * ea.std(ddof=1) / A) if len(recs) > 1 else 0.0,
        "sd_across_pct": float(100 * ec.std(ddof=1) / A) if len(recs) > 1 else 0.0,
        "undershoot_pct": float(100 * (1 - amp.mean() / A)),
        "abs_error_deg": float(np.mean([m["abs_error_deg"] for m in metrics])),
        "accel_time_ms": float(acc.mean()), "accel_time_sd_ms": float(acc.std()),
        "accel_fraction": float(frac.mean()),
        "duration_ms": float(np.mean([m["duration_ms"] for m in metrics])),
        "peak_velocity_deg_s": float(np.mean([m["peak_velocity_deg_s"] for m in metrics])),
        "ended_rate": float(np.mean([m["ended"] for m in metrics])),
        "J": float(np.mean([m["J"] for m in metrics])),
    }


def run_controller(name: str, motor_noise: float, repeats: int, saccades=None,
                   keep_records: int = 0) -> tuple[list[dict], list[dict], dict]:
    """Play each saccade ``repeats`` times in a noisy env.

    An open-loop planner plans once per saccade (in the noisy env: the noise-aware planners read
    ``env.motor_noise``; the plan does not depend on the draws) and the plan is replayed; a
    closed-loop policy (the RL agents) acts on every repeat, so it can correct the noise.

    Returns:
        (per-saccade stats, all per-repeat metrics, {label: first ``keep_records`` records}).
    """
    saccades = paper_set().saccades if saccades is None else saccades
    env = BioEyeEnv(motor_noise=motor_noise)
    pol = _policy(name)
    rows, allm, kept = [], [], {}
    for i, s in enumerate(saccades):
        player = pol
        if isinstance(pol, OpenLoopPolicy):
            env.reset(seed=0, options={"goal": s.goal_azel, "start": "zero"})
            player = _Replay(name, pol.plan(env))
        recs, ms = [], []
        for j in range(repeats):
            rec = run_saccade(env, player, s.goal_azel, "zero", policy_name=name,
                              set_name="paper", sequence="zero", index=i, label=s.label,
                              seed=SEED0 + 1000 * i + j)
            recs.append(rec)
            ms.append(record_metrics(rec))
        outside = describe(records_mismatch(recs))
        rows.append({"policy": name, "motor_noise": motor_noise, **saccade_stats(recs, ms),
                     "training_mismatch": outside})
        allm.extend(ms)
        if keep_records:
            kept[s.label] = recs[:keep_records]
    return rows, allm, kept


def amplitude_trend(rows: Sequence[dict]) -> dict:
    """Linear fits against target amplitude: acceleration time (ms) and its fraction, their
    values at 5 and 30 deg, and the growth of the acceleration time from 5 to 30 deg."""
    A = np.array([r["target_amplitude_deg"] for r in rows])
    acc = np.array([r["accel_time_ms"] for r in rows])
    fr = np.array([r["accel_fraction"] for r in rows])
    pa, pf = np.polyfit(A, acc, 1), np.polyfit(A, fr, 1)
    big = A >= 20.0
    return {
        "accel_ms_at_5": float(np.polyval(pa, 5.0)), "accel_ms_at_30": float(np.polyval(pa, 30.0)),
        "accel_growth_ms_5_30": float(np.polyval(pa, 30.0) - np.polyval(pa, 5.0)),
        "accel_fraction_at_5": float(np.polyval(pf, 5.0)),
        "accel_fraction_at_30": float(np.polyval(pf, 30.0)),
        "undershoot_pct_ge20": float(np.mean([r["undershoot_pct"] for r, b in
                                              zip(rows, big, strict=True) if b])),
        "sd_along_pct_mean": float(np.mean([r["sd_along_pct"] for r in rows])),
        "sd_across_pct_mean": float(np.mean([r["sd_across_pct"] for r in rows])),
        "J_mean": float(np.mean([r["J"] for r in rows])),
    }


def by_amplitude(rows: Sequence[dict]) -> list[dict]:
    """Mean of the per-saccade stats per target amplitude (the paper set has six)."""
    out = []
    amps = sorted({round(r["target_amplitude_deg"], 1) for r in rows})
    keys = ("sd_along_pct", "sd_across_pct", "undershoot_pct", "accel_time_ms",
            "accel_fraction", "duration_ms", "peak_velocity_deg_s", "ended_rate", "J")
    for a in amps:
        sel = [r for r in rows if round(r["target_amplitude_deg"], 1) == a]
        out.append({"amplitude_deg": a, "n_saccades": len(sel),
                    **{k: float(np.mean([r[k] for r in sel])) for k in keys}})
    return out


def calibrate(repeats: int, s0: float = HUMAN_MOTOR_NOISE) -> dict:
    """linear-qp's mean amplitude scatter (% of amplitude) on the paper set at ``s0`` and the
    coefficient that scales it to :data:`HUMAN_SCATTER_PCT` (the scatter is proportional to s
    to first order; the result is then checked by a second run)."""
    rows, _, _ = run_controller("linear-qp", s0, repeats)
    sd0 = amplitude_trend(rows)["sd_along_pct_mean"]
    s1 = s0 * HUMAN_SCATTER_PCT / sd0
    rows1, _, _ = run_controller("linear-qp", s1, repeats)
    return {"s0": s0, "sd_along_pct_at_s0": sd0, "s1": s1,
            "sd_along_pct_at_s1": amplitude_trend(rows1)["sd_along_pct_mean"],
            "target_pct": HUMAN_SCATTER_PCT, "repeats": repeats}


# -- figures -----------------------------------------------------------------------------------

def fig_accel(tables: dict, path: Path) -> Path:
    fig, axes = _new(10, 3.6, 1, 2)
    for name, rows in tables.items():
        A = [r["target_amplitude_deg"] for r in rows]
        axes[0, 0].plot(A, [r["accel_time_ms"] for r in rows], "o", ms=4, label=name, alpha=0.8)
        axes[0, 1].plot(A, [r["accel_fraction"] for r in rows], "o", ms=4, label=name,
                        alpha=0.8)
    lo, hi = HUMAN["accel_time_ms"]["value"]
    axes[0, 0].axhspan(lo, hi, color="0.85", label="human 20-25 ms")
    axes[0, 1].axhline(0.5, color="0.6", ls=":", label="symmetric")
    axes[0, 1].axhline(TARGETS["accel_fraction_30"], color="r", ls="--", lw=0.8,
                       label="target <= 0.40 at 30 deg")
    for ax, yl in zip(axes[0], ("acceleration time (ms)", "acceleration time / duration"),
                      strict=True):
        ax.set_xlabel("target amplitude (deg)")
        ax.set_ylabel(yl)
        ax.legend(fontsize=7)
    return save_figure(fig, path)


def fig_endpoints(tables: dict, path: Path) -> Path:
    fig, axes = _new(10, 3.6, 1, 2)
    for name, rows in tables.items():
        A = [r["target_amplitude_deg"] for r in rows]
        axes[0, 0].plot(A, [r["undershoot_pct"] for r in rows], "o", ms=4, label=name,
                        alpha=0.8)
        axes[0, 1].plot(A, [r["sd_along_pct"] for r in rows], "o", ms=4,
                        label=f"{name} along", alpha=0.8)
        axes[0, 1].plot(A, [r["sd_across_pct"] for r in rows], "x", ms=4,
                        label=f"{name} across", alpha=0.8)
    axes[0, 0].axhline(HUMAN["undershoot_pct"]["value"], color="0.5", ls="--",
                       label="human ~10%")
    axes[0, 0].axhline(TARGETS["undershoot_pct_ge20"], color="r", ls=":", lw=0.8,
                       label="target >= 5% (A >= 20)")
    axes[0, 1].axhspan(*HUMAN["endpoint_sd_pct"]["value"], color="0.85", label="human 5-6%")
    for ax, yl in zip(axes[0], ("undershoot (% of amplitude)", "endpoint SD (% of amplitude)"),
                      strict=True):
        ax.set_xlabel("target amplitude (deg)")
        ax.set_ylabel(yl)
        ax.axhline(0.0, color="0.7", lw=0.5)
        ax.legend(fontsize=7)
    return save_figure(fig, path)


def fig_profiles(kept: dict, path: Path, labels: Sequence[str] = ("R5", "R11.3", "R22.6")) -> Path:
    """Mean +- SD eye speed over the repeats, rightward saccades, per controller."""
    ncol = min(3, len(kept))
    nrow = -(-len(kept) // ncol)
    fig, axes = _new(5 * ncol, 3.4 * nrow, nrow, ncol)
    for ax in axes.ravel()[len(kept):]:
        ax.set_visible(False)
    for ax, (name, recs_by_label) in zip(axes.ravel(), kept.items(), strict=False):
        for lab in labels:
            recs = recs_by_label.get(lab)
            if not recs:
                continue
            n = min(len(r.omega) for r in recs)
            sp = np.degrees(np.array([np.linalg.norm(r.omega[:n], axis=1) for r in recs]))
            t = (np.arange(n) + 1) * recs[0].dt_ms
            m, sd = sp.mean(axis=0), sp.std(axis=0)
            (ln,) = ax.plot(t, m, label=lab)
            ax.fill_between(t, m - sd, m + sd, color=ln.get_color(), alpha=0.2)
        ax.set_title(name)
        ax.set_xlabel("time (ms)")
        ax.set_ylabel("eye speed (deg/s), mean +- SD")
        ax.set_xlim(0, 150)
        ax.legend(fontsize=7)
    return save_figure(fig, path)


def fig_main_sequence(allm: dict, fits: dict, path: Path) -> Path:
    fig, axes = _new(10, 3.6, 1, 2)
    for name, ms in allm.items():
        ok = [m for m in ms if m["ended"]]
        axes[0, 0].plot([m["amplitude_deg"] for m in ok], [m["duration_ms"] for m in ok], ".",
                        ms=2, alpha=0.4, label=name)
        axes[0, 1].plot([m["amplitude_deg"] for m in ok],
                        [m["peak_velocity_deg_s"] for m in ok], ".", ms=2, alpha=0.4, label=name)
        d = fits[name]["duration"]
        g = np.linspace(0, 35, 50)
        axes[0, 0].plot(g, d["a_ms_per_deg"] * g + d["b_ms"], "-", lw=1,
                        label=f"{name}: {d['a_ms_per_deg']:.2f} A + {d['b_ms']:.1f}")
    for ax, yl in zip(axes[0], ("duration (ms)", "peak velocity (deg/s)"), strict=True):
        ax.set_xlabel("amplitude (deg)")
        ax.set_ylabel(yl)
        ax.legend(fontsize=7, markerscale=4)
    return save_figure(fig, path)


# -- report ------------------------------------------------------------------------------------

def compare(rows_all: Sequence[dict], reference: str = "minvar-qp") -> list[dict]:
    """Mean realised J per controller over saccades x repeats, with a 95% bootstrap interval over
    the saccades, and its paired gap to ``reference`` (per-saccade mean J, same saccades)."""
    from eye_gym.analysis.stats import bootstrap_ci, gap_ci

    by = {}
    for r in rows_all:
        by.setdefault(r["policy"], {})[r["label"]] = r["J"]
    ref = by.get(reference)
    out = []
    for name, js in by.items():
        labels = sorted(js)
        j = np.array([js[k] for k in labels])
        m, lo, hi = bootstrap_ci((j,), np.mean)
        row = {"policy": name, "J_mean": m, "J_low": lo, "J_high": hi, "n_saccades": len(j)}
        if ref is not None and name != reference and all(k in ref for k in labels):
            g, glo, ghi = gap_ci(j, np.array([ref[k] for k in labels]))
            row.update(gap_to_reference=g, gap_low=glo, gap_high=ghi, reference=reference)
        out.append(row)
    return out


def _fmt_compare(rows: Sequence[dict]) -> str:
    lines = ["  policy         mean J [95% CI]              gap to minvar-qp [95% CI]"]
    for r in rows:
        gap = (f"{100 * r['gap_to_reference']:+.1f}% [{100 * r['gap_low']:+.1f}, "
               f"{100 * r['gap_high']:+.1f}]" if "gap_to_reference" in r else "")
        lines.append(f"  {r['policy']:<14} {r['J_mean']:.4f} [{r['J_low']:.4f}, "
                     f"{r['J_high']:.4f}]   {gap}")
    return "\n".join(lines)


def _fmt_rows(rows: Sequence[dict]) -> str:
    head = ("A(deg)", "n", "SDalong%", "SDacross%", "under%", "acc(ms)", "acc/D", "D(ms)",
            "Vpk", "ended", "J")
    lines = ["  " + " ".join(f"{h:>9}" for h in head)]
    for r in rows:
        lines.append("  " + " ".join(f"{v:9.3g}" for v in (
            r["amplitude_deg"], r["n_saccades"], r["sd_along_pct"], r["sd_across_pct"],
            r["undershoot_pct"], r["accel_time_ms"], r["accel_fraction"], r["duration_ms"],
            r["peak_velocity_deg_s"], r["ended_rate"], r["J"])))
    return "\n".join(lines)


def report(summary: dict) -> str:
    out = [f"Monte Carlo under motor_noise = {summary['motor_noise']:g} "
           f"({summary['repeats']} repeats per saccade, paper set, zero-initial)"]
    for name, t in summary["tables"].items():
        tr, ms = t["trend"], t["main_sequence"]["duration"]
        out += [f"\n== {name} ==", _fmt_rows(t["by_amplitude"]),
                f"  mean undershoot A>=20: {tr['undershoot_pct_ge20']:.2f}%   "
                f"(target >= {TARGETS['undershoot_pct_ge20']:g}%)",
                f"  accel time fit: {tr['accel_ms_at_5']:.1f} ms at 5 deg -> "
                f"{tr['accel_ms_at_30']:.1f} ms at 30 deg, growth {tr['accel_growth_ms_5_30']:.1f}"
                f" ms (target <= {TARGETS['accel_growth_ms_5_30']:g})",
                f"  accel fraction fit at 30 deg: {tr['accel_fraction_at_30']:.3f} "
                f"(target <= {TARGETS['accel_fraction_30']:g})",
                f"  main sequence D = {ms['a_ms_per_deg']:.2f} A + {ms['b_ms']:.1f} ms "
                f"(R2 {ms['r2']:.2f})",
                f"  mean endpoint SD along / across: {tr['sd_along_pct_mean']:.2f}% / "
                f"{tr['sd_across_pct_mean']:.2f}% of amplitude; mean cost J on the plant: "
                f"{tr['J_mean']:.4f}"]
        if t.get("training_mismatch"):
            out.append(f"  note: played outside its training conditions: "
                       f"{t['training_mismatch']}")
    if summary.get("comparison"):
        out += ["\n== expected cost under the noise (mean realised J over saccades x repeats; "
                "CI over the 24 saccades) ==", _fmt_compare(summary["comparison"])]
    out.append("\nhuman (literature): endpoint SD 5-6% (Kowler & Blaser 1995); undershoot ~10% "
               "(paper VII-C); acceleration time 20-25 ms, nearly constant (Van Opstal & "
               "Van Gisbergen 1987)")
    out.append(f"paper (Table IV, linear controller, deterministic): relative error "
               f"{PAPER['table_IV']['rel_error']['linear'][0]}; symmetric profiles")
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m eye_gym.analysis.noise",
                                 description="Monte Carlo of open-loop planners and "
                                             "closed-loop agents under motor noise")
    ap.add_argument("--repeats", type=int, default=50, help="noisy repeats per saccade")
    ap.add_argument("--noise", default="human", help='motor_noise: a number >= 0 or "human"')
    ap.add_argument("--out", default="docs/results/noise", help="output folder")
    ap.add_argument("--controllers", nargs="+", default=list(CONTROLLERS),
                    help=f"policies of eye_gym.agents.registry (default: {' '.join(CONTROLLERS)}"
                         f"); open-loop ones plan once per saccade, closed-loop ones act on "
                         f"every repeat")
    ap.add_argument("--calibrate", action="store_true",
                    help="measure linear-qp's scatter at --noise and the coefficient of the "
                         "human level; writes calibration.json")
    args = ap.parse_args(argv)
    try:
        try:
            level: float | str = float(args.noise)
        except ValueError:
            level = args.noise  # a name such as "human"
        s = motor_noise_coefficient(level)
    except (TypeError, ValueError) as e:
        ap.error(f"argument --noise: {e}")
    if args.calibrate and s <= 0:
        ap.error("argument --noise: --calibrate needs a coefficient > 0")
    from eye_gym.agents.registry import POLICIES

    bad = [c for c in args.controllers if c not in POLICIES]
    if bad:
        ap.error(f"argument --controllers: unknown policy {bad[0]!r}; known: "
                 f"{', '.join(POLICIES)}")
    if args.repeats < 2:
        ap.error(f"argument --repeats: must be >= 2, got {args.repeats}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if args.calibrate:  # --noise is the starting coefficient s0
        cal = calibrate(args.repeats, s)
        print(json.dumps(cal, indent=1))
        (out / "calibration.json").write_text(json.dumps(cal, indent=1))
        return 0
    tables, allm, kept, rows_all = {}, {}, {}, []
    for name, level in (("deterministic", 0.0), *((c, s) for c in args.controllers)):
        pol = "linear-qp" if name == "deterministic" else name
        reps = 2 if name == "deterministic" else args.repeats
        rows, ms, kp = run_controller(pol, level, reps, keep_records=20)
        for r in rows:
            r["policy"] = name
        rows_all += rows
        tables[name] = {"by_amplitude": by_amplitude(rows), "trend": amplitude_trend(rows),
                        "main_sequence": main_sequence_of(ms),
                        "training_mismatch": next((r["training_mismatch"] for r in rows
                                                   if r["training_mismatch"]), "")}
        allm[name], kept[name] = ms, kp
        print(f"{name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    summary = {"motor_noise": s, "repeats": args.repeats, "seed0": SEED0, "tables": tables,
               "targets": TARGETS, "human": HUMAN, "paper_table_IV": PAPER["table_IV"],
               "comparison": compare([r for r in rows_all if r["policy"] != "deterministic"])}
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    with open(out / "saccades.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows_all[0]))
        w.writeheader()
        w.writerows(rows_all)
    text = report(summary)
    (out / "report.txt").write_text(text + "\n")
    noisy = {k: v for k, v in tables.items() if k != "deterministic"}
    fig_accel({k: [r for r in rows_all if r["policy"] == k] for k in tables}, out / "accel.png")
    fig_endpoints({k: [r for r in rows_all if r["policy"] == k] for k in noisy},
                  out / "endpoints.png")
    fig_profiles({k: kept[k] for k in noisy}, out / "profiles.png")
    fig_main_sequence({k: allm[k] for k in tables},
                      {k: tables[k]["main_sequence"] for k in tables}, out / "main_sequence.png")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
