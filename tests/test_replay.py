"""Replay: reading output folders, resampling, kinematics, the recorded scene, HTML and the CLI.

The output folders here are synthetic (a smooth joint trajectory of planar4r written in the
format of ``bracing simulate --out DIR``), so these tests do not depend on the simulator.
"""

from __future__ import annotations

import json
import os
import re
import select
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from helpers import (
    PANDA_LOCKED,
    REPO,
    clip_tracks,
    decoded_commands,
    f32,
    fn_trajectory,
    joint_trajectory,
    mesh_arrays,
    page_meshes,
    planar_points,
    quat_matrix,
    reduced_panda,
    write_output_dir,
)

from bracing import cli
from bracing.errors import BracingError, InvalidFrame, InvalidParameter, OutputRefused
from bracing.replay import (
    ReplayError,
    ReplayRun,
    replay_frames,
    resample,
    root_names,
    scene_html,
    show,
    write_html,
)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("braced")
    write_output_dir(out)
    return out


@pytest.fixture(scope="module")
def free_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("free")
    write_output_dir(out, mode="free", phase=0.8)
    return out
















# ------------------------------------------------------------------------------ reading runs


def test_from_output_dir_reads_the_contract(run_dir: Path, free_dir: Path) -> None:
    run = ReplayRun.from_output_dir(run_dir)
    assert run.label == "synthetic (braced)" and run.mode == "braced"
    assert run.robot == "planar4r" and run.hand_frame == "hand" and run.payload_kg == 0.5
    assert run.q.shape == (301, 4) and run.fn.shape == (301, 1) and run.t[-1] == 3.0
    assert run.brace_frames == ("elbow",)
    normal, offset = run.surfaces[0]
    np.testing.assert_array_equal(normal, [0, 0, 1])  # normalised
    assert offset == 0.3
    assert run.target_center[0] == 0.0 and run.target_radius_m == 0.1
    np.testing.assert_array_equal(run.target_normal, [1, 0, 0])
    free = ReplayRun.from_output_dir(free_dir, label="twin")
    assert free.label == "twin" and free.fn.shape == (301, 0)


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda d: (d / "scenario.json").unlink(), "scenario.json is missing"),
        (lambda d: (d / "timeseries.csv").unlink(), "timeseries.csv is missing"),
        (lambda d: _edit_json(d, lambda s: s["target"].pop("radius_m")), "'target.radius_m'"),
        (lambda d: _edit_json(d, lambda s: s.pop("hand_frame")), "'hand_frame'"),
        (lambda d: _edit_json(d, lambda s: s["braces"][0].pop("normal")), "'braces[0].normal'"),
        (lambda d: _edit_json(d, lambda s: s["braces"].append(s["braces"][0])), "2 braces"),
        (lambda d: _edit_csv(d, lambda h: h.replace("q1,", "qq,")), "no column 'q1'"),
        (lambda d: _edit_csv(d, lambda h: h.replace("t,", "time,", 1)), "no column 't'"),
        (lambda d: (d / "scenario.json").write_text("{"), "not valid JSON"),
    ],
)
def test_from_output_dir_errors_name_what_is_missing(tmp_path: Path, damage, message) -> None:
    write_output_dir(tmp_path, duration_s=0.2)
    damage(tmp_path)
    with pytest.raises(ReplayError, match=re.escape(message)) as err:
        ReplayRun.from_output_dir(tmp_path)
    assert "\n" not in str(err.value) and isinstance(err.value, BracingError)


def _edit_json(folder: Path, edit) -> None:
    data = json.loads((folder / "scenario.json").read_text())
    edit(data)
    (folder / "scenario.json").write_text(json.dumps(data))


def _edit_csv(folder: Path, edit) -> None:
    path = folder / "timeseries.csv"
    head, _, rest = path.read_text().partition("\n")
    path.write_text(edit(head) + "\n" + rest)


