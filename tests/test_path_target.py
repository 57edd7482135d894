"""Hand tasks beyond circles (issue 15, item 15): ``[target] kind = "waypoints"`` and ``"csv"``.

The reference is checked against one built here independently of the code under test: scipy's
``CubicSpline(bc_type="clamped")`` through the same points (held at the first point before the
first time and at the last after the last), for r_d, dr_d/dt and d^2 r_d/dt^2; the recorded
``hand_d`` of whole runs against it; the hand's recorded path against it (it must pass each
waypoint near its time); and the two engines against each other on waypoint runs.
"""

from __future__ import annotations

import base64
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import umsgpack
from scipy.interpolate import CubicSpline

from bracing.closed_loop import ClosedLoop
from bracing.control import PathTarget
from bracing.engines import native_available
from bracing.errors import BracingError
from bracing.scenario import load_scenario
from bracing.simulation import Simulation

EXE = Path(sys.executable).with_name("bracing")
ENGINES = ["native", "python"] if native_available() else ["python"]

#: the square of scenarios/ur5_table_square.toml, written here again: times [s], points [m]
SQUARE_T = [0.0, 2.0, 5.0, 8.0, 11.0, 14.0, 16.0]
SQUARE_P = [[0.60, 0.08, 0.56], [0.56, 0.04, 0.56], [0.64, 0.04, 0.56], [0.64, 0.12, 0.56],
            [0.56, 0.12, 0.56], [0.56, 0.04, 0.56], [0.60, 0.08, 0.56]]
#: a path for the paper's arm (y, z) [m] around its circle's centre (0.9, 0.5), at rest at 0 s
ARM_T = [0.0, 2.0, 4.0, 6.0, 8.0]
ARM_P = [[0.9, 0.5], [1.0, 0.6], [0.9, 0.7], [0.8, 0.6], [0.9, 0.5]]
ARM_SETS = ['target.kind="waypoints"', f"target.times_s={ARM_T}", f"target.points_m={ARM_P}"]


def reference(times: list[float], points: np.ndarray, t: np.ndarray, nu: int = 0) -> np.ndarray:
    """scipy's clamped cubic spline (its derivative ``nu``) at t, held outside the times."""
    cs = CubicSpline(times, points, bc_type="clamped")
    inside = cs(np.clip(t, times[0], times[-1]), nu)
    if nu == 0:
        return inside
    out = inside.copy()
    out[(t < times[0]) | (t > times[-1])] = 0.0
    return out


# ------------------------------------------------------------------------- the reference
def test_the_path_is_scipys_clamped_cubic_spline_with_its_derivatives() -> None:
    """Random waypoints (uneven times, 3-D): r_d, dr_d/dt and d^2 r_d/dt^2 of PathTarget equal
    scipy's clamped spline inside, and the held ends outside (at rest before the first time and
    after the last)."""
    rng = np.random.default_rng(7)
    for w in (2, 3, 6, 25):
        times = np.cumsum(rng.uniform(0.2, 3.0, w)) + rng.uniform(0.0, 1.0)
        points = rng.normal(scale=0.3, size=(w, 3))
        target = PathTarget.through(times.tolist(), points)
        t = np.concatenate([np.linspace(times[0] - 1.0, times[-1] + 1.0, 997), times])
        r = np.array([target.position(x)[0] for x in t])
        v = np.array([target.position(x)[1] for x in t])
        a = np.array([target.acceleration(x) for x in t])
        scale = np.abs(points).max()
        assert np.abs(r - reference(list(times), points, t)).max() < 1e-12 * scale
        span = times[-1] - times[0]
        assert np.abs(v - reference(list(times), points, t, 1)).max() < 1e-11 * scale / span
        a_ref = reference(list(times), points, t, 2)
        inside = (t >= times[0]) & (t < times[-1])
        assert np.abs(a[inside] - a_ref[inside]).max() < 1e-9 * scale / span**2
        assert np.all(a[t > times[-1]] == 0.0)
        # through every waypoint, at rest at both ends
        assert np.abs(np.array([target.reference(x) for x in times]) - points).max() < 1e-12
        assert np.all(target.position(times[0])[1] == 0.0)
        assert np.all(target.position(times[-1])[1] == 0.0)


