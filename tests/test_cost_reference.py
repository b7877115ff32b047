"""The env's reward against a plain-numpy reimplementation of the paper's cost J.

Nothing here calls the compiled primitives of :mod:`eye_gym.cost` (``duration_cost``,
``accuracy_sample``, ``energy_sample``, ``end_update``) or ``saccade_end``: the saccade-end
rule, J_D, J_A and J_E are rewritten from their definitions (the docstring of eye_gym/cost.py,
the paper's Section VI), vectorised with numpy, and the motor angles are recomputed from the
actions with the documented action mapping, the trajectory by the plant itself
(:meth:`EyePlant.rollout`, each command held for one control period). ``episode_cost`` is then
checked against this reference too.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from conftest import EPS

import eye_gym  # noqa: F401  registers BioEye-v0
from eye_gym import rotations as rot
from eye_gym.cost import PRESETS, CostParams, episode_cost
from eye_gym.plant import EyePlant

LR, MR = 3, 1


def reference_end(speed: np.ndarray, dt_ms: float, c: CostParams) -> int:
    """The 10%-of-peak rule: first sample n (1-based) with |omega_n| < fraction * max_{m<=n}
    |omega_m|, counted once that running peak is >= min_peak_speed; T_max if none before."""
    t_max = max(1, int(np.floor(c.t_max_ms / dt_ms + 1e-9)))
    s = speed[:t_max]
    peak = np.maximum.accumulate(s)
    hits = np.flatnonzero((peak >= c.min_peak_speed) & (s < c.end_fraction * peak))
    return int(hits[0]) + 1 if hits.size else t_max


def reference_cost(rotvec, omega, commands, u_hold, goal_yz, dt_ms, c: CostParams) -> dict:
    """J = lambda_A J_A + lambda_D J_D + lambda_E J_E of one sampled saccade (row n-1 = sample
    n, row k of ``commands`` = u_k, ``u_hold`` = u_{-1})."""
    T = reference_end(np.sqrt((omega**2).sum(axis=1)), dt_ms, c)
    W = c.window
    J_D = 1.0 - 1.0 / (1.0 + c.beta * T * dt_ms)
    x_goal = np.array([0.0, goal_yz[0], goal_yz[1]])
    if c.accuracy == "gaze":  # sin^2(delta/2), delta the angle between the lines of sight
        gaze = rot.quat_to_matrix(rot.rotvec_to_quat(rotvec[T:T + W]))[:, :, 0]
        target = rot.quat_to_matrix(rot.rotvec_to_quat(x_goal))[:, 0]
        cross = np.linalg.norm(np.cross(gaze, target), axis=1)
        pos = float((np.sin(0.5 * np.arctan2(cross, gaze @ target)) ** 2).sum())
    else:
        err_r = rotvec[T:T + W] - x_goal  # samples T+1..T+W
        pos = float((np.array([c.torsion_weight, 1.0, 1.0]) * err_r**2).sum())
    J_A = pos + float(c.omega_scale**2 * (omega[T:T + W] ** 2).sum())
    du = np.diff(np.vstack([u_hold, commands[:T + W]]), axis=0)  # u_k - u_{k-1}, k = 0..T+W-1
    J_E = float((du**2).sum())
    J = c.lambda_accuracy * J_A + c.lambda_duration * J_D + c.lambda_energy * J_E
    return dict(T=T, J_D=J_D, J_A=J_A, J_E=J_E, J=J)


def reference_command(a: np.ndarray, u_hold: np.ndarray, u_max: float) -> np.ndarray:
    """The documented action mapping: a = -1 -> 0 rad, 0 -> u_hold, +1 -> u_max, linear between,
    clipped to [-1, 1]."""
    a = np.clip(np.asarray(a, float), -1.0, 1.0)
    return np.where(a >= 0, u_hold + a * (u_max - u_hold), u_hold * (1.0 + a))


def pulse_step(n: int, k: int, pulse: float, step: float) -> np.ndarray:
    """Rightward pulse-step: LR up / MR down by ``pulse`` for k periods, then by ``step``."""
    a = np.zeros((n, 6))
    a[:k, LR], a[:k, MR] = pulse, -pulse
    a[k:, LR], a[k:, MR] = step, -step
    return a


def play(env, actions_fn, seed, goal=None):
    """One episode; returns the actions, rewards (n, 3), infos and the episode's constants."""
    base = env.unwrapped
    options = {} if goal is None else {"goal": goal}
    env.reset(seed=seed, options=options)
    u_hold, q0, goal_yz = base.u_hold, base.start_state.quat.copy(), base.goal_rotvec[1:].copy()
    acts, rews, infos = [], [], []
    done, k = False, 0
    while not done:
        a = actions_fn(k)
        _, r, done, trunc, info = env.step(a)
        assert not trunc
        acts.append(np.asarray(a, float))
        rews.append((info["reward_duration"], info["reward_accuracy"], info["reward_energy"]))
        assert r == sum(rews[-1])  # the reward is the sum of its terms (measured: exact)
        infos.append(info)
        k += 1
    return np.array(acts), np.array(rews), infos, u_hold, q0, goal_yz


