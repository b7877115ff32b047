"""minvar-qp: the linear-QP controller minimising the *expected* cost under signal-dependent noise.

Noise (:mod:`eye_gym.noise`): the played command is u~_k = u_k + s |u_k - u_hold| eps_k with
eps_k ~ N(0, I_6) i.i.d. per motor and control period (the clip to [0, u_max] is ignored here).

Derivation. The env's energy term prices the issued commands and the plant plays the noisy
ones (:mod:`eye_gym.noise`), so J_E is deterministic and only J_A is random. In the condensed
linear model of :mod:`eye_gym.agents.linear_qp` (du = u - u_bar stacked, 6N entries, N = T + W) the
accuracy outputs are affine in the played plan du + n:

    y = G (du + n) + g   (the 6W accuracy outputs),

with n_j = s (du_j - c_j) eps_j and c = u_hold - u_bar tiled (0 here: the model is expanded
about the pretension). The noise is zero-mean and independent across entries, so

    E[J_A] = E|y|^2 = |G du + g|^2 + s^2 sum_j |G_:j|^2 (du_j - c_j)^2,

and the expected cost at horizon T,

    E[J] = lambda_A E[J_A] + lambda_E J_E + lambda_D J_D(T)
         = (linear-qp's objective) + s^2 lambda_A sum_j |G_:j|^2 (du_j - c_j)^2,

is quadratic in the plan: linear-qp's Hessian plus the positive diagonal 2 s^2 lambda_A |G_:j|^2,
still a convex QP under the motor bounds 0 <= u <= u_max. The diagonal prices every command by
how much its own noise spreads the endpoint (|G_:j|^2 grows towards the end of the plan): the
variance term that, as the paper notes, carries the same quadratic control term as its energy
cost. The outer loop over T (Alg. 1) is linear-qp's, on E[J]. J_D is taken at the planned T (the
realised saccade end of a noisy trajectory varies).

The noise level ``s`` is the env's ``motor_noise`` unless given; with ``s = 0`` the policy is
linear-qp exactly (the same code path).
"""

from __future__ import annotations

import clarabel
import numpy as np
import scipy.sparse as sp
from scipy.linalg import cho_factor, cho_solve

from eye_gym.agents.linear_qp import (
    _BOUND_TOL,
    CondensedQP,
    LinearQPPolicy,
    QPSolution,
    qp_settings,
)
from eye_gym.cost import CostParams, duration_cost
from eye_gym.models.linear import LinearModel
from eye_gym.noise import motor_noise_coefficient


def variance_gains(qp: CondensedQP) -> np.ndarray:
    """|G_:j|^2 (6N,): how much a unit variance of command entry j adds to E[J_A]."""
    return np.einsum("ij,ij->j", qp.G, qp.G)


def expected_terms(qp: CondensedQP, du: np.ndarray, g: np.ndarray, e: np.ndarray, c: np.ndarray,
                   s: float) -> tuple[float, float]:
    """(E[J_A], J_E) of plan ``du`` under noise level ``s`` in the linear model.

    Args:
        qp: the condensed problem of the horizon.
        du: (6N,) plan relative to the model's u_bar (rad).
        g: (6W,) accuracy outputs at du = 0 (:meth:`CondensedQP.offsets`).
        e: (6N,) held command before the saccade, (u_hold - u_bar, 0, ...).
        c: (6N,) u_hold - u_bar tiled: the noise signal is du - c.
        s: noise coefficient (dimensionless).
    """
    y = qp.G @ du + g
    d = qp.Dm @ du - e
    v = s * s * (du - c) ** 2
    return float(y @ y + variance_gains(qp) @ v), float(d @ d)


