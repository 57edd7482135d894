"""Bracing-position optimisation, Fig. 14-22 (Sec. 4.6): E*(T) of Eq. 34-35 over the brace
position y_d2 = y_2(0), the circle centres A, B, C (Eq. 36) and the payload M.

A point that cannot run is kept with its reason: the circle out of reach of links 3-4 from the
elbow, links 1-2 lying flat on the floor (y_d2 at their full reach), a Painlevé stop, a lift-off
or a diverging run. Every point is evaluated by :func:`bracing.evaluate.evaluate`, the
evaluator of every study; this module turns its outcome into the sweep's row
(:func:`evaluate_point`) and computes the initial arms that Fig. 14-15 draws
(:func:`setup_poses`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bracing import paper
from bracing.engines import check_engine
from bracing.errors import BracingError, SingularBrace, UnreachableError
from bracing.evaluate import PointOutcome, Status, build, evaluate, pre_run_status
from bracing.metrics import energy_between, hand_error
from bracing.scenario import Scenario, load_scenario, require_circle
from bracing.simulation import Simulation
from bracing.sweep.errors import SweepError
from bracing.sweep.executors import thread_safe
from bracing.sweep.points import SweepPoint

__all__ = ["CENTERS", "FIELDS", "PAPER", "SetupPose", "SetupPoses", "check_sweep_inputs",
           "evaluate_point", "point_overrides", "pre_run_status", "setup_poses", "sweep_row"]

#: result fields of :func:`evaluate_point`
FIELDS = ("E_star_J", "E_total_J", "rms_hand_error_m", "mean_fn_N", "wall_time_s")
#: centres of Eq. 36 and what the paper reports of Sec. 4.6 (:mod:`bracing.paper`)
CENTERS, PAPER = paper.CENTERS, paper.OPTIMUM


def point_overrides(point: SweepPoint) -> list[str]:
    """The scenario overrides that make a sweep point (:meth:`SweepPoint.overrides`)."""
    return point.overrides()


def check_sweep_inputs(point: SweepPoint, scenario: str = "fig16_base",
                       overrides: tuple[str, ...] = (), engine: str = "native") -> None:
    """Fail once, before a sweep starts, on inputs that would fail every point (not once per
    point): a bad engine, scenario or override, a scenario without a first brace, a spatial
    robot (the sweep varies y_d2 along the floor of a planar arm and 2-D centres (y_c, z_c)),
    or a configuration error of the first point. A point whose own geometry cannot be placed
    (:class:`UnreachableError`, :class:`SingularBrace`) is not refused: its row says so.

    Raises:
        InvalidParameter, ScenarioError, InvalidURDF, InvalidFrame: as their messages say.
        SweepError: the scenario has no brace or a spatial robot.
    """
    check_engine(engine)
    base = load_scenario(scenario, list(overrides))
    require_circle(base, "the sweep")
    if not base.braces:
        raise SweepError(
            f"sweep: scenario {base.name} has no brace; the sweep varies the position y_d2 of "
            f"braces.0 along the floor of a planar arm, so it needs one (or use `bracing "
            f"optimize SCENARIO --vary KEY=LO:HI`, which varies any scenario field)")
    try:
        sim = Simulation(load_scenario(scenario, [*point.overrides(), *overrides]))
    except (UnreachableError, SingularBrace):
        return  # this point's geometry only: its row will give the reason
    except BracingError as exc:
        try:
            spatial = Simulation(base).task.plane is None
        except BracingError:
            spatial = False
        if not spatial:
            raise exc from None
    else:
        spatial = sim.task.plane is None
    if spatial:
        raise SweepError(
            f"sweep: scenario {base.name} has a spatial robot ({base.robot}); the sweep varies "
            f"y_d2 along the floor of a planar arm and 2-D target centres (y_c, z_c), so it "
            f"runs planar arms only; use `bracing optimize SCENARIO --vary KEY=LO:HI`, which "
            f"varies any scenario field")


def sweep_row(outcome: PointOutcome) -> dict[str, Any]:
    """The sweep's row of an evaluated point: E*(T) of Eq. 35 [J], E(T) of Eq. 30 [J], the RMS
    hand error of Eq. 32 [m], the mean brace force [N] and the engine's wall time [s]; empty
    fields and the reason when the point did not run to the end."""
    empty: dict[str, Any] = dict.fromkeys(FIELDS)
    res = outcome.result
    if res is None or outcome.status is not Status.OK:
        row = {**empty, "status": outcome.status.value, "reason": outcome.reason}
        if res is not None:
            row["wall_time_s"] = res.wall_time_s
        return row
    e = hand_error(res)
    return {
        "E_star_J": energy_between(res, res.scenario.numerics.energy_start_s),
        "E_total_J": float(res.energy_in[-1].sum()),
        "rms_hand_error_m": float(np.sqrt(np.mean(e * e))),
        "mean_fn_N": float(np.mean(res.fn[:, 0])),
        "wall_time_s": res.wall_time_s,
        "status": Status.OK.value, "reason": "",
    }


@thread_safe
def evaluate_point(point: SweepPoint, scenario: str = "fig16_base",
                   overrides: tuple[str, ...] = (), engine: str = "native") -> dict[str, Any]:
    """Simulate one sweep point and return E*(T) and friends, or a status with the reason
    (:func:`sweep_row` of :func:`bracing.evaluate.evaluate`).

    Args:
        point: brace position y_d2 [m], circle centre (y_c, z_c) [m], payload M [kg].
        scenario: the scenario every point starts from.
        overrides: ``KEY=VALUE`` overrides applied after the point's own.
        engine: ``"native"`` or ``"python"`` (see :mod:`bracing.engines`).
    """
    return sweep_row(evaluate(scenario, [*point.overrides(), *overrides], engine))


# ------------------------------------------------------------------------- Fig. 14 and 15
@dataclass(frozen=True)
class SetupPose:
    """The initial arm of one sweep point at 0 kg, as Fig. 14-15 draw it.

    Attributes:
        yd2_m: the brace position y_d2 = y_2(0) [m].
        center_m: the circle centre (y_c, z_c) [m].
        scenario: the point's scenario, None when it has no initial pose.
        q0: theta(0) (n,) [rad], None when it has no initial pose.
        status: what the sweep does with it before running: "" (it runs), ``unreachable`` (no
            initial pose, or the circle out of reach) or ``flat``.
    """

    yd2_m: float
    center_m: tuple[float, float]
    scenario: Scenario | None
    q0: np.ndarray | None
    status: str


@dataclass(frozen=True)
class SetupPoses:
    """Fig. 14 (the centres A, B, C with the elbow at ``yd2_m``) and Fig. 15 (the 17 brace
    positions w1..w17 for ``fig15_center``)."""

    yd2_m: float
    fig14: dict[str, SetupPose]
    fig15_center: str
    fig15: tuple[SetupPose, ...]


def setup_pose(yd2_m: float, center_m: tuple[float, float],
               scenario: str = "fig16_base") -> SetupPose:
    """The initial arm of the sweep point (y_d2, centre, 0 kg), by the scenario's inverse
    kinematics, and the status the sweep gives it before running."""
    built = build(scenario, SweepPoint(yd2_m, center_m, 0.0).overrides())
    if isinstance(built, PointOutcome):
        return SetupPose(yd2_m, center_m, None, None, built.status.value)
    return SetupPose(yd2_m, center_m, built.scenario, built.q0,
                     pre_run_status(built.setup)[0])


def setup_poses(yd2_m: float = 0.4, fig15_center: str = "A", scenario: str = "fig16_base",
                positions_m: Sequence[float] = paper.YD2_M) -> SetupPoses:
    """The arms of Fig. 14-15: every centre of Eq. 36 with the elbow at ``yd2_m`` [m], and
    every brace position of ``positions_m`` [m] for the centre ``fig15_center`` (A when it
    names none)."""
    c15 = CENTERS.get(fig15_center, CENTERS["A"])
    return SetupPoses(
        yd2_m, {name: setup_pose(yd2_m, c, scenario) for name, c in CENTERS.items()},
        fig15_center, tuple(setup_pose(y, c15, scenario) for y in positions_m))
