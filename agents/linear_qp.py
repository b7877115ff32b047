"""The paper's linear optimal controller (Section VI-A, Alg. 1): linear model + QP per duration.

For a fixed planning horizon T (samples of the control period) the inner problem is

    min_u  lambda_A J_A + lambda_E J_E     s.t.  xi_{k+1} = Ad xi_k + Bd (u_k - u_bar) + cd,
                                                0 <= u_k <= u_max,   k = 0 .. T+W-1,

with exactly :mod:`eye_gym.cost`'s definitions: J_A sums |x_G - x_n|^2 over samples
n = T+1 .. T+W (x = (r, omega_scale * omega), sample n = state after command n-1) and J_E sums
|u_k - u_{k-1}|^2 over k = 0 .. T+W-1 with u_{-1} = u_hold. The linear model
(:mod:`eye_gym.models.linear`) lives in local coordinates xi = (eta, delta omega) about the start
orientation; the accuracy term needs the rotation vector r, mapped linearly,
r ~ r_bar + dr/deta eta (at primary position r ~ eta / 2). lambda_D J_D(T) is a constant of the
inner problem.

The dynamics are condensed (xi_n = Phi_n du + const_n, du = u - u_bar), which leaves a dense QP in
6 (T + W) variables (at most 450 at 3 ms). It is solved exactly: first the unconstrained optimum
by a cached Woodbury factorisation (the Hessian does not depend on the goal:
:class:`CondensedQP`); if that violates a motor bound, Clarabel solves the bounded problem
(interior point, with the 6W accuracy outputs lifted into extra variables so that its matrices
stay sparse).

Outer loop (Alg. 1): d = 10 horizons T_i = i T_max / d (i = 1..d), pick the smallest predicted
total J; with ``refine=True`` (default) an integer golden-section search then refines T between
the grid neighbours of that minimum (unimodality assumed there). The plan u_{0:T+W-1} is played
open loop; the env then holds its last command. Every new start (continuous sequences) is
re-linearised at ``env.start_state`` with the env's re-solved pretension ``env.u_hold``;
linearisations are cached by orientation.
"""

from __future__ import annotations

from dataclasses import dataclass

import clarabel
import numpy as np
import scipy.sparse as sp
from scipy.linalg import cho_factor, cho_solve

from eye_gym import rotations as rot
from eye_gym.agents.base import OpenLoopPolicy, played_plant
from eye_gym.cost import CostParams, duration_cost, episode_cost, gaze_jacobian
from eye_gym.models.linear import LinearModel, linearize

_BOUND_TOL = 1e-10
_MAX_MODELS = 64
_MAX_QPS = 128


def qp_settings() -> clarabel.DefaultSettings:
    """Clarabel settings: quiet, tolerances tightened to 1e-10 (a small, well-scaled QP)."""
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = 1e-10
    return st


@dataclass(frozen=True)
class QPSolution:
    """Solution of the fixed-horizon QP. ``commands`` (T+W, 6) rad; predicted (linear-model)
    raw terms ``J_A``, ``J_E``, ``J_D`` (and ``J_F``, the linearised fixation cost, 0 without
    it) and weighted total ``J``; ``xi`` (T+W, 6) predicted local states; ``solver``
    "woodbury" (bounds inactive: exact unconstrained optimum) or "clarabel"."""

    T: int
    commands: np.ndarray
    xi: np.ndarray
    J_A: float
    J_E: float
    J_D: float
    J: float
    solver: str
    J_F: float = 0.0


