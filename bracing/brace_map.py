"""The brace map's file: the optimal brace target per (target centre, payload), as a DataFrame
stored in a Parquet file, with its lookup (:meth:`BraceMap.target`) and its plot.

This is the file format, below the simulation that reads it (an online brace's
``braces.N.map``: :mod:`bracing.stages.tables`); its computation, one optimisation per cell, is
:func:`bracing.optimize.brace_map.compute_map` (above the simulation).

A map holds one of two things, written in the file (the Parquet metadata key
``bracing.map.holds``; a file without it is a ``yd2`` map, as every map before it):

- ``yd2`` (a planar arm, the paper's Sec. 4.6): the optimal brace position y_d2 along the
  floor per (target centre y_c, payload) at one z_c. Columns, one row per cell (units in the
  names): ``center_y_m``, ``center_z_m``, ``payload_kg``, ``yd2_opt_m``, ``S_opt_m``
  (= y_c - y_d2, the paper's S), ``E_star_min_J``, ``rms_hand_error_m`` and ``mean_fn_N`` at
  the optimum, ``evaluations``, ``at_bound``, ``status`` (``ok`` or ``infeasible``),
  ``reason``, ``history`` (JSON of every run of the cell). Lookup: :meth:`BraceMap.target`.
- ``brace_point`` (a spatial arm): the optimal brace target in its surface plane, both
  in-plane coordinates optimised, per payload at the scenario's one target centre. Columns:
  ``center_x_m``, ``center_y_m``, ``center_z_m`` (the centre, world), ``payload_kg``,
  ``brace_x_m``, ``brace_y_m``, ``brace_z_m`` (the optimal target, world, on the surface),
  then ``E_star_min_J`` ... ``history`` as above. Lookup: :meth:`BraceMap.point`.

``at_bound`` names the searched coordinates whose optimum lies on a bound of their range
(``"x:hi"``, ``"yd2:lo"``; empty when none; absent from older maps). The Parquet metadata key
``bracing.map`` holds the provenance: scenario, overrides, the varied keys and ranges, engine,
bracing version, creation time.

A lookup outside the map (a payload or centre beyond its cells) is a :class:`MapError`: the
map says nothing there. The online placement reads a map at its own payloads and holds the
edge value for an estimate outside them, with a warning (:mod:`bracing.stages.tables`).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from bracing.errors import BracingError, InvalidParameter
from bracing.resources import find_file

if TYPE_CHECKING:
    import pandas as pd

#: Parquet metadata key of the provenance
METADATA_KEY = b"bracing.map"
#: Parquet metadata key of what the map holds (:data:`HOLDS_YD2` or :data:`HOLDS_POINT`)
HOLDS_KEY = b"bracing.map.holds"
#: a planar arm's map: y_d2 along the floor per (y_c, payload) at one z_c
HOLDS_YD2 = "yd2"
#: a spatial arm's map: the brace target (x, y, z) per payload at one target centre
HOLDS_POINT = "brace_point"
#: the columns of a ``yd2`` map
COLUMNS = ("center_y_m", "center_z_m", "payload_kg", "yd2_opt_m", "S_opt_m", "E_star_min_J",
           "rms_hand_error_m", "mean_fn_N", "evaluations", "at_bound", "status", "reason",
           "history")
#: the columns of a ``brace_point`` map
POINT_COLUMNS = ("center_x_m", "center_y_m", "center_z_m", "payload_kg", "brace_x_m",
                 "brace_y_m", "brace_z_m", "E_star_min_J", "rms_hand_error_m", "mean_fn_N",
                 "evaluations", "at_bound", "status", "reason", "history")
#: how far outside its cells [m or kg] a lookup may ask (float noise), beyond it a MapError
SLACK = 1e-9


class MapError(BracingError):
    """A map file is missing, malformed, or has no optimum where it is asked."""


class BraceMap:
    """The optimal brace of a grid of cells, read by the online controller: y_d2 over
    (y_c, payload) at one z_c (``holds = "yd2"``), or the brace target (x, y, z) over the
    payload at one target centre (``holds = "brace_point"``).

    Args:
        frame: one row per cell; a ``yd2`` map has at least ``center_y_m``, ``center_z_m``,
            ``payload_kg``, ``yd2_opt_m``, ``E_star_min_J``, ``status``, its cells a full grid
            over the distinct y_c and payloads at a single z_c; a ``brace_point`` map has
            ``center_x_m``, ``center_y_m``, ``center_z_m``, ``payload_kg``, ``brace_x_m``,
            ``brace_y_m``, ``brace_z_m``, ``E_star_min_J``, ``status``, one row per payload at
            a single centre.
        provenance: how the map was made (scenario, overrides, engine, version, ...).
        holds: :data:`HOLDS_YD2` or :data:`HOLDS_POINT`; None: ``brace_point`` when the frame
            has ``brace_x_m``, else ``yd2``.

    Raises:
        MapError: a column is missing, the cells are not a full grid, or z_c (the centre)
            varies.
    """

    REQUIRED = ("center_y_m", "center_z_m", "payload_kg", "yd2_opt_m", "E_star_min_J",
                "status")
    REQUIRED_POINT = ("center_x_m", "center_y_m", "center_z_m", "payload_kg", "brace_x_m",
                      "brace_y_m", "brace_z_m", "E_star_min_J", "status")

    def __init__(self, frame: pd.DataFrame, provenance: Mapping[str, Any] | None = None,
                 holds: str | None = None) -> None:
        if holds is None:
            holds = HOLDS_POINT if "brace_x_m" in frame.columns else HOLDS_YD2
        if holds not in (HOLDS_YD2, HOLDS_POINT):
            raise MapError(f"brace map: holds {holds!r}; a map holds {HOLDS_YD2!r} or "
                           f"{HOLDS_POINT!r}")
        self.holds = holds
        required = self.REQUIRED if holds == HOLDS_YD2 else self.REQUIRED_POINT
        missing = [c for c in required if c not in frame.columns]
        if missing:
            raise MapError(f"brace map: missing column(s) {', '.join(missing)}; "
                           f"a {holds} map has {', '.join(required)}")
        if len(frame) == 0:
            raise MapError("brace map: has no cells")
        self.provenance = dict(provenance or {})
        if holds == HOLDS_YD2:
            self._grid(frame)
        else:
            self._payload_line(frame)

    def _grid(self, frame: pd.DataFrame) -> None:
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
        shape = (len(self.centers_y_m), len(self.payloads_kg))
        ok = (frame["status"] == "ok").to_numpy() & np.isfinite(
            frame["yd2_opt_m"].astype(float).to_numpy())
        self._yd2 = np.where(ok, frame["yd2_opt_m"].astype(float), np.nan).reshape(shape)
        self._ok = ok.reshape(shape)

    def _payload_line(self, frame: pd.DataFrame) -> None:
        frame = frame.sort_values("payload_kg").reset_index(drop=True)
        centres = {tuple(float(r[c]) for c in ("center_x_m", "center_y_m", "center_z_m"))
                   for _, r in frame.iterrows()}
        if len(centres) != 1:
            raise MapError(f"brace map: a brace_point map has one target centre, got "
                           f"{sorted(centres)}")
        if frame.duplicated(["payload_kg"]).any():
            raise MapError("brace map: a brace_point map has one row per payload_kg")
        self.center_m = np.array(next(iter(centres)))
        self.payloads_kg = frame["payload_kg"].astype(float).to_numpy()
        self.frame = frame
        pts = frame[["brace_x_m", "brace_y_m", "brace_z_m"]].astype(float).to_numpy()
        ok = (frame["status"] == "ok").to_numpy() & np.all(np.isfinite(pts), axis=1)
        self._points = np.where(ok[:, None], pts, np.nan)
        self._ok = ok

    # ----------------------------------------------------------------------------- files
    def save(self, path: str | os.PathLike[str], *, flag: str = "brace map") -> Path:
        """Write the map as Parquet (provenance, what it holds and ``generator`` in the
        metadata), whole or not at all, over a missing or empty file or a map bracing wrote
        (:func:`bracing.outputs.write_file`; ``flag`` names the path in messages)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        from bracing.outputs import GENERATOR, PARQUET, write_file

        table = pa.Table.from_pandas(self.frame, preserve_index=False)
        meta = dict(table.schema.metadata or {})
        meta[METADATA_KEY] = json.dumps(self.provenance).encode()
        meta[HOLDS_KEY] = self.holds.encode()
        meta[b"generator"] = GENERATOR.encode()
        table = table.replace_schema_metadata(meta)
        with write_file(path, PARQUET, flag) as tmp:
            pq.write_table(table, tmp)
        return Path(path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> BraceMap:
        """Read a map written by :meth:`save`: a path, else a packaged map by name from any
        folder (``case_a_z0.5`` or ``maps/case_a_z0.5.parquet``, :mod:`bracing.resources`). A
        file without ``bracing.map.holds`` holds y_d2, as every map made before spatial maps.

        Raises:
            MapError: the file is missing, is not Parquet, or is not a brace map.
        """
        import pyarrow.parquet as pq

        p = find_file("maps", path)
        if not p.is_file():
            raise MapError(f"brace map: no file {str(p)!r}")
        try:
            table = pq.read_table(p)
        except Exception as exc:  # pyarrow raises ArrowInvalid, OSError, ...
            raise MapError(f"brace map: {p.name} is not a Parquet file ({exc})") from None
        meta = table.schema.metadata or {}
        raw = meta.get(METADATA_KEY)
        provenance = json.loads(raw) if raw else {}
        holds = meta.get(HOLDS_KEY, HOLDS_YD2.encode()).decode()
        return cls(table.to_pandas(), provenance, holds)

    # ---------------------------------------------------------------------- interpolation
    def target(self, center_y_m: float, payload_kg: float) -> float:
        """The optimal brace position y_d2 [m] of a ``yd2`` map for a target centre y_c [m]
        and a payload [kg].

        Bilinear interpolation between the four surrounding cells (linear along an axis with a
        single value).

        Raises:
            MapError: the query lies outside the map's cells (it says nothing there), a cell
                the interpolation needs has no optimum (status not ``ok``), or the map holds
                brace points.
            InvalidParameter: a query that is not a finite number.
        """
        if self.holds != HOLDS_YD2:
            raise MapError("brace map: holds brace points of a spatial arm (x, y, z per "
                           "payload); read it with point(payload_kg)")
        yc, m = _finite("center_y_m", center_y_m), _finite("payload_kg", payload_kg)
        _inside(self.centers_y_m, yc, "center_y_m", "m")
        _inside(self.payloads_kg, m, "payload_kg", "kg")
        (i0, i1, wy) = _bracket(self.centers_y_m, yc)
        (j0, j1, wm) = _bracket(self.payloads_kg, m)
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
                    f"({yc:g} m, {m:g} kg)")
        return float(sum(w * self._yd2[i, j] for i, j, w in corners))

    def point(self, payload_kg: float, center_m: Any = None) -> np.ndarray:
        """The optimal brace target (3,) [m] of a ``brace_point`` map for a payload [kg]:
        linear in the payload between the two surrounding cells.

        Args:
            payload_kg: the payload [kg].
            center_m: the run's target centre (3,) [m], checked against the map's (to 1e-6
                m); None: not checked.

        Raises:
            MapError: the payload lies outside the map's, the centre is not the map's, a cell
                needed has no optimum, or the map holds y_d2.
            InvalidParameter: a payload that is not a finite number.
        """
        if self.holds != HOLDS_POINT:
            raise MapError("brace map: holds y_d2 of a planar arm per (y_c, payload); read it "
                           "with target(center_y_m, payload_kg)")
        m = _finite("payload_kg", payload_kg)
        if center_m is not None:
            c = np.asarray(center_m, dtype=float).reshape(-1)
            if c.shape != (3,) or not np.allclose(c, self.center_m, rtol=0.0, atol=1e-6):
                raise MapError(
                    f"brace map: made for the target centre {self.center_m.tolist()} m, "
                    f"asked for {np.round(c, 6).tolist()} m; make a map at this centre")
        _inside(self.payloads_kg, m, "payload_kg", "kg")
        j0, j1, w = _bracket(self.payloads_kg, m)
        need = [j0] if w == 0.0 else [j0, j1]
        for j in need:
            if not self._ok[j]:
                raise MapError(
                    f"brace map: no optimum at payload_kg = {self.payloads_kg[j]:g} kg "
                    f"({self.frame.iloc[j]['status']}), needed for {m:g} kg")
        return (1.0 - w) * self._points[j0] + (w * self._points[j1] if w > 0.0 else 0.0)

    # -------------------------------------------------------------------------------- plot
    def plot(self, path: str | os.PathLike[str], *, flag: str = "plot") -> Path:
        """A PNG: the optimal brace against payload (y_d2,opt per centre, or the brace
        target's in-plane coordinates) on the left, E*_min [kJ] on the right; ``path`` as
        :func:`bracing.outputs.write_file` allows (``flag`` names it in messages)."""
        from bracing.canvas import figure, save_atomic

        fig = figure(10.0, 4.2)
        ax_y, ax_e = fig.subplots(1, 2)
        if self.holds == HOLDS_YD2:
            self._plot_yd2(ax_y, ax_e)
        else:
            self._plot_points(ax_y, ax_e)
        ax_e.set_xlabel("payload M [kg]")
        ax_e.set_ylabel("E*_min(T), Eq. 35 [kJ]")
        ax_e.set_title("least bracing energy", fontsize=10)
        for ax in (ax_y, ax_e):
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
        return save_atomic(fig, path, flag)

    def _plot_yd2(self, ax_y: Any, ax_e: Any) -> None:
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

    def _plot_points(self, ax_y: Any, ax_e: Any) -> None:
        ok = self.frame[self.frame["status"] == "ok"]
        axes = [str(a) for a in self.provenance.get("axes", ("x", "y"))]
        for a, style in zip(axes, ("o-", "s--"), strict=False):
            ax_y.plot(ok["payload_kg"], ok[f"brace_{a}_m"], style, label=f"brace {a}")
        ax_e.plot(ok["payload_kg"], ok["E_star_min_J"] / 1e3, "o-", label="E*_min")
        ax_y.set_xlabel("payload M [kg]")
        ax_y.set_ylabel("optimal brace target [m]")
        c = ", ".join(f"{x:g}" for x in self.center_m)
        ax_y.set_title(f"optimal brace, centre ({c}) m", fontsize=10)

    def __repr__(self) -> str:
        if self.holds == HOLDS_POINT:
            return (f"BraceMap(brace points at {len(self.payloads_kg)} payloads, centre "
                    f"{self.center_m.tolist()} m, {int(self._ok.sum())} cells ok)")
        return (f"BraceMap({len(self.centers_y_m)} centres x {len(self.payloads_kg)} payloads "
                f"at z_c = {self.center_z_m:g} m, {int(self._ok.sum())} cells ok)")