def test_the_ur5_draws_a_square_through_its_four_corners() -> None:
    """scenarios/ur5_table_square.toml on the native engine (the Python one in the engines'
    comparison below): the recorded reference is scipy's spline through the square, the stylus
    tip follows it (RMS e of Eq. 32 under 5 mm, under 6 mm after 3 s; within 4 mm of each
    corner at its time once the start's transient is over), the
    brace holds (f_n within 5 N of f_nd after 1 s, on the table), and the summary's RMS error
    is the one of the hand against scipy's reference."""
    sim = Simulation(load_scenario("ur5_table_square"))
    res = sim.run(engine=ENGINES[0])
    assert res.stop_reason is None and res.t[-1] == pytest.approx(20.0)
    ref = reference(SQUARE_T, np.array(SQUARE_P), res.t)
    assert np.abs(res.hand_d - ref).max() < 1e-12
    e = np.linalg.norm(res.hand - ref, axis=1)          # all three axes are the task's
    assert np.sqrt(np.mean(e**2)) < 5e-3
    assert e[res.t >= 3.0].max() < 6e-3          # after the start (the paper's 3 s, Sec. 4.5)
    for tk, pk in zip(SQUARE_T[1:6], SQUARE_P[1:6], strict=True):   # the corners at their times
        k = int(np.argmin(np.abs(res.t - tk)))
        # measured 5.7 mm at the first (2 s, still in the start's transient), 1.4-3.9 mm after
        bound = 6e-3 if tk < 3.0 else 4e-3
        assert np.linalg.norm(res.hand[k] - pk) < bound, (tk, res.hand[k], pk)
    assert np.all(np.ptp(res.hand[:, :2], axis=0) > 0.07)   # it went round the 8 cm square
    summary = res.summary()
    assert summary["rms_hand_error_m"] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-9)
    assert summary["max_fn_error_after_1s_N"] < 5.0
    assert summary["max_constraint_violation_m"] < 1e-9


def test_the_paper_arm_follows_a_waypoint_path_in_its_plane() -> None:
    """fig4_braced with a 2-D waypoint path: the reference lies in the arm's plane at the hand's
    x, its (y, z) is scipy's spline; the hand tracks it (RMS under 2 cm, the circle's 2.6 cm),
    the elbow stays on the floor at its force."""
    sim = Simulation(load_scenario("fig4_braced", [*ARM_SETS, "duration_s=12"]))
    res = sim.run(engine=ENGINES[0])
    assert res.stop_reason is None
    ref = reference(ARM_T, np.array(ARM_P), res.t)
    assert np.abs(res.hand_d[:, 1:] - ref).max() < 1e-12
    assert np.all(res.hand_d[:, 0] == res.hand_d[0, 0])
    e = np.linalg.norm(res.hand[:, 1:] - ref, axis=1)
    assert np.sqrt(np.mean(e**2)) < 0.02
    assert res.summary()["rms_hand_error_m"] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-9)
    assert res.summary()["max_fn_error_after_1s_N"] < 2.0


@pytest.mark.skipif(len(ENGINES) < 2, reason="the native core is not built")
@pytest.mark.parametrize("case", ["paper arm", "ur5 square"])
def test_both_engines_agree_on_a_waypoint_run(case: str) -> None:
    """The same waypoint run on the native core and the numpy reference: the same reference
    (they evaluate the same polynomial pieces), the same hand path and energy."""
    sc = (load_scenario("fig4_braced", [*ARM_SETS, "duration_s=10"]) if case == "paper arm"
          else load_scenario("ur5_table_square", ["duration_s=6"]))
    sim = Simulation(sc)
    a, b = (sim.run(engine=e) for e in ENGINES)
    assert a.stop_reason is None and b.stop_reason is None
    assert np.abs(a.hand_d - b.hand_d).max() < 1e-14
    assert np.abs(a.hand - b.hand).max() < 1e-6
    assert np.abs(a.q - b.q).max() < 1e-6 * max(1.0, np.abs(b.q).max())
    assert a.energy_in[-1].sum() == pytest.approx(b.energy_in[-1].sum(), rel=1e-6)
    assert a.summary()["rms_hand_error_m"] == pytest.approx(b.summary()["rms_hand_error_m"],
                                                            rel=1e-5)


def test_the_fused_closed_loop_gives_the_classes_numbers_on_a_path() -> None:
    """The Python engine's fast copy of the closed loop evaluates a path target by its class:
    the same rates, bit for bit, at random states (braced and free)."""
    rng = np.random.default_rng(3)
    for mode in ("braced", "free"):
        pb = Simulation(load_scenario("fig4_braced", [*ARM_SETS, f'mode="{mode}"'])).problem()
        fused, classes = ClosedLoop(pb, fused=True), ClosedLoop(pb, fused=False)
        sets = (0,) if mode == "braced" else ()
        for _ in range(5):
            y = classes.initial_state()
            y[:pb.n] += rng.normal(scale=0.1, size=pb.n)
            y[pb.n:3 * pb.n] = rng.normal(size=2 * pb.n)
            t = float(rng.uniform(-1.0, 10.0))
            got, want = fused.derivative(t, y, sets, sets), classes.derivative(t, y, sets, sets)
            for g, w in zip(got, want, strict=True):
                assert np.array_equal(g, w)


