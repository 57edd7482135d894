"""The same ``--robot/--brace/--hand/--payload-frame`` flags on simulate, replay, optimize,
sweep, brace-map and pose, read by one function into scenario overrides (issue 15, item 7).

The arm is the paper's, written under names of one's own (``my_elbow``, ``my_tool``, payload
link ``my_load``: tests/own_arms.py), so a command succeeds only if it read every flag: the
scenarios' own frame names do not exist on it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pytest
from own_arms import renamed_paper_arm_urdf

EXE = Path(sys.executable).with_name("bracing")
FLAGS = ["--robot", "my4r.urdf", "--brace", "my_elbow", "--hand", "my_tool",
         "--payload-frame", "my_load"]
SHORT = ["--set", "duration_s=4"]
STUDY = ["--workers", "1", "--no-progress"]

#: command -> (arguments before the flags, after them, what its output must show)
COMMANDS = {
    "simulate": (["simulate", "fig4_braced"], [*SHORT, "--json"], "energy_J"),
    "replay": (["replay", "fig4_braced"], ["--set", "duration_s=1", "--html", "r.html"],
               "wrote r.html"),
    "pose": (["pose", "fig4_braced"], ["--q", "1.2,-1.5,1.8,-1.0", "--json"], "overrides"),
    "optimize": (["optimize", "fig16_base"],
                 ["--vary", "braces.0.fn_desired_N=20:60", "--scan", "3", "--max-evaluations",
                  "4", *SHORT, *STUDY, "--json"], "objective_value"),
    "sweep": (["sweep"], ["--yd2", "0.4", "--centers", "0.9,0.5", "--payloads", "0", "--out",
                          "s.csv", *SHORT, *STUDY], "1 points in s.csv: 1 ok"),
    "brace-map": (["brace-map"], ["--centers-y", "0.9", "--payloads", "0", "--scan", "3",
                                  "--max-evaluations", "3", "--out", "m.parquet", *SHORT,
                                  *STUDY], " ok"),
}


@pytest.fixture()
def folder(tmp_path: Path) -> Path:
    (tmp_path / "my4r.urdf").write_text(renamed_paper_arm_urdf())
    return tmp_path


def _run(argv: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(EXE), *argv], cwd=cwd, capture_output=True, text=True,
                          timeout=600)


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_command_takes_the_robot_flags(command: str, folder: Path) -> None:
    """Each command with the four flags on the own arm runs as on the paper's arm (before:
    optimize, sweep and brace-map said "unrecognized arguments: --robot ...")."""
    before, after, shows = COMMANDS[command]
    proc = _run([*before, *FLAGS, *after], folder)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert shows in proc.stdout, proc.stdout[-2000:]
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("command", ["optimize", "sweep", "brace-map"])
def test_the_study_commands_pass_the_flags_to_every_point(command: str, folder: Path) -> None:
    """Without the flags the study on the own arm cannot run a point (its scenario's frames are
    not on it): the flags are what makes the points above run."""
    before, after, shows = COMMANDS[command]
    proc = _run([*before, "--robot", "my4r.urdf", *after], folder)
    assert shows not in proc.stdout and "Traceback" not in proc.stderr


def test_the_payload_frame_flag_moves_the_payload(folder: Path) -> None:
    """1 kg at the tool (my_load) or at the elbow: the runs differ, and at the tool it is the
    paper's fig4_braced with 1 kg at its hand to 1e-9 (the same arm under other names)."""
    def energy(*extra: str, robot: bool = True) -> float:
        argv = ["simulate", "fig4_braced", *(FLAGS if robot else []), *extra, *SHORT,
                "--set", "payload_kg=1", "--json"]
        proc = _run(argv, folder)
        assert proc.returncode == 0, proc.stderr
        return float(json.loads(proc.stdout)["energy_J"])

    at_tool, paper = energy(), energy(robot=False)
    at_elbow = energy("--payload-frame", "my_elbow")
    assert abs(at_tool - paper) <= 1e-9 * paper
    assert abs(at_tool - at_elbow) > 0.1 * at_tool


def test_one_function_turns_the_flags_into_overrides(tmp_path: Path) -> None:
    """The shared reading: a URDF path becomes absolute (a sweep's workers and a later replay
    find the same file), a point on a link is LINK+[x,y,z], ``--set`` items follow the flags."""
    from bracing.commands.args import scenario_overrides

    args = argparse.Namespace(robot="arms/my4r.urdf", brace="seg2+[0,0,0.5]", hand="my_tool",
                              payload_frame="my_load", overrides=["payload_kg=0.2"])
    out = scenario_overrides(args, "fig4_braced")
    assert out[0] == f"robot={json.dumps(str(Path.cwd() / 'arms' / 'my4r.urdf'))}"
    assert out[-1] == "payload_kg=0.2"
    assert {"payload_frame=\"my_load\"", "hand_frame=\"my_tool\"", "braces.0.frame=null",
            "braces.0.link=\"seg2\"", "braces.0.point_m=[0.0, 0.0, 0.5]"} <= set(out)
    args.brace = "a,b"
    from bracing.errors import ScenarioError

    with pytest.raises(ScenarioError, match="--brace: the scenario has 1 brace point"):
        scenario_overrides(args, "fig4_braced")
