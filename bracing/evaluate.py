"""One point of a study, evaluated: the one evaluator of the sweep, the optimiser and the brace
map, with the one status type every point gets.

A point is a scenario with overrides (the sweep's (y_d2, centre, payload) as
:meth:`bracing.sweep.SweepPoint.overrides`, an optimiser's values as ``KEY=VALUE``). Its
evaluation goes through four steps, each of which may end it with a :class:`Status` and a
one-line reason:

1. **build**: the scenario loaded with the overrides and the run set up
   (:class:`bracing.simulation.Simulation` on a robot parsed once per process). A
   ``BracingError`` ends it with the status of its class (:func:`status_of_build_error`):
   :attr:`Status.UNREACHABLE` (no initial pose, the circle or a surface out of reach),
   :attr:`Status.SINGULAR` (no joint moves a brace point along its normal, or dependent
   braces), :attr:`Status.BAD_INPUT` (every other: a robot file that does not exist, an
   unknown frame, a field the scenario refuses), each with its message.
2. **pre-run check**: rules a study asks of the arm before running it. Today one, the paper's
   "flat" rule (Sec. 4.6: links 1-2 must not lie flat on the floor), generalised to any arm:
   the chain of links from the first joint to a brace point must not lie on the brace's
   surface (:func:`pre_run_status`), asked where the arm's geometry allows it
   (:func:`flat_rule_applies`): :attr:`Status.FLAT`.
3. **run**: the engine.
4. **classify**: a run that stopped early has its stop reason as status (``painleve``,
   ``lift_off``, ``diverged``, or a limit type with ``limits = "stop"``); a complete run is
   :attr:`Status.OK`.

The callers turn the :class:`PointOutcome` into their rows: the sweep's fields
(:func:`bracing.experiments.optimum.evaluate_point`), the optimiser's numeric summary
(:func:`bracing.optimize.evaluate.evaluate`).
"""

from __future__ import annotations

import enum
import itertools
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from bracing.engines import check_engine
from bracing.errors import BracingError, SingularBrace, UnreachableError
from bracing.ik import chain_reach
from bracing.scenario import Scenario, load_scenario
from bracing.simulation import Simulation
from bracing.stages.robot import parsed_robot

if TYPE_CHECKING:
    from bracing.model import RobotModel
    from bracing.result import SimulationResult
    from bracing.stages.setup import RunSetup


class Status(enum.StrEnum):
    """What became of a point of a study (its value is what rows and JSON hold)."""

    OK = "ok"                          #: ran to the end
    UNREACHABLE = "unreachable"        #: no initial pose, the circle or a surface out of reach
    SINGULAR = "singular"              #: no joint moves a brace point along its normal
    BAD_INPUT = "bad_input"            #: the scenario, robot or a frame refuses the point
    FLAT = "flat"                      #: links up to a brace point lie flat on its surface
    PAINLEVE = "painleve"              #: stopped: the brace force is not determined
    LIFT_OFF = "lift_off"              #: stopped: a brace lifted off (lift_off = "stop")
    DIVERGED = "diverged"              #: stopped: the integration diverged
    JOINT_LIMIT = "joint_limit"        #: stopped at a limit (limits = "stop"), per kind
    VELOCITY_LIMIT = "velocity_limit"
    EFFORT_LIMIT = "effort_limit"
    VOLTAGE_LIMIT = "voltage_limit"
    NO_VALUE = "no_value"              #: ran, but the objective has no value (the optimiser)
    ERROR = "error"                    #: the point function raised, or its worker died

    @property
    def feasible(self) -> bool:
        """Whether the point ran to the end."""
        return self is Status.OK


@dataclass(frozen=True)
class PointOutcome:
    """The outcome of one point.

    Attributes:
        status: what became of it.
        reason: one line, empty for :attr:`Status.OK`.
        result: the run, when it ran (complete, or stopped early); else None.
    """

    status: Status
    reason: str = ""
    result: SimulationResult | None = None

    @property
    def wall_time_s(self) -> float | None:
        """Seconds the engine spent on the run [s], None when it did not run."""
        return None if self.result is None else self.result.wall_time_s


