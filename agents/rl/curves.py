"""Learning curves of zoo runs: the evaluation's J (the exact cost on the fixed 24-target set,
``evaluations.npz``) against environment steps and wall time (the Monitor CSV), per algorithm
over seeds, and the figure of ``train.py curves``."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from eye_gym import ENV_ID
from eye_gym.agents.rl.artifacts import (
    METADATA_FILE,
    checkpoint_steps,
    run_env_id,
    trained_agent_of,
)


def _wall_time_at(run_dir: Path, steps: np.ndarray) -> np.ndarray:
    """Wall time (s) of a run at each of ``steps`` from its Monitor CSV (episode lengths ``l``
    summed in the order the episodes ended, their end times ``t``); NaN without a CSV."""
    files = sorted(run_dir.glob("*monitor.csv"))
    if not files:
        return np.full(len(steps), np.nan)
    import pandas as pd

    df = pd.concat([pd.read_csv(f, skiprows=1) for f in files]).sort_values("t")
    return np.interp(steps, np.cumsum(df["l"].to_numpy()), df["t"].to_numpy())


def _chain_curve(spec: str | Path) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
    """(algo, eval steps, eval returns, wall time (s)) of one run, or of a chain of runs
    ``"A+B"`` where B was started with ``-i`` from A: the zoo counts B's steps from 0 again, so
    B's steps and wall times are offset by A's at the model B started from (the checkpoint
    ``rl_model_<N>_steps.zip`` of B's ``args.yml``: A's evaluations after N are dropped; A's
    final model: A's ``num_timesteps`` and ``wall_time_s``, else its last eval and Monitor
    time)."""
    algo = None
    steps: list[np.ndarray] = []
    returns: list[np.ndarray] = []
    wall: list[np.ndarray] = []
    step0 = wall0 = 0.0
    runs = [Path(p) for p in str(spec).split("+")]
    for k, d in enumerate(runs):
        ev = np.load(d / "evaluations.npz")
        meta_path = d / METADATA_FILE
        meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        algo = algo or meta.get("algo", d.parent.name)
        t = ev["timesteps"]
        w = _wall_time_at(d, t)
        r = ev["results"]
        end_step = float(meta.get("num_timesteps") or t[-1])
        end_wall = float(meta.get("wall_time_s") or w[-1])
        if k + 1 < len(runs):  # where the next run started from
            agent = trained_agent_of(runs[k + 1], run_env_id(runs[k + 1]))
            steps_at = checkpoint_steps(agent) if agent else None
            if steps_at is not None:
                end_step = float(steps_at)
                end_wall = float(_wall_time_at(d, np.array([end_step]))[0])
                keep = t <= end_step
                t, w, r = t[keep], w[keep], r[keep]
        steps.append(t + step0)
        returns.append(r.mean(axis=1))
        wall.append(w + wall0)
        step0 += end_step
        wall0 += end_wall
    return algo, np.concatenate(steps), np.concatenate(returns), np.concatenate(wall)


def learning_curves(run_dirs: Sequence[str | Path]) -> dict[str, dict[str, np.ndarray]]:
    """Eval return (= -J on the 24-target set) against steps and wall time, grouped by
    algorithm: ``{algo: {"steps": (n,), "returns": (n_seeds, n), "wall_s": (n_seeds, n)}}``,
    truncated to the shortest run. An entry ``"A+B"`` is one seed trained in two runs, B
    continuing A with ``-i`` (:func:`_chain_curve`)."""
    groups: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
    for spec in run_dirs:
        algo, steps, returns, wall = _chain_curve(spec)
        groups.setdefault(algo, []).append((steps, returns, wall))
    out = {}
    for algo, runs in groups.items():
        n = min(len(t) for t, _, _ in runs)
        out[algo] = {"steps": runs[0][0][:n], "returns": np.stack([r[:n] for _, r, _ in runs]),
                     "wall_s": np.stack([w[:n] for _, _, w in runs])}
    return out


def plot_learning_curves(run_dirs: Sequence[str | Path], out: str | Path,
                         references: dict[str, float] | None = None) -> Path:
    """Mean +/- std over seeds of the eval cost J = -return (24-target zero-initial set,
    exact cost, deterministic policy), log scale, one column per algorithm: against env steps
    (top) and against wall time (bottom, each seed its own line); thin lines are the single
    seeds; ``references`` draws horizontal lines (label -> J)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = learning_curves(run_dirs)
    fig, axes = plt.subplots(2, len(curves), figsize=(5.2 * len(curves), 7.4), squeeze=False)
    for k, (algo, c) in enumerate(sorted(curves.items())):
        J = -c["returns"]
        m, s = J.mean(0), J.std(0)
        ax, axt = axes[0, k], axes[1, k]
        for run, wall in zip(J, c["wall_s"], strict=True):
            ax.plot(c["steps"], run, lw=0.6, alpha=0.5, color="C0")
            axt.plot(wall / 60.0, run, lw=0.8, alpha=0.8, color="C0")
        ax.plot(c["steps"], m, lw=2, color="C0", label=f"mean of {len(J)} seeds")
        ax.fill_between(c["steps"], np.maximum(m - s, 1e-3), m + s, alpha=0.25, color="C0",
                        label="+/- 1 std over seeds")
        for a_ in (ax, axt):
            for i, (label, value) in enumerate((references or {}).items()):
                a_.axhline(value, ls="--", lw=1, color=f"C{i + 1}", label=label)
            a_.set_yscale("log")
            a_.set_ylabel("J = -eval return (24 targets, lower is better)")
            a_.grid(alpha=0.3, which="both")
            a_.legend(fontsize=8, loc="upper right")
        ax.set_xlabel("environment steps")
        axt.set_xlabel("wall time (min, this run's machine)")
        ax.set_title(f"{algo.upper()} on {ENV_ID}")
    fig.tight_layout()
    from eye_gym.plotting import save_figure

    return save_figure(fig, out, dpi=120)
