"""``bracing brace-map``: the optimal brace position y_d2 over (target centre, payload), one
1-D optimisation per cell in parallel, stored as Parquet (see :mod:`bracing.optimize.brace_map`).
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
            "For every target centre y_c and payload, find the brace position y_d2 (the elbow "
            "starting there) with the least E*(T) of Eq. 35; write the map as a Parquet file "
            "that BraceMap.load() reads and interpolates."),
    )
    p.add_argument("--out", metavar="FILE.parquet", required=True,
                   help="the map file: a new or empty file, or a map bracing wrote")
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="also draw y_d2,opt and E*_min against payload per centre")
    p.add_argument("--scenario", metavar="NAME", default="fig16_base",
                   help="the braced scenario (default fig16_base)")
    p.add_argument("--centers-y", metavar="RANGE", default=None,
                   help="target centres y_c [m]: START:STOP:STEP or A,B,... "
                        "(default 0.8:1.0:0.05)")
    p.add_argument("--center-z", metavar="ZC", default=None,
                   help="height z_c [m] of every centre (default 0.5)")
    p.add_argument("--payloads", metavar="RANGE", default=None,
                   help="payloads [kg], >= 0 (default 0:1.2:0.2)")
    p.add_argument("--yd2", metavar="LO:HI", default=None,
                   help="range of y_d2 searched [m] (default 0.2:1.0)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                   help="override a scenario field of every cell; repeatable")
    p.add_argument("--scan", metavar="N", default=None,
                   help="scan points of y_d2 per cell (default 7)")
    p.add_argument("--max-evaluations", metavar="N", default=None,
                   help="most runs per cell (default 25)")
    p.add_argument("--json", action="store_true", help="print the map's rows as JSON")
    add_robot_flags(p)
    add_executor_arguments(p)
    p.set_defaults(func=run)


def _range(text: str) -> tuple[float, float]:
    lo_t, sep, hi_t = text.partition(":")
    try:
        lo, hi = float(lo_t), float(hi_t)
    except ValueError:
        lo = hi = math.nan
    if not sep or not (math.isfinite(lo) and math.isfinite(hi)):
        raise InvalidParameter(f"--yd2: expected LO:HI in m, like 0.2:1.0, got {text!r}")
    if not lo < hi:
        raise InvalidParameter(f"--yd2: LO must be below HI, got {text!r}")
    return lo, hi


def _z(text: str | None) -> float:
    if text is None:
        return 0.5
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
    """The map as aligned text, one line per cell."""
    lines = [f"{'y_c [m]':>8} {'z_c [m]':>8} {'payload [kg]':>12} {'y_d2,opt [m]':>12} "
             f"{'S_opt [m]':>9} {'E*_min [J]':>11} {'runs':>5}  status"]
    for r in _records(frame):
        ok = r["status"] == "ok"
        y = f"{r['yd2_opt_m']:>12.4f} {r['S_opt_m']:>9.4f} {r['E_star_min_J']:>11.5g}" if ok \
            else f"{'-':>12} {'-':>9} {'-':>11}"
        status = r["status"] if ok else f"{r['status']}: {r['reason']}"
        lines.append(f"{r['center_y_m']:>8.3f} {r['center_z_m']:>8.3f} {r['payload_kg']:>12.3f} "
                     f"{y} {int(r['evaluations'] or 0):>5}  {status}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Compute, save (and plot) the map; print it; 0 on success."""
    from bracing import outputs
    from bracing.optimize.brace_map import (
        DEFAULT_CENTERS_Y_M,
        DEFAULT_PAYLOADS_KG,
        DEFAULT_YD2_RANGE_M,
        compute_map,
    )
    from bracing.sweep import parse_values

    if not str(args.out).lower().endswith(".parquet"):
        raise InvalidParameter(f"--out: expected a .parquet file, got {args.out!r}")
    if args.plot is not None and not str(args.plot).lower().endswith(".png"):
        raise InvalidParameter(f"--plot: expected a .png file, got {args.plot!r}")
    # both outputs before anything is computed: a user's file is refused, not overwritten
    out = outputs.check_file(args.out, outputs.PARQUET, "--out")
    if args.plot is not None and outputs.check_file(args.plot, outputs.PNG, "--plot") == out:
        raise InvalidParameter(f"--plot: {args.plot!r} is the --out file")
    centers = (DEFAULT_CENTERS_Y_M if args.centers_y is None
               else parse_values(args.centers_y, name="--centers-y"))
    payloads = (DEFAULT_PAYLOADS_KG if args.payloads is None
                else parse_values(args.payloads, name="--payloads", minimum=0.0))
    yd2 = DEFAULT_YD2_RANGE_M if args.yd2 is None else _range(args.yd2)
    brace_map = compute_map(
        scenario=args.scenario, centers_y_m=centers, center_z_m=_z(args.center_z),
        payloads_kg=payloads, yd2_range_m=yd2, overrides=scenario_overrides(args, args.scenario),
        engine=args.engine, executor=executor_of(args),
        scan=positive_int(args.scan, "--scan"),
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
