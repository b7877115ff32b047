"""The paper's analysis on the wrapped-cable plant against the straight one (issue 21, item 3).

    python -m eye_gym.experiments.wrapped                        # -> docs/results/wrapped/
    python -m eye_gym.experiments.wrapped --jobs 2 --reuse       # reuse results/wrapped/ records

On each plant, :data:`PLANTS` (``PlantParams()``, the authors' straight cables, and
``PlantParams(cable_path="wrapped")``), every group (policy, set, sequence) is played through the
one episode runner (:func:`eye_gym.runner.run_group`: a fresh env and policy per group) on the
paper set and the held-out set, zero-initial and continuous, by:

* ``linear-qp``: the linearisation of that plant (:mod:`eye_gym.models.linear`; the wrapped
  cables' Jacobians are closed forms of the wrapped path geometry, checked here against central
  differences of the compiled plant);
* ``narx-sqp``: the NARX trained on that plant (:func:`eye_gym.models.narx.default_weights`
  picks ``narx_default`` or ``narx_wrapped`` by the plant's digest);
* ``plant-sqp``: the optimum on that plant, the reference of every gap; ``plant-sqp-chain`` in
  the continuous groups, the reference of narx-sqp there (both chain state and command from
  one saccade to the next, the paper's NARX protocol);
* the RL agent trained on that plant (:data:`RL_AGENTS`: the shipped ``ppo``, and
  ``ppo-wrapped``, the same agent fine-tuned on the wrapped plant).

Every number comes from :mod:`eye_gym.analysis` (cost, gaps with their paired bootstrap
intervals, main sequence, Listing's plane of both populations, torsion per bin, pairing). Also
reported: the pretension at primary position (Eq. 22) and its tensions, the linearisation's
accuracy (the Jacobians against central differences, and Table I) on each plant, the NARX's
test accuracy on each plant's data, each model's predicted against paid cost, and the answer to
the paper's Conclusion: does narx-sqp's gap to the optimum grow less than linear-qp's when the
plant gets wrapping? (:func:`claim_rows`: the difference of the two gap growths, with a paired
bootstrap interval over saccades.)

Outputs (``--out``, default ``docs/results/wrapped``): ``report.md``, ``summary.json`` and one
CSV per table; the records (``--records``, default ``results/wrapped``, not committed) hold
``<plant>/records/<policy>_<set>_<sequence>.json``, which ``--reuse`` plays back when their
fingerprints match this run's (:func:`stored`).
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from functools import partial
from pathlib import Path

import numpy as np

from eye_gym import ENV_ID
from eye_gym.analysis.stats import CONFIDENCE, bootstrap_ci, relative_gap
from eye_gym.analysis.tables import analyse_records, optimality_gaps
from eye_gym.files import to_jsonable, write_csv, write_json
from eye_gym.params import CABLES, PlantParams
from eye_gym.runner import (
    GroupTask,
    fingerprint_differences,
    group_fingerprint,
    load_records,
    run_group_timed,
    save_records,
)
from eye_gym.saccade_sets import SaccadeSet, get_set, sequences_for

REPO = Path(__file__).resolve().parents[2]
DEFAULT_OUT = REPO / "docs" / "results" / "wrapped"
DEFAULT_RECORDS = REPO / "results" / "wrapped"

PLANTS: dict[str, dict] = {"straight": {}, "wrapped": {"cable_path": "wrapped"}}
"""Plant name -> the ``plant_params`` fields given to BioEye-v0 (the others the defaults)."""
RL_AGENTS: dict[str, str] = {"straight": "ppo", "wrapped": "ppo-wrapped"}
"""Plant name -> the RL agent trained on it (the ``"rl"`` controller)."""
CONTROLLERS: tuple[str, ...] = ("linear-qp", "narx-sqp", "plant-sqp", "plant-sqp-chain", "rl")
"""Controllers of the study; ``"rl"`` stands for the plant's own agent (:data:`RL_AGENTS`)."""
REFERENCE = "plant-sqp"
CHAIN_REFERENCE = "plant-sqp-chain"
SETS: tuple[str, ...] = ("paper", "heldout")
SEQUENCES: tuple[str, ...] = ("zero", "continuous")
CLAIM = ("narx-sqp", "linear-qp")
"""The Conclusion's comparison: the NARX controller against the linearised one."""
FD_CHECK = "linear-qp-fd"
"""linear-qp with the Jacobians of its linearisation by central differences of the compiled
plant (``method="fd"``) instead of the closed forms: the linearisation re-derived by
differentiation, played on the zero-initial groups beside the analytic one."""

_COST = {"plant-sqp": 10.0, "plant-sqp-chain": 10.0, "narx-sqp": 3.0, "linear-qp": 1.0}
"""Rough CPU per saccade (relative), so that the longest groups start first."""


# --- what runs ----------------------------------------------------------------------------------

def plant_params(plant: str) -> PlantParams:
    """The :class:`PlantParams` of a plant of :data:`PLANTS`."""
    if plant not in PLANTS:
        raise ValueError(f"plant must be one of {tuple(PLANTS)}, got {plant!r}")
    return PlantParams.from_dict(PLANTS[plant])


def env_kwargs(plant: str) -> dict:
    """BioEye-v0 keyword arguments of a plant (none for the default straight plant)."""
    plant_params(plant)
    return {"plant_params": dict(PLANTS[plant])} if PLANTS[plant] else {}


def policy_name(controller: str, plant: str) -> str:
    """The registry name of a controller of :data:`CONTROLLERS` on ``plant``."""
    return RL_AGENTS[plant] if controller == "rl" else controller