CASES = [  # (start_mode, cost, actions, goal, how the saccade ends: rule / t_max / any)
    ("zero", "default", "random", None, "any"),
    ("random", "default", "random", None, "any"),
    ("zero", "default", "random-burst", None, "rule"),
    ("random", "default", "random-burst", None, "rule"),
    ("zero", "default", "pulse-step", (15.0, 0.0), "rule"),
    ("random", "default", "pulse-step", None, "any"),
    ("zero", "default", "hold", (10.0, 5.0), "t_max"),  # never moves
    ("zero", "paper-linear", "pulse-step", (20.0, 0.0), "rule"),
    ("random", "paper-nonlinear", "random", None, "any"),
    ("zero", "gaze-2d", "pulse-step", (15.0, 0.0), "rule"),
    ("random", "gaze-2d", "random", None, "any"),
    ("random", "rotvec-2d", "random", None, "any"),
]


def episode_errors(start_mode: str, cost: str, actions: str, goal, seed: int) -> dict:
    """Play one episode and compare it with the reference; returns every measured deviation
    (printed by ``python tests/test_cost_reference.py``), its rounding bound (``bound``, the
    same keys) and the facts the test asserts."""
    env = gym.make("BioEye-v0", start_mode=start_mode, cost=cost)
    base = env.unwrapped
    c, dt, n_ms = PRESETS[cost], base.control_dt_ms, base.n_ms
    rng = np.random.default_rng(seed)
    ps = pulse_step(100, *((12, 0.6, 0.1), (8, 0.45, 0.0))[seed])
    fn = {"random": lambda k: rng.uniform(-1, 1, 6).astype(np.float32),
          "random-burst": lambda k: rng.uniform(-1, 1, 6) * (k < 6),  # then back to u_hold
          "pulse-step": lambda k: ps[min(k, 99)],
          "hold": lambda k: np.zeros(6)}[actions]
    acts, rews, infos, u_hold, q0, goal_yz = play(env, fn, seed, goal)
    env.close()
    U = np.array([i["motor_angles"] for i in infos])
    # the trajectory is the plant's, each command held for n_ms physics steps
    traj = EyePlant().rollout(np.repeat(U, n_ms, axis=0), q0)
    rotvec, omega = traj.rotvec[n_ms - 1::n_ms], traj.omega[n_ms - 1::n_ms]
    ref = reference_cost(rotvec, omega, U, u_hold, goal_yz, dt, c)
    tot = -rews.sum(axis=0)
    want = np.array([c.lambda_duration * ref["J_D"], c.lambda_accuracy * ref["J_A"],
                     c.lambda_energy * ref["J_E"]])
    terms = episode_cost(rotvec, omega, U, u_hold, goal_yz, dt, c)
    # rounding bounds (absolute), from the magnitudes each value is computed from
    n, win = len(acts), slice(ref["T"], ref["T"] + c.window)
    g = np.array([0.0, goal_yz[0], goal_yz[1]])
    term_bound = np.array([
        # J_D <= 1: the env's rewards are n differences of J_D (3 roundings each) telescoped
        4 * n * EPS * c.lambda_duration,
        # J_A: the env's r (its own division) is within 3 EPS |r| of the plant's, which moves
        # (r - g)^2 by 6 EPS (|r| + |g|)^2 (the operands' size, whatever r - g cancels), and
        # the squares and the W-sample sums add their roundings
        8 * (c.window + 6) * EPS * c.lambda_accuracy * float(
            np.sum((np.abs(rotvec[win]) + np.abs(g)) ** 2)
            + np.sum((c.omega_scale * omega[win]) ** 2)),
        # J_E: the same squared jumps of the same commands, summed in another order
        (6 * n + 2) * EPS * want[2],
    ])
    bound = dict(
        # both mappings: a product and a sum of magnitudes <= u_max (FMA or not)
        command=2 * EPS * base.u_max,
        # one more normalisation of the same state (quat_canonical) and the kernel's division
        # by q_w as a product with its reciprocal leave r = q_vec / q_w within 3 EPS |r|
        rotvec=3 * EPS * float(np.abs(rotvec).max()),
        omega=0.0,  # exact: the same compiled integrator (kernels.step) in both
        terms=term_bound,
        # the return's and J's sums of the three terms (n + 3 roundings of J)
        total=float(term_bound.sum()) + (n + 3) * EPS * ref["J"],
        episode_cost=float(term_bound.sum()) + (n + 3) * EPS * ref["J"],
    )
    return dict(
        n=n, T=ref["T"], T_max=c.t_max_steps(dt), W=c.window, dt=dt,
        end_ms=infos[-1]["saccade_end_ms"], cost_T=terms.T, J=ref["J"], bound=bound,
        # the documented action mapping vs the env's motor angles (FMA rounding only)
        command=float(np.abs(np.array([reference_command(a, u_hold, base.u_max) for a in acts])
                             - U).max()),
        rotvec=float(np.abs(rotvec - np.array([i["rotvec"] for i in infos])).max()),
        omega=float(np.abs(omega - np.array([i["omega"] for i in infos])).max()),
        terms=np.abs(tot - want), term_values=want,
        total=abs(-rews.sum() - ref["J"]),
        episode_cost=abs(terms.J - ref["J"]),
    )


