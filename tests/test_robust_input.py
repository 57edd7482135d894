"""One-line errors instead of tracebacks, hangs and misleading messages (issue 14, items 8 and 9).

Each item runs the user's own command (the ``bracing`` executable in a subprocess; the variants
of one item run ``bracing.cli.main`` in this process, which is the same code without the start-up)
and checks exit status 2, one line on stderr naming the field, no traceback:

- values nested thousands deep (``--set``, TOML and JSON scenario files): RecursionError before;
- a 200-joint chain: the inverse kinematics and the engine ran for minutes; now the engine's size
  bound answers at once and the inverse kinematics has a work bound of its own;
- control characters in names are shown escaped, never sent to the terminal;
- messages with a doubled table prefix, a literal ``braces[{k}]``, a zero joint axis reported as
  "the robot is spatial", ``hand.axes = [1, 1, 1]`` accepted (it selected y alone, thrice).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bracing.arms import planar_arm_urdf

EXE = Path(sys.executable).parent / "bracing"
DEEP = 5000


def bracing(*argv: str, cwd: Path | None = None, timeout: float = 120) -> tuple[int, str, str]:
    proc = subprocess.run([str(EXE), *argv], capture_output=True, text=True, timeout=timeout,
                          cwd=cwd)
    return proc.returncode, proc.stdout, proc.stderr


def in_process(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    """``bracing ARGV`` through :func:`bracing.cli.main` in this process."""
    from bracing.cli import main

    capsys.readouterr()
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def one_error_line(err: str) -> str:
    """The single ``bracing: error:`` line of ``err`` (fails on anything else)."""
    assert "Traceback" not in err, err[-2000:]
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("bracing: error: "), err[-2000:]
    return lines[0]


def nested(depth: int) -> str:
    return "[" * depth + "]" * depth


# ------------------------------------------------------------------------------ nesting
def test_a_set_value_nested_thousands_deep_is_one_line() -> None:
    status, out, err = bracing("simulate", "fig4_braced", "--set", f"motor.D={nested(DEEP)}")
    assert status == 2 and out == ""
    assert one_error_line(err) == (
        "bracing: error: --set motor.D: lists or tables nested too deeply to parse; no "
        "scenario field nests more than 16")


def test_a_set_value_nested_below_the_parsers_limit_names_its_depth(
        capsys: pytest.CaptureFixture[str]) -> None:
    status, _, err = in_process(capsys, "simulate", "fig4_braced", "--set",
                                f"braces.0.initial_m={nested(500)}")
    assert status == 2
    assert one_error_line(err) == (
        "bracing: error: --set braces.0.initial_m: lists or tables nested 500 levels; no "
        "scenario field nests more than 16")


FILES = {
    "toml dotted key": ("deep.toml", f"motor.D = {nested(DEEP)}\n", "motor.D", None),
    "toml table": ("deep.toml", f"[motor]\nD = {nested(DEEP)}\n", "motor.D", None),
    "toml inline table": ("deep.toml", f"motor = {{D = {nested(DEEP)}}}\n", "motor.D", None),
    "toml array of tables": ("deep.toml", '[[braces]]\nframe = "elbow"\n[[braces]]\n'
                             f"online_targets = {nested(DEEP)}\n", "braces[1].online_targets",
                             None),
    "toml nested inline tables": ("deep.toml", "hand.initial_m = " + "{a = " * 3000 + "1"
                                  + "}" * 3000 + "\n", "hand.initial_m", None),
    "toml 5000 dotted keys": ("deep.toml", "motor.D." + ".".join(["a"] * DEEP) + " = 1\n",
                              "motor.D", DEEP),
    "toml header 5000 deep": ("deep.toml", "[hand." + ".".join(["a"] * DEEP) + "]\nx = 1\n",
                              "hand.a", DEEP),
    "json list": ("deep.json", json.dumps({"motor": {"D": 0}}).replace("0", nested(DEEP)),
                  "motor.D", None),
    "json objects": ("deep.json", '{"braces": [{"initial_m": ' + '{"a": ' * DEEP + "1"
                     + "}" * DEEP + "}]}", "braces[0].initial_m", None),
    "json 40 deep": ("deep.json", '{"target": {"center_m": ' + nested(40) + "}}",
                     "target.center_m", 40),
}


@pytest.mark.parametrize("case", list(FILES))
def test_a_scenario_file_nested_thousands_deep_is_one_line(
        case: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    name, text, field, depth = FILES[case]
    (tmp_path / name).write_text(text)
    if case == "toml dotted key":   # the user's command, once
        status, out, err = bracing("simulate", name, "--json", cwd=tmp_path)
    else:
        monkeypatch.chdir(tmp_path)
        status, out, err = in_process(capsys, "simulate", name, "--json")
    assert status == 2 and out == ""
    levels = f"{depth} levels" if depth else "too deeply to parse"
    assert one_error_line(err) == (
        f"bracing: error: scenario: {name}: {field}: lists or tables nested {levels}; no "
        "scenario field nests more than 16")


def test_the_python_api_refuses_deep_data_in_one_message() -> None:
    from bracing.errors import ScenarioError
    from bracing.scenario import apply_overrides, from_dict, load_scenario

    deep: list = []   # 1 level
    for _ in range(DEEP - 1):
        deep = [deep]
    with pytest.raises(ScenarioError, match=r"^motor\.Kt: lists or tables nested 5000 levels"):
        from_dict({"motor": {"Kt": deep}})
    data = load_scenario("fig4_braced").to_dict()
    data["hand"]["kp"] = deep
    with pytest.raises(ScenarioError, match=r"^hand\.kp: lists or tables nested 5000 levels"):
        apply_overrides(data, ["duration_s=1"])


def test_a_long_value_is_shortened_in_its_message(capsys: pytest.CaptureFixture[str]) -> None:
    status, _, err = in_process(capsys, "simulate", "fig4_braced", "--set",
                                f'motor.D="{"x" * 100_000}"')
    assert status == 2
    line = one_error_line(err)
    assert line.startswith("bracing: error: motor.D: must be a number or a list of numbers, "
                           "got 'xxx") and len(line) < 300


# ------------------------------------------------------------------- a 200-joint chain
def chain(tmp_path: Path, n: int) -> Path:
    """A planar chain of n rods of 2 / n m (0.1 kg each: the axial inertia keeps the triangle
    inequality), its tips tip1..tipn, ``hand`` at the end."""
    path = tmp_path / f"chain{n}.urdf"
    path.write_text(planar_arm_urdf([0.1] * n, [2.0 / n] * n, name=f"chain{n}"))
    return path


def test_a_200_joint_chain_is_refused_at_once(tmp_path: Path) -> None:
    """Before: 2 minutes of inverse kinematics, then (with initial_q_rad) 3 min 20 s of CPU for
    0.2 s of simulated time. The run's size bound answers before either starts."""
    urdf = chain(tmp_path, 200)
    q = [0.0] * 200
    q[0], q[100] = np.pi / 2, -np.pi / 2      # links 1-100 on the floor, 101-200 straight up
    common = ["simulate", "fig4_braced", "--robot", str(urdf), "--brace", "tip100", "--hand",
              "hand"]
    expected = (f"bracing: error: robot: '{urdf}' has 200 joints; a run takes at most 64 (the "
                "work of an integration step grows as n^3 to n^4: about 24 ms at 64 joints, "
                "0.75 s at 128, and a 30 s run takes some 2000 steps); lock joints with "
                "locked_joints or use a smaller model")
    for extra in ([], ["--set", f"initial_q_rad={json.dumps(q)}", "--set",
                       "braces.0.initial_m=[-1.0,0.0]", "--set", "braces.0.target_m=[-1.0,0.0]",
                       "--set", "hand.initial_m=[-1.0,1.0]", "--set",
                       "target.center_m=[-1.0,0.8]"]):
        status, out, err = bracing(*common, *extra, timeout=90)
        assert status == 2 and out == ""
        assert one_error_line(err) == expected


