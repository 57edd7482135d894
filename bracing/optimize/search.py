"""The optimiser of ``bracing optimize``: a parallel scan, then a local bounded search.

Design, and why:

1. **Scan.** The box of the 1-3 variables is sampled on a coarse grid (7 points for one
   variable, 5 x 5 for two, 3 x 3 x 3 for three), all runs in one batch on the executor. The
   scan finds the feasible part of the range (unreachable circles, links lying flat, Painlevé
   and lift-off stops are infeasible, with their reason) and the basin of the optimum. E*
   over y_d2 is smooth and has one minimum per cell of the paper's sweep (Fig. 16-22), and E
   over f_nd has one near 60 N for the UR5; the scan guards against a second, worse basin and
   against starting a local search in an infeasible region.
2. **One variable: Brent's bounded method** (``scipy.optimize.minimize_scalar(method=
   "bounded")``) on the bracket formed by the best feasible scan point's two neighbours.
   Parabolic steps converge in a few runs on a smooth minimum; near an infeasible neighbour
   (+inf) it falls back to golden-section steps, which only compare values and so never mix
   an infeasible point into the objective. ``xatol`` is 0.5 % of the range (1.5 mm on
   0.30-0.60 m).
3. **Two or three variables: bounded Nelder-Mead** (``scipy.optimize.minimize(method=
   "Nelder-Mead", bounds=...)``) from the best scan point, in coordinates scaled to the unit
   box (so that metres and newtons weigh alike), its first simplex one half scan step along
   each axis. It only ranks points, so +inf for an infeasible one simply rejects it.
   CMA-ES would need a package outside the house and many more runs for d <= 3.

Every rounded point runs once (:class:`~bracing.optimize.evaluator.Evaluator`), the number of
real runs is capped by ``max_evaluations``, and the answer is the best feasible point of the
whole history (scan included).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bracing.engines import check_engine
from bracing.errors import BracingError, InvalidParameter, one_line
from bracing.evaluate import Status
from bracing.optimize.evaluate import DEFAULT_ENGINE
from bracing.optimize.evaluator import BudgetExhausted, Evaluation, Evaluator
from bracing.optimize.objective import Objective
from bracing.optimize.variables import MAX_VARIABLES, Variable, check_variables
from bracing.sweep.executors import Executor

__all__ = ["DEFAULT_MAX_EVALUATIONS", "DEFAULT_SCAN", "XTOL_FRACTION", "NoFeasiblePoint",
           "OptimizeResult", "SearchSettings", "check_engine", "minimize", "scan_grid"]

#: scan points per variable, by the number of variables
DEFAULT_SCAN = {1: 7, 2: 5, 3: 3}
#: real runs allowed, by the number of variables
DEFAULT_MAX_EVALUATIONS = {1: 25, 2: 60, 3: 100}
#: termination of the local search: this fraction of each variable's range
XTOL_FRACTION = 0.005
#: characters of a status's first reason in :meth:`OptimizeResult.infeasible_summary`
REASON_SHOWN = 160


class NoFeasiblePoint(BracingError):
    """No evaluated point of the range ran to the end."""


@dataclass(frozen=True)
class SearchSettings:
    """Settings of :func:`minimize`.

    Attributes:
        scan: scan points per variable, >= 2 (both ends of each range included); None: 7, 5
            or 3 for 1, 2 or 3 variables.
        max_evaluations: most real runs; None: 25, 60 or 100 for 1, 2 or 3 variables.
        xtol_fraction: the local search stops when its steps are below this fraction of each
            range.
    """

    scan: int | None = None
    max_evaluations: int | None = None
    xtol_fraction: float = XTOL_FRACTION

    def __post_init__(self) -> None:
        if self.scan is not None and (isinstance(self.scan, bool) or
                                      not isinstance(self.scan, int) or self.scan < 2):
            raise InvalidParameter(f"--scan: expected an integer >= 2, got {self.scan!r}")
        m = self.max_evaluations
        if m is not None and (isinstance(m, bool) or not isinstance(m, int) or m < 1):
            raise InvalidParameter(f"--max-evaluations: expected an integer >= 1, got {m!r}")
        if not 0 < self.xtol_fraction < 1:
            raise InvalidParameter(
                f"xtol_fraction: must be in (0, 1), got {self.xtol_fraction!r}")

    def scan_points(self, d: int) -> int:
        return self.scan if self.scan is not None else DEFAULT_SCAN[d]

    def budget(self, d: int) -> int:
        return (self.max_evaluations if self.max_evaluations is not None
                else DEFAULT_MAX_EVALUATIONS[d])


@dataclass(frozen=True)
class OptimizeResult:
    """What :func:`minimize` found.

    Attributes:
        variables: the decision variables.
        objective: the objective minimised.
        best: the feasible evaluation with the least objective; None when none ran.
        evaluations: real runs made.
        history: every evaluation, in the order they finished.
        method: the local method used after the scan.
        message: how the search ended.
        xtol_fraction: the search's tolerance, a fraction of each range (:meth:`at_bound`).
    """

    variables: tuple[Variable, ...]
    objective: Objective
    best: Evaluation | None
    evaluations: int
    history: tuple[Evaluation, ...]
    method: str
    message: str = ""
    xtol_fraction: float = XTOL_FRACTION

    def best_values(self) -> dict[str, float] | None:
        """Scenario key -> value at the optimum (each key of a joined variable listed)."""
        if self.best is None:
            return None
        return {key: x for v, x in zip(self.variables, self.best.values, strict=True)
                for key in v.keys}

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``bracing optimize --json``."""
        return {
            "objective": self.objective.name,
            "weight_J_per_m": self.objective.weight_J_per_m,
            "best": self.best_values(),
            "objective_value": None if self.best is None else self.best.objective,
            "evaluations": self.evaluations,
            "method": self.method,
            "message": self.message,
            "variables": [{"keys": list(v.keys), "lo": v.lo, "hi": v.hi}
                          for v in self.variables],
            "at_bound": self.at_bound(),
            "history": [e.to_dict(self.variables) for e in self.history],
        }

    def at_bound(self) -> dict[str, str | None]:
        """Per variable (by name): ``"lo"`` or ``"hi"`` when the optimum lies on that bound of
        its range, within the search's tolerance (``xtol_fraction`` of the range: nearer, the
        search cannot tell it from an optimum on or beyond the bound), else None; every entry
        None when nothing was feasible. An optimum on a bound says the least value may lie
        outside the range: widen it."""
        out: dict[str, str | None] = {v.name: None for v in self.variables}
        if self.best is None:
            return out
        for v, x in zip(self.variables, self.best.values, strict=True):
            tol = self.xtol_fraction * (v.hi - v.lo)
            if x - v.lo <= tol:
                out[v.name] = "lo"
            elif v.hi - x <= tol:
                out[v.name] = "hi"
        return out

    def bound_warnings(self) -> list[str]:
        """One line per variable whose optimum is on a bound (:meth:`at_bound`)."""
        if self.best is None:
            return []
        sides = self.at_bound()
        lines = []
        for v, x in zip(self.variables, self.best.values, strict=True):
            side = sides[v.name]
            if side is None:
                continue
            lower = side == "lo"
            lines.append(
                f"--vary {v.name}: the optimum {x:.6g} is on the {'lower' if lower else 'upper'}"
                f" bound of {v.lo:g}:{v.hi:g}; the least value may lie "
                f"{'below' if lower else 'above'} it: widen the range")
        return lines

    def infeasible_summary(self) -> str:
        """``"4 unreachable (first: why), 2 flat (first: why)"``: the statuses of the
        infeasible evaluations, most frequent first, each with the reason of its first
        evaluation (cut to :data:`REASON_SHOWN` characters)."""
        counts: dict[str, int] = {}
        first: dict[str, str] = {}
        for e in self.history:
            if not e.feasible:
                counts[e.status] = counts.get(e.status, 0) + 1
                first.setdefault(e.status, e.reason)
        return ", ".join(
            f"{n} {s}" + (f" (first: {one_line(first[s], REASON_SHOWN)})" if first[s] else "")
            for s, n in sorted(counts.items(), key=lambda t: -t[1]))

    def input_error(self) -> str | None:
        """The reason when no point ran because of the input: every evaluation
        ``bad_input`` (a missing robot file, an unknown frame, ...), all for one reason
        (the first); else None."""
        reasons = {e.reason for e in self.history}
        if self.history and all(e.status == Status.BAD_INPUT for e in self.history) and \
                len(reasons) == 1:
            return self.history[0].reason
        return None


