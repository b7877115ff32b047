"""``minvar-sqp``: plant-sqp on the *expected* cost under signal-dependent motor noise.

:mod:`eye_gym.agents.minvar_qp` takes the expectation in the paper's linear model, where it is
a quadratic function of the plan. On the true plant the expectation has no closed form, so this
controller minimises a sample average (SAA, common random numbers): with S fixed draws
``z_s = s eps_s`` (``eps_s ~ N(0, I)``, one per motor and control period, as the env draws them)

    E[J(U)] ~ (1/S) sum_s [lambda_A J_A(x(u~_s)) + lambda_F J_F(x(u~_s))]
              + lambda_E J_E(U) + lambda_D J_D(T),
    u~_{s,k} = clip(u_k + |u_k - u_hold| z_{s,k}, 0, u_max)      (:mod:`eye_gym.noise`),

at each planning duration T: the plant plays the noisy commands, J_E prices the issued ones and
J_D is taken at the planned T (as minvar-qp does; the realised end of a noisy saccade varies).
The gradient is exact for the sample average: for each draw the plant adjoint
(:func:`eye_gym.plant.adjoint.cost_terms_grad`) gives dJ/du~, chained through
d u~ / d u = 1 + sign(u - u_hold) z (0 where the clip is active;
:func:`eye_gym.noise.played_command_derivative`).

Search (a smaller version of plant-sqp's Alg. 1, since every evaluation costs S rollouts):

1. warm starts: the noiseless optimum (``plant-sqp`` on the same episode) and minvar-qp's plan;
2. at each of the d = 10 planning durations, one solve in plant-sqp's Gaussian basis from the
   better warm start (time-stretched to T);
3. the ``refine`` best durations by the *validation* average (``validation`` further draws,
   independent of the S optimised over, so that the choice of T is not fitted to the noise) are
   re-solved with one variable per command;
4. the plan with the lowest validation average wins (the warm starts included).

``plan_info`` gives the chosen T, the validation expected cost of the plan (``J_pred``) and of
the noiseless optimum (``J_pred_noiseless_plan``) on the same draws: the predicted gain of
planning for the noise. With ``motor_noise`` 0 the policy is plant-sqp. Either cable path of
the plant (:attr:`eye_gym.params.PlantParams.cable_path`) runs through the same adjoint.
"""

from __future__ import annotations

import time

import numpy as np

from eye_gym._jit import njit
from eye_gym.agents.base import OpenLoopPolicy
from eye_gym.agents.minvar_qp import MinVarQPPolicy
from eye_gym.agents.plant_sqp import PlantProblem, PlantSQPPolicy, stretch_plan
from eye_gym.agents.sqp_common import (
    C_BASIS,
    duration_cost_const,
    duration_grid,
    fit_coefficients,
    gaussian_basis,
    n_basis,
    resample_commands,
    solve_inner,
)
from eye_gym.cost import C_LA, C_LE, C_LF
from eye_gym.noise import motor_noise_coefficient, played_command_derivative
from eye_gym.plant.adjoint import cost_terms_grad

__all__ = ["MinVarSQPPolicy", "expected_cost_grad", "saa_problem"]


@njit(cache=True)
def _saa_noisy_terms(P, integ, nsub, n_ms, s0, U, u_hold, Z, u_max, gy, gz, T, C, want_grad):
    """Mean over the draws Z (S, >= K, 6) of lam_a J_A + lam_f J_F of the played commands, and
    its gradient with respect to the issued commands U (K, 6); C is the packed cost
    (:meth:`eye_gym.cost.CostParams.kernel_array`)."""
    # lam_e = 0: the energy prices the issued commands, added by the caller
    C0 = C.copy()
    C0[C_LE] = 0.0
    lam_a, lam_f = C[C_LA], C[C_LF]
    S = Z.shape[0]
    K = U.shape[0]
    Ut = np.empty((K, 6))
    D = np.empty((K, 6))
    G = np.zeros((K, 6))
    total = 0.0
    for s in range(S):
        for k in range(K):
            for m in range(6):
                v, d = played_command_derivative(U[k, m], u_hold[m], Z[s, k, m], u_max)
                Ut[k, m] = v
                D[k, m] = d
        ja, _, jf, _, Gs = cost_terms_grad(P, integ, nsub, n_ms, s0, Ut, u_hold, gy, gz, T, C0,
                                           want_grad)
        total += lam_a * ja + (lam_f * jf if lam_f > 0.0 else 0.0)
        if want_grad:
            for k in range(K):
                for m in range(6):
                    G[k, m] += Gs[k, m] * D[k, m]
    return total / S, G / S


