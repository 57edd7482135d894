"""The initial-pose inverse kinematics finds poses that exist (issue "Trust at first contact",
item 9): forward kinematics of a random configuration within the joint limits gives a hand
point and a brace point, and the IK must place both, within the limits, from the arm's default
seed (multi-start, bounded damped least squares)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from bracing.arms import planar_arm_urdf
from bracing.ik import IKTarget, _branch, solve_initial_pose
from bracing.model import BracePointSpec, RobotModel

ARMS = {
    "ur5": dict(hand="tool0", brace=BracePointSpec(link="forearm_link", point_m=(0.045, 0, 0.39)),
                locked=(), hand_point=(0.0, 0.12, 0.05)),
    "panda": dict(hand="panda_hand", brace=BracePointSpec(link="panda_link4"),
                  locked=("panda_finger_joint1", "panda_finger_joint2"),
                  hand_point=(0.0, 0.0, 0.1)),
    "kinova": dict(hand="j2s6s200_end_effector", brace=BracePointSpec(link="j2s6s200_link_3"),
                   locked=(), hand_point=(0.0, 0.0, 0.0)),
}


@pytest.mark.parametrize("arm", sorted(ARMS))
def test_ik_finds_random_reachable_poses(arm: str) -> None:
    spec = ARMS[arm]
    robot = RobotModel(arm, spec["hand"], [spec["brace"]], locked_joints=spec["locked"],
                       hand_point_m=spec["hand_point"])
    lo, hi = robot.position_limits()
    seed = None if robot.reference_q is None else robot.theta_of(robot.reference_q)
    rng = np.random.default_rng(2026)
    data = robot.model.createData()
    for _ in range(12):
        theta = rng.uniform(np.where(np.isfinite(lo), lo, -np.pi),
                            np.where(np.isfinite(hi), hi, np.pi))
        q = robot.q_of(theta)
        targets = [IKTarget("braces[0].initial_m", robot.brace_fids[0],
                            robot.frame_position(q, robot.brace_fids[0])),
                   IKTarget("hand.initial_m", robot.hand_fid,
                            robot.frame_position(q, robot.hand_fid))]
        sol = solve_initial_pose(robot, targets, None, seed=seed)
        assert np.all(sol >= lo - 1e-12) and np.all(sol <= hi + 1e-12)
        pin.framesForwardKinematics(robot.model, data, robot.q_of(sol))
        for t in targets:
            assert np.linalg.norm(data.oMf[t.fid].translation - t.position) < 1e-9


@pytest.mark.parametrize("axis", [(1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)])
def test_planar_poses_on_the_asked_branch_and_their_exact_mirror_images(
        tmp_path: Path, axis: tuple[float, float, float]) -> None:
    """A planar arm (joint axes +x, -x or y, unequal links): the IK places the elbow and the
    hand of a random pose on the 'up' branch; the mirror image it seeds its next attempt with
    (each wrong segment reflected across its chord) places them too, checked by forward
    kinematics, and is on the branch."""
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(planar_arm_urdf(axis=axis, lengths=(0.5, 0.4, 0.45, 0.3)))
    robot = RobotModel(str(urdf), "hand", [BracePointSpec(frame="elbow")])
    basis = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]] if axis[0] else
                     [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    data = robot.model.createData()

    def places(theta: np.ndarray, targets: list[IKTarget]) -> float:
        pin.framesForwardKinematics(robot.model, data, robot.q_of(theta))
        return max(float(np.linalg.norm(data.oMf[t.fid].translation - t.position))
                   for t in targets)

    rng = np.random.default_rng(7)
    mirrored = 0
    for _ in range(16):
        theta = rng.uniform(-np.pi, np.pi, robot.n)
        if np.min(np.abs(np.sin(theta[[1, 3]]))) < 0.1:   # links nearly in line: no branch
            continue
        q = robot.q_of(theta)
        targets = [IKTarget("braces[0].initial_m", robot.brace_fids[0],
                            robot.frame_position(q, robot.brace_fids[0])),
                   IKTarget("hand.initial_m", robot.hand_fid,
                            robot.frame_position(q, robot.hand_fid))]
        on_branch, image = _branch(robot, targets, theta, "up", basis)
        if not on_branch:
            mirrored += 1
            assert places(image, targets) < 1e-9
            assert _branch(robot, targets, image, "up", basis)[0]
        sol = solve_initial_pose(robot, targets, basis, "up")
        assert places(sol, targets) < 1e-9
        assert _branch(robot, targets, sol, "up", basis)[0]
    assert mirrored >= 8   # most random poses have a segment on the other branch