def status_of_build_error(exc: BracingError) -> Status:
    """The status of a point whose scenario or run could not be built, by the error's class:
    an ``UnreachableError`` (no initial pose, the circle or a surface beyond the links' reach)
    is :attr:`Status.UNREACHABLE`, a ``SingularBrace`` :attr:`Status.SINGULAR`, and every
    other ``BracingError`` (a robot file that does not exist, a URDF that does not parse, an
    unknown frame, a field the scenario refuses, a map file) :attr:`Status.BAD_INPUT`: a
    study then reports the configuration's own message, not a geometry it never reached."""
    if isinstance(exc, UnreachableError):
        return Status.UNREACHABLE
    if isinstance(exc, SingularBrace):
        return Status.SINGULAR
    return Status.BAD_INPUT


#: how near a brace's surface [m] the fixed start of the brace point's chain must lie for the
#: chain to be able to lie on the surface
ON_SURFACE_M = 1e-9
#: how much shorter [m] than the summed lengths of its links a chain may span and still count
#: as straight (the paper's y_d2 = l1 + l2 = 1.0 m is 1e-13 m short after the initial-pose IK,
#: joint 2 2e-7 m above the floor; y_d2 = 0.999 m is 1 mm short, joint 2 22 mm up)
STRAIGHT_M = 1e-9


@dataclass(frozen=True)
class BraceChain:
    """The chain of links from the first joint to brace point k, as the flat rule reads it.

    Attributes:
        k: the brace point's index.
        joints: Pinocchio joint ids from the root to the brace point's parent joint.
        start: the chain's fixed start (3,) [m]: the origin of its first joint in the world
            (where a revolute first joint turns; where a slide at the root starts at q = 0).
    """

    k: int
    joints: tuple[int, ...]
    start: np.ndarray

    def points(self, robot: RobotModel, q: np.ndarray) -> list[np.ndarray]:
        """The chain's start, its joint origins and the brace point at ``q`` (world, [m]): the
        polyline whose straight segments are the links."""
        pin.framesForwardKinematics(robot.model, robot.data, q)
        return [self.start, *(robot.data.oMi[j].translation.copy() for j in self.joints),
                robot.data.oMf[robot.brace_fids[self.k]].translation.copy()]


def brace_chain(robot: RobotModel, k: int) -> BraceChain:
    """The chain of brace point k (see :class:`BraceChain`)."""
    model = robot.model
    j = model.frames[robot.brace_fids[k]].parentJoint
    joints: list[int] = []
    while j > 0:
        joints.append(int(j))
        j = model.parents[j]
    joints.reverse()
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    if not joints:   # a point on the fixed base: a chain of no links
        return BraceChain(k, (), data.oMf[robot.brace_fids[k]].translation.copy())
    first = joints[0]
    start = (data.oMi[model.parents[first]] * model.jointPlacements[first]).translation.copy()
    return BraceChain(k, tuple(joints), start)


def flat_braces(setup: RunSetup) -> list[int]:
    """The brace points whose chain can lie on their surface: those whose chain's fixed start
    (:class:`BraceChain`) is on the brace's plane. A chain that starts off the plane (an arm on
    a pedestal or a wall, a table above the shoulder) touches it at the brace point alone in
    every pose, so the rule is never asked of it."""
    out = []
    for k in range(setup.robot.p):
        surf, chain = setup.task.surfaces[k], brace_chain(setup.robot, k)
        if chain.joints and abs(surf.residual(chain.start)) / float(np.linalg.norm(surf.n)) \
                <= ON_SURFACE_M:
            out.append(k)
    return out


def flat_rule_applies(setup: RunSetup) -> bool:
    """Whether the "flat" rule is asked of this run: some brace point's chain starts on the
    brace's surface (:func:`flat_braces`), derived from the arm's kinematics and the surface,
    for a planar or a spatial arm alike. The paper's arm (joint 1 on the floor it braces on)
    is asked it; an arm on a pedestal, or the UR5 bracing on a table above its shoulder, is
    not."""
    return bool(flat_braces(setup))