def chains(name: str) -> bool:
    """Whether a registry policy plays continuous sequences chained (``continuous_start ==
    "chain"``: state and last command carried over), so that its continuous reference is
    :data:`CHAIN_REFERENCE`."""
    from eye_gym.agents import registry

    spec = registry.POLICIES[name]
    if spec.kind != "optimal-control":
        return False
    return getattr(registry._load(spec), "continuous_start", "continuous") == "chain"


def reference_of(name: str, sequence: str) -> str:
    """The like-for-like optimum of a policy's group: :data:`CHAIN_REFERENCE` for a chaining
    policy's continuous sequences, else :data:`REFERENCE`."""
    return CHAIN_REFERENCE if sequence == "continuous" and chains(name) else REFERENCE


def study_sets(names: Sequence[str] = SETS, labels: Sequence[str] | None = None
               ) -> list[SaccadeSet]:
    """The saccade sets, optionally cut to the saccades with the given labels."""
    out = []
    for n in names:
        s = get_set(n)
        if labels is not None:
            s = SaccadeSet(s.name, tuple(x for x in s.saccades if x.label in labels), s.sequences,
                           s.description + f" (subset {', '.join(labels)})")
        out.append(s)
    return out


def group_tasks(plant: str, controllers: Sequence[str], sets: Sequence[SaccadeSet],
                sequences: Sequence[str], seed: int = 0, fd_check: bool = False
                ) -> dict[tuple, GroupTask]:
    """``{(plant, policy, set, sequence): GroupTask}``; ``plant-sqp-chain`` only in continuous
    groups (from primary it is plant-sqp); with ``fd_check`` also :data:`FD_CHECK` in the
    zero-initial groups."""
    import gymnasium as gym

    from eye_gym.agents import registry

    make_env = partial(gym.make, ENV_ID, **env_kwargs(plant))
    out = {}
    runs = [(policy_name(c, plant), policy_name(c, plant), {}) for c in controllers]
    if fd_check:
        runs.append((FD_CHECK, "linear-qp", {"method": "fd"}))
    for name, registered, kwargs in runs:
        factory = partial(registry.make_policy, registered, seed=seed, **kwargs)
        for s in sets:
            for q in sequences_for(s, sequences):
                if (name == CHAIN_REFERENCE and q != "continuous") or \
                        (name == FD_CHECK and q != "zero"):
                    continue
                out[(plant, name, s.name, q)] = GroupTask(make_env, factory, name, s, q, seed)
    return out


def record_file(records: Path, key: tuple) -> Path:
    """Where the records of group ``key`` = (plant, policy, set, sequence) are kept (the layout
    of ``evaluate.py``'s output folders, one per plant)."""
    plant, name, set_name, seq = key
    return Path(records) / plant / "records" / f"{name}_{set_name}_{seq}.json"


def stored(records: Path, key: tuple, task: GroupTask, env) -> list | None:
    """The kept records of a group when their fingerprint is the one this task records
    (:func:`eye_gym.runner.group_fingerprint`: the same saccades, env, plant, cost and
    policy), else None."""
    path = record_file(records, key)
    if not path.is_file():
        return None
    recs = load_records(path)
    if not recs or any(r.fingerprint != recs[0].fingerprint for r in recs):
        return None
    expected = group_fingerprint(env, task.make_policy(), task.saccades, task.sequence,
                                 task.seed, policy_name=task.policy_name)
    return recs if not fingerprint_differences(recs[0].fingerprint, expected) else None


def play(tasks: dict[tuple, GroupTask], jobs: int = 1, records: Path | None = None,
         reuse: bool = False, say: Callable[[str], None] = print) -> dict[tuple, list]:
    """The records of every task: with ``reuse``, those kept in ``records`` whose fingerprint
    matches (:func:`stored`); the others played, the longest first, in ``jobs`` worker
    processes (each group with a fresh env and policy, so the records do not depend on where
    or in which order they ran), and kept in ``records`` when given."""
    import gymnasium as gym

    out: dict[tuple, list] = {}
    if reuse and records is not None:
        envs: dict[str, object] = {}
        for key, task in tasks.items():
            env = envs.setdefault(key[0], gym.make(ENV_ID, **env_kwargs(key[0])))
            recs = stored(records, key, task, env)
            if recs is not None:
                out[key] = recs
                say(f"  reused {' '.join(key[:2])} {key[2]}/{key[3]} ({len(recs)} saccades)")
    todo = sorted((k for k in tasks if k not in out),
                  key=lambda k: -_COST.get(k[1], 0.5) * len(tasks[k].saccades)
                  * (1.7 if k[0] == "wrapped" else 1.0))

    def done(k: tuple, recs: list, seconds: float) -> None:
        out[k] = recs
        if records is not None:
            save_records(record_file(records, k), recs)
        say(f"  [{len(out)}/{len(tasks)}] {k[0]} {k[1]} {k[2]}/{k[3]}: {len(recs)} saccades "
            f"in {seconds:.1f} s")

    if jobs == 1 or len(todo) <= 1:
        for k in todo:
            done(k, *run_group_timed(tasks[k]))
        return out
    # spawned workers: a clean interpreter each, with this process's sys.path (this checkout)
    with ProcessPoolExecutor(min(jobs, len(todo)),
                             mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(run_group_timed, tasks[k]): k for k in todo}
        try:
            for fut in as_completed(futures):
                done(futures[fut], *fut.result())
        except BaseException:
            for f in futures:
                f.cancel()
            raise
    return out


# --- analysis -----------------------------------------------------------------------------------

