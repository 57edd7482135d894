"""A frame name that several frames share (the Z1's ``gripperStator``: its fixed joint and the
link it holds) names the link's frame; where no single link is among them the error says which
frames there are, in one line (issue 15, item 10).

The Z1's hand point is checked against yourdfpy's forward kinematics of the same URDF (an
independent parser and kinematics), not against the frame lookup under test.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from bracing.robots import resolve_robot

EXE = Path(sys.executable).with_name("bracing")
Z1_SETS = ["--set", "motor.k=30", "--set", "motor.dm=0.001", "--set", "ik_seed_q_rad=[]"]
Q = [0.0, 1.2, -1.4, 0.3, 0.0, 0.0, 0.0]


def test_the_z1s_gripper_stator_is_its_link_frame() -> None:
    """``bracing pose`` with the hand at gripperStator (before: a traceback, "Several frames
    match the filter"): the point is the gripperStator link's origin by yourdfpy."""
    proc = subprocess.run(
        [str(EXE), "pose", "ur5_table_braced", "--robot", "z1", "--hand", "gripperStator",
         "--brace", "link03", *Z1_SETS, "--q", ",".join(map(str, Q)), "--json"],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    hand = json.loads(proc.stdout)["hand"]
    urdf = yourdfpy.URDF.load(str(resolve_robot("z1").urdf_path), load_meshes=False,
                              build_collision_scene_graph=False, load_collision_meshes=False)
    assert len(urdf.actuated_joint_names) == len(Q)
    urdf.update_cfg(np.array(Q))
    T = urdf.get_transform(frame_to="gripperStator", frame_from=urdf.base_link)
    assert np.allclose(hand, T[:3, 3], atol=1e-8)


def test_the_replay_finds_a_shared_frame_name_too(tmp_path: Path) -> None:
    """The replay's own lookup of the hand and brace frames takes the same frame."""
    from bracing.model import frame_id
    from bracing.replay import kinematics

    model = pin.buildModelFromUrdf(str(resolve_robot("z1").urdf_path))
    fid = kinematics._frame_id(model, "gripperStator", "hand_frame")
    assert fid == frame_id(model, "gripperStator", "hand_frame")
    assert model.frames[fid].type == pin.FrameType.BODY and model.frames[fid].name == \
        "gripperStator"


def test_a_name_no_single_link_holds_is_refused_in_one_line() -> None:
    """Two frames of one name added to the Z1, a tool frame and a sensor, neither a link: one
    line that lists them and says how to name the point instead."""
    from bracing.errors import InvalidFrame
    from bracing.model import frame_id

    model = pin.buildModelFromUrdf(str(resolve_robot("z1").urdf_path))
    parent = model.getFrameId("link06", pin.FrameType.BODY)
    for x, kind in ((0.01, pin.FrameType.OP_FRAME), (0.02, pin.FrameType.SENSOR)):
        model.addFrame(pin.Frame("tip", 6, parent, pin.SE3(np.eye(3), np.array([x, 0, 0])),
                                 kind))
    with pytest.raises(InvalidFrame) as info:
        frame_id(model, "tip", "hand_frame", "z1")
    text = str(info.value)
    assert "\n" not in text and text.startswith("hand_frame: 2 frames of robot 'z1'")
    assert "OP_FRAME on joint 'joint6'" in text and "LINK+[x,y,z]" in text
