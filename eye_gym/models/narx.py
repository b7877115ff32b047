"""The NARX forward model of the eye (paper Section V-B, Eqs. (17)-(19), Fig. 5).

    x_{t+1} = f(x_{t-3..t}, u_{t-1..t}),   n_x = 3, n_u = 1,

with x = (r, omega) (rotation vector in rad/2, angular velocity in rad/s, eye frame; s_x = 6) and
u the six motor angles (rad; s_u = 6), one sample per control period (3 ms). One hidden layer of
55 sigmoid units and a linear output layer, as the paper.

Normalisation (stored with the weights): every input is standardised with the training-set mean
and standard deviation; the linear output layer produces the *standardised increment*
``(x_{t+1} - x_t - m_dx) / s_dx``, i.e. ``x_{t+1} = x_t + m_dx + s_dx (W_o H + b_o)``. That is
the paper's network with a fixed identity skip from x_t to the output (still a one-hidden-layer
sigmoid network with a linear output); it makes the output scale of r, whose change per 3 ms is
a few percent of its range, comparable with that of omega.

Weights ship as ``eye_gym/data/narx/narx_default.npz`` (arrays + metadata JSON, with a checksum)
beside a human-readable ``narx_default.json``; :func:`load_narx` refuses files made for other
plant parameters, another architecture or that are corrupt, with a ``ValueError``. One file per
shipped plant (:data:`SHIPPED_WEIGHTS`: the straight cables' ``narx_default``, the wrapped
cables' ``narx_wrapped``, issue 21); without a path, :func:`load_narx` takes the one trained on
the plant asked for (:func:`default_weights`, by plant digest).
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path

import numpy as np
import torch
from torch import nn

from eye_gym.params import DEFAULT_PARAMS, PlantParams

FORMAT_VERSION = "narx-weights-1"
DATA_DIR = Path(__file__).resolve().parent.parent / "data" / "narx"
DEFAULT_WEIGHTS = DATA_DIR / "narx_default.npz"
SHIPPED_WEIGHTS: dict[str, Path] = {"straight": DEFAULT_WEIGHTS,
                                    "wrapped": DATA_DIR / "narx_wrapped.npz"}
"""``PlantParams.cable_path`` -> the weights shipped for the default plant with that cable path
(``python train.py narx [--cable-path wrapped]`` writes them; docs/narx.md, docs/wrapped.md)."""

STATE_SIZE = 6
COMMAND_SIZE = 6
_ARRAYS = ("hidden.weight", "hidden.bias", "out.weight", "out.bias", "x_mean", "x_std",
           "u_mean", "u_std", "dx_mean", "dx_std")


def architecture(n_hidden: int = 55, n_x: int = 3, n_u: int = 1) -> dict:
    """The architecture descriptor stored with (and checked against) the weights."""
    return {"type": "narx", "n_x": int(n_x), "n_u": int(n_u), "s_x": STATE_SIZE,
            "s_u": COMMAND_SIZE, "n_hidden": int(n_hidden), "hidden_activation": "sigmoid",
            "output": "linear, standardised increment x_{t+1} - x_t",
            "state": "r (rad/2), omega (rad/s, eye frame)"}


class NarxNet(nn.Module):
    """x_{t+1} = f(x_{t-n_x..t}, u_{t-n_u..t}); histories are ordered oldest first.

    Args:
        n_hidden: sigmoid hidden units (paper: 55).
        n_x: state memory (paper: 3, i.e. 4 states x_{t-3..t}).
        n_u: command memory (paper: 1, i.e. u_{t-1}, u_t).
    """

    def __init__(self, n_hidden: int = 55, n_x: int = 3, n_u: int = 1) -> None:
        super().__init__()
        if n_hidden < 1 or n_x < 0 or n_u < 0:
            raise ValueError(f"bad NARX architecture n_hidden={n_hidden}, n_x={n_x}, n_u={n_u}")
        self.n_hidden, self.n_x, self.n_u = int(n_hidden), int(n_x), int(n_u)
        n_in = STATE_SIZE * (n_x + 1) + COMMAND_SIZE * (n_u + 1)
        self.hidden = nn.Linear(n_in, n_hidden)
        self.out = nn.Linear(n_hidden, STATE_SIZE)
        for name in ("x_mean", "u_mean", "dx_mean"):
            self.register_buffer(name, torch.zeros(STATE_SIZE))
        for name in ("x_std", "u_std", "dx_std"):
            self.register_buffer(name, torch.ones(STATE_SIZE))
        self.meta: dict = {}

    @property
    def arch(self) -> dict:
        return architecture(self.n_hidden, self.n_x, self.n_u)

    def set_scalers(self, x_mean, x_std, u_mean, u_std, dx_mean, dx_std) -> None:
        """Standardisation statistics (from the training split)."""
        for name, v in (("x_mean", x_mean), ("x_std", x_std), ("u_mean", u_mean),
                        ("u_std", u_std), ("dx_mean", dx_mean), ("dx_std", dx_std)):
            t = torch.as_tensor(np.asarray(v, np.float64), dtype=getattr(self, name).dtype)
            if name.endswith("std"):
                t = torch.clamp(t, min=1e-8)
            getattr(self, name).copy_(t)

    def forward_normalised(self, xhist: torch.Tensor, uhist: torch.Tensor) -> torch.Tensor:
        """Standardised increment predicted from histories (B, n_x+1, 6) and (B, n_u+1, 6)."""
        zx = ((xhist - self.x_mean) / self.x_std).flatten(1)
        zu = ((uhist - self.u_mean) / self.u_std).flatten(1)
        return self.out(torch.sigmoid(self.hidden(torch.cat((zx, zu), dim=1))))

    def forward(self, xhist: torch.Tensor, uhist: torch.Tensor) -> torch.Tensor:
        """x_{t+1} (B, 6) from x_{t-n_x..t} (B, n_x+1, 6) and u_{t-n_u..t} (B, n_u+1, 6)."""
        return xhist[:, -1] + self.dx_mean + self.dx_std * self.forward_normalised(xhist, uhist)

    def rollout(self, xhist0: torch.Tensor, uprev: torch.Tensor, U: torch.Tensor) -> torch.Tensor:
        """Free-running (closed-loop) prediction.

        Args:
            xhist0: (B, n_x+1, 6) states x_{-n_x..0}, oldest first.
            uprev: (B, n_u, 6) commands u_{-n_u..-1} held before (e.g. the pretension).
            U: (B, K, 6) commands u_0..u_{K-1}.
        Returns:
            (B, K, 6) predicted x_1..x_K.
        """
        xs = list(xhist0.unbind(1))
        us = list(uprev.unbind(1)) if self.n_u > 0 else []
        out = []
        for k in range(U.shape[1]):
            us.append(U[:, k])
            xh = torch.stack(xs[-(self.n_x + 1):], dim=1)
            uh = torch.stack(us[-(self.n_u + 1):], dim=1)
            x_new = self(xh, uh)
            xs.append(x_new)
            out.append(x_new)
        return torch.stack(out, dim=1)


def _arrays(model: NarxNet) -> dict[str, np.ndarray]:
    sd = model.state_dict()
    return {k: sd[k].detach().cpu().numpy().astype(np.float64) for k in _ARRAYS}


def _checksum(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in _ARRAYS:
        h.update(k.encode())
        h.update(np.ascontiguousarray(arrays[k], np.float64).tobytes())
    return h.hexdigest()[:32]


def save_narx(model: NarxNet, path: str | Path, meta: dict | None = None) -> Path:
    """Save weights, scalers and metadata (one ``.npz``) and a readable ``.json`` beside it.

    ``meta`` must contain ``plant_digest`` (``PlantParams.digest()`` of the training plant);
    the architecture, format version and checksum are added here.
    """
    meta = dict(model.meta if meta is None else meta)
    if "plant_digest" not in meta:
        raise ValueError("NARX metadata must name the plant it was trained on ('plant_digest')")
    arrays = _arrays(model)
    meta.update(format_version=FORMAT_VERSION, architecture=model.arch,
                checksum=_checksum(arrays))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, meta=np.array(json.dumps(meta, sort_keys=True)),
             **{k.replace(".", "__"): v for k, v in arrays.items()})
    path.with_suffix(".json").write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
    model.meta = meta
    return path


def stored_plant_digest(path: str | Path) -> str | None:
    """The ``plant_digest`` recorded in a weights file (None: unreadable or not recorded)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return json.loads(str(z["meta"])).get("plant_digest")
    except (zipfile.BadZipFile, OSError, KeyError, json.JSONDecodeError, EOFError, ValueError,
            AttributeError):
        return None


