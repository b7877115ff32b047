"""The paper's figures as PNG files (matplotlib's Agg canvas: no display, no pyplot state).

Each function draws one figure from records / analysis dicts and returns the path written. The
figure plumbing (:func:`~eye_gym.plotting.new_figure`, :func:`~eye_gym.plotting.save_figure`)
is :mod:`eye_gym.plotting`, which the layers below the analysis draw with too.
Rotation-vector components are shown in degrees, 2 atan(r) 180/pi, as in the paper's plots.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from eye_gym import rotations as rot
from eye_gym.analysis.listing import ListingFit
from eye_gym.analysis.main_sequence import HUMAN_MAIN_SEQUENCE, saturating
from eye_gym.analysis.metrics import component_velocity_deg_s, with_start
from eye_gym.params import CABLES
from eye_gym.plotting import new_figure, save_figure

MOTOR_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
SEQ_MARKERS = {"zero": "o", "continuous": "^", "given": "s"}


def _rotvecs(rec) -> np.ndarray:
    return with_start(rot.quat_to_rotvec(rec.start_quat), rec.rotvec)


def listing_planes(groups: Sequence[tuple[str, Sequence, dict]], path, title: str = "") -> Path:
    """Fig. 10 / 18: per row, xy (torsion r_x against r_y) and yz projections of both
    populations (:data:`eye_gym.analysis.listing.POPULATIONS`). Trajectory samples: lines, black
    in the lab frame, red in the Listing coordinates of their own fitted plane. End orientations
    (one per saccade, the primary population): squares, open black in the lab frame, filled blue
    in the Listing coordinates of the plane fitted to them. Green: goals.

    Args:
        groups: (row label, records, populations) per row, the populations of
            :func:`eye_gym.analysis.listing.population_tables` (``{"end": {"listing": fit dict,
            ...}, "trajectory": {...}}``).
    """
    fig, axes = new_figure(10, 3.6 * len(groups), len(groups), 2)
    for row, (seq, recs, pops) in enumerate(groups):
        fit = ListingFit(**pops["trajectory"]["listing"])
        fit_end = ListingFit(**pops["end"]["listing"])
        ax_xy, ax_yz = axes[row]
        for i, rec in enumerate(recs):
            r = _rotvecs(rec)
            lab = rot.rotvec_to_deg(r)
            lis = rot.rotvec_to_deg(fit.to_listing(r))
            first = i == 0
            ax_xy.plot(lab[:, 0], lab[:, 1], "k-", lw=0.6, alpha=0.6,
                       label="trajectory samples, lab frame" if first else None)
            ax_xy.plot(lis[:, 0], lis[:, 1], "r-", lw=0.8,
                       label="trajectory samples, Listing coords" if first else None)
            ax_yz.plot(lis[:, 1], lis[:, 2], "r-", lw=0.8)
            e_lab = lab[-1]
            ax_xy.plot(e_lab[0], e_lab[1], "s", mfc="none", mec="k", ms=4,
                       label="end orientations, lab frame" if first else None)
            if np.isfinite(fit_end.a):
                e_lis = rot.rotvec_to_deg(fit_end.to_listing(r[-1]))
                ax_xy.plot(e_lis[0], e_lis[1], "s", color="tab:blue", ms=4,
                           label="end orientations, Listing coords" if first else None)
                ax_yz.plot(e_lis[1], e_lis[2], "s", color="tab:blue", ms=3)
            g = rot.rotvec_to_deg(fit.to_listing(rec.goal_rotvec))
            ax_yz.plot(g[1], g[2], "o", color="tab:green", ms=4)
        ax_xy.axvline(0.0, color="tab:blue", lw=1.0)
        ax_xy.set_xlabel("r_x (deg, torsion)")
        ax_xy.set_ylabel("r_y (deg)")
        ax_xy.set_xlim(-5, 5)
        ax_xy.set_title(f"{seq}: xy; plane about z: end orientations "
                        f"{fit_end.rotation_z_deg:.2f}, trajectory {fit.rotation_z_deg:.2f} deg",
                        fontsize=7)
        if row == 0:
            ax_xy.legend(fontsize=6, loc="lower left")
        ax_yz.set_xlabel("r_y (deg)")
        ax_yz.set_ylabel("r_z (deg)")
        ax_yz.set_aspect("equal", adjustable="datalim")
        ax_yz.set_title(f"{seq}: yz (Listing's coordinates)", fontsize=8)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)


def velocity_profiles(records: Sequence, path, title: str = "") -> Path:
    """Fig. 12: vertical (y) and horizontal (z) component velocities 2 dr/dt (deg/s) against
    time, one colour per saccade of the set."""
    fig, axes = new_figure(10, 3.6, 1, 2)
    cmap = colormaps["viridis"]
    n = max(1, len(records) - 1)
    for i, rec in enumerate(records):
        v = component_velocity_deg_s(_rotvecs(rec), rec.dt_ms)
        t = (np.arange(len(v)) + 0.5) * rec.dt_ms
        for ax, c in zip(axes[0], (1, 2), strict=True):
            ax.plot(t, v[:, c], color=cmap(i / n), lw=0.9)
    for ax, name in zip(axes[0], ("vertical (y)", "horizontal (z)"), strict=True):
        ax.set_xlabel("time (ms)")
        ax.set_ylabel("velocity (deg/s)")
        ax.set_title(name)
        ax.axhline(0.0, color="0.7", lw=0.5)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)


def main_sequence_figure(metrics: Sequence[dict], fits: dict, path, title: str = "") -> Path:
    """Fig. 13 (and supplementary Fig. 19): duration, Vpk * D and Vpk against amplitude, our
    fits (red) and the human references (grey)."""
    fig, axes = new_figure(13, 3.8, 1, 3)
    ok = [m for m in metrics if m["ended"] and m["amplitude_deg"] >= 0.5]
    A = np.array([m["amplitude_deg"] for m in ok])
    D = np.array([m["duration_ms"] for m in ok])
    V = np.array([m["peak_velocity_deg_s"] for m in ok])
    seqs = [m["sequence"] for m in ok]
    grid = np.linspace(0.0, max(35.0, float(A.max()) if len(A) else 35.0), 100)
    for seq in dict.fromkeys(seqs):
        sel = np.array([s == seq for s in seqs])
        mk = SEQ_MARKERS.get(seq, "o")
        axes[0, 0].plot(A[sel], D[sel], mk, ms=4, label=seq, alpha=0.8)
        axes[0, 1].plot(A[sel], V[sel] * D[sel] * 1e-3, mk, ms=4, label=seq, alpha=0.8)
        axes[0, 2].plot(A[sel], V[sel], mk, ms=4, label=seq, alpha=0.8)
    d, v, vd = fits["duration"], fits["peak_velocity"], fits["vpk_d"]
    if np.isfinite(d["a_ms_per_deg"]):
        axes[0, 0].plot(grid, d["a_ms_per_deg"] * grid + d["b_ms"], "r-",
                        label=f"ours {d['a_ms_per_deg']:.2f} A + {d['b_ms']:.1f} "
                              f"(R2 {d['r2']:.2f})")
    for key, ls in (("duration_carpenter", "--"), ("duration_shadmehr", ":")):
        h = HUMAN_MAIN_SEQUENCE[key]
        axes[0, 0].plot(grid, h["a_ms_per_deg"] * grid + h["b_ms"], color="0.5", ls=ls,
                        label=f"human {h['a_ms_per_deg']} A + {h['b_ms']:g}")
    if np.isfinite(vd["slope"]):
        axes[0, 1].plot(grid, vd["slope"] * grid + vd["offset_deg"], "r-",
                        label=f"ours {vd['slope']:.2f} A (R2 {vd['r2']:.2f})")
    axes[0, 1].plot(grid, 2 * grid, color="0.5", ls="--", label="triangular: 2 A")
    if np.isfinite(v["eta_deg_s"]):
        axes[0, 2].plot(grid, saturating(grid, v["eta_deg_s"], v["c_deg"]), "r-",
                        label=f"ours {v['eta_deg_s']:.0f}(1-exp(-A/{v['c_deg']:.1f}))")
    h = HUMAN_MAIN_SEQUENCE["peak_velocity_dai"]
    axes[0, 2].plot(grid, saturating(grid, h["eta_deg_s"], h["c_deg"]), color="0.5", ls="--",
                    label="human 600(1-exp(-A/6))")
    for ax, yl in zip(axes[0], ("duration (ms)", "Vpk * D (deg)", "peak velocity (deg/s)"),
                      strict=True):
        ax.set_xlabel("amplitude (deg)")
        ax.set_ylabel(yl)
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)


def error_figure(metrics: Sequence[dict], path, title: str = "") -> Path:
    """Fig. 11: absolute and relative gaze error against target amplitude."""
    fig, axes = new_figure(10, 3.6, 1, 2)
    for seq in dict.fromkeys(m["sequence"] for m in metrics):
        ms = [m for m in metrics if m["sequence"] == seq]
        A = [m["target_amplitude_deg"] for m in ms]
        mk = SEQ_MARKERS.get(seq, "o")
        axes[0, 0].plot(A, [m["abs_error_deg"] for m in ms], mk, ms=4, label=seq)
        axes[0, 1].plot(A, [m["rel_error"] for m in ms], mk, ms=4, label=seq)
    axes[0, 1].axhline(0.1, color="0.5", ls="--", lw=0.8, label="human undershoot ~10%")
    axes[0, 0].set_ylabel("absolute error (deg)")
    axes[0, 1].set_ylabel("relative error")
    for ax in axes[0]:
        ax.set_xlabel("target amplitude (deg)")
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)


def motor_commands(records: Sequence, path, title: str = "") -> Path:
    """Figs. 14-15: motor commands minus pretension (rad) with the eye trace (rotation vector,
    rad/2) below, one column per saccade; the dashed line marks the saccade end T."""
    n = max(1, len(records))
    fig, axes = new_figure(4.2 * n, 5.5, 2, n, sharex="col", height_ratios=(2, 1))
    for j, rec in enumerate(records):
        t = np.arange(1, rec.n_steps + 1) * rec.dt_ms
        delta = rec.commands - rec.u_hold[None]
        ax, ax2 = axes[0, j], axes[1, j]
        for m in range(6):
            ax.plot(np.r_[0.0, t], np.r_[0.0, delta[:, m]], color=MOTOR_COLORS[m], lw=1.1,
                    label=CABLES[m], drawstyle="steps-pre")
        r = _rotvecs(rec)
        for c, name in enumerate(("r_x", "r_y", "r_z")):
            ax2.plot(np.r_[0.0, t], r[:, c], lw=1.0, label=name)
        T_ms = rec.cost["T_ms"]
        for a in (ax, ax2):
            a.axvline(T_ms, color="0.4", ls="--", lw=0.8)
        ax.set_title(f"{rec.label} goal ({rec.goal_azel[0]:g}, {rec.goal_azel[1]:g}) deg")
        ax.set_ylabel("u - u_hold (rad)")
        ax2.set_ylabel("rotation vector (rad/2)")
        ax2.set_xlabel("time (ms)")
        if j == 0:
            ax.legend(fontsize=7, ncol=2)
            ax2.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)


def cost_vs_T(per_T: Sequence[dict], path, title: str = "", chosen_T_ms: float | None = None,
              paper_T_ms: float = 147.0) -> Path:
    """Fig. 7 bottom: total and weighted partial costs of the best plan at each horizon T.
    Solid: as predicted by the planner's model; dashed (if given): played on the true plant."""
    rows = sorted(per_T, key=lambda r: r["T_ms"])
    T = np.array([r["T_ms"] for r in rows])
    fig, axes = new_figure(6.5, 4.2)
    ax = axes[0, 0]
    series = (("J", "total", "tab:red"), ("wJ_D", "duration", "tab:blue"),
              ("wJ_A", "accuracy", "tab:green"), ("wJ_E", "energy", "tab:orange"))
    for key, name, col in series:
        if key in rows[0]:
            ax.plot(T, [r[key] for r in rows], "o-", color=col, ms=3, label=name)
    if "plant_J" in rows[0]:
        ax.plot(T, [r["plant_J"] for r in rows], "--", color="tab:red", lw=1,
                label="total on the true plant")
    if "J" in rows[0]:
        i = int(np.argmin([r["J"] for r in rows]))
        ax.plot(T[i], rows[i]["J"], "o", color="tab:blue", ms=10, zorder=5,
                label=f"minimum T = {T[i]:.0f} ms")
    ax.axvline(paper_T_ms, color="0.5", ls=":", label=f"paper {paper_T_ms:g} ms")
    ax.set_xlabel("saccade duration T (ms)")
    ax.set_ylabel("cost")
    ax.legend(fontsize=7)
    ax.set_title(title or "cost against T")
    return save_figure(fig, path)


