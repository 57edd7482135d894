"""The timing loop the benchmark scripts share (imported by name: each script's folder is on
``sys.path`` when it runs as ``python benchmarks/NAME.py``)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any


def time_runs(run: Callable[[], Any], repeat: int) -> tuple[list[float], Any]:
    """Wall times [s] of ``repeat`` calls of ``run`` and the last call's result."""
    walls, last = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        last = run()
        walls.append(time.perf_counter() - t0)
    return walls, last