def default_weights(plant_params: PlantParams | None = None) -> Path:
    """The shipped weights (:data:`SHIPPED_WEIGHTS`) trained on ``plant_params`` (default: the
    reference simulator's), chosen by the plant digest each file records; :data:`DEFAULT_WEIGHTS`
    when none was (:func:`load_narx` then refuses it, naming both digests)."""
    digest = (DEFAULT_PARAMS if plant_params is None else plant_params).digest()
    for path in SHIPPED_WEIGHTS.values():
        if path.is_file() and stored_plant_digest(path) == digest:
            return path
    return DEFAULT_WEIGHTS


def load_narx(path: str | Path | None = None, plant_params: PlantParams | None = None,
              arch: dict | None = None, check_plant: bool = True) -> NarxNet:
    """Load NARX weights, refusing a mismatch with a clear ``ValueError``.

    Args:
        path: ``.npz`` file (default: the shipped weights of ``plant_params``,
            :func:`default_weights`).
        plant_params: the plant the model will stand for (default: the reference simulator's);
            its digest must equal the one the weights were trained on.
        arch: an expected architecture (:func:`architecture`); default: whatever is stored,
            which must still be the paper's NARX layout.
        check_plant: set False to load weights for another plant deliberately.

    Returns:
        The :class:`NarxNet` in eval mode, its ``meta`` set.

    Raises:
        ValueError: for a missing, unreadable or corrupt file (checksum), another format,
            architecture or plant, or non-finite weights or non-positive scalers.
    """
    path = Path(default_weights(plant_params) if path is None else path)
    if not path.is_file():
        raise ValueError(f"NARX weights {path} not found; run `python -m eye_gym.models.narx_train`"
                         " to regenerate them")
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: np.asarray(z[k.replace(".", "__")], np.float64) for k in _ARRAYS}
    except (zipfile.BadZipFile, OSError, KeyError, json.JSONDecodeError, EOFError,
            ValueError) as e:
        raise ValueError(f"NARX weights {path} are unreadable or corrupt ({type(e).__name__}: "
                         f"{e}); regenerate them with `python -m eye_gym.models.narx_train`") from e
    if meta.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"NARX weights {path} have format {meta.get('format_version')!r}, "
                         f"expected {FORMAT_VERSION!r}")
    if _checksum(arrays) != meta.get("checksum"):
        raise ValueError(f"NARX weights {path} are corrupt: checksum mismatch")
    stored = meta.get("architecture", {})
    if arch is not None and stored != arch:
        raise ValueError(f"NARX weights {path} have architecture {stored}, expected {arch}")
    try:
        model = NarxNet(stored["n_hidden"], stored["n_x"], stored["n_u"])
    except (KeyError, TypeError) as e:
        raise ValueError(f"NARX weights {path}: unusable architecture record {stored}") from e
    if stored != model.arch:
        raise ValueError(f"NARX weights {path} have architecture {stored}, which this code does "
                         f"not implement ({model.arch})")
    expected = model.state_dict()
    for k in _ARRAYS:
        if tuple(arrays[k].shape) != tuple(expected[k].shape):
            raise ValueError(f"NARX weights {path}: array {k} has shape {arrays[k].shape}, the "
                             f"architecture needs {tuple(expected[k].shape)}")
    f32_max = float(np.finfo(np.float32).max)
    for k in _ARRAYS:
        a = arrays[k]
        # the checksum only proves the file is as written: NaN/inf weights (or values that
        # overflow float32) would make every prediction NaN and the planners hold still
        if not np.all(np.isfinite(a)) or np.abs(a).max(initial=0.0) >= f32_max:
            n_bad = int(np.sum(~np.isfinite(a) | (np.abs(np.nan_to_num(a)) >= f32_max)))
            raise ValueError(
                f"NARX weights {path}: array {k} has {n_bad} non-finite value(s) (NaN, inf or "
                f"beyond float32); every entry must be finite. Retrain with `python -m "
                f"eye_gym.models.narx_train`")
        if k.endswith("_std") and np.any(a <= 0):
            raise ValueError(f"NARX weights {path}: scaler {k} must be > 0, got {a.tolist()}")
    if check_plant:
        params = DEFAULT_PARAMS if plant_params is None else plant_params
        if meta.get("plant_digest") != params.digest():
            raise ValueError(
                f"NARX weights {path} were trained on plant parameters {meta.get('plant_digest')}"
                f", not on these ({params.digest()}); the shipped weights cover "
                f"{_shipped_plants()}; retrain with `python -m eye_gym.models.narx_train` for "
                f"this plant")
    model.load_state_dict({k: torch.as_tensor(v, dtype=torch.float32)
                           for k, v in arrays.items()})
    model.meta = meta
    model.eval()
    return model


