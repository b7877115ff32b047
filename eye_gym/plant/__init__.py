"""The nonlinear 6-cable eye plant (the paper's Eqs. (1)-(5)): compiled kernels, the
:class:`EyePlant` API and the pretension solver (Eq. (22))."""

from eye_gym.plant.plant import EyePlant, PlantState, Trajectory
from eye_gym.plant.pretension import NoEquilibriumError, pretension

__all__ = ["EyePlant", "PlantState", "Trajectory", "pretension", "NoEquilibriumError"]
