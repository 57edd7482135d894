"""The study commands on arms of a user's own (issue 15, items 1, 2 and 4): a 3-link arm in the
x-z plane with a continuous joint, on a pedestal 0.3 m above the table its link 1 braces on,
and a 5-joint arm whose link 2 telescopes (a prismatic joint, 0-0.3 m).

Each optimum is checked against an independent route: a fine grid of plain runs
(:class:`bracing.simulation.Simulation`, not the optimiser), and the reach and the flat rule
against the geometry computed here from the URDF numbers and a Pinocchio model parsed from the
URDF text.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from bracing.arms import carriage_arm_urdf, planar_arm_urdf
from bracing.cli import main
from bracing.errors import InvalidFrame, InvalidURDF, ScenarioError, SingularBrace
from bracing.evaluate import (
    PointOutcome,
    Status,
    build,
    evaluate,
    flat_rule_applies,
    pre_run_status,
    status_of_build_error,
)
from bracing.ik import chain_reach
from bracing.model import BracePointSpec, RobotModel
from bracing.scenario import load_scenario
from bracing.simulation import Simulation

#: the telescoping arm: link 1 and the outer tube of link 2 0.3 m, the inner tube slides out
#: 0-0.3 m, then two 0.4 m links to the hand
L1, L2, TRAVEL, L3, L4 = 0.3, 0.3, 0.3, 0.4, 0.4
#: the x-z arm: three 0.5 m links, its shoulder 0.3 m above the table
XZ_L, PEDESTAL = 0.5, 0.3
YD2 = "braces.0.target_m.0,braces.0.initial_m.0"


def _rod(name: str, mass: float, length: float) -> str:
    i = mass * length**2 / 12.0
    return (f'<link name="{name}"><inertial><origin xyz="0 0 {length / 2}"/><mass value="{mass}"/>'
            f'<inertia ixx="{i}" iyy="{i}" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial></link>')


def _joint(name: str, kind: str, parent: str, child: str, z: float) -> str:
    axis, limit = (("0 0 1", '<limit lower="0" upper="0.3" effort="500" velocity="2"/>')
                   if kind == "prismatic" else
                   ("1 0 0", '<limit lower="-6.28" upper="6.28" effort="200" velocity="20"/>'))
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0 0 {z}"/><axis xyz="{axis}"/>{limit}</joint>')


def _marker(name: str, parent: str, z: float) -> str:
    return (f'<link name="{name}"/><joint name="{name}_joint" type="fixed">'
            f'<parent link="{parent}"/><child link="{name}"/><origin xyz="0 0 {z}"/></joint>')


def telescope_urdf() -> str:
    """A 5-joint planar arm (y-z plane) whose link 2 telescopes; ``elbow`` at its inner tube's
    tip (0.3 m from joint 2 retracted, 0.6 m out), ``hand`` at the tip of link 4."""
    return "\n".join([
        '<?xml version="1.0"?><robot name="telescope5">', '<link name="base_link"/>',
        _rod("link1", 1.0, L1), _joint("j1", "revolute", "base_link", "link1", 0.0),
        _rod("link2", 1.0, L2), _joint("j2", "revolute", "link1", "link2", L1),
        _rod("slider", 0.5, L2), _joint("j3", "prismatic", "link2", "slider", 0.0),
        _marker("elbow", "slider", L2),
        _rod("link3", 1.0, L3), _joint("j4", "revolute", "slider", "link3", L2),
        _rod("link4", 1.0, L4), _joint("j5", "revolute", "link3", "link4", L3),
        _marker("hand", "link4", L4), "</robot>"])


def _scenario(robot: Path, mode: str, brace: str, extra: str = "") -> str:
    return f'''robot = "{robot}"
mode = "{mode}"
duration_s = 10.0
output_dt_s = 0.02
{brace}
[numerics]
energy_start_s = 3.0
{extra}'''


@pytest.fixture(scope="module")
def arms(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The two arms, braced and free, as scenario files."""
    d = tmp_path_factory.mktemp("own_arms")
    (d / "telescope5.urdf").write_text(telescope_urdf())
    (d / "xz3.urdf").write_text(planar_arm_urdf(
        masses=(1.0, 1.0, 1.0), lengths=(XZ_L,) * 3, axis=(0.0, 1.0, 0.0), payload_kg=0.0,
        joint_types=["revolute", "continuous", "revolute"], name="xz3"))
    tele = '''[[braces]]
frame = "elbow"
normal = [0.0, 0.0, 1.0]
initial_m = [0.7, 0.0]
target_m = [0.7, 0.0]
fn_desired_N = 20.0
[hand]
initial_m = [0.9, 0.4]
[target]
center_m = [0.9, 0.4]
radius_m = 0.1
period_s = 10.0'''
    x_tip = float(np.sqrt(XZ_L**2 - PEDESTAL**2))      # where link 1's tip meets the table
    xz = f'''[[braces]]
frame = "tip1"
normal = [0.0, 0.0, 1.0]
surface_offset_m = {-PEDESTAL}
initial_m = [{x_tip}, {-PEDESTAL}]
target_m = [{x_tip}, {-PEDESTAL}]
fn_desired_N = 20.0
[hand]
initial_m = [0.8, 0.3]
[target]
center_m = [0.8, 0.3]
radius_m = 0.1
period_s = 10.0'''
    out = {}
    for name, urdf, brace in (("telescope5", d / "telescope5.urdf", tele),
                              ("xz3", d / "xz3.urdf", xz)):
        for mode in ("braced", "free"):
            path = d / f"{name}_{mode}.toml"
            path.write_text(_scenario(urdf, mode, brace))
            out[f"{name}_{mode}"] = path
    out["dir"] = d
    return out


