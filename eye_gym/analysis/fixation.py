"""The pretension and torsion chosen by the fixation-force cost (issue 12 item 3; docs/fixation.md).

Static prediction: for a 2-D goal (gaze direction, torsion free) the fixation cost alone picks
the torsion and the holding command, :func:`eye_gym.plant.pretension.fixation_pretension`
(equilibrium at the gaze, every cable taut, min sum (f - f_0)^2 over the torsion and the six
motor angles). Over a set of gaze directions that gives a Donders surface r_x(r_y, r_z); its
Listing's-plane fit and torsion per amplitude bin say whether the fixation cost alone implies
Listing's law. :func:`primary_position` is the orientation of least fixation force (the
"primary position" the cost chooses).

Dynamic comparison: :func:`hold_comparison` compares each saccade's final held command and
torsion (a controller with the ``"gaze-2d-fixation"`` cost chooses both) with that static
optimum at the orientation it reached, and with Eq. (22)'s pretension there.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import minimize

from eye_gym import rotations as rot
from eye_gym.analysis.listing import fit_listing_plane, torsion_table
from eye_gym.plant.pretension import fixation_hold, fixation_pretension


def eq22_reference(plant, theta: float = 2.0, u_max: float = 4.0) -> np.ndarray:
    """The six cable tensions (N) of Eq. (22)'s pretension at primary position: the per-cable
    alternative to the scalar level f_0 (compared in docs/fixation.md)."""
    q = np.array([1.0, 0.0, 0.0, 0.0])
    u = plant.pretension(q, theta=theta, u_max=u_max)
    return plant.tension(q, u)


def static_prediction(plant, goals_azel: Sequence[Sequence[float]], f_ref,
                      margin: float = 0.1, u_max: float = 4.0) -> dict:
    """The fixation cost's own torsion and hold at each goal (eye at rest, no dynamics).

    Args:
        plant: an :class:`~eye_gym.plant.EyePlant`.
        goals_azel: (azimuth, elevation) deg per goal.
        f_ref: f_0 (N), a number or (6,) per-cable levels.
        margin, u_max: the minimum tension (N) and the motor bound (rad).

    Returns:
        dict: ``rows`` (per goal: az, el, eccentricity, torsion psi (deg), lab torsion of r_x
        (deg), J and J at zero torsion (N^2 per sample), the hold u (rad)), ``listing`` (the
        plane fitted to the fixation orientations) and ``torsion_listing`` / ``torsion_lab``
        (STD and max of the fixation orientations' torsion per eccentricity bin, deg).
    """
    rows, rv, ecc = [], [], []
    for az, el in goals_azel:
        r = fixation_pretension(plant, float(az), float(el), f_ref, margin, u_max)
        e = float(rot.angle_between_deg(rot.azel_to_gaze(float(az), float(el)),
                                        np.array([1.0, 0.0, 0.0])))
        rows.append({"az_deg": float(az), "el_deg": float(el), "ecc_deg": e,
                     "torsion_deg": r["torsion_deg"],
                     "lab_torsion_deg": float(rot.rotvec_to_deg(r["rotvec"][0])),
                     "J": r["J"], "J_listing": r["J_listing"], "u": r["u"].tolist()})
        rv.append(r["rotvec"])
        ecc.append(e)
    rv = np.array(rv)
    fit = fit_listing_plane(np.vstack([np.zeros(3), rv]))  # primary position is a fixation too
    return {"rows": rows, "listing": fit.to_dict(),
            "torsion_listing": torsion_table([np.atleast_1d(fit.torsion_deg(r)) for r in rv], ecc),
            "torsion_lab": torsion_table([np.atleast_1d(rot.rotvec_to_deg(r[0])) for r in rv],
                                         ecc)}


def primary_position(plant, f_ref, margin: float = 0.1, u_max: float = 4.0) -> dict:
    """The orientation of least fixation force: min over all orientations q of
    :func:`fixation_hold`'s J (Nelder-Mead on the rotation vector from r = 0).

    Returns:
        dict: ``rotvec`` (3,) rad/2, ``angle_deg`` (its rotation from straight ahead),
        ``gaze_azel_deg``, ``torsion_deg`` (2 atan r_x), ``J`` (N^2) and ``J_straight``
        (J at r = 0), ``u`` (6,) rad and ``tension`` (6,) N of its hold.
    """
    def val(r):
        return fixation_hold(plant, rot.rotvec_to_quat(r), f_ref, margin, u_max)[2]

    res = minimize(val, np.zeros(3), method="Nelder-Mead",
                   options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 4000})
    r = res.x
    q = rot.rotvec_to_quat(r)
    u, f, J = fixation_hold(plant, q, f_ref, margin, u_max)
    az, el = rot.gaze_to_azel(rot.gaze_direction(q))
    return {"rotvec": r.tolist(), "angle_deg": float(np.degrees(2 * np.arctan(np.linalg.norm(r)))),
            "gaze_azel_deg": [float(az), float(el)],
            "torsion_deg": float(rot.rotvec_to_deg(r[0])), "J": float(J),
            "J_straight": float(val(np.zeros(3))), "u": u.tolist(), "tension": f.tolist()}


def hold_comparison(records: Sequence, plant, cost, theta: float = 2.0, margin: float = 0.1,
                    u_max: float = 4.0, drift_ms: float = 300.0) -> dict:
    """Each saccade's final hold against the fixation optimum and Eq. (22) where it ended.

    For the last sample of each record (the eye at the end of its window, holding its last
    command): the torsion psi about the line of sight relative to the Listing orientation of
    the reached gaze, against the fixation optimum's psi for that gaze
    (:func:`~eye_gym.plant.pretension.fixation_pretension`); the held command against
    :func:`~eye_gym.plant.pretension.fixation_hold` and against Eq. (22)'s pretension, both at
    the reached orientation; its tensions against f_0. The static-friction dead zone
    (:class:`eye_gym.params.PlantParams`, |tau| < 5 mN m) lets a hold off the exact equilibrium
    stand still, so ``tau_end_max`` (the largest elastic-torque component, N m, of the final
    state and command) and ``drift_deg`` (how far the gaze moves in ``drift_ms`` holding the
    last command after the window) say how much of a lower fixation cost is such a hold.

    Args:
        records: :class:`~eye_gym.evaluation.SaccadeRecord` list.
        plant: the plant they were played on.
        cost: their :class:`~eye_gym.cost.CostParams` (its ``fixation_tension``).
        theta, margin, u_max: Eq. (22)'s theta (rad), the minimum tension (N), the motor bound.
        drift_ms: how long the last command is held on after the window (ms).

    Returns:
        dict: ``rows`` per saccade and ``summary`` (means over saccades: |psi - psi*| deg,
        max |u - u_fix| and max |u - u_eq22| rad, the end tensions' RMS deviation from f_0 (N)
        and the optimum's at the same orientation, the end torque (N m) and the drift (deg)).
    """
    f0 = cost.fixation_tension
    rows = []
    for rec in records:
        q = rot.quat_canonical(rec.quat[-1])
        az, el = (float(x) for x in rot.gaze_to_azel(rot.gaze_direction(q)))
        qL = rot.listing_quat(az, el)
        d = rot.quat_mul(rot.quat_conj(qL), q)  # = rotation about x by psi (same gaze)
        psi = float(np.degrees(2 * np.arctan2(d[1], d[0])))
        opt = fixation_pretension(plant, az, el, f0, margin, u_max)
        u_fix, f_fix, J_fix = fixation_hold(plant, q, f0, margin, u_max)
        try:
            u_eq = plant.pretension(q, theta=theta, u_max=u_max)
        except ValueError:
            u_eq = np.full(6, np.nan)
        u_end = np.asarray(rec.commands[-1], float)
        f_end = np.asarray(rec.tension[-1], float)
        # after the window: the last command held on from the last state (the env's plant)
        s_end = np.concatenate([rec.quat[-1], rec.omega[-1], np.zeros(3)])
        after = plant.rollout(np.tile(u_end, (int(drift_ms / plant.dt / 1000.0), 1)), s_end)
        drift = float(rot.angle_between_deg(rot.gaze_direction(after.quat[-1]),
                                            rot.gaze_direction(rec.quat[-1])))
        tau = np.abs(plant.elastic_torque(q, u_end)).max()
        rows.append({"label": rec.label, "goal_azel": [float(x) for x in rec.goal_azel],
                     "end_azel": [az, el], "psi_deg": psi, "psi_opt_deg": opt["torsion_deg"],
                     "u_end": u_end.tolist(), "u_fix": u_fix.tolist(), "u_eq22": u_eq.tolist(),
                     "du_fix_max": float(np.max(np.abs(u_end - u_fix))),
                     "du_eq22_max": float(np.max(np.abs(u_end - u_eq))),
                     "f_rms_dev": float(np.sqrt(np.mean((f_end - f0) ** 2))),
                     "f_rms_dev_opt": float(np.sqrt(J_fix / 6.0)),
                     "J_F_end": float(np.sum((f_end - f0) ** 2)), "J_F_opt": float(J_fix),
                     "tau_end_max": float(tau), "drift_deg": drift})
    keys = ("du_fix_max", "du_eq22_max", "f_rms_dev", "f_rms_dev_opt", "tau_end_max",
            "drift_deg")
    summ = {k: float(np.nanmean([r[k] for r in rows])) for k in keys}
    summ["abs_psi_minus_opt_deg"] = float(np.mean([abs(r["psi_deg"] - r["psi_opt_deg"])
                                                   for r in rows]))
    summ["n"] = len(rows)
    return {"rows": rows, "summary": summ}