def scan_grid(d: int, n: int) -> list[tuple[float, ...]]:
    """The scan's points in the unit box: ``n`` evenly spaced values per axis, both ends
    included, every combination (the first axis outermost)."""
    axis = np.linspace(0.0, 1.0, n)
    return [tuple(float(x) for x in p) for p in itertools.product(axis, repeat=d)]


def minimize(scenario: str, variables: Sequence[Variable], objective: Objective | None = None,
             *, overrides: Sequence[str] = (), engine: str = DEFAULT_ENGINE,
             executor: Executor | None = None, settings: SearchSettings | None = None,
             progress: bool = False, check: bool = True) -> OptimizeResult:
    """Minimise ``objective`` over ``variables`` of ``scenario`` (see the module docstring).

    Args:
        scenario: scenario name or path.
        variables: 1 to 3 decision variables.
        objective: default E*(T) of Eq. 35, ``energy_after_3s_J`` [J].
        overrides: ``--set`` overrides applied before the variables.
        engine: ``native`` or ``python`` (passed through to the simulator).
        executor: local processes or a Dask scheduler; default one process per CPU.
        settings: scan size, budget, tolerance.
        progress: a progress bar on stderr.
        check: check the variables against the scenario first (one scenario load per bound).

    Returns:
        The result; ``best`` is None when no point was feasible.

    Raises:
        InvalidParameter, ScenarioError: bad variables, overrides, engine or settings.
    """
    variables = tuple(variables)
    objective = objective or Objective()
    settings = settings or SearchSettings()
    check_engine(engine)
    if check:
        check_variables(variables, scenario, overrides)
    d = len(variables)
    if not 1 <= d <= MAX_VARIABLES:
        raise InvalidParameter(f"--vary: 1 to {MAX_VARIABLES} variables, got {d}")
    n_scan = settings.scan_points(d)
    budget = settings.budget(d)
    with Evaluator(scenario, variables, objective, overrides=overrides, engine=engine,
                   executor=executor, max_evaluations=budget, progress=progress) as ev:
        method = "brent" if d == 1 else "nelder-mead"
        message = ""
        try:
            scan_u = scan_grid(d, n_scan)
            scan = ev.batch([ev.from_unit(u) for u in scan_u])
            feasible = [k for k, e in enumerate(scan) if e.feasible]
            if not feasible:
                message = "no feasible point in the scan"
            elif d == 1:
                message = _brent(ev, scan, n_scan, settings.xtol_fraction)
            else:
                k0 = min(feasible, key=lambda k: scan[k].objective)  # type: ignore[arg-type, return-value]
                message = _nelder_mead(ev, np.array(scan_u[k0]), 0.5 / (n_scan - 1),
                                       settings.xtol_fraction)
        except BudgetExhausted:
            message = f"stopped after {budget} runs (the evaluation budget)"
        result = OptimizeResult(variables, objective, ev.best(), ev.evaluations,
                                tuple(ev.history), method, message, settings.xtol_fraction)
    on_bound = [f"{name} ({'lower' if side == 'lo' else 'upper'})"
                for name, side in result.at_bound().items() if side is not None]
    if on_bound:   # the local method's own message ("Solution found") does not know it
        result = dataclasses.replace(result, message=f"{message.rstrip('.')}; the optimum is "
                                                     f"on a bound: {', '.join(on_bound)}")
    return result


