"""eye_gym.evaluation.score: any policy (a callable, an SB3 model, a SaccadePolicy) scored as
evaluate.py scores ours, through the same runner and the same gap table."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from eye_gym import ENV_ID
from eye_gym.agents.base import CallablePolicy, ZeroPolicy
from eye_gym.evaluation import Score, run_set, score, to_jsonable
from eye_gym.saccade_sets import SaccadeSet, paper_set, quick_subset

TWO = SaccadeSet("paper", paper_set().saccades[::12], ("zero", "continuous"),
                 "2 saccades of the paper set")


def _same_records(a: list, b: list) -> None:
    assert [(r.set_name, r.sequence, r.index) for r in a] == \
        [(r.set_name, r.sequence, r.index) for r in b]
    for x, y in zip(a, b, strict=True):
        # one machine, the same code on both sides: equal bits
        assert np.array_equal(x.actions, y.actions) and np.array_equal(x.commands, y.commands)
        assert np.array_equal(x.quat, y.quat) and x.J == y.J


def test_callable_sb3_model_and_policy_give_run_sets_records():
    """The three kinds of policy score() takes play the records run_set gives the same policy
    (the shipped SAC: an SB3 model with its VecNormalize statistics), in both sequences."""
    pytest.importorskip("torch")
    from stable_baselines3 import SAC

    from eye_gym.agents.rl import SHIPPED_DIR
    from eye_gym.agents.rl.artifacts import read_obs_rms
    from eye_gym.agents.rl.policy import SB3Policy

    stats = SHIPPED_DIR / "sac" / "vecnormalize.pkl"
    model = SAC.load(SHIPPED_DIR / "sac" / "model.zip", device="cpu")
    pol = SB3Policy(model, "agent", *read_obs_rms(stats))
    want = [r for q in ("zero", "continuous")
            for r in run_set(gym.make(ENV_ID), pol, TWO, q, progress=False, policy_name="agent",
                             seed=0)]
    for policy, extra in ((model, {"vec_normalize": stats}), (lambda obs: pol.act(obs), {}),
                          (pol, {})):
        res = score(policy, sets=[TWO], reference=None, name="agent", progress=False, **extra)
        assert isinstance(res, Score) and res.reference is None and res.gaps == []
        _same_records(res.records, want)
        assert [r["group"] for r in res.table] == ["paper/zero", "paper/continuous"]
        assert res.table[0]["J_mean"] == np.mean([r.J for r in want[:2]])
    # without its statistics the model acts on raw observations: other actions
    raw = score(model, sets=[TWO], sequences="zero", reference=None, progress=False)
    assert raw.policy == "sac" and not np.array_equal(raw.records[0].actions, want[0].actions)
    assert raw.records[0].plan_info["training_mismatch"]["metadata"]["trained"] == \
        "no metadata.json"  # its records say nothing was checked


def test_score_of_a_cleanrl_style_torch_actor():
    """A CleanRL-style actor (an nn.Module, forward(obs) -> action in [-1, 1], untrained)
    behind a numpy function, scored against cheap reference records (the zero policy's)."""
    torch = pytest.importorskip("torch")

    class Actor(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.net = torch.nn.Sequential(torch.nn.Linear(21, 64), torch.nn.Tanh(),
                                           torch.nn.Linear(64, 6))

        def forward(self, obs):
            return torch.tanh(self.net(obs))

    torch.manual_seed(0)
    actor = Actor()

    @torch.no_grad()
    def act(obs: np.ndarray) -> np.ndarray:
        return actor(torch.as_tensor(obs)).numpy()

    zero = run_set(gym.make(ENV_ID), ZeroPolicy(), TWO, "zero", progress=False,
                   policy_name="zero", seed=0)
    res = score(act, sets=[TWO], sequences=("zero",), reference=zero, name="actor",
                progress=False)
    _same_records(res.records, run_set(gym.make(ENV_ID), CallablePolicy(act), TWO, "zero",
                                       progress=False, policy_name="actor", seed=0))
    assert all(np.all(np.abs(r.actions) <= 1.0) for r in res.records)
    (row,) = res.table
    j, jr = np.mean([r.J for r in res.records]), np.mean([r.J for r in zero])
    assert row["J_mean"] == j and row["J_ref_mean"] == jr and row["n"] == 2
    # two means and a division: a few ulps
    assert row["gap_of_means"] == pytest.approx(j / jr - 1, rel=1e-14, abs=1e-15)
    assert row["gap_ci_low"] <= row["gap_of_means"] <= row["gap_ci_high"]
    text = str(res)
    assert "gap to zero" in text and f"{j:9.4f}" in text and "paper/zero" in text


def test_gap_table_equals_evaluate_pys(tmp_path: Path, monkeypatch):
    """score() of linear-qp against the reference, computed or read from an evaluate.py output
    folder, gives the rows evaluate.py wrote for the same saccades (one code path:
    analyse_records + optimality_gaps). The reference is the registry's "plant-sqp" entry,
    pointed at the zero policy here: the true optimum takes minutes on a loaded machine, and
    which policy it is does not matter to the identity."""
    from eye_gym.agents import registry
    from eye_gym.cli.evaluate import main

    monkeypatch.setitem(registry.POLICIES, "plant-sqp", registry.PolicySpec(
        "plant-sqp", "eye_gym.agents.base", "ZeroPolicy", "baseline", "stand-in"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    out = tmp_path / "res"
    assert main(["--quick", "--policies", "linear-qp", "plant-sqp", "--sequences", "zero",
                 "--no-figures", "--no-progress", "--jobs", "1", "-f", str(out)]) == 0
    theirs = json.loads((out / "analysis.json").read_text())["tables"]["optimality_gap"]
    assert {r["policy"] for r in theirs} == {"linear-qp", "plant-sqp"} and len(theirs) == 2
    six = quick_subset(paper_set())
    for reference in (out, "plant-sqp"):
        res = score(registry.make_policy("linear-qp"), sets=[six], sequences="zero",
                    reference=reference, name="linear-qp", progress=False)
        assert json.loads(json.dumps(to_jsonable(res.gaps))) == theirs, reference
        assert res.reference == "plant-sqp" and len(res.reference_records) == 6
        assert res.table == [r for r in res.gaps if r["policy"] == "linear-qp"]


def test_score_errors_name_what_is_allowed(tmp_path: Path):
    zero = run_set(gym.make(ENV_ID), ZeroPolicy(), TWO, "zero", progress=False, seed=0)
    with pytest.raises(TypeError, match="policy must be a callable obs -> action, a "
                                        "Stable-Baselines3 model or an eye_gym.agents.base"):
        score(42, reference=None)
    with pytest.raises(ValueError, match=r"sets: unknown saccade set 'nope'; choose from"):
        score(ZeroPolicy(), sets=("nope",), reference=None)
    with pytest.raises(ValueError, match=r"sequences: expected some of \('zero', "
                                         r"'continuous'\), got \['sideways'\]"):
        score(ZeroPolicy(), sequences=("sideways",), reference=None)
    with pytest.raises(ValueError, match="vec_normalize applies to a Stable-Baselines3 model"):
        score(ZeroPolicy(), vec_normalize="x.pkl", reference=None)
    with pytest.raises(ValueError, match="both named 'zero'"):
        score(ZeroPolicy(), sets=[TWO], sequences="zero", reference=zero, name="zero")
    other = SaccadeSet("paper", paper_set().saccades[1:3], ("zero",))
    with pytest.raises(ValueError, match=r"paper/zero records of the reference are of another "
                                         r"task than the scored ones .*saccades\.content_digest"):
        score(ZeroPolicy(), sets=[other], sequences="zero", reference=zero, name="z",
              progress=False)
    with pytest.raises(ValueError, match="hold no group paper/continuous"):
        score(ZeroPolicy(), sets=[TWO], reference=zero, name="z", progress=False)
    with pytest.raises(ValueError, match="is neither a policy .* nor an evaluate.py output"):
        score(ZeroPolicy(), sets=[TWO], sequences="zero", reference=str(tmp_path), name="z",
              progress=False)
    with pytest.raises(ValueError, match=r"returned an action of shape \(1, 6\); expected 6"):
        score(lambda obs: np.zeros((1, 6)), sets=[TWO], sequences="zero", reference=None,
              progress=False)
    with pytest.raises(ValueError, match="u_max"):
        score(ZeroPolicy(), env_kwargs={"u_max": -1.0}, reference=None)
