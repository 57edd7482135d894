"""URDFs given by path find their ``package://`` meshes without ``ROS_PACKAGE_PATH`` (issue 15,
item 6): from the URDF's own location (the folder above it named for the package, or holding
it) and from example-robot-data's share folder.

The mesh files a URDF should find are located here independently: by the URDF's text and the
known layout of example-robot-data (``<site-packages>/cmeel.prefix/share/PACKAGE/...``), not by
the lookup under test.
"""

from __future__ import annotations

import importlib.metadata as md
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from own_arms import mesh_arm_package

from bracing.replay.meshes import visual_mesh_refs
from bracing.robots import resolve_robot

EXE = Path(sys.executable).with_name("bracing")
SHARE = Path(str(md.distribution("example-robot-data").locate_file("cmeel.prefix/share")))
ROBOTS = SHARE / "example-robot-data" / "robots"
BAXTER = ROBOTS / "baxter_description" / "urdf" / "baxter.urdf"
UR10 = ROBOTS / "ur_description" / "urdf" / "ur10_robot.urdf"
#: Baxter's left arm alone: the head, the right arm and the grippers locked
BAXTER_LOCKS = ('locked_joints=["head_pan","right_s0","right_s1","right_e0","right_e1",'
                '"right_w0","right_w1","right_w2","l_gripper_l_finger_joint",'
                '"l_gripper_r_finger_joint","r_gripper_l_finger_joint","r_gripper_r_finger_joint"]')


def _no_ros_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items()
            if k not in ("ROS_PACKAGE_PATH", "AMENT_PREFIX_PATH")}


def _expected_meshes(urdf: Path, roots: list[Path]) -> dict[str, Path]:
    """Every ``package://P/REST`` visual mesh of the URDF text -> ROOT/P/REST (the first root
    that has it)."""
    text = urdf.read_text()
    visuals = re.findall(r"<visual>.*?</visual>", text, flags=re.S)
    out = {}
    for uri in re.findall(r'filename="(package://[^"]+)"', "".join(visuals)):
        rest = uri.removeprefix("package://")
        out[uri] = next(r / rest for r in roots if (r / rest).is_file())
    return out


def _found(urdf: str | Path) -> dict[str, Path | None]:
    src = resolve_robot(str(urdf))
    return {ref.filename: ref.path for ref in visual_mesh_refs(src.urdf_path, src.package_dirs)}


def test_baxter_by_path_finds_every_mesh(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    expected = _expected_meshes(BAXTER, [SHARE])
    assert len(expected) >= 15   # distinct mesh files of its visuals
    found = _found(BAXTER)
    assert {k: v for k, v in found.items() if v is None} == {}
    assert {k: v.resolve() for k, v in found.items() if v is not None} == \
        {k: v.resolve() for k, v in expected.items()}


def test_a_copy_of_an_example_robot_data_urdf_finds_its_meshes_there(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """UR10's URDF copied into a folder of one's own: its package:// meshes are still
    example-robot-data's."""
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    shutil.copy(UR10, tmp_path / "my_ur10.urdf")
    expected = _expected_meshes(UR10, [SHARE])
    found = _found(tmp_path / "my_ur10.urdf")
    assert found and all(v is not None for v in found.values())
    assert {k: v.resolve() for k, v in found.items() if v} == \
        {k: v.resolve() for k, v in expected.items()}


def test_an_own_package_is_found_above_the_urdf(tmp_path: Path) -> None:
    """A ROS-style package of one's own (package://my_arm_description/meshes/box.stl from
    my_arm_description/urdf/arm.urdf), found by walking up, replayed from another folder with
    no ROS variables (before: "no such file (searched the URDF's folder ...)")."""
    urdf = mesh_arm_package(tmp_path / "ws" / "src")
    box = tmp_path / "ws" / "src" / "my_arm_description" / "meshes" / "box.stl"
    assert set(_found(urdf).values()) == {box}
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    proc = subprocess.run(
        [str(EXE), "replay", "fig4_free", "--robot", str(urdf), "--brace", "link1+[0,0,0.25]",
         "--hand", "tip", "--set", "hand.initial_m=[0.5,0.5]", "--set",
         "target.center_m=[0.5,0.5]", "--set", "target.radius_m=0.1", "--set",
         "duration_s=1", "--html", "arm.html"],
        cwd=elsewhere, env=_no_ros_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (elsewhere / "arm.html").stat().st_size > 0


@pytest.mark.slow
def test_the_replay_of_baxter_by_path_runs_without_ros_variables(tmp_path: Path) -> None:
    """The issue's case: ``bracing replay`` of Baxter given by the path of its URDF (its left
    arm, a free run of 1 s), no ROS_PACKAGE_PATH: a page with its meshes (about 6 MB)."""
    proc = subprocess.run(
        [str(EXE), "replay", "ur5_table_free", "--robot", str(BAXTER), "--brace",
         "left_lower_elbow", "--hand", "left_gripper", "--set", BAXTER_LOCKS, "--set",
         "motor.k=30", "--set", "motor.dm=0.001", "--set", "ik_seed_q_rad=[]", "--set",
         "duration_s=1", "--html", "baxter.html"],
        cwd=tmp_path, env=_no_ros_env(), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "baxter.html").stat().st_size > 1e6
