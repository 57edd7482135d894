"""The map of the optimal brace computed: the brace target minimising E*(T) (Eq. 35) for every
cell of a grid.

Two kinds of map, chosen by the scenario's coordinates (the file format:
:mod:`bracing.brace_map`):

- a planar arm (2-D coordinates): y_d2 along the floor for every (target centre y_c,
  payload), one 1-D optimisation per cell (a scan and Brent's method), the paper's Sec. 4.6;
- a spatial arm (3-D coordinates): the brace target in its surface plane, both in-plane world
  coordinates (x and y on a table, the two others on a wall), for every payload at the
  scenario's target centre: one 2-D optimisation per cell (a 5 x 5 scan, then Nelder-Mead,
  at most :data:`POINT_MAX_EVALUATIONS` runs), each in-plane coordinate searched within
  :data:`DEFAULT_HALF_RANGE_M` of the scenario's brace target unless a range is given.

The brace point starts at the target it holds (``initial_m`` moves with ``target_m``), as the
paper's sweep does. :func:`compute_map` sends the cells together to the executor (local
processes or Dask), each cell's runs made in its worker, and returns a
:class:`~bracing.brace_map.BraceMap` that the online controller reads:
``BraceMap.load(path).target(center_y_m, payload_kg)`` (planar) or ``.point(payload_kg)``
(spatial). The format lives below the simulation; it is re-exported here.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bracing import paper
from bracing.brace_map import (
    COLUMNS,
    HOLDS_POINT,
    HOLDS_YD2,
    METADATA_KEY,
    POINT_COLUMNS,
    BraceMap,
    MapError,
)
from bracing.engines import check_engine
from bracing.errors import InvalidParameter, ScenarioError
from bracing.optimize.evaluate import DEFAULT_ENGINE
from bracing.optimize.objective import ENERGY_KEY, TRACKING_KEY, Objective
from bracing.optimize.search import OptimizeResult, SearchSettings, minimize
from bracing.optimize.variables import Variable, check_variables
from bracing.scenario import Scenario, load_scenario, require_circle
from bracing.sweep.executors import Executor, thread_safe

__all__ = ["COLUMNS", "DEFAULT_CENTERS_Y_M", "DEFAULT_CENTER_Z_M", "DEFAULT_HALF_RANGE_M",
           "DEFAULT_PAYLOADS_KG", "DEFAULT_POINT_PAYLOADS_KG", "DEFAULT_SCENARIO",
           "DEFAULT_YD2_RANGE_M", "METADATA_KEY", "POINT_COLUMNS", "POINT_MAX_EVALUATIONS",
           "POINT_SCAN", "YD2_KEYS", "BraceMap", "MapCell", "MapError", "PointCell",
           "compute_map", "optimize_cell"]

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
#: payloads [kg] of a spatial arm's map by default: three cells
DEFAULT_POINT_PAYLOADS_KG = (0.0, 0.5, 1.0)
#: half width [m] of the default range of each in-plane coordinate, around the brace target
DEFAULT_HALF_RANGE_M = 0.15
#: a spatial cell's search: scan points per in-plane coordinate, and most runs per cell
POINT_SCAN = 5
POINT_MAX_EVALUATIONS = 45
#: the world axes by index
AXES = ("x", "y", "z")
#: a cell's outcome key (not a column): the input error when none of its runs could be built
INPUT_ERROR = "input_error"


@dataclass(frozen=True)
class MapCell:
    """One cell of a planar map: a target centre (y_c, z_c) [m] and a payload [kg]."""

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

    def row(self) -> dict[str, Any]:
        return {"center_y_m": self.center_y_m, "center_z_m": self.center_z_m,
                "payload_kg": self.payload_kg}


@dataclass(frozen=True)
class PointCell:
    """One cell of a spatial map: a payload [kg] at the scenario's target centre (3,) [m]."""

    center_m: tuple[float, float, float]
    payload_kg: float

    @property
    def key(self) -> str:
        return f"m={self.payload_kg:.4f}"

    def overrides(self) -> list[str]:
        """The scenario overrides of the cell: its payload (the centre is the scenario's)."""
        return [f"payload_kg={self.payload_kg!r}"]

    def row(self) -> dict[str, Any]:
        x, y, z = self.center_m
        return {"center_x_m": x, "center_y_m": y, "center_z_m": z,
                "payload_kg": self.payload_kg}


def _at_bound(res: OptimizeResult, axes: Sequence[str]) -> str:
    """``"x:hi,y:lo"``: the searched coordinates whose optimum is on a bound."""
    sides = list(res.at_bound().values())
    return ",".join(f"{a}:{s}" for a, s in zip(axes, sides, strict=True) if s is not None)


