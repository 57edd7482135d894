"""Stage 3: the initial pose theta(0) [rad]: ``initial_q_rad`` checked against the joint limits,
or inverse kinematics from the initial brace points and hand position (docs/assumptions.md,
decision 7)."""

from __future__ import annotations

import numpy as np

from bracing.errors import ScenarioError, UnreachableError
from bracing.ik import IKTarget, solve_initial_pose
from bracing.model import RobotModel
from bracing.scenario import Scenario
from bracing.task import Geometry, Task


def ik_seed(sc: Scenario, robot: RobotModel) -> np.ndarray | None:
    """Seed of the spatial inverse kinematics: ``ik_seed_q_rad``, else the SRDF default."""
    if sc.ik_seed_q_rad:
        seed = np.asarray(sc.ik_seed_q_rad, dtype=float)
        if seed.shape != (robot.n,):
            raise ScenarioError(
                f"ik_seed_q_rad: need {robot.n} angles for robot '{robot.source.name}', got "
                f"{len(seed)}")
        return seed
    return None if robot.reference_q is None else robot.theta_of(robot.reference_q)


def given_pose(sc: Scenario, robot: RobotModel) -> np.ndarray:
    """``initial_q_rad`` [rad or m], one per joint and inside the joint limits."""
    q0 = np.asarray(sc.initial_q_rad, dtype=float)
    if q0.shape != (robot.n,):
        raise ScenarioError(f"initial_q_rad: need {robot.n} angles, got {len(q0)}")
    j = robot.first_outside_limits(q0)
    if j is not None:
        lo, hi = robot.position_limits()
        raise ScenarioError(
            f"initial_q_rad[{j}]: {q0[j]:.4g} rad is outside the limits "
            f"[{lo[j]:.4g}, {hi[j]:.4g}] of joint '{robot.joint_names[j]}'")
    return q0


def solved_pose(sc: Scenario, robot: RobotModel, task: Task, geometry: Geometry,
                braced: bool) -> np.ndarray:
    """theta(0) by inverse kinematics: each brace point at ``braces.N.initial_m`` (on its
    surface when braced) and the hand at ``hand.initial_m``."""
    plane, targets = task.plane, []
    for k, (b, fid) in enumerate(zip(sc.braces, robot.brace_fids, strict=False)):
        if b.initial_m is None:
            if braced:
                raise ScenarioError(f"braces[{k}].initial_m: needed to place the arm")
            continue
        pos = geometry.world_point(b.initial_m, f"braces[{k}].initial_m", fid)
        if braced:
            surf = task.surfaces[k]
            off = surf.residual(pos) / np.linalg.norm(surf.n)
            if abs(off) > 1e-9:
                raise UnreachableError(
                    f"braces[{k}].initial_m: {list(b.initial_m)} is {off:+.4g} m off its "
                    "surface n·r = d; a brace starts on it")
        targets.append(IKTarget(f"braces[{k}].initial_m", fid, pos, list(b.initial_m)))
    hand0 = geometry.world_point(sc.hand.initial_m, "hand.initial_m", robot.hand_fid)
    hand = IKTarget("hand.initial_m", robot.hand_fid, hand0, list(sc.hand.initial_m))
    basis = None if plane is None else np.stack([plane.u, plane.v])
    seed = ik_seed(sc, robot)
    try:
        return solve_initial_pose(robot, [*targets, hand], basis, sc.ik_branch, seed=seed)
    except UnreachableError:
        if braced or not targets:
            raise
        # a free run does not need its brace points where the scenario puts them
        return solve_initial_pose(robot, [hand], basis, sc.ik_branch, seed=ik_seed(sc, robot))


def initial_pose(sc: Scenario, robot: RobotModel, task: Task, geometry: Geometry,
                 braced: bool) -> np.ndarray:
    """theta(0) [rad]: :func:`given_pose` when ``initial_q_rad`` is set, else
    :func:`solved_pose`."""
    if sc.initial_q_rad:
        return given_pose(sc, robot)
    return solved_pose(sc, robot, task, geometry, braced)
