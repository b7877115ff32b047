"""``narx-sqp``: the paper's nonlinear controller (Sections V-B and VI-B, Algs. 1-2).

For each of d = 10 planning durations T (21 .. 210 ms) the commands are a normalised Gaussian
basis ``U = (M Phi)^T`` (:mod:`eye_gym.agents.sqp_common`) and SciPy SLSQP minimises the paper's
cost (:mod:`eye_gym.cost`, with T fixed to the planning value: J_A on the W samples after T, J_E
over the T + W commands, J_D(T) a constant) through a free-running rollout of the NARX model
(:mod:`eye_gym.models.narx`), with bounds 0 <= M <= u_max, u_max = min(env.u_max, the NARX's
training range 3 rad). The duration with the lowest planned cost wins; the env then re-measures T
on the true plant.

Gradients are exact: the default backend is a compiled (numba) forward pass with its hand-written
adjoint (reverse mode) over the rollout and the cost; ``backend="torch"`` gets the same gradient
from torch autograd (a test asserts that the two agree to 1e-9). The compiled backend exists for
speed: a torch rollout over 75 samples costs ~10 ms per evaluation, the compiled one ~0.1 ms.

Pretension (the paper's advantage of this method): the NARX needs no equilibrium command at each
start. The policy takes the pretension once, at its first start, as the command held before it
(``u_{-1}``). In a continuous sequence (the env's start equals where the previous episode ended)
``u_{-1}`` is the last command the policy played and the NARX is rolled from the actual state
history that the policy recorded from its observations (the last state is the env's start state).
"""

from __future__ import annotations

import time

import numpy as np

from eye_gym import rotations as rot
from eye_gym._jit import njit
from eye_gym.agents.base import OpenLoopPolicy, played_plant
from eye_gym.agents.sqp_common import (
    C_BASIS,
    duration_cost_const,
    duration_grid,
    gaussian_basis,
    n_basis,
    resample_commands,
    solve_inner,
    true_cost,
)
from eye_gym.cost import (
    ACC_GAZE,
    C_ACC,
    C_LA,
    C_LE,
    C_OS,
    C_TW,
    C_W,
    CostParams,
    gaze_error_grad,
    window_accuracy,
)
from eye_gym.envs.layout import OMEGA_OBS_SCALE  # obs = 0.05 * rad/s


class NarxArrays:
    """A NARX's weights and scalers as float64 arrays for the compiled kernel."""

    def __init__(self, model) -> None:
        sd = {k: v.detach().cpu().double().numpy() for k, v in model.state_dict().items()}
        self.W1 = np.ascontiguousarray(sd["hidden.weight"])
        self.b1 = np.ascontiguousarray(sd["hidden.bias"])
        self.W2 = np.ascontiguousarray(sd["out.weight"])
        self.b2 = np.ascontiguousarray(sd["out.bias"])
        self.xm, self.xs = sd["x_mean"], sd["x_std"]
        self.um, self.us = sd["u_mean"], sd["u_std"]
        self.dm, self.ds = sd["dx_mean"], sd["dx_std"]
        self.n_x, self.n_u = model.n_x, model.n_u

    def args(self):
        return (self.W1, self.b1, self.W2, self.b2, self.xm, self.xs, self.um, self.us, self.dm,
                self.ds, self.n_x, self.n_u)


