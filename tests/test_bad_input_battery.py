"""The bad-input battery of issue #5 (item 7), beyond the cases of ``test_bad_input.py``: brace
points on the base or off their surface for good, hand frames that are brace frames, the
``--robot/--brace/--hand`` flags, spatial-arm fields, and values written in scenario *files*
(NaN, infinity, wrong types, unknown names) rather than given with ``--set``.

Each case runs ``bracing simulate`` in-process with the file descriptors captured and checks, with
the helper of ``test_bad_input.py``: exit status 2, one line ``bracing: error: ...`` that names
what is wrong, no traceback, and no output folder (nor a temporary one) left behind.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import check_one_line_error, run_cli

from bracing.cli import main
from bracing.errors import InvalidFrame, SingularBrace, UnreachableError
from bracing.model import BracePointSpec, RobotModel
from bracing.scenario import load_scenario
from bracing.simulation import Simulation

SHORT = ["--set", "duration_s=0.05"]

# case id -> (scenario, extra CLI arguments, substrings the one-line message must contain)
CASES: dict[str, tuple[str, list[str], list[str]]] = {
    # brace points that no joint moves, or that can never lie on their surface
    "brace_frame_on_base": ("fig4_braced", ["--brace", "base_link"],
                            ["braces[0]", "base_link", "fixed base", "no joint moves it"]),
    "brace_link_point_on_base": ("fig4_braced", ["--brace", "base_link+[0,0,0.1]"],
                                 ["braces[0]", "base_link", "fixed base"]),
    "brace_surface_out_of_reach": (
        "fig4_braced", ["--set", "braces.0.surface_offset_m=2.5",
                        "--set", "braces.0.initial_m=[0.4,2.5]"],
        ["braces[0]", "'elbow'", "cannot be on its surface", "2.500 m", "1.000 m"]),
    "brace_normal_out_of_the_arm_plane": (
        "fig4_braced", ["--set", "braces.0.normal=[1,0,0]"],
        ["braces[0].normal", "perpendicular", "y-z plane", "'elbow'"]),
    "brace_frame_and_link_both": ("fig4_braced", ["--set", 'braces.0.link="link2"'],
                                  ["braces[0]", "either 'frame' or 'link'"]),
    "brace_listed_twice": ("planar6r_two_braces", ["--brace", "elbow,elbow"],
                           ["braces", "listed twice"]),
    "brace_axes_out_of_range": ("fig4_braced", ["--set", "braces.0.axes=[5]"],
                                ["braces[0].axes", "0 (x), 1 (y), 2 (z)"]),
    # the hand frame
    "hand_is_the_brace_frame": ("fig4_braced", ["--hand", "elbow"],
                                ["braces[0].frame", "'elbow'", "hand frame", "must differ"]),
    "hand_at_the_brace_point": ("fig4_braced", ["--hand", "tip2"],       # tip2 == elbow
                                ["braces[0].frame", "'elbow'", "hand frame 'tip2'"]),
    "hand_on_base": ("fig4_braced", ["--hand", "base_link"],
                     ["hand_frame", "base_link", "fixed base"]),
    "hand_offset_malformed": ("ur5_table_braced", ["--hand", "tool0+[0,0.1]"],
                              ["--hand", "NAME+[x,y,z]"]),
    # the --robot / --brace flags
    "robot_unknown_name": ("fig4_braced", ["--robot", "nosuchbot"],
                           ["robot", "nosuchbot", "allowed", "planar6r", "erd:ur5"]),
    "robot_not_urdf": ("fig4_braced", ["--robot", "{html}"],
                       ["robot", "does not parse", "<html>"]),
    "robot_without_the_frames": ("fig4_braced", ["--robot", "ur5"],
                                 ["hand_frame", "no frame 'hand'", "'ur5'", "frames are",
                                  "'tool0'"]),
    "brace_link_does_not_exist": ("fig4_braced", ["--brace", "link9+[0,0,0.1]"],
                                  ["braces[0].link", "link9", "links are", "'link2'"]),
    "brace_count_mismatch": ("fig4_braced", ["--brace", "elbow,wrist"],
                             ["--brace", "1 brace point", "got 2"]),
    "brace_offset_malformed": ("fig4_braced", ["--brace", "link2+[0,0]"],
                               ["--brace", "NAME+[x,y,z]"]),
    "locked_joint_does_not_exist": ("fig4_braced", ["--set", 'locked_joints=["nojoint"]'],
                                    ["locked_joints", "nojoint", "joints are", "joint1"]),
    # spatial arms and the initial pose
    "spatial_arm_given_planar_coordinates": (
        "ur5_table_braced", ["--set", "braces.0.initial_m=[0.6,0.32]"],
        ["braces[0].initial_m", "spatial", "3 coordinates"]),
    "spatial_circle_axes_not_orthonormal": ("ur5_table_braced", ["--set", "target.u=[1,1,0]"],
                                            ["target.u", "orthonormal"]),
    "ik_seed_wrong_length": ("ur5_table_braced", ["--set", "ik_seed_q_rad=[0,0]"],
                             ["ik_seed_q_rad", "6 angles", "ur5", "got 2"]),
    "initial_q_outside_limits": ("fig4_braced", ["--set", "initial_q_rad=[7,0,0,0]"],
                                 ["initial_q_rad[0]", "outside the limits", "joint1"]),
    "brace_out_of_reach": ("ur5_table_braced", ["--set", "braces.0.initial_m=[1.5,0.0,0.32]"],
                           ["braces[0].initial_m", "[1.5, 0.0, 0.32]", "out of reach"]),
    "hand_out_of_reach_together": (
        "ur5_table_braced", ["--hand", "tool0"],    # on the flange axis: two wrist joints left
        ["hand.initial_m", "out of reach together with braces[0].initial_m", "misses by"]),
    "lift_off_gap_not_positive": ("lift_off_fast_circle", ["--set", "lift_off_gap_m=0"],
                                  ["lift_off_gap_m", "> 0"]),
    # values written in a scenario file (TOML), not given with --set
    "file_nan_value": ("{file}", ["payload_kg = nan"], ["payload_kg", "finite", "nan"]),
    "file_infinite_in_a_list": ("{file}", ["[hand]", "initial_m = [inf, 0.5]"],
                                ["hand.initial_m[0]", "finite", "inf"]),
    "file_infinite_brace_point": ("{file}", ["[[braces]]", 'frame = "elbow"',
                                             "initial_m = [0.4, -inf]"],
                                  ["braces[0].initial_m", "finite"]),
    "file_wrong_type": ("{file}", ['duration_s = "long"'], ["duration_s", "number", "'long'"]),
    "file_wrong_type_table": ("{file}", ["hand = 3"], ["hand", "must be a table"]),
    "file_wrong_type_in_list": ("{file}", ['locked_joints = ["joint1", 2]'],
                                ["locked_joints[1]", "string"]),
    "file_unknown_field": ("{file}", ['robott = "ur5"'], ["robott", "unknown field", "robot"]),
    "file_unknown_nested_field": ("{file}", ["[[braces]]", 'frame = "elbow"', "kpp = 3"],
                                  ["braces[0].kpp", "unknown field", "kp"]),
    "file_does_not_parse": ("{file}", ["duration_s = = 3"], ["scenario", "does not parse"]),
}


def _argv(case: str, tmp_path: Path, out_dir: Path) -> list[str]:
    scenario, extra, _ = CASES[case]
    html = tmp_path / "page.urdf"
    html.write_text("<html><body>not a robot</body></html>\n")
    if scenario == "{file}":        # a scenario file of a few lines, the rest default
        path = tmp_path / "bad.toml"
        path.write_text("\n".join(extra) + "\n")
        scenario, extra = str(path), []
    extra = [a.format(html=html) for a in extra]
    return ["simulate", scenario, "--quiet", "--out", str(out_dir), *SHORT, *extra]


@pytest.mark.parametrize("case", list(CASES))
def test_cli_refuses(case: str, tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    out_dir = tmp_path / "out"
    rc, out, err = run_cli(_argv(case, tmp_path, out_dir), capfd)
    print(check_one_line_error(rc, out, err, CASES[case][2], out_dir))


def test_an_existing_output_folder_survives_a_refused_run(tmp_path: Path,
                                                          capfd: pytest.CaptureFixture[str]
                                                          ) -> None:
    """A bad rerun into a folder that holds an earlier run leaves that run untouched."""
    out_dir = tmp_path / "out"
    assert main(["simulate", "fig4_braced", "--quiet", "--out", str(out_dir), *SHORT]) == 0
    before = {p.name: p.read_bytes() for p in out_dir.iterdir()}
    capfd.readouterr()
    assert main(["simulate", "fig4_braced", "--quiet", "--out", str(out_dir), *SHORT,
                 "--hand", "elbow"]) == 2
    assert {p.name: p.read_bytes() for p in out_dir.iterdir()} == before
    assert not list(tmp_path.glob(".out*"))


# ------------------------------------------------------------------------------ Python API
def test_api_error_types() -> None:
    with pytest.raises(SingularBrace, match="fixed base"):
        RobotModel("planar4r", "hand", [BracePointSpec(frame="base_link")])
    with pytest.raises(InvalidFrame, match="must differ"):
        RobotModel("planar4r", "elbow", [BracePointSpec(frame="elbow")])
    with pytest.raises(InvalidFrame, match="fixed base"):
        RobotModel("planar4r", "base_link")
    with pytest.raises(SingularBrace, match="perpendicular"):
        Simulation(load_scenario("fig4_braced", ["braces.0.normal=[1,0,0]"]))
    with pytest.raises(UnreachableError, match="cannot be on its surface"):
        Simulation(load_scenario("fig4_braced", ["braces.0.surface_offset_m=-2.5",
                                                 "braces.0.initial_m=[0.4,-2.5]"]))
