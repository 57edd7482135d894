"""The optimum table: per (target centre, payload), the brace position of least bracing energy."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any


def finite_or_none(value: Any) -> float | None:
    """A store cell as a finite float, or None (empty, missing, text, NaN or infinite)."""
    try:
        e = float(value)
    except (TypeError, ValueError):
        return None
    return e if math.isfinite(e) else None


def optimum_table(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The best brace position of every (centre, payload): minimal ``E_star_J`` among "ok" rows.

    Groups appear in the order of their first row; a tie goes to the first row of the group. Rows
    whose status is not "ok" or whose ``E_star_J`` is missing or not finite are not candidates.

    Returns:
        One dict per group: ``center`` [yc, zc] [m], ``payload_kg`` [kg], ``yd2_opt_m`` [m],
        ``S_opt_m`` = yc - yd2_opt [m] and ``E_min_J`` [J]; the last three are None when the
        group has no candidate.
    """
    table: dict[tuple[float, float, float], dict[str, Any]] = {}
    for row in rows:
        yc, zc, payload = (float(row[c]) for c in ("yc_m", "zc_m", "payload_kg"))
        group = (round(yc, 9), round(zc, 9), round(payload, 9))
        entry = table.setdefault(
            group,
            {
                "center": [yc, zc],
                "payload_kg": payload,
                "yd2_opt_m": None,
                "S_opt_m": None,
                "E_min_J": None,
            },
        )
        energy = finite_or_none(row.get("E_star_J"))
        if row.get("status", "ok") != "ok" or energy is None:
            continue
        if entry["E_min_J"] is None or energy < entry["E_min_J"]:
            yd2 = float(row["yd2_m"])
            entry.update(yd2_opt_m=yd2, S_opt_m=round(yc - yd2, 12), E_min_J=energy)
    return list(table.values())
