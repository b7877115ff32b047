"""Scoring any policy the way ``evaluate.py`` scores ours: :func:`score`.

The policy may be a callable ``obs -> action`` (numpy in and out: a CleanRL or TorchRL actor
behind a small function), a Stable-Baselines3 model, or a
:class:`~eye_gym.agents.base.SaccadePolicy`; it plays the fixed saccade sets through the one
episode runner (:mod:`eye_gym.runner`, fresh env per (set, sequence) group as ``evaluate.py``'s
groups) and is scored by the analysis suite (:mod:`eye_gym.analysis.tables`): mean J, the gap
to the plant-sqp optimum with its 95 % paired bootstrap interval over saccades, and the IQM of
J, the very rows ``evaluate.py`` writes to ``tables/optimality_gap.csv``::

    from eye_gym.evaluation import score

    result = score(lambda obs: my_actor(obs), sets=("paper",), sequences=("zero",))
    print(result)                 # the gap table
    result.records                # one eye_gym.runner.SaccadeRecord per saccade

The reference is computed on the same saccades (plant-sqp: about 1-2 s of CPU per saccade, so
20-40 s per set and sequence, with a progress bar) unless given: the records of an earlier
run (a list, or an ``evaluate.py`` output folder, whose ``records/`` hold them), checked to be
of the same saccades, cost, env and plant.

This module also re-exports the runner's names (:mod:`eye_gym.runner`: records, runs,
fingerprints, record files) and the atomic writes of :mod:`eye_gym.files`, so
``eye_gym.evaluation.run_set`` is the runner's ``run_set``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from eye_gym import ENV_ID
from eye_gym.files import atomic_write, current_umask, to_jsonable, write_csv, write_json
from eye_gym.runner import (
    FINGERPRINT_FORMAT,
    MAX_STEPS,
    REWARD_TOLERANCE,
    GroupTask,
    RecordFileError,
    SaccadeRecord,
    env_settings,
    fingerprint_differences,
    group_fingerprint,
    load_records,
    policy_fingerprint,
    run_group,
    run_group_timed,
    run_saccade,
    run_set,
    saccades_fingerprint,
    save_records,
    timed_call,
)
from eye_gym.saccade_sets import SETS, SaccadeSet, get_set, sequences_for

__all__ = [
    "FINGERPRINT_FORMAT", "MAX_STEPS", "REWARD_TOLERANCE", "GroupTask", "RecordFileError",
    "SaccadeRecord", "Score", "as_policy", "atomic_write", "current_umask", "env_settings",
    "fingerprint_differences", "group_fingerprint", "load_records", "policy_fingerprint",
    "run_group", "run_group_timed", "run_saccade", "run_set", "saccades_fingerprint",
    "save_records", "score", "timed_call", "to_jsonable", "write_csv", "write_json",
]

SEQUENCE_CHOICES: tuple[str, ...] = ("zero", "continuous")
"""What :func:`score`'s ``sequences`` may name (a set of given starts, the oculomotor grid,
always runs its own)."""

_SAME_TASK = ("saccades", "cost", "env", "plant_digest")
"""Fingerprint fields a reference's records must share with the scored ones (all but the
policy): the same saccades, played on the same env, plant and cost."""


def as_policy(policy: Any, name: str | None = None, vec_normalize: Any = None,
              deterministic: bool = True):
    """``policy`` as a :class:`~eye_gym.agents.base.SaccadePolicy`.

    Args:
        policy: a ``SaccadePolicy`` (anything with ``reset(env, obs, info)`` and ``act(obs)``:
            kept as it is), a Stable-Baselines3 model (an
            :class:`~eye_gym.agents.rl.policy.SB3Policy` around it: no training metadata, so
            absolute actions and no condition checks, which its records say), or a callable
            ``obs -> action`` (a :class:`~eye_gym.agents.base.CallablePolicy`).
        name: the name in the records (default: the policy's ``name``, the SB3 algorithm, or
            ``"policy"``).
        vec_normalize: for an SB3 model trained on normalised observations, its
            ``VecNormalize`` (the object or its pickle's path), applied frozen; None: raw
            observations.
        deterministic: an SB3 model acts with its mean action (True) or samples.

    Raises:
        TypeError: ``policy`` is none of these.
        ValueError: ``vec_normalize`` for a policy that is not an SB3 model, or statistics
            that do not fit the model.
    """
    from eye_gym.agents.base import CallablePolicy, SaccadePolicy

    sb3 = getattr(sys.modules.get("stable_baselines3.common.base_class"), "BaseAlgorithm", None)
    if sb3 is not None and isinstance(policy, sb3):
        from eye_gym.agents.rl.artifacts import obs_rms_of, read_obs_rms
        from eye_gym.agents.rl.policy import SB3Policy

        if vec_normalize is None:
            stats: tuple = (None, 10.0, 1e-8)
        elif isinstance(vec_normalize, (str, Path)):
            stats = read_obs_rms(Path(vec_normalize))
        else:
            stats = obs_rms_of(vec_normalize)
        return SB3Policy(policy, name or type(policy).__name__.lower(), *stats,
                         deterministic=deterministic)
    if vec_normalize is not None:
        raise ValueError(f"vec_normalize applies to a Stable-Baselines3 model, not to a "
                         f"{type(policy).__name__}; normalise inside the policy instead")
    if isinstance(policy, SaccadePolicy) or (callable(getattr(policy, "reset", None))
                                             and callable(getattr(policy, "act", None))):
        return policy  # named in the records by score's name (the object is left as it is)
    if callable(policy):
        return CallablePolicy(policy, name or "policy")
    raise TypeError(f"policy must be a callable obs -> action, a Stable-Baselines3 model or an "
                    f"eye_gym.agents.base.SaccadePolicy, got {type(policy).__name__}")


def _sets(sets: str | SaccadeSet | Sequence[str | SaccadeSet], seed: int) -> list[SaccadeSet]:
    items = [sets] if isinstance(sets, (str, SaccadeSet)) else list(sets)
    out = []
    for s in items:
        if isinstance(s, SaccadeSet):
            out.append(s)
        elif isinstance(s, str):
            if s not in SETS:
                raise ValueError(f"sets: unknown saccade set {s!r}; choose from {sorted(SETS)} "
                                 "or pass an eye_gym.saccade_sets.SaccadeSet")
            out.append(get_set(s, seed=seed if s == "oculomotor" else None))
        else:
            raise TypeError(f"sets: expected set names or SaccadeSets, got {type(s).__name__}")
    if not out:
        raise ValueError("sets: give at least one saccade set")
    return out


def _groups(sets: list[SaccadeSet], sequences: Sequence[str]) -> list[tuple[SaccadeSet, str]]:
    sequences = [sequences] if isinstance(sequences, str) else list(sequences)
    bad = [q for q in sequences if q not in SEQUENCE_CHOICES]
    if bad or not sequences:
        raise ValueError(f"sequences: expected some of {SEQUENCE_CHOICES}, got {sequences!r}")
    groups = [(s, q) for s in sets for q in sequences_for(s, sequences)]
    for s in sets:
        if not any(g[0] is s for g in groups):
            raise ValueError(f"sequences: the set {s.name!r} runs in {s.sequences}, none of "
                             f"{sequences!r}")
    return groups


def _check_same_task(ours: list[SaccadeRecord], ref: list[SaccadeRecord], key: str,
                     where: str) -> None:
    """The reference records of group ``key`` are of the scored records' saccades, env, plant
    and cost (their fingerprints, all but the policy).

    Raises:
        ValueError: naming what differs, or records without a fingerprint.
    """
    if not ref or not ref[0].fingerprint:
        raise ValueError(f"reference: the {key} records of {where} carry no fingerprint, so "
                         "they cannot be checked to be of the same saccades and env (play them "
                         "with eye_gym.runner.run_set or evaluate.py)")
    a = {k: ours[0].fingerprint.get(k) for k in _SAME_TASK}
    b = {k: ref[0].fingerprint.get(k) for k in _SAME_TASK}
    diff = fingerprint_differences(b, a)
    if diff:
        raise ValueError(f"reference: the {key} records of {where} are of another task than "
                         f"the scored ones (reference != scored): {'; '.join(diff)}")


@dataclass
class Score:
    """What :func:`score` returns. ``print`` it for the gap table.

    Attributes:
        policy: the scored policy's name; ``reference`` the reference's (None: none).
        records: the policy's records (:class:`eye_gym.runner.SaccadeRecord`), group by group.
        reference_records: the reference's records of the same groups.
        analyses: :func:`eye_gym.analysis.tables.analyse_records` of each, by name.
        gaps: :func:`eye_gym.analysis.tables.optimality_gaps` of ``analyses``: one row per
            (policy, set/sequence group), the reference's own included (gap 0), exactly the
            rows ``evaluate.py`` writes to ``tables/optimality_gap.csv`` for these records.
    """

    policy: str
    reference: str | None
    records: list[SaccadeRecord]
    reference_records: list[SaccadeRecord]
    analyses: dict[str, dict]
    gaps: list[dict]

    @property
    def table(self) -> list[dict]:
        """One row per group of the scored policy: ``group``, ``n``, ``J_mean`` and, with a
        reference, ``J_ref_mean``, ``gap_of_means`` and its ``gap_ci_low`` / ``gap_ci_high``,
        ``median_gap``; always ``J_iqm`` with ``J_iqm_ci_low`` / ``J_iqm_ci_high`` (95 %
        bootstrap over saccades, :mod:`eye_gym.analysis.stats`)."""
        if self.reference is not None:
            return [r for r in self.gaps if r["policy"] == self.policy]
        from eye_gym.analysis.stats import CONFIDENCE, SEED, iqm_ci

        rows = []
        for key, g in self.analyses[self.policy]["groups"].items():
            j = np.array([m["J"] for m in g["metrics"]], float)
            q, lo, hi = iqm_ci(j, seed=SEED)
            rows.append({"policy": self.policy, "group": key, "n": len(j),
                         "J_mean": float(j.mean()), "J_iqm": q, "J_iqm_ci_low": lo,
                         "J_iqm_ci_high": hi, "confidence": CONFIDENCE})
        return rows

    def __str__(self) -> str:
        rows = self.table
        conf = f"{rows[0]['confidence']:.0%}" if rows else "95%"
        ref = self.reference
        head = (f"score of {self.policy!r} on {ENV_ID}: mean J, "
                + (f"gap to {ref} (mean J / mean J_{ref} - 1) and " if ref else "")
                + f"IQM of J, {conf} {'paired ' if ref else ''}bootstrap CI over saccades")
        cols = f"{'group':22s} {'n':>3s} {'mean J':>9s}"
        if ref:
            cols += f" {'J ' + ref:>13s} {'gap [CI]':>31s}"
        cols += f" {'IQM J [CI]':>26s}"
        lines = [head, cols]
        for r in rows:
            line = f"{r['group']:22s} {r['n']:3d} {r['J_mean']:9.4f}"
            if ref:
                gap = (f"{r['gap_of_means']:+.1%} [{r['gap_ci_low']:+.1%}, "
                       f"{r['gap_ci_high']:+.1%}]")
                line += f" {r['J_ref_mean']:13.4f} {gap:>31s}"
            q = f"{r['J_iqm']:.4g} [{r['J_iqm_ci_low']:.4g}, {r['J_iqm_ci_high']:.4g}]"
            lines.append(line + f" {q:>26s}")
        return "\n".join(lines)


def score(policy: Any, sets: str | SaccadeSet | Sequence[str | SaccadeSet] = ("paper",),
          sequences: str | Sequence[str] = ("zero", "continuous"),
          env_kwargs: dict | None = None,
          reference: str | Path | Sequence[SaccadeRecord] | None = "plant-sqp", *,
          name: str | None = None, vec_normalize: Any = None, deterministic: bool = True,
          reference_policy: str = "plant-sqp", seed: int = 0,
          progress: bool = True) -> Score:
    """Score any policy on fixed saccade sets as ``evaluate.py`` does (module docstring).

    Args:
        policy: a callable ``obs -> action`` (numpy in and out), a Stable-Baselines3 model or
            a :class:`~eye_gym.agents.base.SaccadePolicy` (:func:`as_policy`).
        sets: set names of :data:`eye_gym.saccade_sets.SETS` (``"paper"``: the paper's 24
            targets, ``"heldout"``, ``"oculomotor"``) or :class:`SaccadeSet` objects (e.g. a
            subset).
        sequences: of ``"zero"`` (each saccade from primary) and ``"continuous"`` (each from
            where the last ended); the oculomotor grid runs from its own starts.
        env_kwargs: :data:`eye_gym.ENV_ID` arguments of every group's env (cost, control
            period, plant, ...); the reference plays the same env.
        reference: ``"plant-sqp"`` (default: computed on the same saccades, with a progress
            bar) or another policy name of :data:`eye_gym.agents.registry.POLICIES`; the
            records of an earlier run (a list of :class:`SaccadeRecord`, or the path of an
            ``evaluate.py`` output folder, whose ``records/<reference_policy>_<set>_<seq>.json``
            are read); or None (no gap, the J table only).
        name: the scored policy's name in the records and the table.
        vec_normalize, deterministic: for an SB3 model (:func:`as_policy`).
        reference_policy: the policy whose records an output folder's ``reference`` holds.
        seed: the seed of each group's first reset (as ``evaluate.py --seed``) and of the
            oculomotor grid.
        progress: progress bars.

    Returns:
        A :class:`Score`: the records, the reference's, and the gap table.

    Raises:
        TypeError, ValueError: a policy, set, sequence or reference of the wrong kind, naming
            it and what is allowed; reference records of other saccades, env or cost, or
            missing a group.
    """
    import gymnasium as gym

    from eye_gym.agents import registry
    from eye_gym.analysis.tables import analyse_records, optimality_gaps

    pol = as_policy(policy, name, vec_normalize, deterministic)
    name = name or getattr(pol, "name", None) or "policy"
    groups = _groups(_sets(sets, seed), sequences)
    kwargs = dict(env_kwargs or {})
    gym.make(ENV_ID, disable_env_checker=True, **kwargs).close()  # bad kwargs: one error now
    make_env = partial(gym.make, ENV_ID, **kwargs)

    def play(make_policy: Callable, policy_name: str) -> dict[tuple[str, str], list]:
        return {(s.name, q): run_group(GroupTask(make_env, make_policy, policy_name, s, q,
                                                 seed), progress)
                for s, q in groups}

    if isinstance(reference, str) and reference in registry.POLICIES:
        ref_name = reference
    elif reference is None:
        ref_name = None
    elif isinstance(reference, (str, Path)):
        ref_name = reference_policy
    else:
        ref_records = list(reference)
        names = {r.policy for r in ref_records}
        if not ref_records or not all(isinstance(r, SaccadeRecord) for r in ref_records) or \
                len(names) != 1:
            raise ValueError("reference: expected a policy name, an evaluate.py output folder, "
                             "None, or the records of one policy (eye_gym.runner.SaccadeRecord)"
                             f"; got {len(ref_records)} items of {len(names)} policies")
        ref_name = names.pop()
    if ref_name is not None and ref_name == name:
        raise ValueError(f"name: the scored policy and the reference are both named "
                         f"{name!r}; pass another name=")

    ours = play(lambda: pol, name)
    ref: dict[tuple[str, str], list] = {}
    if ref_name is not None and isinstance(reference, str) and reference in registry.POLICIES:
        ref = play(partial(registry.make_policy, ref_name, seed=seed), ref_name)
    elif isinstance(reference, (str, Path)):
        folder = Path(reference)
        if not (folder / "records").is_dir():
            raise ValueError(f"reference: {str(reference)!r} is neither a policy (known: "
                             f"{', '.join(registry.POLICIES)}) nor an evaluate.py output folder "
                             "(no records/ folder in it)")
        for key in ours:
            path = folder / "records" / f"{ref_name}_{key[0]}_{key[1]}.json"
            if not path.is_file():
                raise ValueError(f"reference: {folder} has no {ref_name} records of "
                                 f"{key[0]}/{key[1]} ({path} does not exist)")
            ref[key] = load_records(path)
    elif ref_name is not None:
        for r in ref_records:
            ref.setdefault((r.set_name, r.sequence), []).append(r)
        missing = [f"{s}/{q}" for s, q in ours if (s, q) not in ref]
        if missing:
            raise ValueError(f"reference: the records hold no group {', '.join(missing)} "
                             f"(they hold {', '.join(f'{s}/{q}' for s, q in ref)})")
    for key in ref:
        if key in ours:
            _check_same_task(ours[key], ref[key], f"{key[0]}/{key[1]}",
                             str(reference) if isinstance(reference, (str, Path))
                             else "the reference")
    records = [r for key in ours for r in ours[key]]
    ref_list = [r for key in ours for r in ref.get(key, [])]
    analyses = {name: analyse_records(records)}
    if ref_name is not None:
        analyses[ref_name] = analyse_records(ref_list)
    gaps = optimality_gaps(analyses, reference=ref_name) if ref_name is not None else []
    return Score(name, ref_name, records, ref_list, analyses, gaps)
