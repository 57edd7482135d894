"""``bracing pose``: the brace and hand points at a joint configuration, and the overrides that
start a scenario there (issue "Trust at first contact": designing a task for a new arm)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bracing.cli import main
from bracing.commands.pose import pose_overrides
from bracing.scenario import load_scenario
from bracing.simulation import Simulation

THETA = [1.2, -1.5, 1.8, -1.0]


def test_the_points_are_the_paper_arms_forward_kinematics(
        capsys: pytest.CaptureFixture[str]) -> None:
    """The paper's arm (0.5 m links in the y-z plane, joints about +x, q = 0 straight up): the
    elbow and the hand by the planar chain's trigonometry, not by the code under test."""
    assert main(["pose", "fig4_braced", "--q", ",".join(map(str, THETA)), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    phi = np.cumsum(THETA)
    points = np.stack([-0.5 * np.cumsum(np.sin(phi)), 0.5 * np.cumsum(np.cos(phi))], axis=1)
    assert np.allclose(out["braces"][0], points[1], atol=1e-8)   # the elbow: end of link 2
    assert np.allclose(out["hand"], points[3], atol=1e-8)


def test_the_overrides_start_the_scenario_at_that_pose() -> None:
    """Near the paper's start (its pose turned a little): the floor through the elbow, the hand
    at the circle's centre, the configuration itself as initial_q_rad; the run holds it."""
    sc = load_scenario("fig4_braced")
    theta = Simulation(sc).q0 + np.array([0.05, -0.05, 0.05, 0.0])
    out = pose_overrides(sc, theta)
    sim = Simulation(sc.with_overrides([*out["overrides"], "duration_s=1"]))
    assert np.allclose(sim.q0, theta, atol=1e-12)
    q = sim.robot.q_of(sim.q0)
    r = sim.robot.frame_position(q, sim.robot.brace_fids[0])
    assert abs(sim.task.surfaces[0].residual(r)) < 1e-9          # the floor through the elbow
    assert np.allclose(sim.robot.frame_position(q, sim.robot.hand_fid),
                       sim.geometry.world_point(out["hand"], "hand"), atol=1e-8)
    res = sim.run()
    assert res.stop_reason is None and np.max(np.abs(res.constraint)) < 1e-9


def test_a_spatial_arm_from_its_pose_runs_braced(capsys: pytest.CaptureFixture[str]) -> None:
    """example-robot-data's xArm7 from the UR5 scenario: pose, then simulate with the
    overrides it prints; the brace holds (residual <= 1e-9 m) with the force asked."""
    flags = ["--robot", "xarm7", "--brace", "link4", "--hand", "link_eef"]
    sets = ["--set", "motor.k=30", "--set", "motor.dm=0.001", "--set", "ik_seed_q_rad=[]"]
    assert main(["pose", "ur5_table_braced", *flags, *sets, "--q", "0,0.6,0,1.9,0,1.2,0",
                 "--json"]) == 0
    overrides = json.loads(capsys.readouterr().out)["overrides"]
    more = [a for o in overrides for a in ("--set", o)]
    assert main(["simulate", "ur5_table_braced", *flags, *sets, *more, "--set",
                 "target.radius_m=0.02", "--set", "duration_s=10", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["stop_reason"] is None
    assert summary["max_constraint_violation_m"] <= 1e-9
    assert abs(summary["mean_fn_N"] - 60.0) < 3.0   # f_nd = 60 N, from 0 N at t = 0


@pytest.mark.parametrize("q, says", [("1,2", "need 4 finite numbers"),
                                     ("1,2,x,4", "separated by commas"),
                                     ("9,0,0,0", "outside its limits"),
                                     (",".join(["1"] * 3000), "need 4 finite numbers"),
                                     ("x" * 5000, "separated by commas")])
def test_bad_angles_get_one_line(q: str, says: str, capfd: pytest.CaptureFixture[str]) -> None:
    assert main(["pose", "fig4_braced", "--q", q]) == 2
    err = capfd.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and says in err and err.startswith("bracing: error: --q")
    assert len(err) < 300   # a long --q is shown shortened, not echoed whole
