"""Alias of :mod:`eye_gym.agents.rl.callbacks`, the run callback of the hyperparameter files.

Kept for the hyperparameter files and zoo run folders written before the RL package was split
(``callback: eye_gym.agents.callbacks.BioEyeRunCallback``). New files name
``eye_gym.agents.rl.callbacks.BioEyeRunCallback``.
"""

from eye_gym.agents.rl.callbacks import BioEyeRunCallback

__all__ = ["BioEyeRunCallback"]
