"""``plant-sqp``: the same SQP as ``narx-sqp`` with the TRUE plant as the forward model.

What the paper could not measure: how far a controller is from the optimum of the same cost on
the real plant. The forward model is the env's own plant (``env.plant``: same integrator, each
command held ``env.n_ms`` physics steps, the state sampled at the end of each control period,
starting from ``env.start_state``), so a planned sequence gives exactly the env's trajectory.

Inner problem (fixed planning T, like :mod:`agents.narx_sqp`): lambda_A J_A(T) + lambda_E J_E +
lambda_D J_D(T) over the T + W commands. Gradients by central finite differences on the compiled
plant (:func:`plant_cost_grad`): a perturbation of u_k only changes the samples after k, so each
of the 6K perturbed rollouts starts from the stored nominal state x_k (about 6 K^2 n_ms physics
steps per gradient, ~0.1 s at K = 75).

Every candidate is scored with the env's TRUE cost (:func:`true_cost`: the sequence, then its last
command held, as the env's :class:`~agents.base.OpenLoopPolicy` plays it; T re-measured with the
10 %-of-peak rule; :func:`eye_gym.cost.episode_cost`), and the best candidate wins, warm starts
included, so the result is never worse than any warm start. Warm starts: command sequences passed
in, and (by default) the plans of ``narx-sqp`` and ``linear-qp`` on the same episode (imported
lazily; a missing or failing policy is skipped and noted in ``plan_info``).
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from agents.base import OpenLoopPolicy
from agents.sqp_common import (
    C_BASIS,
    duration_cost_const,
    duration_grid,
    fit_coefficients,
    gaussian_basis,
    n_basis,
    resample_commands,
    solve_inner,
)
from eye_gym.cost import CostParams, accuracy_sample, episode_cost
from eye_gym.plant.kernels import step


@njit(cache=True)
def _accuracy_from(P, integ, nsub, n_ms, s_start, U, k0, n_lo, n_hi, u_pert, m_pert, gy, gz,
                   omega_scale):
    """J_A over samples n_lo..n_hi of a rollout restarted at period k0 from ``s_start``, with
    u_{k0}[m_pert] replaced by ``u_pert`` (m_pert < 0: no change)."""
    s = s_start.copy()
    u = np.empty(6)
    ja = 0.0
    for k in range(k0, n_hi):
        for c in range(6):
            u[c] = U[k, c]
        if k == k0 and m_pert >= 0:
            u[m_pert] = u_pert
        for _ in range(n_ms):
            step(P, integ, nsub, s, u)
        n = k + 1
        if n >= n_lo:
            qw = s[0]
            ja += accuracy_sample(s[1] / qw, s[2] / qw, s[3] / qw, s[4], s[5], s[6], gy, gz,
                                  omega_scale)
    return ja


@njit(cache=True)
def plant_cost_grad(P, integ, nsub, n_ms, s0, U, u_prev, gy, gz, T, W, lam_a, lam_e,
                    omega_scale, eps, want_grad):
    """Fixed-T J_A, J_E of the true plant for commands U (K, 6) and the central-difference
    gradient of lam_a J_A + lam_e J_E (exact part for J_E)."""
    K = U.shape[0]
    n_hi = min(T + W, K)
    S = np.empty((K + 1, s0.shape[0]))
    S[0] = s0
    s = s0.copy()
    for k in range(n_hi):
        for _ in range(n_ms):
            step(P, integ, nsub, s, U[k])
        S[k + 1] = s
    ja = 0.0
    for n in range(T + 1, n_hi + 1):
        x = S[n]
        ja += accuracy_sample(x[1] / x[0], x[2] / x[0], x[3] / x[0], x[4], x[5], x[6], gy, gz,
                              omega_scale)
    je = 0.0
    for k in range(K):
        for c in range(6):
            d = U[k, c] - (u_prev[c] if k == 0 else U[k - 1, c])
            je += d * d
    G = np.zeros((K, 6))
    if not want_grad:
        return ja, je, G
    for k in range(K):
        for c in range(6):
            prev = u_prev[c] if k == 0 else U[k - 1, c]
            g = 2.0 * lam_e * (U[k, c] - prev)
            if k + 1 < K:
                g -= 2.0 * lam_e * (U[k + 1, c] - U[k, c])
            if k < n_hi:
                jp = _accuracy_from(P, integ, nsub, n_ms, S[k], U, k, T + 1, n_hi,
                                    U[k, c] + eps, c, gy, gz, omega_scale)
                jm = _accuracy_from(P, integ, nsub, n_ms, S[k], U, k, T + 1, n_hi,
                                    U[k, c] - eps, c, gy, gz, omega_scale)
                g += lam_a * (jp - jm) / (2.0 * eps)
            G[k, c] = g
    return ja, je, G


class PlantProblem:
    """The episode's optimal-control problem on the true plant (read from an unwrapped env)."""

    def __init__(self, env, u_max: float | None = None) -> None:
        self.plant = env.plant
        self.P = env.plant.P
        self.integ, self.nsub = env.plant.integ_id, env.plant.substeps
        self.n_ms = int(env.n_ms)
        self.dt_ms = float(env.control_dt_ms)
        self.cost: CostParams = env.cost
        self.s0 = env.start_state.to_vector()
        self.u_hold = np.asarray(env.u_hold, float)
        self.goal = np.asarray(env.goal_rotvec, float)
        self.env_u_max = float(env.u_max)
        self.u_max = float(env.u_max if u_max is None else min(u_max, env.u_max))

    def fun_grad(self, T: int, eps: float = 1e-6):
        c = self.cost
        const = duration_cost_const(c, T, self.dt_ms)
        gy, gz = float(self.goal[1]), float(self.goal[2])

        def fg(U):
            ja, je, G = plant_cost_grad(self.P, self.integ, self.nsub, self.n_ms, self.s0,
                                        np.ascontiguousarray(U), self.u_hold, gy, gz, T,
                                        c.window, c.lambda_accuracy, c.lambda_energy,
                                        c.omega_scale, eps, True)
            return c.lambda_accuracy * ja + c.lambda_energy * je + const, G
        return fg

    def fixed_T_cost(self, U: np.ndarray, T: int) -> float:
        c = self.cost
        ja, je, _ = plant_cost_grad(self.P, self.integ, self.nsub, self.n_ms, self.s0,
                                    np.ascontiguousarray(U, dtype=float), self.u_hold,
                                    float(self.goal[1]), float(self.goal[2]), T, c.window,
                                    c.lambda_accuracy, c.lambda_energy, c.omega_scale, 1e-6,
                                    False)
        return c.lambda_accuracy * ja + c.lambda_energy * je + duration_cost_const(c, T,
                                                                                  self.dt_ms)

    def true_cost(self, U: np.ndarray):
        """The env's cost of playing ``U`` (then holding its last row): CostTerms."""
        return true_cost(self.plant, self.s0, U, self.u_hold, self.goal, self.n_ms, self.dt_ms,
                         self.cost, self.env_u_max)


