"""``bracing robots``: the embedded arms and the example-robot-data names one can use, with their
joints (count, kinds) and candidate brace and hand frames (issue 15, item 8; the heuristic is
bracing/catalog.py's docstring and docs/assumptions.md row 41).

Joint counts and kinds are checked against the URDF text read with the standard library's XML
parser (not Pinocchio); the candidates against the URDF's link and joint names and, on arms of
our own, against the rule written out by hand.
"""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from own_arms import telescope_arm_urdf, xz_arm_urdf

from bracing.robots import ERD_ARMS

EXE = Path(sys.executable).with_name("bracing")
MOVING = ("revolute", "continuous", "prismatic")


def _bracing(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(EXE), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def listed() -> dict[str, dict[str, Any]]:
    proc = _bracing("robots", "--json")
    assert proc.returncode == 0, proc.stderr
    return {r["name"]: r for r in json.loads(proc.stdout)["robots"]}


def _urdf_joints(path: str) -> Counter[str]:
    root = ET.parse(path).getroot()
    return Counter(j.get("type") for j in root.findall("joint") if j.get("type") in MOVING)


def _urdf_names(path: str) -> set[str]:
    root = ET.parse(path).getroot()
    return {str(e.get("name")) for e in [*root.findall("link"), *root.findall("joint")]}


def test_every_embedded_and_example_robot_data_arm_is_listed(
        listed: dict[str, dict[str, Any]]) -> None:
    assert {"planar4r", "planar6r", *ERD_ARMS} <= set(listed)
    for name, r in listed.items():
        assert r["error"] == "", (name, r["error"])
        counts = _urdf_joints(r["urdf"])
        assert r["joints"] == sum(counts.values()) == len(r["joint_names"]), name
        assert r["kinds"] == {k: v for k, v in counts.items() if v}, name
        names = _urdf_names(r["urdf"])
        assert r["brace_candidates"] and r["hand_candidates"], name
        assert set(r["brace_candidates"]) | set(r["hand_candidates"]) <= names, name
        assert not set(r["brace_candidates"]) & set(r["hand_candidates"]), name


def test_the_candidates_follow_the_arms_chain(listed: dict[str, dict[str, Any]]) -> None:
    """The paper's arm: brace on links 2-3, hand at the end; UR10 (never used by the tests
    before): tool0 first, the forearm among the brace links; the Panda's and the Z1's gripper
    joints are not part of the arm's chain; the planar arms say so."""
    p4 = listed["planar4r"]
    assert p4["chain"] == ["joint1", "joint2", "joint3", "joint4"]
    assert {"link2", "elbow", "link3"} <= set(p4["brace_candidates"])
    assert p4["hand_candidates"][:2] in (["hand", "tip4"], ["tip4", "hand"])
    assert p4["planar_axis"] == [1.0, 0.0, 0.0]
    ur10 = listed["ur10"]
    assert ur10["hand_candidates"][0] == "tool0" and "forearm_link" in ur10["brace_candidates"]
    assert ur10["planar_axis"] is None
    assert listed["panda"]["chain"] == [f"panda_joint{i}" for i in range(1, 8)]
    assert listed["panda"]["hand_candidates"][0] == "panda_hand_tcp"
    assert listed["z1"]["chain"] == [f"joint{i}" for i in range(1, 7)]


def test_an_own_urdf_is_described_by_path(tmp_path: Path) -> None:
    """The telescoping arm (R R P R R in y-z) and the x-z arm with a continuous joint: kinds,
    plane and the rule's candidates (the links moved by the middle joints; the frames of the
    last joint, the deepest first)."""
    (tmp_path / "tele.urdf").write_text(telescope_arm_urdf())
    (tmp_path / "xz.urdf").write_text(xz_arm_urdf())
    proc = _bracing("robots", "tele.urdf", "xz.urdf", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    tele, xz = json.loads(proc.stdout)["robots"]
    assert tele["kinds"] == {"revolute": 4, "prismatic": 1} and tele["source"] == "file"
    assert tele["joint_kinds"][2] == "prismatic" and tele["planar_axis"] == [1.0, 0.0, 0.0]
    assert tele["brace_candidates"] == ["link2", "slider", "elbow", "link3"]
    assert tele["hand_candidates"] == ["tool", "link4"]
    assert xz["kinds"] == {"continuous": 1, "revolute": 2}
    assert xz["planar_axis"] == [0.0, 1.0, 0.0]
    assert xz["brace_candidates"] == ["lower", "knee"] and xz["hand_candidates"] == ["tip",
                                                                                     "foot"]


def test_the_text_lists_each_arm_and_how_to_use_it() -> None:
    proc = _bracing("robots")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    for name in ("planar4r", *ERD_ARMS):
        assert f"\n{name}  [" in f"\n{out}"
    assert "moves in the y-z plane" in out and "brace candidates: " in out
    assert "9 joints (7 revolute, 2 prismatic)" in out   # the Panda, fingers included
    assert "--robot NAME_OR_URDF --brace FRAME --hand FRAME" in out


def test_baxter_by_path_gets_its_left_arm_and_gripper() -> None:
    """A two-armed robot with a head, sensors on its hands and grippers: the first arm's chain,
    its gripper frame first among the hand candidates, the sensors after it."""
    from bracing.robots import erd_share

    urdf = erd_share() / "example-robot-data/robots/baxter_description/urdf/baxter.urdf"
    proc = _bracing("robots", str(urdf), "--json")
    assert proc.returncode == 0, proc.stderr
    (baxter,) = json.loads(proc.stdout)["robots"]
    assert baxter["chain"] == ["left_s0", "left_s1", "left_e0", "left_e1", "left_w0", "left_w1",
                               "left_w2"]
    assert baxter["hand_candidates"][0] == "left_gripper"
    assert "left_lower_elbow" in baxter["brace_candidates"]


@pytest.mark.parametrize("robot, says", [("no_such_arm", "unknown robot 'no_such_arm'"),
                                         ("bad.urdf", "URDF 'bad.urdf' does not parse")])
def test_a_robot_that_is_not_one_is_one_line(robot: str, says: str, tmp_path: Path) -> None:
    (tmp_path / "bad.urdf").write_text("not xml\n")
    proc = _bracing("robots", robot, cwd=tmp_path)
    assert proc.returncode == 2 and proc.stdout == ""
    err = proc.stderr.strip()
    assert len(err.splitlines()) == 1 and says in err and "Traceback" not in err