def _energy(U: np.ndarray, u_hold: np.ndarray) -> tuple[float, np.ndarray]:
    """J_E = sum_k |u_k - u_{k-1}|^2 (u_{-1} = u_hold, rad^2) and its gradient (K, 6)."""
    d = np.diff(np.vstack([u_hold[None, :], U]), axis=0)
    g = 2.0 * d
    g[:-1] -= 2.0 * d[1:]
    return float(np.sum(d * d)), g


def expected_cost_grad(prob: PlantProblem, U: np.ndarray, T: int, Z: np.ndarray,
                       want_grad: bool = True) -> tuple[float, np.ndarray]:
    """Sample-average expected fixed-T cost of plan ``U`` and its exact gradient.

    Args:
        prob: the episode (start state, held command, goal, cost; ``elapsed`` must be 0).
        U: issued commands (K, 6) rad, K >= T + W.
        T: planning end (control samples).
        Z: scaled draws ``s * eps`` (S, >= K, 6), dimensionless.
        want_grad: False skips the adjoint passes.

    Returns:
        (E[J] estimate: lambda_A J_A + lambda_F J_F averaged over the draws, plus lambda_E J_E
        of ``U`` and lambda_D J_D(T); dE[J]/dU (K, 6)).
    """
    if prob.elapsed != 0:
        raise ValueError(f"expected_cost_grad plans fresh saccades only (elapsed 0), got "
                         f"elapsed={prob.elapsed}")
    c = prob.cost
    U = np.ascontiguousarray(U, float)
    if Z.ndim != 3 or Z.shape[1] < len(U) or Z.shape[2] != 6:
        raise ValueError(f"Z must have shape (S, >= {len(U)}, 6), got {Z.shape}")
    j_noisy, G = _saa_noisy_terms(
        prob.P, prob.integ, prob.nsub, prob.n_ms, prob.s0, U, prob.u_hold,
        np.ascontiguousarray(Z, float), prob.env_u_max, float(prob.goal[1]),
        float(prob.goal[2]), int(T), prob.C, bool(want_grad))
    je, ge = _energy(U, prob.u_hold)
    J = j_noisy + c.lambda_energy * je + duration_cost_const(c, T, prob.dt_ms)
    return J, (G + c.lambda_energy * ge if want_grad else G)