def test_run_validation() -> None:
    base = dict(
        label="x",
        robot="planar4r",
        payload_kg=0.0,
        t=[0.0, 1.0],
        q=np.zeros((2, 4)),
        fn=np.zeros((2, 0)),
        brace_frames=(),
        surfaces=(),
        hand_frame="hand",
        target_center=[0, 0, 1],
        target_radius_m=0.1,
    )
    ReplayRun(**base)
    for change, field in [
        ({"t": [1.0, 0.0]}, "t:"),
        ({"q": np.zeros((3, 4))}, "q:"),
        ({"fn": np.zeros((2, 2))}, "fn:"),
        ({"target_radius_m": -1}, "target_"),
        ({"brace_frames": ("elbow",), "fn": np.zeros((2, 1))}, "surfaces:"),
    ]:
        with pytest.raises(InvalidParameter, match=field):
            ReplayRun(**{**base, **change})
    with pytest.raises(InvalidFrame, match=r"frames: .*elbow"):
        replay_frames(ReplayRun(**{**base, "hand_frame": "nose"}))
    with pytest.raises(InvalidParameter, match="nq = 4"):
        replay_frames(ReplayRun(**{**base, "q": np.zeros((2, 3))}))


# ----------------------------------------------------------------- resampling and kinematics


def test_resample_30_s_at_30_fps_gives_901_frames() -> None:
    t = np.linspace(0.0, 30.0, 7001)
    run = ReplayRun(
        "r",
        "planar4r",
        0.0,
        t,
        joint_trajectory(t),
        fn_trajectory(t)[:, None],
        ("elbow",),
        (([0, 0, 1], 0.0),),
        "hand",
        [0, 0, 1],
        0.1,
    )
    tf, qf, fnf = resample(run, 30.0)
    assert tf.shape == (901,) and qf.shape == (901, 4) and fnf.shape == (901, 1)
    np.testing.assert_allclose(tf, np.arange(901) / 30.0, atol=1e-12)
    for i in range(4):
        np.testing.assert_array_equal(qf[:, i], np.interp(tf, t, run.q[:, i]))
    np.testing.assert_array_equal(fnf[:, 0], np.interp(tf, t, run.fn[:, 0]))


