"""``bracing sweep``: the bracing-position optimisation grid (Sec. 4), resumable, local or on Dask.

Every point runs :func:`bracing.experiments.optimum.evaluate_point`; the rows go to a CSV store
(see :mod:`bracing.sweep`) and a rerun of the same command resumes where the last one stopped,
provided that the store's provenance record shows the same settings (scenario after overrides,
robot and its URDF, engine, bracing version). At the end a table gives, per target centre and
payload, the brace position with the least bracing energy E* among the points whose status is
"ok".
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import Counter
from collections.abc import Sequence
from typing import Any

from bracing.commands.args import add_robot_flags, positive_int, scenario_overrides
from bracing.engines import ENGINES
from bracing.errors import InvalidParameter, printable
from bracing.sweep import (
    PAPER_CENTERS_M,
    PAPER_PAYLOADS_KG,
    PAPER_YD2_M,
    ProvenanceMismatch,
    SweepError,
    SweepInterrupted,
    grid,
    optimum_table,
    parse_centers,
    parse_scheduler,
    parse_values,
    run_sweep,
    sweep_provenance,
)
from bracing.sweep.executors import DASK_CONNECT_TIMEOUT_S, MAX_CONNECT_TIMEOUT_S
from bracing.sweep.store import check_store

DEFAULT_SCENARIO = "fig16_base"
#: exit status of a sweep stopped by Ctrl-C (128 + SIGINT) and by SIGTERM (128 + SIGTERM)
EXIT_SIGINT, EXIT_SIGTERM = 130, 143

DESCRIPTION = """\
Simulate the paper's bracing-position grid (Sec. 4.6, Fig. 16-22): every combination of a brace
position yd2 [m] of the elbow on the floor, a target circle centre (yc, zc) [m] and a payload
[kg], each a run of the scenario (default fig16_base), and print per centre and payload the
brace position with the least bracing energy E* (Eq. 35).

Each finished point is appended to the CSV file --out at once (columns key, yd2_m, yc_m, zc_m,
payload_kg, status, reason, E_star_J, E_total_J, rms_hand_error_m, mean_fn_N, wall_time_s); a
point that cannot run is kept with its status (unreachable, singular, bad_input, flat,
painleve, lift_off, diverged, a limit kind with limits = "stop", error) and reason. Rerunning
the same command resumes: finished points are not run again and new grid values are added.
Next to the CSV, FILE.csv.provenance.json records what produced it (scenario after --set, robot
and its URDF hash, engine, bracing version); a rerun with other settings is refused, so use
another --out for them. --out must be a new or empty file or a
store that a sweep wrote (its header and record); anything else (a user's file, a folder, a
device, a FIFO) is refused and left as it is. In Python, bracing.sweep.load(FILE.csv) gives the
rows as a pandas DataFrame.

The sweep varies the first brace along the floor of a planar arm; a spatial scenario is
refused (bracing optimize varies any scenario field). Ctrl-C or SIGTERM stops the sweep, keeps
the finished points and exits with status 130 (Ctrl-C) or 143 (SIGTERM); errors in the
arguments exit with status 2.
"""


def register(subparsers: Any) -> None:
    """Add the ``sweep`` subcommand."""
    p = subparsers.add_parser(
        "sweep",
        help="find the best brace position over a grid of positions, centres and payloads "
        "(resumable; local processes or a Dask cluster)",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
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
        help="the resumable result file (default sweep.csv); its settings are recorded in "
        "FILE.csv.provenance.json",
    )
    p.add_argument(
        "--workers",
        metavar="N",
        default=None,
        help="local worker processes (default: the number of CPUs)",
    )
    p.add_argument(
        "--scheduler",
        metavar="HOST:PORT",
        default=None,
        help="run on this Dask scheduler instead of local processes (tcp://HOST:PORT or "
        "HOST:PORT)",
    )
    p.add_argument(
        "--connect-timeout",
        metavar="SECONDS",
        default=None,
        help=f"how long to wait for the Dask scheduler, at most {MAX_CONNECT_TIMEOUT_S:g} s "
        f"(default {DASK_CONNECT_TIMEOUT_S:g} s)",
    )
    p.add_argument(
        "--scenario",
        metavar="NAME",
        default=DEFAULT_SCENARIO,
        help=f"scenario every point starts from: a name in scenarios/ or a TOML/JSON file "
        f"(default {DEFAULT_SCENARIO}); it must have a planar arm and a first brace",
    )
    p.add_argument(
        "--set",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        dest="overrides",
        help="override a scenario field, applied after each point's own (e.g. duration_s=10); "
        "repeatable",
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="native",
        help="simulation engine (default native)",
    )
    p.add_argument(
        "--retry-errors",
        action="store_true",
        help="run again the points stored with status 'error'",
    )
    add_robot_flags(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _timeout(text: str | None) -> float:
    if text is None:
        return DASK_CONNECT_TIMEOUT_S
    try:
        seconds = float(text)
    except ValueError:
        seconds = math.nan
    if not 0 < seconds <= MAX_CONNECT_TIMEOUT_S:
        raise InvalidParameter(f"--connect-timeout: expected a number of seconds > 0 and <= "
                               f"{MAX_CONNECT_TIMEOUT_S:g}, got {text!r}")
    return seconds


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
    workers = positive_int(args.workers, "--workers")
    scheduler = (
        None if args.scheduler is None else parse_scheduler(args.scheduler, name="--scheduler")
    )
    if workers is not None and scheduler is not None:
        raise InvalidParameter("--workers: applies to local processes only, not with --scheduler")
    connect_timeout_s = _timeout(args.connect_timeout)
    overrides = scenario_overrides(args, args.scenario)
    points = grid(yd2, centers, payloads)
    check_store(args.out, "--out")   # before anything runs: a user's file is never touched

    from bracing.experiments import optimum

    # inputs that would fail every point fail here, once, not as an error row per point
    optimum.check_sweep_inputs(points[0], args.scenario, overrides, args.engine)
    FIELDS, evaluate_point = optimum.FIELDS, optimum.evaluate_point
    provenance = sweep_provenance(
        args.scenario, overrides, engine=args.engine, point_fn=evaluate_point
    )

    try:
        rows = run_sweep(
            points,
            evaluate_point,
            args.out,
            workers=workers,
            scheduler=scheduler,
            fields=FIELDS,
            progress=not args.no_progress,
            extra_args={"scenario": args.scenario, "overrides": overrides, "engine": args.engine},
            retry_errors=args.retry_errors,
            provenance=provenance,
            connect_timeout_s=connect_timeout_s,
        )
    except ProvenanceMismatch as exc:
        raise SweepError(exc.message("use another --out or delete the file")) from None
    except SweepInterrupted as exc:
        sys.stderr.write(
            f"bracing: interrupted; {exc.done}/{exc.total} points are saved in "
            f"{printable(str(exc.path))}, "
            f"rerun the same command to resume\n"
        )
        return EXIT_SIGTERM if exc.signal_name == "SIGTERM" else EXIT_SIGINT

    counts = Counter(row["status"] for row in rows)
    summary = ", ".join(f"{n} {status}" for status, n in counts.most_common())
    print(f"{len(rows)} points in {args.out}: {summary}")
    print(format_table(optimum_table(rows)))
    return 0
