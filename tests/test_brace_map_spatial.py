"""The brace map of a spatial arm (issue 15, item 3) and lookups outside a map (item 11):
``bracing brace-map --scenario ur5_table_braced`` holds the optimal brace target in the table's
plane, both in-plane coordinates, per payload; the online placement reads it; older maps of
y_d2 still load; a query outside a map is an error, and an online brace whose payload leaves
its map says what it used instead.

The UR5's runs are shortened to 8 s (E* from 3 s to 8 s) and its box kept where the initial
pose exists (a refused pose costs ~1 s of IK search, a run ~35 ms); the map's optimum is held
against a 2.5 cm grid of plain runs over the same box.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bracing.brace_map import HOLDS_POINT, HOLDS_YD2, BraceMap, MapError
from bracing.cli import main
from bracing.errors import ScenarioError
from bracing.scenario import load_scenario
from bracing.simulation import Simulation

REPO = Path(__file__).resolve().parent.parent
UR5_SHORT = ["duration_s=8"]
BOX_X, BOX_Y = (0.50, 0.65), (-0.08, 0.07)     # [m], on the table z = 0.32 m
TABLE_Z = 0.32


def _ur5_energy(x: float, y: float, payload: float) -> float:
    sc = load_scenario("ur5_table_braced", [*UR5_SHORT, f"payload_kg={payload}",
                                            f"braces.0.target_m=[{x},{y},{TABLE_Z}]",
                                            f"braces.0.initial_m=[{x},{y},{TABLE_Z}]"])
    res = Simulation(sc).run()
    assert res.stop_reason is None, res.stop_message
    return float(res.summary()["energy_after_3s_J"])


@pytest.fixture(scope="module")
def ur5_map(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:  # type: ignore[type-arg]
    """The user's command on a small payload grid (before: every cell "infeasible (7
    unreachable)", y_d2 of the planar arm varied on the UR5)."""
    d = tmp_path_factory.mktemp("ur5_map")
    out = d / "ur5.parquet"
    args = ["brace-map", "--scenario", "ur5_table_braced", "--payloads", "0,0.5",
            f"--brace-x={BOX_X[0]}:{BOX_X[1]}", f"--brace-y={BOX_Y[0]}:{BOX_Y[1]}",
            "--out", str(out), "--workers", "2", "--no-progress", "--json"]
    for s in UR5_SHORT:
        args += ["--set", s]
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(args) == 0
    return out, json.loads(buf.getvalue())


@pytest.mark.slow
def test_the_ur5_map_holds_the_in_plane_optimum_of_each_payload(
        ur5_map: tuple[Path, dict]) -> None:  # type: ignore[type-arg]
    path, printed = ur5_map
    bmap = BraceMap.load(path)
    assert bmap.holds == HOLDS_POINT and list(bmap.payloads_kg) == [0.0, 0.5]
    np.testing.assert_allclose(bmap.center_m, [0.60, 0.08, 0.56])   # the scenario's centre
    prov = bmap.provenance
    assert prov["axes"] == ["x", "y"] and prov["ranges_m"] == {"x": list(BOX_X),
                                                               "y": list(BOX_Y)}
    assert prov["scan"] == 5 and prov["max_evaluations"] == 45
    print(f"\nUR5 map: {prov['runs']} runs in {prov['wall_time_s']} s on 2 workers")
    for row in bmap.frame.to_dict("records"):
        assert row["status"] == "ok" and row["evaluations"] <= 45
        assert row["brace_z_m"] == TABLE_Z                      # on the table
        history = json.loads(row["history"])
        assert len(history) == row["evaluations"]
        # the stored minimum is a plain run's E* at the stored point
        e = _ur5_energy(row["brace_x_m"], row["brace_y_m"], row["payload_kg"])
        assert e == pytest.approx(row["E_star_min_J"], rel=1e-9)
        print(f"  {row['payload_kg']:.1f} kg: brace ({row['brace_x_m']:.4f}, "
              f"{row['brace_y_m']:.4f}) m, E* {row['E_star_min_J']:.4f} J, "
              f"{row['evaluations']} runs, at_bound {row['at_bound']!r}")
    # an independent route at 0 kg: a 2.5 cm grid of plain runs over the same box
    xs = np.round(np.arange(BOX_X[0], BOX_X[1] + 1e-9, 0.025), 4)
    ys = np.round(np.arange(BOX_Y[0], BOX_Y[1] + 1e-9, 0.025), 4)
    grid = {(x, y): _ur5_energy(x, y, 0.0) for x in xs for y in ys}
    (gx, gy), e_grid = min(grid.items(), key=lambda kv: kv[1])
    cell = bmap.frame.iloc[0]
    print(f"  grid at 0 kg: ({gx}, {gy}) m, E* {e_grid:.4f} J ({len(grid)} runs)")
    assert BOX_X[0] < gx < BOX_X[1] and BOX_Y[0] < gy < BOX_Y[1]   # an interior optimum
    assert cell["E_star_min_J"] <= e_grid * (1 + 1e-3)
    assert abs(cell["brace_x_m"] - gx) <= 0.025 and abs(cell["brace_y_m"] - gy) <= 0.025
    assert cell["at_bound"] == ""
    assert [c["payload_kg"] for c in printed["cells"]] == [0.0, 0.5]


