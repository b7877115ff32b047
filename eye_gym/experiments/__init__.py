"""Experiment drivers: scripted studies through the one episode runner, reports in docs/results/."""