def _shipped_plants() -> str:
    """``"straight (89380c094122ed7e), wrapped (...)"``: what :data:`SHIPPED_WEIGHTS` hold."""
    return ", ".join(f"{k} ({stored_plant_digest(p)})" for k, p in SHIPPED_WEIGHTS.items()
                     if p.is_file()) or "no plant"


# --- windows over a data set -------------------------------------------------------------------

def window_index(n_states: int, segment_starts: list[int], lo: int, hi: int,
                 n_x: int = 3, n_u: int = 1, horizon: int = 1) -> np.ndarray:
    """Sample indices t of windows (x_{t-n_x..t}, u_{t-n_u..t+horizon-1}) -> x_{t+1..t+horizon}
    lying inside ``[lo, hi)`` (state indices) and not crossing a restart at rest."""
    back = max(n_x, n_u)
    t = np.arange(max(lo + back, back), min(hi, n_states) - horizon)
    ok = np.ones(len(t), bool)
    for s in segment_starts:
        if s > 0:
            ok &= ~((t - back < s) & (t + horizon >= s))
    return t[ok]


def gather(x: np.ndarray, u: np.ndarray, t: np.ndarray, n_x: int = 3, n_u: int = 1,
           horizon: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Histories and targets for window starts ``t`` of one sequence:
    xhist (B, n_x+1, 6), uprev (B, n_u, 6), U (B, horizon, 6), targets (B, horizon, 6)."""
    xh = np.stack([x[t - n_x + i] for i in range(n_x + 1)], axis=1)
    up = np.stack([u[t - n_u + i] for i in range(n_u)], axis=1) if n_u else \
        np.zeros((len(t), 0, 6), x.dtype)
    U = np.stack([u[t + i] for i in range(horizon)], axis=1)
    Y = np.stack([x[t + 1 + i] for i in range(horizon)], axis=1)
    return xh, up, U, Y
