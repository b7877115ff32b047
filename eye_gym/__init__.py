"""eye_gym: the ORIENT cable-driven biomimetic eye (arXiv 2203.00488) as a research instrument."""

from eye_gym.params import CABLES, DEFAULT_PARAMS, PlantParams
from eye_gym.plant import EyePlant

__version__ = "0.1.0"
__all__ = ["EyePlant", "PlantParams", "DEFAULT_PARAMS", "CABLES", "__version__"]
