"""Signal-dependent (multiplicative) motor noise: the one definition used by the env and the
noise-aware controllers.

Model. Every control period the env maps the action to the issued motor command ``u_k`` (rad)
and the motors play instead

    u~_k = clip(u_k + s * |u_k - u_hold| * eps_k, 0, u_max),   eps_k ~ N(0, I_6) i.i.d.,

one independent draw per motor and control period (``s`` is ``motor_noise``, dimensionless;
``u_hold`` the episode's pretension, the command of action 0). The noise SD of a motor is
proportional to its *signal*, the command relative to the pretension: zero while the eye holds
its start, growing linearly with the size of the pulse and of the step away from the start.

Why this signal. Harris & Wolpert (1998, Nature 394:780) explained the shape of saccades and
arm movements by noise whose SD grows linearly with the motor command (the neural control
signal of a linear plant, i.e. its deviation from the resting equilibrium); van Beers (2007,
J Neurosci 27:8757) found such signal-dependent motor-command noise to be the main source of
saccade endpoint scatter; Jones, Hamilton & Wolpert (2002, J Neurophysiol 88:1533) measured force
SD proportional to force. In this plant the pretension ``u_hold`` is the resting equilibrium
(Eq. 22) that the linearised model is expanded about (``u_bar = u_hold``), so ``u - u_hold`` is
exactly the control signal of the paper's linear model, and the expected cost of a plan under
the noise stays quadratic in the plan (:mod:`eye_gym.agents.minvar_qp`). The paper's discussion
names this noise as the likely source of the skewed human velocity profiles (Harris & Wolpert 2006;
Shadmehr et al. 2010).

The clip keeps the played command inside the motor range; the noise-aware controllers ignore it
(the linear expectation is exact when no noisy command reaches a bound).

What the cost prices. The plant is driven by the played commands u~, so the trajectory (and
with it J_D and J_A, and ``info["tension"]``) is the noisy one; the energy term J_E prices the
*issued* commands u (``info["motor_angles"]``), the controller's own signal, as in the
stochastic optimal control of signal-dependent noise (Todorov 2005, Neural Comput 17:1084: cost
u'Ru on the control signal, noise C u eps in the plant input). The return is therefore still
exactly ``-episode_cost(rotvec, omega, motor_angles, ...)`` of the recorded episode. Pricing the
played commands instead would add 2 s^2 |u_k - u_hold|^2 of pure jitter to every step's J_E,
which no plan can avoid but by moving less; measured: with it, the expected-cost planner of a
20 deg saccade at s = 0.3 chose T_max (210 ms) instead of 78 ms (``docs/noise.md``).

Calibration of ``motor_noise="human"`` (:data:`HUMAN_MOTOR_NOISE`): see ``docs/noise.md``.
"""

from __future__ import annotations

import math
import numbers

from eye_gym._jit import njit

HUMAN_MOTOR_NOISE = 0.39
"""``s`` of ``motor_noise="human"`` at the 3 ms control period: the level at which linear-qp's
endpoint scatter on the paper set (SD of the gaze at the saccade end along the saccade, mean over
the 24 saccades) is 5.5% of the amplitude, the human 5-6% of Kowler & Blaser (1995, Vision Res
35:1741; literature, not measured here). Measured: 5.41% at s = 0.388 (20 repeats), 5.55% at
0.39 (50 repeats); ``python -m eye_gym.experiments.noise --calibrate``, ``docs/noise.md``."""

MOTOR_NOISE_LEVELS = {"human": HUMAN_MOTOR_NOISE}
"""Named noise levels accepted by the envs' ``motor_noise`` argument."""


def motor_noise_coefficient(value) -> float:
    """The coefficient ``s`` (dimensionless, >= 0) of a ``motor_noise`` argument.

    Args:
        value: a finite real number >= 0, or a name of :data:`MOTOR_NOISE_LEVELS`.

    Raises:
        ValueError: an unknown name, a negative, NaN or infinite number.
        TypeError: neither a name nor a real number.
    """
    allowed = f"a finite number >= 0 or one of {sorted(MOTOR_NOISE_LEVELS)}"
    if isinstance(value, str):
        if value not in MOTOR_NOISE_LEVELS:
            raise ValueError(f"motor_noise must be {allowed}, got {value!r}")
        return float(MOTOR_NOISE_LEVELS[value])
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"motor_noise must be {allowed}, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"motor_noise must be {allowed}, got {value!r}")
    return v


@njit(cache=True, inline="always")
def played_command_derivative(u: float, u_hold: float, z: float, u_max: float) -> tuple:
    """(played command, d played / d issued) of one motor: the noise map itself (the one
    definition; :func:`played_command` calls it) and its derivative ``1 + sign(u - u_hold) z``
    inside the bounds, 0 where the clip is active (one-sided at ``u = u_hold``: the right
    derivative, sign(0) = 0)."""
    v = u + abs(u - u_hold) * z
    if v < 0.0:
        return 0.0, 0.0
    if v > u_max:
        return u_max, 0.0
    d = u - u_hold
    return v, 1.0 + (z if d > 0.0 else (-z if d < 0.0 else 0.0))


@njit(cache=True, inline="always")
def played_command(u, u_hold, z, u_max):
    """In place on ``z``: ``z <- clip(u + |u - u_hold| * z, 0, u_max)``, the played command (rad)
    of the issued command ``u`` given the scaled draws ``z = s * eps`` (6,)."""
    for m in range(u.shape[0]):
        z[m] = played_command_derivative(u[m], u_hold[m], z[m], u_max)[0]
