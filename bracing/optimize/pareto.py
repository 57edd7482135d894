"""``bracing optimize --objective pareto``: the front of energy against accuracy.

The brace position (and f_nd, when a second variable is given) is scanned on a grid, all runs
in one batch; the feasible points give pairs (E*(T) of Eq. 35 [J], RMS hand error of Eq. 32
[m]), and the front is the set of points no other point beats on both (a point dominates
another when it is no worse on both and better on one). The paper optimises E* alone
(Sec. 4.6); the front shows what each joule saved costs in tracking, and the other way round.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bracing.engines import check_engine
from bracing.errors import InvalidParameter
from bracing.optimize.evaluate import DEFAULT_ENGINE
from bracing.optimize.evaluator import Evaluation, Evaluator
from bracing.optimize.objective import ENERGY_KEY, TRACKING_KEY, Objective
from bracing.optimize.search import scan_grid
from bracing.optimize.variables import Variable, check_variables
from bracing.sweep.executors import Executor

#: scan points per variable of the Pareto scan, by the number of variables
DEFAULT_PARETO_POINTS = {1: 13, 2: 7}


@dataclass(frozen=True)
class ParetoResult:
    """The scan and its front.

    Attributes:
        variables: the scanned variables (1 or 2).
        front: the non-dominated feasible evaluations, by increasing E*.
        evaluations: real runs made.
        history: every evaluation.
    """

    variables: tuple[Variable, ...]
    front: tuple[Evaluation, ...]
    evaluations: int
    history: tuple[Evaluation, ...]

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``bracing optimize --objective pareto --json``."""
        return {
            "objective": "pareto",
            "axes": [ENERGY_KEY, TRACKING_KEY],
            "front": [{"values": {k: x for v, x in zip(self.variables, e.values, strict=True)
                                  for k in v.keys},
                       ENERGY_KEY: e.summary.get(ENERGY_KEY),
                       TRACKING_KEY: e.summary.get(TRACKING_KEY)} for e in self.front],
            "evaluations": self.evaluations,
            "variables": [{"keys": list(v.keys), "lo": v.lo, "hi": v.hi}
                          for v in self.variables],
            "history": [e.to_dict(self.variables) for e in self.history],
        }

    def plot(self, path: str | os.PathLike[str]) -> Path:
        """A PNG of RMS hand error [mm] against E* [J]: every feasible point, the front joined
        and labelled with its values. Written whole or not at all."""
        from bracing.canvas import figure, save_atomic

        fig = figure(7.0, 5.0)
        ax = fig.add_subplot()
        pts = [e for e in self.history if e.feasible]
        ax.scatter([_num(e, ENERGY_KEY) for e in pts],
                   [1e3 * _num(e, TRACKING_KEY) for e in pts],
                   s=14, color="0.65", label="feasible runs", zorder=2)
        fx = [_num(e, ENERGY_KEY) for e in self.front]
        fy = [1e3 * _num(e, TRACKING_KEY) for e in self.front]
        ax.plot(fx, fy, "o-", color="tab:blue", ms=5, label="Pareto front", zorder=3)
        for e, x, y in zip(self.front, fx, fy, strict=True):
            text = ", ".join(f"{v:.4g}" for v in e.values)
            ax.annotate(text, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
        names = "; ".join(v.name for v in self.variables)
        ax.set_xlabel("E*(T), Eq. 35 [J]")
        ax.set_ylabel("RMS hand error, Eq. 32 [mm]")
        ax.set_title(f"energy against accuracy over {names}", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        return save_atomic(fig, path)


def _num(e: Evaluation, key: str) -> float:
    x = e.summary.get(key)
    return float("nan") if x is None else float(x)


def nondominated(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the points (a, b) that no other point dominates (both minimised), ordered by
    increasing a; of equal points the first is kept."""
    order = sorted(range(len(points)), key=lambda k: (points[k][0], points[k][1], k))
    front: list[int] = []
    best_b = np.inf
    for k in order:
        if points[k][1] < best_b:
            front.append(k)
            best_b = points[k][1]
    return front


def pareto(scenario: str, variables: Sequence[Variable], *, overrides: Sequence[str] = (),
           engine: str = DEFAULT_ENGINE, executor: Executor | None = None,
           points: int | None = None, progress: bool = False) -> ParetoResult:
    """Scan ``variables`` (1 or 2: the brace position, and f_nd) and return the front of
    (E* [J], RMS hand error [m]).

    Args:
        points: scan points per variable; default 13 for one variable, 7 for two.

    Raises:
        InvalidParameter, ScenarioError: bad variables, overrides, engine or ``points``.
    """
    variables = tuple(variables)
    check_engine(engine)
    check_variables(variables, scenario, overrides)
    d = len(variables)
    if d > 2:
        raise InvalidParameter(
            "--vary: pareto scans 1 or 2 variables (the brace position, and f_nd)")
    n = DEFAULT_PARETO_POINTS[d] if points is None else points
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise InvalidParameter(f"--scan: expected an integer >= 2, got {n!r}")
    with Evaluator(scenario, variables, Objective(ENERGY_KEY), overrides=overrides,
                   engine=engine, executor=executor, progress=progress,
                   label="pareto") as ev:
        ev.batch([ev.from_unit(u) for u in scan_grid(d, n)])  # no budget: never exhausted
        feasible = [e for e in ev.history if e.feasible and e.summary.get(TRACKING_KEY)
                    is not None]
        pairs = [(_num(e, ENERGY_KEY), _num(e, TRACKING_KEY)) for e in feasible]
        front = tuple(feasible[k] for k in nondominated(pairs))
        return ParetoResult(variables, front, ev.evaluations, tuple(ev.history))