@njit(cache=True)
def narx_cost_grad(W1, b1, W2, b2, xm, xs, um, us, dm, ds, n_x, n_u, xhist0, uprev, U, gy, gz,
                   T, C, want_grad):
    """Fixed-T cost of a NARX rollout and its exact gradient w.r.t. the commands.

    xhist0 (n_x+1, 6): x_{-n_x..0}; uprev (n_u, 6): u_{-n_u..-1}; U (K, 6): u_0..u_{K-1};
    C: the packed cost (:meth:`eye_gym.cost.CostParams.kernel_array`).
    Returns (J_A, J_E, states X (K+n_x+1, 6), dJ/dU (K, 6)) with
    J_A = sum_{n=T+1..T+W} of :func:`eye_gym.cost.window_accuracy` (the cost's accuracy mode and
    torsion weight; the NARX state is x = (r, omega)),
    J_E = sum_{k=0..K-1} |u_k - u_{k-1}|^2; the gradient is of lam_a J_A + lam_e J_E.
    """
    W = int(C[C_W])
    lam_a, lam_e, omega_scale, tw = C[C_LA], C[C_LE], C[C_OS], C[C_TW]
    gaze = C[C_ACC] == ACC_GAZE
    K = U.shape[0]
    nh = W1.shape[0]
    nin = W1.shape[1]
    X = np.zeros((K + n_x + 1, 6))
    X[:n_x + 1] = xhist0
    Ua = np.zeros((K + n_u, 6))
    Ua[:n_u] = uprev
    Ua[n_u:] = U
    Z = np.zeros((K, nin))
    Hs = np.zeros((K, nh))
    for k in range(K):
        # inputs x_{k-n_x..k} = X[k .. k+n_x], u_{k-n_u..k} = Ua[k .. k+n_u]
        p = 0
        for j in range(n_x + 1):
            for c in range(6):
                Z[k, p] = (X[k + j, c] - xm[c]) / xs[c]
                p += 1
        for j in range(n_u + 1):
            for c in range(6):
                Z[k, p] = (Ua[k + j, c] - um[c]) / us[c]
                p += 1
        for i in range(nh):
            a = b1[i]
            for q in range(nin):
                a += W1[i, q] * Z[k, q]
            Hs[k, i] = 1.0 / (1.0 + np.exp(-a))
        for c in range(6):
            o = b2[c]
            for i in range(nh):
                o += W2[c, i] * Hs[k, i]
            X[k + n_x + 1, c] = X[k + n_x, c] + dm[c] + ds[c] * o
    s2 = omega_scale * omega_scale
    JA = 0.0
    LX = np.zeros((K + n_x + 1, 6))
    for n in range(T + 1, min(T + W, K) + 1):
        r = X[n + n_x]
        JA += window_accuracy(r[0], r[1], r[2], r[3], r[4], r[5], gy, gz, C)
        if want_grad:
            if gaze:
                d0, d1, d2 = gaze_error_grad(r[0], r[1], r[2], gy, gz)
                LX[n + n_x, 0] = lam_a * d0
                LX[n + n_x, 1] = lam_a * d1
                LX[n + n_x, 2] = lam_a * d2
            else:
                LX[n + n_x, 0] = 2.0 * lam_a * tw * r[0]
                LX[n + n_x, 1] = 2.0 * lam_a * (r[1] - gy)
                LX[n + n_x, 2] = 2.0 * lam_a * (r[2] - gz)
            for c in range(3):
                LX[n + n_x, 3 + c] = 2.0 * lam_a * s2 * r[3 + c]
    JE = 0.0
    for k in range(K):
        for c in range(6):
            d = Ua[k + n_u, c] - Ua[k + n_u - 1, c] if (k > 0 or n_u > 0) else 0.0
            JE += d * d
    G = np.zeros((K, 6))
    if not want_grad:
        return JA, JE, X, G
    LU = np.zeros((K + n_u, 6))
    do = np.zeros(6)
    da = np.zeros(nh)
    for k in range(K - 1, -1, -1):
        lam = LX[k + n_x + 1]
        for c in range(6):
            do[c] = ds[c] * lam[c]
            LX[k + n_x, c] += lam[c]  # identity skip x_{k+1} = x_k + ...
        for i in range(nh):
            dh = 0.0
            for c in range(6):
                dh += W2[c, i] * do[c]
            h = Hs[k, i]
            da[i] = dh * h * (1.0 - h)
        p = 0
        for j in range(n_x + 1):
            for c in range(6):
                dz = 0.0
                for i in range(nh):
                    dz += W1[i, p] * da[i]
                LX[k + j, c] += dz / xs[c]
                p += 1
        for j in range(n_u + 1):
            for c in range(6):
                dz = 0.0
                for i in range(nh):
                    dz += W1[i, p] * da[i]
                LU[k + j, c] += dz / us[c]
                p += 1
    for k in range(K):
        for c in range(6):
            g = LU[k + n_u, c]
            prev = Ua[k + n_u - 1, c] if (k > 0 or n_u > 0) else Ua[k + n_u, c]
            g += 2.0 * lam_e * (Ua[k + n_u, c] - prev)
            if k + 1 < K:
                g -= 2.0 * lam_e * (Ua[k + n_u + 1, c] - Ua[k + n_u, c])
            G[k, c] = g
    return JA, JE, X, G


