"""Confidence intervals over saccades: the optimality gap and the interquartile mean of J.

Each policy is one deterministic run, so the only sampling variability is over the saccades of
a set: bootstrap the saccades (resample them with replacement, recompute the statistic). For the
gap to the reference the resampling is **paired**: saccade i of the policy and saccade i of the
reference are drawn together, so the goal-to-goal spread of J (a 5 deg saccade costs far less
than a 30 deg one) cancels out of the interval. Intervals are BCa (bias-corrected and
accelerated, :func:`scipy.stats.bootstrap`'s default), from a generator seeded per call, so a
table is reproducible and does not depend on the order its rows are computed in.

Why scipy and not rliable: rliable (Agarwal et al., NeurIPS 2021, the community standard for
IQM and interval estimates in RL) aggregates a runs x tasks score matrix with a stratified
bootstrap over training runs. Here there is one run per policy and the saccades are the tasks,
so the matrix is a single row and its stratified bootstrap reduces to the plain (paired)
bootstrap over saccades that scipy provides; scipy is already a dependency, rliable would add
one (and its arch/pandas stack) for no change in the numbers. For several training seeds of one
agent (``evaluate.py seeds``), :func:`stratified_ci` resamples seeds within saccades as rliable
does (twenty lines, so no dependency for it).

* gap = mean(J) / mean(J_ref) - 1 (0: as good as the reference; 0.1: 10 % more cost);
* IQM = mean of the middle 50 % of the values (:func:`scipy.stats.trim_mean`, 25 % cut at each
  end): robust to a few failed saccades, which dominate the mean of J.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
N_RESAMPLES = 9999
SEED = 0
"""Default seed of every interval (each call draws from a fresh generator with it)."""


def iqm(x: Sequence[float], axis: int = -1) -> float | np.ndarray:
    """Interquartile mean: the mean of the values between the 25th and 75th percentiles."""
    return stats.trim_mean(np.asarray(x, float), 0.25, axis=axis)


def relative_gap(j: np.ndarray, j_ref: np.ndarray, axis: int = -1) -> float | np.ndarray:
    """mean(j) / mean(j_ref) - 1 along ``axis``."""
    return np.mean(j, axis=axis) / np.mean(j_ref, axis=axis) - 1.0


def bootstrap_ci(data: Sequence[np.ndarray], statistic: Callable, paired: bool = False,
                 seed: int = SEED, confidence: float = CONFIDENCE,
                 n_resamples: int = N_RESAMPLES) -> tuple[float, float, float]:
    """(estimate, low, high) of ``statistic(*data, axis=-1)`` with a BCa bootstrap interval.

    Args:
        data: one 1-D array per argument of ``statistic`` (equal lengths when ``paired``).
        statistic: vectorised along ``axis``.
        paired: resample the arrays with the same indices.
        seed: seed of the resampling generator.
        confidence: two-sided level (0.95: the 2.5th to 97.5th percentile).

    Returns:
        The estimate on the data and the interval. A statistic that does not vary under
        resampling (e.g. a policy against itself) gets the interval (estimate, estimate); one
        value gets NaN bounds.

    Raises:
        ValueError: empty data, or arrays of different lengths with ``paired``.
    """
    arrays = [np.asarray(d, float) for d in data]
    if not arrays or any(a.ndim != 1 or len(a) == 0 for a in arrays):
        raise ValueError("bootstrap_ci needs non-empty 1-D arrays")
    if paired and len({len(a) for a in arrays}) != 1:
        raise ValueError(f"paired data must have equal lengths, got {[len(a) for a in arrays]}")
    est = float(statistic(*arrays, axis=-1))
    if len(arrays[0]) < 2:
        return est, float("nan"), float("nan")
    with warnings.catch_warnings():
        # a degenerate bootstrap distribution makes BCa warn and return NaN: handled below
        warnings.simplefilter("ignore")
        res = stats.bootstrap(arrays, statistic, n_resamples=n_resamples, paired=paired,
                              vectorized=True, axis=-1, confidence_level=confidence,
                              method="BCa", rng=np.random.default_rng(seed))
    low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if not (np.isfinite(low) and np.isfinite(high)):
        spread = float(np.std(res.bootstrap_distribution))
        if spread <= 1e-12 * max(1.0, abs(est)):
            return est, est, est
    return est, low, high


def gap_ci(j: Sequence[float], j_ref: Sequence[float], seed: int = SEED,
           confidence: float = CONFIDENCE) -> tuple[float, float, float]:
    """(gap, low, high): :func:`relative_gap` of paired per-saccade costs with its interval."""
    return bootstrap_ci((j, j_ref), relative_gap, paired=True, seed=seed, confidence=confidence)


def iqm_ci(j: Sequence[float], seed: int = SEED,
           confidence: float = CONFIDENCE) -> tuple[float, float, float]:
    """(IQM, low, high) of per-saccade costs with its interval."""
    return bootstrap_ci((j,), iqm, seed=seed, confidence=confidence)


def stratified_ci(J: np.ndarray, J_ref: np.ndarray | None = None, statistic: str = "iqm",
                  seed: int = SEED, confidence: float = CONFIDENCE,
                  n_resamples: int = 2000) -> tuple[float, float, float]:
    """(estimate, low, high) over a runs x saccades matrix, with a percentile interval of a
    two-level bootstrap: the saccades are resampled (paired with ``J_ref``), and within each
    drawn saccade the training runs (seeds) are resampled, as rliable's stratified bootstrap
    resamples runs per task (Agarwal et al., NeurIPS 2021).

    Args:
        J: (n_runs, n_saccades) costs, one row per seed.
        J_ref: (n_saccades,) reference costs (e.g. plant-sqp's) for ``statistic="ratio"``.
        statistic: ``"iqm"`` (of all runs x saccades), ``"mean"``, or ``"ratio"``
            (mean J / mean J_ref).
        seed: seed of the resampling generator.

    Raises:
        ValueError: a bad shape, or ``"ratio"`` without ``J_ref``.
    """
    J = np.asarray(J, float)
    if J.ndim != 2 or J.size == 0:
        raise ValueError(f"J must be a non-empty (runs, saccades) matrix, got shape {J.shape}")
    if statistic == "ratio":
        if J_ref is None or np.shape(J_ref) != (J.shape[1],):
            raise ValueError(f"statistic 'ratio' needs J_ref of shape ({J.shape[1]},)")
        J_ref = np.asarray(J_ref, float)
    elif statistic not in ("iqm", "mean"):
        raise ValueError(f"statistic must be 'iqm', 'mean' or 'ratio', got {statistic!r}")

    def stat(Jm: np.ndarray, ref: np.ndarray | None) -> float:
        if statistic == "iqm":
            return float(iqm(Jm.ravel()))
        if statistic == "mean":
            return float(Jm.mean())
        return float(Jm.mean() / ref.mean())

    est = stat(J, J_ref)
    rng = np.random.default_rng(seed)
    n_runs, n_sac = J.shape
    draws = np.empty(n_resamples)
    for b in range(n_resamples):
        cols = rng.integers(0, n_sac, n_sac)
        rows = rng.integers(0, n_runs, (n_runs, n_sac))
        draws[b] = stat(J[rows, cols[None, :]], None if J_ref is None else J_ref[cols])
    a = (1.0 - confidence) / 2.0
    return est, float(np.quantile(draws, a)), float(np.quantile(draws, 1.0 - a))


__all__ = ["iqm", "relative_gap", "bootstrap_ci", "gap_ci", "iqm_ci", "stratified_ci",
           "CONFIDENCE", "N_RESAMPLES", "SEED"]
