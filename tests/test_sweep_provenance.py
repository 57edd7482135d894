"""What produced a sweep store, and what may resume it (issue "Trust at first contact", item 2),
and the store as a DataFrame (item 14).

The command tests run the user's own ``bracing sweep`` in this process with the real point
function on a 2-point grid of 4 s runs (one worker). The first point (yd2 = 1.5 m, beyond the
1.0 m reach of links 1-2) cannot be placed, so they also show that a point's own geometry does
not refuse the sweep. The library tests use the cheap point functions of ``sweep_points``.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import shutil
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest

from bracing.engines import native_available, resolve

TESTS_DIR = Path(__file__).resolve().parent
REPO_DIR = TESTS_DIR.parent
if str(TESTS_DIR) not in sys.path:
    sys.path.insert(0, str(TESTS_DIR))

import sweep_points  # noqa: E402

import bracing  # noqa: E402
from bracing.cli import main  # noqa: E402
from bracing.errors import InvalidParameter  # noqa: E402
from bracing.sweep import (  # noqa: E402
    Provenance,
    ProvenanceMismatch,
    SweepError,
    grid,
    load,
    provenance_path,
    read_provenance,
    read_results,
    run_sweep,
)
from bracing.sweep.provenance import first_difference  # noqa: E402

#: the user's command, less --out: 2 points, 4 s each, one worker
COMMAND = [
    "sweep",
    "--yd2",
    "1.5,0.4",
    "--centers",
    "0.9,0.5",
    "--payloads",
    "0",
    "--set",
    "duration_s=4",
    "--workers",
    "1",
    "--no-progress",
]


def bracing_sweep(out: Path, *extra: str) -> int:
    """``bracing sweep ... --out OUT EXTRA``, in this process; its exit status."""
    try:
        return main([*COMMAND, "--out", str(out), *extra])
    except SystemExit as exc:
        return int(exc.code or 0)


@pytest.fixture(scope="module")
def made(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store made by the command with the default settings (scenario fig16_base)."""
    out = tmp_path_factory.mktemp("made") / "sweep.csv"
    assert bracing_sweep(out) == 0
    return out


@pytest.fixture()
def store(made: Path, tmp_path: Path) -> Path:
    """A copy of :func:`made` (the store and its record) that a test may change."""
    out = tmp_path / "sweep.csv"
    shutil.copy(made, out)
    shutil.copy(provenance_path(made), provenance_path(out))
    return out


def test_the_first_points_own_geometry_does_not_refuse_the_sweep(made: Path) -> None:
    rows = read_results(made)
    assert [r["status"] for r in rows] == ["unreachable", "ok"]
    assert "out of reach" in rows[0]["reason"]
    assert rows[1]["E_star_J"] > 0


