"""Stage 2: the feasibility checks of a run, before it is assembled. Each refuses what cannot
run with a one-line error that names the scenario field (:mod:`bracing.errors`).

In the order a run meets them: the per-joint lists against the robot's joints, the braced mode
against the brace points and its desired forces, the drives' voltage limit, the online braces'
placement source, the brace surfaces (before the initial pose), the initial brace (after it)
and the reach of the target circle. What a run accepts but does not use (an ``initial_m``
that ``initial_q_rad`` overrules) is a warning instead, one line each
(:func:`initial_point_warnings`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pinocchio as pin

from bracing.control import CircleTarget
from bracing.errors import ScenarioError, SingularBrace, UnreachableError
from bracing.ik import chain_reach
from bracing.model import LWA, ParsedRobot, RobotModel
from bracing.scenario import Scenario
from bracing.task import Geometry, Task


def check_joint_lists(sc: Scenario, robot: ParsedRobot | RobotModel) -> None:
    """Every per-joint list of the scenario has one value per joint of the robot; else one error
    that names them all (a scenario written for another arm, run with ``--robot``)."""
    fields = [(f"motor.{f.name}", getattr(sc.motor, f.name)) for f in dataclasses.fields(sc.motor)]
    fields += [("limit_avoidance.gain", sc.limit_avoidance.gain)]
    fields += [("ik_seed_q_rad", sc.ik_seed_q_rad), ("initial_q_rad", sc.initial_q_rad)]
    wrong = [(name, v) for name, v in fields
             if isinstance(v, (tuple, list)) and len(v) not in (0, robot.n)]
    if not wrong or (len(wrong) == 1 and wrong[0][0].endswith("q_rad")):
        return   # none, or one list of angles: its own check says "need n angles"
    names = ", ".join(name for name, _ in wrong)
    sizes = sorted({len(v) for _, v in wrong})
    first, values = wrong[0]
    example = "[]" if first.endswith("q_rad") else f"{float(values[0]):g}"
    raise ScenarioError(
        f"{names}: {' or '.join(map(str, sizes))} values each, but robot "
        f"'{robot.source.name}' has {robot.n} joints; give {robot.n} values, one number for a "
        f"motor field (every joint the same) or [] for the angles (the IK decides), e.g. --set "
        f"{first}={example}")


def check_mode(sc: Scenario, robot: RobotModel) -> bool:
    """Whether the run is braced: ``mode = "braced"`` needs a brace point."""
    if sc.mode == "braced" and robot.p == 0:
        raise ScenarioError("mode: 'braced' needs at least one entry in braces")
    return sc.mode == "braced" and robot.p > 0


def check_brace_forces(sc: Scenario, robot: RobotModel) -> None:
    """A braced run's desired brace forces f_nd (Eq. 28) push on their surfaces: f_nd > 0 N (a
    contact force is f_n >= 0; asking for f_n <= 0 drives the brace into a lift-off)."""
    for k, b in enumerate(sc.braces[:robot.p]):
        if not b.fn_desired_N > 0:
            raise ScenarioError(
                f"braces[{k}].fn_desired_N: must be > 0 N, got {b.fn_desired_N:g}: the brace "
                "force pushes on the surface (f_n >= 0), so asking for <= 0 N lifts it off")


def initial_point_warnings(sc: Scenario, robot: RobotModel, geometry: Geometry,
                           q0: np.ndarray, tol_m: float = 1e-6) -> list[str]:
    """With ``initial_q_rad`` given, the ``braces.N.initial_m`` and ``hand.initial_m`` that
    disagree with it (by more than ``tol_m`` [m]): one line each, saying that the run starts
    at ``initial_q_rad`` (these fields place the arm only when the inverse kinematics does)."""
    if not sc.initial_q_rad:
        return []
    q = robot.q_of(q0)
    fields = [(f"braces[{k}].initial_m", b.initial_m, fid, f"brace point "
               f"'{robot.brace_specs[k].label}'")
              for k, (b, fid) in enumerate(zip(sc.braces, robot.brace_fids, strict=False))
              if b.initial_m is not None]
    fields.append(("hand.initial_m", sc.hand.initial_m, robot.hand_fid, "the hand"))
    out = []
    for name, given, fid, what in fields:
        at = robot.frame_position(q, fid)
        try:
            off = float(np.linalg.norm(geometry.world_point(given, name, fid) - at))
        except ScenarioError as exc:
            out.append(f"{name} is not used: the run starts at initial_q_rad ({exc})")
            continue
        if off > tol_m:
            out.append(f"{name} {list(given)} is {off:.4g} m from {what} at initial_q_rad "
                       f"({geometry.shown(at)}); the run starts at initial_q_rad (give "
                       "initial_q_rad = [] to place the arm by inverse kinematics instead)")
    return out


def per_joint(given: Any, n: int, field: str, allowed: str, ok: Any) -> np.ndarray:
    """A number or n numbers as (n,), each passing ``ok``; else one error naming ``field``."""
    arr = np.asarray(given, dtype=float)
    arr = np.full(n, float(arr)) if arr.ndim == 0 else arr
    if arr.shape != (n,) or not np.all(ok(arr)):
        raise ScenarioError(f"{field}: need a number or {n} numbers {allowed}, got {given}")
    return arr


def voltage_limit(sc: Scenario, n: int) -> np.ndarray:
    """|v| limit (n,) [V] of the drives: ``motor.voltage_limit_V``, inf where none."""
    given = sc.motor.voltage_limit_V
    if given is None:
        return np.full(n, np.inf)
    return per_joint(given, n, "motor.voltage_limit_V", "> 0 V", lambda a: a > 0)


def current_gain(sc: Scenario, n: int) -> np.ndarray:
    """The current loop's gain (n,) [V/A] (0: the voltage law of Eq. 25)."""
    return per_joint(sc.motor.current_loop_gain_V_per_A, n, "motor.current_loop_gain_V_per_A",
                     ">= 0 V/A", lambda a: a >= 0)