def _energy(scenario: Path, overrides: list[str]) -> float:
    res = Simulation(load_scenario(str(scenario), overrides)).run()
    assert res.stop_reason is None, res.stop_message
    return float(res.summary()["energy_after_3s_J"])


def _optimize(args: list[str], capfd: pytest.CaptureFixture[str]) -> tuple[int, dict, str]:  # type: ignore[type-arg]
    rc = main(["optimize", *args, "--workers", "1", "--no-progress", "--json"])
    out, err = capfd.readouterr()
    return rc, (json.loads(out) if rc == 0 else {}), err


# ------------------------------------------------------------------------- item 1: the reach
def test_every_reach_counts_the_travel_of_prismatic_joints(arms: dict[str, Path]) -> None:
    """The reach of a chain with slides is the summed link offsets plus each slide's travel,
    computed here from the URDF numbers (before: 0.600 m for the telescoping elbow)."""
    elbow_spec = [BracePointSpec(frame="elbow")]
    tele = RobotModel(str(arms["dir"] / "telescope5.urdf"), "hand", braces=elbow_spec)
    elbow, hand = tele.model.getFrameId("elbow"), tele.model.getFrameId("hand")
    assert chain_reach(tele, None, elbow) == pytest.approx(L1 + L2 + TRAVEL, abs=1e-12)
    assert chain_reach(tele, None, hand) == pytest.approx(L1 + L2 + TRAVEL + L3 + L4, abs=1e-12)
    assert chain_reach(tele, elbow, hand) == pytest.approx(L3 + L4, abs=1e-12)  # no slide between
    # a slide at the root (the carriage, +-1 m along y) moves the first joint's origin too
    path = arms["dir"] / "carriage.urdf"
    path.write_text(carriage_arm_urdf())
    cart = RobotModel(str(path), "hand", braces=elbow_spec)
    assert chain_reach(cart, None, cart.model.getFrameId("elbow")) == pytest.approx(1.0 + 2 * 0.5)
    # so the initial-pose IK places the telescoping elbow 0.7 m out (0.6 m retracted)
    sim = Simulation(load_scenario(str(arms["telescope5_braced"])))
    np.testing.assert_allclose(sim.robot.frame_position(sim.robot.q_of(sim.setup.q0), elbow),
                               [0.0, 0.7, 0.0], atol=1e-9)


