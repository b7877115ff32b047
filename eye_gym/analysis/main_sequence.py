"""Main-sequence fits: duration D = a A + b and peak velocity Vpk = eta (1 - exp(-A / c)).

Amplitudes A in deg, durations in ms, peak velocities in deg/s. The human references (from
``shared/reference/eye-plant.md``) are :data:`HUMAN_MAIN_SEQUENCE`. The paper's Fig. 13 also
plots Vpk * D against A (linear for single-peaked profiles, Vpk D ~ 2 A for triangular ones):
:func:`fit_vpk_d`.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.optimize import OptimizeWarning, curve_fit

HUMAN_MAIN_SEQUENCE: dict[str, dict] = {
    "duration_carpenter": {"a_ms_per_deg": 2.2, "b_ms": 21.0,
                           "source": "Carpenter (classic textbook value), via eye-plant.md"},
    "duration_shadmehr": {"a_ms_per_deg": 2.7, "b_ms": 23.0,
                          "source": "Shadmehr & Mussa-Ivaldi, Biological Learning and Control, "
                                    "p. 285, via eye-plant.md"},
    "peak_velocity_dai": {"eta_deg_s": 600.0, "c_deg": 6.0,
                          "source": "Dai et al., IEEE SPMB 2016, via eye-plant.md"},
}


def r_squared(y: np.ndarray, y_hat: np.ndarray) -> float:
    y = np.asarray(y, float)
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    if ss_tot <= 1e-24:
        return float("nan")
    return 1.0 - float(np.sum((y - np.asarray(y_hat, float)) ** 2)) / ss_tot


def _clean(x, y) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, float).ravel()
    y = np.asarray(y, float).ravel()
    if x.shape != y.shape:
        raise ValueError(f"x and y must have the same length, got {x.shape} and {y.shape}")
    ok = np.isfinite(x) & np.isfinite(y)
    return x[ok], y[ok]


def fit_duration(amplitude_deg, duration_ms) -> dict:
    """Least-squares D = a A + b; returns a (ms/deg), b (ms), r2, n (NaNs below 2 points)."""
    A, D = _clean(amplitude_deg, duration_ms)
    if len(A) < 2 or np.ptp(A) <= 0:
        return {"a_ms_per_deg": float("nan"), "b_ms": float("nan"), "r2": float("nan"),
                "n": int(len(A))}
    a, b = np.polyfit(A, D, 1)
    return {"a_ms_per_deg": float(a), "b_ms": float(b), "r2": r_squared(D, a * A + b),
            "n": int(len(A))}


def saturating(A: np.ndarray, eta: float, c: float) -> np.ndarray:
    """Vpk = eta (1 - exp(-A / c))."""
    return eta * (1.0 - np.exp(-np.asarray(A, float) / c))


def fit_peak_velocity(amplitude_deg, peak_velocity_deg_s) -> dict:
    """Least-squares Vpk = eta (1 - exp(-A / c)) (scipy ``curve_fit``, eta, c > 0); returns
    eta (deg/s), c (deg), r2, n. With too few points or no convergence, NaNs and an ``error``."""
    A, V = _clean(amplitude_deg, peak_velocity_deg_s)
    out = {"eta_deg_s": float("nan"), "c_deg": float("nan"), "r2": float("nan"),
           "n": int(len(A))}
    if len(A) < 3 or np.ptp(A) <= 0:
        out["error"] = "fewer than 3 distinct amplitudes"
        return out
    p0 = (max(float(V.max()), 1e-3) * 1.2, max(float(np.median(A)), 1e-3))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OptimizeWarning)
            (eta, c), _ = curve_fit(saturating, A, V, p0=p0, bounds=([1e-6, 1e-3], [1e5, 1e4]),
                                    maxfev=20000)
    except (RuntimeError, ValueError) as e:
        out["error"] = str(e)
        return out
    out.update(eta_deg_s=float(eta), c_deg=float(c), r2=r_squared(V, saturating(A, eta, c)))
    return out


def fit_vpk_d(amplitude_deg, peak_velocity_deg_s, duration_ms) -> dict:
    """Least-squares Vpk * D (deg) = s A + o; returns slope s, offset o (deg), r2 (Fig. 13)."""
    V = np.asarray(peak_velocity_deg_s, float).ravel()
    D = np.asarray(duration_ms, float).ravel()
    A, y = _clean(amplitude_deg, V * D * 1e-3)
    if len(A) < 2 or np.ptp(A) <= 0:
        return {"slope": float("nan"), "offset_deg": float("nan"), "r2": float("nan"),
                "n": int(len(A))}
    s, o = np.polyfit(A, y, 1)
    return {"slope": float(s), "offset_deg": float(o), "r2": r_squared(y, s * A + o),
            "n": int(len(A))}


def main_sequence(amplitude_deg, duration_ms, peak_velocity_deg_s) -> dict:
    """All three fits together with the human references."""
    return {"duration": fit_duration(amplitude_deg, duration_ms),
            "peak_velocity": fit_peak_velocity(amplitude_deg, peak_velocity_deg_s),
            "vpk_d": fit_vpk_d(amplitude_deg, peak_velocity_deg_s, duration_ms),
            "human": HUMAN_MAIN_SEQUENCE}
