"""Shared machinery of the SQP controllers (``narx-sqp``, ``plant-sqp``): the paper's normalised
Gaussian control basis (Eqs. (20)-(21)), its duration grid (Alg. 1) and the SLSQP driver.

Basis. ``u_k = sum_i mu_i phi_i(k)``, i.e. ``U = (M Phi)^T`` with

    phi_i(k) = exp(-((k - c_i) / h)^2) / sum_m exp(-((k - c_m) / h)^2)

(the typeset Eq. (21) lost the minus sign of the exponent). The N centres ``c_i`` are spread
evenly over the command samples ``k = 0 .. K-1`` and ``h`` is their spacing. Phi is non-negative
and every column sums to 1 (a partition of unity), so each command is a convex combination of the
coefficients: ``0 <= M <= u_max`` implies ``0 <= u_k <= u_max``. Bounds on M are therefore
sufficient for the command bounds (slightly conservative: a command in range could also come from
coefficients outside it), and SLSQP only sees box bounds.

Durations (Alg. 1): ``T_i = i T_max / d``, i = 1..d (d = 10, T_max = 210 ms: 21, 42, ..., 210 ms),
in samples of the control period (3 ms: 7, 14, ..., 70 samples). Number of basis functions
(Alg. 1 line 2): ``N = round(c T_i)`` with ``c = 1 / 1.4`` and **T_i read in control samples**
(3 ms): N = 5 .. 50. Read in ms, N would exceed the number of samples, which contradicts the
paper's ``N < T``.

Planning horizon. For a planning duration T (samples) the optimiser chooses the K = T + W
commands ``u_0 .. u_{T+W-1}`` that the cost prices (:mod:`eye_gym.cost`: J_E over T + W
commands, J_A over the W samples after T), with T **fixed** to the planning value, so J_D(T) is
a constant of the inner problem. The evaluation re-measures T on the true trajectory (10 %-of-peak
rule), exactly like the env.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from eye_gym.cost import CostParams, CostTerms, duration_cost, episode_cost

C_BASIS = 1.0 / 1.4
"""The paper's basis-count factor c (Alg. 1), per control sample."""


def n_basis(T_samples: int, c: float = C_BASIS) -> int:
    """Number of Gaussians for a planning duration of ``T_samples`` control samples."""
    if T_samples < 1:
        raise ValueError(f"T_samples must be >= 1, got {T_samples}")
    return max(2, int(round(c * T_samples)))


def gaussian_basis(n: int, K: int) -> np.ndarray:
    """Normalised Gaussian basis Phi (n, K) over samples k = 0..K-1 (Eq. (21), negative
    exponent); centres evenly spaced over [0, K-1], width h = their spacing."""
    if n < 1 or K < 1:
        raise ValueError(f"basis needs n >= 1 and K >= 1, got n={n}, K={K}")
    if n == 1:
        return np.ones((1, K))
    centres = np.linspace(0.0, K - 1.0, n)
    h = (K - 1.0) / (n - 1.0) if K > 1 else 1.0
    k = np.arange(K, dtype=float)
    logits = -(((k[None, :] - centres[:, None]) / h) ** 2)
    logits -= logits.max(axis=0, keepdims=True)  # log-sum-exp: no underflow far from centres
    e = np.exp(logits)
    return e / e.sum(axis=0, keepdims=True)


def duration_grid(cost: CostParams, dt_ms: float, d: int = 10) -> list[int]:
    """Planning durations (control samples): T_i = i T_max / d, i = 1..d, rounded."""
    if d < 1:
        raise ValueError(f"d must be >= 1, got {d}")
    t_max = cost.t_max_steps(dt_ms)
    return sorted({max(1, int(round(i * t_max / d))) for i in range(1, d + 1)})


def fit_coefficients(U: np.ndarray, Phi: np.ndarray, u_max: float) -> np.ndarray:
    """Least-squares coefficients M (6, n) with ``(M Phi)^T ~ U`` (K, 6), clipped to bounds."""
    M, *_ = np.linalg.lstsq(Phi.T, np.asarray(U, float), rcond=None)
    return np.clip(M.T, 0.0, u_max)


def resample_commands(U: np.ndarray, K: int) -> np.ndarray:
    """A command sequence cut or extended (last row held) to K rows."""
    U = np.asarray(U, float)
    if len(U) >= K:
        return U[:K].copy()
    return np.vstack([U, np.repeat(U[-1:], K - len(U), axis=0)])


@dataclass
class InnerResult:
    """One inner SLSQP solve at a fixed planning duration."""

    T: int
    n_basis: int
    J_plan: float
    J_init: float
    commands: np.ndarray
    nit: int
    nfev: int
    success: bool
    message: str
    seconds: float
    extra: dict = field(default_factory=dict)