class CondensedQP:
    """Goal-independent matrices of the QP for one linear model, horizon T and cost weights.

    Objective (du = u - u_bar stacked, 6N): lam_A |G du + g|^2 + lam_E |Dm du - e|^2, with G
    the 6W accuracy outputs, g their value at du = 0 (goal, free response) and e = (u_hold -
    u_bar, 0, ...) the held command before the saccade.

    With ``lambda_fixation`` > 0, G gains fixation outputs below the accuracy ones: 6W rows of
    the linearised tensions of the window samples, f_n ~ f_bar + F_eta eta_n + f_u * du_{n-1}
    (:func:`eye_gym.models.linear.tension_jacobian` at the start), less f_0, and (with
    ``fixation_torque_weight`` w_tau > 0) 3W rows of the linearised elastic torque, tau_n ~
    tau_bar + K_eta eta_n + K_u du_{n-1} (:func:`eye_gym.models.linear.torque_jacobians`),
    times sqrt(w_tau); all scaled by sqrt(lambda_F / lambda_A), so that lam_A |.|^2 of those
    rows is lambda_F J_F of the model. The QP keeps its form (a larger G); ``n_acc`` = 6W marks
    where the accuracy rows end."""

    def __init__(self, model: LinearModel, T: int, cost: CostParams,
                 goal_rotvec=None) -> None:
        if T < 1:
            raise ValueError(f"horizon T must be >= 1 sample, got {T}")
        if cost.lambda_fixation > 0 and not cost.lambda_accuracy > 0:
            raise ValueError(f"linear-qp prices the fixation cost through the accuracy outputs: "
                             f"lambda_fixation = {cost.lambda_fixation} needs lambda_accuracy > "
                             f"0, got {cost.lambda_accuracy}")
        if cost.lambda_fixation > 0 and (model.tension_eta is None or (
                cost.fixation_torque_weight > 0 and model.torque_eta is None)):
            raise ValueError("linear-qp with lambda_fixation > 0 needs a LinearModel with its "
                             "tension and torque models (eye_gym.models.linear.linearize builds "
                             "them)")
        W = cost.window
        N = T + W
        self.T, self.W, self.N = T, W, N
        self.lam_A, self.lam_E = cost.lambda_accuracy, cost.lambda_energy
        Ad, Bd = model.Ad, model.Bd
        # powers: AB[j] = Ad^j Bd, Apow[j] = Ad^j, csum[j] = sum_{i<j} Ad^i cd
        AB = np.empty((N, 6, 6))
        Apow = np.empty((N + 1, 6, 6))
        csum = np.zeros((N + 1, 6))
        Apow[0] = np.eye(6)
        for j in range(N):
            AB[j] = Apow[j] @ Bd
            Apow[j + 1] = Ad @ Apow[j]
            csum[j + 1] = csum[j] + Apow[j] @ model.cd
        # output y = M xi + m0, M = blockdiag(dr/deta, omega_scale I)
        M = np.zeros((6, 6))
        M[:3, :3] = model.dr_deta
        M[3:, 3:] = cost.omega_scale * np.eye(3)
        self.torsion_weight = cost.torsion_weight
        self.accuracy = cost.accuracy
        self.goal_yz: tuple[float, float] | None = None
        if cost.accuracy == "gaze":
            # line of sight: |g - t|^2 / 4 ~ |J_g (r - r_G)|^2 / 4 about the goal (g(r_G) = t),
            # J_g = d g / d r at r_G: rank 2, blind to torsion about the goal's line of sight
            if goal_rotvec is None:
                raise ValueError("CondensedQP: the 'gaze' accuracy is linearised about the "
                                 "goal: goal_rotvec is needed")
            g = np.asarray(goal_rotvec, float).ravel()
            self.goal_yz = (float(g[-2]), float(g[-1]))
            self.gaze_rows = 0.5 * gaze_jacobian((0.0, *self.goal_yz))
            M[:3, :3] = self.gaze_rows @ model.dr_deta
        elif cost.torsion_weight != 1.0:  # the r_x error weighted (the "rotvec-2d" preset: 0)
            M[0] *= np.sqrt(cost.torsion_weight)
        Phi = np.zeros((W, 6, 6 * N))  # xi_n = Phi[n - T - 1] du + Apow[n] xi0 + csum[n]
        for i, n in enumerate(range(T + 1, N + 1)):
            for k in range(n):
                Phi[i, :, 6 * k:6 * k + 6] = AB[n - 1 - k]
        self.G = np.einsum("ab,wbj->waj", M, Phi).reshape(6 * W, 6 * N)
        self.n_acc = 6 * W
        self.fix_scale = 0.0  # sqrt(lambda_F / lambda_A) of the fixation rows (0: none)
        self.torque_scale = 0.0  # sqrt(w_tau) of the hold-torque rows (1/m; 0: none)
        if cost.lambda_fixation > 0:
            self.fix_scale = float(np.sqrt(cost.lambda_fixation / cost.lambda_accuracy))
            self.fixation_tension = cost.fixation_tension
            Gf = np.einsum("ab,wbj->waj", model.tension_eta, Phi[:, :3])  # F_eta eta_n
            for i, n in enumerate(range(T + 1, N + 1)):  # f_u du_{n-1}
                Gf[i, :, 6 * (n - 1):6 * n] += np.diag(model.tension_u)
            self.G = np.vstack([self.G, self.fix_scale * Gf.reshape(6 * W, 6 * N)])
            self.torque_scale = float(np.sqrt(cost.fixation_torque_weight))  # 1/m (0: none)
            if self.torque_scale > 0:  # the hold part: K_eta eta_n + K_u du_{n-1}
                Gt = np.einsum("ab,wbj->waj", model.torque_eta, Phi[:, :3])
                for i, n in enumerate(range(T + 1, N + 1)):
                    Gt[i, :, 6 * (n - 1):6 * n] += model.torque_u
                self.G = np.vstack([self.G, (self.fix_scale * self.torque_scale)
                                    * Gt.reshape(3 * W, 6 * N)])
        self.M = M
        self.Apow_out = Apow[T + 1:N + 1]
        self.csum_out = csum[T + 1:N + 1]
        self.AB, self.Apow, self.csum = AB, Apow, csum
        # energy: (Dm du)_k = du_k - du_{k-1}
        self.Dm = sp.eye(6 * N, format="csc") - sp.eye(6 * N, k=-6, format="csc")
        # Hessian H = 2 lam_E Dm^T Dm + U U^T, U = sqrt(2 lam_A) G^T (rank 6W). Dm is unit
        # lower bidiagonal, so (Dm^T Dm)^-1 is two cumulative sums; Woodbury then needs only a
        # 6W x 6W factorisation: no dense 6N x 6N algebra (fast and BLAS-thread free).
        self._U = np.sqrt(2.0 * self.lam_A) * self.G.T
        self._Z = None
        if self.lam_E > 0:
            self._Z = self._h0_solve(self._U)
            self._cho_C = cho_factor(np.eye(self.G.shape[0]) + self._U.T @ self._Z)
        self._lift = None

    def _h0_solve(self, b: np.ndarray) -> np.ndarray:
        """(2 lam_E Dm^T Dm)^-1 b for b (6N,) or (6N, k)."""
        X = b.reshape(self.N, 6, -1)
        X = np.cumsum(X[::-1], axis=0)[::-1]  # Dm^T y = b: suffix sums
        X = np.cumsum(X, axis=0)  # Dm x = y: prefix sums
        return (X / (2.0 * self.lam_E)).reshape(b.shape)

    def solve_unconstrained(self, f: np.ndarray) -> np.ndarray | None:
        """argmin of 1/2 du^T H du + f^T du (None when lam_E = 0: H may be singular)."""
        if self._Z is None:
            return None
        y = self._h0_solve(-f)
        return y - self._Z @ cho_solve(self._cho_C, self._U.T @ y)

    def lifted(self):
        """Sparse (P, A) of the bounded QP for Clarabel, variables (du, y), y = G du + g."""
        if self._lift is None:
            m = self.G.shape[0]
            nb = 6 * self.N
            P = sp.block_diag([2.0 * self.lam_E * (self.Dm.T @ self.Dm),
                               2.0 * self.lam_A * sp.eye(m)])
            A_eq = sp.hstack([sp.csc_matrix(self.G), -sp.eye(m)])
            A_bd = sp.hstack([sp.vstack([sp.eye(nb), -sp.eye(nb)]), sp.csc_matrix((2 * nb, m))])
            self._lift = (sp.triu(P, format="csc"), sp.vstack([A_eq, A_bd], format="csc"))
        return self._lift

    def offsets(self, model: LinearModel, goal_rotvec: np.ndarray, xi0: np.ndarray,
                goal_mapping: str = "linear") -> np.ndarray:
        """g (6W,): the outputs' value at du = 0.

        ``"linear"``: r ~ r_bar + dr/deta eta against the goal's r (the cost's J_A under the
        linear r map). ``"local"``: the goal is first mapped exactly into local coordinates,
        eta_G = log(R_bar^T R_G), and the error is dr/deta (eta - eta_G): the same near R_bar,
        but free of the map's curvature error (tan(rho/2) vs rho/2: 0.9 deg at 33 deg)."""
        r_goal = np.array([0.0, goal_rotvec[1], goal_rotvec[2]])
        m0 = np.zeros(6)
        if goal_mapping == "linear":
            m0[:3] = model.r_bar - r_goal
        elif goal_mapping == "local":
            eta_goal = model.local_state(rot.rotvec_to_quat(r_goal))[:3]
            m0[:3] = -model.dr_deta @ eta_goal
        else:
            raise ValueError(f"goal_mapping must be 'linear' or 'local', got {goal_mapping!r}")
        if self.accuracy == "gaze":
            if (float(goal_rotvec[-2]), float(goal_rotvec[-1])) != self.goal_yz:
                raise ValueError(f"CondensedQP: this QP's gaze term is linearised about the goal "
                                 f"{self.goal_yz}, got goal {tuple(goal_rotvec[-2:])}")
            m0[:3] = self.gaze_rows @ m0[:3]
        elif self.torsion_weight != 1.0:
            m0[0] *= np.sqrt(self.torsion_weight)
        free = np.einsum("wij,j->wi", self.Apow_out, xi0) + self.csum_out
        g = (free @ self.M.T + m0).ravel()
        if self.fix_scale > 0:  # tensions of the free response, less f_0
            f_free = free[:, :3] @ model.tension_eta.T + model.tension_bar - self.fixation_tension
            g = np.concatenate([g, self.fix_scale * f_free.ravel()])
            if self.torque_scale > 0:  # elastic torque of the free response
                t_free = free[:, :3] @ model.torque_eta.T + model.torque_bar
                g = np.concatenate([g, self.fix_scale * self.torque_scale * t_free.ravel()])
        return g

    def predict(self, du: np.ndarray, xi0: np.ndarray) -> np.ndarray:
        """Predicted local states (N, 6) after each command."""
        D = du.reshape(self.N, 6)
        out = np.empty((self.N, 6))
        xi = xi0.copy()
        for k in range(self.N):
            xi = self.Apow[1] @ xi + self.AB[0] @ D[k] + self.csum[1]
            out[k] = xi
        return out


