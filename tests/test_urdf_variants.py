"""Any URDF arm (issue "Trust at first contact", item 8): continuous joints, a planar arm in
another plane, a prismatic joint that keeps the arm in its plane, and a floating base (refused).

Each variant is checked against an independent route: the same physical arm written another way
must give the same run (a continuous joint is a revolute joint without limits; a plane turned
about the vertical is the same arm), and a prismatic arm's M and h are compared with MuJoCo.
"""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from bracing.arms import carriage_arm_urdf, planar_arm_urdf
from bracing.cli import main
from bracing.errors import InvalidURDF
from bracing.model import RobotModel
from bracing.scenario import load_scenario
from bracing.simulation import Simulation

SHORT = ["duration_s=2"]


def _write(tmp_path: Path, name: str, xml: str) -> Path:
    path = tmp_path / f"{name}.urdf"
    path.write_text(xml)
    return path


def _run(robot: Path | str, extra: list[str] = ()) -> object:  # type: ignore[assignment]
    sc = load_scenario("fig4_braced", [*SHORT, f"robot={json.dumps(str(robot))}", *extra])
    return Simulation(sc).run(engine="python")


@pytest.fixture(scope="module")
def paper_run() -> object:
    return Simulation(load_scenario("fig4_braced", SHORT)).run(engine="python")


