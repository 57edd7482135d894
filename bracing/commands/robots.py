"""``bracing robots [ROBOT ...] [--json]``: the arms one can use (the embedded ones and the
example-robot-data names a scenario may give), with their joints and the frames that suit a
brace point and a hand (:mod:`bracing.catalog`); with ROBOT (a name or a URDF path) those
arms only."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:   # pinocchio loads in run(): `bracing --help` imports this module
    from bracing.catalog import RobotInfo

DESCRIPTION = """\
List the arms a scenario's robot (or --robot) may name: the URDFs embedded in robots/ and the
example-robot-data arms, each with its joints (count and kinds, and whether the arm moves in a
plane, whose scenarios then give 2-D coordinates) and candidate frames for --brace and --hand.
ROBOT (a name or a path to a URDF) describes those arms instead.

Candidates come from the URDF's tree: the arm's chain runs from the base to its deepest joint
(a gripper's finger joints left out); hand candidates are the frames its last joint carries,
the deepest (a tool frame) first and those named for a finger or a sensor last; brace
candidates are the frames of the joints between its first and its last (docs/assumptions.md,
row 51). Any frame, or a point on a link as LINK+[x,y,z], may be named instead."""


def register(sub: Any) -> None:
    from bracing.cli import EXIT_STATUS_HELP

    p = sub.add_parser("robots", help="the arms you can use, their joints and brace/hand frames",
                       description=DESCRIPTION, epilog=EXIT_STATUS_HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("robots", nargs="*", metavar="ROBOT",
                   help="a robot name (planar4r, ur5, erd:panda) or a URDF path; default: every "
                        "embedded and example-robot-data arm")
    p.add_argument("--json", action="store_true", help="print the list as JSON")
    p.set_defaults(func=run)


def _kinds(info: RobotInfo) -> str:
    counts = ", ".join(f"{n} {k}" for k, n in info.kinds.items())
    plane = ""
    if info.planar_axis is not None:
        axes = "xyz"
        normal = max(range(3), key=lambda i: abs(info.planar_axis[i]))  # type: ignore[index]
        plane = (f", moves in the {'-'.join(a for i, a in enumerate(axes) if i != normal)} "
                 "plane (2-D scenario coordinates)")
    return f"{len(info.joint_names)} joints ({counts}){plane}"


def format_info(info: RobotInfo) -> str:
    """One arm as a few lines of text."""
    lines = [f"{info.name}  [{info.source}{': ' + info.urdf if info.urdf else ''}]"]
    if info.joint_names:
        lines.append(f"  {_kinds(info)}")
    if info.chain and len(info.chain) != len(info.joint_names):
        rest = len(info.joint_names) - len(info.chain)
        lines.append(f"  the arm's chain: {info.chain[0]} .. {info.chain[-1]} "
                     f"({len(info.chain)} joints; {rest} elsewhere: lock them with "
                     "locked_joints)")
    if info.error:
        lines.append(f"  not usable as it is: {info.error}")
    if info.brace_candidates:
        lines.append(f"  brace candidates: {', '.join(info.brace_candidates)}")
    if info.hand_candidates:
        lines.append(f"  hand candidates:  {', '.join(info.hand_candidates)}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from bracing.catalog import catalogue, describe

    infos = [describe(spec) for spec in args.robots] if args.robots else catalogue()
    if args.json:
        print(json.dumps({"robots": [i.to_dict() for i in infos]}, indent=2))
        return 0
    print("\n\n".join(format_info(i) for i in infos))
    print("\nuse one with: bracing pose SCENARIO --robot NAME_OR_URDF --brace FRAME --hand FRAME "
          "--q Q1,Q2,... --write FILE.toml, then bracing simulate FILE.toml")
    return 0