def saa_problem(prob: PlantProblem, s: float, samples: int, validation: int,
                seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The optimisation and validation draws ``s * eps`` (S, T_max + W, 6) of one plan."""
    K = prob.cost.t_max_steps(prob.dt_ms) + prob.cost.window
    rng = np.random.default_rng(seed)
    return (s * rng.standard_normal((samples, K, 6)),
            s * rng.standard_normal((validation, K, 6)))


class MinVarSQPPolicy(OpenLoopPolicy):
    """The true-plant optimum of the expected cost under motor noise (module docstring).

    Args:
        motor_noise: the level planned for (a coefficient or a name of
            :data:`eye_gym.noise.MOTOR_NOISE_LEVELS`); None (default) uses the env's.
        samples: S, draws of the sample average that is optimised.
        validation: draws of the independent average that chooses among the plans.
        d: planning durations of the outer loop.
        refine: durations re-solved with one variable per command.
        maxiter: L-BFGS-B iterations per basis solve (``2 maxiter`` per per-command solve).
        seed: seed of the draws (the same for every episode: the plan is a function of the
            episode only).
    """

    name = "minvar-sqp"

    def __init__(self, motor_noise: float | str | None = None, samples: int = 24,
                 validation: int = 96, d: int = 10, refine: int = 2, maxiter: int = 60,
                 seed: int = 0) -> None:
        super().__init__()
        self.motor_noise = None if motor_noise is None else motor_noise_coefficient(motor_noise)
        for arg, v, lo in (("samples", samples, 1), ("validation", validation, 1), ("d", d, 1),
                           ("refine", refine, 0), ("maxiter", maxiter, 1)):
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
                raise ValueError(f"{arg} must be an integer >= {lo}, got {v!r}")
        self.samples, self.validation, self.d = int(samples), int(validation), int(d)
        self.refine, self.maxiter, self.seed = int(refine), int(maxiter), int(seed)
        self._det = PlantSQPPolicy()
        self._mv = MinVarQPPolicy()

    def noise_level(self, env) -> float:
        """The noise coefficient s planned for in ``env``'s episode."""
        if self.motor_noise is not None:
            return self.motor_noise
        return float(getattr(env, "motor_noise", 0.0))

    def plan(self, env) -> np.ndarray:
        t0 = time.perf_counter()
        U_det = np.asarray(self._det.plan(env), float)
        s = self.noise_level(env)
        if s == 0.0:
            self.plan_info = {**self._det.plan_info, "motor_noise": 0.0}
            return U_det
        prob = PlantProblem.from_env(env)
        W = prob.cost.window
        T_det = int(self._det.plan_info["T"])
        self._mv.motor_noise = s
        U_mv = np.asarray(self._mv.plan(env), float)
        T_mv = int(self._mv.plan_info.get("T", T_det))
        Z, Zv = saa_problem(prob, s, self.samples, self.validation, self.seed)

        def val(U: np.ndarray, T: int) -> float:
            return expected_cost_grad(prob, U, T, Zv, want_grad=False)[0]

        def solve(T: int, U0: np.ndarray, raw: bool, iters: int) -> np.ndarray:
            K = T + W
            Phi = np.eye(K) if raw else gaussian_basis(n_basis(T, C_BASIS), K)
            M0 = np.clip(U0, 0.0, prob.u_max).T if raw else fit_coefficients(U0, Phi,
                                                                              prob.u_max)
            res = solve_inner(lambda U: expected_cost_grad(prob, U, T, Z), Phi, M0,
                              prob.u_max, maxiter=iters, ftol=1e-10, T=T, method="L-BFGS-B",
                              maxls=10)
            return res.commands

        cands: list[tuple[float, int, str, np.ndarray]] = []
        for label, U, T in (("plant-sqp", U_det, T_det), ("minvar-qp", U_mv, T_mv)):
            U = resample_commands(U, T + W)
            cands.append((val(U, T), T, label, U))
        J_det_val = cands[0][0]
        grid = duration_grid(prob.cost, prob.dt_ms, self.d)
        scan = []
        for T in grid:
            inits = [np.clip(stretch_plan(U, Tu, T, W), 0.0, prob.u_max)
                     for _, Tu, _, U in cands[:2]]
            U0 = min(inits, key=lambda U: expected_cost_grad(prob, U, T, Z, False)[0])
            U = solve(T, U0, False, self.maxiter)
            scan.append((val(U, T), T, f"basis T={T}", U))
        for _, T, _, U in sorted(scan, key=lambda r: r[0])[:self.refine]:
            Ur = solve(T, U, True, 2 * self.maxiter)
            cands.append((val(Ur, T), T, f"raw T={T}", Ur))
        cands += scan
        Jv, T, source, U = min(cands, key=lambda r: r[0])
        self.plan_info = {
            "motor_noise": s, "T": int(T), "source": source, "J_pred": float(Jv),
            "J_pred_noiseless_plan": float(J_det_val), "T_noiseless": T_det,
            "samples": self.samples, "validation": self.validation,
            "scan": [(int(t), float(j)) for j, t, _, _ in scan],
            "seconds": time.perf_counter() - t0}
        return U
