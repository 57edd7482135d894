"""Stage 1: the robot of a run. The URDF is parsed into a :class:`~bracing.model.ParsedRobot`
(once per process for the same robot fields, :func:`parsed_robot`), and each run derives its
own :class:`~bracing.model.RobotModel` from it with its payload and motor armature as values
(:func:`run_robot`): no run changes what another run reads.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

from bracing.errors import InvalidFrame
from bracing.model import BracePointSpec, ParsedRobot, RobotModel, parse_robot
from bracing.motor import DriveParameters
from bracing.scenario import Scenario

#: parsed robots kept per process (the least recently used one goes first)
CACHE_SIZE = 16
_PARSED: OrderedDict[tuple[Any, ...], ParsedRobot] = OrderedDict()


def robot_key(scenario: Scenario) -> tuple[Any, ...]:
    """The scenario fields a parsed robot depends on (URDF, hand frame and point, brace points,
    payload frame, locked joints, and the mode: a free run may drop brace points it cannot
    find)."""
    sc = scenario
    return (sc.robot, sc.hand_frame, tuple(sc.hand.point_m), sc.payload_frame,
            tuple(sc.locked_joints), sc.mode,
            tuple((b.frame, b.link, tuple(b.point_m)) for b in sc.braces))


def load_robot(scenario: Scenario) -> ParsedRobot:
    """Parse the robot of ``scenario`` (its hand and brace points). A free run whose brace
    points do not exist on the robot runs without them: it does not need them."""
    sc = scenario
    specs = [BracePointSpec(frame=b.frame, link=b.link, point_m=tuple(b.point_m))  # type: ignore[arg-type]
             for b in sc.braces]
    kwargs: dict[str, Any] = dict(payload_frame=sc.payload_frame or None,
                                  locked_joints=sc.locked_joints, hand_point_m=sc.hand.point_m)
    try:
        return parse_robot(sc.robot, sc.hand_frame, specs, **kwargs)
    except InvalidFrame as exc:
        if sc.mode != "free" or not str(exc).startswith("braces["):
            raise
        return parse_robot(sc.robot, sc.hand_frame, (), **kwargs)


def parsed_robot(scenario: Scenario) -> ParsedRobot:
    """:func:`load_robot`, parsed once per process for the same :func:`robot_key` (sweeps and
    optimisations build many runs of one arm)."""
    key = robot_key(scenario)
    if key in _PARSED:
        _PARSED.move_to_end(key)
        return _PARSED[key]
    parsed = load_robot(scenario)
    _PARSED[key] = parsed
    while len(_PARSED) > CACHE_SIZE:
        _PARSED.popitem(last=False)
    return parsed


def cached_robot(scenario: Scenario) -> RobotModel:
    """A robot of ``scenario`` whose URDF is parsed once per process (:func:`parsed_robot`);
    the robot itself is new, with its own model (no payload, no armature): runs built from it
    may overlap."""
    return RobotModel.from_parsed(parsed_robot(scenario))


def initial_payload_kg(scenario: Scenario) -> float:
    """The payload M [kg] at t = 0: the first entry of ``payload_schedule``, else
    ``payload_kg``."""
    sc = scenario
    return float(sc.payload_schedule[0][1] if sc.payload_schedule else sc.payload_kg)


def drive_of(scenario: Scenario, n: int) -> DriveParameters:
    """The drives of the n joints (Eq. 20-21) from the scenario's motor fields."""
    motor = scenario.motor
    return DriveParameters.from_paper(n, **{k: getattr(motor, k) for k in (
        "D", "Kt", "R", "L", "Im", "k", "dm", "Km", "Jm", "Dm", "Kv")})


def run_robot(scenario: Scenario, parsed: ParsedRobot, drive: DriveParameters) -> RobotModel:
    """The run's own robot: the parsed arm with the payload at t = 0 and the motor armature J_m
    of Eq. 20 (``crba`` then gives M + J_m)."""
    return RobotModel.from_parsed(parsed, initial_payload_kg(scenario), armature=drive.Jm)
