"""Output files of the optimiser and the map, written whole or not at all; figures as
matplotlib objects printed by the Agg canvas (no ``pyplot`` global state, as
:mod:`bracing.plots`)."""

from __future__ import annotations

import os
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

DPI = 120
PAPER_DPI = 150  # the paper's figures, bracing.plots [dots per inch]


def figure(w: float, h: float) -> Figure:
    """A figure of w x h inches on its own Agg canvas (the one of :mod:`bracing.plots`)."""
    fig = Figure(figsize=(w, h), dpi=PAPER_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_atomic(fig: Figure, path: str | os.PathLike[str], flag: str = "plot", *,
                dpi: int = DPI) -> Path:
    """Write ``fig`` as PNG to ``path``, whole or not at all, over a missing or empty file or a
    PNG bracing wrote (:func:`bracing.outputs.write_file`; ``flag`` names it in messages)."""
    from bracing.outputs import GENERATOR, PNG, write_file

    with write_file(path, PNG, flag) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi, metadata={"Software": GENERATOR})
    return Path(path)
