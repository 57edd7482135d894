"""What a new user meets first (issue "Trust at first contact", items 1, 4, 12, 14): the README's
Python API called twice, and after other imports; the README's own-URDF command on a URDF with
other frame names and no payload frame; 2-D inputs shown as 2-D in errors; results as pandas."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bracing.arms import planar_arm_urdf
from bracing.cli import main
from bracing.errors import UnreachableError
from bracing.scenario import load_scenario
from bracing.simulation import Simulation

API = """
import bracing
{first}
sc = bracing.load_scenario("fig4_braced", ["duration_s=0.2"])
for _ in range(2):
    res = bracing.simulate(sc)
    assert res.summary()["sim_time_s"] == 0.2
    assert callable(bracing.simulate) and callable(bracing.load_scenario)
print("ok")
"""


@pytest.mark.parametrize("first", ["", "from bracing.replay import show",
                                   "import bracing.simulation, bracing.result, bracing.io"])
def test_the_readme_api_stays_callable_whatever_came_first(first: str) -> None:
    out = subprocess.run([sys.executable, "-c", API.format(first=first)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


def _my_arm(tmp_path: Path) -> Path:
    """The paper's arm with its own frame names and no payload link."""
    xml = planar_arm_urdf().replace('"elbow"', '"my_elbow"').replace('"hand"', '"my_tool"')
    start = xml.index('  <link name="payload">')
    end = xml.index("</joint>", xml.index('<joint name="payload_joint"')) + len("</joint>")
    xml = xml[:start] + xml[end:]
    path = tmp_path / "my_arm.urdf"
    path.write_text(xml)
    assert "payload" not in xml
    return path


def test_the_readme_own_urdf_command_runs_as_written(tmp_path: Path) -> None:
    urdf = _my_arm(tmp_path)
    out = tmp_path / "run"
    rc = main(["simulate", "fig4_braced", "--robot", str(urdf), "--brace", "my_elbow",
               "--hand", "my_tool", "--quiet", "--set", "duration_s=1", "--out", str(out)])
    assert rc == 0 and (out / "summary.json").is_file()
    # the payload sits at the hand point: the same run as the paper's arm with its payload frame
    mine = Simulation(load_scenario("fig4_braced", [
        f'robot="{urdf}"', 'braces.0.frame="my_elbow"', 'hand_frame="my_tool"',
        "duration_s=1", "payload_kg=0.6"])).run(engine="python")
    paper = Simulation(load_scenario("fig4_braced", ["duration_s=1", "payload_kg=0.6"])).run(
        engine="python")
    assert np.allclose(mine.energy_in, paper.energy_in, rtol=1e-9, atol=1e-9)


def test_payload_frame_names_another_frame(tmp_path: Path,
                                           capfd: pytest.CaptureFixture[str]) -> None:
    urdf = _my_arm(tmp_path)
    base = ["simulate", "fig4_braced", "--robot", str(urdf), "--brace", "my_elbow", "--hand",
            "my_tool", "--quiet", "--set", "duration_s=0.2"]
    assert main([*base, "--payload-frame", "tip3"]) == 0
    assert main([*base, "--payload-frame", "nowhere"]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "payload_frame: no frame 'nowhere'" in err[0]


def test_a_free_run_does_not_need_its_brace_where_the_scenario_puts_it(tmp_path: Path) -> None:
    """The brace's initial position out of reach for this arm: a braced run is refused, the free
    run places the hand alone and runs."""
    sets = ["braces.0.initial_m=[3.0,0.0]", "braces.0.target_m=[3.0,0.0]", "duration_s=0.5"]
    with pytest.raises(UnreachableError):
        Simulation(load_scenario("fig4_braced", sets))
    res = Simulation(load_scenario("fig4_free", sets)).run(engine="python")
    assert res.stop_reason is None and res.summary()["final_hand_error_m"] < 0.1
    # and a free run on a URDF whose brace frame does not exist
    urdf = _my_arm(tmp_path)
    assert main(["simulate", "fig4_free", "--robot", str(urdf), "--hand", "my_tool", "--quiet",
                 "--set", "duration_s=0.2"]) == 0


def test_a_scenario_for_another_arm_names_every_per_joint_list_at_once(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    """The UR5 scenario (6 joints) run on the 7-joint xArm: one line naming each list that has
    the wrong length, with what to give instead; nothing written."""
    out = tmp_path / "run"
    rc = main(["simulate", "ur5_table_braced", "--robot", "xarm7", "--brace", "link4",
               "--hand", "link_eef", "--out", str(out)])
    err = capfd.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err
    for name in ("motor.k", "motor.dm", "ik_seed_q_rad"):
        assert name in err
    assert "6 values each" in err and "has 7 joints" in err and "--set motor.k=30" in err
    assert not out.exists()
    # what the message says to do gets past the lists (to the next check, the task's reach)
    rc = main(["simulate", "ur5_table_braced", "--robot", "xarm7", "--brace", "link4",
               "--hand", "link_eef", "--set", "motor.k=30", "--set", "motor.dm=0.001",
               "--set", "ik_seed_q_rad=[]", "--out", str(out)])
    err = capfd.readouterr().err
    assert rc == 2 and "values each" not in err and "out of reach" in err


def test_errors_show_2d_inputs_as_the_user_wrote_them(capfd: pytest.CaptureFixture[str]) -> None:
    rc = main(["simulate", "fig4_braced", "--set", "hand.initial_m=[0.9,2.5]"])
    err = capfd.readouterr().err
    assert rc == 2 and "[0.9, 2.5]" in err and "[0.0, 0.9, 2.5]" not in err
    rc = main(["simulate", "fig4_braced", "--set", "target.radius_m=20"])
    err = capfd.readouterr().err
    assert rc == 2 and "circle" in err and "[0.4, 0.0]" in err


def test_results_as_a_dataframe_with_units() -> None:
    res = Simulation(load_scenario("fig4_braced", ["duration_s=0.5"])).run(engine="python")
    df = res.to_frame()
    assert len(df) == len(res.t)
    for col in ("t_s", "q1_rad", "dq4_rad_per_s", "i1_A", "v1_V", "fn1_N", "hand_y_m",
                "hand_z_d_m", "brace1_y_m", "C1_m", "E_J", "loss_resistive_J", "payload_kg"):
        assert col in df.columns, col
    assert np.allclose(df["E_J"], res.energy_in.sum(axis=1))
    assert isinstance(res.summary(), dict) and isinstance(res.events, list)