def analyse(results: dict[tuple, list]) -> dict[str, dict[str, dict]]:
    """``{plant: {policy: analyse_records(...)}}`` of the played records."""
    by: dict[str, dict[str, list]] = {}
    order = {p: i for i, p in enumerate(PLANTS)}  # the same order however the groups ran
    for key in sorted(results, key=lambda k: (order.get(k[0], len(order)), *k)):
        by.setdefault(key[0], {}).setdefault(key[1], []).extend(results[key])
    return {p: {n: analyse_records(r) for n, r in d.items()} for p, d in by.items()}


def gap_rows(analyses: dict[str, dict[str, dict]]) -> list[dict]:
    """:func:`eye_gym.analysis.tables.optimality_gaps` of every plant, to plant-sqp and, in the
    continuous groups, to plant-sqp-chain; each row with its ``plant``."""
    rows = []
    for plant, an in analyses.items():
        for ref in (REFERENCE, CHAIN_REFERENCE):
            rows += [{"plant": plant, **r} for r in optimality_gaps(an, reference=ref)]
    return rows


def _costs(analysis: dict, group: str) -> np.ndarray:
    """Per-saccade J of one group of an :func:`analyse_records` result, in set order."""
    ms = sorted(analysis["groups"][group]["metrics"], key=lambda m: m["index"])
    return np.array([m["J"] for m in ms], float)


def gap_growth(j_w, j_w_ref, j_s, j_s_ref, axis: int = -1):
    """Gap on the wrapped plant minus gap on the straight plant
    (:func:`eye_gym.analysis.stats.relative_gap` of each)."""
    return relative_gap(j_w, j_w_ref, axis=axis) - relative_gap(j_s, j_s_ref, axis=axis)


def growth_difference(a_w, a_w_ref, a_s, a_s_ref, b_w, b_w_ref, b_s, b_s_ref, axis: int = -1):
    """:func:`gap_growth` of controller a minus that of controller b."""
    return gap_growth(a_w, a_w_ref, a_s, a_s_ref, axis) - gap_growth(b_w, b_w_ref, b_s, b_s_ref,
                                                                     axis)


def claim_rows(analyses: dict[str, dict[str, dict]], pair: tuple[str, str] = CLAIM,
               seed: int = 0) -> list[dict]:
    """The Conclusion's test, per (set, sequence) group and over all of them together.

    For each controller of ``pair`` (narx-sqp, linear-qp) the gap to its like-for-like optimum
    (:func:`reference_of`) on each plant and its growth, wrapped minus straight; then the
    difference of the two growths (narx-sqp's minus linear-qp's: negative when narx-sqp's gap
    grows less, as the Conclusion says). Intervals: 95 % paired BCa bootstrap over saccades
    (:func:`eye_gym.analysis.stats.bootstrap_ci`): saccade i of every controller and plant is
    drawn together, so the goal-to-goal spread cancels.
    """
    a, b = pair
    s, w = analyses["straight"], analyses["wrapped"]
    groups = [g for g in s[a]["groups"] if g in s[b]["groups"] and g in w[a]["groups"]
              and g in w[b]["groups"]]
    data: dict[str, list[np.ndarray]] = {}
    for g in groups:
        seq = s[a]["groups"][g]["sequence"]
        arrays = []
        for name in pair:
            ref = reference_of(name, seq)
            arrays += [_costs(w[name], g), _costs(w[ref], g), _costs(s[name], g),
                       _costs(s[ref], g)]
        data[g] = arrays
    if len(groups) > 1:
        data["all"] = [np.concatenate([data[g][i] for g in groups]) for i in range(8)]
    rows = []
    for g, arr in data.items():
        ga = bootstrap_ci(arr[:4], gap_growth, paired=True, seed=seed)
        gb = bootstrap_ci(arr[4:], gap_growth, paired=True, seed=seed)
        d = bootstrap_ci(arr, growth_difference, paired=True, seed=seed)
        row = {"group": g, "n": len(arr[0]), "confidence": CONFIDENCE}
        for name, off, grow in ((a, 0, ga), (b, 4, gb)):
            key = name.replace("-", "_")
            row.update({f"{key}_reference": reference_of(name, _sequence(g)) if g != "all"
                        else "per group",
                        f"{key}_gap_straight": float(relative_gap(arr[off + 2], arr[off + 3])),
                        f"{key}_gap_wrapped": float(relative_gap(arr[off], arr[off + 1])),
                        f"{key}_growth": grow[0], f"{key}_growth_ci_low": grow[1],
                        f"{key}_growth_ci_high": grow[2]})
        row.update({"difference": d[0], "difference_ci_low": d[1], "difference_ci_high": d[2],
                    "verdict": _verdict(d, a, b)})
        rows.append(row)
    return rows


def _sequence(group: str) -> str:
    return group.split("/", 1)[1]


def _verdict(d: tuple[float, float, float], a: str, b: str) -> str:
    est, lo, hi = d
    if hi < 0:
        return f"{a}'s gap grows less than {b}'s (the Conclusion holds)"
    if lo > 0:
        return f"{a}'s gap grows more than {b}'s (the Conclusion does not hold)"
    return f"no difference resolved at {CONFIDENCE:.0%} (estimate {est:+.2%})"