def test_resample_keeps_the_last_of_equal_times() -> None:
    t = np.array([0.0, 0.5, 0.5, 1.0])
    q = np.array([[0.0], [1.0], [3.0], [3.0]]) * np.ones((1, 4))
    run = ReplayRun("r", "planar4r", 0.0, t, q, np.zeros((4, 0)), (), (), "hand", [0, 0, 1], 0.1)
    tf, qf, _ = resample(run, 2.0)
    np.testing.assert_array_equal(tf, [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(qf[:, 0], [0.0, 3.0, 3.0])
    with pytest.raises(InvalidParameter, match="fps"):
        resample(run, 0.0)


def test_hand_and_brace_kinematics_match_the_analytic_arm(run_dir: Path) -> None:
    run = ReplayRun.from_output_dir(run_dir)
    fr = replay_frames(run, 30.0)
    assert len(fr.t) == 91
    np.testing.assert_allclose(fr.hand, planar_points(fr.q, 4), atol=1e-12)
    np.testing.assert_allclose(fr.brace[:, 0], planar_points(fr.q, 2), atol=1e-12)
    # the payload visual sits at the hand
    np.testing.assert_allclose(fr.geom_pos[:, -1], fr.hand, atol=1e-12)


# ---------------------------------------------------------------------------- the static page


def test_static_page_is_self_contained_and_animates_the_hand(run_dir: Path, free_dir: Path) -> None:
    runs = [ReplayRun.from_output_dir(run_dir), ReplayRun.from_output_dir(free_dir)]
    page = scene_html(runs, fps=30.0)
    assert set(re.findall(r"https?://[^\s\"'<>)]+", page)) <= {"http://www.w3.org/1999/xhtml"}
    assert "fetch(" not in page.split("var viewer = new MeshCat.Viewer")[1]
    commands = decoded_commands(page)
    assert commands[-1]["type"] == "set_animation"
    clips = {a["path"]: a["clip"] for a in commands[-1]["animations"]}
    roots = root_names(runs)
    assert roots == ["synthetic_braced", "synthetic_free"]
    for run, root in zip(runs, roots, strict=True):
        clip = clips[f"/meshcat/{root}/hand_marker"]
        assert clip["fps"] == 30.0 and clip["duration"] == pytest.approx(3.0)
        (track,) = clip["tracks"]
        assert track["name"] == ".position"
        np.testing.assert_array_equal(f32(track["times"]), np.arange(91))
        hand = planar_points(resample(run, 30.0)[1], 4)
        np.testing.assert_allclose(f32(track["values"]).reshape(-1, 3), hand, atol=1e-6)
        pieces = [c for p, c in clips.items() if p.startswith(f"/meshcat/{root}/hand_path/")]
        assert len(pieces) == 30  # 90 frames in pieces of 3, each shown at its last frame
        assert [f32(c["tracks"][0]["times"])[1] for c in pieces] == list(range(3, 91, 3))
    # the braced run has an arrow, the free one only the brace point
    assert f"/meshcat/{roots[0]}/brace_0/shaft" in clips
    assert f"/meshcat/{roots[1]}/brace_0/shaft" not in clips
    # the twin sits beside the first run (along y), not on top of it
    offsets = {
        c["path"]: c["matrix"][12:15]
        for c in commands
        if c["type"] == "set_transform" and c["path"] in {f"/meshcat/{r}" for r in roots}
    }
    dy = offsets[f"/meshcat/{roots[1]}"][1] - offsets[f"/meshcat/{roots[0]}"][1]
    hand_y = [replay_frames(r).points[:, 1] for r in runs]
    assert dy > np.ptp(np.concatenate(hand_y))


def test_write_html_is_atomic(run_dir: Path, tmp_path: Path, monkeypatch) -> None:
    target = tmp_path / "sub" / "replay.html"
    path = write_html(run_dir, target)
    assert path == target and path.stat().st_size > 500_000
    assert path.read_text().startswith("<!DOCTYPE html>")
    before = target.read_bytes()

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OutputRefused, match="cannot write"):
        write_html(run_dir, target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in target.parent.iterdir()) == ["replay.html"]  # no temp left
    monkeypatch.undo()
    with pytest.raises(InvalidParameter, match="fps"):
        write_html(run_dir, tmp_path / "bad.html", fps=-1.0)
    assert not (tmp_path / "bad.html").exists()


def test_show_gives_an_iframe_for_notebooks(run_dir: Path) -> None:
    view = show(ReplayRun.from_output_dir(run_dir), fps=10.0, height_px=300)
    out = view._repr_html_()
    assert out.count("<iframe") == 1 and 'srcdoc="' in out and "height: 300px" in out
    srcdoc = out.split('srcdoc="', 1)[1].split('" style=', 1)[0]
    assert '"' not in srcdoc and "&quot;" in srcdoc


# ------------------------------------------------------------------------------------ the CLI


def test_cli_writes_html(run_dir: Path, free_dir: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "r.html"
    assert cli.main(["replay", str(run_dir), "--html", str(out), "--twin", str(free_dir)]) == 0
    assert "wrote" in capsys.readouterr().out
    roots = {c["path"] for c in decoded_commands(out.read_text()) if c["type"] == "set_transform"}
    assert {"/meshcat/synthetic_braced", "/meshcat/synthetic_free"} <= roots


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["replay", "/no/such/folder_or_scenario", "--html", "x.html"], "no/such"),
        (["replay", "{run}"], "nothing to do"),
        (["replay", "{run}", "--html", "x.html", "--twin"], "--twin needs DIR"),
        (["replay", "{run}", "--html", "x.html", "--twin", "/nope"], "not an output folder"),
        (["replay", "{run}", "--html", "x.html", "--set", "mode=free"], "--set applies"),
        (["replay", "{run}", "--html", "x.html", "--fps", "0"], "--fps"),
        (["replay", "{run}", "--html", "x.html", "--robot", "ur5"], "--robot apply to a scenario"),
        (["replay", "{run}", "--html", "x.html", "--brace", "elbow", "--hand", "hand"],
         "--brace/--hand apply to a scenario SOURCE"),
        (["replay", "fig4_braced", "--html", "x.html", "--brace", "elbow,hand"],
         "--brace: the scenario has 1 brace point(s), got 2"),
        (["replay", "{run}", "--serve", "--host", "nope"], "--host: must be an IP address"),
        (["replay", "{run}", "--html", "x.html", "--host", "127.0.0.1"], "give --serve too"),
    ],
)
def test_cli_errors_are_one_line(
    argv, message, run_dir: Path, tmp_path: Path, capsys, monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert cli.main([a.replace("{run}", str(run_dir)) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("bracing: error: ") and err.count("\n") == 1 and message in err
    assert not (tmp_path / "x.html").exists()


def listening_sockets(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every listening TCP socket of a process and its children."""
    psutil = pytest.importorskip("psutil")
    procs = [psutil.Process(pid), *psutil.Process(pid).children(recursive=True)]
    return sorted((c.laddr.ip, c.laddr.port) for p in procs
                  for c in p.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN)


@pytest.mark.parametrize("host", [None, "127.0.0.2"])
def test_cli_serve_listens_where_told_and_stops_on_ctrl_c(run_dir: Path, host: str | None) -> None:
    """``--serve`` binds the viewer's web side and its ZeroMQ side to 127.0.0.1 (nothing on
    0.0.0.0 or [::]); ``--host`` moves the web side (127.0.0.2: another loopback address, so the
    test opens nothing to the network). The sockets are read from the kernel (psutil)."""
    extra = [] if host is None else ["--host", host]
    proc = subprocess.Popen(
        [sys.executable, "-m", "bracing.cli", "replay", str(run_dir), "--serve", "--fps", "10",
         *extra],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line, deadline = "", time.monotonic() + 60.0
        while "meshcat:" not in line and time.monotonic() < deadline and proc.poll() is None:
            ready, _, _ = select.select([proc.stdout], [], [], 1.0)
            if ready:
                line = proc.stdout.readline()
        url = re.search(r"(http://([0-9.]+):(\d+)/static/)", line)
        assert url, f"no URL printed: {line!r} {proc.poll()}"
        web_host, web_port = url.group(2), int(url.group(3))
        assert web_host == (host or "127.0.0.1")
        sockets = listening_sockets(proc.pid)
        assert (web_host, web_port) in sockets and len(sockets) == 2  # web and ZeroMQ
        assert {a for a, _ in sockets} == {"127.0.0.1", web_host}, sockets
        with urllib.request.urlopen(url.group(1), timeout=10) as resp:
            assert resp.status == 200 and b"meshcat" in resp.read().lower()
        if host is not None:  # the web side is on 127.0.0.2 only
            with pytest.raises(urllib.error.URLError):
                urllib.request.urlopen(f"http://127.0.0.1:{web_port}/static/", timeout=5)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 130  # Ctrl-C: "130 interrupted" (README)
        assert proc.stdout.read().strip().endswith("meshcat: stopped")
        assert "warning" not in proc.stderr.read()  # loopback: nothing to warn about
        with pytest.raises(urllib.error.URLError):  # the server is gone too
            urllib.request.urlopen(url.group(1), timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


def test_live_server_binds_loopback_by_default_and_names_bad_hosts() -> None:
    from bracing.replay import start_server, stop_server
    from bracing.replay.live import share_warning

    vis = start_server()
    try:
        sockets = listening_sockets(vis.window.server_proc.pid)
        assert len(sockets) == 2 and {a for a, _ in sockets} == {"127.0.0.1"}, sockets
        assert vis.url() == f"http://127.0.0.1:{max(p for _, p in sockets)}/static/"
    finally:
        stop_server(vis)
    assert vis.window.server_proc.poll() is not None
    with pytest.raises(ReplayError, match=r"cannot listen on 192\.0\.2\.1") as err:
        start_server("192.0.2.1")  # TEST-NET-1: an address of no machine
    assert "\n" not in str(err.value)
    with pytest.raises(InvalidParameter, match="host: must be an IP address"):
        start_server("example.org")
    for host in ("127.0.0.1", "127.0.0.2", "::1", "localhost"):
        assert share_warning(host, "http://x/") is None
    for host in ("0.0.0.0", "::", "192.168.1.5"):
        warning = share_warning(host, "http://x:7000/static/")
        assert warning is not None and "\n" not in warning
        assert warning.startswith("bracing: warning: ") and f"listens on {host}" in warning


def test_cli_simulates_a_scenario_and_its_free_twin(tmp_path: Path) -> None:
    """The scenario branch, wired to the simulator (skipped while the simulator is missing)."""
    scenario = pytest.importorskip("bracing.scenario", reason="the simulator is not built yet")
    pytest.importorskip("bracing.io", reason="the simulator is not built yet")
    names = [n for n in scenario.scenario_names() if scenario.load_scenario(n).mode == "braced"]
    if not names:
        pytest.skip("no braced scenario is shipped")
    out = tmp_path / "twin.html"
    argv = ["replay", names[0], "--twin", "--set", "duration_s=0.5", "--html", str(out)]
    assert cli.main(argv) == 0
    roots = {c["path"] for c in decoded_commands(out.read_text()) if c["type"] == "set_transform"}
    assert {f"/meshcat/{names[0]}_braced", f"/meshcat/{names[0]}_free"} <= roots


# ----------------------------------------------------------------- spatial arms (issue 5 gaps)
@pytest.mark.slow
def test_spatial_replay_follows_the_stylus_tip_of_the_simulated_hand() -> None:
    from bracing.replay import as_replay_run, replay_frames
    from bracing.scenario import load_scenario
    from bracing.simulation import simulate

    res = simulate(load_scenario("ur5_table_braced", ["duration_s=0.3", "output_dt_s=0.1"]))
    run = as_replay_run(res)
    frames = replay_frames(run, fps=10.0)
    assert frames.hand.shape == (4, 3)
    np.testing.assert_allclose(frames.hand, res.hand, atol=1e-6)       # csv has 10 digits
    np.testing.assert_allclose(frames.brace[:, 0], res.brace[:, 0], atol=1e-6)


def test_replay_of_an_arm_with_locked_joints_uses_the_reduced_model() -> None:
    import pinocchio as pin

    from bracing.replay import ReplayRun, replay_frames
    from bracing.robots import resolve_robot

    src = resolve_robot("panda")
    full = pin.buildModelFromUrdf(str(src.urdf_path))
    fingers = tuple(n for n in full.names if "finger" in n)
    assert len(fingers) == 2
    q = np.tile(np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.6, 0.8]), (3, 1))
    run = ReplayRun(label="panda", robot="panda", payload_kg=0.0, t=np.array([0.0, 0.5, 1.0]),
                    q=q, fn=np.zeros((3, 0)), brace_frames=(), surfaces=(),
                    hand_frame="panda_hand", target_center=np.array([0.5, 0.0, 0.4]),
                    target_radius_m=0.1, locked_joints=fingers)
    frames = replay_frames(run, fps=2.0)
    reduced = pin.buildReducedModel(full, [full.getJointId(n) for n in fingers], pin.neutral(full))
    data = reduced.createData()
    pin.framesForwardKinematics(reduced, data, q[0])
    np.testing.assert_allclose(frames.hand[0], data.oMf[reduced.getFrameId("panda_hand")]
                               .translation, atol=1e-12)






def test_cli_replays_a_panda_run_with_locked_joints(tmp_path: Path) -> None:
    """Issue 'Trust at first contact', item 3: ``bracing replay OUT --html`` of a Panda run
    (fingers and joint 3 locked) used to fail with 'expected 9, got 7'. The page's hand, gripper
    and finger tracks must equal forward kinematics of the reduced model built here."""
    import pinocchio as pin

    from bracing.io import read_timeseries

    out, html_path = tmp_path / "run", tmp_path / "panda.html"
    assert cli.main(["simulate", "panda_table_braced", "--quiet", "--set", "duration_s=0.4",
                     "--out", str(out)]) == 0
    assert tuple(json.loads((out / "scenario.json").read_text())["locked_joints"]) == PANDA_LOCKED
    assert cli.main(["replay", str(out), "--html", str(html_path), "--fps", "10"]) == 0
    page = html_path.read_text()
    tracks = clip_tracks(decoded_commands(page))
    root = "/meshcat/panda_table_braced_braced"
    model, visual = reduced_panda(PANDA_LOCKED)
    data, vdata = model.createData(), visual.createData()
    cols = read_timeseries(out)
    assert model.nq == 6 == sum(1 for c in cols if re.fullmatch(r"q\d+", c))
    hand = tracks[f"{root}/hand_marker"][".position"].reshape(-1, 3)
    for k in range(5):  # frames at 0, 0.1, ..., 0.4 s are CSV samples
        row = int(np.argmin(np.abs(cols["t"] - k / 10)))
        q = np.array([cols[f"q{j}"][row] for j in range(1, 7)])
        pin.framesForwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, visual, vdata)
        want = [cols["hand_x"][row], cols["hand_y"][row], cols["hand_z"][row]]  # the simulator's
        np.testing.assert_allclose(hand[k], want, atol=1e-5)
        for name in ("panda_hand_0", "panda_leftfinger_0", "panda_rightfinger_0", "panda_link5_0"):
            i = visual.getGeometryId(name)
            got = tracks[f"{root}/arm/visuals/{name}"]
            np.testing.assert_allclose(got[".position"].reshape(-1, 3)[k],
                                       vdata.oMg[i].translation, atol=1e-5)
            rot = quat_matrix(got[".quaternion"].reshape(-1, 4)[k])
            np.testing.assert_allclose(rot, vdata.oMg[i].rotation, atol=1e-5)


def test_static_page_stores_each_mesh_once_as_the_vertices_and_faces_of_its_file(
        tmp_path: Path) -> None:
    """Two Panda runs draw 22 mesh geometries from 10 files (both fingers use finger.dae): the
    page holds each mesh once, as vertices and triangles (no file: no COLLADA text), and every
    command that draws a mesh names it. Each mesh is the one assimp (coal, Pinocchio's own
    loader, an independent parser) reads from that geometry's file: the same points to 1e-6 m
    and the same number of triangles."""
    from scipy.spatial import cKDTree

    t = np.array([0.0, 1.0])
    q = np.tile([0.0, 1.0, -0.95, 0.0, 3.3, 0.6], (2, 1))
    runs = [ReplayRun(label=f"panda {k}", robot="panda", payload_kg=0.0, t=t, q=q,
                      fn=np.zeros((2, 0)), brace_frames=(), surfaces=(), hand_frame="panda_hand",
                      target_center=[0.8, 0.0, 0.45], target_radius_m=0.03,
                      locked_joints=PANDA_LOCKED) for k in (1, 2)]
    page = scene_html(runs, fps=2.0)
    assert "<COLLADA" not in page and "COLLADA" not in "".join(
        m.decode("latin-1") for m in page_meshes(page))
    commands = decoded_commands(page)
    meshes = page_meshes(page)
    _, visual = reduced_panda(PANDA_LOCKED)
    assert visual.ngeoms == 11 and len({g.meshPath for g in visual.geometryObjects}) == 10
    assert len(meshes) == 10  # each mesh once
    refs = []
    for c in commands:
        if c["type"] == "set_object":
            assert c["object"]["object"]["type"] != "_meshfile_object"
            for geometry in c["object"]["geometries"]:
                if "bracing_mesh" in geometry:
                    assert "array" not in geometry["data"]["index"]
                    refs.append((c["path"], geometry))
    assert len(refs) == 22
    for path, geometry in refs:  # the reference names the mesh of that geometry's file
        geom = visual.geometryObjects[visual.getGeometryId(path.rsplit("/", 1)[-1])]
        arrays = mesh_arrays(geometry, meshes)
        want = np.asarray(geom.geometry.vertices())  # coal's (assimp's) vertices [m]
        got = arrays["position"].astype(float)
        assert len(arrays["index"]) == 3 * geom.geometry.num_tris
        assert arrays["index"].max() == len(got) - 1
        for a, b in ((got, want), (want, got)):  # the same set of points
            assert cKDTree(b).query(a)[0].max() < 1e-6, path
        n = np.linalg.norm(arrays["normal"], axis=1)
        assert np.all(np.abs(n - 1.0) < 0.02)  # int8 unit normals
    inline = scene_html(runs, fps=2.0, _inline_meshes=True)
    assert len(page) < 0.3 * len(inline)  # measured 0.23 (benchmarks/bench_replay.py)


def test_notebook_view_has_a_one_line_text_form(run_dir: Path) -> None:
    """Issue item 16: the cell's output held the page twice (text/html and a 1.4 MB
    text/plain repr). IPython's formatter builds the mimebundle a notebook stores."""
    from IPython.core.formatters import DisplayFormatter

    view = show(ReplayRun.from_output_dir(run_dir), fps=10.0)
    bundle, _ = DisplayFormatter().format(view)
    assert set(bundle) == {"text/plain", "text/html"}
    assert len(bundle["text/plain"]) < 100 and "\n" not in bundle["text/plain"]
    assert "synthetic (braced)" in bundle["text/plain"]
    assert len(bundle["text/html"]) > len(view.html)  # the page itself, escaped into srcdoc


def test_cli_robot_flags_apply_to_a_scenario_source(tmp_path: Path) -> None:
    """``replay --robot/--brace/--hand`` read like ``simulate``'s: the Fig. 4 scenario on a copy
    of the arm whose frames are renamed replays the same hand path as the original."""
    text = (REPO / "robots" / "planar4r.urdf").read_text()
    for old, new in (('"elbow"', '"knee"'), ('"hand"', '"tool"')):
        text = text.replace(old, new)
    urdf = tmp_path / "renamed.urdf"
    urdf.write_text(text)
    base = ["replay", "fig4_braced", "--set", "duration_s=0.5", "--fps", "10"]
    a, b = tmp_path / "a.html", tmp_path / "b.html"
    assert cli.main([*base, "--html", str(a)]) == 0
    assert cli.main([*base, "--html", str(b), "--robot", str(urdf), "--brace", "knee",
                     "--hand", "tool"]) == 0
    ta, tb = (clip_tracks(decoded_commands(p.read_text())) for p in (a, b))
    hand = "/meshcat/fig4_braced_braced/hand_marker"
    np.testing.assert_allclose(tb[hand][".position"], ta[hand][".position"], atol=1e-6)
    from bracing.commands.replay import load_runs

    class Flags:
        robot, brace, hand = str(urdf), "knee", "tool+[0,0,0.1]"

    (run,) = load_runs("fig4_braced", overrides=["duration_s=0.1"], robot_flags=Flags)
    assert run.robot == str(urdf) and run.brace_frames == ("knee",) and run.hand_frame == "tool"
    np.testing.assert_array_equal(run.hand_point_m, [0.0, 0.0, 0.1])


def test_cli_replays_a_free_run_whose_robot_lacks_the_brace_frames(tmp_path: Path) -> None:
    """A free run drops the brace points its robot does not have (the UR5 table scenario on
    example-robot-data's Kinova: no ``forearm_link``); its folder and the scenario itself replay
    without them, as the run had them, instead of failing on the missing frame."""
    out = tmp_path / "run"
    flags = ["--robot", "kinova", "--hand", "j2s6s200_end_effector", "--set", "duration_s=0.3",
             "--set", "initial_q_rad=[]"]
    assert cli.main(["simulate", "ur5_table_free", *flags, "--out", str(out)]) == 0
    assert cli.main(["replay", str(out), "--fps", "10", "--html", str(tmp_path / "a.html")]) == 0
    assert cli.main(["replay", "ur5_table_free", *flags, "--fps", "10",
                     "--html", str(tmp_path / "b.html")]) == 0
    run = ReplayRun.from_output_dir(out)
    assert run.brace_frames == () and run.fn.shape[1] == 0


def test_cli_replay_help_is_plain_text(capsys) -> None:
    with pytest.raises(SystemExit):
        cli.main(["replay", "--help"])
    text = capsys.readouterr().out
    description = text.split("positional arguments:")[0]
    assert "Replay a run in 3-D" in description
    assert "`" not in text and "::" not in text and ":data:" not in text
    for flag in ("--host", "--robot", "--brace", "--hand", "--twin", "--serve", "--html"):
        assert flag in text
