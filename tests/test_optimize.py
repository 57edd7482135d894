"""``bracing optimize``: the continuous optimum against a grid the test runs itself, infeasible
regions, two variables, the objectives, the Pareto front, the executors.

The reference of the target tests is the sweep's own route: ``run_sweep`` with
``bracing.experiments.optimum.evaluate_point`` on a 1 cm grid (its E* is computed by
``energy_between`` from the run, not from the summary the optimiser reads). The optimiser runs
as the user runs it: ``bracing optimize ... --json --workers 2``.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bracing.cli import main
from bracing.optimize import (
    NUMERIC_SUMMARY_KEYS,
    BraceMap,
    EvalPoint,
    Objective,
    evaluate,
    nondominated,
)

REPO = Path(__file__).resolve().parent.parent
YD2 = "braces.0.target_m.0,braces.0.initial_m.0"
#: the paper's case A centre (Eq. 36) with a 0.4 kg payload (Fig. 18)
CELL_A_04 = ["--set", "target.center_m=[0.8,0.5]", "--set", "hand.initial_m=[0.8,0.5]",
             "--set", "payload_kg=0.4"]
CELL_A_04_OVERRIDES = tuple(CELL_A_04[1::2])
#: whole optimisations of 30 s runs (about a minute each on 2 cores): opt-in, since the house's
#: ``slow`` marker alone does not keep a test out of ``make test``

def optimize_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, Any]:
    assert main(["optimize", *args, "--json", "--no-progress"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def grid_1cm(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """E* of Eq. 35 on a 1 cm grid of y_d2 = 0.30 ... 0.60 m (31 runs of 30 s), case A, 0.4 kg,
    by the sweep's route."""
    from bracing.experiments.optimum import FIELDS, evaluate_point
    from bracing.sweep import grid, run_sweep

    ys = [round(0.30 + 0.01 * k, 10) for k in range(31)]
    rows = run_sweep(grid(ys, [(0.8, 0.5)], [0.4]), evaluate_point,
                     tmp_path_factory.mktemp("grid") / "grid.csv", workers=2, fields=FIELDS,
                     progress=False, extra_args={"scenario": "fig16_base", "overrides": ()})
    assert all(r["status"] == "ok" for r in rows)
    E = np.array([float(r["E_star_J"]) for r in rows])
    k = int(np.argmin(E))
    assert 0 < k < len(ys) - 1, "the grid must contain the optimum"
    return {"y": np.array(ys), "E": E, "y_opt": ys[k], "E_min": float(E[k])}


def test_energy_optimum_agrees_with_a_1cm_grid(grid_1cm: dict[str, Any],
                                               capsys: pytest.CaptureFixture[str]) -> None:
    out = optimize_json(capsys, "fig16_base", "--vary", f"{YD2}=0.30:0.60", *CELL_A_04,
                        "--workers", "2")
    y = out["best"]["braces.0.target_m.0"]
    assert out["best"]["braces.0.initial_m.0"] == y        # the joined keys move together
    assert abs(y - grid_1cm["y_opt"]) <= 0.01
    assert out["evaluations"] <= 25
    assert out["evaluations"] == len(out["history"])
    # the continuous optimum is no worse than the best 1 cm grid point (E* is smooth there)
    assert out["objective_value"] <= grid_1cm["E_min"] + 1e-9 * grid_1cm["E_min"]
    # and the optimiser's E* is the grid's curve: interpolating the grid at y gives it to 0.5 %
    assert out["objective_value"] == pytest.approx(
        np.interp(y, grid_1cm["y"], grid_1cm["E"]), rel=5e-3)
    values = [h["values"][YD2] for h in out["history"]]
    assert len(set(values)) == len(values)                  # no rounded point ran twice
    assert all(h["status"] == "ok" and h["objective"] is not None for h in out["history"])


def test_a_range_with_unreachable_and_flat_positions_finds_the_feasible_optimum(
        grid_1cm: dict[str, Any], capsys: pytest.CaptureFixture[str]) -> None:
    # y_d2 = 0 and 1.2 m: no inverse kinematics; 1.0 m: links 1-2 flat on the floor
    out = optimize_json(capsys, "fig16_base", "--vary", f"{YD2}=0.0:1.2", *CELL_A_04,
                        "--workers", "2")
    statuses = {h["status"] for h in out["history"]}
    assert {"unreachable", "flat", "ok"} <= statuses
    for h in out["history"]:
        assert (h["objective"] is None) == (h["status"] != "ok")
        assert (h["reason"] == "") == (h["status"] == "ok")
    assert abs(out["best"]["braces.0.target_m.0"] - grid_1cm["y_opt"]) <= 0.01
    assert out["evaluations"] <= 25