def transition_rows(results: dict[tuple, list], names: Sequence[str] = CLAIM) -> list[dict]:
    """Where the gap grows: per (policy, group), the saccades on the wrapped plant during which
    a cable meets or leaves the globe (its wrapping, ``EyePlant.cable_paths``, changes between
    the start and any sample: the cable's stiffness jumps there) against the others, and the
    mean growth of the per-saccade gap (J - J_ref) / J_ref to the like-for-like optimum, wrapped
    minus straight, of each kind."""
    from eye_gym.plant import EyePlant

    plant = EyePlant(plant_params("wrapped"))
    rows = []
    for (p, name, set_name, seq), recs in sorted(results.items()):
        if p != "wrapped" or name not in names:
            continue
        ref = reference_of(name, seq)
        try:
            ws, wr = recs, results[("wrapped", ref, set_name, seq)]
            ss, sr = (results[("straight", n, set_name, seq)] for n in (name, ref))
        except KeyError:
            continue
        moved, growth = [], []
        for r, rr, q, qr in zip(ws, wr, ss, sr, strict=True):
            w0 = plant.cable_paths(r.start_quat)[3] > 0.0
            moved.append(any(((plant.cable_paths(x)[3] > 0.0) != w0).any() for x in r.quat))
            growth.append((r.J - rr.J) / rr.J - (q.J - qr.J) / qr.J)
        moved, growth = np.array(moved), np.array(growth)
        rows.append({"policy": name, "group": f"{set_name}/{seq}", "n": len(recs),
                     "n_transition": int(moved.sum()),
                     "growth_mean_transition": float(growth[moved].mean()) if moved.any()
                     else float("nan"),
                     "growth_mean_no_transition": float(growth[~moved].mean())
                     if (~moved).any() else float("nan")})
    return rows


def fd_rows(results: dict[tuple, list]) -> list[dict]:
    """linear-qp with finite-difference Jacobians (:data:`FD_CHECK`) against the analytic one,
    per (plant, group): the largest difference of J and of the commands over the saccades."""
    rows = []
    for (plant, name, set_name, seq), recs in sorted(results.items()):
        ref = results.get((plant, "linear-qp", set_name, seq))
        if name != FD_CHECK or ref is None:
            continue
        dJ = [abs(a.J - b.J) for a, b in zip(recs, ref, strict=True)]
        du = [float(np.abs(a.commands - b.commands).max()) if a.commands.shape ==
              b.commands.shape else float("inf") for a, b in zip(recs, ref, strict=True)]
        rows.append({"plant": plant, "group": f"{set_name}/{seq}", "n": len(recs),
                     "J_mean_fd": float(np.mean([r.J for r in recs])),
                     "J_mean_analytic": float(np.mean([r.J for r in ref])),
                     "max_abs_dJ": float(max(dJ)), "max_abs_dcommand_rad": float(max(du))})
    return rows


def model_error_rows(results: dict[tuple, list], names: Sequence[str] = CLAIM) -> list[dict]:
    """Planned against paid cost of the model-based controllers: per (plant, policy, group) the
    mean of the model's predicted J (``plan_info["J_pred"]``: the linear model's, the NARX's)
    and of the J the plant charged, and the mean relative miss (J - J_pred) / J."""
    rows = []
    for (plant, name, set_name, seq), recs in sorted(results.items()):
        if name not in names:
            continue
        pred = np.array([r.plan_info.get("J_pred", np.nan) for r in recs], float)
        paid = np.array([r.J for r in recs], float)
        rows.append({"plant": plant, "policy": name, "group": f"{set_name}/{seq}",
                     "n": len(recs), "J_pred_mean": float(np.nanmean(pred)),
                     "J_mean": float(paid.mean()),
                     "rel_miss_mean": float(np.nanmean((paid - pred) / paid)),
                     "rel_miss_abs_mean": float(np.nanmean(np.abs(paid - pred) / paid))})
    return rows


# --- plant, linearisation and NARX facts --------------------------------------------------------

SITES_AZEL: tuple[tuple[float, float], ...] = ((0.0, 0.0), (30.0, 0.0), (-15.0, 12.0))
"""Orientations (Listing's plane, deg) of the Jacobian check: primary, 30 deg right, oblique."""


def plant_facts(plant: str, table_one: bool = True) -> dict:
    """Pretension at primary (Eq. 22) and its tensions, rest lengths, which cables wrap there;
    the linearisation's analytic Jacobians against central differences of the compiled plant at
    :data:`SITES_AZEL`; and Table I (:func:`eye_gym.models.linear.table1`) when asked."""
    from eye_gym import rotations as rot
    from eye_gym.models import linear as LIN
    from eye_gym.plant import EyePlant

    p = EyePlant(plant_params(plant))
    u0 = p.pretension()
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    _, _, _, arc = p.cable_paths(q0)
    jac = []
    for az, el in SITES_AZEL:
        q = rot.listing_quat(az, el)
        u = p.pretension(q)
        A1, B1, _ = LIN.continuous_matrices(p, q, u, "analytic")
        A2, B2, _ = LIN.continuous_matrices(p, q, u, "fd")
        wraps = p.cable_paths(q)[3] > 0.0
        jac.append({"az_deg": az, "el_deg": el,
                    "wrapping": "+".join(c for c, x in zip(CABLES, wraps, strict=True) if x)
                    or "none",
                    "A_rel_err": float(np.abs(A1 - A2).max() / np.abs(A2).max()),
                    "B_rel_err": float(np.abs(B1 - B2).max() / np.abs(B2).max())})
    K_eta, K_u = LIN.torque_jacobians(p, q0, u0)
    out = {"plant": plant, "digest": p.params.digest(), "cable_path": p.params.cable_path,
           "pretension_rad": u0.tolist(), "tension_N": p.tension(q0, u0).tolist(),
           "rest_length_m": p.params.rest_length.tolist(),
           "wrapping_at_primary": [c for c, x in zip(CABLES, arc > 0.0, strict=True) if x],
           "stiffness_primary_Nm_per_rad": (-K_eta).tolist(), "jacobian_check": jac}
    if table_one:
        t0 = time.perf_counter()
        out["table_I"] = LIN.table1(p)
        out["table_I"]["seconds"] = round(time.perf_counter() - t0, 1)
    return out


