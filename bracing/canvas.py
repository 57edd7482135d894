"""Output files of the optimiser and the map, written whole or not at all; figures as
matplotlib objects printed by the Agg canvas (no ``pyplot`` global state, as
:mod:`bracing.plots`)."""

from __future__ import annotations

import os
from pathlib import Path

from matplotlib.figure import Figure

DPI = 120


def figure(w: float, h: float) -> Figure:
    """A figure of w x h inches on its own Agg canvas (the one of :mod:`bracing.plots`)."""
    from bracing.plots import _figure

    return _figure(w, h)


def save_atomic(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` as PNG to ``path``, whole or not at all (:func:`bracing.io.atomic_file`)."""
    from bracing.io import atomic_file

    with atomic_file(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
    return Path(path)