def narx_cost_torch(model, xhist0, uprev, U, goal_yz, T: int, cost: CostParams, dt_ms: float):
    """The same fixed-T cost through the torch model (differentiable; float64 tensors).

    Returns (J, J_A, J_E, X) with X the predicted x_1..x_K.
    """
    import torch

    X = model.rollout(xhist0[None], uprev[None], U[None])[0]
    W = cost.window
    gy, gz = float(goal_yz[0]), float(goal_yz[1])
    Xw = X[T:T + W]
    if cost.accuracy == "gaze":  # sin^2(delta / 2) = |g - t|^2 / 4 (eye_gym.cost.gaze_error)
        def gaze(r):
            rx, ry, rz = r[..., 0], r[..., 1], r[..., 2]
            n2 = 1.0 + rx * rx + ry * ry + rz * rz
            return torch.stack([1.0 + rx * rx - ry * ry - rz * rz, 2.0 * (rx * ry + rz),
                                2.0 * (rx * rz - ry)], -1) / n2[..., None]
        t = gaze(torch.tensor([0.0, gy, gz], dtype=X.dtype))
        pos = 0.25 * torch.sum((gaze(Xw[:, :3]) - t) ** 2)
    else:
        w = torch.tensor([cost.torsion_weight, 1.0, 1.0], dtype=X.dtype)
        pos = torch.sum(w * (Xw[:, :3] - torch.tensor([0.0, gy, gz], dtype=X.dtype)) ** 2)
    JA = pos + cost.omega_scale ** 2 * torch.sum(Xw[:, 3:] ** 2)
    Uall = torch.cat([uprev[-1:], U], dim=0)
    JE = torch.sum((Uall[1:] - Uall[:-1]) ** 2)
    J = cost.lambda_accuracy * JA + cost.lambda_energy * JE + duration_cost_const(cost, T, dt_ms)
    return J, JA, JE, X


