"""The brace map's file: the optimal brace target per (target centre, payload), as a DataFrame
stored in a Parquet file, with its lookup (:meth:`BraceMap.target`) and its plot.

This is the file format, below the simulation that reads it (an online brace's
``braces.N.map``: :mod:`bracing.stages.tables`); its computation, one optimisation per cell, is
:func:`bracing.optimize.brace_map.compute_map` (above the simulation).

Columns, one row per cell (units in the names): ``center_y_m``, ``center_z_m``,
``payload_kg``, ``yd2_opt_m``, ``S_opt_m`` (= y_c - y_d2, the paper's S), ``E_star_min_J``,
``rms_hand_error_m`` and ``mean_fn_N`` at the optimum, ``evaluations``, ``status`` (``ok`` or
``infeasible``), ``reason``, ``history`` (JSON of every run of the cell). The Parquet
metadata key ``bracing.map`` holds the provenance: scenario, overrides, the varied keys and
range, engine, bracing version, creation time.

Today a map holds the planar arm's y_d2 along its floor (the paper's Sec. 4.6). A map of a
spatial arm would hold both in-plane coordinates of the brace target per payload: new columns
beside ``yd2_opt_m`` and a lookup that returns a point, read by :mod:`bracing.stages.tables`.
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
COLUMNS = ("center_y_m", "center_z_m", "payload_kg", "yd2_opt_m", "S_opt_m", "E_star_min_J",
           "rms_hand_error_m", "mean_fn_N", "evaluations", "status", "reason", "history")


class MapError(BracingError):
    """A map file is missing, malformed, or has no optimum where it is asked."""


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
    def save(self, path: str | os.PathLike[str], *, flag: str = "brace map") -> Path:
        """Write the map as Parquet (provenance and ``generator`` in the metadata), whole or not
        at all, over a missing or empty file or a map bracing wrote
        (:func:`bracing.outputs.write_file`; ``flag`` names the path in messages)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        from bracing.outputs import GENERATOR, PARQUET, write_file

        table = pa.Table.from_pandas(self.frame, preserve_index=False)
        meta = dict(table.schema.metadata or {})
        meta[METADATA_KEY] = json.dumps(self.provenance).encode()
        meta[b"generator"] = GENERATOR.encode()
        table = table.replace_schema_metadata(meta)
        with write_file(path, PARQUET, flag) as tmp:
            pq.write_table(table, tmp)
        return Path(path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> BraceMap:
        """Read a map written by :meth:`save`: a path, else a packaged map by name from any
        folder (``case_a_z0.5`` or ``maps/case_a_z0.5.parquet``, :mod:`bracing.resources`).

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
    def plot(self, path: str | os.PathLike[str], *, flag: str = "plot") -> Path:
        """A PNG: y_d2,opt [m] against payload per centre (left), E*_min [kJ] (right); ``path``
        as :func:`bracing.outputs.write_file` allows (``flag`` names it in messages)."""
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
        return save_atomic(fig, path, flag)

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
