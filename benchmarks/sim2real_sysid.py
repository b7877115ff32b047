"""The paper's sim-to-real route through system identification (issue 22, item 5, last part).

    python benchmarks/sim2real_sysid.py [--plant B] [--time-budget-s 300] [--out results/sysid]

A hidden perturbed plant (``tests/test_sysid.py``'s ``HIDDEN`` factors, up to 25 %) stands for
the robot. The script

1. records 20 s of :func:`eye_gym.sysid.excitation_commands` on it (noise 0.03 deg per axis)
   and fits the plant (:func:`eye_gym.sysid.fit_plant`, from the nominal plant);
2. retrains the NARX on the *fitted* plant's data (the NARX generator's default set, 20 x 1e5
   ms, :func:`eye_gym.models.narx_train.train` with a reduced ``--time-budget-s``; the shipped
   weights took ~700 s), cached in ``--out``;
3. plays the paper's first saccades on the hidden plant (``BioEye-v0(plant_params=hidden)``)
   with: plant-sqp planned on the hidden plant (the oracle), plant-sqp planned on the nominal
   and on the fitted plant, narx-sqp with the shipped (nominal) weights and with the weights
   retrained on the fitted plant; every plan is played open loop on the hidden plant.

A controller plans on a model other than the env's plant through :class:`OnModel`, a wrapper
that hands the controller a view of the env whose ``plant`` is the model (the env itself, its
pretension, cost and start, plays its own plant); the registry's ``make_policy(model=...)``
is another item of the issue.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from eye_gym import sysid
from eye_gym.agents.base import SaccadePolicy
from eye_gym.agents.narx_sqp import NarxSQPPolicy
from eye_gym.agents.plant_sqp import PlantSQPPolicy
from eye_gym.envs.bioeye import BioEyeEnv
from eye_gym.params import DEFAULT_PARAMS, PlantParams
from eye_gym.plant import EyePlant
from eye_gym.runner import run_saccade
from eye_gym.saccade_sets import SETS

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_sysid import HIDDEN, hidden_plant  # noqa: E402  (the suite's hidden plants)


class _ModelView:
    """The env as a planner sees it, with ``plant`` replaced by the model."""

    def __init__(self, env, plant: EyePlant) -> None:
        self._env = env
        self.plant = plant

    def __getattr__(self, name):
        return getattr(self._env, name)


class OnModel(SaccadePolicy):
    """``inner`` (an open-loop planner) planning on ``model`` while the env plays its own
    plant."""

    def __init__(self, inner, model: PlantParams, name: str) -> None:
        self.inner, self.model, self.name = inner, EyePlant(model), name

    def reset(self, env, obs, info) -> None:
        self.inner.reset(_ModelView(env.unwrapped, self.model), obs, info)

    def act(self, obs):
        return self.inner.act(obs)

    @property
    def plan_info(self) -> dict:
        return self.inner.plan_info


def fitted_plant(true: PlantParams, out: Path) -> PlantParams:
    path = out / "fitted.json"
    if path.is_file():
        return PlantParams.from_dict(json.loads(path.read_text())["params"])
    rec = sysid.simulate_recording(true, sysid.excitation_commands(20_000, seed=1), 0.03, seed=2)
    res = sysid.fit_plant(rec, DEFAULT_PARAMS)
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res.to_dict()))
    print(f"fit: {res.time_s:.1f} s, residual {res.rms_deg:.4f} deg")
    return res.params


def narx_weights(params: PlantParams, out: Path, budget_s: float) -> Path:
    import torch

    from eye_gym.models.narx import save_narx
    from eye_gym.models.narx_data import DataConfig, generate
    from eye_gym.models.narx_train import evaluate, train

    path = out / "narx_fitted.npz"
    if path.is_file():
        return path
    torch.set_num_threads(1)
    cfg = DataConfig()
    t = time.perf_counter()
    data = generate(cfg, EyePlant(params, integrator=cfg.integrator), progress=False)
    print(f"NARX data on the fitted plant: {time.perf_counter() - t:.1f} s")
    model, hist = train(data, time_budget_s=budget_s, progress=False, log=lambda *a: None)
    metrics = {"test": evaluate(model, data, "test")}
    meta = {"plant_digest": data.meta["plant_digest"], "cable_path": params.cable_path,
            "data": {k: data.meta[k] for k in ("generator_version", "config", "sample_dt_ms",
                                               "total_ms", "integrator")},
            "training": hist, "metrics": metrics,
            "command": f"benchmarks/sim2real_sysid.py --time-budget-s {budget_s:g}"}
    save_narx(model, path, meta)
    print(f"NARX trained in {time.perf_counter() - t:.0f} s (budget {budget_s:g} s) -> {path}; "
          f"test: {json.dumps(metrics['test'])[:300]}")
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plant", choices=sorted(HIDDEN), default="B")
    ap.add_argument("--time-budget-s", type=float, default=300.0)
    ap.add_argument("--saccades", type=int, default=3)
    ap.add_argument("--out", default="results/sysid")
    a = ap.parse_args()
    out = Path(a.out) / a.plant
    true = hidden_plant(a.plant)
    fit = fitted_plant(true, out)
    weights = narx_weights(fit, out, a.time_budget_s)
    goals = [tuple(s.goal_azel) for s in SETS["paper"]().saccades[:a.saccades]]
    policies = {
        "plant-sqp on the hidden plant (oracle)": lambda: PlantSQPPolicy(),
        "plant-sqp on the nominal plant": lambda: OnModel(PlantSQPPolicy(), DEFAULT_PARAMS,
                                                          "plant-sqp@nominal"),
        "plant-sqp on the fitted plant": lambda: OnModel(PlantSQPPolicy(), fit,
                                                         "plant-sqp@fitted"),
        "narx-sqp, shipped (nominal) weights": lambda: OnModel(NarxSQPPolicy(), DEFAULT_PARAMS,
                                                               "narx-sqp@nominal"),
        "narx-sqp, retrained on the fitted plant": lambda: OnModel(
            NarxSQPPolicy(weights=weights), fit, "narx-sqp@fitted"),
    }
    env = BioEyeEnv(plant_params=true)
    rows = []
    for label, make in policies.items():
        pol = make()
        Js, errs = [], []
        t = time.perf_counter()
        for i, g in enumerate(goals):
            r = run_saccade(env, pol, g, "zero", policy_name=getattr(pol, "name", label),
                            index=i)
            Js.append(r.J)
            errs.append(float(r.info["gaze_error_deg"]))  # at the episode's last sample
        rows.append((label, Js, errs, time.perf_counter() - t))
        print(f"{label}: J {np.round(Js, 4).tolist()} ({time.perf_counter() - t:.0f} s)",
              flush=True)
    oracle = np.array(rows[0][1])
    print(f"\nhidden plant {a.plant}; saccades {goals}")
    print("| controller | J per saccade | J / oracle | final gaze error (deg) |")
    print("|---|---|---|---|")
    for label, Js, errs, _ in rows:
        ratio = np.array(Js) / oracle
        print(f"| {label} | {', '.join(f'{j:.4f}' for j in Js)} | "
              f"{', '.join(f'{x:.3f}' for x in ratio)} | {', '.join(f'{e:.2f}' for e in errs)} |")
    print("\n| controller | J / oracle, mean (range) | final gaze error (deg), mean (range) |")
    print("|---|---|---|")
    for label, Js, errs, _ in rows:
        ratio, e = np.array(Js) / oracle, np.array(errs)
        print(f"| {label} | {ratio.mean():.3f} ({ratio.min():.3f}-{ratio.max():.3f}) | "
              f"{e.mean():.2f} ({e.min():.2f}-{e.max():.2f}) |")


if __name__ == "__main__":
    main()