@pytest.mark.slow
def test_the_online_placement_follows_the_ur5_map(ur5_map: tuple[Path, dict]) -> None:  # type: ignore[type-arg]
    """A UR5 run with an online brace reading the map: the payload steps from 0 to 0.5 kg at
    4 s; the brace target goes from the map's 0 kg point to its 0.5 kg point, the brace point
    slides on the table."""
    path, _ = ur5_map
    bmap = BraceMap.load(path)
    sc = load_scenario("ur5_table_braced", [
        *UR5_SHORT, 'braces.0.placement="online"', f'braces.0.map="{path}"',
        "payload_schedule=[[0.0,0.0],[4.0,0.0],[4.2,0.5]]", "payload_kg=0",
        "placement.time_constant_s=0.1", "placement.speed_mps=0.2"])
    res = Simulation(sc).run()
    assert res.stop_reason is None, res.stop_message
    before, end = int(np.searchsorted(res.t, 3.9)), len(res.t) - 1
    np.testing.assert_allclose(res.brace_target[before, 0], bmap.point(0.0), atol=1e-4)
    np.testing.assert_allclose(res.brace_target[end, 0], bmap.point(0.5), atol=1e-4)
    assert np.max(np.abs(res.brace[:, 0, 2] - TABLE_Z)) <= 1e-9        # on the table
    # a planar arm refuses a map of brace points in one line
    with pytest.raises(ScenarioError, match=r"braces\[0\]\.map: the map holds brace points"):
        Simulation(load_scenario("pickup_online", [f'braces.0.map="{path}"'])).problem()
    # ... and a run at another centre is refused: the map says nothing there
    with pytest.raises(ScenarioError, match="made for the target centre"):
        Simulation(load_scenario("ur5_table_braced", [
            'braces.0.placement="online"', f'braces.0.map="{path}"',
            "target.center_m=[0.6,0.1,0.56]", "hand.initial_m=[0.6,0.1,0.56]"])).problem()


def test_maps_made_before_spatial_maps_load_as_y_d2_maps() -> None:
    for name in ("case_a_z0.5.parquet", "fig16_centres_0.8-1.0.parquet"):
        bmap = BraceMap.load(REPO / "maps" / name)
        assert bmap.holds == HOLDS_YD2 and "at_bound" not in bmap.frame.columns
        for row in bmap.frame.to_dict("records"):
            if row["status"] == "ok":
                assert bmap.target(row["center_y_m"], row["payload_kg"]) == row["yd2_opt_m"]
        with pytest.raises(MapError, match="holds y_d2 of a planar arm"):
            bmap.point(0.0)


