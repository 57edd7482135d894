"""The function the optimisers call: decision values -> objective, with a cache, a budget, a
history and a progress bar.

Values are clipped into the bounds and rounded to each variable's resolution before they run,
and a rounded point is never run twice. An infeasible point (see
:mod:`bracing.optimize.evaluate`) has no objective value: the optimisers see +inf for it, never
a number mixed into the objective, and the history keeps its status and reason.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bracing.evaluate import Status
from bracing.optimize.evaluate import DEFAULT_ENGINE, EvalPoint, evaluate
from bracing.optimize.objective import ENERGY_KEY, TRACKING_KEY, Objective
from bracing.optimize.variables import Variable
from bracing.sweep.executors import Executor


class BudgetExhausted(Exception):
    """Raised inside an optimiser's callback when the evaluation budget is used up."""


@dataclass(frozen=True)
class Evaluation:
    """One evaluated point.

    Attributes:
        values: one value per variable, rounded, in the variables' units.
        status: a :class:`bracing.evaluate.Status` value: ``ok`` or why the point is
            infeasible (``unreachable``, ``flat``, ``painleve``, ``lift_off``, ``diverged``, a
            limit type, ``no_value``, ``error``).
        reason: one line, empty for ``ok``.
        objective: the objective's value, None when infeasible.
        summary: the run's numeric summary (empty when infeasible).
    """

    values: tuple[float, ...]
    status: str
    reason: str
    objective: float | None
    summary: dict[str, float | None] = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        return self.objective is not None

    def to_dict(self, variables: Sequence[Variable]) -> dict[str, Any]:
        """``{"values": {name: value}, "objective", "status", "reason", E*, RMS error}``."""
        return {
            "values": {v.name: x for v, x in zip(variables, self.values, strict=True)},
            "objective": self.objective,
            "status": self.status,
            "reason": self.reason,
            ENERGY_KEY: self.summary.get(ENERGY_KEY),
            TRACKING_KEY: self.summary.get(TRACKING_KEY),
        }


class Evaluator:
    """Runs points of the decision space for an optimiser.

    Args:
        scenario: scenario name or path.
        variables: the decision variables (1 to 3).
        objective: the scalar objective.
        overrides: ``--set`` overrides applied before the variables.
        engine: simulation engine passed to :func:`bracing.optimize.evaluate.evaluate`.
        executor: where batches of runs go.
        max_evaluations: most real runs (cache hits are free); past it :class:`BudgetExhausted`.
        progress: show a progress bar on stderr.
        label: the bar's label.
    """

    def __init__(self, scenario: str, variables: Sequence[Variable],
                 objective: Objective, *, overrides: Sequence[str] = (),
                 engine: str = DEFAULT_ENGINE, executor: Executor | None = None,
                 max_evaluations: int | None = None, progress: bool = False,
                 label: str = "optimize") -> None:
        self.scenario = scenario
        self.variables = tuple(variables)
        self.objective = objective
        self.overrides = tuple(overrides)
        self.engine = engine
        self.executor = executor or Executor()
        self.max_evaluations = max_evaluations
        self.history: list[Evaluation] = []
        self._cache: dict[tuple[float, ...], Evaluation] = {}
        from tqdm import tqdm

        self._bar = tqdm(total=max_evaluations, desc=label, unit="run", file=sys.stderr,
                         disable=not progress, dynamic_ncols=True, leave=False)

    # ------------------------------------------------------------------------ bookkeeping
    @property
    def evaluations(self) -> int:
        """Real runs made so far."""
        return len(self.history)

    def best(self) -> Evaluation | None:
        """The feasible evaluation with the least objective (the first one on a tie)."""
        feasible = [e for e in self.history if e.objective is not None]
        return min(feasible, key=lambda e: e.objective) if feasible else None  # type: ignore[arg-type, return-value]

    def close(self) -> None:
        self._bar.close()

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------------- coordinates
    def rounded(self, x: Sequence[float]) -> tuple[float, ...]:
        """Values clipped into the bounds and rounded to the variables' resolutions."""
        return tuple(v.round(xi) for v, xi in zip(self.variables, x, strict=True))

    def from_unit(self, u: Sequence[float]) -> tuple[float, ...]:
        """Values from coordinates in the unit box [0, 1]^d (lo -> 0, hi -> 1)."""
        return tuple(v.lo + float(ui) * (v.hi - v.lo)
                     for v, ui in zip(self.variables, u, strict=True))

    def point(self, values: tuple[float, ...]) -> EvalPoint:
        key = "|".join(f"{v.name}={x!r}" for v, x in zip(self.variables, values, strict=True))
        overrides = [*self.overrides]
        for v, x in zip(self.variables, values, strict=True):
            overrides += v.overrides(x)
        return EvalPoint(key, tuple(overrides))

    # -------------------------------------------------------------------------- evaluating
    def batch(self, xs: Sequence[Sequence[float]]) -> list[Evaluation]:
        """Evaluate several points together (one batch to the executor); returns one
        :class:`Evaluation` per point, in order. New points beyond the budget are not run:
        :class:`BudgetExhausted` is raised after the ones within it have run."""
        wanted = [self.rounded(x) for x in xs]
        todo: list[tuple[float, ...]] = []
        for values in wanted:
            if values not in self._cache and values not in todo:
                todo.append(values)
        over = False
        if self.max_evaluations is not None:
            room = max(0, self.max_evaluations - self.evaluations)
            over = len(todo) > room
            todo = todo[:room]
        points = {self.point(values).key: values for values in todo}
        items = [self.point(values) for values in todo]
        extra = {"scenario": self.scenario, "engine": self.engine}
        for item, outcome in self.executor.run(items, evaluate, extra):
            values = points[item.key]
            ev = self._evaluation(values, outcome)
            self._cache[values] = ev
            self.history.append(ev)
            self._bar.update(1)
            best = self.best()
            if best is not None and best.objective is not None:
                self._bar.set_postfix_str(f"best {best.objective:.6g}", refresh=False)
        if over:
            raise BudgetExhausted
        return [self._cache[values] for values in wanted]

    def __call__(self, x: Sequence[float]) -> float:
        """The objective at ``x`` for a minimiser: its value, or +inf when infeasible."""
        ev = self.batch([np.atleast_1d(np.asarray(x, dtype=float)).tolist()])[0]
        return math.inf if ev.objective is None else ev.objective

    def unit_objective(self, u: Sequence[float]) -> float:
        """:meth:`__call__` in unit-box coordinates."""
        return self(self.from_unit(np.atleast_1d(np.asarray(u, dtype=float)).tolist()))

    def _evaluation(self, values: tuple[float, ...], outcome: dict[str, Any]) -> Evaluation:
        status = str(outcome.get("status") or Status.OK)
        reason = str(outcome.get("reason") or "")
        summary = dict(outcome.get("summary") or {})
        if status != Status.OK:
            return Evaluation(values, status, reason, None, {})
        value, why = self.objective.value(summary)
        if value is None:
            return Evaluation(values, Status.NO_VALUE.value, why, None, summary)
        return Evaluation(values, Status.OK.value, "", value, summary)