def test_the_engines_refuse_a_problem_beyond_the_bound() -> None:
    from types import SimpleNamespace

    from bracing import engines
    from bracing.errors import InvalidParameter

    with pytest.raises(InvalidParameter, match=r"^robot: the problem has 65 joints; a run "
                                               r"takes at most 64"):
        engines.run(SimpleNamespace(n=65), "python")  # type: ignore[arg-type]
    engines.check_joint_count(64, "x")


@pytest.mark.slow   # 3-10 s: a 200-joint model's Data takes a second to make, its solves more
def test_the_inverse_kinematics_of_a_200_joint_chain_gives_up_within_its_bound(
        tmp_path: Path) -> None:
    """The brace at (0.4, 0) and the hand at (0.9, 0.5) with every joint on the 'up' side of its
    chord: before, 64 starts of up to 200 iterations and the search for the failing target (2
    minutes); now 1.5e6 / 200^2 = 37 iterations, and a message that says so."""
    from bracing.errors import IKBudgetExceeded
    from bracing.ik import IKTarget, solve_initial_pose
    from bracing.model import BracePointSpec, RobotModel

    robot = RobotModel(str(chain(tmp_path, 200)), "hand", [BracePointSpec(frame="tip100")])
    targets = [IKTarget("braces[0].initial_m", robot.brace_fids[0], np.array([0.0, 0.4, 0.0])),
               IKTarget("hand.initial_m", robot.hand_fid, np.array([0.0, 0.9, 0.5]))]
    basis = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(IKBudgetExceeded) as info:
        solve_initial_pose(robot, targets, basis, "up")
    assert str(info.value) == (
        "braces[0].initial_m, hand.initial_m: no pose on the 'up' branch found on this "
        "200-joint arm within the inverse kinematics' work bound (37 iterations from 1 "
        "starting pose, the seed then random ones within the joint limits; the bound is "
        "1.5e+06 / n^2 iterations); give the initial pose as initial_q_rad, 200 angles [rad]")


