"""How close BioEyePlan-v0's plan parametrisation can come to the optimum: the best J reachable
inside it, against plant-sqp's J, on the same saccades (zero and eccentric starts).

For each saccade: plant-sqp's plan (``make_policy("plant-sqp")`` through ``run_saccade``, its
J the reference), then the best plan of :class:`eye_gym.envs.plan.PlanBasis`: for each planned
duration T_p on a grid, the weights fitted to plant-sqp's commands by least squares, then
optimised at fixed planning end T (T_sqp - 1 .. T_sqp + 1) with the exact adjoint gradient
(``eye_gym.plant.adjoint.cost_grad``, chained through the basis), then all 1 + 6 n action
entries polished by Powell on the env's own reward. Every J is the plan env's (``-reward``),
i.e. the exact cost. The ratio bounds what an RL agent over these plans can reach.

    python benchmarks/check_plan_basis.py                   # default basis (n 3, width 0.7)
    python benchmarks/check_plan_basis.py --n-basis 4 --width 0.7
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import minimize

from eye_gym.agents.registry import make_policy
from eye_gym.envs.plan import BioEyePlanEnv
from eye_gym.evaluation import run_saccade
from eye_gym.plant.adjoint import cost_grad

SACCADES: tuple[tuple[tuple[float, float], str | tuple[float, float]], ...] = (
    ((22.6, 0.0), "zero"), ((0.0, 22.6), "zero"), ((22.6, 22.6), "zero"), ((5.0, 0.0), "zero"),
    ((-11.3, 11.3), "zero"), ((0.0, -11.3), "zero"), ((30.0, -5.0), "zero"), ((-8.0, 3.0), "zero"),
    ((-10.0, 10.0), (15.0, -10.0)), ((10.0, 0.0), (-20.0, 5.0)), ((5.0, -20.0), (0.0, 15.0)),
    ((-25.0, -5.0), (10.0, 5.0)),
)
"""(goal, start) pairs: 8 from primary, 4 from eccentric resting starts (continuous-like)."""


def best_in_basis(env: BioEyePlanEnv, goal, start, U_ref: np.ndarray, T_ref: int,
                  maxfev: int = 3000) -> tuple[float, np.ndarray]:
    """(best J, its action) of ``env``'s parametrisation on one saccade (module docstring)."""
    b, c = env.basis, env.cost
    P = env.plant

    def J_of(action: np.ndarray) -> float:
        env.reset(options={"goal": goal, "start": start})
        return -env.step(np.asarray(action, np.float32))[1]

    env.reset(options={"goal": goal, "start": start})
    uh, s0, g = env.eye.u_hold, env.eye.start_state.to_vector(), env.eye.goal_rotvec
    K = b.n_samples
    U_ref = np.vstack([U_ref, np.repeat(U_ref[-1:], max(0, K - len(U_ref)), 0)])[:K]
    best = (np.inf, None)
    lo, hi = b.duration_ms
    grid = np.arange(max(lo, (T_ref - 8) * b.dt_ms), min(hi, (T_ref + 6) * b.dt_ms), b.dt_ms)
    for Tp in grid:
        Phi = b.basis(np.array([Tp]))[0]  # (n, K)
        W0, *_ = np.linalg.lstsq(Phi.T, U_ref - uh, rcond=None)
        cands = [W0.ravel()]
        for T_plan in (T_ref - 1, T_ref, T_ref + 1):
            def fg(w, T_plan=T_plan, Phi=Phi):
                U = uh + (w.reshape(b.n_basis, 6).T @ Phi).T
                ja, je, _, G = cost_grad(P.P, P.integ_id, P.substeps, env.n_ms, s0,
                                         np.ascontiguousarray(U), uh, g[1], g[2], int(T_plan),
                                         c.window, c.lambda_accuracy, c.lambda_energy,
                                         c.omega_scale, True)
                return c.lambda_accuracy * ja + c.lambda_energy * je, (Phi @ G).ravel()
            cands.append(minimize(fg, W0.ravel(), jac=True, method="L-BFGS-B",
                                  options={"maxiter": 300}).x)
        for w in cands:
            a = b.actions_of_weights(Tp, w.reshape(b.n_basis, 6))
            J = J_of(a)
            if J < best[0]:
                best = (J, a)
    res = minimize(lambda x: J_of(np.clip(x, -1, 1)), best[1].astype(float), method="Powell",
                   options={"maxfev": maxfev, "xtol": 1e-5, "ftol": 1e-10})
    if res.fun < best[0]:
        best = (float(res.fun), np.clip(res.x, -1, 1).astype(np.float32))
    return best


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n-basis", type=int, default=3)
    p.add_argument("--width", type=float, default=0.7)
    p.add_argument("--maxfev", type=int, default=3000, help="Powell evaluations per saccade")
    p.add_argument("--saccades", type=int, default=len(SACCADES))
    a = p.parse_args(argv)
    env = BioEyePlanEnv(n_basis=a.n_basis, basis_width=a.width)
    sqp = make_policy("plant-sqp")
    rows = []
    t0 = time.perf_counter()
    for goal, start in SACCADES[:a.saccades]:
        rec = run_saccade(env.eye, sqp, goal, start)
        J, _ = best_in_basis(env, goal, start, rec.commands, int(rec.cost["T"]), a.maxfev)
        rows.append((rec.J, J))
        print(f"goal {goal!s:14s} start {start!s:14s} J plant-sqp {rec.J:.4f} (T {rec.cost['T']})"
              f"  best in basis {J:.4f}  ratio {J / rec.J:.4f}", flush=True)
    r = np.array(rows)
    print(f"n_basis {a.n_basis}, width {a.width}, action dim {env.basis.action_dim}: mean J "
          f"{r[:, 1].mean():.4f} vs plant-sqp {r[:, 0].mean():.4f}, ratio of means "
          f"{r[:, 1].mean() / r[:, 0].mean():.4f} (per saccade {np.min(r[:, 1] / r[:, 0]):.4f}"
          f"..{np.max(r[:, 1] / r[:, 0]):.4f}); {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
