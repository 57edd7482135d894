"""Continuous optimisation over scenario fields: ``bracing optimize``, the Pareto front of
energy against accuracy, and the map of the optimal brace.

| module | what |
|---|---|
| :mod:`~bracing.optimize.variables` | ``--vary KEY[,KEY...]=LO:HI``, checked against the scenario |
| :mod:`~bracing.optimize.objective` | a numeric summary key, or E* + w · RMS hand error |
| :mod:`~bracing.optimize.evaluate` | one run from plain data, by :mod:`bracing.evaluate` |
| :mod:`~bracing.optimize.evaluator` | cache, budget, history: what the optimisers call |
| :mod:`~bracing.optimize.search` | scan, then Brent (1-D) or Nelder-Mead (2-3-D) |
| :mod:`~bracing.optimize.pareto` | the front of E* against the RMS hand error |
| :mod:`~bracing.optimize.brace_map` | the optimal brace per cell (file: :mod:`bracing.brace_map`) |

Where the runs go (this process, local workers, or Dask) is :class:`Executor`, the sweep's
executor module (:mod:`bracing.sweep.executors`).
"""

from __future__ import annotations

from bracing.optimize.brace_map import BraceMap, MapCell, MapError, PointCell, compute_map
from bracing.optimize.evaluate import DEFAULT_ENGINE, ENGINES, EvalPoint, evaluate
from bracing.optimize.evaluator import Evaluation, Evaluator
from bracing.optimize.objective import (
    COMBINED,
    NUMERIC_SUMMARY_KEYS,
    PARETO,
    Objective,
)
from bracing.optimize.pareto import ParetoResult, nondominated, pareto
from bracing.optimize.search import (
    NoFeasiblePoint,
    OptimizeResult,
    SearchSettings,
    check_engine,
    minimize,
)
from bracing.optimize.variables import Variable, check_variables, parse_vary
from bracing.sweep.executors import Executor

__all__ = [
    "COMBINED",
    "DEFAULT_ENGINE",
    "ENGINES",
    "NUMERIC_SUMMARY_KEYS",
    "PARETO",
    "BraceMap",
    "EvalPoint",
    "Evaluation",
    "Evaluator",
    "Executor",
    "MapCell",
    "MapError",
    "NoFeasiblePoint",
    "Objective",
    "OptimizeResult",
    "ParetoResult",
    "PointCell",
    "SearchSettings",
    "Variable",
    "check_engine",
    "check_variables",
    "compute_map",
    "evaluate",
    "minimize",
    "nondominated",
    "pareto",
    "parse_vary",
]
