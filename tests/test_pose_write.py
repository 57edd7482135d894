"""``bracing pose SCENARIO --q=... --write FILE.toml`` writes a complete scenario that every
command runs as it is (issue 15, item 9).

The written file is read back with ``tomllib`` (not the writer's code) and run by the commands
as a user types them, from another folder; the run's physics is checked against what the pose
asked (the brace on its surface, its force), not against the writer.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from own_arms import telescope_arm_urdf

from bracing.scenario import from_dict, load_scenario, scenario_names

EXE = Path(sys.executable).with_name("bracing")
UR10 = ["--robot", "ur10", "--brace", "forearm_link+[0,0,0.5]", "--hand", "tool0"]
UR10_Q = "0,-1.0,1.2,1.75,-1.0,-1.5"
TELE = ["--robot", "arms/tele.urdf", "--brace", "elbow", "--hand", "tool"]
TELE_Q = "-1.0,-1.017,0.2,1.717,2.3"


def _bracing(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(EXE), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600)


def _ok(proc: subprocess.CompletedProcess[str]) -> str:
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    return proc.stdout


@pytest.mark.slow
def test_a_spatial_arm_from_its_pose_runs_through_every_command(tmp_path: Path) -> None:
    """UR10 (example-robot-data, never used by the tests before) from the UR5 table scenario,
    its forearm braced at 0.5 m along the link: pose -> write -> simulate braced and free ->
    replay --html -> optimize -> brace-map, each on the file as written (before: "unrecognized
    arguments: --write")."""
    study, elsewhere = tmp_path / "study", tmp_path / "elsewhere"
    study.mkdir()
    elsewhere.mkdir()
    out = json.loads(_ok(_bracing("pose", "ur5_table_braced", *UR10, "--q", UR10_Q, "--write",
                                  "ur10_table.toml", "--json", cwd=study)))
    path = study / "ur10_table.toml"
    assert out["written"] == "ur10_table.toml"
    text = path.read_text()
    assert text.startswith("# generator: bracing ")
    data = tomllib.loads(text)
    assert data["robot"] == "ur10" and data["initial_q_rad"] == [float(x) for x in
                                                                  UR10_Q.split(",")]
    assert data["braces"][0]["link"] == "forearm_link" and "frame" not in data["braces"][0]
    assert data["braces"][0]["point_m"] == [0.0, 0.0, 0.5]
    assert data["braces"][0]["initial_m"] == out["braces"][0] == data["braces"][0]["target_m"]
    assert data["hand"]["initial_m"] == out["hand"] == data["target"]["center_m"]
    assert data["hand_frame"] == "tool0" and data["mode"] == "braced"
    file = str(path)
    braced = json.loads(_ok(_bracing("simulate", file, "--set", "duration_s=4", "--json",
                                     cwd=elsewhere)))
    assert braced["stop_reason"] is None and braced["max_constraint_violation_m"] < 1e-9
    assert abs(braced["mean_fn_N"] - data["braces"][0]["fn_desired_N"]) < 3.0
    free = json.loads(_ok(_bracing("simulate", file, "--set", "duration_s=4", "--set",
                                   "mode=free", "--json", cwd=elsewhere)))
    assert free["stop_reason"] is None and free["energy_J"] > braced["energy_J"]
    assert "wrote ur10.html" in _ok(_bracing("replay", file, "--twin", "--set", "duration_s=1",
                                             "--html", "ur10.html", cwd=elsewhere))
    best = json.loads(_ok(_bracing(
        "optimize", file, "--vary", "braces.0.fn_desired_N=30:90", "--scan", "3",
        "--max-evaluations", "3", "--set", "duration_s=4", "--workers", "1", "--no-progress",
        "--json", cwd=elsewhere)))
    assert 30.0 <= best["best"]["braces.0.fn_desired_N"] <= 90.0
    _ok(_bracing("brace-map", "--scenario", file, "--payloads", "0", "--scan", "3",
                 "--max-evaluations", "3", "--set", "duration_s=4", "--out", "ur10.parquet",
                 "--workers", "1", "--no-progress", cwd=elsewhere))
    assert (elsewhere / "ur10.parquet").stat().st_size > 0


def test_an_own_arms_file_moves_with_its_urdf(tmp_path: Path) -> None:
    """The telescoping arm (a prismatic joint) written beside its URDF holds the URDF's path
    relative to the file; the folder moved elsewhere still runs braced and free."""
    study = tmp_path / "study"
    (study / "arms").mkdir(parents=True)
    (study / "arms" / "tele.urdf").write_text(telescope_arm_urdf())
    _ok(_bracing("pose", "fig4_braced", *TELE, f"--q={TELE_Q}", "--write", "tele.toml",
                 cwd=study))
    assert tomllib.loads((study / "tele.toml").read_text())["robot"] == "arms/tele.urdf"
    shutil.move(study, tmp_path / "moved")
    for mode in ("braced", "free"):
        summary = json.loads(_ok(_bracing("simulate", "moved/tele.toml", "--set",
                                          "duration_s=2", "--set", f"mode={mode}", "--json",
                                          cwd=tmp_path)))
        assert summary["stop_reason"] is None and summary["mode"] == mode


def test_write_refuses_a_users_file_and_what_cannot_run(tmp_path: Path) -> None:
    """A user's file is left as it was; a non-TOML name and a pose whose circle is out of reach
    of the links from the brace write nothing; bracing's own file is written again."""
    mine = tmp_path / "mine.toml"
    mine.write_text("# my notes\n")
    args = ["pose", "fig4_braced", "--q=-0.41,-2.32,2.73,-1.57"]
    proc = _bracing(*args, "--write", "mine.toml", cwd=tmp_path)
    assert proc.returncode == 2 and "--write: 'mine.toml' is a file that bracing did not write" \
        in proc.stderr and mine.read_text() == "# my notes\n"
    proc = _bracing(*args, "--write", "x.json", cwd=tmp_path)
    assert proc.returncode == 2 and "expected a .toml file" in proc.stderr
    proc = _bracing(*args, "--set", "target.radius_m=0.9", "--write", "far.toml", cwd=tmp_path)
    assert proc.returncode == 2 and "--write: the scenario at --q does not run braced" in \
        proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "far.toml").exists()
    _ok(_bracing(*args, "--write", "again.toml", cwd=tmp_path))
    _ok(_bracing("pose", "fig4_braced", "--q=-0.4,-2.32,2.73,-1.57", "--write", "again.toml",
                 cwd=tmp_path))
    assert tomllib.loads((tmp_path / "again.toml").read_text())["initial_q_rad"][0] == -0.4