def solve_inner(fun_grad_U: Callable[[np.ndarray], tuple[float, np.ndarray]], Phi: np.ndarray,
                M0: np.ndarray, u_max: float, maxiter: int = 100, ftol: float = 1e-7,
                T: int = 0, method: str = "SLSQP", maxls: int = 20) -> InnerResult:
    """Minimise ``J(U)`` over the basis coefficients with SciPy SLSQP (or L-BFGS-B).

    Args:
        fun_grad_U: command sequence (K, 6) -> (J, dJ/dU (K, 6)).
        Phi: basis (n, K).
        M0: initial coefficients (6, n).
        u_max: upper bound of every coefficient (and hence command).
        maxiter: SLSQP iteration limit (the paper: 15).
        ftol: SLSQP's relative tolerance on J.
        method: ``"SLSQP"`` (the paper's SQP) or ``"L-BFGS-B"`` (bounds only, as here, make a
            projected quasi-Newton method applicable; much cheaper per iteration).
        maxls: L-BFGS-B's most line-search steps per iteration (SciPy's default 20); at the
            cost's jumps (dead zone) a failing line search spends all of them.
    """
    if method not in ("SLSQP", "L-BFGS-B"):
        raise ValueError(f"method must be 'SLSQP' or 'L-BFGS-B', got {method!r}")
    n, K = Phi.shape
    t0 = time.perf_counter()
    cache: dict = {}

    def fg(m: np.ndarray):
        key = m.tobytes()
        if key not in cache:
            M = m.reshape(6, n)
            J, G = fun_grad_U((M @ Phi).T)
            cache.clear()
            cache[key] = (float(J), (G.T @ Phi.T).ravel())
        return cache[key]

    m0 = np.clip(np.asarray(M0, float), 0.0, u_max).ravel()
    J0 = fg(m0)[0]
    opts = {"maxiter": int(maxiter), "ftol": float(ftol)}
    if method == "L-BFGS-B":
        opts = {"maxiter": int(maxiter), "ftol": float(ftol), "gtol": 1e-9, "maxls": int(maxls)}
    res = minimize(fg, m0, jac=True, method=method, bounds=[(0.0, u_max)] * m0.size,
                   options=opts)
    m = np.clip(res.x, 0.0, u_max)
    J = fg(m)[0]
    if not np.isfinite(J) or J > J0:  # SLSQP may stop on a worse point after a failed search
        m, J = m0, J0
    U = (m.reshape(6, n) @ Phi).T
    return InnerResult(T, n, float(J), float(J0), U, int(res.nit), int(res.nfev),
                       bool(res.success), str(res.message), time.perf_counter() - t0)


def duration_cost_const(cost: CostParams, T: int, dt_ms: float) -> float:
    """lambda_D J_D(T dt): the constant duration term of the fixed-T inner problem."""
    return float(cost.lambda_duration * duration_cost(T * dt_ms, cost.beta))


def true_cost(plant, s0: np.ndarray, U: np.ndarray, u_hold: np.ndarray, goal_rotvec: np.ndarray,
              n_ms: int, dt_ms: float, cost: CostParams, u_max: float | None = None,
              elapsed: int = 0, peak_speed: float = 0.0) -> CostTerms:
    """:func:`eye_gym.cost.episode_cost` of a command sequence as the env plays it.

    Commands (one row per control period) are clipped to [0, u_max] as the env's action mapping
    does, padded with the last row to T_max + W, each held ``n_ms`` physics steps from state
    ``s0``; the state is sampled at the end of each period and T comes from the 10 %-of-peak rule.

    ``elapsed`` > 0 scores the rest of an episode that is ``elapsed`` samples old with peak speed
    ``peak_speed`` (rad/s) so far and whose saccade end has not been declared yet: the samples
    before ``s0`` are a placeholder prefix (commands ``u_hold``, so no energy; speed
    ``peak_speed``, which never ends the saccade), so T, J_D(T) and T_max are counted from the
    episode's start as in the env. The returned terms are those of the whole episode with that
    prefix (``T`` absolute); the rest of the episode costs ``J - lambda_D J_D(elapsed dt)``.
    """
    U = np.clip(np.asarray(U, float), 0.0, u_max)
    n0 = int(elapsed)
    n = max(cost.t_max_steps(dt_ms) + cost.window - n0, cost.window + 1)
    Up = resample_commands(U, n)
    traj = plant.rollout(np.repeat(Up, n_ms, axis=0), state=np.asarray(s0, float))
    idx = np.arange(n_ms - 1, n * n_ms, n_ms)
    rotvec, omega, tension = traj.rotvec[idx], traj.omega[idx], traj.tension[idx]
    torque = None
    if cost.lambda_fixation > 0 and cost.fixation_torque_weight > 0:  # J_F's hold part
        torque = plant.elastic_torques(traj.quat[idx], Up)
    if n0 > 0:
        pre_w = np.zeros((n0, 3))
        pre_w[:, 0] = peak_speed
        rotvec = np.vstack([np.zeros((n0, 3)), rotvec])
        omega = np.vstack([pre_w, omega])
        tension = np.vstack([np.zeros((n0, 6)), tension])  # before T: never priced
        if torque is not None:
            torque = np.vstack([np.zeros((n0, 3)), torque])
        Up = np.vstack([np.tile(np.asarray(u_hold, float), (n0, 1)), Up])
    return episode_cost(rotvec, omega, Up, u_hold, goal_rotvec, dt_ms, cost, tension=tension,
                        torque=torque)
