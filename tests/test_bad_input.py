"""Bad input is refused with one line that names the field, exit status 2, no traceback, and no
output folder left behind; the Python API raises the project's own error types.

The CLI cases run ``bracing.cli.main`` in-process with the file descriptors captured (``capfd``),
so that text printed by C++ libraries (urdfdom) on fd 2 counts too; a few run the installed
``bracing`` executable in a subprocess.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import check_one_line_error, run_cli

from bracing.arms import planar_arm_urdf
from bracing.cli import main
from bracing.constraint import BraceConstraint, PlaneSurface
from bracing.errors import (
    BracingError,
    InvalidFrame,
    InvalidParameter,
    InvalidURDF,
    ScenarioError,
    UnreachableError,
)
from bracing.model import BracePointSpec, RobotModel
from bracing.scenario import load_scenario
from bracing.simulation import Simulation

EXE = Path(sys.executable).parent / "bracing"
SHORT = ["--set", "duration_s=0.05"]       # a case that is wrongly accepted stays cheap


def _urdf_with_mass(tmp_path: Path, link: str, mass: str) -> Path:
    xml = planar_arm_urdf()
    block = re.compile(rf'(<link name="{link}">.*?<mass value=")[^"]*(")', re.S)
    xml, n = block.subn(rf"\g<1>{mass}\g<2>", xml, count=1)
    assert n == 1
    path = tmp_path / f"{link}_mass_{mass}.urdf"
    path.write_text(xml)
    return path


def _files(tmp_path: Path) -> dict[str, Path]:
    broken = tmp_path / "broken.urdf"
    broken.write_text('<?xml version="1.0"?>\n<robot name="x"><link name="a">\n')
    dangling = tmp_path / "dangling.urdf"
    dangling.write_text(planar_arm_urdf().replace('<parent link="link2"/><child link="link3"/>',
                                                  '<parent link="linkX"/><child link="link3"/>'))
    return {
        "broken": broken,
        "dangling": dangling,
        "zero_mass": _urdf_with_mass(tmp_path, "link2", "0"),
        "negative_mass": _urdf_with_mass(tmp_path, "link3", "-1"),
        "missing": tmp_path / "missing.urdf",
    }


# case id -> (--set overrides ({name} filled from _files), substrings the message must contain)
CASES: dict[str, tuple[list[str], list[str]]] = {
    "malformed_urdf": (["robot={broken}"], ["robot", "does not parse"]),
    "dangling_joint_parent": (["robot={dangling}"], ["robot", "does not parse"]),
    "missing_urdf": (["robot={missing}"], ["robot", "does not exist"]),
    "zero_link_mass": (["robot={zero_mass}"], ["robot", "link2", "mass"]),
    "negative_link_mass": (["robot={negative_mass}"], ["robot", "link3", "mass", "-1"]),
    "unknown_hand_frame": (["hand_frame=nohand"],
                           ["hand_frame", "nohand", "frames are", "'elbow'", "'tip1'"]),
    "unknown_brace_frame": (["braces.0.frame=knee"],
                            ["braces[0].frame", "knee", "frames are", "'hand'", "'wrist'"]),
    "unknown_payload_frame": (["payload_frame=nope"], ["payload_frame", "nope", "frames are"]),
    "negative_payload": (["payload_kg=-0.1"], ["payload_kg", "-0.1"]),
    "motor_R_zero": (["motor.R=0"], ["motor.R", "> 0"]),
    "motor_L_negative": (["motor.L=-0.1"], ["motor.L", "> 0"]),
    "motor_Kt_zero": (["motor.Kt=0"], ["motor.Kt", "> 0"]),
    "motor_R_wrong_length": (["motor.R=[0.6,0.6]"], ["motor.R", "4"]),
    "hand_out_of_reach": (["hand.initial_m=[3.0,0.5]"], ["hand.initial_m", "reach"]),
    "brace_off_surface": (["braces.0.initial_m=[0.4,0.1]"], ["braces[0].initial_m", "surface"]),
    "unknown_key": (["foo=1"], ["foo", "unknown"]),
    "unknown_nested_key": (["hand.kpp=3"], ["hand.kpp", "unknown", "kp"]),
    "bad_index": (["braces.3.frame=elbow"], ["braces.3"]),
    "wrong_type_string": (["duration_s=abc"], ["duration_s", "number"]),
    "wrong_type_list": (["hand.kp=[1,2]"], ["hand.kp", "number"]),
    "wrong_literal": (["mode=flying"], ["mode", "braced", "free"]),
    "nan_payload": (["payload_kg=NaN"], ["payload_kg", "nan"]),
    "nan_motor": (["motor.R=NaN"], ["motor.R"]),
    "nan_in_list": (["target.center_m=[NaN,0.5]"], ["target.center_m"]),
    "infinite_gain": (["hand.kp=Infinity"], ["hand.kp", "inf"]),
    "friction_out_of_range": (["braces.0.friction_K=1.5"], ["braces[0].friction_K"]),
    "zero_normal": (["braces.0.normal=[0,0,0]"], ["braces[0].normal"]),
    "no_equals": (["duration_s"], ["--set", "KEY=VALUE"]),
    "negative_rtol": (["numerics.rtol=-1"], ["numerics.rtol"]),
}






@pytest.mark.parametrize("case", list(CASES))
def test_cli_refuses_bad_input(case: str, tmp_path: Path, capfd: pytest.CaptureFixture[str]
                               ) -> None:
    sets, must = CASES[case]
    files = _files(tmp_path)
    out_dir = tmp_path / "out"
    argv = ["simulate", "fig4_braced", "--quiet", "--out", str(out_dir), *SHORT]
    for s in sets:
        argv += ["--set", s.format(**files)]
    rc, out, err = run_cli(argv, capfd)
    line = check_one_line_error(rc, out, err, must, out_dir)
    print(line)


def test_cli_refuses_an_unknown_scenario(tmp_path: Path, capfd: pytest.CaptureFixture[str]
                                         ) -> None:
    capfd.readouterr()
    rc = main(["simulate", "no_such_scenario", "--quiet", "--out", str(tmp_path / "out")])
    out, err = capfd.readouterr()
    line = check_one_line_error(rc, out, err, ["scenario", "no_such_scenario", "fig4_braced"],
                                 tmp_path / "out")
    print(line)


@pytest.mark.parametrize("case", ["malformed_urdf", "motor_R_zero", "nan_payload",
                                  "hand_out_of_reach"])
def test_installed_command_refuses_bad_input(case: str, tmp_path: Path) -> None:
    """The real entry point, in its own process."""
    sets, must = CASES[case]
    files = _files(tmp_path)
    out_dir = tmp_path / "out"
    argv = [str(EXE), "simulate", "fig4_braced", "--quiet", "--out", str(out_dir), *SHORT]
    for s in sets:
        argv += ["--set", s.format(**files)]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    check_one_line_error(proc.returncode, proc.stdout, proc.stderr, must, out_dir)


def test_installed_command_refuses_an_absurd_duration(tmp_path: Path) -> None:
    """10^11 output samples cannot be stored: a one-line refusal, not a MemoryError traceback."""
    out_dir = tmp_path / "out"
    proc = subprocess.run([str(EXE), "simulate", "fig4_braced", "--quiet", "--out", str(out_dir),
                           "--set", "duration_s=1e9"], capture_output=True, text=True, timeout=120)
    check_one_line_error(proc.returncode, proc.stdout, proc.stderr, ["duration_s"], out_dir)


# ------------------------------------------------------------------------------ Python API
def test_api_bad_urdf_and_frames(tmp_path: Path) -> None:
    files = _files(tmp_path)
    for key in ("broken", "dangling", "zero_mass", "negative_mass", "missing"):
        with pytest.raises(InvalidURDF, match="robot"):
            RobotModel(str(files[key]), "hand")
    with pytest.raises(InvalidFrame) as exc:
        RobotModel("planar4r", "nohand")
    assert "hand_frame" in str(exc.value) and "'elbow'" in str(exc.value)
    with pytest.raises(InvalidFrame, match=r"braces\[0\]\.link.*link2"):
        RobotModel("planar4r", "hand", [BracePointSpec(link="link9")])
    with pytest.raises(InvalidParameter, match="masses"):
        planar_arm_urdf(masses=(1.0, 0.0, 1.0, 1.0))


@pytest.mark.parametrize("mass", [-0.1, float("nan"), float("inf")])
def test_api_bad_payload_mass(mass: float) -> None:
    robot = RobotModel("planar4r", "hand", payload_frame="payload")
    robot.set_payload_mass(0.3)
    before = [robot.model.inertias[j].mass for j in range(1, 5)]
    with pytest.raises(InvalidParameter, match="payload_kg"):
        robot.set_payload_mass(mass)
    # a refused change leaves the model as it was
    assert [robot.model.inertias[j].mass for j in range(1, 5)] == before
    assert robot.payload_kg == 0.3


def test_api_bad_scenarios() -> None:
    with pytest.raises(ScenarioError, match="foo"):
        load_scenario("fig4_braced", ["foo=1"])
    with pytest.raises(ScenarioError, match="payload_kg"):
        load_scenario("fig4_braced", ["payload_kg=NaN"])
    with pytest.raises(UnreachableError, match=r"hand\.initial_m"):
        Simulation(load_scenario("fig4_braced", ["hand.initial_m=[3.0,0.5]"]))
    with pytest.raises(UnreachableError, match=r"braces\[0\]"):
        Simulation(load_scenario("fig4_braced", ["braces.0.initial_m=[0.4,0.1]"]))
    with pytest.raises(InvalidParameter, match=r"motor\.R"):
        Simulation(load_scenario("fig4_braced", ["motor.R=0"]))
    with pytest.raises(InvalidParameter, match="friction_K"):
        BraceConstraint([1], [PlaneSurface()], [1.0])
    with pytest.raises(InvalidParameter, match="normal"):
        PlaneSurface((0.0, 0.0, np.nan))
    # every error above is a BracingError, so the CLI prints it as one line
    assert issubclass(UnreachableError, BracingError) and issubclass(InvalidFrame, BracingError)