# --------------------------------------------------------------------- item 1: the flat rule
def test_the_flat_rule_is_asked_only_where_the_chain_starts_on_the_surface(
        arms: dict[str, Path]) -> None:
    """The paper's arm (joint 1 on the floor) is asked it; the x-z arm, whose shoulder is 0.3 m
    above its table, and the UR5 on a table 0.23 m above its shoulder never are."""
    xz = build(str(arms["xz3_braced"]))
    assert not isinstance(xz, PointOutcome)
    # the pedestal, from the kinematics of a model parsed here: joint 1 is 0.3 m above the table
    model = pin.buildModelFromUrdf(str(arms["dir"] / "xz3.urdf"))
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    assert data.oMi[1].translation[2] - (-PEDESTAL) == pytest.approx(PEDESTAL)
    assert not flat_rule_applies(xz.setup) and pre_run_status(xz.setup) == ("", "")
    paper = build("fig16_base", ["braces.0.initial_m=[0.4,0.0]"])
    assert not isinstance(paper, PointOutcome) and flat_rule_applies(paper.setup)
    ur5 = build("ur5_table_braced", ["duration_s=1"])
    assert not isinstance(ur5, PointOutcome) and not flat_rule_applies(ur5.setup)


def test_a_telescoping_chain_is_flat_where_it_lies_straight_on_the_floor(
        arms: dict[str, Path]) -> None:
    """The rule on the slide's arm: flat where link 1 and the extended link 2 lie straight along
    the floor (at any extension), not flat where the IK lifts link 1 (before: every elbow past
    0.600 m was "flat")."""
    sc = str(arms["telescope5_braced"])
    ik = build(sc)
    assert not isinstance(ik, PointOutcome)
    model = pin.buildModelFromUrdf(str(arms["dir"] / "telescope5.urdf"))
    data = model.createData()
    pin.forwardKinematics(model, data, ik.robot.q_of(ik.setup.q0))
    assert data.oMi[2].translation[2] > 0.05          # joint 2, so link 1 off the floor
    assert pre_run_status(ik.setup) == ("", "")
    for slide in (0.1, TRAVEL):                       # straight on the floor, 0.7 and 0.9 m out
        reach = L1 + L2 + slide
        q = [-np.pi / 2, 0.0, slide, 2.0, 0.5]
        flat = build(sc, [f"initial_q_rad={q}", f"braces.0.initial_m=[{reach},0.0]",
                          f"braces.0.target_m=[{reach},0.0]"])
        assert not isinstance(flat, PointOutcome)
        status, why = pre_run_status(flat.setup)
        assert status == Status.FLAT, (slide, why)
        assert f"{reach:.3f} m long" in why and f"full reach {L1 + L2 + TRAVEL:.3f} m" in why


# ------------------------------------------------------------------- item 1: optimize on both
def test_optimize_runs_the_x_z_arm_and_finds_the_grid_optimum(
        arms: dict[str, Path], capfd: pytest.CaptureFixture[str]) -> None:
    """``optimize`` over f_nd on the pedestal arm (before: "no feasible point among 7 runs (7
    flat)"), its optimum against a 2.5 N grid of plain runs."""
    sc = arms["xz3_braced"]
    rc, res, err = _optimize([str(sc), "--vary", "braces.0.fn_desired_N=5:60"], capfd)
    assert rc == 0, err
    f_opt, e_opt = res["best"]["braces.0.fn_desired_N"], res["objective_value"]
    assert {h["status"] for h in res["history"]} == {"ok"}
    grid = np.arange(5.0, 60.0 + 1e-9, 2.5)
    energies = [_energy(sc, [f"braces.0.fn_desired_N={f}"]) for f in grid]
    k = int(np.argmin(energies))
    print(f"\nx-z arm: f_nd,opt {f_opt:.3f} N, E* {e_opt:.3f} J in {res['evaluations']} runs; "
          f"grid {grid[k]:.1f} N, {energies[k]:.3f} J")
    assert 0 < k < len(grid) - 1                      # an interior optimum
    assert abs(f_opt - grid[k]) <= 2.5
    assert e_opt <= energies[k] * (1 + 1e-3)
    assert res["at_bound"] == {"braces.0.fn_desired_N": None}