def narx_facts(plant: str) -> dict:
    """The NARX weights narx-sqp uses on ``plant`` and their test-split accuracy (from the
    weights' metadata, computed by :mod:`eye_gym.models.narx_train` on that plant's data)."""
    from eye_gym.models.narx import default_weights, load_narx

    params = plant_params(plant)
    path = default_weights(params)
    meta = load_narx(path, plant_params=params).meta
    test = meta["metrics"]["test"]
    one, free = test["onestep"], test["free_run"]
    f300 = free["300ms"]
    return {"plant": plant, "weights": str(path.relative_to(REPO)) if path.is_relative_to(REPO)
            else str(path), "bytes": path.stat().st_size, "plant_digest": meta["plant_digest"],
            "command": meta.get("command"), "train_s": meta["training"].get("train_s"),
            "coverage_deg": meta.get("coverage_deg"),
            "onestep_rmse_r_deg": float(np.degrees(2 * np.arctan(one["rmse_r_rad2"]))),
            "onestep_r2_increment_min": float(min(one["r2_increment"].values())),
            "free_run_300ms_rmse_deg": f300["rmse_deg"],
            "free_run_300ms_final_err_deg_median": f300["final_abs_err_deg_median"],
            "free_run_300ms_final_err_deg_p90": f300["final_abs_err_deg_p90"],
            "free_run_300ms_r2_min": float(min(f300["r2"].values())),
            "free_run_99ms_rmse_deg": free["99ms"]["rmse_deg"]}


# --- the tables ---------------------------------------------------------------------------------

def _fmt_gap(r: dict | None) -> str:
    if r is None:
        return "-"
    return (f"{r['J_mean']:.3f} ({r['gap_of_means']:+.1%} [{r['gap_ci_low']:+.1%}, "
            f"{r['gap_ci_high']:+.1%}])")


def _pairing_text(pairing: list[dict], dirs: Sequence[str] = ("R", "L", "U", "D")) -> str:
    return "; ".join(f"{r['direction']}: {r['agonists'] or '-'} / {r['antagonists'] or '-'}"
                     for r in pairing if r["direction"] in dirs)


def study_table(analyses: dict[str, dict[str, dict]], gaps: list[dict],
                controllers: Sequence[str] = CONTROLLERS) -> list[dict]:
    """The one table, straight against wrapped: a row per (controller, plant) with J and the gap
    to plant-sqp per group (narx-sqp's continuous groups also to plant-sqp-chain), the main
    sequence (each set's sequences pooled), Listing's plane and Table III's torsion per bin of
    both populations, and the pairing (paper set, zero-initial)."""
    by = {(r["plant"], r["policy"], r["group"], r["reference"]): r for r in gaps}
    rows = []
    for c in controllers:
        for plant in analyses:
            name = policy_name(c, plant)
            an = analyses[plant].get(name)
            if an is None:
                continue
            row: dict = {"controller": c if c != "rl" else "rl (ppo / ppo-wrapped)",
                         "policy": name, "plant": plant}
            for g, grp in an["groups"].items():
                ref = reference_of(name, grp["sequence"])
                r = by.get((plant, name, g, REFERENCE))
                row[f"J {g}"] = grp["summary"]["J"]["mean"]
                if name != REFERENCE:
                    row[f"gap {g}"] = r["gap_of_means"] if r else float("nan")
                    row[f"gap {g} CI"] = [r["gap_ci_low"], r["gap_ci_high"]] if r else None
                if ref != REFERENCE and name != ref:
                    rc = by.get((plant, name, g, ref))
                    row[f"gap {g} to {ref}"] = rc["gap_of_means"] if rc else float("nan")
                    row[f"gap {g} to {ref} CI"] = [rc["gap_ci_low"], rc["gap_ci_high"]] \
                        if rc else None
            for set_name, pooled in an["pooled"].items():
                ms = pooled["main_sequence"]
                row[f"main sequence {set_name}"] = {
                    "D_a_ms_per_deg": ms["duration"]["a_ms_per_deg"],
                    "D_b_ms": ms["duration"]["b_ms"], "D_r2": ms["duration"]["r2"],
                    "Vpk_eta_deg_s": ms["peak_velocity"]["eta_deg_s"],
                    "Vpk_c_deg": ms["peak_velocity"]["c_deg"], "n": ms["n_used"]}
            for g, grp in an["groups"].items():
                for pop, P in grp["populations"].items():
                    lf = P["listing"]
                    row[f"listing {g} {pop}"] = {
                        "rotation_z_deg": lf["rotation_z_deg"],
                        "rotation_y_deg": lf["rotation_y_deg"], "rms_deg": lf["rms_deg"],
                        "torsion_per_bin": [{"bin": t["bin"], "n": t["n_saccades"],
                                             "std_deg": t["std_deg"], "max_deg": t["max_deg"]}
                                            for t in P["torsion_listing"]
                                            if t["bin"] != "outside"]}
                row[f"pairing {g}"] = [{k: x[k] for k in ("direction", "n_saccades",
                                                           "agonists", "antagonists",
                                                           "role_consistency")}
                                        for x in grp["pairing"]]
                s = grp["summary"]
                row[f"kinematics {g}"] = {"abs_error_deg": s["abs_error_deg"]["mean"],
                                          "duration_ms": s["duration_ms"]["mean"],
                                          "peak_velocity_deg_s": s["peak_velocity_deg_s"]["mean"],
                                          "slack_events": s["slack_events"]}
            rows.append(row)
    return rows


def _flat(rows: list[dict]) -> list[dict]:
    """The study table as flat CSV rows (nested cells as text)."""
    out = []
    for r in rows:
        flat = {}
        for k, v in r.items():
            if k.startswith("pairing "):
                flat[k] = _pairing_text(v, [x["direction"] for x in v])
            elif isinstance(v, dict):
                for kk, vv in v.items():
                    flat[f"{k} {kk}"] = vv if not isinstance(vv, list) else str(vv)
            elif isinstance(v, list):
                flat[k] = str(v)
            else:
                flat[k] = v
        out.append(flat)
    return out


