"""Train the NARX forward model and ship its weights: ``python -m eye_gym.models.narx_train``.

Pipeline (each stage's numbers go into the weights' metadata):

1. data: :func:`eye_gym.models.narx_data.generate` (20 x 1e5 ms on the true plant, 3 ms); the
   ``.npz`` is cached under ``results/narx/`` (not shipped);
2. split by time inside every sequence: first 70 % train, next 15 % validation, last 15 % test;
3. one-step (series-parallel) training on the standardised increment: Adam mini-batches with
   early stopping on validation, then full-batch L-BFGS (kept only while validation improves).
   The paper used Levenberg-Marquardt (MATLAB ``trainlm``); Adam + L-BFGS is the substitute and
   the metrics below show it reaches the paper's accuracy;
4. closed-loop fine-tuning (``--multistep-epochs``, horizon ``--multistep-horizon`` samples):
   back-propagation through free-running rollouts, early-stopped on the validation free-running
   error, because trajectory optimisation rolls the model out over the whole saccade;
5. test-set report: one-step RMSE / R^2 per state component (and a persistence baseline),
   free-running error over 100, 200 and 300 ms; figures ``docs/figures/narx_prediction.png`` and
   ``docs/figures/narx_coverage.png``.

``--cable-path wrapped`` does all of it on the wrapped-cable plant
(``PlantParams(cable_path="wrapped")``, issue 21): its own data cache
(``results/narx/narx_data_wrapped.npz``), weights (``eye_gym/data/narx/narx_wrapped.npz``, which
:func:`eye_gym.models.narx.load_narx` picks for that plant) and figures
(``narx_wrapped_*.png``), with the command ranges that make its data cover the same
orientations (:data:`eye_gym.models.narx_data.DIFFERENTIALS_RAD`).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import torch

from eye_gym.files import check_dangling
from eye_gym.models.narx import SHIPPED_WEIGHTS, NarxNet, gather, save_narx, window_index
from eye_gym.models.narx_data import (
    DIFFERENTIALS_RAD,
    DataConfig,
    NarxData,
    coverage_deg,
    generate,
    plot_coverage,
)
from eye_gym.params import CABLE_PATHS, PlantParams

REPO = Path(__file__).resolve().parents[2]
DEFAULT_DATA = REPO / "results" / "narx" / "narx_data.npz"


def _suffix(cable_path: str) -> str:
    """File-name suffix of a cable path's outputs: none for the straight (default) plant."""
    return "" if cable_path == "straight" else f"_{cable_path}"
SPLITS = {"train": (0.0, 0.70), "val": (0.70, 0.85), "test": (0.85, 1.0)}
HORIZONS_MS = (99, 201, 300)
COMPONENTS = ("r_x", "r_y", "r_z", "w_x", "w_y", "w_z")


def split_windows(data: NarxData, split: str, n_x: int = 3, n_u: int = 1, horizon: int = 1,
                  stride: int = 1):
    """Concatenated (xhist, uprev, U, Y) windows of one split over all sequences."""
    lo_f, hi_f = SPLITS[split]
    starts_all = data.meta.get("segment_starts") or [[0]] * data.x.shape[0]
    parts = []
    for s in range(data.x.shape[0]):
        n = data.x.shape[1]
        lo, hi = int(lo_f * n), int(hi_f * n)
        t = window_index(n, starts_all[s], lo, hi, n_x, n_u, horizon)[::stride]
        parts.append(gather(data.x[s], data.u[s], t, n_x, n_u, horizon))
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(4))


def _tensors(*arrays, dtype=torch.float32):
    return tuple(torch.as_tensor(np.ascontiguousarray(a), dtype=dtype) for a in arrays)


def _onestep_loss(model: NarxNet, xh, uh, y) -> torch.Tensor:
    target = (y - xh[:, -1] - model.dx_mean) / model.dx_std
    return torch.mean((model.forward_normalised(xh, uh) - target) ** 2)


def _batched_loss(model: NarxNet, xh, uh, y, batch: int = 65536) -> float:
    with torch.no_grad():
        tot = 0.0
        for i in range(0, len(xh), batch):
            tot += float(_onestep_loss(model, xh[i:i + batch], uh[i:i + batch],
                                       y[i:i + batch])) * len(xh[i:i + batch])
    return tot / len(xh)