def test_the_command_on_a_64_joint_chain_names_initial_q_rad(tmp_path: Path) -> None:
    """The largest arm a run takes: its inverse kinematics gives up in a second (before: 25 s,
    then 'out of reach', which it is not), and the message says how to start it anyway."""
    urdf = chain(tmp_path, 64)
    status, out, err = bracing("simulate", "fig4_braced", "--robot", str(urdf), "--brace",
                               "tip32", "--hand", "hand", timeout=90)
    assert status == 2 and out == ""
    line = one_error_line(err)
    assert line.startswith("bracing: error: braces[0].initial_m, hand.initial_m: no pose on "
                           "the 'up' branch found on this 64-joint arm within the inverse "
                           "kinematics' work bound (366 iterations from ")
    assert line.endswith("give the initial pose as initial_q_rad, 64 angles [rad]")


def test_the_work_budget_counts_n_squared_per_iteration() -> None:
    from bracing.ik import IK_WORK_BUDGET, WorkBudget, _OutOfBudget

    budget = WorkBudget(10, 1000.0)
    for _ in range(10):
        budget.iterate()
    with pytest.raises(_OutOfBudget):
        budget.iterate()
    assert budget.iterations == 10
    # the whole search of a 7-joint arm with 4 targets fits: 64 + 16 per target starts of 200
    assert IK_WORK_BUDGET >= (64 + 16 * 4) * 200 * 7**2


# --------------------------------------------------------------------------- messages
def test_control_characters_in_a_scenario_name_are_escaped(tmp_path: Path) -> None:
    evil = "run\x1b]0;pwned\x07\x1b[31m\u202e"
    status, _, err = bracing("simulate", evil)
    assert status == 2
    line = one_error_line(err)
    assert "\x1b" not in line and "\x07" not in line and "\u202e" not in line
    assert line.startswith("bracing: error: scenario: 'run\\x1b]0;pwned\\x07\\x1b[31m\\u202e' "
                           "is neither a scenario name")
    bad = tmp_path / f"{evil}.toml"
    bad.write_text("duration_s = \n")
    status, _, err = bracing("simulate", str(bad))
    line = one_error_line(err)
    assert "\x1b" not in line and "scenario: run\\x1b]0;pwned\\x07\\x1b[31m\\u202e.toml does "\
        "not parse" in line


def test_the_progress_line_escapes_its_label() -> None:
    import io

    from bracing.progress import ProgressLine

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = Tty()
    bar = ProgressLine("a\x1b[2Jb", 1.0, stream)
    bar.update(1.0)
    assert "\x1b" not in stream.getvalue() and stream.getvalue().startswith("\ra\\x1b[2Jb: [")


def test_printable_keeps_text_and_escapes_controls() -> None:
    from bracing.errors import printable

    assert printable("Painlevé: y–z 0.5 m, ü") == "Painlevé: y–z 0.5 m, ü"
    assert printable("a\tb\x00c\x7fd\x9be\u2028f\U000e0001") == (
        "a\\tb\\x00c\\x7fd\\x9be\\u2028f\\U000e0001")


