"""``bracing sweep``: the bracing-position optimisation grid (Sec. 4), resumable, local or on Dask.

Every point runs :func:`bracing.experiments.optimum.evaluate_point`; the rows go to a CSV store
(see :mod:`bracing.sweep`) and a rerun of the same command resumes where the last one stopped.
At the end a table gives, per target centre and payload, the brace position with the least
bracing energy E* among the points whose status is "ok".
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from collections.abc import Sequence
from typing import Any

from bracing.errors import InvalidParameter, ScenarioError
from bracing.sweep import (
    PAPER_CENTERS_M,
    PAPER_PAYLOADS_KG,
    PAPER_YD2_M,
    SweepInterrupted,
    grid,
    optimum_table,
    parse_centers,
    parse_scheduler,
    parse_values,
    run_sweep,
)

DEFAULT_SCENARIO = "fig16_base"


def register(subparsers: Any) -> None:
    """Add the ``sweep`` subcommand."""
    p = subparsers.add_parser(
        "sweep",
        help="run the brace-position grid (resumable; local processes or a Dask cluster)",
        description=(
            "Run evaluate_point on every point of the grid (brace position x target centre x "
            "payload), appending each result to a CSV file; rerunning the same command resumes "
            "an interrupted sweep. Prints, per centre and payload, the brace position with the "
            "least bracing energy E* among the points whose status is 'ok'."
        ),
    )
    p.add_argument(
        "--yd2",
        metavar="RANGE",
        default=None,
        help="brace positions yd2 [m]: START:STOP:STEP (STOP included) or A,B,... "
        "(default 0.2:1.0:0.05)",
    )
    p.add_argument(
        "--centers",
        metavar="YC,ZC;...",
        default=None,
        help="target centres [m] (default '0.8,0.5;0.9,0.5;1.0,0.5')",
    )
    p.add_argument(
        "--payloads", metavar="RANGE", default=None, help="payloads [kg], >= 0 (default 0:1.2:0.2)"
    )
    p.add_argument(
        "--out",
        metavar="FILE.csv",
        default="sweep.csv",
        help="the resumable result store (default sweep.csv)",
    )
    p.add_argument(
        "--workers",
        metavar="N",
        default=None,
        help="local worker processes (default: the number of CPUs)",
    )
    p.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        default=None,
        help="run on this Dask scheduler instead of local processes",
    )
    p.add_argument(
        "--scenario",
        metavar="NAME",
        default=DEFAULT_SCENARIO,
        help=f"scenario of every point (default {DEFAULT_SCENARIO})",
    )
    p.add_argument(
        "--set",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        dest="overrides",
        help="override a scenario field; repeatable",
    )
    p.add_argument(
        "--retry-errors",
        action="store_true",
        help="run again the points stored with status 'error'",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _workers(text: str | None) -> int | None:
    if text is None:
        return None
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise InvalidParameter(f"--workers: expected an integer >= 1, got {text!r}")
    return n


def _overrides(items: Sequence[str]) -> tuple[str, ...]:
    for item in items:
        key, sep, _ = item.partition("=")
        if not sep or not key.strip():
            raise ScenarioError(f"--set: expected KEY=VALUE, got {item!r}")
    return tuple(items)


def format_table(table: Sequence[dict[str, Any]]) -> str:
    """The optimum table as aligned text: one line per centre and payload."""
    lines = [
        f"{'centre (yc, zc) [m]':<20} {'payload [kg]':>12} {'yd2_opt [m]':>11} "
        f"{'S_opt [m]':>9} {'E*_min [J]':>11}"
    ]
    for entry in table:
        yc, zc = entry["center"]
        centre = f"({yc:.3f}, {zc:.3f})"
        if entry["E_min_J"] is None:
            best = f"{'-':>11} {'-':>9} {'no ok point':>11}"
        else:
            best = f"{entry['yd2_opt_m']:>11.3f} {entry['S_opt_m']:>9.3f} {entry['E_min_J']:>11.4g}"
        lines.append(f"{centre:<20} {entry['payload_kg']:>12.3f} {best}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run the sweep, print the optimum table; 0 on success (also when some points failed)."""
    yd2 = PAPER_YD2_M if args.yd2 is None else parse_values(args.yd2, name="--yd2")
    centers = (
        PAPER_CENTERS_M if args.centers is None else parse_centers(args.centers, name="--centers")
    )
    payloads = (
        PAPER_PAYLOADS_KG
        if args.payloads is None
        else parse_values(args.payloads, name="--payloads", minimum=0.0)
    )
    workers = _workers(args.workers)
    scheduler = (
        None if args.scheduler is None else parse_scheduler(args.scheduler, name="--scheduler")
    )
    if workers is not None and scheduler is not None:
        raise InvalidParameter("--workers: applies to local processes only, not with --scheduler")
    overrides = _overrides(args.overrides)
    points = grid(yd2, centers, payloads)

    from bracing.experiments import optimum

    # a bad --scenario or --set fails here, once, not as an error row per point
    optimum.check_sweep_inputs(points[0], args.scenario, overrides)
    FIELDS, evaluate_point = optimum.FIELDS, optimum.evaluate_point

    try:
        rows = run_sweep(
            points,
            evaluate_point,
            args.out,
            workers=workers,
            scheduler=scheduler,
            fields=FIELDS,
            progress=not args.no_progress,
            extra_args={"scenario": args.scenario, "overrides": overrides},
            retry_errors=args.retry_errors,
        )
    except SweepInterrupted as exc:
        sys.stderr.write(
            f"bracing: interrupted; {exc.done}/{exc.total} points are saved in {exc.path}, "
            f"rerun the same command to resume\n"
        )
        return 130

    counts = Counter(row["status"] for row in rows)
    summary = ", ".join(f"{n} {status}" for status, n in counts.most_common())
    print(f"{len(rows)} points in {args.out}: {summary}")
    print(format_table(optimum_table(rows)))
    return 0
