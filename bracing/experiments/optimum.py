"""Bracing-position optimisation, Fig. 14-22 (Sec. 4.6): E*(T) of Eq. 34-35 over the brace
position y_d2 = y_2(0), the circle centres A, B, C (Eq. 36) and the payload M.

A point that cannot run is kept with its reason: the circle out of reach of links 3-4 from the
elbow, links 1-2 lying flat on the floor (y_d2 at their full reach), a Painlevé stop, a lift-off
or a diverging run.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from bracing import paper
from bracing.errors import BracingError, InvalidParameter, SingularBrace, UnreachableError
from bracing.ik import chain_reach
from bracing.metrics import energy_between, hand_error
from bracing.scenario import load_scenario
from bracing.simulation import Simulation, cached_robot
from bracing.sweep.errors import SweepError

if TYPE_CHECKING:
    from bracing.sweep import SweepPoint

#: result fields of :func:`evaluate_point`
FIELDS = ("E_star_J", "E_total_J", "rms_hand_error_m", "mean_fn_N", "wall_time_s")
#: centres of Eq. 36 and what the paper reports of Sec. 4.6 (:mod:`bracing.paper`)
CENTERS, PAPER = paper.CENTERS, paper.OPTIMUM


def point_overrides(point: SweepPoint) -> list[str]:
    """The scenario overrides that make a sweep point."""
    y, (yc, zc), m = point.yd2_m, point.center_m, point.payload_kg
    return [f"braces.0.initial_m=[{y},0.0]", f"braces.0.target_m=[{y},0.0]",
            f"target.center_m=[{yc},{zc}]", f"hand.initial_m=[{yc},{zc}]", f"payload_kg={m}"]


def pre_run_status(sim: Simulation) -> tuple[str, str]:
    """Why a built sweep point cannot run, before running it: ``("flat", why)`` when links 1-2
    lie flat on the floor, else ``("", "")``. (A circle out of reach of the links between the
    brace and the hand is refused when the simulation is built, as ``UnreachableError``.)"""
    import pinocchio as pin

    robot = sim.robot
    if not robot.brace_fids:
        return "", ""
    elbow = robot.frame_position(robot.q_of(sim.q0), robot.brace_fids[0])
    pin.forwardKinematics(robot.model, robot.data, pin.neutral(robot.model))
    base = robot.data.oMi[1].translation.copy()
    base_reach = chain_reach(robot, None, robot.brace_fids[0])
    if np.linalg.norm(elbow - base) >= base_reach - 1e-9:
        return "flat", (f"links 1-2 lie flat on the floor: the elbow at "
                        f"{sim.geometry.shown(elbow)} m is at their full reach "
                        f"{base_reach:.3f} m (link 1 would rest on the floor)")
    return "", ""


def _check_engine(engine: str) -> None:
    from bracing.engines import ENGINES

    if engine not in ENGINES:
        raise InvalidParameter(
            f"engine: must be one of {', '.join(ENGINES)}, got {engine!r}")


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
    _check_engine(engine)
    base = load_scenario(scenario, list(overrides))
    if not base.braces:
        raise SweepError(
            f"sweep: scenario {base.name} has no brace; the sweep varies the position y_d2 of "
            f"braces.0 along the floor of a planar arm, so it needs one (or use `bracing "
            f"optimize SCENARIO --vary KEY=LO:HI`, which varies any scenario field)")
    try:
        sim = Simulation(load_scenario(scenario, [*point_overrides(point), *overrides]))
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


def evaluate_point(point: SweepPoint, scenario: str = "fig16_base",
                   overrides: tuple[str, ...] = (), engine: str = "native") -> dict[str, Any]:
    """Simulate one sweep point and return E*(T) and friends, or a status with the reason.

    Args:
        point: brace position y_d2 [m], circle centre (y_c, z_c) [m], payload M [kg].
        scenario: the scenario every point starts from.
        overrides: ``KEY=VALUE`` overrides applied after the point's own.
        engine: ``"native"`` or ``"python"`` (see :mod:`bracing.engines`).
    """
    _check_engine(engine)
    empty: dict[str, Any] = dict.fromkeys(FIELDS)
    try:
        sc = load_scenario(scenario, [*point_overrides(point), *overrides])
        sim = Simulation(sc, robot=cached_robot(sc))
    except BracingError as exc:
        return {**empty, "status": "unreachable", "reason": str(exc)}
    status, reason = pre_run_status(sim)
    if status:
        return {**empty, "status": status, "reason": reason}
    res = sim.run(engine=engine)
    if res.stop_reason:
        return {**empty, "status": res.stop_reason, "reason": res.stop_message,
                "wall_time_s": res.wall_time_s}
    e = hand_error(res)
    return {
        "E_star_J": energy_between(res, sc.numerics.energy_start_s),
        "E_total_J": float(res.energy_in[-1].sum()),
        "rms_hand_error_m": float(np.sqrt(np.mean(e * e))),
        "mean_fn_N": float(np.mean(res.fn[:, 0])),
        "wall_time_s": res.wall_time_s,
        "status": "ok", "reason": "",
    }