def solve_minvar_horizon(model: LinearModel, qp: CondensedQP, goal_rotvec, u_hold,
                         cost: CostParams, dt_ms: float, u_max: float, s: float,
                         xi0: np.ndarray | None = None,
                         settings: clarabel.DefaultSettings | None = None,
                         goal_mapping: str = "linear") -> QPSolution:
    """The fixed-horizon QP on the expected cost under noise ``s`` (module docstring).

    Returns:
        a :class:`eye_gym.agents.linear_qp.QPSolution` whose J and J_A are the expected values.
    """
    xi0 = np.zeros(6) if xi0 is None else np.asarray(xi0, float)
    N = qp.N
    g = qp.offsets(model, np.asarray(goal_rotvec, float), xi0, goal_mapping)
    e = np.zeros(6 * N)
    e[:6] = np.asarray(u_hold, float) - model.u_bar
    c = np.tile(e[:6], N)
    w = (s * s * qp.lam_A) * variance_gains(qp)
    lb = np.tile(-model.u_bar, N)
    ub = np.tile(u_max - model.u_bar, N)
    DtD = (qp.Dm.T @ qp.Dm).toarray()
    H = 2.0 * (qp.lam_E * DtD + qp.lam_A * qp.G.T @ qp.G) + np.diag(2.0 * w)
    f = 2.0 * (qp.lam_A * qp.G.T @ g - qp.lam_E * (qp.Dm.T @ e) - w * c)
    du = cho_solve(cho_factor(H), -f)
    solver = "cholesky"
    if np.any(du < lb - _BOUND_TOL) or np.any(du > ub + _BOUND_TOL):
        settings = qp_settings() if settings is None else settings
        m = 6 * qp.W
        _, A = qp.lifted()  # same constraints as linear-qp: y = G du + g, bounds on du
        P = sp.block_diag([sp.csc_matrix(2.0 * qp.lam_E * DtD + np.diag(2.0 * w)),
                           2.0 * qp.lam_A * sp.eye(m)])
        q = np.concatenate([-2.0 * qp.lam_E * (qp.Dm.T @ e) - 2.0 * w * c, np.zeros(m)])
        b = np.concatenate([-g, ub, -lb])
        cones = [clarabel.ZeroConeT(m), clarabel.NonnegativeConeT(12 * N)]
        sol = clarabel.DefaultSolver(sp.triu(P, format="csc"), q, A, b, cones,
                                     settings).solve()
        if "Solved" not in str(sol.status):
            raise RuntimeError(f"minvar QP solver failed for T={qp.T}: {sol.status}")
        du = np.clip(np.asarray(sol.x)[:6 * N], lb, ub)
        solver = "clarabel"
    J_A, J_E = expected_terms(qp, du, g, e, c, s)
    J_D = float(duration_cost(qp.T * dt_ms, cost.beta))
    J = cost.lambda_accuracy * J_A + cost.lambda_energy * J_E + cost.lambda_duration * J_D
    U = du.reshape(N, 6) + model.u_bar
    return QPSolution(qp.T, U, qp.predict(du, xi0), J_A, J_E, J_D, float(J), solver)


class MinVarQPPolicy(LinearQPPolicy):
    """linear-qp on the expected cost under signal-dependent motor noise (module docstring).

    Args:
        motor_noise: the noise level planned for (a coefficient >= 0 or a name of
            :data:`eye_gym.noise.MOTOR_NOISE_LEVELS`); None (default) uses the env's
            ``motor_noise`` at each plan.
        kwargs: :class:`eye_gym.agents.linear_qp.LinearQPPolicy`'s arguments.

    ``plan_info["J_pred"]`` is the expected cost of the chosen plan; ``plan_info["motor_noise"]``
    the level planned for.
    """

    name = "minvar-qp"

    def __init__(self, motor_noise: float | str | None = None, **kwargs) -> None:
        super().__init__(**kwargs)
        self.motor_noise = None if motor_noise is None else motor_noise_coefficient(motor_noise)

    def noise_level(self, env) -> float:
        """The noise coefficient s planned for in ``env``'s episode."""
        if self.motor_noise is not None:
            return self.motor_noise
        return float(getattr(env, "motor_noise", 0.0))

    def solve_horizon(self, env, model: LinearModel, T: int, cost: CostParams,
                      xi0: np.ndarray) -> QPSolution:
        s = self.noise_level(env)
        if s == 0.0:
            return super().solve_horizon(env, model, T, cost, xi0)
        if cost.lambda_fixation > 0:
            raise ValueError(f"minvar-qp does not support the fixation-force cost "
                             f"(lambda_fixation = {cost.lambda_fixation}); use linear-qp or "
                             f"plant-sqp, or a cost with lambda_fixation = 0")
        qp = self.qp_for(model, T, cost, env.goal_rotvec)
        return solve_minvar_horizon(model, qp, env.goal_rotvec, env.u_hold, cost,
                                    float(env.control_dt_ms), env.u_max, s, xi0, self._settings,
                                    self.goal_mapping)

    def plan(self, env) -> np.ndarray:
        U = super().plan(env)
        self.plan_info["motor_noise"] = self.noise_level(env)
        return U