def test_optimize_moves_the_telescoping_elbow_past_its_retracted_reach(
        arms: dict[str, Path], capfd: pytest.CaptureFixture[str]) -> None:
    """``optimize`` over y_d2 on the slide's arm (before: the IK refused every y_d2 over 0.600 m,
    the optimum sat there), against a 1 cm grid of plain runs."""
    sc = arms["telescope5_braced"]
    rc, res, err = _optimize([str(sc), "--vary", f"{YD2}=0.5:0.85"], capfd)
    assert rc == 0, err
    y_opt, e_opt = res["best"]["braces.0.target_m.0"], res["objective_value"]
    grid = np.round(np.arange(0.60, 0.85 + 1e-9, 0.01), 6)
    energies = [_energy(sc, [f"braces.0.initial_m=[{y},0.0]", f"braces.0.target_m=[{y},0.0]"])
                for y in grid]
    k = int(np.argmin(energies))
    print(f"\ntelescoping arm: y_d2,opt {y_opt:.4f} m, E* {e_opt:.3f} J in {res['evaluations']} "
          f"runs; grid {grid[k]:.2f} m, {energies[k]:.3f} J")
    assert 0 < k < len(grid) - 1 and y_opt > L1 + L2 + 0.05
    assert abs(y_opt - grid[k]) <= 0.01
    assert e_opt <= energies[k] * (1 + 1e-3)


# ------------------------------------------------------------------------ item 2: the reason
def test_each_build_error_class_has_its_status_and_message() -> None:
    cases = [
        (['robot="no_such_arm.urdf"'], Status.BAD_INPUT, "no_such_arm.urdf"),
        (['braces.0.frame="no_such_frame"'], Status.BAD_INPUT, "no frame 'no_such_frame'"),
        (["braces.0.normal=[1.0,0.0,0.0]"], Status.SINGULAR, "perpendicular"),
        (["braces.0.initial_m=[3.0,0.0]", "braces.0.target_m=[3.0,0.0]"], Status.UNREACHABLE,
         "out of reach"),
        # an online brace's map is read when the problem is assembled (before: a traceback)
        (['braces.0.placement="online"', 'braces.0.map="no_such_map.parquet"'],
         Status.BAD_INPUT, "no_such_map.parquet"),
    ]
    for overrides, status, text in cases:
        out = evaluate("fig16_base", [*overrides, "duration_s=1"])
        assert out.status is status and text in out.reason, (overrides, out)
    assert status_of_build_error(InvalidURDF("x")) is Status.BAD_INPUT
    assert status_of_build_error(InvalidFrame("x")) is Status.BAD_INPUT
    assert status_of_build_error(ScenarioError("x")) is Status.BAD_INPUT
    assert status_of_build_error(SingularBrace("x")) is Status.SINGULAR


def test_a_study_of_a_missing_robot_says_so(arms: dict[str, Path],
                                            capfd: pytest.CaptureFixture[str]) -> None:
    """``optimize`` on a scenario whose robot file does not exist: exit 2 with the robot's own
    message in one line (before: "no feasible point among 7 runs (7 unreachable)")."""
    missing = arms["dir"] / "gone.urdf"
    rc, _, err = _optimize([str(arms["xz3_braced"]), "--set", f'robot="{missing}"',
                            "--vary", "braces.0.fn_desired_N=5:60"], capfd)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "robot:" in lines[0] and "gone.urdf" in lines[0]
    assert "unreachable" not in lines[0]


