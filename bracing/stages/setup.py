"""Stage 4: a scenario made concrete. :func:`build_setup` runs the robot stage, the feasibility
checks and the initial pose in the order a run needs them, and returns one immutable
:class:`RunSetup` that the later stages (placement tables, the problem, the result) read."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bracing import engines
from bracing.constraint import BraceConstraint
from bracing.model import ParsedRobot, RobotModel
from bracing.motor import DriveParameters
from bracing.scenario import Scenario
from bracing.stages import checks
from bracing.stages.pose import initial_pose
from bracing.stages.robot import drive_of, load_robot, run_robot
from bracing.task import Geometry, Task


@dataclass(frozen=True, eq=False)
class RunSetup:
    """Everything a run is built from, checked.

    Attributes:
        scenario: the validated scenario.
        robot: the run's own robot (payload at t = 0, armature J_m: :mod:`bracing.stages.robot`).
        drive: the drives of Eq. 20-21.
        voltage_limit: |v| limit (n,) [V] (inf where none).
        braced: whether the run is braced (``mode = "braced"`` with brace points).
        task: the task in world coordinates (Eq. 24-28).
        geometry: scenario coordinates <-> world coordinates.
        constraint: every brace point on its surface (Eq. 2-19).
        q0: theta(0) (n,) [rad or m].
        warnings: what the run accepts but does not use, one line each (a command prints
            them as ``bracing: warning: ...``).
    """

    scenario: Scenario
    robot: RobotModel
    drive: DriveParameters
    voltage_limit: np.ndarray
    braced: bool
    task: Task
    geometry: Geometry
    constraint: BraceConstraint
    q0: np.ndarray
    warnings: tuple[str, ...] = ()


def build_setup(scenario: Scenario, robot: RobotModel | ParsedRobot | None = None) -> RunSetup:
    """The :class:`RunSetup` of ``scenario``; ``robot``: an already parsed robot of the same
    robot fields to build on (a robot's own model is left as it is), None: parse it.

    Raises:
        BracingError: with a one-line message naming the field (see :mod:`bracing.stages.checks`).
    """
    sc = scenario
    if robot is None:
        parsed = load_robot(sc)
    else:
        parsed = robot.parsed if isinstance(robot, RobotModel) else robot
    engines.check_joint_count(parsed.n, f"'{parsed.source.name}'")   # before any work on it
    checks.check_joint_lists(sc, parsed)
    drive = drive_of(sc, parsed.n)
    arm = run_robot(sc, parsed, drive)
    braced = checks.check_mode(sc, arm)
    if braced:
        checks.check_brace_forces(sc, arm)
    task = Task.build(sc, arm)
    geometry = Geometry(arm, task.plane)
    constraint = BraceConstraint(arm.brace_fids, list(task.surfaces[:arm.p]),
                                 [b.friction_K for b in sc.braces[:arm.p]],
                                 sc.numerics.slip_width_mps)
    limit = checks.voltage_limit(sc, arm.n)
    checks.check_online(sc, arm)
    if braced:
        checks.check_surfaces(arm, task)
    q0 = initial_pose(sc, arm, task, geometry, braced)
    if braced:
        checks.check_initial_brace(arm, task, q0)
    checks.check_reach(arm, task, geometry, braced)
    notes = tuple(checks.initial_point_warnings(sc, arm, geometry, q0))
    return RunSetup(sc, arm, drive, limit, braced, task, geometry, constraint, q0, notes)