def report(summary: dict) -> str:
    """``report.md`` of a :func:`run` summary."""
    rows, gaps, claims = summary["table"], summary["gaps"], summary["claim"]
    by = {(r["plant"], r["policy"], r["group"], r["reference"]): r for r in gaps}
    groups = [g for g in ("paper/zero", "paper/continuous", "heldout/zero", "heldout/continuous")
              if any(f"J {g}" in r for r in rows)]
    L = ["# The paper's analysis on the wrapped-cable plant, against the straight one", "",
         f"`{summary['command']}` ({summary['seconds']:.0f} s; issue 21, item 3; "
         "`eye_gym/experiments/wrapped.py`). Straight: `PlantParams()`, the authors' cables; "
         "wrapped: `PlantParams(cable_path=\"wrapped\")`. Gap = mean J / mean J of plant-sqp on "
         "the same plant - 1, 95% paired bootstrap CI over saccades; in continuous sequences "
         "narx-sqp chains state and command (the paper's protocol), so its like-for-like "
         "reference there is plant-sqp-chain (second line).", "",
         "## J and optimality gap", "",
         "| controller | plant | " + " | ".join(groups) + " |",
         "|---|---|" + "---|" * len(groups)]
    for r in rows:
        cells = []
        for g in groups:
            if f"J {g}" not in r:
                cells.append("-")
                continue
            if r["policy"] == REFERENCE:
                cells.append(f"{r[f'J {g}']:.3f}")
                continue
            txt = _fmt_gap(by.get((r["plant"], r["policy"], g, REFERENCE)))
            rc = by.get((r["plant"], r["policy"], g, CHAIN_REFERENCE))
            if rc is not None and r["policy"] != CHAIN_REFERENCE:
                txt += (f"<br>to chain {rc['gap_of_means']:+.1%} [{rc['gap_ci_low']:+.1%}, "
                        f"{rc['gap_ci_high']:+.1%}]")
            if r["policy"] == CHAIN_REFERENCE:
                txt = f"{r[f'J {g}']:.3f}"
            cells.append(txt)
        L.append(f"| {r['policy']} | {r['plant']} | " + " | ".join(cells) + " |")
    L += ["", "## Main sequence, Listing's plane, torsion, pairing (paper set)", "",
          "Main sequence: D = a A + b (ms) and Vpk = eta (1 - exp(-A/c)) (deg/s), both sequences "
          "pooled (human: 2.2-2.7 A + 21-23 ms, 600 (1 - exp(-A/6))). Listing: rotation of the "
          "fitted plane about z (deg) and the rms distance from it (deg), end orientations / "
          "trajectory samples. Torsion: Table III STD/max (deg) in Listing's coordinates per "
          "amplitude bin < 10, 10-20, 20-35 deg, trajectory samples (the paper's population) "
          "and end orientations. Pairing: agonists / antagonists per direction.", ""]
    for seq in ("zero", "continuous"):
        g = f"paper/{seq}"
        if not any(f"listing {g} end" in r for r in rows):
            continue
        L += [f"### paper / {seq}", "",
              "| controller | plant | main sequence (paper) | Listing rot z, rms: end / traj "
              "| torsion, trajectory samples | torsion, end orientations | error, duration, "
              "Vpk | pairing |", "|---|---|---|---|---|---|---|---|"]
        for r in rows:
            if r["policy"] == CHAIN_REFERENCE or f"listing {g} end" not in r:
                continue
            ms = r.get("main sequence paper", {})
            e, t = r[f"listing {g} end"], r[f"listing {g} trajectory"]

            def bins(x: dict) -> str:
                return ", ".join(f"{b['std_deg']:.2f}/{b['max_deg']:.2f}"
                                 for b in x["torsion_per_bin"])

            k = r[f"kinematics {g}"]
            L.append(f"| {r['policy']} | {r['plant']} | D = {ms.get('D_a_ms_per_deg', np.nan):.2f}"
                     f" A + {ms.get('D_b_ms', np.nan):.1f}; Vpk = "
                     f"{ms.get('Vpk_eta_deg_s', np.nan):.0f} (c {ms.get('Vpk_c_deg', np.nan):.1f})"
                     f" | {e['rotation_z_deg']:+.2f}, {e['rms_deg']:.2f} / "
                     f"{t['rotation_z_deg']:+.2f}, {t['rms_deg']:.2f} | {bins(t)} | {bins(e)} | "
                     f"{k['abs_error_deg']:.2f} deg, {k['duration_ms']:.0f} ms, "
                     f"{k['peak_velocity_deg_s']:.0f} deg/s | {_pairing_text(r[f'pairing {g}'])} "
                     "|")
        L.append("")
    L += ["## The Conclusion's claim", "",
          "> As the nonlinear neural-network approach does not critically depend on the details "
          "of the model to be learned, future improvements that introduce more complexity and "
          "realism to the system are better approximated by this method, as the linearized "
          "analytic approximations will become increasingly tedious.", "",
          "Growth = gap on the wrapped plant - gap on the straight plant (percentage points); "
          "difference = narx-sqp's growth - linear-qp's (negative: narx-sqp's gap grows less, "
          "as claimed). Paired bootstrap over saccades (every controller and plant of saccade i "
          "drawn together); `all` pools the groups' saccades.", "",
          "| group | n | narx-sqp gap straight -> wrapped | growth [CI] | linear-qp gap straight "
          "-> wrapped | growth [CI] | difference [CI] | verdict |",
          "|---|---|---|---|---|---|---|---|"]
    for c in claims:
        L.append(f"| {c['group']} | {c['n']} | {c['narx_sqp_gap_straight']:+.1%} -> "
                 f"{c['narx_sqp_gap_wrapped']:+.1%} | {c['narx_sqp_growth']:+.1%} "
                 f"[{c['narx_sqp_growth_ci_low']:+.1%}, {c['narx_sqp_growth_ci_high']:+.1%}] | "
                 f"{c['linear_qp_gap_straight']:+.1%} -> {c['linear_qp_gap_wrapped']:+.1%} | "
                 f"{c['linear_qp_growth']:+.1%} [{c['linear_qp_growth_ci_low']:+.1%}, "
                 f"{c['linear_qp_growth_ci_high']:+.1%}] | {c['difference']:+.1%} "
                 f"[{c['difference_ci_low']:+.1%}, {c['difference_ci_high']:+.1%}] | "
                 f"{c['verdict']} |")
    L += ["", "Planned against paid cost (the model's predicted J against the plant's; "
          "`plan_info[\"J_pred\"]`):", "",
          "| policy | plant | group | mean J_pred | mean J | mean (J - J_pred) / J | mean "
          "abs |", "|---|---|---|---|---|---|---|"]
    for m in summary["model_error"]:
        L.append(f"| {m['policy']} | {m['plant']} | {m['group']} | {m['J_pred_mean']:.4f} | "
                 f"{m['J_mean']:.4f} | {m['rel_miss_mean']:+.2%} | {m['rel_miss_abs_mean']:.2%} |")
    if summary.get("transitions"):
        L += ["", "Where the gaps grow: saccades on the wrapped plant during which a cable meets "
              "or leaves the globe (its stiffness jumps there) against the others, and the mean "
              "growth of the per-saccade gap (J - J_ref) / J_ref, wrapped minus straight:", "",
              "| policy | group | saccades with a transition | mean growth, with | without |",
              "|---|---|---|---|---|"]
        for t in summary["transitions"]:
            L.append(f"| {t['policy']} | {t['group']} | {t['n_transition']} of {t['n']} | "
                     f"{t['growth_mean_transition']:+.2%} | "
                     f"{t['growth_mean_no_transition']:+.2%} |")
    if summary.get("fd_check"):
        L += ["", "linear-qp with its linearisation's Jacobians by central differences of the "
              "compiled plant (`method=\"fd\"`) instead of the closed forms, zero-initial:", "",
              "| plant | group | n | mean J, fd / analytic | max abs dJ | max abs d command "
              "(rad) |",
              "|---|---|---|---|---|---|"]
        for f in summary["fd_check"]:
            L.append(f"| {f['plant']} | {f['group']} | {f['n']} | {f['J_mean_fd']:.4f} / "
                     f"{f['J_mean_analytic']:.4f} | {f['max_abs_dJ']:.1e} | "
                     f"{f['max_abs_dcommand_rad']:.1e} |")
    L += ["", "## The plants: pretension, linearisation, NARX", ""]
    L += ["| | " + " | ".join(p["plant"] for p in summary["plants"]) + " |",
          "|---|" + "---|" * len(summary["plants"])]

    def row(label: str, f) -> None:
        L.append(f"| {label} | " + " | ".join(f(p) for p in summary["plants"]) + " |")

    row("digest", lambda p: f"`{p['digest']}`")
    row("pretension at primary, IR MR SR LR IO SO (rad)",
        lambda p: " ".join(f"{x:.4f}" for x in p["pretension_rad"]))
    row("tensions there (N)", lambda p: " ".join(f"{x:.2f}" for x in p["tension_N"]))
    row("cables wrapping at primary", lambda p: "+".join(p["wrapping_at_primary"]) or "none")
    row("passive stiffness diag at primary (N m/rad)",
        lambda p: " ".join(f"{p['stiffness_primary_Nm_per_rad'][i][i]:.3f}" for i in range(3)))
    row("linearisation, analytic vs central differences (max rel. error of A, B over "
        f"{len(SITES_AZEL)} sites)",
        lambda p: f"{max(j['A_rel_err'] for j in p['jacobian_check']):.1e}, "
                  f"{max(j['B_rel_err'] for j in p['jacobian_check']):.1e}")
    if all("table_I" in p for p in summary["plants"]):
        def lim(x: float) -> str:
            return f"{x:.1f}" if np.isfinite(x) else "> 60"

        for site, where in (("primary", "primary"), ("ecc30", "30 deg right")):
            row(f"Table I: orientation limit (5 % error), worst / median of 26 directions, "
                f"{where} (deg; paper {7.85 if site == 'primary' else 5.89})",
                lambda p, site=site: f"{lim(p['table_I'][site]['orientation_worst_deg'])} / "
                                     f"{lim(p['table_I'][site]['orientation_median_deg'])}")
        row("Table I: velocity limit (deg/s), primary / 30 deg",
            lambda p: " / ".join("no max" if not np.isfinite(p['table_I'][s]['velocity_worst_dps'])
                                 else f"{p['table_I'][s]['velocity_worst_dps']:.0f}"
                                 for s in ("primary", "ecc30")))
    nx = {n["plant"]: n for n in summary["narx"]}
    if nx:
        def nrow(label: str, f) -> None:
            L.append(f"| {label} | " + " | ".join(f(nx[p["plant"]]) if p["plant"] in nx else "-"
                                                  for p in summary["plants"]) + " |")

        nrow("NARX weights (bytes)", lambda n: f"`{n['weights']}` ({n['bytes']:,})")
        nrow("NARX test one-step RMSE of r (deg), min R^2 of the increments",
             lambda n: f"{n['onestep_rmse_r_deg']:.4f}, {n['onestep_r2_increment_min']:.4f}")
        nrow("NARX free-running 99 ms RMSE r_x, r_y, r_z (deg)",
             lambda n: ", ".join(f"{v:.2f}" for v in n["free_run_99ms_rmse_deg"].values()))
        nrow("NARX free-running 300 ms RMSE r_x, r_y, r_z (deg)",
             lambda n: ", ".join(f"{v:.2f}" for v in n["free_run_300ms_rmse_deg"].values()))
        nrow("NARX free-running 300 ms final error median / p90 (deg), min R^2",
             lambda n: f"{n['free_run_300ms_final_err_deg_median']:.2f} / "
                       f"{n['free_run_300ms_final_err_deg_p90']:.2f}, "
                       f"{n['free_run_300ms_r2_min']:.4f}")
        nrow("NARX data coverage 1st-99th pct, horizontal / vertical / torsion (deg)",
             lambda n: " / ".join(f"{v[1]:.0f}..{v[2]:+.0f}" for v in
                                  (n["coverage_deg"]["horizontal_z"],
                                   n["coverage_deg"]["vertical_y"],
                                   n["coverage_deg"]["torsion_x"])))
    L += ["", "Files: `summary.json` (everything), `table.csv` (the study table), `gaps.csv`, "
          "`claim.csv`, `model_error.csv`, `transitions.csv`, `fd_check.csv`, "
          "`plants.json`.", ""]
    return "\n".join(L)


