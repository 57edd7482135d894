"""Command-line values shared by the commands: checks with one-line errors naming the flag, and
the robot flags (``--robot/--brace/--hand/--payload-frame``) that every command taking a
scenario has, read by one function (:func:`robot_overrides`) into scenario overrides."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from bracing.errors import InvalidParameter, ScenarioError

if TYPE_CHECKING:   # the scenario module loads in run(): `bracing --help` imports this one
    from bracing.scenario import Scenario

#: the robot flags, as argparse stores them (``args.robot`` ...)
ROBOT_FLAGS = ("robot", "brace", "hand", "payload_frame")


def positive_int(text: str | None, flag: str) -> int | None:
    """``text`` as an integer >= 1 (None stays None)."""
    if text is None:
        return None
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise InvalidParameter(f"{flag}: expected an integer >= 1, got {text!r}")
    return n


def overrides_of(items: Sequence[str]) -> tuple[str, ...]:
    """``--set`` items, each checked to be KEY=VALUE."""
    for item in items:
        key, sep, _ = item.partition("=")
        if not sep or not key.strip():
            raise ScenarioError(f"--set: expected KEY=VALUE, got {item!r}")
    return tuple(items)


def add_robot_flags(p: argparse.ArgumentParser, note: str = "") -> None:
    """``--robot/--brace/--hand/--payload-frame`` (read them with :func:`robot_overrides`):
    simulate, replay, optimize, sweep, brace-map and pose take the same flags."""
    tail = f" ({note})" if note else ""
    p.add_argument("--robot", help="URDF path, robots/ name or example-robot-data arm (ur5, "
                                   f"panda; bracing robots lists them){tail}")
    p.add_argument("--brace", metavar="POINT[,POINT...]",
                   help="brace point(s), one per brace of the scenario: a frame name, or a link "
                        f"and an offset [m] in its frame as LINK+[x,y,z]{tail}")
    p.add_argument("--hand", metavar="FRAME", help="hand frame, or FRAME+[x,y,z] for a point "
                                                    f"offset [m] in that frame{tail}")
    p.add_argument("--payload-frame", metavar="FRAME",
                   help="frame of the payload point mass (default: the frame 'payload' if the "
                        f"robot has one, else the hand point){tail}")


def given_robot_flags(args: argparse.Namespace) -> list[str]:
    """The robot flags given on the command line, as the user typed them (``--robot``, ...)."""
    return [f"--{name.replace('_', '-')}" for name in ROBOT_FLAGS if getattr(args, name, None)]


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


def _robot_value(spec: str) -> str:
    """``--robot`` as the scenario stores it: a URDF path made absolute (so that a run folder,
    a sweep's worker and a replay from another folder find the same file), a name as given."""
    path = Path(spec).expanduser()
    if path.suffix.lower() == ".urdf" or path.is_file():
        return str(path.absolute())
    return spec


def robot_overrides(args: argparse.Namespace, n_braces: int) -> list[str]:
    """``--robot/--brace/--hand/--payload-frame`` as ``--set`` overrides (the one reading of
    these flags), for a scenario with ``n_braces`` brace points."""
    out = []
    if getattr(args, "robot", None):
        out.append(f"robot={json.dumps(_robot_value(args.robot))}")
    if getattr(args, "payload_frame", None):
        out.append(f"payload_frame={json.dumps(args.payload_frame)}")
    if getattr(args, "hand", None):
        name, offset = _point(args.hand, "--hand")
        out.append(f"hand_frame={json.dumps(name)}")
        out.append(f"hand.point_m={json.dumps(offset or [0.0, 0.0, 0.0])}")
    if getattr(args, "brace", None):
        points = [f for f in _split_points(args.brace) if f]
        if len(points) != n_braces:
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


def scenario_overrides(args: argparse.Namespace, scenario: str | Scenario) -> tuple[str, ...]:
    """The overrides a command applies to its scenario: the robot flags (first), then its
    ``--set`` items (checked to be KEY=VALUE), in that order.

    Args:
        args: the parsed command line (``args.overrides`` the ``--set`` items).
        scenario: the scenario (or its name or file), for its number of brace points; loaded
            only when ``--brace`` is given.
    """
    extra: list[str] = []
    if given_robot_flags(args):
        n_braces = 0
        if getattr(args, "brace", None):
            from bracing.scenario import load_scenario

            sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
            n_braces = len(sc.braces)
        extra = robot_overrides(args, n_braces)
    return tuple(extra) + overrides_of(getattr(args, "overrides", None) or [])