def pre_run_status(setup: RunSetup) -> tuple[str, str]:
    """Why a built point cannot run, before running it: ``("flat", why)`` when the links from
    the first joint to a brace point lie flat on its surface, else ``("", "")``.

    The rule, from the kinematics: the links are straight segments between the chain's
    points (its start, its joint origins, the brace point; :meth:`BraceChain.points`). When
    the chain starts on the surface (:func:`flat_braces`) and the brace point is on it (every
    built point), the links lie on the surface exactly when the chain is straight: the span
    from start to brace point equals the summed segment lengths at theta(0) (to
    :data:`STRAIGHT_M`). Where the chain's joints are all revolute that is the brace point at
    the chain's full reach, the paper's y_d2 = l1 + l2 (Sec. 4.6); a chain with a slide can lie
    straight at any extension, so its reach (with the slide's travel) is the bound, not the
    rule. (A circle out of reach of the links between the brace and the hand is refused when
    the run is built, as ``UnreachableError``.)"""
    robot, q = setup.robot, setup.robot.q_of(setup.q0)
    for k in flat_braces(setup):
        chain = brace_chain(robot, k)
        pts = chain.points(robot, q)
        span = float(np.linalg.norm(pts[-1] - pts[0]))
        length = float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(pts)))
        if span < length - STRAIGHT_M:
            continue
        label = robot.brace_specs[k].label
        reach = chain_reach(robot, None, robot.brace_fids[k])
        first = str(robot.model.names[chain.joints[0]])
        return Status.FLAT.value, (
            f"the links up to brace point '{label}' lie flat on its surface: the chain from "
            f"joint '{first}' at {setup.geometry.shown(pts[0])} m to the point at "
            f"{setup.geometry.shown(pts[-1])} m is straight, {span:.3f} m long (full reach "
            f"{reach:.3f} m), so link 1 would rest on the surface")
    return "", ""


#: a point's override of an initial brace or hand position (``hand.initial_m``,
#: ``braces.0.initial_m.1``, ...)
_INITIAL_POINT = re.compile(r"^(hand|braces\.\d+)\.initial_m(\.\d+)?$")


def point_overrides(overrides: Sequence[str]) -> list[str]:
    """A point's overrides as the study runs them: a point that moves an initial brace or hand
    position (and does not give ``initial_q_rad`` itself) places the arm by inverse kinematics,
    ``initial_q_rad=[]`` (seeded by ``ik_seed_q_rad``), where a fixed ``initial_q_rad`` of the
    scenario would otherwise start every point at one pose and ignore the moved position
    (docs/assumptions.md, row 58)."""
    items = list(overrides)
    keys = [item.partition("=")[0].strip() for item in items]
    if any(_INITIAL_POINT.match(k) for k in keys) and "initial_q_rad" not in keys:
        items.append("initial_q_rad=[]")
    return items


def build(scenario: str | Scenario, overrides: Sequence[str] = ()) -> Simulation | PointOutcome:
    """Step 1: the run of a point on the robot parsed once per process, or the outcome of a
    point that cannot be built (its overrides as :func:`point_overrides` gives them)."""
    try:
        items = point_overrides(overrides)
        sc = (load_scenario(scenario, items) if isinstance(scenario, str)
              else scenario.with_overrides(items))
        return Simulation(sc, robot=parsed_robot(sc))
    except BracingError as exc:
        return PointOutcome(status_of_build_error(exc), str(exc))


def classify(result: SimulationResult) -> PointOutcome:
    """Step 4: a complete run is OK; one that stopped early has its stop reason as status."""
    if result.stop_reason:
        return PointOutcome(Status(result.stop_reason), result.stop_message, result)
    return PointOutcome(Status.OK, "", result)


def evaluate(scenario: str | Scenario, overrides: Sequence[str] = (),
             engine: str = "native") -> PointOutcome:
    """Evaluate one point: build, pre-run check, run, classify (see the module docstring).

    Args:
        scenario: the scenario every point starts from (a name, a file, or a Scenario).
        overrides: the point's ``KEY=VALUE`` overrides, applied in order.
        engine: ``native`` or ``python`` (:mod:`bracing.engines`).

    Raises:
        InvalidParameter: ``engine`` is not an engine (the same for every point).
    """
    check_engine(engine)
    built = build(scenario, overrides)
    if isinstance(built, PointOutcome):
        return built
    if flat_rule_applies(built.setup):
        status, reason = pre_run_status(built.setup)
        if status:
            return PointOutcome(Status(status), reason)
    try:
        result = built.run(engine=engine)
    except BracingError as exc:   # the problem's last parts (an online brace's map file)
        return PointOutcome(status_of_build_error(exc), str(exc))
    return classify(result)
