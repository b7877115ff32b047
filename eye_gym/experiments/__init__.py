"""Experiment drivers: modules with their own command line (``python -m
eye_gym.experiments.<name>``) that play controllers on sets of saccades and write results.

They sit above the controllers (:mod:`eye_gym.agents`) and the analysis (:mod:`eye_gym.analysis`,
which scores, tabulates and draws, and imports no controller and no experiment): an experiment
chooses the policies, the envs and the saccades, runs them through the episode runner
(:mod:`eye_gym.runner`) and hands the records to the analysis. No library module imports an
experiment.
"""