def test_a_lookup_outside_the_map_is_an_error_in_one_line() -> None:
    """The issue's cases on the shipped map (0-1.2 kg at y_c = 0.8 m): 2 kg gave the 1.2 kg
    value, -0.1 kg was accepted."""
    bmap = BraceMap.load(REPO / "maps" / "case_a_z0.5.parquet")
    for yc, m, what in [(0.8, 2.0, "payload_kg = 2 kg is outside the map's 0-1.2 kg"),
                        (0.8, -0.1, "payload_kg = -0.1 kg is outside the map's 0-1.2 kg"),
                        (0.85, 0.4, "center_y_m = 0.85 m is outside the map's 0.8 m")]:
        with pytest.raises(MapError, match=what) as info:
            bmap.target(yc, m)
        assert "\n" not in str(info.value)
    assert bmap.target(0.8, 1.2) == float(bmap.frame["yd2_opt_m"].iloc[-1])
    import pandas as pd

    points = BraceMap(pd.DataFrame([
        {"center_x_m": 0.6, "center_y_m": 0.0, "center_z_m": 0.5, "payload_kg": m,
         "brace_x_m": 0.5 + m / 10, "brace_y_m": -m / 10, "brace_z_m": 0.3,
         "E_star_min_J": 10.0, "status": "ok"} for m in (0.0, 1.0)]))
    np.testing.assert_allclose(points.point(0.5), [0.55, -0.05, 0.3], atol=1e-15)
    for m in (1.5, -0.01):
        with pytest.raises(MapError, match="is outside the map's 0-1 kg"):
            points.point(m)
    with pytest.raises(MapError, match="holds brace points"):
        points.target(0.6, 0.5)


def test_an_online_brace_beyond_its_map_says_what_it_used(
        capfd: pytest.CaptureFixture[str]) -> None:
    """``pickup_online`` with a 2 kg pick-up: its map ends at 1.2 kg. The run goes on with the
    1.2 kg target (the engines hold the edge), and one warning line says so."""
    sc = load_scenario("pickup_online", ["duration_s=14",
                                         "payload_schedule=[[0,0],[10,0],[10.5,2.0]]"])
    res = Simulation(sc).run()
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("bracing: warning: braces[0]: the payload "
                                               "estimate reached 2.")
    assert "above the 0-1.2 kg of its map " in err[0]
    assert "maps/case_a_z0.5.parquet;" in err[0]   # the map's path, resolved (as scenario.json)
    assert "the brace target for 1.2 kg was used above 1.2 kg" in err[0]
    bmap = BraceMap.load(REPO / "maps" / "case_a_z0.5.parquet")
    assert res.payload_est_kg[-1] > 1.9
    assert res.brace_target[-1, 0, 1] == pytest.approx(bmap.target(0.8, 1.2), abs=1e-4)
    # the same run again in this process: the line is not repeated
    Simulation(sc).run()
    assert capfd.readouterr().err == ""


def test_brace_map_flags_of_the_other_kind_are_refused(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    out = str(tmp_path / "m.parquet")
    for args, text in [
        (["--scenario", "ur5_table_braced", "--centers-y", "0.8"],
         "--centers-y: applies to a planar arm's map"),
        (["--scenario", "ur5_table_braced", "--brace-z", "0.2:0.4"],
         "--brace-z: z is along the brace surface's normal"),
        (["--brace-x", "0.2:0.4"], "--brace-x: applies to a spatial arm's map"),
        (["--scenario", "ur5_table_braced", "--brace-x", "0.7:0.5"],
         "--brace-x: LO must be below HI"),
        # 5 joints: hand (3) and surface (1) leave the brace one direction, the map varies two
        (["--scenario", "ur5_table_braced", "--set", 'locked_joints=["wrist_3_joint"]'],
         "has 5 joints: with the hand at hand.initial_m and 1 brace point(s) on their "
         "surfaces its brace point can move in 1 direction(s), but the map varies 2"),
    ]:
        rc = main(["brace-map", *args, "--out", out, "--workers", "1", "--no-progress"])
        lines = capfd.readouterr().err.strip().splitlines()
        assert rc == 2 and len(lines) == 1 and text in lines[0], (args, lines)
    assert list(tmp_path.iterdir()) == []


def test_a_map_of_a_missing_robot_says_so(tmp_path: Path,
                                          capfd: pytest.CaptureFixture[str]) -> None:
    """Every run of every cell refused for the scenario's own reason: exit 2 with it in one
    line (before: a map of "infeasible (7 unreachable)" cells), and no map file."""
    out = tmp_path / "gone.parquet"
    rc = main(["brace-map", "--set", f'robot="{tmp_path / "gone.urdf"}"', "--centers-y", "0.8",
               "--payloads", "0", "--scan", "3", "--out", str(out), "--workers", "1",
               "--no-progress"])
    lines = capfd.readouterr().err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "robot:" in lines[0] and "gone.urdf" in lines[0]
    assert not out.exists()