class NarxPlanner:
    """The inner and outer optimisation of Alg. 1 on a NARX model (no env needed)."""

    def __init__(self, model, cost: CostParams, dt_ms: float = 3.0, u_max: float = 3.0,
                 backend: str = "numba") -> None:
        if backend not in ("numba", "torch"):
            raise ValueError(f"backend must be 'numba' or 'torch', got {backend!r}")
        self.model = model
        self.arr = NarxArrays(model)
        self.cost = cost
        self.dt_ms = float(dt_ms)
        self.C = cost.kernel_array(self.dt_ms)  # the cost as the compiled kernel takes it
        self.u_max = float(u_max)
        self.backend = backend
        self._torch64 = None

    def _torch_model(self):
        if self._torch64 is None:
            from eye_gym.models.narx import NarxNet

            m = NarxNet(self.model.n_hidden, self.model.n_x, self.model.n_u).double()
            m.load_state_dict({k: v.double() for k, v in self.model.state_dict().items()})
            self._torch64 = m
        return self._torch64

    def fun_grad(self, xhist0: np.ndarray, uprev: np.ndarray, goal_yz, T: int):
        """A closure U (K, 6) -> (J, dJ/dU) for the fixed-T problem."""
        c = self.cost
        gy, gz = float(goal_yz[0]), float(goal_yz[1])
        const = duration_cost_const(c, T, self.dt_ms)
        if self.backend == "numba":
            args = self.arr.args()

            def fg(U):
                JA, JE, _, G = narx_cost_grad(*args, xhist0, uprev, np.ascontiguousarray(U), gy,
                                              gz, T, self.C, True)
                return c.lambda_accuracy * JA + c.lambda_energy * JE + const, G
            return fg
        import torch

        m = self._torch_model()
        xh = torch.as_tensor(xhist0, dtype=torch.float64)
        up = torch.as_tensor(uprev, dtype=torch.float64)

        def fg_t(U):
            Ut = torch.tensor(U, dtype=torch.float64, requires_grad=True)
            J, *_ = narx_cost_torch(m, xh, up, Ut, (gy, gz), T, c, self.dt_ms)
            (g,) = torch.autograd.grad(J, Ut)
            return float(J.detach()), g.numpy()
        return fg_t

    def predict(self, xhist0, uprev, U) -> np.ndarray:
        """NARX free-running prediction x_1..x_K (K, 6)."""
        _, _, X, _ = narx_cost_grad(*self.arr.args(), xhist0, uprev, np.ascontiguousarray(U),
                                    0.0, 0.0, 0, self.C, False)
        return X[self.model.n_x + 1:]

    def plan(self, xhist0: np.ndarray, uprev: np.ndarray, goal_yz, d: int = 10,
             c_basis: float = C_BASIS, maxiter: int = 100, ftol: float = 1e-7,
             m_init: float | str = 2.0, warm_start: bool = False,
             durations: list[int] | None = None, method: str = "SLSQP") -> dict:
        """Alg. 1: inner SLSQP at every planning duration, keep the cheapest.

        Args:
            xhist0: (n_x+1, 6) state history, oldest first (at rest: the start state repeated).
            uprev: (n_u, 6) commands held before the saccade.
            goal_yz: (G_y, G_z) of the goal rotation vector.
            m_init: initial coefficients: a number (the paper: 2) or ``"hold"`` (u_{-1}).
            warm_start: initialise each duration from the previous duration's solution.
        Returns a dict with ``commands`` (K*, 6), ``T`` (samples), ``J_plan`` and a per-duration
        ``table``.
        """
        xhist0 = np.ascontiguousarray(xhist0, float)
        uprev = np.ascontiguousarray(np.atleast_2d(uprev), float)
        grid = durations or duration_grid(self.cost, self.dt_ms, d)
        W = self.cost.window
        t0 = time.perf_counter()
        table = []
        best = None
        prev_U = None
        for T in grid:
            K = T + W
            N = n_basis(T, c_basis)
            Phi = gaussian_basis(N, K)
            if warm_start and prev_U is not None:
                from eye_gym.agents.sqp_common import fit_coefficients

                M0 = fit_coefficients(resample_commands(prev_U, K), Phi, self.u_max)
            elif m_init == "hold":
                M0 = np.repeat(uprev[-1][:, None], N, axis=1)
            else:
                M0 = np.full((6, N), float(m_init))
            res = solve_inner(self.fun_grad(xhist0, uprev, goal_yz, T), Phi, M0, self.u_max,
                              maxiter=maxiter, ftol=ftol, T=T, method=method)
            prev_U = res.commands
            JA, JE, _, _ = narx_cost_grad(*self.arr.args(), xhist0, uprev, res.commands,
                                          float(goal_yz[0]), float(goal_yz[1]), T, self.C, False)
            wJ_D = duration_cost_const(self.cost, T, self.dt_ms)
            table.append({"T": T, "T_ms": T * self.dt_ms, "N": N, "J_plan": res.J_plan,
                          "J": res.J_plan, "J_A": JA, "J_E": JE,
                          "J_D": wJ_D / self.cost.lambda_duration if self.cost.lambda_duration
                          else 0.0, "wJ_A": self.cost.lambda_accuracy * JA,
                          "wJ_E": self.cost.lambda_energy * JE, "wJ_D": wJ_D,
                          "J_init": res.J_init, "nit": res.nit, "nfev": res.nfev,
                          "success": res.success, "seconds": round(res.seconds, 4),
                          "commands": res.commands})
            if best is None or res.J_plan < best.J_plan:
                best = res
        return {"commands": best.commands, "T": best.T, "T_ms": best.T * self.dt_ms,
                "J_plan": best.J_plan, "J_pred": best.J_plan, "table": table,
                "seconds": time.perf_counter() - t0}