# ------------------------------------------------------------------------------ csv files
def _csv(path: Path, header: str, times: list[float], points: list[list[float]]) -> Path:
    rows = [header] + [",".join(repr(float(x)) for x in (t, *p))
                       for t, p in zip(times, points, strict=True)]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_a_csv_file_gives_the_run_of_the_same_waypoints(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """``kind = "csv"`` with the square's points in a file next to the scenario (the path in the
    scenario relative to it, run from another folder): the same samples as the waypoints."""
    study = tmp_path / "study"
    (study / "paths").mkdir(parents=True)
    _csv(study / "paths" / "square.csv", "t_s,x_m,y_m,z_m", SQUARE_T, SQUARE_P)
    text = (Path(__file__).parent.parent / "scenarios" / "ur5_table_square.toml").read_text()
    text = re.sub(r'kind = "waypoints"\ntimes_s = .*?\n\]\n',
                  'kind = "csv"\nfile = "paths/square.csv"\n', text, flags=re.S)
    assert 'file = "paths/square.csv"' in text
    (study / "square_csv.toml").write_text(text)
    monkeypatch.chdir(tmp_path)   # not the scenario's folder
    from_file = load_scenario(str(study / "square_csv.toml"), ["duration_s=3"])
    assert Path(from_file.target.file) == study / "paths" / "square.csv"
    a = Simulation(from_file).run(engine=ENGINES[0])
    b = Simulation(load_scenario("ur5_table_square", ["duration_s=3"])).run(engine=ENGINES[0])
    for name in ("t", "q", "dq", "i", "v", "fn", "hand", "hand_d", "energy_in"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_a_csv_file_of_a_planar_arm_names_its_plane_coordinates(tmp_path: Path) -> None:
    """The paper's arm moves in y-z: its file's header is t_s,y_m,z_m, and it gives the run of
    the same waypoints; a file with the spatial header is refused in one line that says what
    this robot needs."""
    good = _csv(tmp_path / "yz.csv", "t_s,y_m,z_m", ARM_T, ARM_P)
    sets = ['target.kind="csv"', f'target.file="{good}"', "duration_s=2"]
    a = Simulation(load_scenario("fig4_braced", sets)).run(engine=ENGINES[0])
    b = Simulation(load_scenario("fig4_braced", [*ARM_SETS, "duration_s=2"])).run(
        engine=ENGINES[0])
    assert np.array_equal(a.hand_d, b.hand_d) and np.array_equal(a.q, b.q)
    bad = _csv(tmp_path / "xyz.csv", "t_s,x_m,y_m,z_m", ARM_T, [[0.0, *p] for p in ARM_P])
    with pytest.raises(BracingError, match=r"^target\.file: .*xyz\.csv: line 1: the header "
                                           r"must be t_s,y_m,z_m for this robot"):
        Simulation(load_scenario("fig4_braced", ['target.kind="csv"', f'target.file="{bad}"']))


# ---------------------------------------------------------------------------- bad input
def _cli(*argv: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(EXE), *argv], capture_output=True, text=True, timeout=300,
                          cwd=cwd)


@pytest.mark.parametrize(("sets", "message"), [
    (['target.kind="waypoints"', "target.times_s=[0,2,1]", "target.points_m=[[0.9,0.5],"
      "[1.0,0.5],[1.0,0.6]]"], "target.times_s: times must increase, got 1.0 s after 2.0 s"),
    (['target.kind="waypoints"', "target.times_s=[0,2]", "target.points_m=[[0.9,0.5]]"],
     "target.points_m: need one point per time (2), got 1"),
    (['target.kind="waypoints"', "target.times_s=[0]", "target.points_m=[[0.9,0.5]]"],
     "target.times_s: need at least 2 waypoints, got 1"),
    (['target.kind="waypoints"', "target.times_s=[-1,2]",
      "target.points_m=[[0.9,0.5],[1,0.5]]"], "target.times_s: the first time must be >= 0 s"),
    (['target.kind="waypoints"', "target.times_s=[0,2]",
      "target.points_m=[[0.9,0.5],[1,0.5,0.2]]"], "target.points_m: every point needs 2 "
     "(planar) or 3 (spatial) coordinates"),
    (["target.times_s=[0,2]"], "target.times_s: only for kind = 'waypoints', but kind = "
     "'circle'"),
    (['target.kind="csv"'], "target.file: kind = 'csv' needs a CSV file"),
    (['target.kind="csv"', 'target.file="no_such.csv"'], "target.file: no file"),
    (['target.kind="waypoints"', "target.times_s=[0,2]",
      "target.points_m=[[0.9,0.5],[3.0,0.5]]"], "target: the path is out of reach: its point"),
    (['target.kind="circle"', 'target.kind="ellipse"'], "target.kind: must be one of"),
])
def test_bad_waypoints_get_one_line(sets: list[str], message: str, tmp_path: Path) -> None:
    args = [x for s in sets for x in ("--set", s)]
    proc = _cli("simulate", "fig4_braced", "--quiet", *args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("bracing: error: ") and message in proc.stderr, proc.stderr


def test_bad_csv_rows_name_the_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    path.write_text("t_s,y_m,z_m\n0,0.9,0.5\n\n2,1.0,oops\n")
    proc = _cli("simulate", "fig4_braced", "--quiet", "--set", 'target.kind="csv"', "--set",
                f'target.file="{path}"', cwd=tmp_path)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert f"target.file: {path}: line 4: need 3 finite numbers (t_s,y_m,z_m), got 2,1.0,oops" \
        in proc.stderr
    path.write_text("t_s,x_m,y_m,z_m\n0,0.6,0.08,0.56\n")
    proc = _cli("simulate", "ur5_table_square", "--quiet", "--set", 'target.kind="csv"',
                "--set", "target.times_s=[]", "--set", "target.points_m=[]", "--set",
                f'target.file="{path}"', cwd=tmp_path)
    assert proc.returncode == 2 and "need at least 2 waypoints, got 1" in proc.stderr


# ------------------------------------------------------------------------------ commands
def _page_target(page: str) -> tuple[str, np.ndarray]:
    """The type and points of the drawn target of a static replay page."""
    blobs = re.findall(r'^"([A-Za-z0-9+/=]+)",?$', page, flags=re.M)
    for cmd in (umsgpack.unpackb(base64.b64decode(b)) for b in blobs):
        if cmd["type"] == "set_object" and cmd["path"].endswith("/target"):
            obj = cmd["object"]
            pos = obj["geometries"][0]["data"]["attributes"]["position"]["array"]
            return obj["object"]["type"], np.frombuffer(pos.data, dtype="<f4").reshape(-1, 3)
    raise AssertionError("no target in the page")


def test_every_command_takes_a_waypoint_scenario(tmp_path: Path) -> None:
    """simulate (--out, --json), replay (the page draws the reference's path, not a circle),
    optimize and pose run a waypoint scenario; sweep and brace-map, which move a circle's
    centre, refuse it in one line."""
    proc = _cli("simulate", "ur5_table_square", "--quiet", "--set", "duration_s=2", "--out",
                "run", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["rms_hand_error_m"] < 5e-3
    scenario = json.loads((tmp_path / "run" / "scenario.json").read_text())
    assert scenario["target"]["kind"] == "waypoints"
    proc = _cli("replay", "run", "--html", "page.html", "--fps", "5", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    kind, drawn = _page_target((tmp_path / "page.html").read_text())
    cols = np.genfromtxt(tmp_path / "run" / "timeseries.csv", delimiter=",", names=True)
    ref = np.stack([cols["hand_x_d"], cols["hand_y_d"], cols["hand_z_d"]], axis=1)
    assert kind == "Line" and drawn.shape == ref.shape          # an open path, not a loop
    assert np.abs(drawn - ref).max() < 1e-6                     # float32 of the reference
    assert np.abs(drawn - reference(SQUARE_T, np.array(SQUARE_P), cols["t"])).max() < 1e-6
    proc = _cli("optimize", "ur5_table_square", "--vary", "braces.0.fn_desired_N=40:80",
                "--set", "duration_s=4", "--max-evaluations", "4", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert 40 <= json.loads(proc.stdout)["best"]["braces.0.fn_desired_N"] <= 80
    proc = _cli("pose", "ur5_table_square", "--q", "0,-1.0,1.2,1.75,-1.0,-1.5", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    wp = ["--set", 'target.kind="waypoints"', "--set", f"target.times_s={ARM_T}", "--set",
          f"target.points_m={ARM_P}"]
    for argv in (["sweep", "--yd2", "0.4", "--payloads", "0", "--out", "s.csv", *wp],
                 ["brace-map", "--centers-y", "0.9", "--payloads", "0", "--out", "m.parquet",
                  *wp]):
        proc = _cli(*argv, "--no-progress", cwd=tmp_path)
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
        assert "varies the centre of the target circle" in proc.stderr
        assert "'waypoints' target" in proc.stderr
