"""``bracing pose SCENARIO --q Q1,Q2,... [--robot ...] [--brace ...] [--hand ...] [--json]``:
where the scenario's brace points and hand point are at a joint configuration, and the
``--set`` overrides that start the scenario there.

For a new arm, a task is easiest to design from a configuration: pick joint angles that look
right, read off the points, and let the overrides put the brace targets, each brace surface
(its offset d along the scenario's normal, so n·r = d holds at the point), the hand's start and
the circle's centre there, with ``initial_q_rad`` the configuration itself (no inverse
kinematics). Positions are in the scenario's coordinates: 2-D (in-plane horizontal, vertical)
for a planar arm, else world x, y, z [m]. Nothing is simulated.
"""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:   # numpy and the model load in run(): `bracing --help` imports this module
    import numpy as np

    from bracing.model import RobotModel
    from bracing.scenario import Scenario


def register(sub: Any) -> None:
    from bracing.cli import EXIT_STATUS_HELP
    from bracing.commands.args import add_robot_flags

    p = sub.add_parser(
        "pose", help="where the brace and hand points are at a joint configuration",
        description="Print the scenario's brace points and hand point [m, scenario coordinates] "
                    "at the joint angles --q, and the --set overrides that start the scenario "
                    "there (brace targets and surfaces through the points, the hand and the "
                    "circle's centre at the hand point, initial_q_rad = --q).",
        epilog=EXIT_STATUS_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", help="scenario name (see `bracing scenarios`) or TOML/JSON file")
    p.add_argument("--q", required=True, metavar="Q1,Q2,...",
                   help="joint angles [rad] (prismatic joints [m]), one per joint of the robot "
                        "after its locked joints")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario field first, repeatable")
    add_robot_flags(p)
    p.add_argument("--json", action="store_true",
                   help="print the points and the overrides as JSON")
    p.set_defaults(func=run)


def _angles(text: str, robot: RobotModel) -> np.ndarray:
    import numpy as np

    from bracing.errors import InvalidParameter

    n = robot.n
    try:
        values = [float(v) for v in text.replace("[", "").replace("]", "").split(",")]
    except ValueError:
        raise InvalidParameter(f"--q: need {n} numbers separated by commas, got '{text}'") from None
    q = np.asarray(values)
    if q.shape != (n,) or not np.all(np.isfinite(q)):
        raise InvalidParameter(f"--q: need {n} finite numbers (joints "
                               f"{', '.join(robot.joint_names)}), got {len(values)}: '{text}'")
    j = robot.first_outside_limits(q)
    if j is not None:
        lo, hi = robot.position_limits()
        raise InvalidParameter(f"--q: joint {j} ('{robot.joint_names[j]}') at {q[j]:.4g} is "
                               f"outside its limits [{lo[j]:.4g}, {hi[j]:.4g}]")
    return q


def pose_overrides(scenario: Scenario, theta: np.ndarray) -> dict[str, Any]:
    """The points of ``scenario``'s robot at ``theta`` and the overrides that start there.

    Returns:
        ``{"braces": [[...] per brace point], "hand": [...], "overrides": [KEY=VALUE, ...]}``,
        positions in the scenario's coordinates [m].
    """
    from bracing.simulation import cached_robot
    from bracing.task import Geometry, Task

    robot = cached_robot(scenario)
    task = Task.build(scenario, robot)
    geo = Geometry(robot, task.plane)
    q = robot.q_of(theta)
    braces, overrides = [], []
    for k, fid in enumerate(robot.brace_fids):
        r = robot.frame_position(q, fid)
        at = geo.shown(r, decimals=9)
        braces.append(at)
        d = float(task.surfaces[k].n @ r)   # the surface n . r = d through the point
        overrides += [f"braces.{k}.initial_m={json.dumps(at)}",
                      f"braces.{k}.target_m={json.dumps(at)}",
                      f"braces.{k}.surface_offset_m={round(d, 9) + 0.0}"]
    hand = geo.shown(robot.frame_position(q, robot.hand_fid), decimals=9)
    overrides += [f"hand.initial_m={json.dumps(hand)}", f"target.center_m={json.dumps(hand)}",
                  f"initial_q_rad={json.dumps([float(x) for x in theta])}"]
    return {"braces": braces, "hand": hand, "overrides": overrides}


def run(args: argparse.Namespace) -> int:
    from bracing.commands.args import scenario_overrides
    from bracing.scenario import load_scenario
    from bracing.simulation import cached_robot

    scenario = load_scenario(args.scenario)
    scenario = scenario.with_overrides(scenario_overrides(args, scenario))
    robot = cached_robot(scenario)   # pose_overrides builds on the same parse
    theta = _angles(args.q, robot)
    out = pose_overrides(scenario, theta)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    for k, at in enumerate(out["braces"]):
        print(f"braces.{k} ({robot.brace_specs[k].label}): {at}")
    print(f"hand: {out['hand']}")
    print("start the scenario there with:")
    print(" ".join(f"--set '{o}'" for o in out["overrides"]))
    return 0