def _finite(name: str, x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float, np.floating)) or \
            not math.isfinite(x):
        raise InvalidParameter(f"{name}: must be a finite number, got {x!r}")
    return float(x)


def _inside(axis: np.ndarray, x: float, name: str, unit: str) -> None:
    """MapError when ``x`` lies outside the cells of ``axis`` (beyond :data:`SLACK`)."""
    lo, hi = float(axis[0]), float(axis[-1])
    if x < lo - SLACK or x > hi + SLACK:
        cells = f"{lo:g} {unit}" if lo == hi else f"{lo:g}-{hi:g} {unit}"
        raise MapError(f"brace map: {name} = {x:g} {unit} is outside the map's {cells}; "
                       "the map says nothing there (make one that covers it)")


def _bracket(axis: np.ndarray, x: float) -> tuple[int, int, float]:
    """(i0, i1, w): x lies between axis[i0] and axis[i1] at the weight w of axis[i1]
    (a query within :data:`SLACK` outside the ends takes the end)."""
    if len(axis) == 1 or x <= axis[0]:
        return 0, 0, 0.0
    if x >= axis[-1]:
        k = len(axis) - 1
        return k, k, 0.0
    i1 = int(np.searchsorted(axis, x, side="right"))
    i0 = i1 - 1
    return i0, i1, (x - axis[i0]) / (axis[i1] - axis[i0])
