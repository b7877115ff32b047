"""Scoring, tables, figures and the report of the Monte Carlo study under signal-dependent
motor noise (issue 12; the driver is :mod:`eye_gym.experiments.noise`).

Per saccade, over the noisy repeats of one plan (:func:`saccade_stats`, from the records and
their :func:`eye_gym.analysis.tables.record_metrics`: the one set of metrics, 10%-rule end,
amplitude, acceleration time, skewness = acceleration-time fraction):

* endpoint: the gaze at the saccade end T; its mean (azimuth, elevation) and its scatter, the
  SD along the saccade direction (``sd_along_pct``, the amplitude SD, % of the target amplitude)
  and across it (``sd_across_pct``);
* undershoot (%) = 100 (1 - mean amplitude / target amplitude): positive when the eye falls
  short (the movement made, as :mod:`eye_gym.analysis.metrics` defines amplitude);
* mean acceleration time (ms) and acceleration-time fraction (skewness), duration, peak speed.

Then per amplitude (:func:`by_amplitude`), the trends with amplitude (:func:`amplitude_trend`),
the expected cost per controller with its gap (:func:`compare`), the figures (``fig_*``) and the
text report (:func:`report`), against the human references (:data:`HUMAN`) and the study's
targets (:data:`TARGETS`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from eye_gym import rotations as rot
from eye_gym.analysis.tables import PAPER
from eye_gym.plotting import new_figure, save_figure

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


# -- figures -----------------------------------------------------------------------------------

def fig_accel(tables: dict, path: Path) -> Path:
    fig, axes = new_figure(10, 3.6, 1, 2)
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
    fig, axes = new_figure(10, 3.6, 1, 2)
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
    fig, axes = new_figure(5 * ncol, 3.4 * nrow, nrow, ncol)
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
    fig, axes = new_figure(10, 3.6, 1, 2)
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


if __name__ == "__main__":  # the command line of issue 12's first reports
    import sys

    print("python -m eye_gym.analysis.noise: error: the Monte Carlo driver moved to python -m "
          "eye_gym.experiments.noise (same arguments)", file=sys.stderr)
    raise SystemExit(2)