@pytest.mark.parametrize("name", scenario_names())
def test_every_scenario_round_trips_through_the_writer(name: str) -> None:
    """What the writer makes of a scenario reads back (tomllib) as the same scenario; a
    description with quotes, a backslash, a newline, DEL and non-ASCII survives too."""
    from bracing.commands.pose import toml_text

    sc = load_scenario(name, ['description="a \\"quoted\\" \\\\ line\\nand DEL \\u007f, é"'])
    assert from_dict(tomllib.loads(toml_text(sc.to_dict(), "a header"))) == sc


def test_a_working_folder_path_is_kept_when_the_file_goes_elsewhere(tmp_path: Path) -> None:
    """``--set robot=tele.urdf`` is the working folder's file; written into a folder that does
    not hold it, the file names it by its absolute path and runs from anywhere."""
    (tmp_path / "tele.urdf").write_text(telescope_arm_urdf())
    (tmp_path / "out").mkdir()
    _ok(_bracing("pose", "fig4_braced", "--set", "robot=tele.urdf", "--brace", "elbow",
                 "--hand", "tool", f"--q={TELE_Q}", "--write", "out/x.toml", cwd=tmp_path))
    assert tomllib.loads((tmp_path / "out" / "x.toml").read_text())["robot"] == \
        str(tmp_path / "tele.urdf")
    _ok(_bracing("simulate", "x.toml", "--set", "duration_s=1", "--quiet", cwd=tmp_path / "out"))
