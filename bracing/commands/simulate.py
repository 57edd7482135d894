"""``bracing simulate SCENARIO [--set KEY=VALUE ...] [--robot URDF] [--brace FRAME,...]
[--hand FRAME] [--out DIR] [--json]``: one run; exit status 3 when it stops early (its outputs
are written, ``stop_reason`` in the summary)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from bracing.commands.args import add_robot_flags, scenario_overrides
from bracing.progress import ProgressLine


def register(sub: Any) -> None:
    from bracing.cli import EXIT_STATUS_HELP

    p = sub.add_parser(
        "simulate", help="run one scenario: energy, tracking errors, brace forces",
        description="Simulate a scenario (a name that `bracing scenarios` lists, or a TOML/JSON "
                    "file), print its summary [SI units] and, with --out, write timeseries.csv, "
                    "summary.json, scenario.json and bracing-manifest.json (the list of the "
                    "files with their SHA-256). A folder is written whole or not at all, and "
                    "only a new or empty folder or one that a run wrote (its files as its "
                    "manifest lists them, nothing else) is replaced.",
        epilog=EXIT_STATUS_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", help="scenario name (see `bracing scenarios`) or TOML/JSON file")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario field (dotted keys, JSON values), repeatable: "
                        "--set payload_kg=0.4 --set braces.0.target_m=[0.5,0]")
    add_robot_flags(p)
    add_engine_flag(p)
    p.add_argument("--out", metavar="DIR",
                   help="folder for timeseries.csv, summary.json, scenario.json (new, empty, "
                        "or an earlier run's)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def add_engine_flag(p: argparse.ArgumentParser) -> None:
    """``--engine native|python`` (default native; see :mod:`bracing.engines`)."""
    from bracing.engines import ENGINES

    p.add_argument("--engine", choices=ENGINES, default=None,
                   help="the simulation engine: the C++ core (native, the default; the python "
                        "engine runs, with a warning, where it is not built) or the numpy "
                        "reference (python)")


def strict_json(value: Any) -> Any:
    """``value`` with every float that is not finite (NaN: a bound "after 3 s" of a shorter run)
    replaced by None, so that summary.json and ``--json`` are strict JSON (RFC 8259) that any
    reader parses, not only Python's."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    return value


def warn(lines: list[str] | tuple[str, ...]) -> None:
    """Each line on stderr as ``bracing: warning: LINE``."""
    for line in lines:
        sys.stderr.write(f"bracing: warning: {line}\n")


def limit_warnings(result: Any) -> None:
    """The run's limit breaches (``limits = "report"`` or ``"saturate"``) on stderr, one line
    per joint and kind (:func:`bracing.stages.outcome.limit_lines`)."""
    from bracing.stages.outcome import limit_lines

    warn(limit_lines(result))


def voltage_line(summary: dict[str, Any]) -> str:
    """The peak |v| of each joint beside its limit: ``[23.1, 9.7] V (limits ±48, ±48 V)``."""
    peaks = ", ".join(f"{v:.4g}" for v in summary["max_abs_voltage_V"])
    limits = ", ".join("none" if v is None else f"±{v:.4g}" for v in summary["voltage_limit_V"])
    return f"[{peaks}] V (limits {limits} V)"


def run(args: argparse.Namespace) -> int:
    from bracing import outputs
    from bracing.errors import InvalidParameter
    from bracing.io import write_run
    from bracing.scenario import load_scenario
    from bracing.simulation import Simulation

    if args.out is not None:   # before anything runs (written again, checked again, at the end)
        outputs.check_folder(args.out, outputs.RUN, "--out")
    scenario = load_scenario(args.scenario)
    scenario = scenario.with_overrides(scenario_overrides(args, scenario))
    sim = Simulation(scenario)
    warn(sim.warnings)
    bar = None if args.quiet or args.json else ProgressLine(scenario.name, scenario.duration_s)
    result = sim.run(progress=bar.update if bar else None, engine=args.engine)
    if bar:
        bar.close()
    limit_warnings(result)
    summary = strict_json(result.summary())
    if args.out is not None:
        try:
            write_run(result, args.out, summary, flag="--out")
        except OSError as exc:   # disk full, permissions changed meanwhile: nothing is left
            raise InvalidParameter(f"--out: cannot write '{args.out}': "
                                   f"{exc.strerror or exc}") from None
    if args.json:
        print(json.dumps(summary, indent=2, allow_nan=False))
    else:
        keys = ("energy_J", "energy_after_3s_J", "rms_hand_error_m", "final_hand_error_m",
                "mean_fn_N", "max_constraint_violation_m", "sim_time_s", "wall_time_s")
        for k in keys:
            print(f"{k:28s} {summary[k]}")
        if summary.get("voltage_limit_V"):   # the peak |v| beside the drives' limit
            print(f"{'max_abs_voltage_V':28s} {voltage_line(summary)}")
        if args.out is not None:
            print(f"{'written':28s} {args.out}")
    if result.stop_reason:
        from bracing.cli import ExitStatus
        from bracing.errors import printable

        sys.stderr.write(f"bracing: run stopped early: {printable(result.stop_message)}\n")
        return ExitStatus.STOPPED_EARLY
    return 0
