"""The one point evaluator of every study (bracing/evaluate.py): its status type, its four steps
(build, pre-run check, run, classify), and the sweep's and the optimiser's rows read from the
same evaluation. Runs are short (1-4 s of simulated time)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import LINK_L

from bracing import limits
from bracing.errors import InvalidParameter
from bracing.evaluate import (
    PointOutcome,
    Status,
    build,
    evaluate,
    flat_rule_applies,
    pre_run_status,
)
from bracing.experiments.optimum import evaluate_point, sweep_row
from bracing.optimize.evaluate import EvalPoint
from bracing.optimize.evaluate import evaluate as optimizer_evaluate
from bracing.scenario import load_scenario
from bracing.sweep import SweepPoint

SHORT = ("duration_s=4",)


def test_status_holds_every_stop_reason_of_the_engines_and_of_the_limits() -> None:
    stops = {"painleve", "lift_off", "diverged", *limits.KINDS}   # bracing.problem, limits
    assert stops <= {s.value for s in Status}
    assert [s for s in Status if s.feasible] == [Status.OK]


@pytest.mark.parametrize(("point", "status"), [
    (SweepPoint(0.4, (0.8, 0.5), 0.0), "ok"),
    (SweepPoint(1.0, (0.8, 0.5), 0.0), "flat"),          # y_d2 = l1 + l2: links 1-2 on the floor
    (SweepPoint(0.2, (1.0, 0.5), 0.0), "unreachable"),   # the circle beyond links 3-4
])
def test_the_sweep_and_the_optimiser_read_one_evaluation(point: SweepPoint, status: str) -> None:
    row = evaluate_point(point, "fig16_base", SHORT)
    opt = optimizer_evaluate(EvalPoint("k", (*point.overrides(), *SHORT)), "fig16_base")
    assert row["status"] == opt["status"] == status
    assert type(row["status"]) is str and type(opt["status"]) is str   # plain data in rows
    if status == "ok":
        assert row["reason"] == opt["reason"] == ""
        assert row["E_star_J"] == opt["summary"]["energy_after_3s_J"] > 0
        assert row["rms_hand_error_m"] == opt["summary"]["rms_hand_error_m"]
    else:
        assert row["reason"] == opt["reason"] != ""
        assert row["E_star_J"] is None and opt["summary"] == {}


def test_the_flat_rule_is_the_paper_geometry_and_is_asked_only_where_it_applies() -> None:
    flat = build("fig16_base", SweepPoint(1.0, (0.8, 0.5), 0.0).overrides())
    assert not isinstance(flat, PointOutcome)
    assert flat_rule_applies(flat.setup)
    status, reason = pre_run_status(flat.setup)
    assert status == Status.FLAT and "full reach 1.000 m" in reason
    # the paper's geometry, typed from Sec. 4.1: the elbow l1 + l2 from joint 1, on the floor
    robot = flat.robot
    elbow = robot.frame_position(robot.q_of(flat.q0), robot.brace_fids[0])
    np.testing.assert_allclose(np.linalg.norm(elbow), 2 * LINK_L, atol=1e-9)
    assert abs(elbow[2]) < 1e-9
    # a spatial study (3-D target) is never asked the planar arm's rule
    ur5 = build("ur5_table_braced", ["duration_s=1"])
    assert not isinstance(ur5, PointOutcome)
    assert not flat_rule_applies(ur5.setup)


def test_a_run_stopped_at_a_limit_takes_the_limit_as_its_status() -> None:
    out = evaluate("fig4_braced", ["duration_s=2", 'limits="stop"', "motor.voltage_limit_V=5"])
    assert out.status is Status.VOLTAGE_LIMIT
    assert out.result is not None and out.result.stop_reason == "voltage_limit"
    assert out.reason == out.result.stop_message and "voltage" in out.reason
    row = sweep_row(out)
    assert row["status"] == "voltage_limit" and row["E_star_J"] is None
    assert row["wall_time_s"] == out.wall_time_s > 0


def test_a_point_that_cannot_be_built_keeps_its_message() -> None:
    out = evaluate("fig16_base", ['robot="no_such_arm.urdf"'])
    assert out.status is Status.BAD_INPUT and out.result is None   # the input, not the geometry
    assert "no_such_arm.urdf" in out.reason
    with pytest.raises(InvalidParameter, match="--engine: must be one of native, python"):
        evaluate("fig16_base", [], engine="cuda")


def test_a_point_that_moves_an_initial_position_is_placed_by_the_inverse_kinematics() -> None:
    """A scenario written at a pose (``initial_q_rad`` fixed, as ``bracing pose --write`` does)
    and a study point that moves the brace's initial position: the point starts where it says,
    not at the written pose (the moved position would otherwise be ignored, with a warning no
    study shows). The brace point's position at t = 0 is checked against the chain's own
    trigonometry (y = -L (sin q1 + sin(q1 + q2)), z = L (cos q1 + cos(q1 + q2)))."""
    from bracing.evaluate import point_overrides
    from bracing.simulation import Simulation

    base = load_scenario("fig4_braced", ["duration_s=0.2"])
    q0 = Simulation(base).q0
    fixed = base.with_overrides([f"initial_q_rad={list(map(float, q0))}"])
    moved = ["braces.0.initial_m.0=0.5", "braces.0.target_m.0=0.5"]
    assert point_overrides(moved) == [*moved, "initial_q_rad=[]"]
    assert point_overrides([*moved, "initial_q_rad=[0,1,2,3]"])[-1] == "initial_q_rad=[0,1,2,3]"
    assert point_overrides(["payload_kg=0.2"]) == ["payload_kg=0.2"]
    sim = build(fixed, moved)
    assert isinstance(sim, Simulation)
    q1, q2 = sim.q0[0], sim.q0[1]
    y = -LINK_L * (np.sin(q1) + np.sin(q1 + q2))
    z = LINK_L * (np.cos(q1) + np.cos(q1 + q2))
    assert abs(y - 0.5) < 1e-9 and abs(z) < 1e-9
    assert abs(-LINK_L * (np.sin(q0[0]) + np.sin(q0[0] + q0[1])) - 0.4) < 1e-9   # the pose's 0.4
