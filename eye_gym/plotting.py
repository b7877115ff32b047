"""Figure plumbing shared by every layer that draws: a pyplot-free figure and its PNG file.

:func:`new_figure` makes a matplotlib figure on the Agg canvas (no display, no pyplot state, so
drawing works in workers and under any backend) and :func:`save_figure` writes it atomically
(:func:`eye_gym.files.atomic_write`). The paper's figures are :mod:`eye_gym.analysis.figures`;
the NARX model's (:mod:`eye_gym.models.narx_data`, :mod:`eye_gym.models.narx_train`), the RL
learning curves (:mod:`eye_gym.agents.rl.curves`) and the experiments' draw with these too, so
no lower layer imports the analysis.
"""

from __future__ import annotations

import io
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from eye_gym.files import atomic_write


def new_figure(w: float, h: float, nrows: int = 1, ncols: int = 1, **kw):
    """``(fig, axes)``: a ``w`` x ``h`` inch figure (constrained layout) on the Agg canvas with
    an (nrows, ncols) array of axes (never squeezed); ``kw`` go to ``Figure.subplots``."""
    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def save_figure(fig: Figure, path: str | Path, dpi: int = 110) -> Path:
    """Write ``fig`` as PNG (folders created, :func:`eye_gym.files.atomic_write`: a reader
    never sees half a file); a pyplot figure is closed afterwards."""
    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format="png")
    atomic_write(path, buf.getvalue())
    if fig.canvas.manager is not None:  # made by pyplot: release it
        import matplotlib.pyplot as plt

        plt.close(fig)
    return path
