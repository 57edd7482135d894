"""One point of a study, evaluated: the one evaluator of the sweep, the optimiser and the brace
map, with the one status type every point gets.

A point is a scenario with overrides (the sweep's (y_d2, centre, payload) as
:meth:`bracing.sweep.SweepPoint.overrides`, an optimiser's values as ``KEY=VALUE``). Its
evaluation goes through four steps, each of which may end it with a :class:`Status` and a
one-line reason:

1. **build**: the scenario loaded with the overrides and the run set up
   (:class:`bracing.simulation.Simulation` on a robot parsed once per process). A
   ``BracingError`` (the scenario refuses the point, no initial pose, a singular brace, the
   circle out of reach) is :attr:`Status.UNREACHABLE` (:func:`status_of_build_error`).
2. **pre-run check**: rules a study asks of the arm before running it. Today one, the paper's
   "flat" rule (Sec. 4.6: links 1-2 must not lie flat on the floor), asked where
   :func:`flat_rule_applies` says it holds: :attr:`Status.FLAT`.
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
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from bracing.engines import check_engine
from bracing.errors import BracingError
from bracing.ik import chain_reach
from bracing.scenario import Scenario, load_scenario
from bracing.simulation import Simulation
from bracing.stages.robot import parsed_robot

if TYPE_CHECKING:
    from bracing.result import SimulationResult
    from bracing.stages.setup import RunSetup


class Status(enum.StrEnum):
    """What became of a point of a study (its value is what rows and JSON hold)."""

    OK = "ok"                          #: ran to the end
    UNREACHABLE = "unreachable"        #: refused at build (see :func:`status_of_build_error`)
    FLAT = "flat"                      #: links 1-2 would lie flat on the floor (Sec. 4.6)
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
    """The status of a point whose scenario or run could not be built: today
    :attr:`Status.UNREACHABLE` for every ``BracingError`` (the message says which field). The
    one place to tell a configuration error (a missing robot file, an unknown frame) from a
    geometry the point cannot reach, so that a study reports the first real reason."""
    return Status.UNREACHABLE


def flat_rule_applies(setup: RunSetup) -> bool:
    """Whether the paper's "flat" rule is asked of this run: a braced point of a planar study
    (its target centre in 2-D, as the paper's sweep places it) with a first brace point.

    The rule is the paper's arm's (links 1-2 on the floor up to the elbow); an arm whose
    geometry makes it false (another surface, a brace point not on link 2, prismatic travel)
    should answer False here, from its geometry rather than from the scenario's coordinates.
    """
    return len(setup.scenario.target.center_m) == 2 and bool(setup.robot.brace_fids)


def pre_run_status(setup: RunSetup) -> tuple[str, str]:
    """Why a built point cannot run, before running it: ``("flat", why)`` when links 1-2 lie
    flat on the floor (the elbow at the full reach of the links from the first joint), else
    ``("", "")``. (A circle out of reach of the links between the brace and the hand is
    refused when the run is built, as ``UnreachableError``.)"""
    robot = setup.robot
    if not robot.brace_fids:
        return "", ""
    elbow = robot.frame_position(robot.q_of(setup.q0), robot.brace_fids[0])
    pin.forwardKinematics(robot.model, robot.data, pin.neutral(robot.model))
    base = robot.data.oMi[1].translation.copy()
    base_reach = chain_reach(robot, None, robot.brace_fids[0])
    if np.linalg.norm(elbow - base) >= base_reach - 1e-9:
        return Status.FLAT.value, (
            f"links 1-2 lie flat on the floor: the elbow at {setup.geometry.shown(elbow)} m "
            f"is at their full reach {base_reach:.3f} m (link 1 would rest on the floor)")
    return "", ""


def build(scenario: str | Scenario, overrides: Sequence[str] = ()) -> Simulation | PointOutcome:
    """Step 1: the run of a point on the robot parsed once per process, or the outcome of a
    point that cannot be built."""
    try:
        sc = (load_scenario(scenario, list(overrides)) if isinstance(scenario, str)
              else scenario.with_overrides(list(overrides)))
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
    return classify(built.run(engine=engine))