def _same_run(a: object, b: object) -> None:
    for name in ("q", "dq", "i", "v", "fn", "energy_in"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.allclose(x, y, rtol=1e-9, atol=1e-9 * max(1.0, float(np.abs(y).max()))), name


def test_continuous_joints_run_like_revolute_joints_without_limits(tmp_path: Path,
                                                                   paper_run: object) -> None:
    """Joints 1, 3, 4 continuous (Pinocchio q = cos, sin: nq = 7 != nv = 4): the same arm, so
    the same run as the paper's revolute arm, angle for angle."""
    path = _write(tmp_path, "cont", planar_arm_urdf(
        joint_types=["continuous", "revolute", "continuous", "continuous"]))
    robot = RobotModel(str(path), "hand")
    assert robot.model.nq == 7 and robot.n == 4
    assert robot.joint_kinds == ("continuous", "revolute", "continuous", "continuous")
    theta = np.array([0.3, -2.0, 2.9, -1.2])
    assert np.allclose(robot.theta_of(robot.q_of(theta)), theta)
    res = _run(path)
    assert res.stop_reason is None  # type: ignore[attr-defined]
    _same_run(res, paper_run)
    # a continuous joint has no position limit to report, the revolute one still has
    lim = {j["joint"]: j for j in res.limits["joints"]}  # type: ignore[attr-defined]
    assert lim["joint1"]["upper_limit"] is None and lim["joint2"]["upper_limit"] == 6.28319


def test_kinova_with_continuous_joints_simulates() -> None:
    """example-robot-data's kinova (4 continuous joints, nq = 9, nv = 6) runs a free circle."""
    sc = load_scenario("ur5_table_free", [
        'robot="kinova"', 'hand_frame="j2s6s200_end_effector"', "braces=[]",
        "hand.point_m=[0.0,0.0,0.0]", "ik_seed_q_rad=[]", "hand.initial_m=[0.3,0.2,0.5]",
        "target.center_m=[0.3,0.2,0.5]", "target.radius_m=0.03", "duration_s=1",
        "motor.k=[30,30,30,10,10,10]", "motor.dm=0.001"])
    sim = Simulation(sc)
    assert sim.robot.model.nq == 9 and sim.robot.n == 6
    res = sim.run(engine="python")
    assert res.stop_reason is None and np.all(np.isfinite(res.q))
    assert res.summary()["final_hand_error_m"] < 0.05


def test_an_arm_in_the_x_z_plane_is_the_paper_arm_turned(tmp_path: Path,
                                                         paper_run: object) -> None:
    """Joints about -y: the paper's arm turned -90 deg about z, so its 2-D coordinates (x, z)
    are the paper's (y, z) and the run is the same, sample for sample."""
    path = _write(tmp_path, "xz", planar_arm_urdf(axis=(0.0, -1.0, 0.0)))
    sim = Simulation(load_scenario("fig4_braced", [*SHORT, f"robot={json.dumps(str(path))}"]))
    assert sim.task.plane is not None and sim.task.plane.axis_names == ("x", "z")
    res = sim.run(engine="python")
    _same_run(res, paper_run)
    assert np.allclose(res.hand[:, 0], paper_run.hand[:, 1], atol=1e-9)  # type: ignore[attr-defined]
    assert np.allclose(res.brace[:, 0, 0], paper_run.brace[:, 0, 1], atol=1e-9)  # type: ignore[attr-defined]


def test_the_x_z_arm_with_its_axis_the_other_way_runs_mirrored(tmp_path: Path,
                                                               paper_run: object) -> None:
    """Joints about +y: the mirror image; the same energies (mirror symmetry), angles negated."""
    path = _write(tmp_path, "xzm", planar_arm_urdf(axis=(0.0, 1.0, 0.0)))
    res = _run(path)
    assert np.allclose(res.energy_in, paper_run.energy_in, rtol=1e-9, atol=1e-9)  # type: ignore[attr-defined]
    assert np.allclose(res.q, -paper_run.q, atol=1e-9)  # type: ignore[attr-defined]


def test_a_prismatic_joint_in_the_plane_keeps_the_arm_planar(tmp_path: Path) -> None:
    xml = carriage_arm_urdf()
    path = _write(tmp_path, "slide", xml)
    robot = RobotModel(str(path), "hand")
    assert robot.joint_kinds[0] == "prismatic"
    assert np.allclose(robot.planar_axis(), [1.0, 0.0, 0.0])
    # its dynamics against an independent engine
    model = pin.buildModelFromXML(xml)
    data = model.createData()
    mj = mujoco.MjModel.from_xml_string(xml)
    md = mujoco.MjData(mj)
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, v = rng.uniform(-0.5, 0.5, model.nq), rng.normal(size=model.nv)
        md.qpos[:], md.qvel[:] = q, v
        mujoco.mj_forward(mj, md)
        M = np.zeros((mj.nv, mj.nv))
        mujoco.mj_fullM(mj, M, md.qM) if hasattr(md, "qM") else mujoco.mj_fullM(mj, md, M)
        assert np.abs(M - pin.crba(model, data, q)).max() < 1e-9
        assert np.abs(md.qfrc_bias - pin.nonLinearEffects(model, data, q, v)).max() < 1e-9
    # a 2-D scenario runs on it (free: the carriage is not braced), the hand on the circle
    rc = main(["simulate", "fig4_free", "--robot", str(path), "--quiet", "--set",
               "duration_s=2", "--set", "initial_q_rad=[0.0,-0.41151685,-2.31855896,"
               "2.73007581,-1.57079633]", "--engine", "python"])
    assert rc == 0


def test_a_floating_base_is_refused_in_one_line(tmp_path: Path,
                                                capfd: pytest.CaptureFixture[str]) -> None:
    xml = planar_arm_urdf().replace(
        '<link name="base_link"/>',
        '<link name="world"/><joint name="float" type="floating"><parent link="world"/>'
        '<child link="base_link"/></joint><link name="base_link"/>', 1)
    path = _write(tmp_path, "floating", xml)
    with pytest.raises(InvalidURDF, match="floating"):
        RobotModel(str(path), "hand")
    out = tmp_path / "run"
    rc = main(["simulate", "fig4_braced", "--robot", str(path), "--out", str(out)])
    err = capfd.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "joint 'float'" in err[0] and "fixed-base" in err[0]
    assert not out.exists()


def test_the_replay_of_a_continuous_joint_run_puts_the_hand_where_the_run_did(
        tmp_path: Path) -> None:
    from bracing.io import write_run
    from bracing.replay import ReplayRun, replay_frames

    path = _write(tmp_path, "cont", planar_arm_urdf(
        joint_types=["continuous", "revolute", "continuous", "continuous"]))
    res = _run(path)
    write_run(res, tmp_path / "run")  # type: ignore[arg-type]
    frames = replay_frames(ReplayRun.from_output_dir(tmp_path / "run"), fps=10.0)
    idx = [int(np.argmin(np.abs(res.t - t))) for t in frames.t]  # type: ignore[attr-defined]
    assert np.allclose(frames.hand, res.hand[idx], atol=1e-7)  # type: ignore[attr-defined]