@pytest.mark.parametrize("start_mode, cost, actions, goal, end", CASES)
@pytest.mark.parametrize("seed", [0, 1])
def test_reward_sum_is_minus_reference_J(start_mode, cost, actions, goal, end, seed):
    e = episode_errors(start_mode, cost, actions, goal, seed)
    # the episode ends W samples after the reference saccade end, and the env says when
    assert e["n"] == e["T"] + e["W"]
    assert e["end_ms"] == e["T"] * e["dt"]
    if end == "rule":
        assert e["T"] < e["T_max"]
    elif end == "t_max":
        assert e["T"] == e["T_max"]
    assert e["cost_T"] == e["T"]
    # rounding only, each within the bound derived in episode_errors from the magnitudes
    # involved (MEASURED: the largest deviations over the 24 episodes, python
    # tests/test_cost_reference.py, e.g. 1 ulp of FMA contraction in the env's action mapping)
    for key in MEASURED:
        assert np.all(e[key] <= e["bound"][key]), (key, e[key], e["bound"][key])



MEASURED = dict(command=4.5e-16, rotvec=2.8e-17, omega=0.0, terms=7.9e-16, total=2.7e-16,
                episode_cost=3.7e-16)
"""Largest deviation measured over the 24 episodes of CASES x seeds (absolute for command,
rotvec and omega; relative for the cost terms, the total J and episode_cost); they are
documentation, the test's bounds come from the arithmetic."""


def test_reference_rule_on_hand_made_speeds():
    """The reference rule itself, on a profile with a known answer: a bump below the guard,
    then a saccade whose speed first drops below 10% of its peak at sample 12."""
    c = CostParams()
    speed = np.array([0.3, 0.45, 0.01, 1.0, 4.0, 8.0, 10.0, 6.0, 3.0, 1.5, 1.01, 0.99, 0.5])
    assert reference_end(speed, 3.0, c) == 12
    assert reference_end(np.full(100, 0.4), 3.0, c) == 70  # never above the guard: T_max
    r = np.zeros((20, 3))
    r[:, 2] = -0.1
    w = np.zeros((20, 3))
    w[:13, 2] = speed
    U = np.full((20, 6), 2.0)
    U[0] += 0.5
    got = reference_cost(r, w, U, np.full(6, 2.0), (0.0, -0.1), 3.0, c)
    # T = 12: J_D = 1 - 1/(1 + 0.06 * 36); J_A = omega_scale^2 * 0.5^2 (only sample 13 moves);
    # J_E = 6 * 0.25 (u_0 - u_hold) + 6 * 0.25 (u_1 - u_0)
    assert got["T"] == 12
    assert got["J_D"] == 1.0 - 1.0 / (1.0 + 0.06 * 36.0)
    assert got["J_A"] == pytest.approx(0.02**2 * 0.25, rel=1e-15)
    assert got["J_E"] == pytest.approx(3.0, rel=1e-15)


if __name__ == "__main__":  # print the measured deviations behind MEASURED
    worst: dict[str, float] = {}
    for case in CASES:
        for seed in (0, 1):
            e = episode_errors(*case[:4], seed)
            rel = {k: float(e[k]) for k in ("command", "rotvec", "omega")}
            rel["terms"] = float(np.max(e["terms"] / np.maximum(e["term_values"], 1e-300)))
            rel.update(total=e["total"] / e["J"], episode_cost=e["episode_cost"] / e["J"])
            print(case, seed, {"T": e["T"], "J": e["J"], **rel})
            for k in MEASURED:
                worst[k] = max(worst.get(k, 0.0), rel[k])
    print("max:", worst)