def solve_fixed_horizon(model: LinearModel, qp: CondensedQP, goal_rotvec, u_hold, cost: CostParams,
                        dt_ms: float, u_max: float, xi0: np.ndarray | None = None,
                        settings: clarabel.DefaultSettings | None = None,
                        goal_mapping: str = "linear") -> QPSolution:
    """Solve the QP of horizon ``qp.T`` for one goal (rotation vector, its x part ignored)."""
    xi0 = np.zeros(6) if xi0 is None else np.asarray(xi0, float)
    N = qp.N
    g = qp.offsets(model, np.asarray(goal_rotvec, float), xi0, goal_mapping)
    e = np.zeros(6 * N)
    e[:6] = np.asarray(u_hold, float) - model.u_bar  # du_{-1}
    f = 2.0 * (qp.lam_A * qp.G.T @ g - qp.lam_E * (qp.Dm.T @ e))
    lb = np.tile(-model.u_bar, N)
    ub = np.tile(u_max - model.u_bar, N)
    du = qp.solve_unconstrained(f)
    solver = "woodbury"
    if du is None or np.any(du < lb - _BOUND_TOL) or np.any(du > ub + _BOUND_TOL):
        settings = qp_settings() if settings is None else settings
        m = qp.G.shape[0]  # accuracy (and fixation) outputs
        P, A = qp.lifted()
        # lifted: lam_A |y|^2 with y = G du + g (equality rows), energy on du as before
        q = np.concatenate([-2.0 * qp.lam_E * (qp.Dm.T @ e), np.zeros(m)])
        b = np.concatenate([-g, ub, -lb])
        cones = [clarabel.ZeroConeT(m), clarabel.NonnegativeConeT(12 * N)]
        sol = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
        if str(sol.status) not in ("Solved", "AlmostSolved", "SolverStatus.Solved",
                                   "SolverStatus.AlmostSolved"):
            raise RuntimeError(f"QP solver failed for T={qp.T}: {sol.status}")
        du = np.clip(np.asarray(sol.x)[:6 * N], lb, ub)
        solver = "clarabel"
    y = qp.G @ du + g
    J_F = 0.0
    if qp.fix_scale > 0:
        yf = y[qp.n_acc:] / qp.fix_scale
        J_F = float(yf @ yf)
        y = y[:qp.n_acc]
    J_A = float(y @ y)
    de = qp.Dm @ du - e
    J_E = float(de @ de)
    J_D = float(duration_cost(qp.T * dt_ms, cost.beta))
    J = cost.lambda_accuracy * J_A + cost.lambda_energy * J_E + cost.lambda_duration * J_D
    if qp.fix_scale > 0:
        J = J + cost.lambda_fixation * J_F
    U = (du.reshape(N, 6) + model.u_bar)
    return QPSolution(qp.T, U, qp.predict(du, xi0), J_A, J_E, J_D, float(J), solver, J_F)