def test_mixed_infeasible_points_report_their_first_reasons(
        capfd: pytest.CaptureFixture[str]) -> None:
    """The statuses of a range with no feasible point, each with its first reason."""
    rc = main(["optimize", "fig16_base", "--vary", f"{YD2}=1.0:1.3", "--workers", "1",
               "--no-progress"])
    line = capfd.readouterr().err.strip()
    assert rc == 2 and "unreachable (first: braces[0].initial_m:" in line
    assert "flat (first: the links up to brace point 'elbow' lie flat" in line


# ------------------------------------------------------------------------- item 4: at a bound
def test_an_optimum_on_a_bound_is_reported_as_such(
        arms: dict[str, Path], capfd: pytest.CaptureFixture[str]) -> None:
    """f_nd in 5-15 N on the x-z arm: E* falls all the way to 15 N (the grid of plain runs says
    so), so the optimum is the upper bound: a warning line and ``at_bound`` "hi"."""
    sc = arms["xz3_braced"]
    grid = [_energy(sc, [f"braces.0.fn_desired_N={f}"]) for f in (12.5, 15.0, 17.5)]
    assert grid[0] > grid[1] > grid[2]                # still falling past the bound
    rc, res, err = _optimize([str(sc), "--vary", "braces.0.fn_desired_N=5:15"], capfd)
    assert rc == 0
    assert res["best"]["braces.0.fn_desired_N"] == pytest.approx(15.0, abs=0.05)
    assert res["at_bound"] == {"braces.0.fn_desired_N": "hi"}
    assert "on a bound" in res["message"]
    warn = [ln for ln in err.splitlines() if ln.startswith("bracing: warning:")]
    assert len(warn) == 1 and "upper bound of 5:15" in warn[0] and "widen the range" in warn[0]
    # the text output marks it too; a lower bound is "lo"
    assert main(["optimize", str(sc), "--vary", "braces.0.fn_desired_N=5:15", "--workers", "1",
                 "--no-progress"]) == 0
    text = capfd.readouterr()
    assert "(on the upper bound)" in text.out and "widen the range" in text.err
    rc, res, err = _optimize([str(sc), "--vary", "braces.0.fn_desired_N=40:60"], capfd)
    assert rc == 0 and res["at_bound"] == {"braces.0.fn_desired_N": "lo"}
    assert "lower bound of 40:60" in err


def test_own_arms_brace_and_free(arms: dict[str, Path]) -> None:
    """The two arms run braced and free to the end (the energies are the report's figures)."""
    for name in ("xz3", "telescope5"):
        braced, free = (_energy(arms[f"{name}_{mode}"], []) for mode in ("braced", "free"))
        print(f"\n{name}: E* braced {braced:.1f} J, free {free:.1f} J")
        assert braced > 0 and free > 0


def test_the_paper_arm_at_the_edge_of_its_range(capfd: pytest.CaptureFixture[str]) -> None:
    """Case A with no payload: E* still falls at y_d2 = 0.32 m (the plain runs say so), so the
    optimum of 0.25-0.32 m is its upper bound (before: "Solution found" and no at_bound)."""
    sets = ["duration_s=8", "target.center_m=[0.8,0.5]", "hand.initial_m=[0.8,0.5]"]
    energies = [_energy(Path("fig16_base"), [*sets, f"braces.0.initial_m=[{y},0.0]",
                                             f"braces.0.target_m=[{y},0.0]"])
                for y in (0.30, 0.32, 0.34)]
    assert energies[0] > energies[1] > energies[2]
    args = ["fig16_base", "--vary", f"{YD2}=0.25:0.32"]
    for s in sets:
        args += ["--set", s]
    rc, res, err = _optimize(args, capfd)
    assert rc == 0 and res["at_bound"] == {YD2: "hi"}
    assert res["best"]["braces.0.target_m.0"] == pytest.approx(0.32, abs=0.32 * 0.005)
    assert sum(ln.startswith("bracing: warning:") for ln in err.splitlines()) == 1
