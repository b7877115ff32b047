"""Forward models of the eye plant used by the model-based controllers: the linearised model
(:mod:`eye_gym.models.linear`, paper Section V-A) and the learned NARX models."""