def pulling_directions_figure(pd: dict, path) -> Path:
    """Fig. 16: normalised rotation direction of each single-motor activation (3D arrows and
    the three projections)."""
    fig = Figure(figsize=(12, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    d = np.asarray(pd["directions"])
    ax3 = fig.add_subplot(1, 4, 1, projection="3d")
    for m in range(6):
        ax3.quiver(0, 0, 0, *d[m], color=MOTOR_COLORS[m], label=CABLES[m])
    ax3.set_xlim(-1, 1)
    ax3.set_ylim(-1, 1)
    ax3.set_zlim(-1, 1)
    ax3.set_xlabel("r_x")
    ax3.set_ylabel("r_y")
    ax3.set_zlabel("r_z")
    ax3.legend(fontsize=6)
    for k, (i, j) in enumerate(((1, 2), (0, 1), (0, 2))):
        ax = fig.add_subplot(1, 4, k + 2)
        for m in range(6):
            ax.annotate("", xy=(d[m, i], d[m, j]), xytext=(0, 0),
                        arrowprops={"arrowstyle": "->", "color": MOTOR_COLORS[m]})
            ax.text(1.08 * d[m, i], 1.08 * d[m, j], CABLES[m], fontsize=7,
                    color=MOTOR_COLORS[m])
        names = "xyz"
        ax.set_xlabel(f"r_{names[i]}")
        ax.set_ylabel(f"r_{names[j]}")
        ax.set_xlim(-1.2, 1.2)
        ax.set_ylim(-1.2, 1.2)
        ax.set_aspect("equal")
        ax.axhline(0, color="0.8", lw=0.5)
        ax.axvline(0, color="0.8", lw=0.5)
    fig.suptitle(f"single-motor pulling directions (+{pd['delta_rad']} rad, "
                 f"{pd['duration_ms']} ms, others at pretension, primary position)")
    return save_figure(fig, path)


FIG14_LABELS = ("R22.6", "U22.6", "RU22.6")
"""Figs. 14-15: 22.6 deg rightward, upward and the [22.6, 22.6] deg oblique saccade."""


def policy_figures(out: str | Path, name: str, records: Sequence, analysis: dict) -> list[Path]:
    """Figs. 10-15 of one policy into ``out/figures/<name>/``, one set at a time.

    Args:
        out: output folder.
        name: policy name (folder and titles).
        records: the policy's :class:`eye_gym.evaluation.SaccadeRecord` list.
        analysis: :func:`eye_gym.analysis.tables.analyse_records` of ``records``.

    Returns:
        The PNG paths written.
    """
    paths = []
    fdir = Path(out) / "figures" / name
    set_names = list(dict.fromkeys(r.set_name for r in records))
    for s in set_names:
        groups = [(g["sequence"], [r for r in records if r.set_name == s
                                   and r.sequence == g["sequence"]], g["populations"])
                  for g in analysis["groups"].values() if g["set"] == s]
        paths.append(listing_planes(groups, fdir / f"fig10_listing_{s}.png",
                                    f"{name}: Listing's plane, {s} set"))
        metrics = [m for g in analysis["groups"].values() if g["set"] == s for m in g["metrics"]]
        paths.append(error_figure(metrics, fdir / f"fig11_errors_{s}.png",
                                  f"{name}: gaze error, {s} set"))
        seqs = [g for g, _, _ in groups]
        seq = "zero" if "zero" in seqs else seqs[0]
        recs = [r for r in records if r.set_name == s and r.sequence == seq]
        paths.append(velocity_profiles(recs, fdir / f"fig12_velocity_{s}_{seq}.png",
                                       f"{name}: velocity profiles, {s} / {seq}"))
        paths.append(main_sequence_figure(metrics, analysis["pooled"][s]["main_sequence"],
                                          fdir / f"fig13_main_sequence_{s}.png",
                                          f"{name}: main sequence, {s} set"))
        sel = [r for r in recs if r.label in FIG14_LABELS]
        sel.sort(key=lambda r: FIG14_LABELS.index(r.label))
        if sel:
            paths.append(motor_commands(sel, fdir / f"fig14_15_commands_{s}_{seq}.png",
                                        f"{name}: motor commands minus pretension"))
    return paths
