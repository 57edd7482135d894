"""One evaluation of the optimiser: a scenario with overrides, evaluated by the evaluator of every
study (:func:`bracing.evaluate.evaluate`), as the optimiser's row: the run's numeric summary, or
the status and one-line reason of a point that did not run to the end.

:func:`evaluate` takes plain data (a picklable :class:`EvalPoint`, the scenario name, the
engine) so that the executors (:mod:`bracing.sweep.executors`) can send it to worker processes
or a Dask cluster. The statuses are those of :class:`bracing.evaluate.Status`: ``unreachable``
(refused at build), ``flat`` (the paper's rule, where it applies), ``painleve``, ``lift_off``,
``diverged`` or a limit type (the run's stop reason).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from bracing.engines import ENGINES
from bracing.evaluate import evaluate as evaluate_point
from bracing.sweep.executors import thread_safe

__all__ = ["DEFAULT_ENGINE", "ENGINES", "EvalPoint", "evaluate", "numeric_summary"]

#: the engine of a study when none is given (``--engine``)
DEFAULT_ENGINE = ENGINES[0]


@dataclass(frozen=True)
class EvalPoint:
    """One run: its cache key and the scenario overrides that make it.

    Attributes:
        key: stable identity of the run (the rounded values of the variables, and of the map
            cell), unique within one batch.
        overrides: ``KEY=VALUE`` overrides, applied in order after the scenario file.
    """

    key: str
    overrides: tuple[str, ...]


def numeric_summary(summary: dict[str, Any]) -> dict[str, float | None]:
    """The scalar numbers of a run's summary (lists, strings and events dropped)."""
    out: dict[str, float | None] = {}
    for key, value in summary.items():
        if value is None:
            out[key] = None
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out[key] = float(value) if math.isfinite(value) else None
    return out


@thread_safe
def evaluate(point: EvalPoint, scenario: str, engine: str = DEFAULT_ENGINE) -> dict[str, Any]:
    """Simulate ``scenario`` with ``point.overrides``.

    Returns:
        ``{"status": "ok", "reason": "", "summary": {key: number or None}}`` for a complete
        run (the numeric keys of ``SimulationResult.summary()``), else ``{"status": S,
        "reason": why, "summary": {}}`` with S a :class:`~bracing.evaluate.Status` value.
    """
    out = evaluate_point(scenario, point.overrides, engine)
    res = out.result
    summary = numeric_summary(res.summary()) if res is not None and out.status.feasible else {}
    return {"status": out.status.value, "reason": out.reason, "summary": summary}