@thread_safe
def optimize_cell(cell: MapCell | PointCell, scenario: str, overrides: Sequence[str],
                  engine: str, variables: Sequence[Variable], axes: Sequence[str],
                  brace_m: Sequence[float] = (), scan: int | None = None,
                  max_evaluations: int | None = None) -> dict[str, Any]:
    """The optimal brace of one cell (run in a worker, its runs in that worker's process).

    Args:
        cell: the cell.
        scenario, overrides, engine: as :func:`compute_map`.
        variables: y_d2 (planar), or the two in-plane coordinates of the brace target.
        axes: the variables' names in the map (``yd2``, or world axes ``x``, ``y``, ``z``).
        brace_m: a spatial map's brace target (3,) [m]: its coordinate along the surface
            normal, which the cell keeps.
        scan, max_evaluations: as :class:`SearchSettings`.
    """
    res = minimize(scenario, variables, Objective(ENERGY_KEY),
                   overrides=[*overrides, *cell.overrides()], engine=engine,
                   executor=Executor(workers=1),
                   settings=SearchSettings(scan=scan, max_evaluations=max_evaluations),
                   check=False)
    history = json.dumps([e.to_dict(res.variables) for e in res.history])
    if res.best is None:
        if isinstance(cell, MapCell):
            what = f"y_d2 in {variables[0].lo:g}-{variables[0].hi:g} m"
        else:
            what = "brace target with " + ", ".join(
                f"{a} in {v.lo:g}-{v.hi:g} m" for a, v in zip(axes, variables, strict=True))
        return {"status": "infeasible", "evaluations": res.evaluations,
                "reason": f"no feasible {what} ({res.infeasible_summary()})",
                "history": history, "at_bound": "", INPUT_ERROR: res.input_error()}
    best = res.best
    out: dict[str, Any] = {
        "status": "ok", "reason": "", "E_star_min_J": best.objective,
        "evaluations": res.evaluations, "rms_hand_error_m": best.summary.get(TRACKING_KEY),
        "mean_fn_N": best.summary.get("mean_fn_N"), "history": history,
        "at_bound": _at_bound(res, axes)}
    if isinstance(cell, MapCell):
        y = best.values[0]
        out.update(yd2_opt_m=y, S_opt_m=cell.center_y_m - y)
    else:
        point = [float(c) for c in brace_m]
        for a, x in zip(axes, best.values, strict=True):
            point[AXES.index(a)] = x
        out.update(brace_x_m=point[0], brace_y_m=point[1], brace_z_m=point[2])
    return out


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


@dataclass(frozen=True)
class MapPlan:
    """What a map varies, decided from the scenario: what it holds, its variables (their
    names in the map), its cells, and a spatial map's brace target (3,) [m]."""

    holds: str
    variables: tuple[Variable, ...]
    axes: tuple[str, ...]
    cells: tuple[MapCell | PointCell, ...]
    brace_m: tuple[float, ...] = ()


def _planar_plan(centers_y_m: Sequence[float] | None, center_z_m: float | None,
                 payloads_kg: Sequence[float] | None,
                 yd2_range_m: tuple[float, float] | None,
                 brace_ranges_m: Mapping[str, tuple[float, float]] | None) -> MapPlan:
    if brace_ranges_m:
        axis = sorted(brace_ranges_m)[0]
        raise InvalidParameter(f"--brace-{axis}: applies to a spatial arm's map (3-D "
                               "coordinates); a planar arm's map varies y_d2 (--yd2)")
    ys = _numbers(DEFAULT_CENTERS_Y_M if centers_y_m is None else centers_y_m, "--centers-y")
    ms = _numbers(DEFAULT_PAYLOADS_KG if payloads_kg is None else payloads_kg, "--payloads",
                  minimum=0.0)
    zc = _numbers([DEFAULT_CENTER_Z_M if center_z_m is None else center_z_m], "--center-z")[0]
    lo, hi = DEFAULT_YD2_RANGE_M if yd2_range_m is None else yd2_range_m
    var = Variable(YD2_KEYS, float(lo), float(hi))
    return MapPlan(HOLDS_YD2, (var,), ("yd2",), tuple(MapCell(y, zc, m) for y in ys
                                                      for m in ms))


