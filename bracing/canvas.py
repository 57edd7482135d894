"""Figures as matplotlib objects printed by the Agg canvas, written whole or not at all.

No ``pyplot``: no global figure state and no backend switch leaks into the caller (a notebook
keeps its backend). Everything that draws uses these two functions: the paper's figures
(:mod:`bracing.plots`), the brace map (:meth:`bracing.brace_map.BraceMap.plot`) and the Pareto
front (:meth:`bracing.optimize.ParetoResult.plot`).
"""

from __future__ import annotations

import os
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

#: resolution of the paper's figures [dots per inch]
DPI = 150
#: resolution of the optimiser's and the map's figures [dots per inch]
STUDY_DPI = 120


def figure(w: float, h: float) -> Figure:
    """A figure of w x h inches [in] on its own Agg canvas, laid out by matplotlib's
    constrained layout."""
    fig = Figure(figsize=(w, h), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Figure, path: str | os.PathLike[str], dpi: int = DPI) -> Path:
    """Write ``fig`` as PNG to ``path`` at ``dpi``, whole or not at all
    (:func:`bracing.io.atomic_file`)."""
    from bracing.io import atomic_file

    with atomic_file(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return Path(path)


def save_atomic(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """:func:`save_png` at the optimiser's resolution (:data:`STUDY_DPI`)."""
    return save_png(fig, path, STUDY_DPI)
