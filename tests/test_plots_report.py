"""Figures (bracing.plots) and the report (bracing.report).

The figures are drawn from real, short simulations: the Fig. 3-6 pair over 2 s and the 36
tracking runs (9 starts x braced, free (a)-(c)) over 3.6 s, long enough for the "after 3 s"
bounds. The sweep rows are hand-made (a horseshoe E*(y_d2) with points that did not run). Each
plot must write a readable PNG; whether it is legible was checked by eye, not here.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from bracing import plots, report
from bracing.experiments.energy import EnergyExperiment, run_energy
from bracing.experiments.optimum import CENTERS, PAPER
from bracing.experiments.tracking import STARTS, TrackingExperiment, run_tracking

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def energy_exp() -> EnergyExperiment:
    return run_energy(("duration_s=2", "output_dt_s=0.02"), workers=1, progress=False)


@pytest.fixture(scope="module")
def tracking_exp() -> TrackingExperiment:
    return run_tracking(STARTS, ("duration_s=3.6", "output_dt_s=0.02"), workers=1,
                        progress=False)


def _sweep_rows() -> list[dict]:
    """A small grid: 3 centres x 2 payloads x 9 brace positions, with unreachable, flat and
    painlevé points."""
    rows = []
    for yc, zc in CENTERS.values():
        for m in (0.0, 1.2):
            for y in np.round(np.arange(0.2, 1.01, 0.1), 3):
                status = "ok"
                if y > yc - 0.05:
                    status = "unreachable"
                elif y >= 0.99:
                    status = "flat"
                if abs(y - 0.3) < 1e-9 and m > 1.0:
                    status = "painleve"
                E = 800 + 2500 * m + 4e4 * (y - (yc - 0.4 + 0.2 * m)) ** 2
                rows.append({
                    "key": f"yd2={y:.3f}|yc={yc:.3f}|zc={zc:.3f}|m={m:.3f}",
                    "yd2_m": float(y), "yc_m": yc, "zc_m": zc, "payload_kg": m,
                    "status": status, "reason": "" if status == "ok" else f"{status} (test)",
                    "E_star_J": E if status == "ok" else None,
                    "E_total_J": E + 100 if status == "ok" else None,
                    "rms_hand_error_m": 0.01 if status == "ok" else None,
                    "mean_fn_N": 30.0 if status == "ok" else None,
                })
    return rows


@pytest.fixture(scope="module")
def sweep_rows() -> list[dict]:
    return _sweep_rows()


@pytest.fixture(scope="module")
def table_rows(sweep_rows: list[dict]) -> list[dict]:
    from bracing.sweep import optimum_table

    return optimum_table(sweep_rows)


def assert_png(path: Path) -> None:
    from matplotlib.image import imread

    path = Path(path)
    assert path.is_file(), path
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, path
    assert len(data) > 10_000, f"{path}: suspiciously small ({len(data)} bytes)"
    img = imread(path)
    assert img.shape[0] > 300 and img.shape[1] > 300
    assert float(np.std(img[..., :3])) > 0.01, f"{path}: blank image"


def assert_no_pyplot_figures() -> None:
    if "matplotlib.pyplot" in sys.modules:
        assert sys.modules["matplotlib.pyplot"].get_fignums() == []


# -------------------------------------------------------------------------------------- plots
def test_energy_figures(energy_exp: EnergyExperiment, tmp_path: Path) -> None:
    for path in (plots.fig03_hand(energy_exp, tmp_path / "a" / "fig03.png"),
                 plots.fig04_energy(energy_exp, tmp_path / "fig04.png"),
                 plots.fig05_06_motor(energy_exp.free, tmp_path / "fig05.png"),
                 plots.fig05_06_motor(energy_exp.braced, tmp_path / "fig06.png",
                                      "Fig. 6  custom title")):
        assert isinstance(path, Path)
        assert_png(path)
    assert (tmp_path / "a" / "fig03.png").is_file()  # parent folders are created
    assert_no_pyplot_figures()


def test_tracking_figures(tracking_exp: TrackingExperiment, tmp_path: Path) -> None:
    assert sorted(tracking_exp.runs) == ["braced", "free_a", "free_b", "free_c"]
    paths = [
        plots.fig07_starts(tracking_exp, tmp_path / "fig07.png"),
        plots.fig08_09_tracking(tracking_exp, "braced", tmp_path / "fig08.png"),
        plots.fig08_09_tracking(tracking_exp, "free", tmp_path / "fig09.png"),
        plots.fig08_09_tracking(tracking_exp, "free_a", tmp_path / "fig09a.png"),
        plots.fig10_configurations(tracking_exp, tmp_path / "fig10.png"),
        plots.fig11_13_convergence(tracking_exp, tmp_path / "fig11_13.png"),
    ]
    for path in paths:
        assert_png(path)
    with pytest.raises(KeyError, match="free_z"):
        plots.fig08_09_tracking(tracking_exp, "free_z", tmp_path / "bad.png")
    assert_no_pyplot_figures()


def test_arm_points_match_the_recorded_hand(tracking_exp: TrackingExperiment) -> None:
    res = tracking_exp.runs["braced"][0]
    for k in (0, len(res.t) // 2, len(res.t) - 1):
        pts = plots.arm_points(res.scenario, res.q[k])
        assert pts.shape == (res.n + 1, 2)
        np.testing.assert_allclose(pts[-1], res.hand[k, 1:3], atol=1e-9)
        np.testing.assert_allclose(pts[2], res.brace[k, 0, 1:3], atol=1e-9)  # the elbow
        np.testing.assert_allclose(np.linalg.norm(np.diff(pts, axis=0), axis=1), 0.5,
                                   atol=1e-9)  # Sec. 4.1: l_i = 0.5 m


def test_setup_and_sweep_figures(sweep_rows: list[dict], table_rows: list[dict],
                                 tmp_path: Path) -> None:
    assert_png(plots.fig14_15_setup(tmp_path / "fig14_15.png"))
    assert_png(plots.fig14_15_setup(tmp_path / "fig14_15_C.png", yd2_m=0.5, fig15_center="C"))
    for m in (0.0, 1.2):
        assert_png(plots.fig16_22_energy(sweep_rows, m, tmp_path / f"fig_M{m}.png"))
    # a payload without points still writes a figure that says so
    assert_png(plots.fig16_22_energy(sweep_rows, 0.6, tmp_path / "fig19_empty.png"))
    # every point of a centre failed
    failed = [dict(r, status="diverged", E_star_J=None) if r["yc_m"] == 1.0 else r
              for r in sweep_rows]
    assert_png(plots.fig16_22_energy(failed, 0.0, tmp_path / "fig16_failed.png"))
    assert_png(plots.optimum_summary(table_rows, tmp_path / "optimum.png"))
    assert_no_pyplot_figures()


def test_all_figures_keys(energy_exp: EnergyExperiment, tracking_exp: TrackingExperiment,
                          sweep_rows: list[dict], table_rows: list[dict],
                          tmp_path: Path) -> None:
    figs = plots.all_figures(tmp_path, energy_exp, tracking_exp, sweep_rows, table_rows,
                             setup=False)
    assert set(figs) == {"fig03", "fig04", "fig05", "fig06", "fig07", "fig08", "fig09",
                         "fig10", "fig11_13", "fig16", "fig22", "optimum"}
    for path in figs.values():
        assert Path(path).read_bytes()[:8] == PNG_MAGIC


# ------------------------------------------------------------------------------------- report
def hand_made_results() -> dict:
    """A results.json-like dict with round numbers, so the differences are known."""
    grid = _sweep_rows()
    return {
        "energy": {"braced_J": 800.0, "free_J": 10000.0, "ratio": 0.08,
                   "mean_abs_current_ratio": [0.125, 0.2, 1.5, 2.0],
                   "mean_abs_voltage_ratio": [0.2, 0.3, 1.1, 1.2],
                   "per_joint_braced_J": [300.0, 100.0, 250.0, 150.0],
                   "per_joint_free_J": [7000.0, 2800.0, 100.0, 100.0],
                   "rms_hand_error_braced_m": 0.01, "rms_hand_error_free_m": 0.05,
                   "mean_fn_N": 30.0},
        "convergence": [
            {"run": "braced", "kp": 300.0, "kd": 100.0, "max_eij_after_3s_m": 1.16e-4,
             "max_e12_after_3s_m": 2.9e-5, "max_hand_error_after_3s_m": 0.02,
             "rms_hand_error_m": 0.05, "paper_bound_m": 5.8e-5,
             "eij_below_paper_bound_from_s": 4.5, "hand_error_below_paper_bound_from_s":
             math.inf, "stopped": []},
            {"run": "free_c", "kp": 300.0, "kd": 100.0, "max_eij_after_3s_m": 0.0095,
             "max_e12_after_3s_m": 0.001, "max_hand_error_after_3s_m": 0.038,
             "rms_hand_error_m": 0.1, "paper_bound_m": 0.019,
             "eij_below_paper_bound_from_s": 1.5, "hand_error_below_paper_bound_from_s":
             math.inf, "stopped": []},
            {"run": "free_b", "kp": 200.0, "kd": 66.0, "max_eij_after_3s_m": math.nan,
             "max_e12_after_3s_m": math.nan, "max_hand_error_after_3s_m": math.nan,
             "rms_hand_error_m": 0.1, "paper_bound_m": 0.019,
             "eij_below_paper_bound_from_s": 2.0, "hand_error_below_paper_bound_from_s": 2.0,
             "stopped": []},
        ],  # free_a missing
        "sweep": [  # case A at 0 kg and 1.2 kg, case B at 0 kg with no candidate
            {"center": [0.8, 0.5], "payload_kg": 0.0, "yd2_opt_m": 0.45, "S_opt_m": 0.35,
             "E_min_J": 1000.0},
            {"center": [0.8, 0.5], "payload_kg": 1.2, "yd2_opt_m": 0.65, "S_opt_m": 0.15,
             "E_min_J": 3800.0},
            {"center": [0.9, 0.5], "payload_kg": 0.0, "yd2_opt_m": None, "S_opt_m": None,
             "E_min_J": None},
        ],
        "sweep_grid": grid,
        "settings": {"mode": "quick", "duration_s": 30.0, "wall_time_s": 12.5},
        "assumptions": {"friction_K": "0.1 (docs/assumptions.md #1)"},
    }


def _by_quantity(rows: list[dict], start: str) -> dict:
    hits = [r for r in rows if r["quantity"].startswith(start)]
    assert len(hits) == 1, (start, [r["quantity"] for r in hits])
    return hits[0]


def test_comparison_rows_differences() -> None:
    rows = report.comparison_rows(hand_made_results())
    for r in rows:
        assert set(r) == set(report.COLUMNS)
    e = _by_quantity(rows, "E(T) braced / E(T) free")
    assert e["paper"] == 0.1 and e["ours"] == 0.08
    assert e["difference"] == pytest.approx(-0.02)
    assert e["relative_difference"] == pytest.approx(-0.2)
    i1 = _by_quantity(rows, "mean |i_1|")
    assert i1["relative_difference"] == pytest.approx(0.25)
    v1 = _by_quantity(rows, "mean |v_1|")
    assert v1["paper"] == pytest.approx(1 / 7)
    assert v1["difference"] == pytest.approx(0.2 - 1 / 7)
    assert v1["relative_difference"] == pytest.approx(0.4)
    # both readings of the free bound, each with its time
    c = _by_quantity(rows, "max e_ij after 3 s, free (c)")
    assert (c["paper"], c["ours"], c["unit"]) == (0.019, 0.0095, "m")
    assert c["relative_difference"] == pytest.approx(-0.5)
    h = _by_quantity(rows, "max e after 3 s, free (c)")
    assert h["difference"] == pytest.approx(0.019)
    assert h["relative_difference"] == pytest.approx(1.0)
    t = _by_quantity(rows, "time from which e_ij < 0.019 m, free (c)")
    assert (t["paper"], t["ours"], t["unit"]) == (3.0, 1.5, "s")
    assert t["difference"] == pytest.approx(-1.5)
    never = _by_quantity(rows, "time from which e < 0.019 m, free (c)")
    assert never["ours"] is None and never["difference"] is None
    assert "never" in never["note"]
    nan = _by_quantity(rows, "max e_ij after 3 s, free (b)")
    assert nan["ours"] is None and "NaN" in nan["note"]
    missing = _by_quantity(rows, "max e_ij after 3 s, free (a)")
    assert missing["ours"] is None and missing["relative_difference"] is None
    assert "not run" in missing["note"]
    b12 = _by_quantity(rows, "max e_12 after 3 s, braced")
    assert b12["relative_difference"] == pytest.approx(-0.5)
    ball = _by_quantity(rows, "max e_ij after 3 s, braced, all pairs")
    assert ball["relative_difference"] == pytest.approx(1.0)
    # optimum
    ya = _by_quantity(rows, "optimal y_d2, case A, M = 0 kg")
    assert ya["difference"] == pytest.approx(0.05)
    yb = _by_quantity(rows, "optimal y_d2, case B, M = 0 kg")
    assert yb["paper"] == 0.5 and yb["ours"] is None and "no point" in yb["note"]
    yc = _by_quantity(rows, "optimal y_d2, case C, M = 0 kg")
    assert yc["ours"] is None and "not in the sweep" in yc["note"]
    s0 = _by_quantity(rows, "optimal S = y_c - y_d2, case A, M = 0.0 kg")
    assert s0["difference"] == pytest.approx(-0.05)
    assert s0["relative_difference"] == pytest.approx(-0.125)
    s12 = _by_quantity(rows, "optimal S = y_c - y_d2, case A, M = 1.2 kg")
    assert s12["difference"] == pytest.approx(0.0, abs=1e-12)
    s_b = _by_quantity(rows, "optimal S = y_c - y_d2, case B, M = 0.2 kg")
    assert s_b["paper"] is None and s_b["difference"] is None
    e0 = _by_quantity(rows, "minimum E*(T), case A, M = 0.0 kg")
    assert (e0["paper"], e0["ours"], e0["unit"]) == (800.0, 1000.0, "J")
    assert e0["relative_difference"] == pytest.approx(0.25)
    # E range from the grid: case A, 0 kg, ok points y = 0.2 ... 0.7
    ok = [r["E_star_J"] for r in hand_made_results()["sweep_grid"]
          if r["yc_m"] == 0.8 and r["payload_kg"] == 0.0 and r["status"] == "ok"]
    rng = _by_quantity(rows, "max - min E*(T), case A, M = 0.0 kg")
    assert rng["paper"] == PAPER["E_range_A_J"][0.0]
    assert rng["ours"] == pytest.approx(max(ok) - min(ok))
    assert "points that ran" in rng["note"]
    # every number the paper quotes has a row
    n_free = 3 * 4
    assert len(rows) == 3 + n_free + 3 + 3 + 3 * 7 + 3 * 7 + 2


def test_relative_difference_undefined_for_zero_paper_value() -> None:
    r = report._row("x", 0.0, 1.0, "m")
    assert r["difference"] == 1.0 and r["relative_difference"] is None
    r = report._row("x", 2.0, None, "m")
    assert r["ours"] is None and r["difference"] is None and r["note"]


def test_comparison_rows_of_empty_results() -> None:
    rows = report.comparison_rows({})
    assert rows and all(r["ours"] is None and r["difference"] is None for r in rows)
    assert all(r["note"] for r in rows)


def test_write_report(tmp_path: Path) -> None:
    results = json.loads(json.dumps(hand_made_results()))  # through JSON, as from results.json
    figdir = tmp_path / "figures"
    figdir.mkdir()
    figs = {}
    for key in ("fig03", "fig11_13", "fig16", "extra"):
        p = figdir / f"{key}.png"
        p.write_bytes(PNG_MAGIC)
        figs[key] = str(p)
    replay = tmp_path / "replay" / "side_by_side.html"
    out = report.write_report(results, figs, tmp_path / "out", str(replay))
    assert out == tmp_path / "out" / "report.md"
    text = out.read_text()
    assert "| Quantity | Paper | Ours | Difference | Relative | Unit | Note |" in text
    for r in report.comparison_rows(results):
        assert r["quantity"].replace("|", "\\|") in text, r["quantity"]
    assert "](../figures/fig03.png)" in text and "](../figures/fig16.png)" in text
    assert "## Other figures" in text and "](../figures/extra.png)" in text
    assert "](../replay/side_by_side.html)" in text
    assert "| -20.0 % |" in text  # the energy ratio's relative difference
    # the points that did not run: counts and the list, with the key's | escaped
    bad = [r for r in results["sweep_grid"] if r["status"] != "ok"]
    assert f"{len(bad)} of {len(results['sweep_grid'])} sweep points did not run" in text
    assert "| painleve | 3 |" in text
    assert bad[0]["key"].replace("|", "\\|") in text
    assert "- mode: quick" in text and "friction_K" in text


def test_write_report_without_results(tmp_path: Path) -> None:
    text = report.write_report({}, {}, tmp_path, None).read_text()
    assert "| Quantity | Paper | Ours |" in text
    assert "not run" in text and "No replay was written." in text