def _check_brace_freedom(sc: Scenario, varied: int) -> None:
    """Refuse, in one line, a spatial map whose arm cannot move its brace point in ``varied``
    in-plane directions at all: with the hand at ``hand.initial_m`` (3 coordinates: the
    initial pose places it whole) and each brace point on its surface (1 each) the initial
    pose leaves n - 3 - p directions of the joints, and the brace targets a map varies are
    ``varied`` more constraints (a 5-joint arm braced at one point keeps one: its brace can
    slide along a curve, which a scan over the plane never meets)."""
    from bracing.stages.robot import parsed_robot

    n = parsed_robot(sc).model.nv
    task, p = 3, len(sc.braces)
    free = n - task - p
    if free < varied:
        raise InvalidParameter(
            f"brace-map: robot {Path(sc.robot).name} has {n} joints: with the hand at "
            f"hand.initial_m and {p} brace point(s) on their surfaces its brace point can move "
            f"in {max(free, 0)} direction(s), but the map varies {varied} (it needs at least "
            f"{task + p + varied} joints)")


def _spatial_plan(scenario: str, overrides: Sequence[str],
                  centers_y_m: Sequence[float] | None, center_z_m: float | None,
                  payloads_kg: Sequence[float] | None,
                  yd2_range_m: tuple[float, float] | None,
                  brace_ranges_m: Mapping[str, tuple[float, float]] | None) -> MapPlan:
    for flag, given in (("--centers-y", centers_y_m), ("--center-z", center_z_m),
                        ("--yd2", yd2_range_m)):
        if given is not None:
            raise InvalidParameter(
                f"{flag}: applies to a planar arm's map; a spatial arm's map (3-D coordinates) "
                "holds the brace target per payload at the scenario's target centre (move it "
                "with --set target.center_m=[x,y,z]; the brace ranges: --brace-x/-y/-z)")
    sc = load_scenario(scenario, list(overrides))
    if not sc.braces:
        raise InvalidParameter(f"brace-map: scenario {sc.name} has no brace to place")
    b = sc.braces[0]
    given_m = b.target_m if b.target_m is not None else b.initial_m
    if given_m is None or len(given_m) != 3:
        raise InvalidParameter("brace-map: braces.0.target_m (or initial_m) must be a 3-D "
                               "point [x, y, z] in m on a spatial arm")
    n = [float(c) for c in b.normal]
    axes = tuple(a for a, c in zip(AXES, n, strict=True) if c == 0.0)
    if len(axes) != 2:
        raise InvalidParameter(
            f"brace-map: braces.0.normal {n} is not along a world axis; a spatial arm's map "
            "varies the two world coordinates of the brace's surface plane (a table or a "
            "wall: a normal like [0, 0, 1])")
    ranges = dict(brace_ranges_m or {})
    for axis in ranges:
        if axis not in axes:
            raise InvalidParameter(
                f"--brace-{axis}: {axis} is along the brace surface's normal {n}; the map "
                f"varies {' and '.join(axes)}")
    variables = []
    for a in axes:
        i = AXES.index(a)
        c = float(given_m[i])
        lo, hi = ranges.get(a, (round(c - DEFAULT_HALF_RANGE_M, 9),
                                round(c + DEFAULT_HALF_RANGE_M, 9)))
        variables.append(Variable((f"braces.0.target_m.{i}", f"braces.0.initial_m.{i}"),
                                  float(lo), float(hi)))
    _check_brace_freedom(sc, len(axes))
    ms = _numbers(DEFAULT_POINT_PAYLOADS_KG if payloads_kg is None else payloads_kg,
                  "--payloads", minimum=0.0)
    centre = tuple(float(c) for c in sc.target.center_m)
    cells = tuple(PointCell(centre, m) for m in ms)  # type: ignore[arg-type]
    return MapPlan(HOLDS_POINT, tuple(variables), axes, cells,
                   tuple(float(c) for c in given_m))


def plan_map(scenario: str, overrides: Sequence[str] = (), *,
             centers_y_m: Sequence[float] | None = None, center_z_m: float | None = None,
             payloads_kg: Sequence[float] | None = None,
             yd2_range_m: tuple[float, float] | None = None,
             brace_ranges_m: Mapping[str, tuple[float, float]] | None = None) -> MapPlan:
    """The map a scenario asks for: a ``yd2`` map when its target centre is 2-D (a planar
    arm), a ``brace_point`` map when it is 3-D (a spatial arm). The arguments are those of
    :func:`compute_map`; each applies to one kind and is refused for the other."""
    sc = load_scenario(scenario, list(overrides))
    require_circle(sc, "brace-map")
    if len(sc.target.center_m) == 2:
        return _planar_plan(centers_y_m, center_z_m, payloads_kg, yd2_range_m, brace_ranges_m)
    return _spatial_plan(scenario, overrides, centers_y_m, center_z_m, payloads_kg,
                         yd2_range_m, brace_ranges_m)


