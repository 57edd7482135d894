"""``bracing simulate SCENARIO [--set KEY=VALUE ...] [--robot URDF] [--brace FRAME,...]
[--hand FRAME] [--out DIR] [--json]``: one run; exit status 3 when it stops early (its outputs
are written, ``stop_reason`` in the summary)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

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


def add_robot_flags(p: argparse.ArgumentParser, note: str = "") -> None:
    """``--robot/--brace/--hand`` (read them with :func:`robot_overrides`); ``bracing replay``
    takes the same flags."""
    tail = f" ({note})" if note else ""
    p.add_argument("--robot", help="URDF path, robots/ name or example-robot-data arm (ur5, "
                                   f"panda){tail}")
    p.add_argument("--brace", metavar="POINT[,POINT...]",
                   help="brace point(s), one per brace of the scenario: a frame name, or a link "
                        f"and an offset [m] in its frame as LINK+[x,y,z]{tail}")
    p.add_argument("--hand", metavar="FRAME", help="hand frame, or FRAME+[x,y,z] for a point "
                                                    f"offset [m] in that frame{tail}")
    p.add_argument("--payload-frame", metavar="FRAME",
                   help="frame of the payload point mass (default: the frame 'payload' if the "
                        f"robot has one, else the hand point){tail}")


def add_engine_flag(p: argparse.ArgumentParser) -> None:
    """``--engine native|python`` (default native; see :mod:`bracing.engines`)."""
    from bracing.engines import ENGINES

    p.add_argument("--engine", choices=ENGINES, default=None,
                   help="the simulation engine: the C++ core (native, the default; the python "
                        "engine runs, with a warning, where it is not built) or the numpy "
                        "reference (python)")


def _split_points(text: str) -> list[str]:
    """Split ``a,b+[0,0,0.1],c`` at the commas outside brackets."""
    items, depth, cur = [], 0, ""
    for ch in text:
        if ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        if ch == "," and depth == 0:
            items.append(cur.strip())
            cur = ""
        else:
            cur += ch
    items.append(cur.strip())
    return items


def _point(text: str, flag: str) -> tuple[str, list[float] | None]:
    """``NAME`` -> (NAME, None); ``NAME+[x,y,z]`` -> (NAME, [x, y, z])."""
    from bracing.errors import ScenarioError

    name, plus, rest = text.partition("+")
    name = name.strip()
    if not name:
        raise ScenarioError(f"{flag}: '{text}' names no frame or link")
    if not plus:
        return name, None
    try:
        offset = json.loads(rest)
    except json.JSONDecodeError:
        offset = None
    if (not isinstance(offset, list) or len(offset) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in offset)):
        raise ScenarioError(f"{flag}: '{text}' must be NAME or NAME+[x,y,z] (an offset in m)")
    return name, [float(v) for v in offset]


def robot_overrides(args: argparse.Namespace, n_braces: int) -> list[str]:
    """``--robot/--brace/--hand`` as ``--set`` overrides."""
    out = []
    if args.robot:
        out.append(f"robot={json.dumps(args.robot)}")
    if getattr(args, "payload_frame", None):
        out.append(f"payload_frame={json.dumps(args.payload_frame)}")
    if args.hand:
        name, offset = _point(args.hand, "--hand")
        out.append(f"hand_frame={json.dumps(name)}")
        out.append(f"hand.point_m={json.dumps(offset or [0.0, 0.0, 0.0])}")
    if args.brace:
        points = [f for f in _split_points(args.brace) if f]
        if len(points) != n_braces:
            from bracing.errors import ScenarioError

            raise ScenarioError(
                f"--brace: the scenario has {n_braces} brace point(s), got {len(points)}: "
                f"{points}")
        for k, text in enumerate(points):
            name, offset = _point(text, "--brace")
            if offset is None:   # an existing frame
                out += [f"braces.{k}.frame={json.dumps(name)}", f"braces.{k}.link=null",
                        f"braces.{k}.point_m=[0.0,0.0,0.0]"]
            else:                # a point on a link
                out += [f"braces.{k}.frame=null", f"braces.{k}.link={json.dumps(name)}",
                        f"braces.{k}.point_m={json.dumps(offset)}"]
    return out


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
    extra = robot_overrides(args, len(scenario.braces))
    scenario = scenario.with_overrides(extra + list(args.overrides))
    sim = Simulation(scenario)
    bar = None if args.quiet or args.json else ProgressLine(scenario.name, scenario.duration_s)
    result = sim.run(progress=bar.update if bar else None, engine=args.engine)
    if bar:
        bar.close()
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
