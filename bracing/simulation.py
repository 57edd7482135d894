"""A scenario made concrete and run: :class:`Simulation` composes the stages of one run
(:mod:`bracing.stages`: the robot, the feasibility checks, the initial pose, the placement
tables, the :class:`bracing.problem.Problem`, the result and its limit policy); an engine
solves the problem (:mod:`bracing.engines`) in between.

The state integrated is (q, dq, i) plus running integrals of the power terms: electrical input
v_j i_j per joint (Eq. 29), resistive loss R i^2, viscous loss (D + D_m) dq^2, sliding-friction
loss and the work of the normal force (non-zero only through the constraint stabilisation). They
make the energies of Eq. 29-30, 34-35 exact integrals along the solution and let the tests close
the power balance.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from bracing import engines
from bracing.dynamics import CoupledDynamics
from bracing.errors import BracingWarning
from bracing.model import ParsedRobot, RobotModel
from bracing.problem import Problem
from bracing.result import SimulationResult
from bracing.scenario import Scenario
from bracing.stages.assemble import assemble_problem
from bracing.stages.outcome import build_result
from bracing.stages.robot import cached_robot, robot_key
from bracing.stages.setup import RunSetup, build_setup
from bracing.stages.tables import warn_placement

if TYPE_CHECKING:
    from bracing.constraint import BraceConstraint
    from bracing.motor import DriveParameters
    from bracing.task import Geometry, Task

__all__ = ["Simulation", "cached_robot", "simulate"]


class Simulation:
    """A scenario made concrete: robot, drives, task and initial state, checked at the door.

    Args:
        scenario: the validated scenario.
        robot: an already loaded robot (or its parse) of the same robot fields (URDF, hand
            and brace points) whose parse to reuse; the run derives its own model from it (its
            payload and armature are values of the run, the given robot is left as it is).

    Raises:
        BracingError: with a one-line message naming the field, when the scenario cannot run
            (an unknown frame, a brace surface no point can touch, the circle out of reach, no
            initial pose, a singular brace, ...).
    """

    def __init__(self, scenario: Scenario, robot: RobotModel | ParsedRobot | None = None
                 ) -> None:
        #: the checked run, the input of every later stage
        self.setup: RunSetup = build_setup(scenario, robot)

    # ------------------------------------------------------------------ the checked run
    @property
    def scenario(self) -> Scenario:
        return self.setup.scenario

    @property
    def robot(self) -> RobotModel:
        """The run's own robot (payload at t = 0, motor armature J_m)."""
        return self.setup.robot

    @property
    def drive(self) -> DriveParameters:
        return self.setup.drive

    @property
    def braced(self) -> bool:
        return self.setup.braced

    @property
    def task(self) -> Task:
        return self.setup.task

    @property
    def geometry(self) -> Geometry:
        return self.setup.geometry

    @property
    def full_constraint(self) -> BraceConstraint:
        """Every brace point on its surface (Eq. 2-19)."""
        return self.setup.constraint

    @property
    def voltage_limit(self) -> np.ndarray:
        """|v| limit (n,) [V] (inf where none)."""
        return self.setup.voltage_limit

    @property
    def warnings(self) -> tuple[str, ...]:
        """What this run accepts but does not use, one line each
        (:func:`bracing.stages.checks.initial_point_warnings`)."""
        return self.setup.warnings

    @property
    def q0(self) -> np.ndarray:
        """theta(0) (n,) [rad or m]."""
        return self.setup.q0

    @property
    def plane_rows(self) -> tuple[int, int] | None:
        """World rows of the arm's plane when it is spanned by two world axes, else None."""
        plane = self.task.plane
        return None if plane is None else plane.world_rows

    @property
    def hand_axes(self) -> tuple[int, ...]:
        return self.task.hand_axes

    @property
    def target(self) -> Any:
        """The hand target: the circle of Eq. 26-27 or a path (``target.kind``)."""
        return self.task.target

    @property
    def surfaces(self) -> tuple[Any, ...]:
        return self.task.surfaces

    # -------------------------------------------------------------------------- the run
    def problem(self) -> Problem:
        """The numeric problem of this run (see :mod:`bracing.problem`)."""
        return assemble_problem(self.setup)

    def run(self, progress: Callable[[float], None] | None = None,
            engine: str | None = None) -> SimulationResult:
        """Integrate from 0 to ``duration_s`` with ``engine`` (``native`` or ``python``, see
        :mod:`bracing.engines`); ``progress(t)`` may be called as it goes.

        The contact is unilateral: a brace point whose force f_n would fall below 0 N lifts off,
        a lifted point touches down with a plastic impact (the rules and the event location are
        in :mod:`bracing.problem`). Joint and actuator limits are checked on the samples
        (:mod:`bracing.limits`, :mod:`bracing.stages.outcome`).
        """
        samples = engines.run(self.problem(), engine, progress)
        warn_placement(self.setup, samples.payload_est_kg if self.scenario.estimator.enabled
                       else samples.payload_kg)   # an online brace beyond its map's payloads
        return build_result(self.setup, samples)

    # --------------------------------------------------------------- readable model API
    def dynamics(self, points: tuple[int, ...]) -> CoupledDynamics:
        """Eq. 20-22 on this robot (its payload at t = 0) with the brace points ``points``."""
        num = self.scenario.numerics
        cons = self.full_constraint.subset(list(points)) if points else None
        return CoupledDynamics(self.robot, self.drive, cons, num.baumgarte_alpha,
                               num.baumgarte_beta, num.painleve_ratio)

    def terms_at(self, q: np.ndarray, dq: np.ndarray) -> Any:
        """Model terms at joint angles q [rad] and rates dq [rad/s], with every brace point in
        contact when braced."""
        points = tuple(range(self.robot.p)) if self.braced else ()
        return self.dynamics(points).terms(self.robot.q_of(q), dq)

    def closed_loop(self) -> Any:
        """The Python engine's closed loop of this run (for tests and notebooks)."""
        from bracing.engines.python import ClosedLoop

        return ClosedLoop(self.problem())

    def with_scenario(self, **changes: Any) -> Simulation:
        """A simulation of this scenario with some fields replaced, reusing this run's parsed
        robot when the robot fields (:func:`bracing.stages.robot.robot_key`) are unchanged."""
        sc = dataclasses.replace(self.scenario, **changes)
        same = robot_key(sc) == robot_key(self.scenario)
        return Simulation(sc, robot=self.robot if same else None)


def simulate(scenario: Scenario, progress: Callable[[float], None] | None = None,
             engine: str | None = None) -> SimulationResult:
    """Build and run a scenario (see :class:`Simulation`): ``bracing.simulate(sc)``.

    Args:
        scenario: the scenario (``bracing.load_scenario``).
        progress: called with the simulated time t [s] as the run goes, or None.
        engine: ``native`` (the C++ core, the default) or ``python`` (the reference).
    """
    sim = Simulation(scenario)
    for line in sim.warnings:
        warnings.warn(line, BracingWarning, stacklevel=2)
    return sim.run(progress, engine)
