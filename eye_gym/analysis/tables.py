"""The paper's numbers (with their source) and the assembly of our tables from saccade records.

:func:`analyse_records` turns one policy's :class:`eye_gym.evaluation.SaccadeRecord` list into
per-saccade metrics and per-(set, sequence) tables: cost terms, accuracy, Listing's plane
(Table III, over the end orientations and over the trajectory samples:
:func:`eye_gym.analysis.listing.population_tables`), relative error and straightness
(Table IV), main sequence, pairing. Table IV and
the main sequence are also pooled over the sequences of a set, as the paper pools its two
sequences. :func:`format_policy_report` prints them beside the paper's own numbers.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from eye_gym import rotations as rot
from eye_gym.analysis.listing import AMPLITUDE_BINS_DEG, POPULATIONS, bin_label, population_tables
from eye_gym.analysis.main_sequence import HUMAN_MAIN_SEQUENCE, main_sequence
from eye_gym.analysis.metrics import saccade_metrics, with_start
from eye_gym.analysis.pairing import pairing_by_direction, pulse_step
from eye_gym.analysis.stats import CONFIDENCE, SEED, gap_ci, iqm, iqm_ci

SOURCE = "Javanmard Alitappeh et al., arXiv 2203.00488 (shared/seeds/000_f144de467d1bc67d.txt)"

PAPER: dict = {
    "table_I": {
        "source": f"{SOURCE}, Table I: largest perturbation (deg) with linear-model error < 5%",
        "orientation_deg": {"origin": 7.85, "ecc30": 5.89},
        "velocity": {"origin": "no max", "ecc30": "no max"},
    },
    "table_II": {
        "source": f"{SOURCE}, Table II: cost weights lambda_A, lambda_D, lambda_E",
        "linear": (0.33, 1.00, 0.67), "nonlinear": (1.00, 0.04, 0.002),
    },
    "table_III": {
        "source": f"{SOURCE}, Table III: torsion STD and max (deg) in Listing's coordinates",
        # sequence -> bin -> controller -> (STD, max)
        "zero": {"<10": {"linear": (0.10, 0.19), "nonlinear": (0.12, 0.3)},
                 "10-20": {"linear": (0.41, 0.93), "nonlinear": (0.24, 1.2)},
                 "20-35": {"linear": (1.64, 3.49), "nonlinear": (0.18, 0.69)}},
        "continuous": {"<10": {"linear": (0.16, 0.64), "nonlinear": (0.32, 0.96)},
                       "10-20": {"linear": (0.59, 1.94), "nonlinear": (0.58, 1.71)},
                       "20-35": {"linear": (0.82, 1.71), "nonlinear": (0.67, 1.3)}},
    },
    "table_IV": {
        "source": f"{SOURCE}, Table IV: mean and STD, both sequences pooled",
        "rel_error": {"linear": (0.08, 0.07), "nonlinear": (0.12, 0.07)},
        "straightness": {"linear": (0.98, 0.025), "nonlinear": (0.81, 0.22)},
    },
    "listing_rotation_z_deg": {
        "source": f"{SOURCE}, Fig. 10 caption (continuous) and supplementary Fig. 18 caption "
                  "(zero-initial); the Discussion instead says 'a small leftward rotation of "
                  "4-10 deg around the z-axis'",
        "zero": {"linear": 1.45, "nonlinear": 15.2},
        "continuous": {"linear": 2.15, "nonlinear": 18.11},
    },
    "fig7": {"source": f"{SOURCE}, Fig. 7 bottom: 22 deg rightward saccade, linear controller",
             "optimal_T_ms": 147.0, "durations_ms": (30.0, 210.0), "n_durations": 10},
    "human": HUMAN_MAIN_SEQUENCE,
    "human_undershoot": {"rel_error": 0.10, "source": "paper Section VII-C, eye-plant.md"},
    "human_accel_time_ms": {"range": (20.0, 25.0), "source": "paper Section II-B"},
}

MIN_MOVEMENT_DEG = 0.5
"""Saccades that move the gaze less than this (deg) are left out of the main-sequence fits."""


def _ms(x: Sequence[float]) -> dict:
    a = np.asarray([v for v in x if v is not None], float)
    a = a[np.isfinite(a)]
    if len(a) == 0:
        return {"mean": float("nan"), "std": float("nan"), "n": 0}
    return {"mean": float(a.mean()), "std": float(a.std()), "n": int(len(a))}


def record_metrics(rec) -> dict:
    """Per-saccade metrics of a record: :func:`saccade_metrics` plus cost, slack and timing."""
    m = saccade_metrics(rec.start_quat, rec.quat, rec.omega, rec.goal_azel, rec.dt_ms,
                        rec.cost_params, T=None)
    if m["T"] != rec.cost["T"]:
        raise RuntimeError(f"end sample mismatch: metrics {m['T']} vs cost {rec.cost['T']}")
    saz, sel = rec.start_azel
    return {
        "policy": rec.policy, "set": rec.set_name, "sequence": rec.sequence, "index": rec.index,
        "label": rec.label, "goal_az_deg": float(rec.goal_azel[0]),
        "goal_el_deg": float(rec.goal_azel[1]), "start_az_deg": saz, "start_el_deg": sel,
        **m,
        "J": rec.J, "J_duration": rec.cost["J_duration"], "J_accuracy": rec.cost["J_accuracy"],
        "J_energy": rec.cost["J_energy"],
        "cost_duration": rec.weighted["duration"], "cost_accuracy": rec.weighted["accuracy"],
        "cost_energy": rec.weighted["energy"], "reward_sum": rec.reward_sum,
        "slack_samples": rec.slack_samples, "min_tension_N": rec.min_tension,
        "is_success": bool(rec.info.get("is_success", False)),
        "plan_time_s": rec.plan_time_s, "act_time_s": rec.act_time_s,
    }


def summary_of(metrics: Sequence[dict]) -> dict:
    """Mean/STD of the cost terms and kinematics of a list of per-saccade metrics."""
    keys = ("J", "cost_duration", "cost_accuracy", "cost_energy", "abs_error_deg", "rel_error",
            "final_error_deg", "duration_ms", "amplitude_deg", "peak_velocity_deg_s",
            "skewness", "accel_time_ms", "torsion_max_deg", "plan_time_s")
    out = {k: _ms([m[k] for m in metrics]) for k in keys}
    out["straightness"] = _ms([m["straightness"] for m in metrics if m["oblique"]])
    out["n_saccades"] = len(metrics)
    out["slack_events"] = int(sum(m["slack_samples"] > 0 for m in metrics))
    out["slack_samples"] = int(sum(m["slack_samples"] for m in metrics))
    out["min_tension_N"] = float(min(m["min_tension_N"] for m in metrics)) if metrics \
        else float("nan")
    out["success_rate"] = float(np.mean([m["is_success"] for m in metrics])) if metrics \
        else float("nan")
    out["ended_rate"] = float(np.mean([m["ended"] for m in metrics])) if metrics \
        else float("nan")
    return out


def main_sequence_of(metrics: Sequence[dict]) -> dict:
    sel = [m for m in metrics if m["ended"] and m["amplitude_deg"] >= MIN_MOVEMENT_DEG]
    fits = main_sequence([m["amplitude_deg"] for m in sel], [m["duration_ms"] for m in sel],
                         [m["peak_velocity_deg_s"] for m in sel])
    fits["n_used"] = len(sel)
    return fits


def analyse_group(records: Sequence) -> dict:
    """Tables of one policy on one (set, sequence): see the module docstring."""
    if not records:
        raise ValueError("no records to analyse")
    metrics = [record_metrics(r) for r in records]
    r_all = [with_start(rot.quat_to_rotvec(r.start_quat), r.rotvec) for r in records]
    amps = [m["target_amplitude_deg"] for m in metrics]
    pulses = [pulse_step(r.commands, r.u_hold, m["T"], r.dt_ms)
              for r, m in zip(records, metrics, strict=True)]
    for m, p in zip(metrics, pulses, strict=True):
        m["agonists"] = "+".join(x["motor"] for x in p if x["role"] == "agonist")
        m["antagonists"] = "+".join(x["motor"] for x in p if x["role"] == "antagonist")
    return {
        "policy": records[0].policy, "set": records[0].set_name,
        "sequence": records[0].sequence, "n": len(records),
        "metrics": metrics,
        "summary": summary_of(metrics),
        # Listing's plane and Table III over the end orientations and the trajectory samples
        "populations": population_tables(r_all, amps),
        "main_sequence": main_sequence_of(metrics),
        "pairing": pairing_by_direction([m["direction_deg"] for m in metrics], pulses),
        "pulses": [[{k: v for k, v in x.items()} for x in p] for p in pulses],
    }


def analyse_records(records: Sequence) -> dict:
    """All tables of one policy: ``groups`` keyed ``"set/sequence"`` and ``pooled`` keyed by
    set (Table IV and main sequence over the set's sequences together)."""
    groups: dict[str, list] = {}
    for r in records:
        groups.setdefault(f"{r.set_name}/{r.sequence}", []).append(r)
    out = {"groups": {k: analyse_group(v) for k, v in groups.items()}, "pooled": {}}
    by_set: dict[str, list[dict]] = {}
    for g in out["groups"].values():
        by_set.setdefault(g["set"], []).extend(g["metrics"])
    for s, ms in by_set.items():
        summ = summary_of(ms)
        out["pooled"][s] = {"n": len(ms),
                            "table_IV": {"rel_error": summ["rel_error"],
                                         "straightness": summ["straightness"]},
                            "summary": summ,
                            "main_sequence": main_sequence_of(ms)}
    return out


STARTS = {"zero": "same", "given": "same", "continuous": "own"}
"""Whether a group's saccades start where the reference's do: ``"same"`` (zero / given
sequences), or ``"own"`` (continuous: each policy starts where its own previous saccade ended,
so the gap compares the policy's whole sequence with the reference's, protocol against
protocol)."""


def optimality_gaps(analyses: dict[str, dict], reference: str = "plant-sqp",
                    seed: int = SEED) -> list[dict]:
    """Each policy's gap to the reference (default ``plant-sqp``, the true-plant optimum), per
    (set, sequence) group, with 95 % paired-bootstrap intervals over saccades
    (:mod:`eye_gym.analysis.stats`).

    Saccades are paired by their index in the set (the same goal). Columns: ``gap_of_means`` =
    mean J / mean J_ref - 1 and its interval ``gap_ci_low`` / ``gap_ci_high``; ``median_gap``,
    the median of the per-saccade gaps (J_i - J_ref,i) / J_ref,i; ``J_iqm`` (interquartile
    mean) with ``J_iqm_ci_low`` / ``J_iqm_ci_high``, and ``J_ref_iqm``; ``starts``
    (:data:`STARTS`). Empty when the reference policy was not run.
    """
    if reference not in analyses:
        return []
    ref = analyses[reference]["groups"]
    rows = []
    for pol, an in analyses.items():
        for key, g in an["groups"].items():
            if key not in ref:
                continue
            ref_j = {m["index"]: m["J"] for m in ref[key]["metrics"]}
            pairs = [(m["J"], ref_j[m["index"]]) for m in g["metrics"] if m["index"] in ref_j]
            if not pairs:
                continue
            j, jr = (np.array(x, float) for x in zip(*pairs, strict=True))
            gap, lo, hi = gap_ci(j, jr, seed=seed)
            q, qlo, qhi = iqm_ci(j, seed=seed)
            with np.errstate(divide="ignore", invalid="ignore"):
                per = (j - jr) / jr
            per = per[np.isfinite(per)]
            rows.append({"policy": pol, "reference": reference, "group": key, "set": g["set"],
                         "sequence": g["sequence"],
                         "starts": STARTS.get(g["sequence"], "own"), "n": len(j),
                         "J_mean": float(j.mean()), "J_ref_mean": float(jr.mean()),
                         "gap_of_means": gap, "gap_ci_low": lo, "gap_ci_high": hi,
                         "median_gap": float(np.median(per)) if len(per) else float("nan"),
                         "J_iqm": q, "J_iqm_ci_low": qlo, "J_iqm_ci_high": qhi,
                         "J_ref_iqm": float(iqm(jr)), "confidence": CONFIDENCE})
    return rows


def format_gaps(rows: Sequence[dict]) -> str:
    """The optimality-gap table as text (rows of :func:`optimality_gaps`)."""
    if not rows:
        return ""
    ref = rows[0]["reference"]
    conf = f"{rows[0]['confidence']:.0%}"
    lines = [f"== optimality gap to {ref}: mean J / mean J_ref - 1 and IQM of J, {conf} paired "
             "bootstrap CI over saccades ==",
             f"{'policy':12s} {'group':22s} {'starts':6s} {'n':>3s} {'gap [CI]':>26s} "
             f"{'median gap':>10s} {'IQM J [CI]':>26s}"]
    for r in rows:
        gap = f"{r['gap_of_means']:+.1%} [{r['gap_ci_low']:+.1%}, {r['gap_ci_high']:+.1%}]"
        q = f"{r['J_iqm']:.4g} [{r['J_iqm_ci_low']:.4g}, {r['J_iqm_ci_high']:.4g}]"
        lines.append(f"{r['policy']:12s} {r['group']:22s} {r['starts']:6s} {r['n']:3d} "
                     f"{gap:>26s} {r['median_gap']:+10.1%} {q:>26s}")
    lines.append("  starts: same = from the reference's starts; own = continuous sequence, "
                 "each policy from where its own previous saccade ended")
    return "\n".join(lines)


# --- flat tables (CSV/JSON) ---------------------------------------------------------------------

def _paper_iii(seq: str, bin_name: str) -> dict:
    t = PAPER["table_III"].get(seq, {}).get(bin_name)
    if t is None:
        return {}
    return {"paper_linear_std": t["linear"][0], "paper_linear_max": t["linear"][1],
            "paper_nonlinear_std": t["nonlinear"][0], "paper_nonlinear_max": t["nonlinear"][1]}


def flat_tables(analyses: dict[str, dict],
                gap_rows: Sequence[dict] | None = None) -> dict[str, list[dict]]:
    """Every table as a list of flat rows (one CSV each), with the paper's numbers beside;
    ``gap_rows``: :func:`optimality_gaps` of ``analyses`` if already computed."""
    t3, t4, summ, listing, ms, pair = [], [], [], [], [], []
    for pol, an in analyses.items():
        for key, g in an["groups"].items():
            for pop in POPULATIONS:
                P = g["populations"][pop]
                for row_l, row_b in zip(P["torsion_listing"], P["torsion_lab"], strict=True):
                    if row_l["bin"] == "outside" and row_l["n_saccades"] == 0:
                        continue
                    t3.append({"policy": pol, "group": key, "population": P["label"],
                               "bin": row_l["bin"], "n_saccades": row_l["n_saccades"],
                               "std_deg": row_l["std_deg"], "max_deg": row_l["max_deg"],
                               "lab_std_deg": row_b["std_deg"], "lab_max_deg": row_b["max_deg"],
                               **_paper_iii(g["sequence"], row_l["bin"])})
            s = g["summary"]
            summ.append({"policy": pol, "group": key, "n": s["n_saccades"],
                         **{f"{k}_{stat}": s[k][stat] for k in
                            ("J", "cost_duration", "cost_accuracy", "cost_energy",
                             "abs_error_deg", "rel_error", "duration_ms",
                             "peak_velocity_deg_s", "skewness", "straightness", "plan_time_s")
                            for stat in ("mean", "std")},
                         "slack_events": s["slack_events"], "slack_samples": s["slack_samples"],
                         "min_tension_N": s["min_tension_N"], "success_rate": s["success_rate"]})
            pr = PAPER["listing_rotation_z_deg"].get(g["sequence"], {})
            for pop in POPULATIONS:
                P = g["populations"][pop]
                listing.append({"policy": pol, "group": key, "population": P["label"],
                                **P["listing"],
                                "paper_linear_rotation_z_deg": pr.get("linear", float("nan")),
                                "paper_nonlinear_rotation_z_deg": pr.get("nonlinear",
                                                                         float("nan"))})
            for row in g["pairing"]:
                pair.append({"policy": pol, "group": key, **row})
        for set_name, p in an["pooled"].items():
            for k in ("rel_error", "straightness"):
                pp = PAPER["table_IV"][k]
                t4.append({"policy": pol, "set": set_name, "measure": k,
                           "mean": p["table_IV"][k]["mean"], "std": p["table_IV"][k]["std"],
                           "n": p["table_IV"][k]["n"],
                           "paper_linear_mean": pp["linear"][0],
                           "paper_linear_std": pp["linear"][1],
                           "paper_nonlinear_mean": pp["nonlinear"][0],
                           "paper_nonlinear_std": pp["nonlinear"][1]})
            f = p["main_sequence"]
            ms.append({"policy": pol, "set": set_name, "n_used": f["n_used"],
                       "D_a_ms_per_deg": f["duration"]["a_ms_per_deg"],
                       "D_b_ms": f["duration"]["b_ms"], "D_r2": f["duration"]["r2"],
                       "Vpk_eta_deg_s": f["peak_velocity"]["eta_deg_s"],
                       "Vpk_c_deg": f["peak_velocity"]["c_deg"],
                       "Vpk_r2": f["peak_velocity"]["r2"],
                       "VpkD_slope": f["vpk_d"]["slope"], "VpkD_r2": f["vpk_d"]["r2"],
                       "human_D_carpenter": "2.2 A + 21", "human_D_shadmehr": "2.7 A + 23",
                       "human_Vpk_dai": "600 (1 - exp(-A/6))"})
    return {"table_III": t3, "table_IV": t4, "summary": summ, "listing": listing,
            "main_sequence": ms, "pairing": pair,
            "optimality_gap": list(optimality_gaps(analyses) if gap_rows is None
                                   else gap_rows)}


# --- text report --------------------------------------------------------------------------------

def _pm(d: dict, fmt: str = ".3g") -> str:
    if not d or d.get("n", 0) == 0 or not np.isfinite(d["mean"]):
        return "n/a"
    return f"{d['mean']:{fmt}} +/- {d['std']:{fmt}}"


def format_group(g: dict) -> str:
    s = g["summary"]
    seq = g["sequence"]
    lines = [f"== {g['policy']} | {g['set']} / {seq} ({g['n']} saccades) =="]
    lines.append(f"  J {_pm(s['J'])} | lambda*J_D {_pm(s['cost_duration'])} | lambda*J_A "
                 f"{_pm(s['cost_accuracy'])} | lambda*J_E {_pm(s['cost_energy'])}")
    lines.append(f"  abs error {_pm(s['abs_error_deg'])} deg | rel error {_pm(s['rel_error'])}"
                 f" | success {s['success_rate']:.0%} | ended by the 10% rule "
                 f"{s['ended_rate']:.0%}")
    lines.append(f"  duration {_pm(s['duration_ms'])} ms | peak velocity "
                 f"{_pm(s['peak_velocity_deg_s'])} deg/s | skewness {_pm(s['skewness'], '.2f')}"
                 f" | straightness {_pm(s['straightness'])}")
    lines.append(f"  slack events {s['slack_events']}/{s['n_saccades']} saccades "
                 f"({s['slack_samples']} samples) | min tension {s['min_tension_N']:.3g} N | "
                 f"plan time {_pm(s['plan_time_s'])} s")
    lines += format_listing(g["populations"], seq, indent="  ")
    pair = "; ".join(f"{r['direction']}: {r['agonists'] or 'none'} / "
                     f"{r['antagonists'] or 'none'}" for r in g["pairing"])
    lines.append(f"  pairing (agonists / antagonists): {pair}")
    ratio = [r["mean_pulse_over_saccade_duration"] for r in g["pairing"]]
    pos = [r["median_pulse_over_step"] for r in g["pairing"]]
    ratio = [x for x in ratio if np.isfinite(x)]
    pos = [x for x in pos if np.isfinite(x)]
    if ratio:
        lines.append(f"  pulse-step: pulse duration / saccade duration {np.mean(ratio):.2f} "
                     f"(mean over directions, active motors); pulse / step "
                     f"{np.median(pos) if pos else float('nan'):.2f} (median)")
    return "\n".join(lines)


def format_listing(populations: dict, sequence: str, indent: str = "") -> list[str]:
    """Listing's plane and Table III of both populations (end orientations first), each labelled,
    beside the paper's numbers for ``sequence`` (text lines)."""
    lines = []
    pr = PAPER["listing_rotation_z_deg"].get(sequence)
    paper_rot = f" | paper linear {pr['linear']}, nonlinear {pr['nonlinear']}" if pr else ""
    for pop in POPULATIONS:
        P = populations[pop]
        lf = P["listing"]
        lines.append(f"{indent}Listing's plane, {P['label']} (n={lf['n']}): r_x = {lf['a']:.4f} "
                     f"r_y + {lf['b']:.4f} r_z + {lf['c']:.2e}: rotation about z "
                     f"{lf['rotation_z_deg']:.2f} deg{paper_rot}; about y "
                     f"{lf['rotation_y_deg']:.2f} deg; rms {lf['rms_deg']:.3f} deg; primary "
                     f"gaze az {P['primary_azel_deg'][0]:.1f}, el {P['primary_azel_deg'][1]:.1f} "
                     "deg")
        lines.append(f"{indent}  Table III torsion (deg, Listing coords), {P['label']} | bin, n, "
                     "ours STD/max [lab STD/max] | paper linear | paper nonlinear")
        for rl, rb in zip(P["torsion_listing"], P["torsion_lab"], strict=True):
            if rl["bin"] == "outside" and rl["n_saccades"] == 0:
                continue
            p = PAPER["table_III"].get(sequence, {}).get(rl["bin"])
            ptxt = f"{p['linear'][0]}, {p['linear'][1]} | {p['nonlinear'][0]}, " \
                   f"{p['nonlinear'][1]}" if p else "- | -"
            lines.append(f"{indent}    {rl['bin']:>7} {rl['n_saccades']:3d}  {rl['std_deg']:.3f}, "
                         f"{rl['max_deg']:.3f} [{rb['std_deg']:.3f}, {rb['max_deg']:.3f}] | "
                         f"{ptxt}")
    return lines


def format_pooled(policy: str, set_name: str, p: dict) -> str:
    t4 = PAPER["table_IV"]
    ms = p["main_sequence"]
    d, v, vd = ms["duration"], ms["peak_velocity"], ms["vpk_d"]
    lines = [f"== {policy} | {set_name}, sequences pooled ({p['n']} saccades) =="]
    for k, name in (("rel_error", "relative error"), ("straightness", "straightness")):
        lines.append(f"  Table IV {name:15s} ours {_pm(p['table_IV'][k])} "
                     f"(n={p['table_IV'][k]['n']})"
                     f" | paper linear {t4[k]['linear'][0]}, {t4[k]['linear'][1]} | "
                     f"nonlinear {t4[k]['nonlinear'][0]}, {t4[k]['nonlinear'][1]}")
    lines.append(f"  main sequence (n={ms['n_used']}): D = {d['a_ms_per_deg']:.2f} A + "
                 f"{d['b_ms']:.1f} ms (R^2 {d['r2']:.3f}) | human 2.2 A + 21 (Carpenter), "
                 "2.7 A + 23 (Shadmehr)")
    lines.append(f"    Vpk = {v['eta_deg_s']:.0f} (1 - exp(-A / {v['c_deg']:.2f})) deg/s "
                 f"(R^2 {v['r2']:.3f}) | human eta 600 deg/s, c 6 deg (Dai et al.)")
    lines.append(f"    Vpk*D = {vd['slope']:.2f} A + {vd['offset_deg']:.2f} deg (R^2 "
                 f"{vd['r2']:.3f}) | triangular profile: 2 A")
    return "\n".join(lines)


def format_policy_report(analysis: dict, policy: str) -> str:
    parts = [format_group(g) for g in analysis["groups"].values()]
    parts += [format_pooled(policy, s, p) for s, p in analysis["pooled"].items()]
    return "\n".join(parts)


def format_overview(analyses: dict[str, dict], gap_rows: Sequence[dict] | None = None) -> str:
    """One line per policy and group (J, gap to plant-sqp, accuracy, kinematics, slack), then
    the optimality-gap table with its intervals (:func:`format_gaps`) when plant-sqp was run.

    Args:
        analyses: policy name -> :func:`analyse_records`.
        gap_rows: :func:`optimality_gaps` of ``analyses`` if already computed.
    """
    if gap_rows is None:
        gap_rows = optimality_gaps(analyses)
    gaps = {(r["policy"], r["group"]): r for r in gap_rows}
    head = (f"{'policy':12s} {'group':22s} {'J mean+/-std':>20s} {'gap':>7s} {'err deg':>7s} "
            f"{'rel':>6s} {'dur ms':>7s} {'Vpk':>6s} {'straight':>8s} {'slack':>5s} "
            f"{'minF N':>7s}")
    lines = ["== overview ==", head]
    for pol, an in analyses.items():
        for key, g in an["groups"].items():
            s = g["summary"]
            gap = gaps.get((pol, key))
            gtxt = f"{gap['gap_of_means']:+.1%}" if gap else "-"
            lines.append(
                f"{pol:12s} {key:22s} {s['J']['mean']:9.4g} +/- {s['J']['std']:<7.3g} "
                f"{gtxt:>7s} {s['abs_error_deg']['mean']:7.2f} {s['rel_error']['mean']:6.2f} "
                f"{s['duration_ms']['mean']:7.1f} {s['peak_velocity_deg_s']['mean']:6.0f} "
                f"{s['straightness']['mean']:8.3f} {s['slack_events']:5d} "
                f"{s['min_tension_N']:7.2f}")
    if gap_rows:
        lines += ["", format_gaps(gap_rows)]
    return "\n".join(lines)


__all__ = ["PAPER", "AMPLITUDE_BINS_DEG", "bin_label", "analyse_records", "analyse_group",
           "flat_tables", "format_policy_report", "format_overview", "format_gaps",
           "format_listing",
           "optimality_gaps", "STARTS",
           "record_metrics"]