def compute_map(*, scenario: str = DEFAULT_SCENARIO,
                centers_y_m: Sequence[float] | None = None,
                center_z_m: float | None = None,
                payloads_kg: Sequence[float] | None = None,
                yd2_range_m: tuple[float, float] | None = None,
                brace_ranges_m: Mapping[str, tuple[float, float]] | None = None,
                overrides: Sequence[str] = (), engine: str = DEFAULT_ENGINE,
                executor: Executor | None = None, scan: int | None = None,
                max_evaluations: int | None = None, progress: bool = False) -> BraceMap:
    """Optimise the brace for every cell, in parallel over the cells.

    Args:
        scenario: the braced scenario (default ``fig16_base``).
        centers_y_m: planar: target centres y_c [m] (default 0.8-1.0 m).
        center_z_m: planar: their height z_c [m] (default 0.5 m).
        payloads_kg: payloads [kg], >= 0 (planar default 0-1.2 kg in 0.2 kg; spatial
            :data:`DEFAULT_POINT_PAYLOADS_KG`).
        yd2_range_m: planar: the range (lo, hi) of y_d2 searched [m] (default 0.2-1.0 m).
        brace_ranges_m: spatial: {axis: (lo, hi)} [m] of the in-plane world coordinates
            searched (default the brace target +- :data:`DEFAULT_HALF_RANGE_M`).
        overrides: ``--set`` overrides applied before each cell's.
        engine: passed through to the simulator.
        executor: local processes (one cell per worker at a time) or Dask.
        scan, max_evaluations: per cell, as in :class:`SearchSettings` (spatial default
            :data:`POINT_SCAN`, :data:`POINT_MAX_EVALUATIONS`).
        progress: a progress bar over the cells on stderr.

    Raises:
        InvalidParameter, ScenarioError: bad axes, range, overrides or engine, or an argument
            of the other kind of map.
    """
    from tqdm import tqdm

    check_engine(engine)
    plan = plan_map(scenario, overrides, centers_y_m=centers_y_m, center_z_m=center_z_m,
                    payloads_kg=payloads_kg, yd2_range_m=yd2_range_m,
                    brace_ranges_m=brace_ranges_m)
    if plan.holds == HOLDS_POINT:
        scan = POINT_SCAN if scan is None else scan
        max_evaluations = POINT_MAX_EVALUATIONS if max_evaluations is None else max_evaluations
    SearchSettings(scan=scan, max_evaluations=max_evaluations)  # validates
    check_variables(plan.variables, scenario, [*overrides, *plan.cells[0].overrides()])
    extra = {"scenario": scenario, "overrides": tuple(overrides), "engine": engine,
             "variables": plan.variables, "axes": plan.axes, "brace_m": plan.brace_m,
             "scan": scan, "max_evaluations": max_evaluations}
    rows: dict[str, dict[str, Any]] = {}
    t0 = time.perf_counter()
    with tqdm(total=len(plan.cells), desc="brace map", unit="cell", file=sys.stderr,
              disable=not progress, dynamic_ncols=True) as bar:
        for cell, out in (executor or Executor()).run(plan.cells, optimize_cell, extra):
            rows[cell.key] = {**cell.row(), **out}
            bar.update(1)
    errors = {r.get(INPUT_ERROR) for r in rows.values()}
    if len(errors) == 1 and None not in errors:   # no cell ran, for the scenario's own reason
        raise ScenarioError(str(errors.pop()))
    provenance: dict[str, Any] = {
        "scenario": scenario, "overrides": list(overrides), "holds": plan.holds,
        "axes": list(plan.axes), "ranges_m": {a: [v.lo, v.hi] for a, v in
                                              zip(plan.axes, plan.variables, strict=True)},
        "objective": ENERGY_KEY, "engine": engine, "scan": scan,
        "max_evaluations": max_evaluations,
        "bracing_version": _version(), "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "wall_time_s": round(time.perf_counter() - t0, 2),
        "runs": int(sum(int(r.get("evaluations") or 0) for r in rows.values())),
    }
    if plan.holds == HOLDS_YD2:
        var = plan.variables[0]
        provenance.update(keys=list(var.keys), yd2_range_m=[var.lo, var.hi])
    else:
        provenance.update(keys=[list(v.keys) for v in plan.variables])
    import pandas as pd

    columns = COLUMNS if plan.holds == HOLDS_YD2 else POINT_COLUMNS
    frame = pd.DataFrame([rows[c.key] for c in plan.cells], columns=list(columns))
    return BraceMap(frame, provenance, plan.holds)


def _version() -> str:
    import bracing

    return str(bracing.__version__)
