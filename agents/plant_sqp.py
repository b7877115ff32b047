"""``plant-sqp``: the optimum of the paper's cost on the TRUE plant (the optimality reference),
``plant-sqp-chain`` (the same in the paper's chained continuous sequences), ``plant-mpc``
(receding horizon) and :func:`optimal_plan` (the optimum as a service, from any state).

Forward model: the env's own plant (same integrator, each command held ``n_ms`` physics steps,
the state sampled at the end of each control period), so a planned sequence gives exactly the
env's trajectory.

Inner problem (fixed planning T, as in :mod:`eye_gym.agents.narx_sqp`): lambda_A J_A(T) + lambda_E
J_E + lambda_D J_D(T) + lambda_F J_F(T) (every term of :mod:`eye_gym.cost`: J_A with the cost's
torsion weight, J_F the fixation-force cost) over the T + W commands, bounds 0 <= M <= u_max on
the Gaussian-basis coefficients (:mod:`eye_gym.agents.sqp_common`). The gradient is exact: the
discrete adjoint of the RK4 plant and the cost (:mod:`eye_gym.plant.adjoint`; one forward and
one backward pass, ~0.2 ms at K = 25 commands). The default inner solver is L-BFGS-B (bounds
only; SLSQP gives the same optima at several times the cost per iteration on 30-300 variables,
``method="SLSQP"``).

Outer loop (Alg. 1) with multi-start: at each of the d = 10 planning durations the inner problem
is solved from several initial plans (``starts``):

* ``"warm"``: the best warm start (the plans of ``linear-qp`` and optionally ``narx-sqp`` on the
  same episode, and command sequences passed in), resampled to the duration;
* ``"prev"``: the solution at the previous (shorter) duration, extended (continuation);
* ``"paper"``: all coefficients 2 rad (the paper's initial point);
* ``"hold"``: the held command ``u_{-1}`` (no movement).

Every candidate is scored with the env's TRUE cost (:func:`eye_gym.agents.sqp_common.true_cost`: the
sequence then its last command held, T re-measured with the 10 %-of-peak rule), the best wins
(warm starts included, so the result is never worse than any warm start); then the planning
durations next to the winner's are tried (its measured T need not be its planning T) and the
winner is re-solved with one variable per command (``raw_polish``). ``plan_info["multistart"]``
records, per start kind, the best true J it reached over all durations and its spread.

Tiny saccades and goal == start. The env ends a saccade at the first sample whose speed is below
``end_fraction`` (10 %) of the peak so far, and only once that peak has reached
``min_peak_speed`` (0.5 rad/s); a plan that never moves that fast pays J_D(T_max) = 0.926 (the
whole 210 ms) whatever it does. The fixed-T inner problems price J_D at their planning T as if
the rule fired there, so for goal == start (their optimum: hold still) and goals up to ~0.5 deg
(their optima move too slowly) every candidate sat on that plateau and plant-sqp returned
J 0.926, while a hand-made flick scores 0.39. The cheapest plan that fires the rule is a flick
that ends the saccade at the earliest sample the rule allows (T0 = 2 samples, 6 ms: one sample
to pass ``min_peak_speed``, one to stop, J_D(6 ms) = 0.265), then holds. :func:`optimise`'s
step 0 solves for it: per-sample solves at T0 with :meth:`PlantProblem.end_penalty` (the rule's
two conditions at T0, with the exact gradient of the speeds,
:func:`eye_gym.plant.adjoint.omega_vjp`) from :func:`flick_plans` (a pulse and a brake from the
plant's one-period response), then the walk and the dead-zone polish as for any plan. At the
default cost the flick is the optimum from goal == start (J 0.285) to about 3 deg (0.611; a
real saccade takes over at 3.5 deg, 0.703): below that the flick, which stops short of the
goal, costs less than reaching it (it also beat the old plant-sqp's 0.577-0.681 at 1-3 deg).
That is the env's cost as defined (``min_peak_speed`` guards against jitter, not against a
deliberate 6 ms flick); normal saccades are unchanged (the flick loses there and the rest of the
search is untouched).

Mid-saccade states. :func:`optimal_plan` takes ``elapsed`` (control samples since the episode
started) and ``peak_speed`` (rad/s so far). With ``elapsed = 0`` it minimises a fresh saccade's
cost from the given state (the env's episode cost of a ``"chain"`` start at that state holding
``u_held``). With ``elapsed > 0`` it minimises the REST of the current episode: the energy from
``u_held`` on, J_D at the episode's absolute end sample (T counted from the episode's start,
with the peak speed so far; the constant lambda_D J_D(elapsed dt) already paid is left out) and
J_A on the W samples after that end. This is what the env will still charge, so a receding-
horizon controller and a DAgger teacher relabelling its student's states optimise the env's own
objective. A state whose saccade end the env has already declared is not handled (the window's
remaining cost); :class:`PlantMPCPolicy` plays its plan on in the window.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from eye_gym import rotations as rot
from eye_gym.agents.base import OpenLoopPolicy, SaccadePolicy
from eye_gym.agents.sqp_common import (
    C_BASIS,
    duration_cost_const,
    duration_grid,
    fit_coefficients,
    gaussian_basis,
    n_basis,
    resample_commands,
    solve_inner,
    true_cost,
)
from eye_gym.checks import integer_arg
from eye_gym.cost import CostParams, CostTerms, duration_cost, get_cost
from eye_gym.envs.bioeye import DEFAULT_CONTROL_DT_MS
from eye_gym.plant.adjoint import (
    check_integrator,
    cost_terms_grad,
    dead_zone_barrier_grad,
    dead_zone_stage_values,
    omega_vjp,
)

__all__ = ["PlantMPCPolicy", "PlantProblem", "PlantSQPPolicy", "PlantSQPChainPolicy",
           "FAST_SEARCH", "earliest_end", "env_episode_state", "flick_plans", "optimal_plan",
           "true_cost"]

START_KINDS = ("warm", "prev", "paper", "hold", "jitter")
"""Initial plans of the multi-start (see the module docstring)."""

FAST_SEARCH = {"refine": 1, "starts": ("warm", "paper"), "polish": 2, "walkers": 1,
               "walk_radius": 1}
"""A cheaper :func:`optimise` setting (about 1/3 of the default's inner solves; re-plans,
relabelling many states): multi-start at one duration, one walker."""

WALK_SOLVES = ("basis", "stretch", "basis_raw")
"""The inner solves of each step of the walk in T (see :func:`optimise`'s ``walk_solves``)."""

END_MARGIN = 1e-3
"""Relative margin of :meth:`PlantProblem.end_penalty`: the plan's peak speed is pushed to
``(1 + END_MARGIN) min_peak_speed`` and its speed at T below ``(1 - END_MARGIN) end_fraction``
of the peak, so that rounding does not decide whether the env's rule fires."""

FLICK_SPEED = 2.0
"""The speed of :func:`flick_plans`' first sample, in units of ``min_peak_speed`` (the solve
lowers it to the cheapest; on 10 tiny saccades 2 and 3 reached the same J, 1.5 up to 1e-3
higher and 1.1 up to 0.09 higher)."""

END_WEIGHT = 1e3
"""Weight of :meth:`PlantProblem.end_penalty` (cost per (rad/s)^2). A quadratic penalty's
optimum violates its condition by about multiplier / (2 weight); the flicks' multiplier (the
cost of a faster peak, ~0.08 per rad/s) then leaves 4e-5 rad/s, well inside the margin
``END_MARGIN min_peak_speed`` = 5e-4 rad/s. At 1e2 it is not: the flicks ended 1-3 samples after T
(goal == start: J 0.439 instead of 0.285); 1e4 reached the same J on 10 tiny saccades but for
one (1 deg: 0.335 instead of 0.321)."""

DEFAULT_STARTS = ("warm", "prev", "paper", "jitter")
"""The multi-start's default kinds (``"hold"`` starts in the dead zone at rest, where the
gradient is zero, so it never moves from a resting start)."""


class PlantProblem:
    """The optimal-control problem on the true plant from one state.

    Args:
        plant: an :class:`~eye_gym.plant.EyePlant` (the ``"rk4"`` integrator).
        s0: start state (10,): quaternion eye->head, omega (rad/s, eye frame), tau.
        u_prev: command held at ``s0`` (6,) rad (``u_{-1}``).
        goal_rotvec: (3,) goal rotation vector (rad/2; its x part is ignored) or (G_y, G_z).
        n_ms: physics steps (``plant.params.dt`` each) per control period.
        dt_ms: control period (ms), ``n_ms`` physics steps.
        cost: the cost (:class:`~eye_gym.cost.CostParams`).
        u_max: upper command bound of the optimiser (rad).
        env_u_max: the env's command clip (rad; default ``u_max``).
        elapsed, peak_speed: episode samples already played and the peak speed so far (rad/s);
            see the module docstring (mid-saccade replanning).
        end_weight: weight of :meth:`end_penalty` (cost per (rad/s)^2; 0: off).
    """

    def __init__(self, plant, s0: np.ndarray, u_prev: np.ndarray, goal_rotvec, n_ms: int,
                 dt_ms: float, cost: CostParams, u_max: float, env_u_max: float | None = None,
                 elapsed: int = 0, peak_speed: float = 0.0,
                 end_weight: float = END_WEIGHT) -> None:
        check_integrator(plant.integ_id)
        self.plant = plant
        self.P = plant.P
        self.integ, self.nsub = plant.integ_id, plant.substeps
        self.n_ms = int(n_ms)
        self.dt_ms = float(dt_ms)
        self.cost = get_cost(cost)
        s0 = np.asarray(s0, float).ravel()
        if s0.shape != (10,) or not np.all(np.isfinite(s0)):
            raise ValueError(f"s0 must be a finite plant state of 10 values, got {s0!r}")
        self.s0 = s0.copy()
        self.u_hold = np.asarray(u_prev, float).ravel().copy()
        if self.u_hold.shape != (6,):
            raise ValueError(f"u_prev must have 6 motor angles, got shape {self.u_hold.shape}")
        g = np.asarray(goal_rotvec, float).ravel()
        self.goal = np.r_[0.0, g] if g.size == 2 else g.copy()
        self.u_max = float(u_max)
        self.env_u_max = float(u_max if env_u_max is None else env_u_max)
        self.elapsed = int(elapsed)
        self.peak_speed = float(peak_speed)
        self.end_weight = float(end_weight)
        if not np.isfinite(self.end_weight) or self.end_weight < 0.0:
            raise ValueError(f"end_weight must be finite and >= 0 (cost per (rad/s)^2), got "
                             f"{end_weight!r}")
        t_max = self.cost.t_max_steps(self.dt_ms)
        if not 0 <= self.elapsed < t_max:
            raise ValueError(f"elapsed must be in [0, T_max = {t_max}) samples, got {elapsed}")
        self.t_max_left = t_max - self.elapsed
        self._J_D_paid = self.cost.lambda_duration * float(
            duration_cost(self.elapsed * self.dt_ms, self.cost.beta))
        self.C = self.cost.kernel_array(self.dt_ms)  # the cost as the kernels take it

    @classmethod
    def from_env(cls, env, u_max: float | None = None) -> PlantProblem:
        """The episode that an (unwrapped) env has just been reset to."""
        return cls(env.plant, env.start_state.to_vector(), env.u_hold, env.goal_rotvec,
                   env.n_ms, env.control_dt_ms, env.cost,
                   float(env.u_max if u_max is None else min(u_max, env.u_max)),
                   float(env.u_max))

    def _const(self, T: int) -> float:
        """lambda_D J_D at the absolute end elapsed + T, less what is already paid."""
        return duration_cost_const(self.cost, self.elapsed + T, self.dt_ms) - self._J_D_paid

    def end_penalty(self, S: np.ndarray, T: int, want_grad: bool = True):
        """A penalty that is 0 where the env's saccade-end rule fires at planning sample T.

        The fixed-T cost prices J_D(T), which the env charges only if its 10 %-of-peak rule
        (:func:`eye_gym.cost.end_update`) fires at sample T: (i) the peak speed so far reaches
        ``min_peak_speed`` and (ii) the speed at T is below ``end_fraction`` of that peak. A plan
        that fails (i) never ends the saccade and pays J_D(T_max) whatever T it was planned for;
        one that fails (ii) ends later. The penalty is ``end_weight (h_1+^2 + h_2+^2)`` with
        ``h_1 = v_min (1 + m) - peak`` and ``h_2 = s_T - f (1 - m) peak`` (s_n = |omega_n|;
        the peak over samples 1..T and the episode's peak so far; v_min, f: ``min_peak_speed``,
        ``end_fraction``; m = :data:`END_MARGIN`), exactly 0 where both conditions hold with
        the margin. (The earlier samples' own end tests are left to the true cost.)

        Args:
            S: states (K + 1, 10) at the ends of the control periods (row 0 = s0), K >= T.
            T: planning end (samples from s0).

        Returns:
            (value, C): the penalty and its cotangent on omega (K + 1, 3) for
            :func:`eye_gym.plant.adjoint.omega_vjp` (None where the penalty is 0 or without
            ``want_grad``).
        """
        c = self.cost
        w = S[1:T + 1, 4:7]
        s = np.sqrt(np.einsum("ij,ij->i", w, w))
        p = int(np.argmax(s))
        peak = max(float(s[p]), self.peak_speed)
        a = c.end_fraction * (1.0 - END_MARGIN)
        h1 = max(0.0, c.min_peak_speed * (1.0 + END_MARGIN) - peak)
        h2 = max(0.0, float(s[-1]) - a * peak)
        val = self.end_weight * (h1 * h1 + h2 * h2)
        if val == 0.0 or not want_grad:
            return val, None
        C = np.zeros((len(S), 3))
        if s[p] >= self.peak_speed and s[p] > 0.0:  # the peak is this plan's: d/d omega_p
            C[p + 1] += self.end_weight * (-2.0 * h1 - 2.0 * a * h2) * w[p] / s[p]
        if s[-1] > 0.0:
            C[T] += self.end_weight * 2.0 * h2 * w[-1] / s[-1]
        return val, C

    def fun_grad(self, T: int, end_at_T: bool = False):
        """A closure U (T + W, 6) -> (fixed-T J, exact dJ/dU) for planning duration T; with
        ``end_at_T`` plus :meth:`end_penalty` (its gradient through
        :func:`eye_gym.plant.adjoint.omega_vjp`, a second pass only where it is not 0)."""
        const = self._const(T)
        gy, gz = float(self.goal[1]), float(self.goal[2])

        def fg(U):
            U = np.ascontiguousarray(U)
            ja, je, jf, S, G = cost_terms_grad(
                self.P, self.integ, self.nsub, self.n_ms, self.s0, U,
                self.u_hold, gy, gz, T, self.C, True)
            J = self._weighted(ja, je, jf) + const
            if end_at_T:
                pen, C = self.end_penalty(S, T)
                J += pen
                if C is not None:
                    G = G + omega_vjp(self.P, self.nsub, self.n_ms, self.s0, U, C)
            return J, G
        return fg

    def _weighted(self, ja: float, je: float, jf: float) -> float:
        """lambda_A J_A + lambda_E J_E (+ lambda_F J_F where it is priced)."""
        c = self.cost
        J = c.lambda_accuracy * ja + c.lambda_energy * je
        return J + c.lambda_fixation * jf if c.lambda_fixation > 0 else J

    def fixed_T_cost(self, U: np.ndarray, T: int, end_at_T: bool = False) -> float:
        """The value of :meth:`fun_grad`'s closure (without the gradient)."""
        ja, je, jf, S, _ = cost_terms_grad(
            self.P, self.integ, self.nsub, self.n_ms, self.s0,
            np.ascontiguousarray(U, dtype=float), self.u_hold, float(self.goal[1]),
            float(self.goal[2]), T, self.C, False)
        J = self._weighted(ja, je, jf) + self._const(T)
        return J + self.end_penalty(S, T, False)[0] if end_at_T else J

    def true_terms(self, U: np.ndarray) -> CostTerms:
        """The env's cost terms of playing ``U`` then holding its last row (T absolute)."""
        return true_cost(self.plant, self.s0, U, self.u_hold, self.goal, self.n_ms, self.dt_ms,
                         self.cost, self.env_u_max, self.elapsed, self.peak_speed)

    def true_cost(self, U: np.ndarray) -> tuple[float, int, CostTerms]:
        """(J still to pay, T counted from ``s0`` in samples, the episode's terms)."""
        ct = self.true_terms(U)
        return ct.J - self._J_D_paid, ct.T - self.elapsed, ct


def stretch_plan(U: np.ndarray, T_from: int, T_to: int, W: int) -> np.ndarray:
    """A plan for saccade end ``T_to`` from one for ``T_from``: the first ``T_from`` commands
    (the movement) linearly time-scaled onto ``T_to`` samples, then the W window commands
    (``T_to + W`` rows). A better initial guess at a neighbouring duration than cutting or
    holding, since the pulse of a saccade plan scales with its duration."""
    U = resample_commands(np.asarray(U, float), T_from + W)
    if T_from == T_to:
        return U.copy()
    src = (np.arange(T_to) + 0.5) * (T_from / T_to) - 0.5
    src = np.clip(src, 0.0, T_from - 1.0)
    move = np.stack([np.interp(src, np.arange(T_from), U[:T_from, c]) for c in range(6)], 1)
    return np.vstack([move, U[T_from:T_from + W]])


def earliest_end(prob: PlantProblem) -> int:
    """The first sample (from ``prob.s0``) at which the env's saccade-end rule can fire: the
    speed at the sample must be below ``end_fraction`` of the peak so far, so a fresh saccade
    (peak so far under ``min_peak_speed``) needs one sample to reach the peak and ends at the
    second at the earliest; a saccade whose peak is already past ``min_peak_speed`` can end at
    the first."""
    return 1 if prob.peak_speed >= prob.cost.min_peak_speed else 2


def flick_plans(prob: PlantProblem, hold: np.ndarray | None = None) -> list[np.ndarray]:
    """Initial plans of the earliest saccade end (:func:`earliest_end`): the shortest command
    sequences that make the env's rule fire, for the penalised inner solve to refine.

    A fresh saccade: command ``u_0`` drives the eye to ``FLICK_SPEED`` times ``min_peak_speed``
    at sample 1, ``u_1`` brakes it to rest at sample 2, then ``hold`` (default the held
    command) is held. A saccade already past the peak speed: ``u_0`` brakes at sample 1. The
    commands come from the one-period response ``omega_1 ~ omega_1^free + B (u_0 - u_held)``,
    B (3, 6) by finite differences of the true plant from ``s0`` (a 0.1 rad step, well outside
    the static-friction dead zone, where the response to a small change is 0), inverted with
    the least-norm (least-energy) pseudo-inverse; the brake uses the same B. One plan moves the
    eye towards the goal (if the goal is off the start), one in the direction of the largest
    gain of B (the least energy per speed; its sign towards the goal).

    Returns:
        plans (T_min + W, 6) rad, clipped to [0, u_max].
    """
    c, W = prob.cost, prob.cost.window
    u0 = prob.u_hold
    hold = u0 if hold is None else np.asarray(hold, float)

    def omega_after(U) -> np.ndarray:
        x = prob.s0.copy()
        for u in U:
            prob.plant.step(x, np.clip(u, 0.0, prob.env_u_max), prob.n_ms)
        return x[4:7].copy()

    w_free = omega_after([u0])
    h = 0.1
    B = np.stack([(omega_after([u0 + h * e]) - w_free) / h for e in np.eye(6)], 1)
    Binv = np.linalg.pinv(B)
    T_min = earliest_end(prob)
    r0 = prob.s0[1:4] / prob.s0[0]
    to_goal = np.r_[0.0, prob.goal[1:]] - r0
    to_goal[0] = 0.0
    dirs = []
    if np.any(to_goal != 0.0):
        dirs.append(to_goal / np.linalg.norm(to_goal))
    e_gain = np.linalg.svd(B)[0][:, 0]
    dirs.append(e_gain if e_gain @ to_goal >= 0.0 else -e_gain)
    plans = []
    for e in dirs:
        if T_min == 2:
            first = u0 + Binv @ (FLICK_SPEED * c.min_peak_speed * e - w_free)
            brake = u0 + Binv @ (-omega_after([first, u0]))
            U = np.vstack([first, brake, np.tile(hold, (W, 1))])
        else:
            U = np.vstack([u0 + Binv @ (-w_free), np.tile(hold, (W, 1))])
        plans.append(np.clip(U, 0.0, prob.u_max))
        if T_min == 1:
            break
    return plans


def _initial_plan(kind: str, K: int, prob: PlantProblem, warm: np.ndarray | None,
                  prev: np.ndarray | None, rng: np.random.Generator) -> np.ndarray | None:
    """The initial command sequence (K, 6) of one start kind, or None where it has none."""
    if kind == "warm":
        U0 = warm
    elif kind == "prev":
        U0 = prev
    elif kind == "paper":
        U0 = np.full((K, 6), min(2.0, prob.u_max))
    elif kind == "hold":
        U0 = np.tile(prob.u_hold, (K, 1))
    elif kind == "jitter":
        base = warm if warm is not None else np.tile(prob.u_hold, (K, 1))
        U0 = resample_commands(base, K) + rng.normal(0.0, 0.3, (K, 6))
    else:
        raise ValueError(f"unknown start kind {kind!r}; choose from {START_KINDS}")
    return None if U0 is None else np.clip(resample_commands(U0, K), 0.0, prob.u_max)


@dataclass(frozen=True)
class SearchOptions:
    """The search settings of :func:`optimise` (every keyword of :func:`optimise`,
    :func:`optimal_plan` and :class:`PlantSQPPolicy`'s ``search``); the steps they tune are
    :func:`optimise`'s.

    Attributes:
        d: number of planning durations (T_i = i T_max / d, cut to what is left of T_max).
        starts: start kinds of step 2 (:data:`START_KINDS`).
        refine: durations that get the multi-start (None: every one, 0: none).
        scan_maxiter, maxiter, ftol, method: inner solver limits and method
            (:func:`eye_gym.agents.sqp_common.solve_inner`).
        c_basis: the basis size rule (:func:`eye_gym.agents.sqp_common.n_basis`).
        polish: the number of best plans (warm starts included) that step 3 re-solves.
        raw_polish: run step 3 (the per-sample re-solves and the walks in T).
        max_walk: the most steps of step 3's walk in T.
        walk_radius: durations tried on each side of the walker at every step of the walk.
        walkers: walks from the best plan and from the best ones at other planning durations
            (at least 2 samples apart).
        restarts: restarts of an inner solve whose line search stalled (at a kink or jump).
        scan_stop: end the scan (step 1) after two durations in a row whose scan J exceeds the
            best scan J so far by more than this fraction (J rises with T past the optimum, and
            the long durations are the most expensive ones); None scans every duration.
        walk_solves: the inner solves of each walk step at a neighbouring duration, from the
            walker's plan time-stretched to it (:data:`WALK_SOLVES`: ``"basis"`` in the basis,
            ``"stretch"`` per sample, ``"basis_raw"`` per sample from the basis solution).
        maxls: L-BFGS-B's most line-search steps per iteration
            (:func:`eye_gym.agents.sqp_common.solve_inner`). Most inner solves end in a line
            search that fails at a jump of the cost (the dead zone); 5 instead of SciPy's 20
            wastes fewer rollouts there, and ``restarts=1`` recovers what the shorter searches
            lose (measured on the 48 zero-start saccades: 3,386 instead of 5,413 gradients per
            saccade, no J worse than the committed results by more than 1.3e-5;
            ``benchmarks/check_plant_sqp.py``).
        polish_method: inner method of step 3 (default ``method``).
        branch_polish: step 4, the ``branch_polish`` best plans (by true cost, distinct planning
            durations) re-solved per sample inside their dead-zone branch
            (:func:`dead_zone_polish`; 0: off).
        durations: planning durations (samples from the state) instead of the grid.
        earliest: run step 0.
        flick_maxls: L-BFGS-B's line-search steps in step 0 (on the 6 ms flicks SciPy's 20
            reach lower J than 5: 0.321 instead of 0.358 at a 1 deg goal, 0.290 instead of
            0.322 at (0.3, 0.3) deg).
        walk_end_rule: the per-sample solves of the walk (``"stretch"``) with the end-rule
            penalty at their planning T. Off by default: on the 24 zero-start paper saccades it
            lowers the mean J by 1.8e-3 (up to 7.1e-3 at 11.3 deg) but raises D5's by 4.9e-5
            (``benchmarks/check_plant_sqp.py --search '{"walk_end_rule": true}'``).
        seed: generator of the ``"jitter"`` starts.

    Raises:
        ValueError: an unknown start kind or walk solve (naming the allowed ones).
    """

    d: int = 10
    starts: tuple[str, ...] = DEFAULT_STARTS
    refine: int | None = 2
    scan_maxiter: int = 40
    maxiter: int = 150
    ftol: float = 1e-10
    method: str = "L-BFGS-B"
    c_basis: float = C_BASIS
    polish: int = 3
    raw_polish: bool = True
    max_walk: int = 6
    walk_radius: int = 2
    walkers: int = 2
    restarts: int = 1
    scan_stop: float | None = 0.02
    walk_solves: tuple[str, ...] = WALK_SOLVES
    maxls: int = 5
    polish_method: str | None = None
    branch_polish: int = 1
    durations: Sequence[int] | None = None
    earliest: bool = True
    flick_maxls: int = 20
    walk_end_rule: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        for k in self.starts:
            if k not in START_KINDS:
                raise ValueError(f"unknown start kind {k!r}; choose from {START_KINDS}")
        for k in self.walk_solves:
            if k not in WALK_SOLVES:
                raise ValueError(f"unknown walk solve {k!r}; choose from {WALK_SOLVES}")


@dataclass(frozen=True)
class Incumbent:
    """The best plan found so far by true cost: its log label, commands (T + W, 6) rad, true J
    still to pay, measured end T (samples from the state), the episode's cost terms and its
    planning duration."""

    source: str
    U: np.ndarray
    J: float
    T: int
    cost: CostTerms
    T_plan: int


class SearchState:
    """The state of one :func:`optimise` call, changed only through its two methods.

    :meth:`consider` scores a plan with the env's true cost and logs it (``log`` and ``plans``,
    one entry each), keeps per start kind the best J it reached (``reached``) and the best plan
    so far (``best``, an :class:`Incumbent`); :meth:`solve` runs one inner solve (in the basis
    or per sample) and considers its result, also recording basis solutions in ``sols`` (true
    J, planning T, commands) for the polish.
    """

    def __init__(self, prob: PlantProblem, opts: SearchOptions) -> None:
        self.prob, self.opts = prob, opts
        self.W = prob.cost.window
        self.rng = np.random.default_rng(opts.seed)
        self.log: list[dict] = []
        self.plans: list[np.ndarray] = []  # the plan of each log entry
        self.reached: dict[str, float] = {}
        self.sols: list[tuple[float, int, np.ndarray]] = []  # basis solutions (J, T_plan, U)
        self.best: Incumbent | None = None

    def consider(self, label: str, kind: str, U: np.ndarray, T_plan: int | None,
                 extra: dict) -> float:
        """Score and log plan ``U``; returns its true J (still to pay)."""
        J, T, ct = self.prob.true_cost(U)
        self.log.append({"source": label, "T_plan": T_plan, "J_true": J, "T": T, **extra})
        self.plans.append(U)
        self.reached[kind] = min(self.reached.get(kind, np.inf), J)
        if self.best is None or J < self.best.J:
            self.best = Incumbent(label, resample_commands(U, T + self.W), J, T, ct,
                                  T_plan if T_plan is not None else T)
        return J

    def solve(self, T: int, U0: np.ndarray, raw: bool, label: str, kind: str, iters: int,
              ls: int | None = None, end_at_T: bool = False) -> tuple[np.ndarray, float]:
        """One inner solve at planning duration T from ``U0`` (per sample if ``raw``, else in
        the Gaussian basis; ``ls`` line-search steps, default ``maxls``; ``end_at_T``: with the
        end-rule penalty), restarted where its line search stalled; returns (commands, true
        J)."""
        o, prob = self.opts, self.prob
        ls = o.maxls if ls is None else ls
        K = T + self.W
        Phi = np.eye(K) if raw else gaussian_basis(n_basis(T, o.c_basis), K)
        M0 = np.clip(U0, 0.0, prob.u_max).T if raw else fit_coefficients(U0, Phi, prob.u_max)
        fg = prob.fun_grad(T, end_at_T)
        meth = (o.polish_method or o.method) if kind == "polish" else o.method
        res = solve_inner(fg, Phi, M0, prob.u_max, maxiter=iters, ftol=o.ftol, T=T,
                          method=meth, maxls=ls)
        nit, secs, J0 = res.nit, res.seconds, res.J_init
        # the cost has kinks (slack cables) and jumps (the dead zone); L-BFGS-B's line search
        # stalls at them ("ABNORMAL"), and a restart with a fresh Hessian model often goes on
        for _ in range(o.restarts):
            if res.success or nit >= iters:
                break
            M1 = res.commands.T if raw else fit_coefficients(res.commands, Phi, prob.u_max)
            r2 = solve_inner(fg, Phi, M1, prob.u_max, maxiter=iters - nit, ftol=o.ftol, T=T,
                             method=meth, maxls=ls)
            nit, secs = nit + r2.nit, secs + r2.seconds
            if r2.J_plan >= res.J_plan - 1e-12 * abs(res.J_plan):
                break
            res = r2
        J = self.consider(f"{label} from {kind}", kind, res.commands, T,
                          {"J_plan": res.J_plan, "J_init": J0, "nit": nit,
                           "seconds": round(secs, 4), "message": res.message})
        if not raw:
            self.sols.append((J, T, res.commands))
        return res.commands, J

    def ranked(self) -> list[tuple[float, int, int]]:
        """(true J, planning T, log index) of every solved plan (warm starts left out), best
        first (ties in log order)."""
        return sorted(((e["J_true"], e["T_plan"], i) for i, e in enumerate(self.log)
                       if e["T_plan"] is not None), key=lambda r: r[0])

    def allowed(self, T: int, T0: int) -> bool:
        """Whether planning duration T can end a saccade: from the earliest end T0 to what is
        left of T_max."""
        return T0 <= T <= self.prob.t_max_left


def given_starts(search: SearchState, candidates: list[tuple[str, np.ndarray]]
                 ) -> np.ndarray | None:
    """Score the warm starts as they are; returns the best one (None without any)."""
    best_warm, J_warm = None, np.inf
    for name, U in candidates:
        U = np.asarray(U, float)
        J = search.consider(name, "given", U, None, {})
        search.sols.append((J, search.log[-1]["T"], U))
        if J < J_warm:
            best_warm, J_warm = U, J
    return best_warm


def earliest_end_step(search: SearchState, T0: int, best_warm: np.ndarray | None) -> float:
    """Step 0: per-sample solves at the earliest end T0 with the end-rule penalty from
    :func:`flick_plans` (holding the best warm start's last command); returns the best true J
    (inf where T0 is past what is left of T_max)."""
    o, prob = search.opts, search.prob
    J_early = np.inf
    if T0 <= prob.t_max_left:
        hold = best_warm[-1] if best_warm is not None else None
        for U0 in flick_plans(prob, hold):
            J_early = min(J_early, search.solve(T0, U0, True, f"earliest T={T0}", "flick",
                                                o.maxiter, o.flick_maxls, True)[1])
    return J_early


def duration_scan(search: SearchState, best_warm: np.ndarray | None, J_early: float
                  ) -> tuple[list[int], dict[int, tuple[np.ndarray, float]]]:
    """Step 1: one basis solve per planning duration, shortest first, from the cheaper (fixed-T
    cost) of the best warm start and the previous duration's solution, until J has risen past
    ``scan_stop`` over the best so far (the scan's and step 0's) twice in a row. Returns the
    durations scanned and ``{T: (commands, true J)}``."""
    o, prob, W, rng = search.opts, search.prob, search.W, search.rng
    grid = o.durations or [T for T in duration_grid(prob.cost, prob.dt_ms, o.d)
                           if T <= prob.t_max_left]
    grid = sorted(set(grid)) or [prob.t_max_left]
    scan: dict[int, tuple[np.ndarray, float]] = {}
    prev = None
    J_scan_best, n_above = J_early, 0  # J rising past the earliest end's too stops the scan
    for T in grid:
        if o.scan_stop is not None and n_above >= 2:
            break
        K = T + W
        inits = [U for U in (_initial_plan("warm", K, prob, best_warm, None, rng),
                             _initial_plan("prev", K, prob, None, prev, rng)) if U is not None]
        if not inits:
            inits = [_initial_plan("paper", K, prob, None, None, rng)]
        U0 = min(inits, key=lambda U: prob.fixed_T_cost(U, T))
        U, J = search.solve(T, U0, False, f"scan T={T}", "scan", o.scan_maxiter)
        scan[T] = (U, J)
        prev = U
        n_above = n_above + 1 if J > J_scan_best * (1.0 + (o.scan_stop or 0.0)) else 0
        J_scan_best = min(J_scan_best, J)
    return [T for T in grid if T in scan], scan


def multistart(search: SearchState, grid: list[int], scan: dict[int, tuple[np.ndarray, float]],
               best_warm: np.ndarray | None) -> list[int]:
    """Step 2: at the ``refine`` scanned durations of lowest true cost, one solve from the scan's
    plan and one from each start kind; returns those durations."""
    o, prob, rng = search.opts, search.prob, search.rng
    order = sorted(grid, key=lambda T: scan[T][1])
    chosen = order if o.refine is None else order[:max(0, int(o.refine))]
    for T in chosen:
        K = T + search.W
        i = grid.index(T)
        prev_T = scan[grid[i - 1]][0] if i > 0 else None
        search.solve(T, scan[T][0], False, f"T={T}", "scan", o.maxiter)
        for kind in o.starts:
            U0 = _initial_plan(kind, K, prob, best_warm, prev_T, rng)
            if U0 is not None:
                search.solve(T, U0, False, f"T={T}", kind, o.maxiter)
    return chosen


def raw_polish(search: SearchState, T0: int) -> None:
    """Step 3a: the measured T of a plan need not be its planning T and the local optima of
    neighbouring bases differ, so the ``polish`` best basis plans (warm starts included) are
    re-solved with one variable per command at their planning T and its two neighbours."""
    o, W = search.opts, search.W
    top = sorted(search.sols, key=lambda r: r[0])[:max(1, int(o.polish))]
    for _, Tp, U in top:
        for T in (Tp - 1, Tp, Tp + 1):
            if search.allowed(T, T0):
                search.solve(T, stretch_plan(U, Tp, T, W), True, f"raw T={T}", "polish",
                             o.maxiter)


def walk_in_T(search: SearchState, T0: int) -> None:
    """Step 3b: walks in the planning duration from the best plan and from the best ones at
    other planning durations (a second basin): each step solves at the durations within
    ``walk_radius`` (nearest first, each once) from the walker's plan time-stretched to them,
    and moves to the best that lowers the walker's true J, for at most ``max_walk`` steps."""
    o, W = search.opts, search.W
    walkers: list[tuple[float, int, int]] = []
    for J, Tp, i in search.ranked():
        if all(abs(Tp - t) > 1 for _, t, _ in walkers):
            walkers.append((J, Tp, i))
        if len(walkers) >= o.walkers:
            break
    for J_w, T_w, i in walkers:
        Jc, Tc, Uc = J_w, T_w, search.plans[i]
        done = {Tc}
        for _ in range(o.max_walk):
            step = None
            for T in sorted(range(Tc - o.walk_radius, Tc + o.walk_radius + 1),
                            key=lambda t: abs(t - Tc)):
                if search.allowed(T, T0) and T not in done:
                    done.add(T)
                    for Ux, Jx in _walk_solves(search, T, stretch_plan(Uc, Tc, T, W)):
                        if Jx < Jc and (step is None or Jx < step[0]):
                            step = (Jx, T, Ux)
            if step is None:
                break
            Jc, Tc, Uc = step


def _walk_solves(search: SearchState, T: int, U0: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """The solves of one walk step at duration T from the stretched plan ``U0``
    (:data:`WALK_SOLVES`, in that order)."""
    o = search.opts
    tries = []
    if "basis" in o.walk_solves:
        tries.append(search.solve(T, U0, False, f"walk T={T}", "polish", o.maxiter))
    if "stretch" in o.walk_solves:
        tries.append(search.solve(T, U0, True, f"walk raw T={T}", "polish", o.maxiter,
                                  end_at_T=o.walk_end_rule))
    if "basis_raw" in o.walk_solves and tries and "basis" in o.walk_solves:
        tries.append(search.solve(T, tries[0][0], True, f"walk raw T={T}", "polish",
                                  o.maxiter))
    return tries


def dead_zone_step(search: SearchState, T0: int) -> None:
    """Step 4: the optima end with the eye caught by the dead zone in the accuracy window, on
    the edge of the capture (where J jumps up by ~1e-4), where L-BFGS-B stalls; the
    ``branch_polish`` best plans (distinct planning durations) are re-solved inside their
    dead-zone branch (:func:`dead_zone_polish`, with the end-rule penalty at T0)."""
    prob, W = search.prob, search.W
    picked: list[tuple[int, int]] = []
    for _, Tp, i in search.ranked():
        if all(Tp != t for t, _ in picked):
            picked.append((Tp, i))
        if len(picked) >= search.opts.branch_polish:
            break
    for Tp, i in picked:
        U0 = resample_commands(np.clip(search.plans[i], 0.0, prob.u_max), Tp + W)
        U, info = dead_zone_polish(prob, U0, Tp, end_at_T=Tp == T0)
        search.consider(f"branch T={Tp}", "polish", U, Tp, info)


def multistart_record(search: SearchState, chosen: list[int]) -> dict:
    """``multistart``: per start kind of step 2 (and the scan) the best true J it reached, with
    their best, median and worst, and the durations that got the multi-start."""
    kinds = [k for k in ("scan", *search.opts.starts) if k in search.reached]
    vals = np.array([search.reached[k] for k in kinds])
    out = {"per_start": {k: float(search.reached[k]) for k in kinds},
           "durations": [int(T) for T in chosen]}
    if len(vals):
        out.update(best=float(vals.min()), median=float(np.median(vals)),
                   worst=float(vals.max()))
    return out


def optimise(prob: PlantProblem, candidates: list[tuple[str, np.ndarray]],
             options: SearchOptions | None = None, **search) -> dict:
    """Alg. 1 with multi-start on ``prob``; returns the best plan by true cost and a log.

    Every plan tried is scored with the env's true cost (:meth:`SearchState.consider`); the best
    wins, warm starts included. The steps, one function each, run in this order:

    0. :func:`earliest_end_step` (``earliest``): the saccade ended at the first sample the env's
       end rule allows (:func:`earliest_end`, T0 = 2 for a fresh saccade): per-sample solves
       (``maxiter`` iterations) at T0 with the end-rule penalty
       (:meth:`PlantProblem.end_penalty`) from :func:`flick_plans`. A flick that reaches
       ``min_peak_speed`` and stops pays J_D(T0) (0.26 at 6 ms) where a plan whose speed stays
       under ``min_peak_speed`` pays J_D(T_max) (0.93), which the fixed-T problems of steps 1-3
       cannot see (they price J_D at their planning T whether the rule fires there or not; for
       a tiny goal or goal == start their optima never move fast enough).
    1. :func:`duration_scan`: at every planning duration one inner solve (``scan_maxiter``
       iterations) from the cheaper (fixed-T cost) of the best warm start and the previous
       duration's solution, shortest first, until J has risen past ``scan_stop`` (over the
       best J of the scan and of step 0) twice in a row.
    2. :func:`multistart`: at the ``refine`` durations whose scan plans have the lowest true
       cost (all of them with ``refine=None``), one solve (``maxiter``) from each start kind in
       ``starts`` plus the scan's own plan (``"scan"``).
    3. Polish (``raw_polish``): :func:`raw_polish`, the ``polish`` best plans re-solved with one
       variable per command at their planning T and the durations next to it; then
       :func:`walk_in_T`, walks in T (basis and per-sample solves from the plan time-stretched
       to the neighbouring durations) from the best plan and from the best at another planning
       T, while that lowers the true cost. Durations below T0 are not tried (no saccade can end
       there).
    4. :func:`dead_zone_step` (``branch_polish``): the best plans re-solved per sample inside
       their dead-zone branch; at T0 with the end-rule penalty.

    Args:
        candidates: warm starts (label, commands (n, 6) rad); each is scored as it is.
        options: the search settings (:class:`SearchOptions`; default its defaults).
        search: :class:`SearchOptions` fields, overriding ``options``'.

    Raises:
        TypeError: a keyword that is no :class:`SearchOptions` field.
        ValueError: as :class:`SearchOptions`.

    Returns:
        dict with ``commands``, ``J`` (true, still to pay), ``T`` (samples from the state),
        ``source``, ``cost`` (the episode's terms), ``log``, ``multistart`` (per start kind the
        best true J it reached; best, median and worst over kinds) and ``seconds``.
    """
    opts = dataclasses.replace(options or SearchOptions(), **search)
    t0 = time.perf_counter()
    s = SearchState(prob, opts)
    best_warm = given_starts(s, candidates)
    T0 = earliest_end(prob)
    J_early = earliest_end_step(s, T0, best_warm) if opts.earliest else np.inf
    grid, scan = duration_scan(s, best_warm, J_early)
    chosen = multistart(s, grid, scan, best_warm)
    if opts.raw_polish:
        raw_polish(s, T0)
        walk_in_T(s, T0)
    if opts.branch_polish > 0:
        dead_zone_step(s, T0)
    best = s.best
    return {"commands": best.U, "J": float(best.J), "T": int(best.T), "source": best.source,
            "cost": best.cost.to_dict(), "log": s.log, "multistart": multistart_record(s, chosen),
            "seconds": time.perf_counter() - t0}


def _branch_rows(prob: PlantProblem, U: np.ndarray, frac: float, delta: float):
    """Barrier rows (step, stage, component, a, b) of :func:`dead_zone_polish`: every RK4 stage
    whose dead-zone test is within ``frac`` of a threshold keeps its branch (in: each component
    near its threshold stays below it; out: the component furthest out stays out)."""
    pp = prob.plant.params
    n_steps = len(U) * prob.n_ms
    V = dead_zone_stage_values(prob.P, prob.nsub, prob.n_ms, prob.s0,
                               np.ascontiguousarray(U, float), n_steps)
    thr = np.r_[[pp.deadzone_omega] * 3, [pp.deadzone_torque] * 3]
    ratio = np.abs(V) / thr
    inside = (ratio < 1.0).all(-1)
    rows = []
    if not pp.deadzone:
        return rows
    for p, st in np.argwhere(inside):
        for c in np.nonzero(ratio[p, st] > 1.0 - frac)[0]:
            # the margin starts positive: half way to the wall where it is nearer than delta
            b = min(thr[c] * (1.0 - delta), 0.5 * (thr[c] + abs(V[p, st, c])))
            rows.append((p, st, c, -1.0, b))
    for p, st in np.argwhere(~inside):
        c = int(np.argmax(ratio[p, st]))
        if ratio[p, st, c] < 1.0 + frac:
            b = -max(thr[c] * (1.0 + delta), 0.5 * (thr[c] + abs(V[p, st, c])))
            rows.append((p, st, c, 1.0, b))
    return rows


def dead_zone_polish(prob: PlantProblem, U: np.ndarray, T: int, mus=(1e-7,),
                     maxiter: int = 100, frac: float = 1.0, delta: float = 1e-6,
                     end_at_T: bool = False):
    """The fixed-T problem re-solved per sample inside the plan's dead-zone branch.

    Why: the optima end with the eye caught by the static-friction dead zone in the accuracy
    window (torque 0 while every |omega_i| < omega_dz and |tau_i| < tau_dz), and the cheapest
    capture has a torque component just under tau_dz. Past it the eye is not caught and J jumps
    up (by ~1e-4); the gradient of the captured branch points across that wall, so L-BFGS-B's
    line searches fail there ("ABNORMAL") a few iterations into each solve. Here the branch of
    every RK4 stage near a dead-zone threshold is kept by a log barrier on its margin
    (:func:`eye_gym.plant.adjoint.dead_zone_barrier_grad`, exact gradient), lowered in steps
    ``mus``; inside one branch the cost is continuous, so L-BFGS-B converges along the wall.

    Args:
        U: plan (T + W, 6) rad; T: planning duration (samples).
        mus: barrier weights, one L-BFGS-B solve (``maxiter``) each. On RD22.6 and held10
            (zero start) one solve at 1e-7 reached lower J than 1e-6, 1e-6 then 1e-7, or 1e-5
            then 1e-7 (100 iterations in all; ``benchmarks/check_plant_sqp.py``).
        frac: stages of the dead zone keep every component within this fraction below its
            threshold (1: all six; 0.5 let an unguarded component cross its wall), stages
            outside it the component furthest out where that is within 1 + frac of it.
        delta: relative distance from the thresholds that the margins keep (rounding).
        end_at_T: with the end-rule penalty (:meth:`PlantProblem.end_penalty`) at T.

    Returns:
        (U, info): the plan with the lowest fixed-T cost found (``U`` itself when nothing is
        lower) and a log entry (``J_plan``, ``J_init``, ``nit``, ``seconds``, ``rows``).
    """
    t0 = time.perf_counter()
    fg = prob.fun_grad(T, end_at_T)
    K, u_max = len(U), prob.u_max
    U = np.clip(np.asarray(U, float), 0.0, u_max)
    J0 = fg(U)[0]
    best_U, best_J = U, J0
    nit, n_rows = 0, 0
    for mu in mus:
        rows = _branch_rows(prob, best_U, frac, delta)
        n_rows = max(n_rows, len(rows))
        if not rows:
            break
        arr = np.array(rows, float)
        steps, stages, comps = (arr[:, j].astype(np.int64) for j in range(3))
        a, b = arr[:, 3].copy(), arr[:, 4].copy()

        def F(x, steps=steps, stages=stages, comps=comps, a=a, b=b, mu=mu):
            nonlocal best_U, best_J
            X = x.reshape(K, 6)
            Bv, _, GB = dead_zone_barrier_grad(prob.P, prob.nsub, prob.n_ms, prob.s0, X,
                                               steps, stages, comps, a, b, mu, True)
            if not np.isfinite(Bv):  # across a wall: reject the step
                return 1e3, np.zeros_like(x)
            J, G = fg(X)
            if J < best_J:
                best_U, best_J = X.copy(), J
            return J + Bv, (G + GB).ravel()

        res = minimize(F, best_U.ravel(), jac=True, method="L-BFGS-B",
                       bounds=[(0.0, u_max)] * (K * 6),
                       options={"maxiter": int(maxiter), "ftol": 1e-15, "gtol": 1e-12,
                                "maxls": 20})
        nit += int(res.nit)
    return best_U, {"J_plan": float(best_J), "J_init": float(J0), "nit": nit,
                    "rows": n_rows, "seconds": round(time.perf_counter() - t0, 4)}


def _warm_plans(env, names: tuple[str, ...], cache: dict, notes: dict):
    """Plans of other policies on the env's current episode (lazy imports; failures noted)."""
    out = []
    for name in names:
        try:
            if name not in cache:
                if name == "narx-sqp":
                    from eye_gym.agents.narx_sqp import NarxSQPPolicy

                    cache[name] = NarxSQPPolicy(continuous=False)
                elif name == "linear-qp":
                    from eye_gym.agents.linear_qp import LinearQPPolicy

                    cache[name] = LinearQPPolicy()
                else:
                    raise ValueError(f"unknown warm-start policy {name!r}; use 'narx-sqp' or "
                                     "'linear-qp'")
            out.append((name, np.asarray(cache[name].plan(env), float)))
        except Exception as e:  # a warm start is optional: note it and go on
            notes[name] = f"skipped ({type(e).__name__}: {e})"
    return out


def control_period(plant, n_ms: int | None, dt_ms: float | None) -> tuple[int, float]:
    """``(n_ms, dt_ms)``: physics steps per control period and the period (ms) of ``plant``
    (its ``params.dt``), the one given deriving the other, as the env derives its ``n_ms``
    from ``control_dt_ms`` (:meth:`eye_gym.plant.EyePlant.physics_steps`).

    Raises:
        TypeError, ValueError: ``dt_ms`` not a positive whole number of physics steps, ``n_ms``
            not a whole number >= 1, neither given, or both given and disagreeing.
    """
    if dt_ms is not None:
        steps = plant.physics_steps(dt_ms, "dt_ms")
        if n_ms is not None and integer_arg("n_ms", n_ms, ">= 1", lambda n: n >= 1) != steps:
            raise ValueError(f"n_ms = {n_ms!r} physics steps of {plant.params.dt * 1e3:g} ms "
                             f"disagree with dt_ms = {dt_ms!r} ms ({steps} steps); give one")
        return steps, float(dt_ms)
    if n_ms is None:
        raise ValueError("control_period needs n_ms or dt_ms")
    n = integer_arg("n_ms", n_ms, ">= 1 (physics steps per control period)", lambda n: n >= 1)
    return n, float(n * plant.params.dt * 1000.0)


def optimal_plan(env_or_plant, goal_azel, state: np.ndarray, u_held: np.ndarray, *,
                 cost: CostParams | str | None = None, n_ms: int | None = None,
                 dt_ms: float | None = None, u_max: float | None = None, elapsed: int = 0,
                 peak_speed: float = 0.0, warm_starts: list[np.ndarray] | None = None,
                 **search) -> dict:
    """The optimal plan and its cost from any plant state (the optimum as a service).

    Args:
        env_or_plant: a (possibly wrapped) :class:`~eye_gym.envs.BioEyeEnv` (its plant, control
            period, cost and u_max are the defaults) or an :class:`~eye_gym.plant.EyePlant`.
        goal_azel: goal (azimuth, elevation) deg.
        state: plant state (10,) (quaternion eye->head, omega rad/s eye frame, tau N m; see
            :mod:`eye_gym.plant.kernels`), or (7,) quaternion + omega.
        u_held: the command (6,) rad being held at ``state`` (``u_{-1}``).
        cost: the cost (default: the env's, or ``CostParams()`` for a plant).
        n_ms, dt_ms: physics steps (``plant.params.dt`` each) per command and the control
            period (ms); either one gives the other, both must agree (:func:`control_period`).
            Default: the env's; for a plant the env's default control period
            (:data:`eye_gym.envs.bioeye.DEFAULT_CONTROL_DT_MS`, 3 ms) whatever its ``dt``.
        u_max: command bound (rad; default the env's, or 4).
        elapsed, peak_speed: for a mid-saccade state, the control samples the current episode
            has played and its peak speed so far (rad/s); the plan then minimises the rest of
            that episode (module docstring). 0, 0: a fresh saccade from ``state``.
        warm_starts: command sequences (n, 6) to start from (e.g. the shifted previous plan).
        search: keyword arguments of :func:`optimise` (``d``, ``starts``, ``maxiter``, ...).

    Returns:
        dict: ``commands`` (T + W, 6) rad, ``J`` (the true cost still to pay), ``T`` (samples
        from ``state``), ``cost`` (the terms of the whole episode), ``multistart``, ``log``,
        ``seconds``.
    """
    base = getattr(env_or_plant, "unwrapped", env_or_plant)
    if hasattr(base, "plant"):
        plant = base.plant
        cost = base.cost if cost is None else get_cost(cost)
        if n_ms is None and dt_ms is None:
            n_ms, dt_ms = int(base.n_ms), float(base.control_dt_ms)
        else:
            n_ms, dt_ms = control_period(plant, n_ms, dt_ms)
        env_u_max = float(base.u_max)
        u_max = env_u_max if u_max is None else min(float(u_max), env_u_max)
    else:
        plant = base
        cost = get_cost(cost)
        n_ms, dt_ms = control_period(plant, n_ms, DEFAULT_CONTROL_DT_MS
                                     if n_ms is None and dt_ms is None else dt_ms)
        u_max = float(4.0 if u_max is None else u_max)
        env_u_max = u_max
    s = np.asarray(state, float).ravel()
    if s.size == 7:
        s = np.r_[s, 0.0, 0.0, 0.0]
    if s.size != 10:
        raise ValueError(f"state must have 10 (or 7) values, got {s.size}")
    s = s.copy()
    s[0:4] /= np.linalg.norm(s[0:4])
    goal = rot.listing_rotvec(float(goal_azel[0]), float(goal_azel[1]))
    prob = PlantProblem(plant, s, u_held, goal, n_ms, dt_ms, cost, u_max, env_u_max,
                        elapsed, peak_speed)
    cands = [(f"given{i}", np.asarray(U, float)) for i, U in enumerate(warm_starts or [])]
    return optimise(prob, cands, **search)


class PlantSQPPolicy(OpenLoopPolicy):
    """The optimum on the true plant (see the module docstring), played open loop.

    In continuous sequences each saccade starts at rest where the last one ended with the
    pretension re-solved there (env start ``"continuous"``); :class:`PlantSQPChainPolicy` is the
    paper's chained protocol instead.

    Args:
        warm_starts: command sequences (n, 6) rad at the control period to start from.
        warm_policies: policies whose plans on the same episode are warm starts
            (``"linear-qp"``, ``"narx-sqp"``; the latter costs ~2 s per saccade, so it is off by
            default); failing ones are skipped and noted in ``plan_info``.
        u_max: upper command bound (default: the env's ``u_max``, the true problem's bound).
        search: the search settings, :class:`SearchOptions` fields (``d``, ``starts``,
            ``refine``, ``maxiter``, ``method``, ...).

    Raises:
        TypeError, ValueError: a setting that is no :class:`SearchOptions` field, or a value
            it refuses.
    """

    name = "plant-sqp"
    continuous_start = "continuous"

    def __init__(self, warm_starts: list[np.ndarray] | None = None,
                 warm_policies: tuple[str, ...] = ("linear-qp",), u_max: float | None = None,
                 **search) -> None:
        super().__init__()
        self.warm_starts = list(warm_starts or [])
        self.warm_policies = tuple(warm_policies)
        self.options = SearchOptions(**search)  # checked here, not at the first plan
        self.u_max = u_max
        self._warm_policy_objs: dict = {}

    def plan(self, env) -> np.ndarray:
        prob = PlantProblem.from_env(env, self.u_max)
        notes: dict = {}
        cands = [(f"given{i}", np.asarray(U, float)) for i, U in enumerate(self.warm_starts)]
        cands += _warm_plans(env, self.warm_policies, self._warm_policy_objs, notes)
        res = optimise(prob, cands, self.options)
        self.plan_info = {k: v for k, v in res.items() if k != "commands"}
        self.plan_info["warm_start_notes"] = notes
        return res["commands"]


class PlantSQPChainPolicy(PlantSQPPolicy):
    """:class:`PlantSQPPolicy` in the paper's chained continuous sequences: the plant state
    (velocity included) and the last command carry over (env start ``"chain"``), so its gap is
    like for like with ``narx-sqp``'s protocol."""

    name = "plant-sqp-chain"
    continuous_start = "chain"


def env_episode_state(env) -> dict:
    """Where an env's episode stands now: :meth:`eye_gym.envs.BioEyeEnv.episode_status`."""
    return env.unwrapped.episode_status()


class PlantMPCPolicy(SaccadePolicy):
    """Receding horizon on the true plant: the plant-sqp plan at the start, then every
    ``every`` control steps (until the saccade end is declared) a re-plan of the rest of the
    episode (:func:`optimal_plan` with ``elapsed`` and ``peak_speed``) from the env's current
    state and held command, warm-started from the shifted previous plan; in the accuracy window
    the plan plays on.

    The re-plan solves at the remaining planning duration and its neighbours (per-sample
    commands, no dead-zone polish, no earliest-end step: the first plan has compared the
    earliest end already; ``replan`` overrides the :func:`optimise` arguments). The
    model is the env's own plant, so without disturbances the re-plans can only lower the cost
    still to pay; the policy exists as the template for disturbed or learned-model use and for
    DAgger-style teachers.
    ``plan_info`` records every re-plan's J before (shifted plan) and after, and the time per
    control step.

    Args:
        every: control steps between re-plans (k >= 1).
        warm_policies, search: the first plan's warm starts and :func:`optimise` arguments
            (as :class:`PlantSQPPolicy`).
        replan: :func:`optimise` arguments of the re-plans.
    """

    name = "plant-mpc"
    continuous_start = "continuous"

    def __init__(self, every: int = 5, warm_policies: tuple[str, ...] = ("linear-qp",),
                 replan: dict | None = None, **search) -> None:
        if int(every) < 1:
            raise ValueError(f"every must be >= 1 control step, got {every}")
        self.every = int(every)
        self._first = PlantSQPPolicy(warm_policies=warm_policies, **search)
        self.replan = {"starts": (), "refine": 0, "polish": 1, "max_walk": 2, "maxiter": 100,
                       "branch_polish": 0, "earliest": False,
                       **(replan or {})}
        self.plan_info: dict = {}
        self._env = None

    def reset(self, env, obs, info) -> None:
        self._env = env
        t0 = time.perf_counter()
        self._plan = np.asarray(self._first.plan(env), float)
        self._T = int(self._first.plan_info["T"])  # planned saccade end, samples from start
        self._i = 0
        self._n = 0
        self.plan_info = {"J_first": self._first.plan_info["J"], "T_first": self._T,
                          "first_plan_s": time.perf_counter() - t0, "replans": [],
                          "act_s": 0.0, "steps": 0}

    def act(self, obs) -> np.ndarray:
        env = self._env
        t0 = time.perf_counter()
        if self._n > 0 and self._n % self.every == 0:
            st = env_episode_state(env)
            if not st["ended"] and st["elapsed"] < env.cost.t_max_steps(env.control_dt_ms):
                self._replan(env, st)
        u = self._plan[min(self._i, len(self._plan) - 1)]
        self._i += 1
        self._n += 1
        self.plan_info["steps"] = self._n
        self.plan_info["act_s"] += time.perf_counter() - t0
        self.plan_info["act_s_per_step"] = self.plan_info["act_s"] / self._n
        return env.command_to_action(u)

    def _replan(self, env, st: dict) -> None:
        t0 = time.perf_counter()
        n = st["elapsed"]
        t_left = env.cost.t_max_steps(env.control_dt_ms) - n
        shifted = self._plan[min(self._i, len(self._plan) - 1):]
        T_rem = int(np.clip(self._T - n, 1, t_left))
        durs = sorted({T for T in (T_rem - 1, T_rem, T_rem + 1) if 1 <= T <= t_left})
        res = optimal_plan(env, env.goal_azel, st["state"], st["u_held"], elapsed=n,
                           peak_speed=st["peak_speed"], warm_starts=[shifted], durations=durs,
                           **self.replan)
        J_shift = res["log"][0]["J_true"]
        self.plan_info["replans"].append({"elapsed": n, "J_shifted": J_shift, "J": res["J"],
                                          "T": n + res["T"],
                                          "seconds": time.perf_counter() - t0})
        self._plan = res["commands"]
        self._T = n + int(res["T"])
        self._i = 0
