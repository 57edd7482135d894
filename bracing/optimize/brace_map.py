"""The map of the optimal brace: y_d2 minimising E*(T) (Eq. 35) for every (target centre,
payload) of a grid, as a DataFrame stored in a Parquet file, with interpolation and a plot.

:func:`compute_map` runs one 1-D optimisation (:func:`bracing.optimize.search.minimize`, a
scan and Brent's method) per cell; the cells are the independent items sent together to the
executor (local processes or Dask), each cell's runs made in its worker. :class:`BraceMap` is
what the online controller reads: ``BraceMap.load(path).target(center_y_m, payload_kg)``.

Columns, one row per cell (units in the names): ``center_y_m``, ``center_z_m``,
``payload_kg``, ``yd2_opt_m``, ``S_opt_m`` (= y_c - y_d2, the paper's S), ``E_star_min_J``,
``rms_hand_error_m`` and ``mean_fn_N`` at the optimum, ``evaluations``, ``status`` (``ok`` or
``infeasible``), ``reason``, ``history`` (JSON of every run of the cell). The Parquet
metadata key ``bracing.map`` holds the provenance: scenario, overrides, the varied keys and
range, engine, bracing version, creation time.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from bracing import paper
from bracing.errors import BracingError, InvalidParameter
from bracing.optimize.evaluate import DEFAULT_ENGINE
from bracing.optimize.executor import Executor
from bracing.optimize.objective import ENERGY_KEY, TRACKING_KEY, Objective
from bracing.optimize.search import SearchSettings, check_engine, minimize
from bracing.optimize.variables import Variable, check_variables

if TYPE_CHECKING:
    import pandas as pd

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
#: Parquet metadata key of the provenance
METADATA_KEY = b"bracing.map"
COLUMNS = ("center_y_m", "center_z_m", "payload_kg", "yd2_opt_m", "S_opt_m", "E_star_min_J",
           "rms_hand_error_m", "mean_fn_N", "evaluations", "status", "reason", "history")


class MapError(BracingError):
    """A map file is missing, malformed, or has no optimum where it is asked."""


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


class BraceMap:
    """The optimal brace over (y_c, payload) at one z_c, read by the online controller.

    Args:
        frame: one row per cell with at least ``center_y_m``, ``center_z_m``, ``payload_kg``,
            ``yd2_opt_m``, ``E_star_min_J``, ``status``; the cells a full grid over the
            distinct y_c and payloads, at a single z_c.
        provenance: how the map was made (scenario, overrides, engine, version, ...).

    Raises:
        MapError: a column is missing, the cells are not a full grid, or z_c varies.
    """

    REQUIRED = ("center_y_m", "center_z_m", "payload_kg", "yd2_opt_m", "E_star_min_J",
                "status")

    def __init__(self, frame: pd.DataFrame, provenance: Mapping[str, Any] | None = None
                 ) -> None:
        missing = [c for c in self.REQUIRED if c not in frame.columns]
        if missing:
            raise MapError(f"brace map: missing column(s) {', '.join(missing)}; "
                           f"a map has {', '.join(self.REQUIRED)}")
        if len(frame) == 0:
            raise MapError("brace map: has no cells")
        frame = frame.sort_values(["center_y_m", "payload_kg"]).reset_index(drop=True)
        zs = sorted(set(frame["center_z_m"].astype(float)))
        if len(zs) != 1:
            raise MapError(f"brace map: center_z_m must be one value, got {zs}")
        self.centers_y_m = np.array(sorted(set(frame["center_y_m"].astype(float))))
        self.payloads_kg = np.array(sorted(set(frame["payload_kg"].astype(float))))
        if len(frame) != len(self.centers_y_m) * len(self.payloads_kg) or frame.duplicated(
                ["center_y_m", "payload_kg"]).any():
            raise MapError(
                f"brace map: the cells must be a full grid of center_y_m x payload_kg "
                f"({len(self.centers_y_m)} x {len(self.payloads_kg)}), got {len(frame)} rows")
        self.center_z_m = zs[0]
        self.frame = frame
        self.provenance = dict(provenance or {})
        shape = (len(self.centers_y_m), len(self.payloads_kg))
        ok = (frame["status"] == "ok").to_numpy() & np.isfinite(
            frame["yd2_opt_m"].astype(float).to_numpy())
        self._yd2 = np.where(ok, frame["yd2_opt_m"].astype(float), np.nan).reshape(shape)
        self._ok = ok.reshape(shape)

    # ----------------------------------------------------------------------------- files
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the map as Parquet (provenance in the metadata), whole or not at all."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        from bracing.io import atomic_file

        table = pa.Table.from_pandas(self.frame, preserve_index=False)
        meta = dict(table.schema.metadata or {})
        meta[METADATA_KEY] = json.dumps(self.provenance).encode()
        table = table.replace_schema_metadata(meta)
        with atomic_file(path) as tmp:
            pq.write_table(table, tmp)
        return Path(path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> BraceMap:
        """Read a map written by :meth:`save`.

        Raises:
            MapError: the file is missing, is not Parquet, or is not a brace map.
        """
        import pyarrow.parquet as pq

        p = Path(path)
        if not p.is_file():
            raise MapError(f"brace map: no file {str(p)!r}")
        try:
            table = pq.read_table(p)
        except Exception as exc:  # pyarrow raises ArrowInvalid, OSError, ...
            raise MapError(f"brace map: {p.name} is not a Parquet file ({exc})") from None
        raw = (table.schema.metadata or {}).get(METADATA_KEY)
        provenance = json.loads(raw) if raw else {}
        return cls(table.to_pandas(), provenance)

    # ---------------------------------------------------------------------- interpolation
    def target(self, center_y_m: float, payload_kg: float) -> float:
        """The optimal brace position y_d2 [m] for a target centre y_c [m] and a payload [kg].

        Bilinear interpolation between the four surrounding cells (linear along an axis with a
        single value); outside the grid the query is clamped to its edge.

        Raises:
            MapError: a cell the interpolation needs has no optimum (status not ``ok``).
            InvalidParameter: a query that is not a finite number.
        """
        for name, x in (("center_y_m", center_y_m), ("payload_kg", payload_kg)):
            if isinstance(x, bool) or not isinstance(x, (int, float, np.floating)) or \
                    not math.isfinite(x):
                raise InvalidParameter(f"{name}: must be a finite number, got {x!r}")
        (i0, i1, wy) = _bracket(self.centers_y_m, float(center_y_m))
        (j0, j1, wm) = _bracket(self.payloads_kg, float(payload_kg))
        corners = [(i, j, w) for i, j, w in (
            (i0, j0, (1 - wy) * (1 - wm)), (i1, j0, wy * (1 - wm)),
            (i0, j1, (1 - wy) * wm), (i1, j1, wy * wm)) if w > 0.0]
        if not corners:  # exactly on a cell
            corners = [(i0, j0, 1.0)]
        for i, j, _ in corners:
            if not self._ok[i, j]:
                row = self.frame.iloc[i * len(self.payloads_kg) + j]
                raise MapError(
                    f"brace map: no optimum at center_y_m = {self.centers_y_m[i]:g} m, "
                    f"payload_kg = {self.payloads_kg[j]:g} kg ({row['status']}), needed for "
                    f"({float(center_y_m):g} m, {float(payload_kg):g} kg)")
        return float(sum(w * self._yd2[i, j] for i, j, w in corners))

    # -------------------------------------------------------------------------------- plot
    def plot(self, path: str | os.PathLike[str]) -> Path:
        """A PNG: y_d2,opt [m] against payload per centre (left), E*_min [kJ] (right)."""
        from bracing.canvas import figure, save_atomic

        fig = figure(10.0, 4.2)
        ax_y, ax_e = fig.subplots(1, 2)
        from matplotlib import colormaps

        cmap = colormaps["viridis"]
        n = len(self.centers_y_m)
        for i, yc in enumerate(self.centers_y_m):
            rows = self.frame[self.frame["center_y_m"] == yc]
            ok = rows[rows["status"] == "ok"]
            color = cmap(0.1 + 0.8 * i / max(1, n - 1))
            label = f"y_c = {yc:g} m"
            ax_y.plot(ok["payload_kg"], ok["yd2_opt_m"], "o-", color=color, label=label)
            ax_e.plot(ok["payload_kg"], ok["E_star_min_J"] / 1e3, "o-", color=color,
                      label=label)
        ax_y.set_xlabel("payload M [kg]")
        ax_y.set_ylabel("optimal brace position y_d2 [m]")
        ax_y.set_title(f"optimal brace, z_c = {self.center_z_m:g} m", fontsize=10)
        ax_e.set_xlabel("payload M [kg]")
        ax_e.set_ylabel("E*_min(T), Eq. 35 [kJ]")
        ax_e.set_title("least bracing energy", fontsize=10)
        for ax in (ax_y, ax_e):
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
        return save_atomic(fig, path)

    def __repr__(self) -> str:
        return (f"BraceMap({len(self.centers_y_m)} centres x {len(self.payloads_kg)} payloads "
                f"at z_c = {self.center_z_m:g} m, {int(self._ok.sum())} cells ok)")


def _bracket(axis: np.ndarray, x: float) -> tuple[int, int, float]:
    """(i0, i1, w): x lies between axis[i0] and axis[i1] at the weight w of axis[i1],
    clamped to the ends."""
    if len(axis) == 1 or x <= axis[0]:
        return 0, 0, 0.0
    if x >= axis[-1]:
        k = len(axis) - 1
        return k, k, 0.0
    i1 = int(np.searchsorted(axis, x, side="right"))
    i0 = i1 - 1
    return i0, i1, (x - axis[i0]) / (axis[i1] - axis[i0])