def test_the_committed_case_a_map_agrees_with_the_grid(grid_1cm: dict[str, Any]) -> None:
    brace_map = BraceMap.load(REPO / "maps" / "case_a_z0.5.parquet")
    assert abs(brace_map.target(0.8, 0.4) - grid_1cm["y_opt"]) <= 0.01
    row = brace_map.frame[brace_map.frame["payload_kg"] == 0.4].iloc[0]
    assert row["E_star_min_J"] <= grid_1cm["E_min"] * (1 + 1e-9)
    assert brace_map.provenance["scenario"] == "fig16_base"
    # the paper's trend (Fig. 16-22): a heavier payload moves the optimal brace towards the hand
    frame = brace_map.frame.sort_values("payload_kg")
    assert list(frame["status"]) == ["ok"] * 7
    assert np.all(np.diff(frame["yd2_opt_m"]) > 0)
    assert np.all(np.diff(frame["E_star_min_J"]) > 0)


def test_a_lift_off_is_infeasible_with_its_reason(capsys: pytest.CaptureFixture[str]) -> None:
    # f_nd = 1 N on the fast circle: the elbow lifts off at 1.47 s; the run stops there
    out = optimize_json(capsys, "lift_off_fast_circle", "--set", 'lift_off="stop"',
                        "--set", "duration_s=2", "--vary", "braces.0.fn_desired_N=1:60",
                        "--objective", "energy_J", "--scan", "4", "--max-evaluations", "6",
                        "--workers", "1")
    first = out["history"][0]
    assert first["values"] == {"braces.0.fn_desired_N": 1.0}
    assert first["status"] == "lift_off" and first["objective"] is None
    assert "lift-off" in first["reason"]
    assert out["best"]["braces.0.fn_desired_N"] > 1.0
    assert out["objective_value"] == min(h["objective"] for h in out["history"]
                                         if h["objective"] is not None)
    assert "evaluation budget" in out["message"] and out["evaluations"] == 6


