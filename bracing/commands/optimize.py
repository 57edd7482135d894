"""``bracing optimize``: continuous optimisation of scenario fields (brace position, f_nd, ...)
for the least E*(T), a weighted energy + tracking objective, or the Pareto front of the two.

See :mod:`bracing.optimize.search` for the method (a parallel scan, then Brent or Nelder-Mead)
and :mod:`bracing.optimize.pareto` for the front.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from bracing.commands.args import add_robot_flags, positive_int, scenario_overrides
from bracing.errors import InvalidParameter, ScenarioError

_OBJECTIVE_HELP = (
    "a numeric summary key to minimise (default energy_after_3s_J, E* of Eq. 35 [J]), "
    "'energy+tracking' (E* + W * RMS hand error, with --weight W [J/m]) or 'pareto' (the front "
    "of E* against the RMS hand error)"
)


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    """--workers, --scheduler, --engine, --no-progress (shared with ``brace-map``)."""
    p.add_argument("--workers", metavar="N", default=None,
                   help="local worker processes (default: the number of CPUs)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="run on this Dask scheduler instead of local processes")
    p.add_argument("--engine", default="native", metavar="native|python",
                   help="simulation engine (default native)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def register(subparsers: Any) -> None:
    """Add the ``optimize`` subcommand."""
    p = subparsers.add_parser(
        "optimize",
        help="optimise scenario fields (brace position, f_nd, ...) for the least energy",
        description=(
            "Minimise an objective over 1 to 3 scenario fields: a coarse parallel scan of the "
            "range, then Brent's method (one variable) or Nelder-Mead (two or three). Points "
            "that cannot run (unreachable, links flat, Painleve, lift-off) are infeasible, "
            "never numbers."),
    )
    p.add_argument("scenario", help="scenario name (scenarios/NAME.toml) or path")
    p.add_argument("--vary", metavar="KEY[,KEY...]=LO:HI", action="append", default=[],
                   help="a variable: dotted scenario field(s) with list indices "
                        "(braces.0.target_m.0); keys joined by commas move together; "
                        "repeat for up to 3 variables")
    p.add_argument("--objective", default="energy_after_3s_J", metavar="NAME",
                   help=_OBJECTIVE_HELP)
    p.add_argument("--weight", metavar="W", default=None,
                   help="W [J/m] of --objective energy+tracking")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                   help="override a scenario field; repeatable")
    p.add_argument("--scan", metavar="N", default=None,
                   help="scan points per variable (default 7, 5, 3 for 1, 2, 3 variables; "
                        "pareto: 13, 7)")
    p.add_argument("--max-evaluations", metavar="N", default=None,
                   help="most simulation runs (default 25, 60, 100 for 1, 2, 3 variables)")
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="with --objective pareto: write the front as a PNG (a new or empty "
                        "file, or a PNG bracing wrote)")
    p.add_argument("--json", action="store_true",
                   help="print best, objective_value, evaluations and history as JSON")
    add_robot_flags(p)
    add_executor_arguments(p)
    p.set_defaults(func=run)


def executor_of(args: argparse.Namespace) -> Any:
    from bracing.optimize import Executor, check_engine

    check_engine(args.engine)
    return Executor(workers=positive_int(args.workers, "--workers"), scheduler=args.scheduler)


def _weight(text: str | None) -> float | None:
    if text is None:
        return None
    try:
        w = float(text)
    except ValueError:
        raise InvalidParameter(f"--weight: {text!r} is not a number (W in J/m)") from None
    if not math.isfinite(w) or w < 0:
        raise InvalidParameter(f"--weight: must be a finite number >= 0 J/m, got {text!r}")
    return w


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.6g}"


def run(args: argparse.Namespace) -> int:
    """Run the optimisation; print the optimum (or the front); 0 on success."""
    from bracing.optimize import (
        PARETO,
        NoFeasiblePoint,
        Objective,
        SearchSettings,
        check_variables,
        minimize,
        pareto,
        parse_vary,
    )

    variables = [parse_vary(text) for text in args.vary]
    overrides = scenario_overrides(args, args.scenario)
    weight = _weight(args.weight)
    is_pareto = args.objective == PARETO
    objective = None if is_pareto else Objective(args.objective, weight)
    if is_pareto and weight is not None:
        raise InvalidParameter("--weight: applies to --objective energy+tracking only")
    if args.plot is not None and not is_pareto:
        raise InvalidParameter("--plot: applies to --objective pareto only")
    if args.plot is not None and not str(args.plot).lower().endswith(".png"):
        raise InvalidParameter(f"--plot: expected a .png file, got {args.plot!r}")
    if args.plot is not None:   # before anything runs: a user's file is refused, not overwritten
        from bracing import outputs

        outputs.check_file(args.plot, outputs.PNG, "--plot")
    scan = positive_int(args.scan, "--scan")
    max_evaluations = positive_int(args.max_evaluations, "--max-evaluations")
    executor = executor_of(args)
    settings = SearchSettings(scan=scan, max_evaluations=max_evaluations)
    check_variables(variables, args.scenario, overrides)
    progress = not args.no_progress

    if is_pareto:
        if max_evaluations is not None:
            raise InvalidParameter("--max-evaluations: pareto runs the whole scan; use --scan")
        front = pareto(args.scenario, variables, overrides=overrides, engine=args.engine,
                       executor=executor, points=scan, progress=progress)
        if not front.front:
            raise NoFeasiblePoint(
                f"--vary: no feasible point among {front.evaluations} runs; move or widen "
                "the range")
        if args.plot is not None:
            front.plot(args.plot)
        if args.json:
            print(json.dumps(front.to_dict(), indent=2))
            return 0
        names = [v.name for v in variables]
        widths = [max(len(n), 10) for n in names]
        print(f"Pareto front of E*(T) [J] against the RMS hand error [m] "
              f"({len(front.front)} of {front.evaluations} runs):")
        print("  ".join(f"{n:>{w}}" for n, w in zip(names, widths, strict=True))
              + f"  {'E* [J]':>12}  {'RMS error [m]':>14}")
        for e in front.front:
            print("  ".join(f"{x:>{w}.6g}" for x, w in zip(e.values, widths, strict=True))
                  + f"  {_fmt(e.summary.get('energy_after_3s_J')):>12}"
                  + f"  {_fmt(e.summary.get('rms_hand_error_m')):>14}")
        if args.plot is not None:
            print(f"plot: {args.plot}")
        return 0

    result = minimize(args.scenario, variables, objective, overrides=overrides,
                      engine=args.engine, executor=executor, settings=settings,
                      progress=progress, check=False)
    if result.best is None:
        bad_input = result.input_error()
        if bad_input is not None:   # the scenario's own error, not a property of the range
            raise ScenarioError(bad_input)
        raise NoFeasiblePoint(
            f"--vary: no feasible point among {result.evaluations} runs "
            f"({result.infeasible_summary()}); move or widen the range")
    for line in result.bound_warnings():
        sys.stderr.write(f"bracing: warning: {line}\n")
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
        return 0
    best = result.best_values() or {}
    width = max(len(k) for k in best)
    print(f"optimum of {result.objective.label} ({result.evaluations} runs, "
          f"{sum(1 for e in result.history if not e.feasible)} infeasible; {result.message}):")
    side_of = {key: side for v, side in zip(result.variables, result.at_bound().values(),
                                            strict=True) for key in v.keys}
    for key, value in best.items():
        side = side_of.get(key)
        mark = "" if side is None else f"   (on the {'lower' if side == 'lo' else 'upper'} bound)"
        print(f"  {key:<{width}} = {value:.6g}{mark}")
    print(f"  {result.objective.name} = {result.best.objective:.6g}")
    return 0