# --- the run ------------------------------------------------------------------------------------

def run(out: Path | None = DEFAULT_OUT, *, sets: Sequence[SaccadeSet] | None = None,
        sequences: Sequence[str] = SEQUENCES, controllers: Sequence[str] = CONTROLLERS,
        plants: Sequence[str] = tuple(PLANTS), jobs: int = 1,
        records: Path | None = DEFAULT_RECORDS, reuse: bool = False, table_one: bool = True,
        fd_check: bool = True, seed: int = 0, command: str = "",
        say: Callable[[str], None] = print) -> dict:
    """Play every group, analyse, and write the report (``out`` None: nothing written).

    Returns:
        The summary (``results``: the records by (plant, policy, set, sequence); ``analyses``;
        ``gaps``; ``table``; ``claim``; ``model_error``; ``plants``; ``narx``).
    """
    t0 = time.perf_counter()
    sets = study_sets() if sets is None else list(sets)
    tasks: dict[tuple, GroupTask] = {}
    for plant in plants:
        tasks.update(group_tasks(plant, controllers, sets, sequences, seed,
                                 fd_check and "linear-qp" in controllers))
    say(f"wrapped-cable study: {len(tasks)} groups on {', '.join(plants)}; "
        f"{', '.join(f'{s.name} ({len(s)})' for s in sets)}; {jobs} job(s)")
    results = play(tasks, jobs, records, reuse, say)
    analyses = analyse({k: v for k, v in results.items() if k[1] != FD_CHECK})
    gaps = gap_rows(analyses)
    summary = {"command": command or "eye_gym.experiments.wrapped.run()",
               "results": results, "analyses": analyses, "gaps": gaps,
               "table": study_table(analyses, gaps, controllers),
               "claim": claim_rows(analyses, seed=seed) if set(CLAIM) <= set(controllers)
               and {"straight", "wrapped"} <= set(plants) else [],
               "model_error": model_error_rows(results), "fd_check": fd_rows(results),
               "transitions": transition_rows(results) if {"straight", "wrapped"} <= set(plants)
               else [],
               "plants": [plant_facts(p, table_one) for p in plants],
               "narx": [narx_facts(p) for p in plants] if "narx-sqp" in controllers else []}
    summary["seconds"] = time.perf_counter() - t0
    if out is not None:
        write(out, summary)
    return summary