class NarxSQPPolicy(OpenLoopPolicy):
    """The paper's NARX + SQP controller (see the module docstring).

    Args:
        weights: NARX weights file (default: the shipped ``eye_gym/data/narx/narx_default.npz``);
            refused if trained for other plant parameters than the env's.
        d: number of planning durations (paper: 10).
        c_basis: basis-count factor c (paper: 1/1.4, per 3-ms sample).
        maxiter: SLSQP iterations per duration (default: the paper's 15; ``300`` runs to ``ftol``).
        ftol: SLSQP tolerance.
        m_init: initial coefficients (paper: 2) or ``"hold"``.
        warm_start: initialise each duration from the previous one's solution.
        backend: ``"numba"`` (compiled adjoint) or ``"torch"`` (autograd); same gradient.
        method: ``"SLSQP"`` (the paper's SQP) or ``"L-BFGS-B"``.
        evaluate_on_plant: also score every duration's plan on the true plant (``plant_J`` in
            ``plan_info["per_T"]``; Fig. 7-style figures).
        continuous: ``"auto"`` detects a continuous sequence (start = last episode's end),
            ``True``/``False`` force it.
    """

    name = "narx-sqp"
    # continuous sequences as in the paper: pretension only at the first start; the plant state
    # and the last command carry over to the next saccade (BioEyeEnv start "chain")
    continuous_start = "chain"

    def __init__(self, weights=None, d: int = 10, c_basis: float = C_BASIS, maxiter: int = 15,
                 ftol: float = 1e-7, m_init: float | str = 2.0, warm_start: bool = False,
                 backend: str = "numba", continuous: bool | str = "auto",
                 method: str = "SLSQP", evaluate_on_plant: bool = False) -> None:
        super().__init__()
        self.evaluate_on_plant = bool(evaluate_on_plant)
        self.weights = weights
        self.d, self.c_basis, self.maxiter, self.ftol = d, c_basis, maxiter, ftol
        self.m_init, self.warm_start, self.backend = m_init, warm_start, backend
        self.continuous = continuous
        self.method = method
        self._model = None
        self._planner: NarxPlanner | None = None
        self._planner_key = None
        self.u_pretension: np.ndarray | None = None
        self._obs_hist: list[np.ndarray] = []
        self._played: np.ndarray | None = None

    def set_model(self, model) -> None:
        """Plan on the NARX weights trained on ``model`` (chosen by its digest,
        :func:`eye_gym.models.narx.default_weights`, or the ``weights`` given, which must be
        trained on it); loaded here, so that a plant without weights is refused at once.

        Raises:
            ValueError: no shipped weights were trained on ``model`` (the message names its
                digest and the plants the shipped weights cover), or a bad ``model``.
        """
        super().set_model(model)
        if self.planning_model is not None:
            from eye_gym.models.narx import load_narx

            try:
                self._model = load_narx(self.weights, plant_params=self.planning_model)
            except ValueError as e:
                raise ValueError(f"model: narx-sqp plans on NARX weights trained on the model "
                                 f"plant (digest {self.planning_model.digest()}): {e}") from None

    def model_for(self, env):
        if self._model is None or self._model.meta.get("plant_digest") != \
                env.plant.params.digest():
            from eye_gym.models.narx import load_narx

            self._model = load_narx(self.weights, plant_params=env.plant.params)
        return self._model

    @staticmethod
    def command_bound(env, model) -> float:
        """Upper command bound: the env's u_max, but not beyond the NARX's training range
        (commands in [0, 3] rad, as the paper's data): outside it the model extrapolates and the
        optimiser would exploit its errors."""
        data_max = model.meta.get("data", {}).get("config", {}).get("u_max", env.u_max)
        return float(min(env.u_max, data_max))

    def planner_for(self, env) -> NarxPlanner:
        if env.cost.lambda_fixation > 0:
            raise ValueError(f"narx-sqp does not support the fixation-force cost: the NARX "
                             f"model predicts no cable tensions (env cost lambda_fixation = "
                             f"{env.cost.lambda_fixation}); use linear-qp or plant-sqp")
        model = self.model_for(env)
        u_max = self.command_bound(env, model)
        key = (id(model), env.cost, env.control_dt_ms, u_max)
        if self._planner is None or self._planner_key != key:
            self._planner = NarxPlanner(model, env.cost, env.control_dt_ms, u_max, self.backend)
            self._planner_key = key
        return self._planner

    def _history(self, env, n_x: int) -> tuple[np.ndarray, np.ndarray, bool]:
        """(x history (n_x+1, 6), u_{-1} (1, 6), continuous?) for this start."""
        start = np.concatenate([env.start_state.rotvec, env.start_state.omega])
        if self.u_pretension is None:
            self.u_pretension = env.u_hold.copy()  # set once, at the first start
        cont = False
        if self.continuous is not False and self._obs_hist and self._played is not None:
            close = np.linalg.norm(self._obs_hist[-1][:3] - start[:3]) < 0.01  # ~1 deg
            cont = bool(close) if self.continuous == "auto" else True
        if cont and len(self._obs_hist) >= n_x:
            past = np.array(self._obs_hist[-n_x:]) if n_x else np.zeros((0, 6))
            xh = np.vstack([past, start[None]])
            return xh, self._played[None].copy(), True
        primary = np.allclose(env.start_state.quat, (1.0, 0.0, 0.0, 0.0), atol=1e-9)
        u_prev = self.u_pretension if primary else env.u_hold
        return np.tile(start, (n_x + 1, 1)), np.asarray(u_prev, float)[None].copy(), False

    def plan(self, env) -> np.ndarray:
        planner = self.planner_for(env)
        xh, up, cont = self._history(env, planner.model.n_x)
        res = planner.plan(xh, up, env.goal_rotvec[1:], d=self.d, c_basis=self.c_basis,
                           maxiter=self.maxiter, ftol=self.ftol, m_init=self.m_init,
                           warm_start=self.warm_start, method=self.method)
        if self.evaluate_on_plant:  # what each duration's plan costs on the true plant
            s0 = env.start_state.to_vector()
            for row in res["table"]:
                row["plant_J"] = true_cost(played_plant(env), s0, row["commands"], env.u_hold,
                                           env.goal_rotvec, env.n_ms, env.control_dt_ms,
                                           env.cost, env.u_max).J
        for row in res["table"]:
            row.pop("commands", None)
        self.plan_info = {k: v for k, v in res.items() if k != "commands"}
        self.plan_info["per_T"] = res["table"]
        self.plan_info["continuous"] = cont
        self.plan_info["u_prev"] = up[-1].tolist()
        self._obs_hist = []
        self._plan_U = res["commands"]
        return res["commands"]

    def act(self, obs) -> np.ndarray:
        o = np.asarray(obs, float)
        self._obs_hist.append(np.concatenate([o[0:3], o[3:6] / OMEGA_OBS_SCALE]))
        k = min(self._k, len(self._plan_U) - 1)
        self._played = self._plan_U[k].copy()
        return super().act(obs)


def goal_yz(az_deg: float, el_deg: float) -> np.ndarray:
    """(G_y, G_z) of the zero-torsion goal for (azimuth, elevation) deg."""
    return rot.listing_rotvec(az_deg, el_deg)[1:]