def true_cost(plant, s0: np.ndarray, U: np.ndarray, u_hold: np.ndarray, goal_rotvec: np.ndarray,
              n_ms: int, dt_ms: float, cost: CostParams, u_max: float | None = None):
    """:func:`eye_gym.cost.episode_cost` of a command sequence as the env plays it: commands
    (control period) padded with the last row to T_max + W, each held ``n_ms`` physics steps,
    the state sampled at the end of each period, T from the 10 %-of-peak rule; commands clipped
    to [0, u_max] as the env's action mapping does."""
    U = np.clip(np.asarray(U, float), 0.0, u_max)
    n = cost.t_max_steps(dt_ms) + cost.window
    Up = resample_commands(U, n)
    traj = plant.rollout(np.repeat(Up, n_ms, axis=0), state=np.asarray(s0, float))
    idx = np.arange(n_ms - 1, n * n_ms, n_ms)
    return episode_cost(traj.rotvec[idx], traj.omega[idx], Up, u_hold, goal_rotvec, dt_ms, cost)


class PlantSQPPolicy(OpenLoopPolicy):
    """SQP on the true plant, warm-started from other controllers (the optimality reference).

    Args:
        warm_starts: command sequences (n, 6) rad at the control period to start from.
        warm_policies: names of policies whose plans on the same episode are warm starts
            (``"narx-sqp"``, ``"linear-qp"``); missing ones are skipped.
        durations: ``"warm"`` optimises at the measured T of each warm start, ``"grid"`` also
            over the d-point grid of Alg. 1 (from M = 2 where no warm start exists).
        d, c_basis: grid size and basis factor (as narx-sqp).
        maxiter, ftol: SLSQP limits per inner solve.
        polish: rounds of re-solving at the planning durations next to the best one (the
            measured T of a plan need not equal its planning T), while that improves.
        raw_polish: finally re-solve the best planning T with per-sample commands (one variable
            per command, no basis).
        eps: finite-difference step (rad).
        u_max: upper command bound (default: the env's ``u_max``, the true problem's bound).
    """

    name = "plant-sqp"

    def __init__(self, warm_starts: list[np.ndarray] | None = None,
                 warm_policies: tuple[str, ...] = ("narx-sqp", "linear-qp"),
                 durations: str = "warm", d: int = 10, c_basis: float = C_BASIS,
                 maxiter: int = 100, ftol: float = 1e-9, polish: int = 2, raw_polish: bool = True,
                 eps: float = 1e-6, u_max: float | None = None) -> None:
        super().__init__()
        if durations not in ("warm", "grid"):
            raise ValueError(f"durations must be 'warm' or 'grid', got {durations!r}")
        self.warm_starts = list(warm_starts or [])
        self.warm_policies = tuple(warm_policies)
        self.durations, self.d, self.c_basis = durations, d, c_basis
        self.maxiter, self.ftol, self.polish, self.raw_polish = maxiter, ftol, polish, raw_polish
        self.eps = eps
        self.u_max = u_max
        self._warm_policy_objs: dict = {}

    def _policy_plans(self, env, notes: dict) -> list[tuple[str, np.ndarray]]:
        out = []
        for name in self.warm_policies:
            try:
                if name not in self._warm_policy_objs:
                    if name == "narx-sqp":
                        from agents.narx_sqp import NarxSQPPolicy

                        self._warm_policy_objs[name] = NarxSQPPolicy(continuous=False)
                    elif name == "linear-qp":
                        from agents.linear_qp import LinearQPPolicy

                        self._warm_policy_objs[name] = LinearQPPolicy()
                    else:
                        raise ValueError(f"unknown warm-start policy {name!r}")
                out.append((name, np.asarray(self._warm_policy_objs[name].plan(env), float)))
            except Exception as e:  # a warm start is optional: note it and go on
                notes[name] = f"skipped ({type(e).__name__}: {e})"
        return out

    def optimise(self, prob: PlantProblem, candidates: list[tuple[str, np.ndarray]]) -> dict:
        """Optimise from the candidates; returns the best by true cost and a log."""
        t0 = time.perf_counter()
        W = prob.cost.window
        scored = []
        for name, U in candidates:
            ct = prob.true_cost(U)
            scored.append({"source": name, "U": resample_commands(U, ct.T + W), "J": ct.J,
                           "T": ct.T, "cost": ct})
        log = [{"source": s["source"], "J_true": s["J"], "T": s["T"]} for s in scored]
        best = min(scored, key=lambda s: s["J"]) if scored else None
        Ts = sorted({s["T"] for s in scored})
        if self.durations == "grid" or not Ts:
            Ts = sorted(set(Ts) | set(duration_grid(prob.cost, prob.dt_ms, self.d)))

        tried: set[tuple[int, bool]] = set()

        def run(T: int, U0: np.ndarray | None, raw: bool, label: str) -> bool:
            """One inner solve at planning T; True when it improved the best true cost."""
            nonlocal best
            tried.add((T, raw))
            K = T + W
            Phi = np.eye(K) if raw else gaussian_basis(n_basis(T, self.c_basis), K)
            if U0 is None:
                M0 = np.full((6, Phi.shape[0]), 2.0)
            elif raw:
                M0 = np.clip(resample_commands(U0, K), 0.0, prob.u_max).T
            else:
                M0 = fit_coefficients(resample_commands(U0, K), Phi, prob.u_max)
            res = solve_inner(prob.fun_grad(T, self.eps), Phi, M0, prob.u_max,
                              maxiter=self.maxiter, ftol=self.ftol, T=T)
            ct = prob.true_cost(res.commands)
            log.append({"source": label, "T_plan": T, "J_plan": res.J_plan, "J_init": res.J_init,
                        "J_true": ct.J, "T": ct.T, "nit": res.nit,
                        "seconds": round(res.seconds, 3)})
            if best is None or ct.J < best["J"]:
                best = {"source": label, "U": res.commands, "J": ct.J, "T": ct.T, "cost": ct,
                        "T_plan": T}
                return True
            return False

        for T in Ts:
            start = min((s for s in scored if s["T"] == T), key=lambda s: s["J"], default=best)
            run(T, None if start is None else start["U"], False, f"basis T={T}")
        # polish: the measured T of a plan need not be its planning T, so try the neighbours
        # of the best planning T while that helps, then (optionally) per-sample commands
        for _ in range(self.polish):
            Tc = best.get("T_plan", best["T"])
            improved = False
            for T in (Tc - 1, Tc + 1):
                if T >= 1 and (T, False) not in tried:
                    improved |= run(T, best["U"], False, f"polish T={T}")
            if not improved:
                break
        if self.raw_polish:
            Tc = best.get("T_plan", best["T"])
            run(Tc, best["U"], True, f"raw T={Tc}")
        return {"commands": best["U"], "J": best["J"], "T": best["T"], "source": best["source"],
                "cost": best["cost"].to_dict(), "log": log, "seconds": time.perf_counter() - t0}

    def plan(self, env) -> np.ndarray:
        prob = PlantProblem(env, self.u_max)
        notes: dict = {}
        cands = [(f"given{i}", np.asarray(U, float)) for i, U in enumerate(self.warm_starts)]
        cands += self._policy_plans(env, notes)
        res = self.optimise(prob, cands)
        self.plan_info = {k: v for k, v in res.items() if k != "commands"}
        self.plan_info["warm_start_notes"] = notes
        return res["commands"]