def limit_avoidance(sc: Scenario, n: int) -> np.ndarray:
    """K_j (n,) [N·m or N] of the joint-limit avoidance (``limit_avoidance.gain``)."""
    return per_joint(sc.limit_avoidance.gain, n, "limit_avoidance.gain", "> 0 (N·m or N)",
                     lambda a: a > 0)


def check_online(sc: Scenario, robot: RobotModel) -> None:
    """An online brace needs a brace map or targets per payload to follow."""
    for k, b in enumerate(sc.braces[:robot.p]):
        if b.placement == "online" and not (b.map or b.online_targets):
            raise ScenarioError(f"braces[{k}].placement: 'online' needs braces[{k}].map "
                                f"(an optimal-brace map file) or braces[{k}].online_targets")


def check_surfaces(robot: RobotModel, task: Task) -> None:
    """Refuse brace surfaces that a brace point can never lie on (or never move along).

    A planar arm moves its points in its plane only, so a normal perpendicular to that
    plane leaves C(q) of Eq. 2 constant (dC/dq = 0). And a plane farther from the first
    joint than the links up to the brace point reach cannot be touched at all.
    """
    plane = task.plane
    pin.forwardKinematics(robot.model, robot.data, pin.neutral(robot.model))
    origin = robot.data.oMi[1].translation.copy()
    for k, fid in enumerate(robot.brace_fids):
        surf = task.surfaces[k]
        label = robot.brace_specs[k].label
        if plane is not None and abs(abs(float(surf.unit_normal @ plane.axis)) - 1) < 1e-9:
            h, w = plane.axis_names
            raise SingularBrace(
                f"braces[{k}].normal: {list(surf.normal)} is perpendicular to the arm's "
                f"{h}-{w} plane of motion; no joint moves brace point '{label}' along it")
        dist = abs(surf.residual(origin)) / float(np.linalg.norm(surf.n))
        reach = chain_reach(robot, None, fid)
        if dist > reach + 1e-9:
            raise UnreachableError(
                f"braces[{k}]: brace point '{label}' cannot be on its surface n·r = d: the "
                f"plane is {dist:.3f} m from the first joint, the point reaches "
                f"{reach:.3f} m at most")


