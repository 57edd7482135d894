"""The map of the optimal brace computed: y_d2 minimising E*(T) (Eq. 35) for every (target
centre, payload) of a grid.

:func:`compute_map` runs one 1-D optimisation (:func:`bracing.optimize.search.minimize`, a
scan and Brent's method) per cell; the cells are the independent items sent together to the
executor (local processes or Dask), each cell's runs made in its worker. The result is a
:class:`~bracing.brace_map.BraceMap`, the file format (columns, Parquet, lookup, plot) that
the online controller reads: ``BraceMap.load(path).target(center_y_m, payload_kg)``. The
format lives below the simulation (:mod:`bracing.brace_map`); it is re-exported here.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from bracing import paper
from bracing.brace_map import COLUMNS, METADATA_KEY, BraceMap, MapError
from bracing.engines import check_engine
from bracing.errors import InvalidParameter
from bracing.optimize.evaluate import DEFAULT_ENGINE
from bracing.optimize.objective import ENERGY_KEY, TRACKING_KEY, Objective
from bracing.optimize.search import SearchSettings, minimize
from bracing.optimize.variables import Variable, check_variables
from bracing.scenario import load_scenario, require_circle
from bracing.sweep.executors import Executor

__all__ = ["COLUMNS", "DEFAULT_CENTERS_Y_M", "DEFAULT_CENTER_Z_M", "DEFAULT_PAYLOADS_KG",
           "DEFAULT_SCENARIO", "DEFAULT_YD2_RANGE_M", "METADATA_KEY", "YD2_KEYS", "BraceMap",
           "MapCell", "MapError", "compute_map", "optimize_cell"]

#: the scenario of the paper's sweep (Fig. 16-22)
DEFAULT_SCENARIO = "fig16_base"
#: the keys the map varies: the brace target y_d2, the elbow starting there (Sec. 4.6)
YD2_KEYS = ("braces.0.target_m.0", "braces.0.initial_m.0")
#: the paper's range of y_d2 [m] (Fig. 15: w1 to w17)
DEFAULT_YD2_RANGE_M = (paper.YD2_M[0], paper.YD2_M[-1])
#: default centres y_c [m] (at z_c = 0.5 m) and the paper's payloads [kg] (Fig. 16-22)
DEFAULT_CENTERS_Y_M = (0.8, 0.85, 0.9, 0.95, 1.0)
DEFAULT_CENTER_Z_M = 0.5
DEFAULT_PAYLOADS_KG = paper.PAYLOADS_KG


@dataclass(frozen=True)
class MapCell:
    """One cell of the map: a target centre (y_c, z_c) [m] and a payload [kg]."""

    center_y_m: float
    center_z_m: float
    payload_kg: float

    @property
    def key(self) -> str:
        return (f"yc={self.center_y_m:.4f}|zc={self.center_z_m:.4f}"
                f"|m={self.payload_kg:.4f}")

    def overrides(self) -> list[str]:
        """The scenario overrides of the cell (as the paper's sweep sets them)."""
        c = f"[{self.center_y_m!r},{self.center_z_m!r}]"
        return [f"target.center_m={c}", f"hand.initial_m={c}", f"payload_kg={self.payload_kg!r}"]


def optimize_cell(cell: MapCell, scenario: str, overrides: Sequence[str], engine: str,
                  yd2_range_m: tuple[float, float], scan: int | None = None,
                  max_evaluations: int | None = None) -> dict[str, Any]:
    """The optimal y_d2 of one cell (run in a worker, its runs in that worker's process)."""
    var = Variable(YD2_KEYS, *yd2_range_m)
    res = minimize(scenario, [var], Objective(ENERGY_KEY),
                   overrides=[*overrides, *cell.overrides()], engine=engine,
                   executor=Executor(workers=1),
                   settings=SearchSettings(scan=scan, max_evaluations=max_evaluations),
                   check=False)
    history = json.dumps([e.to_dict(res.variables) for e in res.history])
    if res.best is None:
        return {"status": "infeasible", "evaluations": res.evaluations,
                "reason": f"no feasible y_d2 in {yd2_range_m[0]:g}-{yd2_range_m[1]:g} m "
                          f"({res.infeasible_summary()})", "history": history}
    y = res.best.values[0]
    return {"status": "ok", "reason": "", "yd2_opt_m": y, "S_opt_m": cell.center_y_m - y,
            "E_star_min_J": res.best.objective, "evaluations": res.evaluations,
            "rms_hand_error_m": res.best.summary.get(TRACKING_KEY),
            "mean_fn_N": res.best.summary.get("mean_fn_N"), "history": history}


def _numbers(values: Sequence[float], name: str, minimum: float | None = None
             ) -> tuple[float, ...]:
    out = []
    for x in values:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise InvalidParameter(f"{name}: values must be finite numbers, got {x!r}")
        if minimum is not None and x < minimum:
            raise InvalidParameter(f"{name}: values must be >= {minimum:g}, got {x:g}")
        out.append(float(x))
    if not out:
        raise InvalidParameter(f"{name}: give at least one value")
    if len(set(out)) != len(out):
        raise InvalidParameter(f"{name}: a value is repeated")
    return tuple(sorted(out))


def compute_map(*, scenario: str = DEFAULT_SCENARIO,
                centers_y_m: Sequence[float] = DEFAULT_CENTERS_Y_M,
                center_z_m: float = DEFAULT_CENTER_Z_M,
                payloads_kg: Sequence[float] = DEFAULT_PAYLOADS_KG,
                yd2_range_m: tuple[float, float] = DEFAULT_YD2_RANGE_M,
                overrides: Sequence[str] = (), engine: str = DEFAULT_ENGINE,
                executor: Executor | None = None, scan: int | None = None,
                max_evaluations: int | None = None, progress: bool = False) -> BraceMap:
    """Optimise y_d2 for every (y_c, payload) cell, in parallel over the cells.

    Args:
        scenario: the braced scenario (default ``fig16_base``).
        centers_y_m: target centres y_c [m].
        center_z_m: their height z_c [m].
        payloads_kg: payloads [kg], >= 0.
        yd2_range_m: the range (lo, hi) of y_d2 searched [m].
        overrides: ``--set`` overrides applied before each cell's.
        engine: passed through to the simulator.
        executor: local processes (one cell per worker at a time) or Dask.
        scan, max_evaluations: per cell, as in :class:`SearchSettings`.
        progress: a progress bar over the cells on stderr.

    Raises:
        InvalidParameter, ScenarioError: bad axes, range, overrides or engine.
    """
    from tqdm import tqdm

    ys = _numbers(centers_y_m, "--centers-y")
    ms = _numbers(payloads_kg, "--payloads", minimum=0.0)
    zc = _numbers([center_z_m], "--center-z")[0]
    check_engine(engine)
    SearchSettings(scan=scan, max_evaluations=max_evaluations)  # validates
    var = Variable(YD2_KEYS, *(float(b) for b in yd2_range_m))
    cells = [MapCell(y, zc, m) for y in ys for m in ms]
    check_variables([var], scenario, [*overrides, *cells[0].overrides()])
    require_circle(load_scenario(scenario, list(overrides)), "brace-map")
    extra = {"scenario": scenario, "overrides": tuple(overrides), "engine": engine,
             "yd2_range_m": (var.lo, var.hi), "scan": scan, "max_evaluations": max_evaluations}
    rows: dict[str, dict[str, Any]] = {}
    t0 = time.perf_counter()
    with tqdm(total=len(cells), desc="brace map", unit="cell", file=sys.stderr,
              disable=not progress, dynamic_ncols=True) as bar:
        for cell, out in (executor or Executor()).run(cells, optimize_cell, extra):
            rows[cell.key] = {"center_y_m": cell.center_y_m, "center_z_m": cell.center_z_m,
                              "payload_kg": cell.payload_kg, **out}
            bar.update(1)
    provenance = {
        "scenario": scenario, "overrides": list(overrides), "keys": list(YD2_KEYS),
        "yd2_range_m": [var.lo, var.hi], "objective": ENERGY_KEY, "engine": engine,
        "bracing_version": _version(), "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "wall_time_s": round(time.perf_counter() - t0, 2),
        "runs": int(sum(int(r.get("evaluations") or 0) for r in rows.values())),
    }
    import pandas as pd

    frame = pd.DataFrame([rows[c.key] for c in cells], columns=list(COLUMNS))
    return BraceMap(frame, provenance)


def _version() -> str:
    import bracing

    return str(bracing.__version__)