def test_the_text_output_names_the_optimum(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["optimize", "lift_off_fast_circle", "--set", "duration_s=1", "--vary",
            "braces.0.fn_desired_N=20:60", "--objective", "energy_J", "--scan", "3",
            "--max-evaluations", "4", "--workers", "1", "--no-progress"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert main([*args, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert text.splitlines()[0].startswith("optimum of energy_J (4 runs, 0 infeasible")
    assert f"braces.0.fn_desired_N = {out['best']['braces.0.fn_desired_N']:.6g}" in text
    assert f"energy_J = {out['objective_value']:.6g}" in text


def test_two_variables_beat_a_grid_over_both(capsys: pytest.CaptureFixture[str]) -> None:
    """Brace position and f_nd together (Nelder-Mead) on 1 s runs, against a 7 x 7 grid the
    test runs through the evaluation function."""
    short = ["duration_s=1.0", *CELL_A_04_OVERRIDES]
    out = optimize_json(capsys, "fig16_base", "--vary", f"{YD2}=0.35:0.65",
                        "--vary", "braces.0.fn_desired_N=10:60", "--objective", "energy_J",
                        *itertools.chain.from_iterable(("--set", s) for s in short),
                        "--workers", "2")
    assert out["method"] == "nelder-mead"
    assert set(out["best"]) == {"braces.0.target_m.0", "braces.0.initial_m.0",
                                "braces.0.fn_desired_N"}
    assert out["evaluations"] <= 60
    grid = []
    for y, f in itertools.product(np.linspace(0.35, 0.65, 7), np.linspace(10, 60, 7)):
        point = EvalPoint("g", (*short, f"braces.0.target_m.0={y}",
                                f"braces.0.initial_m.0={y}", f"braces.0.fn_desired_N={f}"))
        res = evaluate(point, "fig16_base")
        assert res["status"] == "ok"
        grid.append(res["summary"]["energy_J"])
    assert out["objective_value"] <= min(grid) * (1 + 1e-9)


def test_energy_plus_tracking_is_e_star_plus_the_weighted_rms_error(
        capsys: pytest.CaptureFixture[str]) -> None:
    out = optimize_json(capsys, "fig16_base", "--vary", f"{YD2}=0.35:0.6", "--objective",
                        "energy+tracking", "--weight", "1e5", "--set", "duration_s=5",
                        "--scan", "3", "--max-evaluations", "6", "--workers", "1")
    assert out["evaluations"] == 6
    assert out["weight_J_per_m"] == 1e5
    for h in out["history"]:
        assert h["objective"] == pytest.approx(
            h["energy_after_3s_J"] + 1e5 * h["rms_hand_error_m"], rel=1e-12)
    assert out["objective_value"] == min(h["objective"] for h in out["history"])


def test_numeric_summary_keys_are_those_of_a_real_summary() -> None:
    res = evaluate(EvalPoint("k", ("duration_s=0.1",)), "fig4_braced")
    assert res["status"] == "ok"
    from bracing.scenario import load_scenario
    from bracing.simulation import Simulation

    summary = Simulation(load_scenario("fig4_braced", ["duration_s=0.1"])).run().summary()
    scalar = {k for k, v in summary.items()
              if v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))}
    scalar -= {"stop_reason"}                 # None for a complete run, a string otherwise
    assert set(NUMERIC_SUMMARY_KEYS) == scalar
    assert Objective("energy_J").value(summary) == (summary["energy_J"], "")
    value, why = Objective().value(summary)   # E* needs a run longer than 3 s
    assert value is None and "energy_after_3s_J" in why


def test_nondominated_is_the_definition() -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        pts = [tuple(p) for p in rng.integers(0, 6, size=(rng.integers(1, 25), 2)).tolist()]
        def dominated(k: int, pts: list = pts) -> bool:
            a = pts[k]
            return any(b[0] <= a[0] and b[1] <= a[1] and b != a for b in pts)
        expected = {pts[k] for k in range(len(pts)) if not dominated(k)}
        got = nondominated(pts)
        assert {pts[k] for k in got} == expected
        assert len(got) == len(expected)                 # one index per distinct point
        assert [pts[k][0] for k in got] == sorted(pts[k][0] for k in got)


def test_pareto_front_and_its_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "front.png"
    out = optimize_json(capsys, "fig16_base", "--vary", f"{YD2}=0.3:0.9", "--objective",
                        "pareto", "--scan", "6", "--set", "duration_s=4", "--plot", str(png),
                        "--workers", "2")
    assert out["evaluations"] == 6 == len(out["history"])
    ok = [h for h in out["history"] if h["status"] == "ok"]
    pairs = {(h["energy_after_3s_J"], h["rms_hand_error_m"]) for h in ok}
    front = [(f["energy_after_3s_J"], f["rms_hand_error_m"]) for f in out["front"]]
    assert front and set(front) <= pairs
    for a in pairs:  # a front point is dominated by no run; every other run by a front point
        beaten = any(b[0] <= a[0] and b[1] <= a[1] and b != a for b in pairs)
        assert beaten == (a not in front)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_dask_scheduler_gives_the_local_result(capsys: pytest.CaptureFixture[str]) -> None:
    distributed = pytest.importorskip("distributed")
    args = ["fig16_base", "--vary", f"{YD2}=0.35:0.6", "--set", "duration_s=1", "--scan", "4",
            "--max-evaluations", "8", "--objective", "energy_J"]
    local = optimize_json(capsys, *args, "--workers", "1")     # every run in this process
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  protocol="tcp", host="127.0.0.1",
                                  dashboard_address=":0") as cluster:
        remote = optimize_json(capsys, *args, "--scheduler", cluster.scheduler_address)
    assert remote["best"] == local["best"]
    assert remote["evaluations"] == local["evaluations"]
    assert sorted(json.dumps(h, sort_keys=True) for h in remote["history"]) == sorted(
        json.dumps(h, sort_keys=True) for h in local["history"])


def test_ur5_energy_against_fnd_has_its_minimum_near_60_newton_in_10s_runs(
        capsys: pytest.CaptureFixture[str]) -> None:
    out = optimize_json(capsys, "ur5_table_braced", "--vary", "braces.0.fn_desired_N=20:120",
                        "--set", "duration_s=10", "--workers", "2")
    assert 50.0 <= out["best"]["braces.0.fn_desired_N"] <= 70.0
    assert out["evaluations"] <= 25
    by_f = {h["values"]["braces.0.fn_desired_N"]: h["objective"] for h in out["history"]}
    assert by_f[20.0] > 5 * out["objective_value"] and by_f[120.0] > 5 * out["objective_value"]


@pytest.mark.slow
def test_ur5_energy_against_fnd_has_its_minimum_near_60_newton(
        capsys: pytest.CaptureFixture[str]) -> None:
    out = optimize_json(capsys, "ur5_table_braced", "--vary", "braces.0.fn_desired_N=20:120",
                        "--workers", "2")
    f = out["best"]["braces.0.fn_desired_N"]
    assert 50.0 <= f <= 70.0
    assert out["evaluations"] <= 25
    # the scenario file's E(30 s) table: 30 N and 100 N cost several times more
    for fnd in (30.0, 100.0):
        res = evaluate(EvalPoint("f", (f"braces.0.fn_desired_N={fnd}",)), "ur5_table_braced")
        assert res["summary"]["energy_after_3s_J"] > 2 * out["objective_value"]


@pytest.mark.slow
def test_brace_position_and_fnd_together_on_the_paper_cell(
        capsys: pytest.CaptureFixture[str]) -> None:
    one = optimize_json(capsys, "fig16_base", "--vary", f"{YD2}=0.30:0.70", *CELL_A_04,
                        "--workers", "2")
    two = optimize_json(capsys, "fig16_base", "--vary", f"{YD2}=0.30:0.70",
                        "--vary", "braces.0.fn_desired_N=10:60", *CELL_A_04, "--workers", "2")
    # freeing f_nd (30 N in the scenario) can only lower the least E*
    assert two["objective_value"] <= one["objective_value"] * (1 + 1e-9)
    assert two["evaluations"] <= 60