def check_initial_brace(robot: RobotModel, task: Task, q0: np.ndarray) -> None:
    """At theta(0) = ``q0`` [rad] every brace point is on its surface, some joint moves it
    along the surface normal, and the constraints are independent (rank p of dC/dq)."""
    q = robot.q_of(q0)
    pin.computeJointJacobians(robot.model, robot.data, q)
    pin.updateFramePlacements(robot.model, robot.data)
    rows = []
    for k, fid in enumerate(robot.brace_fids):
        surf = task.surfaces[k]
        off = surf.residual(robot.data.oMf[fid].translation) / np.linalg.norm(surf.n)
        if abs(off) > 1e-6:
            raise UnreachableError(
                f"braces[{k}]: the brace point is {off:+.4g} m off its surface at t = 0")
        Cq = surf.unit_normal @ pin.getFrameJacobian(robot.model, robot.data, fid, LWA)[:3]
        if np.linalg.norm(Cq) < 1e-9:
            raise SingularBrace(
                f"braces[{k}]: at the initial pose no joint moves brace point "
                f"'{robot.brace_specs[k].label}' along its surface normal")
        rows.append(Cq)
    if robot.p > 1 and np.linalg.matrix_rank(np.array(rows), tol=1e-9) < robot.p:
        raise SingularBrace(
            "braces: at the initial pose the brace constraints are dependent "
            "(dC/dq has rank < p); their forces cannot be set one by one")


def _ancestors(model: pin.Model, joint: int) -> list[int]:
    out = []
    while joint > 0:
        out.append(int(joint))
        joint = model.parents[joint]
    return out


def check_reach(robot: RobotModel, task: Task, geometry: Geometry, braced: bool) -> None:
    """Refuse a target circle whose far side the hand cannot reach (a path: a point of it),
    from the last brace point on the hand's chain (at its target), or from the first joint of
    a free arm."""
    circle, model = task.target, robot.model
    start_fid, start = None, None
    if braced:
        hand_chain = set(_ancestors(model, model.frames[robot.hand_fid].parentJoint))
        best = -1
        for k, fid in enumerate(robot.brace_fids):
            j = model.frames[fid].parentJoint
            target = task.brace_targets[k]
            if j in hand_chain and j > best and np.all(np.isfinite(target)):
                best, start_fid, start = j, fid, target
    if start is None:
        data = model.createData()
        pin.forwardKinematics(model, data, pin.neutral(model))
        start = data.oMi[1].translation.copy()
        where = "the first joint"
    else:
        assert start_fid is not None
        label = robot.brace_specs[robot.brace_fids.index(start_fid)].label
        where = f"brace point '{label}' at {geometry.shown(start)}"
    reach = chain_reach(robot, start_fid, robot.hand_fid)
    points = circle.points()
    dist = np.linalg.norm(points - start, axis=1)
    far = float(np.max(dist))
    if far > reach + 1e-9 and isinstance(circle, CircleTarget):
        raise UnreachableError(
            f"target: the circle (radius {circle.radius_m:g} m) is out of reach: its far "
            f"side is {far:.3f} m from {where}, the links to the hand reach {reach:.3f} m")
    if far > reach + 1e-9:
        worst = geometry.shown(points[int(np.argmax(dist))])
        raise UnreachableError(
            f"target: the path is out of reach: its point {worst} is {far:.3f} m from "
            f"{where}, the links to the hand reach {reach:.3f} m")
