"""Gymnasium environments of the eye."""

from eye_gym.envs.bioeye import BioEyeEnv

__all__ = ["BioEyeEnv"]
