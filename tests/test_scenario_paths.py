"""Paths inside a scenario file resolve relative to that file; packaged maps and scenarios are
found by name from any folder (issue 15, item 5).

Every command here runs as a user types it (``bracing ...`` in a subprocess) from a folder that
is neither the scenario's nor the checkout.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from own_arms import telescope_arm_urdf

from bracing.scenario import load_scenario

REPO = Path(__file__).resolve().parent.parent
EXE = Path(sys.executable).with_name("bracing")

#: the telescoping arm's own study: elbow braced on the floor at 0.79 m, hand on a circle
STUDY = """\
robot = "arms/telescope.urdf"
hand_frame = "tool"
duration_s = 1.0
initial_q_rad = [-1.0, -1.017, 0.2, 1.717, 2.3]

[[braces]]
frame = "elbow"
surface_offset_m = 0.000348914
initial_m = [0.787634334, 0.000348914]

[hand]
initial_m = [0.633053189, 0.257639459]

[target]
center_m = [0.633053189, 0.257639459]
"""


def _bracing(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(EXE), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


def _study(tmp_path: Path) -> tuple[Path, Path]:
    """(the study's folder with its scenario and URDF, another working folder)."""
    study, elsewhere = tmp_path / "study", tmp_path / "elsewhere"
    (study / "arms").mkdir(parents=True)
    elsewhere.mkdir()
    (study / "arms" / "telescope.urdf").write_text(telescope_arm_urdf())
    (study / "tele.toml").write_text(STUDY)
    return study, elsewhere


def test_a_robot_path_in_a_scenario_is_relative_to_its_file(tmp_path: Path) -> None:
    """The scenario names ``arms/telescope.urdf``, which is next to the file, not in the working
    folder: the run finds it (before: "URDF file 'arms/telescope.urdf' does not exist")."""
    study, elsewhere = _study(tmp_path)
    proc = _bracing("simulate", str(study / "tele.toml"), "--json", cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr
    assert load_scenario(str(study / "tele.toml")).robot == str(study / "arms" /
                                                                 "telescope.urdf")


def test_a_missing_robot_file_is_named_where_it_was_looked_for(tmp_path: Path) -> None:
    study, elsewhere = _study(tmp_path)
    (study / "arms" / "telescope.urdf").unlink()
    proc = _bracing("simulate", "../study/tele.toml", cwd=elsewhere)
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert str(study / "arms" / "telescope.urdf") in err and "does not exist" in err


def test_a_map_path_in_a_scenario_is_relative_to_its_file(tmp_path: Path) -> None:
    """pickup_online with its map copied next to a copy of the scenario, under another name:
    the online brace reads that file (before: "no file 'my_map.parquet'")."""
    folder, elsewhere = tmp_path / "mine", tmp_path / "elsewhere"
    folder.mkdir()
    elsewhere.mkdir()
    shutil.copy(REPO / "maps" / "case_a_z0.5.parquet", folder / "my_map.parquet")
    text = (REPO / "scenarios" / "pickup_online.toml").read_text()
    assert 'map = "maps/case_a_z0.5.parquet"' in text
    (folder / "online.toml").write_text(text.replace('map = "maps/case_a_z0.5.parquet"',
                                                     'map = "my_map.parquet"'))
    proc = _bracing("simulate", str(folder / "online.toml"), "--set", "duration_s=1", "--json",
                    cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr
    assert load_scenario(str(folder / "online.toml")).braces[0].map == str(folder /
                                                                          "my_map.parquet")


def test_a_packaged_scenario_resolves_its_paths_against_the_data_folder(tmp_path: Path) -> None:
    """pickup_online by name: its map is the packaged one, as an absolute path (before: the
    relative 'maps/case_a_z0.5.parquet', which only the checkout's working folder held)."""
    sc = load_scenario("pickup_online")
    assert Path(sc.braces[0].map).is_absolute()
    assert Path(sc.braces[0].map) == (REPO / "maps" / "case_a_z0.5.parquet").resolve()
    assert sc.robot == "planar4r"   # a name stays a name
    proc = _bracing("simulate", "pickup_online", "--set", "duration_s=1", "--json",
                    cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr


def test_a_checkout_relative_path_in_a_users_file_finds_the_packaged_file(tmp_path: Path) -> None:
    """A scenario copied out of the checkout that names ``robots/planar4r.urdf``: not next to
    the copy, so the packaged arm (the same file the name planar4r gives)."""
    text = (REPO / "scenarios" / "fig4_braced.toml").read_text()
    (tmp_path / "copy.toml").write_text(text.replace('robot = "planar4r"',
                                                     'robot = "robots/planar4r.urdf"'))
    sc = load_scenario(str(tmp_path / "copy.toml"))
    assert Path(sc.robot) == (REPO / "robots" / "planar4r.urdf").resolve()


def test_packaged_maps_and_scenarios_load_by_name_from_any_folder(tmp_path: Path) -> None:
    """The README's ``BraceMap.load("maps/...")`` from a folder without maps/ (before:
    MapError "no file"), the bare name too, and an explicit path still works; the values are the
    Parquet file's own (read with pyarrow, not through BraceMap)."""
    shutil.copy(REPO / "maps" / "case_a_z0.5.parquet", tmp_path / "local.parquet")
    code = """
from bracing.optimize import BraceMap
from bracing import load_scenario
a = BraceMap.load("maps/case_a_z0.5.parquet").frame["yd2_opt_m"].tolist()
b = BraceMap.load("case_a_z0.5").frame["yd2_opt_m"].tolist()
c = BraceMap.load("local.parquet").frame["yd2_opt_m"].tolist()
assert load_scenario("scenarios/fig4_braced.toml").name == "fig4_braced"
print(a == b == c, len(a))
print(*a)
"""
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    first, second = proc.stdout.splitlines()[:2]
    direct = pq.read_table(REPO / "maps" / "case_a_z0.5.parquet").column("yd2_opt_m").to_pylist()
    assert first == f"True {len(direct)}"
    assert np.allclose([float(x) for x in second.split()], direct, equal_nan=True)
