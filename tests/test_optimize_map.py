"""The optimal-brace map: ``bracing brace-map`` on a small grid of short runs, the Parquet file
and its provenance, and ``BraceMap.target`` against interpolation done by hand."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bracing.cli import main
from bracing.experiments.optimum import evaluate_point
from bracing.optimize import BraceMap, MapError
from bracing.optimize.brace_map import COLUMNS
from bracing.sweep import SweepPoint

SHORT = ["duration_s=2.5", "numerics.energy_start_s=0.5"]


def test_brace_map_command_writes_a_map_whose_cells_are_their_optimum(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, png = tmp_path / "map.parquet", tmp_path / "map.png"
    args = ["brace-map", "--centers-y", "0.8,0.9", "--payloads", "0,0.6", "--yd2", "0.3:0.8",
            "--scan", "4", "--max-evaluations", "9", "--out", str(out), "--plot", str(png),
            "--workers", "2", "--no-progress", "--json"]
    for s in SHORT:
        args += ["--set", s]
    assert main(args) == 0
    printed = json.loads(capsys.readouterr().out)
    brace_map = BraceMap.load(out)
    frame = brace_map.frame
    assert tuple(frame.columns) == COLUMNS
    assert len(frame) == 4 == len(printed["cells"])
    assert list(frame["status"]) == ["ok"] * 4
    prov = brace_map.provenance
    assert prov["scenario"] == "fig16_base" and prov["overrides"] == SHORT
    assert prov["engine"] == "native" and prov["keys"] == ["braces.0.target_m.0",
                                                           "braces.0.initial_m.0"]
    assert prov["runs"] == int(frame["evaluations"].sum())
    for row in frame.to_dict("records"):
        history = json.loads(row["history"])
        assert len(history) == row["evaluations"] <= 9
        best = min((h for h in history if h["objective"] is not None),
                   key=lambda h: h["objective"])
        assert row["E_star_min_J"] == best["objective"]
        assert row["S_opt_m"] == pytest.approx(row["center_y_m"] - row["yd2_opt_m"])
        # the stored minimum is E* of the sweep's own route at the stored y_d2
        point = SweepPoint(row["yd2_opt_m"], (row["center_y_m"], row["center_z_m"]),
                           row["payload_kg"])
        ref = evaluate_point(point, "fig16_base", tuple(SHORT))
        assert ref["status"] == "ok"
        assert ref["E_star_J"] == pytest.approx(row["E_star_min_J"], rel=1e-9)
    # the heavier payload wants the brace further out, at both centres (Fig. 16-22)
    for yc in (0.8, 0.9):
        cells = frame[frame["center_y_m"] == yc].sort_values("payload_kg")
        assert cells["yd2_opt_m"].iloc[1] > cells["yd2_opt_m"].iloc[0]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.parquet", "map.png"]


def hand_made(holes: tuple[tuple[float, float], ...] = ()) -> BraceMap:
    """3 centres x 2 payloads with y_d2 = 0.1 + y_c / 2 + payload / 4 (bilinear is exact)."""
    rows = []
    for yc in (0.8, 0.9, 1.0):
        for m in (0.0, 0.4):
            hole = (yc, m) in holes
            rows.append({"center_y_m": yc, "center_z_m": 0.5, "payload_kg": m,
                         "yd2_opt_m": None if hole else 0.1 + yc / 2 + m / 4,
                         "E_star_min_J": None if hole else 1000.0 + m,
                         "status": "infeasible" if hole else "ok"})
    return BraceMap(pd.DataFrame(rows[::-1]), {"scenario": "hand-made"})


def test_target_interpolates_bilinearly_and_refuses_outside() -> None:
    m = hand_made()
    exact = lambda yc, p: 0.1 + yc / 2 + p / 4  # noqa: E731
    for yc, p in [(0.8, 0.0), (0.9, 0.4), (0.85, 0.1), (0.97, 0.33), (1.0, 0.2)]:
        assert m.target(yc, p) == pytest.approx(exact(yc, p), abs=1e-12)
    # outside the cells the map says nothing (issue 15 item 11: it used to clamp)
    for yc, p, what in [(0.5, 0.0, "center_y_m = 0.5 m is outside the map's 0.8-1 m"),
                        (0.85, 9.0, "payload_kg = 9 kg is outside the map's 0-0.4 kg"),
                        (0.85, -0.1, "payload_kg = -0.1 kg is outside")]:
        with pytest.raises(MapError, match=what):
            m.target(yc, p)
    # a bilinear but not linear surface: corners 0, 0, 0, 1 give 1/4 in the middle
    frame = m.frame.copy()
    frame["yd2_opt_m"] = [1.0 if (r.center_y_m, r.payload_kg) == (0.9, 0.4) else 0.0
                          for r in frame.itertuples()]
    assert BraceMap(frame).target(0.85, 0.2) == pytest.approx(0.25)


def test_a_hole_is_an_error_only_where_it_is_needed() -> None:
    m = hand_made(holes=((1.0, 0.4),))
    assert m.target(0.85, 0.2) == pytest.approx(0.1 + 0.85 / 2 + 0.05)
    assert m.target(1.0, 0.0) == pytest.approx(0.1 + 0.5)            # on a good cell
    with pytest.raises(MapError, match=r"no optimum at center_y_m = 1 m, payload_kg = 0.4 kg"):
        m.target(0.95, 0.2)
    with pytest.raises(MapError, match="infeasible"):
        m.target(1.0, 0.4)


def test_save_load_keeps_rows_and_provenance(tmp_path: Path) -> None:
    m = hand_made()
    path = m.save(tmp_path / "m.parquet")
    back = BraceMap.load(path)
    assert back.provenance == {"scenario": "hand-made"}
    pd.testing.assert_frame_equal(back.frame, m.frame)
    assert back.target(0.93, 0.3) == m.target(0.93, 0.3)
    png = back.plot(tmp_path / "m.png")
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_bad_maps_are_refused_in_one_line(tmp_path: Path) -> None:
    with pytest.raises(MapError, match="no file"):
        BraceMap.load(tmp_path / "missing.parquet")
    junk = tmp_path / "junk.parquet"
    junk.write_text("not parquet")
    with pytest.raises(MapError, match="not a Parquet file"):
        BraceMap.load(junk)
    frame = hand_made().frame
    with pytest.raises(MapError, match="missing column"):
        BraceMap(frame.drop(columns=["yd2_opt_m"]))
    with pytest.raises(MapError, match="full grid"):
        BraceMap(frame.iloc[1:])
    two_z = frame.copy()
    two_z.loc[0, "center_z_m"] = 0.6
    with pytest.raises(MapError, match="center_z_m"):
        BraceMap(two_z)
    with pytest.raises(Exception, match="payload_kg: must be a finite number"):
        hand_made().target(0.9, float("nan"))
    assert np.isfinite(hand_made().target(0.9, 0.1))


def test_a_cell_without_a_feasible_brace_is_kept_as_a_hole(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # y_d2 >= 1.0 m: links 1-2 flat on the floor or out of reach; nothing is simulated
    out = tmp_path / "holes.parquet"
    assert main(["brace-map", "--centers-y", "0.8", "--payloads", "0", "--yd2", "1.0:1.2",
                 "--scan", "3", "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "infeasible: no feasible y_d2 in 1-1.2 m" in printed
    brace_map = BraceMap.load(out)
    row = brace_map.frame.iloc[0]
    assert row["status"] == "infeasible" and row["evaluations"] == 3
    assert np.isnan(row["yd2_opt_m"])
    with pytest.raises(MapError, match=r"no optimum at center_y_m = 0\.8 m"):
        brace_map.target(0.8, 0.0)