def write(out: Path, summary: dict) -> None:
    """``report.md``, ``summary.json`` and the CSVs of a :func:`run` summary in ``out``."""
    out = Path(out)
    (out / "report.md").parent.mkdir(parents=True, exist_ok=True)
    from eye_gym.files import atomic_write

    atomic_write(out / "report.md", report(summary))
    keep = {k: v for k, v in summary.items() if k not in ("results", "analyses")}
    write_json(out / "summary.json", to_jsonable(keep, max_size=10**6))
    write_csv(out / "table.csv", _flat(summary["table"]))
    write_csv(out / "gaps.csv", summary["gaps"])
    write_csv(out / "claim.csv", summary["claim"])
    write_csv(out / "model_error.csv", summary["model_error"])
    write_csv(out / "fd_check.csv", summary["fd_check"])
    write_csv(out / "transitions.csv", summary["transitions"])
    write_json(out / "plants.json", to_jsonable({"plants": summary["plants"],
                                                 "narx": summary["narx"]}, max_size=10**6))


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m eye_gym.experiments.wrapped",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("-f", "--out", type=Path, default=DEFAULT_OUT, help="report folder")
    ap.add_argument("--records", type=Path, default=DEFAULT_RECORDS,
                    help="records folder (one sub-folder per plant)")
    ap.add_argument("--reuse", action="store_true",
                    help="reuse the records in --records whose fingerprints match")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes")
    ap.add_argument("--no-table-one", action="store_true", help="skip Table I (~10 s a plant)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    import os

    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")  # one thread per worker process, as evaluate.py
    if args.jobs < 1:
        ap.error(f"argument --jobs: must be >= 1, got {args.jobs}")
    cmd = "python -m eye_gym.experiments.wrapped " + " ".join(
        sys.argv[1:] if argv is None else list(argv))
    s = run(args.out, jobs=args.jobs, records=args.records, reuse=args.reuse,
            table_one=not args.no_table_one, seed=args.seed, command=cmd.strip())
    print(report(s))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
