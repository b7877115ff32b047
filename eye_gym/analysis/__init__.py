"""The analysis suite: every policy's saccades are scored by the same functions.

Modules (each works on plain arrays, so it can score any trajectory, recorded or synthetic):

* :mod:`~eye_gym.analysis.metrics`: per-saccade measures (end time by the 10% rule, duration,
  amplitude, peak velocity, errors, straightness, skewness, torsion);
* :mod:`~eye_gym.analysis.listing`: Listing's-plane fit, the rotation into Listing's
  coordinates and torsion statistics per amplitude bin (Table III);
* :mod:`~eye_gym.analysis.main_sequence`: D = a A + b and Vpk = eta (1 - exp(-A / c)) fits;
* :mod:`~eye_gym.analysis.pairing`: agonist/antagonist pairing and pulse-step shape of the
  motor commands, single-muscle pulling directions (Fig. 16);
* :mod:`~eye_gym.analysis.stats`: bootstrap intervals over saccades (the optimality gap to
  plant-sqp, paired per saccade; the interquartile mean of J);
* :mod:`~eye_gym.analysis.tables`: the paper's numbers with their source, and table assembly
  (including the optimality-gap table);
* :mod:`~eye_gym.analysis.figures`: the paper's figures as PNG (matplotlib, Agg; the figure
  plumbing is :mod:`eye_gym.plotting`);
* :mod:`~eye_gym.analysis.fixation`: the static fixation optimum and the holds a controller chose;
* :mod:`~eye_gym.analysis.noise`, :mod:`~eye_gym.analysis.cost2d`: the statistics, tables,
  figures and reports of the motor-noise and 2-D cost experiments (their drivers, which play the
  controllers, are :mod:`eye_gym.experiments`).

The analysis imports no controller and no experiment: it scores records, whoever made them.

Sample convention (as :mod:`eye_gym.cost`): trajectories are given as the state after each
control command (row k = sample k + 1, at time (k + 1) dt), with the start state separately.
"""

from eye_gym.analysis.listing import (
    POPULATIONS,
    ListingFit,
    fit_listing_plane,
    population_tables,
    torsion_table,
)
from eye_gym.analysis.main_sequence import fit_duration, fit_peak_velocity
from eye_gym.analysis.metrics import saccade_metrics
from eye_gym.analysis.pairing import pulse_step

__all__ = ["ListingFit", "fit_listing_plane", "torsion_table", "population_tables",
           "POPULATIONS", "fit_duration",
           "fit_peak_velocity", "saccade_metrics", "pulse_step"]