@pytest.mark.parametrize(
    ("extra", "made_with", "this_run"),
    [
        (["--set", "braces.0.fn_desired_N=10"], "braces.0.fn_desired_N=30.0", "10.0"),
        (["--scenario", "fig4_free"], "scenario fig16_base (mode=braced)", "fig4_free (mode=free)"),
        pytest.param(["--engine", "python"], "engine=native", "python",
                     marks=pytest.mark.skipif(not native_available(),
                                              reason="the native core is not built: both "
                                                     "engines resolve to python")),
        # the grid sets the payload of each point, unless an override fixes it
        (["--set", "payload_kg=0.2"], "payload_kg=(set by each point)", "0.2"),
    ],
    ids=["override", "scenario", "engine", "swept-field-fixed"],
)
def test_command_refuses_to_resume_under_other_settings(
    store: Path,
    extra: list[str],
    made_with: str,
    this_run: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    before, record = store.read_bytes(), provenance_path(store).read_bytes()
    capsys.readouterr()
    assert bracing_sweep(store, *extra) == 2
    captured = capsys.readouterr()
    assert captured.err == (
        f"bracing: error: sweep: {store} was made with {made_with}, this run has {this_run}; "
        f"use another --out or delete the file\n"
    )
    assert captured.out == ""  # not the old optimum
    assert store.read_bytes() == before
    assert provenance_path(store).read_bytes() == record


def test_the_same_settings_written_otherwise_resume_and_the_grid_may_grow(
    store: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = store.read_bytes()
    # --set lists that give the same scenario: an override restated, a value as 4.0, a detour
    same = ["--set", "duration_s=4.0", "--set", "braces.0.fn_desired_N=10",
            "--set", "braces.0.fn_desired_N=30"]
    assert bracing_sweep(store, *same) == 0
    assert store.read_bytes() == before  # nothing ran again
    assert bracing_sweep(store, *same, "--yd2", "1.5,0.4,0.5") == 0
    assert store.read_bytes().startswith(before)  # the old rows stay as they were
    rows = read_results(store)
    assert [r["yd2_m"] for r in rows] == [1.5, 0.4, 0.5]
    assert rows[2]["status"] == "ok"
    assert "3 points in" in capsys.readouterr().out


def test_a_fresh_store_under_the_other_settings_gives_another_optimum(
    made: Path, tmp_path: Path
) -> None:
    """Why a silent resume was wrong: the refused settings give other numbers."""
    other = tmp_path / "other.csv"
    assert bracing_sweep(other, "--set", "braces.0.fn_desired_N=10", "--yd2", "0.4") == 0
    (new,) = read_results(other)
    old = read_results(made)[1]
    assert (new["yd2_m"], old["yd2_m"]) == (0.4, 0.4)
    assert new["mean_fn_N"] == pytest.approx(10.0, abs=1.0)
    assert old["mean_fn_N"] == pytest.approx(30.0, abs=1.0)
    assert not math.isclose(new["E_star_J"], old["E_star_J"], rel_tol=1e-3)


def test_a_store_without_a_record_is_refused_not_reused(
    store: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    provenance_path(store).unlink()  # as a store made before records existed
    before = store.read_bytes()
    capsys.readouterr()
    assert bracing_sweep(store) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"bracing: error: sweep: {store} has rows but no provenance record")
    assert err.endswith("; use another --out or delete the file\n") and err.count("\n") == 1
    assert store.read_bytes() == before and not provenance_path(store).exists()

    provenance_path(store).write_text("{not json")   # not bracing's: refused, left as it is
    assert bracing_sweep(store) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"bracing: error: --out: '{provenance_path(store)}' is a file that "
                          "bracing did not write")
    assert err.count("\n") == 1 and provenance_path(store).read_text() == "{not json"


def test_the_record_says_what_produced_the_store(made: Path) -> None:
    record = json.loads(provenance_path(made).read_text())
    settings, notes = record["settings"], record["notes"]
    assert record["format"] == "bracing-sweep-provenance/1"
    assert record["bracing_version"] == settings["bracing_version"] == bracing.__version__
    assert settings["point_function"] == "bracing.experiments.optimum:evaluate_point"
    assert settings["engine"] == resolve(None)   # native, or python where it is not built
    assert notes["scenario_name"] == "fig16_base"
    assert notes["overrides"] == ["duration_s=4"]  # as given
    # the robot, and its URDF text by an independent hash of the shipped file
    assert settings["robot"] == "planar4r"
    urdf = REPO_DIR / "robots" / "planar4r.urdf"
    assert settings["robot_urdf_sha256"] == hashlib.sha256(urdf.read_bytes()).hexdigest()
    # the resolved scenario: the file's values, the override applied, the swept fields marked
    scenario = settings["scenario"]
    toml = tomllib.loads((REPO_DIR / "scenarios" / "fig16_base.toml").read_text())
    assert scenario["duration_s"] == 4.0 and toml["duration_s"] == 30.0
    assert scenario["braces"][0]["fn_desired_N"] == toml["braces"][0]["fn_desired_N"] == 30.0
    assert scenario["hand"]["kp"] == toml["hand"]["kp"]
    assert scenario["numerics"]["energy_start_s"] == toml["numerics"]["energy_start_s"]
    assert scenario["payload_kg"] == "<swept>"
    assert scenario["target"]["center_m"] == "<swept>"
    assert scenario["braces"][0]["initial_m"] == "<swept>"
    assert scenario["target"]["radius_m"] == toml["target"]["radius_m"]
    assert "name" not in scenario and "description" not in scenario
    canonical = json.dumps(scenario, sort_keys=True, separators=(",", ":"))
    assert settings["scenario_sha256"] == hashlib.sha256(canonical.encode()).hexdigest()


def test_load_gives_a_dataframe_with_the_stores_columns_and_its_provenance(made: Path) -> None:
    df = load(made)
    with open(made, newline="") as handle:
        table = list(csv.reader(handle))  # the file read by another route
    assert list(df.columns) == table[0]
    assert list(df.columns) == [
        "key", "yd2_m", "yc_m", "zc_m", "payload_kg", "status", "reason",
        "E_star_J", "E_total_J", "rms_hand_error_m", "mean_fn_N", "wall_time_s",
    ]
    assert len(df) == len(table) - 1 == 2
    for i, cells in enumerate(table[1:]):
        for column, cell in zip(table[0], cells, strict=True):
            value = df[column].iloc[i]
            if column in ("key", "status", "reason"):
                assert value == cell
            elif cell == "":
                assert math.isnan(value)
            else:
                assert value == float(cell)
    assert str(df["E_star_J"].dtype) == "float64"
    assert list(df["status"]) == ["unreachable", "ok"]
    assert df.attrs["provenance"] == json.loads(provenance_path(made).read_text())
    assert df.attrs["provenance"]["notes"]["overrides"] == ["duration_s=4"]
    assert df.attrs["path"] == str(made)
    assert df.loc[df.status == "ok", "E_star_J"].iloc[0] == read_results(made)[1]["E_star_J"]


def test_load_of_a_store_without_a_record_or_rows(tmp_path: Path) -> None:
    out = tmp_path / "s.csv"
    run_sweep(grid((0.3, 0.9), ((0.8, 0.5),), (0.0,)), sweep_points.quadratic, out,
              fields=sweep_points.FIELDS, workers=1, progress=False)
    df = load(out)
    assert df.attrs["provenance"] is None
    assert list(df["status"]) == ["ok", "unreachable"]
    assert str(df["n_steps"].dtype) == "float64" and math.isnan(df["n_steps"].iloc[1])
    assert df["n_steps"].iloc[0] == 30.0  # round(100 * yd2)
    ints = tmp_path / "ints.csv"  # every cell an integer: the column stays integer
    run_sweep(grid((0.3, 0.5), ((0.8, 0.5),), (0.0,)), sweep_points.quadratic, ints,
              fields=sweep_points.FIELDS, workers=1, progress=False)
    assert str(load(ints)["n_steps"].dtype) == "int64"
    assert list(load(ints)["n_steps"]) == [30, 50]
    out.write_text(out.read_text().splitlines()[0] + "\n")  # the header only
    empty = load(out)
    assert len(empty) == 0 and list(empty.columns)[-3:] == list(sweep_points.FIELDS)
    (tmp_path / "not.csv").write_text("a,b\n1,2\n")
    with pytest.raises(SweepError, match="not a sweep store"):
        load(tmp_path / "not.csv")


# --------------------------------------------------------------------------------------------
# The library: run_sweep(provenance=...)


def sweep(points: Any, out: Path, **kwargs: Any) -> list[dict]:
    return run_sweep(points, sweep_points.quadratic, out, fields=sweep_points.FIELDS,
                     workers=1, progress=False, **kwargs)


def test_run_sweep_records_and_checks_any_settings(tmp_path: Path) -> None:
    points, out = grid((0.3, 0.5), ((0.8, 0.5),), (0.0,)), tmp_path / "s.csv"
    settings = {"model": {"layers": [{"width": 3}, {"width": 4}]}, "seed": 1}
    sweep(points, out, provenance=settings)
    assert read_provenance(out)["settings"] == settings
    before = out.read_bytes()
    changed = {"model": {"layers": [{"width": 3}, {"width": 5}]}, "seed": 1}
    with pytest.raises(ProvenanceMismatch) as info:
        sweep(points, out, provenance=changed)
    assert str(info.value) == (
        f"sweep: {out} was made with model.layers.1.width=4, this run has 5; "
        f"write to another file or delete it"
    )
    with pytest.raises(ProvenanceMismatch, match=r"was made with seed=1, this run has nothing"):
        sweep(points, out, provenance=Provenance({"model": settings["model"]}))
    assert out.read_bytes() == before
    # without settings to compare, a store that records some is not resumed either
    with pytest.raises(ProvenanceMismatch, match=r"this run gives none to compare"):
        sweep(points, out)
    # notes are recorded, not compared; the same settings resume
    sweep(points, out, provenance=Provenance(settings, notes={"who": "someone else"}))
    assert out.read_bytes() == before
    with pytest.raises(InvalidParameter, match="`settings` must be JSON data"):
        Provenance({"x": float("nan")})


def test_a_store_without_rows_takes_the_new_settings_and_a_failed_first_run_leaves_nothing(
    tmp_path: Path,
) -> None:
    points, out = grid((0.3,), ((0.8, 0.5),), (0.0,)), tmp_path / "s.csv"
    out.write_text(",".join(["key", "yd2_m", "yc_m", "zc_m", "payload_kg", "status", "reason",
                             *sweep_points.FIELDS]) + "\n")
    provenance_path(out).write_text(json.dumps(            # left by a deleted store
        {"format": "bracing-sweep-provenance/1", "settings": {"stale": True}}))
    sweep(points, out, provenance={"run": 2})
    assert read_provenance(out)["settings"] == {"run": 2}
    # without provenance, a new store does not keep a record that would vouch for it
    out.unlink()
    sweep(points, out)
    assert not provenance_path(out).exists()

    # the executor fails before any row: neither the store nor its record is left behind
    crash = tmp_path / "crash.csv"
    with pytest.raises(SweepError, match="a worker process died"):
        run_sweep(grid((0.9,), ((0.8, 0.5),), (0.4,)), sweep_points.crashing, crash,
                  fields=sweep_points.FIELDS, workers=1, progress=False,
                  provenance={"run": 1})
    assert not crash.exists() and not provenance_path(crash).exists()


def test_first_difference_walks_tables_and_lists_of_tables() -> None:
    old = {"a": 1, "braces": [{"k": 0.1, "v": [0.4, 0.0]}], "gone": True}
    assert first_difference(old, json.loads(json.dumps(old))) is None
    assert first_difference(old, {**old, "braces": [{"k": 0.1, "v": [0.5, 0.0]}]}) == (
        ("braces", "0", "v"), [0.4, 0.0], [0.5, 0.0]  # a vector is one value
    )
    path, was, now = first_difference(old, {"a": 1, "braces": old["braces"]})
    assert path == ("gone",) and was is True and now is not None and now is not True
    path, was, _ = first_difference(old, {**old, "braces": [*old["braces"], {"k": 0.2}]})
    assert path == ("braces", "1") and was is not None