def _brent(ev: Evaluator, scan: Sequence[Evaluation], n_scan: int, xtol: float) -> str:
    """Brent's bounded method on the bracket around the best feasible scan point."""
    from scipy.optimize import minimize_scalar

    objs = [np.inf if e.objective is None else e.objective for e in scan]
    k = int(np.argmin(objs))
    step = 1.0 / (n_scan - 1)
    lo, hi = max(0.0, (k - 1) * step), min(1.0, (k + 1) * step)
    res = minimize_scalar(lambda u: ev.unit_objective([u]), bounds=(lo, hi), method="bounded",
                          options={"xatol": xtol})
    return f"brent on [{ev.from_unit([lo])[0]:.6g}, {ev.from_unit([hi])[0]:.6g}]: {res.message}"


def _nelder_mead(ev: Evaluator, u0: np.ndarray, half_step: float, xtol: float) -> str:
    """Bounded Nelder-Mead in unit-box coordinates from ``u0``."""
    from scipy.optimize import minimize as sp_minimize

    d = len(u0)
    simplex = [u0]
    for i in range(d):
        u = u0.copy()
        u[i] = u0[i] + half_step if u0[i] + half_step <= 1.0 else u0[i] - half_step
        simplex.append(u)
    res = sp_minimize(ev.unit_objective, u0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * d,
                      options={"initial_simplex": np.array(simplex), "xatol": xtol,
                               "fatol": np.inf, "maxfev": 10_000})
    return f"nelder-mead: {res.message}"