def _free_run_loss(model: NarxNet, xh, up, U, Y, batch: int = 4096) -> float:
    """Mean squared free-running error, each component scaled by its level std."""
    with torch.no_grad():
        tot = 0.0
        for i in range(0, len(xh), batch):
            X = model.rollout(xh[i:i + batch], up[i:i + batch], U[i:i + batch])
            tot += float(torch.sum(((X - Y[i:i + batch]) / model.x_std) ** 2))
    return tot / Y.numel()


def train(data: NarxData, seed: int = 0, n_hidden: int = 55, adam_epochs: int = 60,
          lbfgs_iters: int = 300, multistep_epochs: int = 15, multistep_horizon: int = 33,
          batch: int = 2048, lr: float = 3e-3, patience: int = 6, progress: bool = True,
          time_budget_s: float = 800.0, log=print) -> tuple[NarxNet, dict]:
    """Train a NARX on ``data``; returns the model (best validation state) and a history."""
    torch.manual_seed(seed)
    np.random.seed(seed)
    t_start = time.perf_counter()
    model = NarxNet(n_hidden)
    xh_tr, up_tr, U_tr, Y_tr = split_windows(data, "train")
    uh_tr = np.concatenate([up_tr, U_tr], axis=1)
    dx = Y_tr[:, 0] - xh_tr[:, -1]
    model.set_scalers(xh_tr[:, -1].mean(0), xh_tr[:, -1].std(0), U_tr[:, 0].mean(0),
                      U_tr[:, 0].std(0), dx.mean(0), dx.std(0))
    xh_tr, uh_tr, y_tr = _tensors(xh_tr, uh_tr, Y_tr[:, 0])
    xh_va, up_va, U_va, Y_va = split_windows(data, "val")
    xh_va, uh_va, y_va = _tensors(xh_va, np.concatenate([up_va, U_va], axis=1), Y_va[:, 0])
    hist: dict = {"n_train": len(xh_tr), "n_val": len(xh_va), "adam": [], "lbfgs": [],
                  "multistep": []}

    def elapsed() -> float:
        return time.perf_counter() - t_start

    # -- stage 1: Adam with early stopping on validation --------------------------------------
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.5, patience=2)
    best = (_batched_loss(model, xh_va, uh_va, y_va), {k: v.clone() for k, v in
                                                       model.state_dict().items()})
    bad = 0
    it = range(adam_epochs)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="NARX Adam", unit="epoch")
    for ep in it:
        perm = torch.randperm(len(xh_tr))
        model.train()
        tot = 0.0
        for i in range(0, len(perm), batch):
            idx = perm[i:i + batch]
            loss = _onestep_loss(model, xh_tr[idx], uh_tr[idx], y_tr[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += loss.item() * len(idx)
        va = _batched_loss(model, xh_va, uh_va, y_va)
        sched.step(va)
        hist["adam"].append({"epoch": ep + 1, "train": tot / len(perm), "val": va,
                             "lr": opt.param_groups[0]["lr"]})
        if va < best[0]:
            best = (va, {k: v.clone() for k, v in model.state_dict().items()})
            bad = 0
        else:
            bad += 1
        if bad >= patience or elapsed() > 0.4 * time_budget_s:
            break
    model.load_state_dict(best[1])
    log(f"Adam: {len(hist['adam'])} epochs, best val (standardised) {best[0]:.4g}")

    # -- stage 2: full-batch L-BFGS, kept while validation improves ----------------------------
    if lbfgs_iters > 0:
        lb = torch.optim.LBFGS(model.parameters(), lr=1.0, max_iter=20, history_size=50,
                               line_search_fn="strong_wolfe")

        def closure():
            lb.zero_grad()
            loss = _onestep_loss(model, xh_tr, uh_tr, y_tr)
            loss.backward()
            return loss

        bad = 0
        for chunk in range(max(1, lbfgs_iters // 20)):
            tr = float(lb.step(closure).detach())
            va = _batched_loss(model, xh_va, uh_va, y_va)
            hist["lbfgs"].append({"iters": 20 * (chunk + 1), "train": tr, "val": va})
            if va < best[0]:
                best = (va, {k: v.clone() for k, v in model.state_dict().items()})
                bad = 0
            else:
                bad += 1
            if bad >= 2 or elapsed() > 0.7 * time_budget_s:
                break
        model.load_state_dict(best[1])
        log(f"L-BFGS: {20 * len(hist['lbfgs'])} iterations, best val {best[0]:.4g}")
    hist["onestep_val_best"] = best[0]

    # -- stage 3: closed-loop fine-tuning -------------------------------------------------------
    if multistep_epochs > 0:
        H = multistep_horizon
        ms_tr = _tensors(*split_windows(data, "train", horizon=H, stride=3))
        ms_va = _tensors(*split_windows(data, "val", horizon=33, stride=20))
        best_fr = (_free_run_loss(model, *ms_va), {k: v.clone() for k, v in
                                                    model.state_dict().items()})
        log(f"free-run val (100 ms) before fine-tuning: {best_fr[0]:.4g}")
        hist["multistep_val_before"] = best_fr[0]
        opt = torch.optim.Adam(model.parameters(), lr=3e-4)
        bs = 512
        it = range(multistep_epochs)
        if progress:
            from tqdm import tqdm

            it = tqdm(it, desc="NARX closed-loop", unit="epoch")
        bad = 0
        for ep in it:
            perm = torch.randperm(len(ms_tr[0]))
            tot = 0.0
            for i in range(0, len(perm), bs):
                idx = perm[i:i + bs]
                xh, up, U, Y = (a[idx] for a in ms_tr)
                X = model.rollout(xh, up, U)
                loss = torch.mean(((X - Y) / model.x_std) ** 2)
                opt.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
                opt.step()
                tot += loss.item() * len(idx)
            va = _free_run_loss(model, *ms_va)
            hist["multistep"].append({"epoch": ep + 1, "train": tot / len(perm), "val": va})
            if va < best_fr[0]:
                best_fr = (va, {k: v.clone() for k, v in model.state_dict().items()})
                bad = 0
            else:
                bad += 1
            if bad >= 2 or elapsed() > time_budget_s:
                break
        model.load_state_dict(best_fr[1])
        log(f"closed-loop: {len(hist['multistep'])} epochs, best free-run val {best_fr[0]:.4g}")
    hist["train_s"] = round(elapsed(), 1)
    model.eval()
    return model, hist


# --- evaluation ---------------------------------------------------------------------------------

def _r2(y: np.ndarray, p: np.ndarray) -> np.ndarray:
    ss_res = np.sum((y - p) ** 2, axis=0)
    ss_tot = np.sum((y - y.mean(0)) ** 2, axis=0)
    return 1.0 - ss_res / ss_tot


def evaluate(model: NarxNet, data: NarxData, split: str = "test") -> dict:
    """One-step and free-running accuracy on one split (units: r in rad/2, omega in rad/s;
    free-running orientation errors also in degrees, 2 atan(r))."""
    model64 = NarxNet(model.n_hidden, model.n_x, model.n_u).double()
    model64.load_state_dict({k: v.double() for k, v in model.state_dict().items()})
    xh, up, U, Y = split_windows(data, split)
    xh_t, uh_t = _tensors(xh, np.concatenate([up, U], axis=1), dtype=torch.float64)
    with torch.no_grad():
        pred = model64(xh_t, uh_t).numpy()
    y = Y[:, 0].astype(np.float64)
    persist = xh[:, -1].astype(np.float64)
    err = pred - y
    out: dict = {"split": split, "n_windows": int(len(y)),
                 "onestep": {"rmse": dict(zip(COMPONENTS, np.sqrt(np.mean(err ** 2, 0)).tolist(),
                                              strict=True)),
                             "r2": dict(zip(COMPONENTS, _r2(y, pred).tolist(), strict=True)),
                             "r2_increment": dict(zip(COMPONENTS, _r2(y - persist,
                                                                      pred - persist).tolist(),
                                                      strict=True)),
                             "rmse_persistence": dict(zip(COMPONENTS, np.sqrt(np.mean(
                                 (persist - y) ** 2, 0)).tolist(), strict=True)),
                             "mse_r_rad2sq": float(np.mean(err[:, :3] ** 2)),
                             "mse_all": float(np.mean(err ** 2)),
                             "rmse_r_rad2": float(np.sqrt(np.mean(err[:, :3] ** 2)))}}
    out["free_run"] = {}
    for h_ms in HORIZONS_MS:
        H = int(round(h_ms / data.meta["sample_dt_ms"]))
        xh, up, U, Y = split_windows(data, split, horizon=H, stride=10)
        with torch.no_grad():
            X = model64.rollout(*_tensors(xh, up, U, dtype=torch.float64)).numpy()
        Y = Y.astype(np.float64)
        deg_err = np.degrees(2 * np.arctan(X[..., :3])) - np.degrees(2 * np.arctan(Y[..., :3]))
        final = deg_err[:, -1]
        out["free_run"][f"{h_ms}ms"] = {
            "n_windows": int(len(X)),
            "rmse_deg": dict(zip(COMPONENTS[:3], np.sqrt(np.mean(deg_err ** 2, (0, 1))).tolist(),
                                 strict=True)),
            "final_abs_err_deg_median": float(np.median(np.linalg.norm(final, axis=1))),
            "final_abs_err_deg_p90": float(np.percentile(np.linalg.norm(final, axis=1), 90)),
            "rmse_omega": dict(zip(COMPONENTS[3:], np.sqrt(np.mean((X[..., 3:] - Y[..., 3:]) ** 2,
                                                                  (0, 1))).tolist(), strict=True)),
            "r2": dict(zip(COMPONENTS, _r2(Y.reshape(-1, 6), X.reshape(-1, 6)).tolist(),
                           strict=True)),
        }
    return out


def plot_prediction(model: NarxNet, data: NarxData, path: str | Path, seq: int = 0,
                    span_ms: int = 30000, zoom_ms: int = 3000, restart_ms: int = 300) -> Path:
    """Fig. 8-style plot: r_y (deg) on a test stretch, true vs one-step prediction, and a zoom
    with free-running predictions restarted from the true history every ``restart_ms``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dt = data.meta["sample_dt_ms"]
    n = data.x.shape[1]
    lo = int(SPLITS["test"][0] * n) + 10
    span = min(int(span_ms // dt), n - lo - 2)
    x, u = data.x[seq].astype(np.float64), data.u[seq].astype(np.float64)
    model64 = NarxNet(model.n_hidden, model.n_x, model.n_u).double()
    model64.load_state_dict({k: v.double() for k, v in model.state_dict().items()})
    t_idx = np.arange(lo, lo + span)
    xh, up, U, _ = gather(x, u, t_idx, model.n_x, model.n_u, 1)
    with torch.no_grad():
        p1 = model64(*_tensors(xh, np.concatenate([up, U], 1), dtype=torch.float64)).numpy()
    deg = np.degrees(2 * np.arctan(x[:, 1]))
    fig, ax = plt.subplots(2, 1, figsize=(12, 7))
    tt = (t_idx + 1 - lo) * dt
    ax[0].plot(tt, deg[t_idx + 1], "b", lw=0.8, label="true plant")
    ax[0].plot(tt, np.degrees(2 * np.arctan(p1[:, 1])), "r", lw=0.6, label="NARX one-step")
    ax[0].set(xlabel="time (ms)", ylabel="r_y (deg)", title="test data, vertical component")
    ax[0].legend(loc="upper right")
    nz = int(zoom_ms // dt)
    H = int(restart_ms // dt)
    ax[1].plot(tt[:nz], deg[t_idx[:nz] + 1], "b", lw=1.2, label="true plant")
    ax[1].plot(tt[:nz], np.degrees(2 * np.arctan(p1[:nz, 1])), "r", lw=0.8,
               label="NARX one-step")
    for k0 in range(0, nz - H + 1, H):
        t0 = np.array([lo + k0])
        xh, up, U, _ = gather(x, u, t0, model.n_x, model.n_u, H)
        with torch.no_grad():
            X = model64.rollout(*_tensors(xh, up, U, dtype=torch.float64)).numpy()[0]
        ax[1].plot(tt[k0:k0 + H], np.degrees(2 * np.arctan(X[:, 1])), "g", lw=1.0,
                   label=f"NARX free-running ({restart_ms} ms)" if k0 == 0 else None)
    ax[1].set(xlabel="time (ms)", ylabel="r_y (deg)", title=f"zoom: first {zoom_ms} ms")
    ax[1].legend(loc="upper right")
    fig.tight_layout()
    from eye_gym.plotting import save_figure

    return save_figure(fig, path, dpi=110)


def main(argv: list[str] | None = None) -> dict:
    """CLI: regenerate the data set, train, evaluate, write the weights and the figures."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--cable-path", choices=CABLE_PATHS, default="straight",
                    help="the plant's cable path (PlantParams.cable_path); the other parameters "
                         "are the defaults")
    ap.add_argument("--data", default=None,
                    help="data .npz (cache); default results/narx/narx_data<_cable-path>.npz "
                         "(no suffix for straight)")
    ap.add_argument("--regenerate", action="store_true", help="regenerate the data even if cached")
    ap.add_argument("--n-sequences", type=int, default=20)
    ap.add_argument("--sequence-ms", type=int, default=100_000)
    ap.add_argument("--data-seed", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0, help="torch seed of the training")
    ap.add_argument("--hidden", type=int, default=55)
    ap.add_argument("--adam-epochs", type=int, default=60)
    ap.add_argument("--lbfgs-iters", type=int, default=300)
    ap.add_argument("--multistep-epochs", type=int, default=15)
    ap.add_argument("--multistep-horizon", type=int, default=33, help="samples (3 ms each)")
    ap.add_argument("--time-budget-s", type=float, default=800.0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None,
                    help="weights .npz; default the shipped file of the cable path "
                         "(eye_gym/data/narx/narx_default.npz, narx_wrapped.npz)")
    ap.add_argument("--figures", default=str(REPO / "docs" / "figures"),
                    help="figure folder ('' for none); files narx<_cable-path>_coverage.png, "
                         "narx<_cable-path>_prediction.png")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    suffix = _suffix(args.cable_path)
    if args.data is None:
        args.data = str(DEFAULT_DATA.with_name(f"narx_data{suffix}.npz"))
    if args.out is None:
        args.out = str(SHIPPED_WEIGHTS[args.cable_path])
    params = PlantParams(cable_path=args.cable_path)
    # the outputs are written after minutes of training: a path through a symlink to nowhere
    # is one line now, not a traceback then
    for flag, path in (("--out", args.out), ("--data", args.data), ("--figures", args.figures)):
        try:
            if path:
                check_dangling(Path(path), f"argument {flag}")
        except ValueError as e:
            ap.error(str(e))
    torch.set_num_threads(args.threads)
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))

    cfg = DataConfig(n_sequences=args.n_sequences, sequence_ms=args.sequence_ms,
                     seed=args.data_seed, differential_rad=DIFFERENTIALS_RAD[args.cable_path])
    data_path = Path(args.data)
    data = None
    if data_path.is_file() and not args.regenerate:
        data = NarxData.load(data_path)
        # a cache made with other settings or on another plant is regenerated, not trained on
        if data.meta.get("config") != json.loads(json.dumps(cfg.__dict__)) or \
                data.meta.get("generator_version") is None or \
                data.meta.get("plant_digest") != params.digest():
            data = None
    if data is None:
        from eye_gym.plant import EyePlant

        data = generate(cfg, EyePlant(params, integrator=cfg.integrator),
                        progress=not args.no_progress)
        data.save(data_path)
        print(f"data: {data.meta['total_ms']} ms in {data.meta['generation_s']} s -> {data_path}")
    if data.meta["plant_digest"] != params.digest():
        raise ValueError("the data set was generated for other plant parameters")
    model, hist = train(data, seed=args.seed, n_hidden=args.hidden, adam_epochs=args.adam_epochs,
                        lbfgs_iters=args.lbfgs_iters, multistep_epochs=args.multistep_epochs,
                        multistep_horizon=args.multistep_horizon,
                        time_budget_s=args.time_budget_s, progress=not args.no_progress)
    t0 = time.perf_counter()
    metrics = {"test": evaluate(model, data, "test")}
    train_eval = evaluate(model, data, "train")["onestep"]
    metrics["train_onestep_mse_r_rad2sq"] = train_eval["mse_r_rad2sq"]
    metrics["train_onestep_mse_all"] = train_eval["mse_all"]
    meta = {
        "plant_digest": data.meta["plant_digest"],
        "cable_path": args.cable_path,
        "data": {k: data.meta[k] for k in ("generator_version", "config", "sample_dt_ms",
                                           "total_ms", "integrator")},
        "coverage_deg": coverage_deg(data),
        "splits": SPLITS,
        "seed": args.seed,
        "training": {k: v for k, v in hist.items()},
        "metrics": metrics,
        "command": "python -m eye_gym.models.narx_train " + shlex.join(argv if argv is not None
                                                                      else sys.argv[1:]),
        "versions": {"python": platform.python_version(), "torch": torch.__version__,
                     "numpy": np.__version__},
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    path = save_narx(model, args.out, meta)
    print(f"weights -> {path} (eval {time.perf_counter() - t0:.1f} s)")
    print(json.dumps(metrics, indent=1))
    if args.figures:
        plot_coverage(data, Path(args.figures) / f"narx{suffix}_coverage.png")
        plot_prediction(model, data, Path(args.figures) / f"narx{suffix}_prediction.png")
    return meta


if __name__ == "__main__":
    main()
