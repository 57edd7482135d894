"""``bracing brace-map``: the optimal brace over a grid of cells, one optimisation per cell in
parallel, stored as Parquet (see :mod:`bracing.optimize.brace_map`): y_d2 over (target centre,
payload) for a planar arm, the brace target's two in-plane coordinates per payload for a
spatial arm.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from bracing.commands.args import add_robot_flags, positive_int, scenario_overrides
from bracing.commands.optimize import add_executor_arguments, executor_of
from bracing.errors import InvalidParameter


def register(subparsers: Any) -> None:
    """Add the ``brace-map`` subcommand."""
    p = subparsers.add_parser(
        "brace-map",
        help="map the energy-optimal brace position over target centre and payload (Parquet)",
        description=(
            "Planar arm (2-D coordinates): for every target centre y_c and payload, find the "
            "brace position y_d2 (the elbow starting there) with the least E*(T) of Eq. 35. "
            "Spatial arm (3-D coordinates): for every payload, at the scenario's target "
            "centre, find the brace target in its surface plane (both in-plane coordinates, "
            "the brace starting there; a 5 x 5 scan then Nelder-Mead, at most 45 runs per "
            "cell). Write the map as a Parquet file that BraceMap.load() reads and an online "
            "brace (braces.N.map) follows."),
    )
    p.add_argument("--out", metavar="FILE.parquet", required=True,
                   help="the map file: a new or empty file, or a map bracing wrote")
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="also draw y_d2,opt and E*_min against payload per centre")
    p.add_argument("--scenario", metavar="NAME", default="fig16_base",
                   help="the braced scenario (default fig16_base)")
    p.add_argument("--centers-y", metavar="RANGE", default=None,
                   help="planar: target centres y_c [m]: START:STOP:STEP or A,B,... "
                        "(default 0.8:1.0:0.05)")
    p.add_argument("--center-z", metavar="ZC", default=None,
                   help="planar: height z_c [m] of every centre (default 0.5)")
    p.add_argument("--payloads", metavar="RANGE", default=None,
                   help="payloads [kg], >= 0 (default 0:1.2:0.2; spatial 0,0.5,1)")
    p.add_argument("--yd2", metavar="LO:HI", default=None,
                   help="planar: range of y_d2 searched [m] (default 0.2:1.0)")
    for axis in ("x", "y", "z"):
        p.add_argument(f"--brace-{axis}", metavar="LO:HI", default=None,
                       help=f"spatial: range of the brace target's world {axis} searched [m], "
                            "an axis of the surface plane (default the target +- 0.15)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                   help="override a scenario field of every cell; repeatable")
    p.add_argument("--scan", metavar="N", default=None,
                   help="scan points per searched coordinate per cell (default 7; spatial 5)")
    p.add_argument("--max-evaluations", metavar="N", default=None,
                   help="most runs per cell (default 25; spatial 45)")
    p.add_argument("--json", action="store_true", help="print the map's rows as JSON")
    add_robot_flags(p)
    add_executor_arguments(p)
    p.set_defaults(func=run)


def _range(text: str, flag: str = "--yd2") -> tuple[float, float]:
    lo_t, sep, hi_t = text.partition(":")
    try:
        lo, hi = float(lo_t), float(hi_t)
    except ValueError:
        lo = hi = math.nan
    if not sep or not (math.isfinite(lo) and math.isfinite(hi)):
        raise InvalidParameter(f"{flag}: expected LO:HI in m, like 0.2:1.0, got {text!r}")
    if not lo < hi:
        raise InvalidParameter(f"{flag}: LO must be below HI, got {text!r}")
    return lo, hi


def _z(text: str | None) -> float | None:
    if text is None:
        return None
    try:
        z = float(text)
    except ValueError:
        z = math.nan
    if not math.isfinite(z):
        raise InvalidParameter(f"--center-z: expected a number in m, got {text!r}")
    return z


def _records(frame: Any) -> list[dict[str, Any]]:
    """The rows with NaN as None (an infeasible cell has no optimum)."""
    import pandas as pd

    return [{k: (None if not isinstance(v, str) and pd.isna(v) else v) for k, v in r.items()}
            for r in frame.to_dict("records")]


def format_map(frame: Any) -> str:
    """The map as aligned text, one line per cell (a planar or a spatial map)."""
    if "brace_x_m" in frame.columns:
        return _format_points(frame)
    lines = [f"{'y_c [m]':>8} {'z_c [m]':>8} {'payload [kg]':>12} {'y_d2,opt [m]':>12} "
             f"{'S_opt [m]':>9} {'E*_min [J]':>11} {'runs':>5}  status"]
    for r in _records(frame):
        ok = r["status"] == "ok"
        y = f"{r['yd2_opt_m']:>12.4f} {r['S_opt_m']:>9.4f} {r['E_star_min_J']:>11.5g}" if ok \
            else f"{'-':>12} {'-':>9} {'-':>11}"
        lines.append(f"{r['center_y_m']:>8.3f} {r['center_z_m']:>8.3f} {r['payload_kg']:>12.3f} "
                     f"{y} {int(r['evaluations'] or 0):>5}  {_status(r)}")
    return "\n".join(lines)


def _status(r: dict[str, Any]) -> str:
    if r["status"] != "ok":
        return f"{r['status']}: {r['reason']}"
    side = r.get("at_bound") or ""
    return f"ok, on a bound of the range: {side}" if side else "ok"


def _format_points(frame: Any) -> str:
    lines = [f"{'payload [kg]':>12} {'brace x [m]':>11} {'brace y [m]':>11} {'brace z [m]':>11} "
             f"{'E*_min [J]':>11} {'runs':>5}  status"]
    for r in _records(frame):
        ok = r["status"] == "ok"
        b = " ".join(f"{r[f'brace_{a}_m']:>11.4f}" for a in "xyz") + \
            f" {r['E_star_min_J']:>11.5g}" if ok else " ".join(f"{'-':>11}" for _ in range(4))
        lines.append(f"{r['payload_kg']:>12.3f} {b} {int(r['evaluations'] or 0):>5}  "
                     f"{_status(r)}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Compute, save (and plot) the map; print it; 0 on success."""
    from bracing import outputs
    from bracing.optimize.brace_map import compute_map
    from bracing.sweep import parse_values

    if not str(args.out).lower().endswith(".parquet"):
        raise InvalidParameter(f"--out: expected a .parquet file, got {args.out!r}")
    if args.plot is not None and not str(args.plot).lower().endswith(".png"):
        raise InvalidParameter(f"--plot: expected a .png file, got {args.plot!r}")
    # both outputs before anything is computed: a user's file is refused, not overwritten
    out = outputs.check_file(args.out, outputs.PARQUET, "--out")
    if args.plot is not None and outputs.check_file(args.plot, outputs.PNG, "--plot") == out:
        raise InvalidParameter(f"--plot: {args.plot!r} is the --out file")
    centers = (None if args.centers_y is None
               else parse_values(args.centers_y, name="--centers-y"))
    payloads = (None if args.payloads is None
                else parse_values(args.payloads, name="--payloads", minimum=0.0))
    yd2 = None if args.yd2 is None else _range(args.yd2)
    ranges = {axis: _range(text, f"--brace-{axis}") for axis in ("x", "y", "z")
              if (text := getattr(args, f"brace_{axis}")) is not None}
    brace_map = compute_map(
        scenario=args.scenario, centers_y_m=centers, center_z_m=_z(args.center_z),
        payloads_kg=payloads, yd2_range_m=yd2, brace_ranges_m=ranges or None,
        overrides=scenario_overrides(args, args.scenario), engine=args.engine,
        executor=executor_of(args), scan=positive_int(args.scan, "--scan"),
        max_evaluations=positive_int(args.max_evaluations, "--max-evaluations"),
        progress=not args.no_progress)
    brace_map.save(args.out, flag="--out")
    if args.plot is not None:
        brace_map.plot(args.plot, flag="--plot")
    if args.json:
        rows = _records(brace_map.frame.drop(columns=["history"]))
        print(json.dumps({"out": str(args.out), "provenance": brace_map.provenance,
                          "cells": rows}, indent=2, default=float))
        return 0
    prov = brace_map.provenance
    print(f"{len(brace_map.frame)} cells, {prov['runs']} runs in {prov['wall_time_s']:.1f} s "
          f"-> {args.out}")
    print(format_map(brace_map.frame))
    return 0