def _golden_integer(f, lo: int, hi: int, known: dict[int, float]) -> int:
    """Integer golden-section search for the minimum of a unimodal f on [lo, hi]."""
    phi = (np.sqrt(5.0) - 1.0) / 2.0

    def val(t: int) -> float:
        if t not in known:
            known[t] = f(t)
        return known[t]

    a, b = lo, hi
    while b - a > 2:
        c = int(round(b - phi * (b - a)))
        d = int(round(a + phi * (b - a)))
        if c == d:
            d = c + 1
        if val(c) <= val(d):
            b = d
        else:
            a = c
    return min(range(a, b + 1), key=val)


class LinearQPPolicy(OpenLoopPolicy):
    """The linear-QP reference controller (module docstring).

    Args:
        n_durations: d, the number of horizons of the outer grid (paper: 10).
        refine: integer golden-section refinement of T around the grid minimum.
        method: Jacobian method of the linearisation ("analytic" or "fd").
        evaluate_on_plant: also play every candidate plan on the env's true plant and store its
            cost (for Fig. 7 bottom); it never influences the choice of T.
        cost: cost weights for planning; ``None`` uses ``env.cost``.
        goal_mapping: how the accuracy error is linearised (:meth:`CondensedQP.offsets`):
            ``"linear"`` (default, r ~ r_bar + dr/deta eta) or ``"local"``.

    After ``reset``, ``plan_info`` holds ``T`` (chosen horizon, samples), ``T_ms``,
    ``per_T`` (list of dicts: T, T_ms, grid, predicted J and partials, and with
    ``evaluate_on_plant`` the true-plant partials at that horizon and with the 10% rule), and
    the chosen plan's predicted states.
    """

    name = "linear-qp"

    def __init__(self, n_durations: int = 10, refine: bool = True, method: str = "analytic",
                 evaluate_on_plant: bool = False, cost: CostParams | None = None,
                 goal_mapping: str = "linear") -> None:
        super().__init__()
        if int(n_durations) < 1:
            raise ValueError(f"n_durations must be >= 1, got {n_durations}")
        self.n_durations = int(n_durations)
        self.refine = bool(refine)
        self.method = method
        self.evaluate_on_plant = bool(evaluate_on_plant)
        self.cost = cost
        if goal_mapping not in ("linear", "local"):
            raise ValueError(f"goal_mapping must be 'linear' or 'local', got {goal_mapping!r}")
        self.goal_mapping = goal_mapping
        self._models: dict = {}
        self._qps: dict = {}
        self._settings = qp_settings()

    # -- caches -------------------------------------------------------------------------------
    def model_for(self, env) -> LinearModel:
        """The linearisation at the env's start (cached by orientation, pretension, period)."""
        q = np.asarray(env.start_state.quat, float)
        u_hold = np.asarray(env.u_hold, float)
        key = (np.round(q, 12).tobytes(), np.round(u_hold, 12).tobytes(),
               float(env.control_dt_ms), env.plant.params.digest())
        if key not in self._models:
            if len(self._models) >= _MAX_MODELS:  # continuous sequences: every start is new
                self._models.pop(next(iter(self._models)))
            self._models[key] = linearize(env.plant, q, u_bar=u_hold, dt_ms=env.control_dt_ms,
                                          method=self.method)
        return self._models[key]

    def qp_for(self, model: LinearModel, T: int, cost: CostParams,
               goal_rotvec=None) -> CondensedQP:
        """The cached :class:`CondensedQP`; the ``"gaze"`` accuracy's is per goal (it is
        linearised there), the others' are goal-independent."""
        goal = None
        if cost.accuracy == "gaze":
            goal = tuple(float(v) for v in np.asarray(goal_rotvec, float).ravel()[-2:])
        key = (model.A.tobytes(), model.B.tobytes(), model.cd.tobytes(), model.dr_deta.tobytes(),
               model.dt_s, T, cost,  # CostParams is frozen and hashable: every field counts
               goal,
               None if model.tension_eta is None else model.tension_eta.tobytes(),
               None if model.torque_eta is None else model.torque_eta.tobytes())
        if key not in self._qps:
            if len(self._qps) >= _MAX_QPS:  # about 0.4 MB each at T = T_max
                self._qps.pop(next(iter(self._qps)))
            self._qps[key] = CondensedQP(model, T, cost, goal_rotvec)
        return self._qps[key]

    # -- planning -----------------------------------------------------------------------------
    def grid(self, cost: CostParams, dt_ms: float) -> list[int]:
        """The outer grid T_i = i T_max / d, i = 1..d, in samples (rounded, distinct)."""
        t_max = cost.t_max_steps(dt_ms)
        g = sorted({max(1, int(round(t_max * (i + 1) / self.n_durations)))
                    for i in range(self.n_durations)})
        return g

    def _play(self, env, U: np.ndarray, cost: CostParams, T: int) -> dict:
        """Cost of plan U on the true plant (the env's, also when planning on a model): at
        horizon T and by the env's 10% rule."""
        plant = played_plant(env)
        t_max = cost.t_max_steps(env.control_dt_ms)
        n = max(len(U), t_max + cost.window)
        Ufull = np.vstack([U, np.tile(U[-1], (n - len(U), 1))])
        traj = plant.rollout(np.repeat(Ufull, env.n_ms, axis=0),
                                 env.start_state.to_vector())
        idx = np.arange(env.n_ms - 1, n * env.n_ms, env.n_ms)
        r, w, f = traj.rotvec[idx], traj.omega[idx], traj.tension[idx]
        tau = plant.elastic_torques(traj.quat[idx], Ufull) if cost.lambda_fixation > 0 \
            else None
        at_T = episode_cost(r, w, Ufull, env.u_hold, env.goal_rotvec, env.control_dt_ms, cost,
                            T=T, tension=f, torque=tau)
        rule = episode_cost(r, w, Ufull, env.u_hold, env.goal_rotvec, env.control_dt_ms, cost,
                            tension=f, torque=tau)
        return {"plant_J": at_T.J, "plant_J_A": at_T.J_accuracy, "plant_J_E": at_T.J_energy,
                "plant_J_D": at_T.J_duration, "rule_J": rule.J, "rule_T": rule.T,
                "rule_T_ms": rule.T_ms}

    def solve_horizon(self, env, model: LinearModel, T: int, cost: CostParams,
                      xi0: np.ndarray) -> QPSolution:
        """The fixed-horizon problem of horizon ``T`` for the env's current goal; its ``J`` is
        what the outer loop minimises over T (a hook: :mod:`eye_gym.agents.minvar_qp` overrides
        it)."""
        return solve_fixed_horizon(model, self.qp_for(model, T, cost, env.goal_rotvec),
                                   env.goal_rotvec, env.u_hold, cost, float(env.control_dt_ms),
                                   env.u_max, xi0, self._settings, self.goal_mapping)

    def plan(self, env) -> np.ndarray:
        cost = env.cost if self.cost is None else self.cost
        dt_ms = float(env.control_dt_ms)
        model = self.model_for(env)
        xi0 = model.local_state(env.start_state.quat, env.start_state.omega)
        sols: dict[int, QPSolution] = {}

        def total(T: int) -> float:
            if T not in sols:
                sols[T] = self.solve_horizon(env, model, T, cost, xi0)
            return sols[T].J

        grid = self.grid(cost, dt_ms)
        vals = [total(T) for T in grid]
        i = int(np.argmin(vals))
        best = grid[i]
        if self.refine and len(grid) > 1:
            lo = grid[i - 1] + 1 if i > 0 else 1
            hi = grid[i + 1] - 1 if i + 1 < len(grid) else grid[i]
            known = {T: sols[T].J for T in sols}
            best = _golden_integer(total, lo, hi, known)
            if total(best) > sols[grid[i]].J:
                best = grid[i]
        per_T = []
        gset = set(grid)
        for T in sorted(sols):
            s = sols[T]
            row = {"T": T, "T_ms": T * dt_ms, "grid": T in gset, "J": s.J,
                   "J_A": s.J_A, "J_E": s.J_E, "J_D": s.J_D,
                   "wJ_A": cost.lambda_accuracy * s.J_A, "wJ_E": cost.lambda_energy * s.J_E,
                   "wJ_D": cost.lambda_duration * s.J_D, "solver": s.solver}
            if cost.lambda_fixation > 0:
                row.update(J_F=s.J_F, wJ_F=cost.lambda_fixation * s.J_F)
            if self.evaluate_on_plant:
                row.update(self._play(env, s.commands, cost, T))
            per_T.append(row)
        chosen = sols[best]
        self.plan_info = {
            "T": best, "T_ms": best * dt_ms, "J_pred": chosen.J, "per_T": per_T,
            "xi_pred": chosen.xi, "rotvec_pred": model.rotvec_linear(chosen.xi[:, :3]),
            "n_qp": len(sols), "solvers": sorted({s.solver for s in sols.values()})}
        return chosen.commands
