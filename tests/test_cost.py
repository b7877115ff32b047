"""The cost module: saccade-end rule and the three terms on hand-computed examples."""

import numpy as np
import pytest
from conftest import EPS

from eye_gym.cost import PRESETS, CostParams, episode_cost, get_cost, saccade_end


def test_saccade_end_first_sample_below_ten_percent_of_peak():
    speed = np.array([0.0, 2.0, 6.0, 10.0, 7.0, 3.0, 1.2, 0.9, 0.5, 2.0])
    # peak 10 at sample 4; the first sample below 1.0 is sample 8 (0.9)
    assert saccade_end(speed, 3.0) == 8


def test_saccade_end_is_causal_and_capped():
    cost = CostParams()
    slow = np.full(200, 0.3)  # never exceeds the minimum-peak guard
    assert saccade_end(slow, 3.0, cost) == cost.t_max_steps(3.0) == 70
    assert saccade_end(slow, 1.0, cost) == 210
    # a dip after a small bump below the guard does not end the saccade
    speed = np.r_[0.4, 0.01, np.linspace(1, 8, 5), np.linspace(8, 0.1, 10)]
    n = saccade_end(speed, 3.0)
    assert speed[n - 1] < 0.8 and n > 7
    # appending future samples does not change T (causality)
    assert saccade_end(np.r_[speed, np.full(50, 100.0)], 3.0) == n


def test_cost_terms_by_hand():
    cost = CostParams(lambda_accuracy=2.0, lambda_duration=3.0, lambda_energy=0.5, beta=0.01,
                      omega_scale=0.1, window=2)
    n = 6
    rotvec = np.zeros((n, 3))
    rotvec[:, 2] = -0.2
    rotvec[4] = [0.01, 0.0, -0.19]
    omega = np.zeros((n, 3))
    omega[4] = [0.0, 0.0, 1.0]
    u_prev = np.full(6, 2.0)
    commands = np.full((n, 6), 2.0)
    commands[0, 3] = 2.5
    commands[1, 3] = 2.2
    T = 3
    terms = episode_cost(rotvec, omega, commands, u_prev, (0.0, -0.2), 3.0, cost, T=T)
    J_D = 1 - 1 / (1 + 0.01 * 9.0)
    # samples 4 and 5: sample 4 exact, sample 5 (row 4) off by (0.01, 0, 0.01) and omega 1 rad/s
    J_A = 0.01**2 + 0.01**2 + (0.1 * 1.0) ** 2
    # commands 0..4 (T + W = 5): jumps 0.5, -0.3, -0.2, then none
    J_E = 0.25 + 0.09 + 0.04
    # the hand values are other expressions of the same numbers (here 0.01 is -0.19 + 0.2
    # and 0.1**2, 0.25 is 2.5 - 2 squared): a few roundings each, of the terms' size
    # (J_D, J_A < 0.03; J_E < 0.4); measured: J_D, J_A and J exact, J_E 5.6e-17 off
    assert terms.J_duration == pytest.approx(J_D, rel=4 * EPS, abs=0)
    assert terms.J_accuracy == pytest.approx(J_A, rel=16 * EPS, abs=0)
    assert terms.J_energy == pytest.approx(J_E, rel=16 * EPS, abs=0)
    assert terms.J == pytest.approx(2 * J_A + 3 * J_D + 0.5 * J_E, rel=16 * EPS, abs=0)
    assert terms.T == 3 and terms.T_ms == 9.0
    with pytest.raises(ValueError, match="T \\+ W"):
        episode_cost(rotvec[:4], omega[:4], commands[:4], u_prev, (0, -0.2), 3.0, cost, T=T)


def test_presets_are_the_papers_table_ii():
    lin, non = PRESETS["paper-linear"], PRESETS["paper-nonlinear"]
    assert (lin.lambda_accuracy, lin.lambda_duration, lin.lambda_energy) == (0.33, 1.0, 0.67)
    assert (non.lambda_accuracy, non.lambda_duration, non.lambda_energy) == (1.0, 0.04, 0.002)
    assert lin.window == 5 and lin.t_max_ms == 210
    assert get_cost("default") == CostParams()
    with pytest.raises(ValueError, match="preset"):
        get_cost("paper")
    with pytest.raises(ValueError):
        CostParams(beta=-1.0)
    with pytest.raises(ValueError):
        CostParams(lambda_energy=float("nan"))


def test_kernel_array_is_the_one_packed_form():
    """Every compiled consumer (env kernel, adjoint, minvar-sqp, narx-sqp) reads the cost from
    CostParams.kernel_array through the named indices of eye_gym.cost; each entry is the field
    of its name (T_max in samples, the period in ms)."""
    import eye_gym.cost as C
    from eye_gym.envs.bioeye import BioEyeEnv

    cost = CostParams(lambda_accuracy=2.0, lambda_duration=3.0, lambda_energy=0.5, beta=0.01,
                      omega_scale=0.1, window=4, t_max_ms=150.0, end_fraction=0.2,
                      min_peak_speed=0.7, torsion_weight=0.3, lambda_fixation=0.02,
                      fixation_tension=6.0, fixation_torque_weight=2e4)
    a = cost.kernel_array(3.0)
    assert a.dtype == np.float64 and a.shape == (C.N_KERNEL,) == (len(C.KERNEL_LAYOUT),)
    for i, name in enumerate(C.KERNEL_LAYOUT):
        want = {"t_max_steps": 50, "dt_ms": 3.0, "accuracy_mode": C.ACC_ROTVEC}.get(name)
        assert a[i] == (getattr(cost, name) if want is None else want), name
        assert getattr(C, "C_" + {"lambda_accuracy": "LA", "lambda_duration": "LD",
                                  "lambda_energy": "LE", "beta": "BETA", "omega_scale": "OS",
                                  "window": "W", "t_max_steps": "TMAX", "end_fraction": "FRAC",
                                  "min_peak_speed": "MINPK", "dt_ms": "DT",
                                  "torsion_weight": "TW", "lambda_fixation": "LF",
                                  "fixation_tension": "F0", "fixation_torque_weight": "WT",
                                  "accuracy_mode": "ACC"}[name]) == i
    env = BioEyeEnv(cost=cost)
    assert np.array_equal(env.cost_vector, cost.kernel_array(env.control_dt_ms))
    assert get_cost("gaze-2d").kernel_array(3.0)[C.C_ACC] == C.ACC_GAZE