@pytest.mark.parametrize(("field", "value", "message"), [
    ("numerics.rtol", "2", "numerics.rtol: must be < 1, got 2.0"),
    ("numerics.atol", "0", "numerics.atol: must be > 0, got 0.0"),
    ("placement.speed_mps", "0", "placement.speed_mps: must be > 0, got 0.0"),
    ("estimator.max_kg", "0", "estimator.max_kg: must be > 0, got 0.0"),
    ("estimator.initial_kg", "-1", "estimator.initial_kg: must be >= 0 kg, got -1.0"),
])
def test_a_table_check_names_its_field_once(field: str, value: str, message: str,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    if field == "numerics.rtol":   # the user's command, once
        status, _, err = bracing("simulate", "fig4_braced", "--set", f"{field}={value}")
    else:
        status, _, err = in_process(capsys, "simulate", "fig4_braced", "--set",
                                    f"{field}={value}")
    assert status == 2
    assert one_error_line(err) == f"bracing: error: {message}"


def test_an_online_brace_without_a_map_names_its_index(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    status, _, err = bracing("simulate", "fig4_braced", "--set", "braces.0.placement=online")
    assert status == 2
    assert one_error_line(err) == (
        "bracing: error: braces[0].placement: 'online' needs braces[0].map (an optimal-brace "
        "map file) or braces[0].online_targets")
    monkeypatch.chdir(tmp_path)
    status, _, err = in_process(capsys, "simulate", "fig4_braced", "--set",
                                "braces.0.placement=online", "--set",
                                'braces.0.map="no_such_map.parquet"')
    assert status == 2
    assert one_error_line(err) == (
        "bracing: error: braces[0].map: no file 'no_such_map.parquet' (relative to the working "
        "folder, scenarios/ or the project)")


def test_a_zero_joint_axis_is_named(tmp_path: Path) -> None:
    xml = planar_arm_urdf()
    at = xml.index('<axis xyz="1 0 0"/>', xml.index('joint name="joint3"'))
    urdf = tmp_path / "zero_axis.urdf"
    urdf.write_text(xml[:at] + '<axis xyz="0 0 0"/>' + xml[at + len('<axis xyz="1 0 0"/>'):])
    status, _, err = bracing("simulate", "fig4_braced", "--robot", str(urdf))
    assert status == 2
    assert one_error_line(err) == (
        f"bracing: error: robot: joint 'joint3' of '{urdf}' has a zero axis (its <axis xyz> "
        "has no length), so it moves nothing; give it a direction, or lock it with "
        "locked_joints")


@pytest.mark.parametrize(("value", "message"), [
    ("[1,1,1]", "hand.axes: world axes as indices 0 (x), 1 (y), 2 (z), each at most once (not "
                "a mask: [1, 2] is y and z), or [] for the default; got [1, 1, 1]"),
    ("[3]", "hand.axes: world axes as indices 0 (x), 1 (y), 2 (z), each at most once (not a "
            "mask: [1, 2] is y and z), or [] for the default; got [3]"),
    ("[0]", "hand.axes: the arm moves in its y-z plane; it cannot move the hand along world "
            "axis 0; allowed: [1, 2] (or [] for the plane)"),
    ("[0,1,2]", "hand.axes: the arm moves in its y-z plane; it cannot move the hand along "
                "world axis 0; allowed: [1, 2] (or [] for the plane)"),
])
def test_hand_axes_are_distinct_indices_the_arm_can_move_along(
        value: str, message: str, capsys: pytest.CaptureFixture[str]) -> None:
    if value == "[1,1,1]":   # the user's command, once
        status, _, err = bracing("simulate", "fig4_braced", "--set", f"hand.axes={value}")
    else:
        status, _, err = in_process(capsys, "simulate", "fig4_braced", "--set",
                                    f"hand.axes={value}")
    assert status == 2
    assert one_error_line(err) == f"bracing: error: {message}"


def test_hand_axes_that_name_the_plane_change_nothing() -> None:
    """[2, 1] and [1, 2] are the plane of the paper's arm, as the default []: the same run."""
    from bracing.scenario import load_scenario
    from bracing.simulation import simulate

    base = ["duration_s=1"]
    ref = simulate(load_scenario("fig4_braced", base)).summary()["energy_J"]
    for axes in ("[1,2]", "[2,1]"):
        got = simulate(load_scenario("fig4_braced", [*base, f"hand.axes={axes}"]))
        assert got.summary()["energy_J"] == pytest.approx(ref, rel=1e-12)
