"""``bracing simulate SCENARIO [--set KEY=VALUE ...] [--robot URDF] [--brace FRAME,...]
[--hand FRAME] [--out DIR] [--json]``."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from bracing.progress import ProgressLine


def register(sub: Any) -> None:
    p = sub.add_parser("simulate", help="run one scenario",
                       description="Simulate a scenario (a name in scenarios/ or a path).")
    p.add_argument("scenario", help="scenario name or TOML/JSON file")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario field (dotted keys, JSON values)")
    p.add_argument("--robot", help="URDF path, robots/ name or example-robot-data arm")
    p.add_argument("--brace", help="brace frame(s), comma separated")
    p.add_argument("--hand", help="hand frame")
    p.add_argument("--out", help="folder for timeseries.csv, summary.json, scenario.json")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def robot_overrides(args: argparse.Namespace, n_braces: int) -> list[str]:
    """``--robot/--brace/--hand`` as ``--set`` overrides."""
    out = []
    if args.robot:
        out.append(f"robot={json.dumps(args.robot)}")
    if args.hand:
        out.append(f"hand_frame={json.dumps(args.hand)}")
    if args.brace:
        frames = [f.strip() for f in args.brace.split(",") if f.strip()]
        if len(frames) != n_braces:
            from bracing.errors import ScenarioError

            raise ScenarioError(
                f"--brace: the scenario has {n_braces} brace point(s), got {len(frames)} frames")
        out += [f"braces.{k}.frame={json.dumps(f)}" for k, f in enumerate(frames)]
    return out


def run(args: argparse.Namespace) -> int:
    from bracing.io import write_run
    from bracing.scenario import load_scenario
    from bracing.simulate import Simulation

    scenario = load_scenario(args.scenario)
    extra = robot_overrides(args, len(scenario.braces))
    scenario = scenario.with_overrides(extra + list(args.overrides))
    sim = Simulation(scenario)
    bar = None if args.quiet or args.json else ProgressLine(scenario.name, scenario.duration_s)
    result = sim.run(progress=bar.update if bar else None)
    if bar:
        bar.close()
    summary = result.summary()
    if args.out:
        write_run(result, args.out, summary)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        keys = ("energy_J", "energy_after_3s_J", "rms_hand_error_m", "final_hand_error_m",
                "mean_fn_N", "max_constraint_violation_m", "sim_time_s", "wall_time_s")
        for k in keys:
            print(f"{k:28s} {summary[k]}")
        if args.out:
            print(f"{'written':28s} {args.out}")
    if result.stop_reason:
        sys.stderr.write(f"bracing: run stopped early: {result.stop_message}\n")
    return 0
