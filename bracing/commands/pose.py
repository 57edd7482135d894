"""``bracing pose SCENARIO --q Q1,Q2,... [--robot ...] [--brace ...] [--hand ...] [--json]
[--write FILE.toml]``: where the scenario's brace points and hand point are at a joint
configuration, and the ``--set`` overrides that start the scenario there; ``--write`` writes
the scenario that starts there as a complete TOML file that every command runs as it is.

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
import math
import os
from pathlib import Path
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
    p.add_argument("--write", metavar="FILE.toml", default=None,
                   help="write the scenario that starts at --q as a complete TOML file (robot, "
                        "brace points and surfaces, hand, target, initial_q_rad): a new or "
                        "empty file, or one bracing wrote; every command runs it as it is")
    p.set_defaults(func=run)


def _angles(text: str, robot: RobotModel) -> np.ndarray:
    import numpy as np

    from bracing.errors import InvalidParameter, one_line

    n = robot.n
    shown = one_line(text, limit=80)   # a long --q is shown shortened
    try:
        values = [float(v) for v in text.replace("[", "").replace("]", "").split(",")]
    except ValueError:
        raise InvalidParameter(
            f"--q: need {n} numbers separated by commas, got '{shown}'") from None
    q = np.asarray(values)
    if q.shape != (n,) or not np.all(np.isfinite(q)):
        raise InvalidParameter(f"--q: need {n} finite numbers (joints "
                               f"{', '.join(robot.joint_names)}), got {len(values)}: '{shown}'")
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


# ------------------------------------------------------------------------ the written file
def _toml_value(value: Any) -> str:
    """A TOML value of plain scenario data (numbers, strings, booleans, lists of them)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):   # the scenario refuses these; never written
            raise ValueError(f"not a finite number: {value!r}")
        return repr(value)
    if isinstance(value, str):   # a TOML basic string: JSON's escapes, DEL escaped too
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ValueError(f"no TOML value for {value!r}")


def _drop_none(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` without its None values (TOML has no null; every field that may be None has
    None as its default)."""
    return {k: _drop_none(v) if isinstance(v, dict) else
            [_drop_none(x) if isinstance(x, dict) else x for x in v] if isinstance(v, list)
            else v for k, v in data.items() if v is not None}


def toml_text(data: dict[str, Any], header: str = "") -> str:
    """Scenario data (:meth:`Scenario.to_dict`) as TOML: the top-level values, then each table,
    then each brace as ``[[braces]]``; ``header`` lines go first as comments."""
    data = _drop_none(data)
    lines = [f"# {line}" for line in header.splitlines()]
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    arrays = {k: v for k, v in data.items() if isinstance(v, list) and v
              and all(isinstance(x, dict) for x in v)}
    for key, value in data.items():
        if key not in tables and key not in arrays:
            lines.append(f"{key} = {_toml_value(value)}")
    for key, items in arrays.items():
        for item in items:
            lines += ["", f"[[{key}]]"] + [f"{k} = {_toml_value(v)}" for k, v in item.items()]
    for key, table in tables.items():
        lines += ["", f"[{key}]"] + [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def _path_for(value: str, folder: Path) -> str:
    """A path field as the written file holds it: relative to the file's folder when the path
    lies under it (a scenario's paths are relative to its file), else absolute."""
    path = Path(value)
    if not path.is_absolute():
        return value
    try:
        return str(path.relative_to(folder))
    except ValueError:
        return value


def written_scenario(scenario: Scenario, theta: np.ndarray, out: dict[str, Any],
                     path: Path) -> dict[str, Any]:
    """The data of the scenario that ``--write`` writes to ``path``: ``scenario`` started at
    ``theta`` (the overrides of :func:`pose_overrides` in ``out``, and ``ik_seed_q_rad`` =
    theta so that a study that lets the IK place the arm starts its search there), named for
    the file, checked to build both braced and free.

    Raises:
        BracingError: the scenario at this pose does not build (the message says why).
    """
    from bracing.errors import BracingError
    from bracing.scenario import map_paths, resolve_paths
    from bracing.simulation import Simulation

    q = [float(x) for x in theta]
    about = f"{scenario.name} started at q = {q} (bracing pose --write): {scenario.description}"
    sc = scenario.with_overrides([*out["overrides"], f"ik_seed_q_rad={json.dumps(q)}",
                                  f"name={json.dumps(path.stem)}",
                                  f"description={json.dumps(about)}"])
    for mode in ("braced", "free") if sc.braces else ("free",):
        try:
            Simulation(sc.with_overrides([f"mode={json.dumps(mode)}"]))
        except BracingError as exc:
            raise type(exc)(f"--write: the scenario at --q does not run {mode}: {exc}") from None
    folder = Path(os.path.abspath(path)).parent
    data = resolve_paths(sc.to_dict(), Path.cwd())   # a --set path is the working folder's
    return map_paths(data, lambda value, kind: _path_for(value, folder))


def write_scenario_file(path: str, data: dict[str, Any], command: str) -> Path:
    """Write scenario data as TOML to ``path`` through :mod:`bracing.outputs` (a new or empty
    file, or a scenario bracing wrote); returns the path written."""
    from bracing import __version__, outputs

    header = (f"{outputs.TOML_MARKER.removeprefix('# ')} {__version__}: {command}\n"
              "A complete scenario (docs in bracing/scenario.py); paths are relative to this "
              "file.")
    text = toml_text(data, header)
    with outputs.write_file(path, outputs.TOML, "--write") as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def run(args: argparse.Namespace) -> int:
    from bracing.commands.args import scenario_overrides
    from bracing.errors import InvalidParameter
    from bracing.scenario import load_scenario
    from bracing.simulation import cached_robot

    if args.write is not None:   # before anything is computed: a user's file is never touched
        from bracing import outputs

        if not str(args.write).lower().endswith(".toml"):
            raise InvalidParameter(f"--write: expected a .toml file, got {args.write!r}")
        outputs.check_file(args.write, outputs.TOML, "--write")
    scenario = load_scenario(args.scenario)
    scenario = scenario.with_overrides(scenario_overrides(args, scenario))
    robot = cached_robot(scenario)   # pose_overrides builds on the same parse
    theta = _angles(args.q, robot)
    out = pose_overrides(scenario, theta)
    if args.write is not None:
        data = written_scenario(scenario, theta, out, Path(args.write))
        command = " ".join(["bracing pose", args.scenario, "--q", args.q])
        write_scenario_file(args.write, data, command)
        out["written"] = str(args.write)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    for k, at in enumerate(out["braces"]):
        print(f"braces.{k} ({robot.brace_specs[k].label}): {at}")
    print(f"hand: {out['hand']}")
    if args.write is not None:
        print(f"wrote {args.write}: run it with `bracing simulate {args.write}` (--set mode=free "
              "for its free twin)")
        return 0
    print("start the scenario there with:")
    print(" ".join(f"--set '{o}'" for o in out["overrides"]))
    return 0
