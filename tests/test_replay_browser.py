"""The replay in a real browser: headless Debian chromium driven by Playwright.

Both the static HTML (opened from file://, network blocked) and the live meshcat server are
paused, seeked to several times, and the scene graph is read back: the hand marker, the payload
visual and the brace arrow must be where forward kinematics puts them, to 1e-5 m (z-up
``object.position`` under /meshcat, see the library notes).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from helpers import fn_trajectory, planar_points, write_output_dir

from bracing.replay import (
    ARROW_HEAD_M,
    ARROW_M_PER_N,
    ReplayRun,
    resample,
    root_names,
    serve,
    start_server,
    stop_server,
    write_html,
)

CHROMIUM = Path("/usr/bin/chromium")
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
FPS = 30.0
TIMES_S = (0.0, 0.5, 1.0, 2.0, 3.0)  # frame times: seek lands exactly on a key
TOL_M = 1e-5

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not CHROMIUM.is_file(), reason=f"{CHROMIUM} is missing (apt-get install -y chromium)"
    ),
]
sync_api = pytest.importorskip(
    "playwright.sync_api",
    reason="playwright is not installed (pip install playwright; no browser download needed)",
)

READ_SCENE = """([roots, times, head_m]) => {
  const node = (names) => {
    let n = viewer.scene_tree;
    for (const k of names) {
      n = n.children[k];
      if (n === undefined) throw new Error('no scene node ' + names.join('/'));
    }
    return n.object;
  };
  const xyz = (v) => [v.x, v.y, v.z];
  const out = [];
  for (const t of times) {
    viewer.animator.seek(t);
    const row = {};
    for (const r of roots) {
      const pieces = node(['meshcat', r, 'hand_path']).children;  // three.js groups
      const arrow = viewer.scene_tree.children.meshcat.children[r].children.brace_0.children;
      row[r] = {
        hand: xyz(node(['meshcat', r, 'hand_marker']).position),
        payload: xyz(node(['meshcat', r, 'arm', 'visuals', 'payload_0']).position),
        brace: xyz(node(['meshcat', r, 'brace_0']).position),
        tail: arrow.shaft ? arrow.shaft.object.position.y : null,  // along n, from the point
        shaft: arrow.shaft ? arrow.shaft.object.scale.y : null,
        tip: arrow.head ? arrow.head.object.position.y + head_m * arrow.head.object.scale.y : null,
        shown: pieces.filter((p) => p.visible).length,
        pieces: pieces.length,
      };
    }
    out.push(row);
  }
  return out;
}"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> list[ReplayRun]:
    """A braced run and a different free twin, 3 s at 100 Hz."""
    braced, free = tmp_path_factory.mktemp("braced"), tmp_path_factory.mktemp("free")
    write_output_dir(braced)
    write_output_dir(free, mode="free", phase=0.8)
    return [ReplayRun.from_output_dir(braced), ReplayRun.from_output_dir(free)]


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture(scope="session")
def live_vis() -> Iterator[object]:
    """One meshcat server for the whole session (library notes, pitfall 16); stopped at the end."""
    vis = start_server()
    try:
        yield vis
    finally:
        stop_server(vis)


def open_page(browser, url: str, block_network: bool):
    page = browser.new_page(viewport={"width": 900, "height": 650})
    errors: list[str] = []
    requests: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    if block_network:

        def route(r):
            requests.append(r.request.url)
            r.abort()

        page.route("http*://**/*", route)
    page.goto(url)
    page.wait_for_function(
        "() => window.viewer && viewer.animator.actions.length > 0", timeout=30_000
    )
    page.evaluate("viewer.animator.pause()")
    return page, errors, requests


def check_scene(page, runs: list[ReplayRun], shots: Path, tag: str) -> None:
    roots = root_names(runs)
    rows = page.evaluate(READ_SCENE, [roots, list(TIMES_S), ARROW_HEAD_M])
    for run, root in zip(runs, roots, strict=True):
        tf, qf, _ = resample(run, FPS)
        # independent reference: q interpolated from the CSV samples, analytic planar FK
        q_ref = np.stack([np.interp(tf, run.t, c) for c in run.q.T], axis=1)
        assert np.array_equal(q_ref, qf)
        hand_ref, elbow_ref = planar_points(q_ref, 4), planar_points(q_ref, 2)
        for t, row in zip(TIMES_S, rows, strict=True):
            k = round(t * FPS)
            got = row[root]
            assert np.abs(np.subtract(got["hand"], hand_ref[k])).max() < TOL_M, (root, t, got)
            assert np.abs(np.subtract(got["payload"], hand_ref[k])).max() < TOL_M, (root, t)
            assert np.abs(np.subtract(got["brace"], elbow_ref[k])).max() < TOL_M, (root, t)
            # the path so far: pieces of 3 frames, each shown once the hand has passed its end
            ends = np.minimum(3 * np.arange(1, 31), len(tf) - 1)
            lo, hi = int(np.sum(ends < k)), int(np.sum(ends <= k))  # a key at t: either side
            assert got["pieces"] == 30 and lo <= got["shown"] <= hi, (root, t, got)
            if run.fn.shape[1]:
                # the arrow ends at the brace point and is 0.01 m/N · f_n long (f_n > 10 N here)
                arrow_m = ARROW_M_PER_N * fn_trajectory(np.array([tf[k]]))[0]
                assert abs(got["tip"]) < TOL_M, (root, t, got)
                assert abs(got["tail"] + arrow_m) < TOL_M, (root, t, got)
                assert abs(got["shaft"] - (arrow_m - ARROW_HEAD_M)) < TOL_M, (root, t, got)
            else:
                assert got["shaft"] is None
    page.evaluate("viewer.animator.seek(1.0)")
    page.wait_for_timeout(300)
    shots.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(shots / f"{tag}_t1.png"))
    assert (shots / f"{tag}_t1.png").stat().st_size > 10_000


def test_static_html_replays_from_file_without_network(browser, runs, tmp_path: Path) -> None:
    html = write_html(runs, tmp_path / "replay.html", FPS)
    page, errors, requests = open_page(browser, html.resolve().as_uri(), block_network=True)
    try:
        duration = page.evaluate("viewer.animator.duration")
        assert duration == pytest.approx(3.0, abs=1e-6)
        assert page.evaluate("viewer.animator.time_scrubber !== null")  # the time slider
        check_scene(page, runs, tmp_path / "shots", "static")
        assert not errors, errors
        assert not requests, requests
    finally:
        page.close()


def test_live_server_replays_the_same_scene(browser, runs, live_vis, tmp_path: Path) -> None:
    serve(runs, FPS, vis=live_vis)
    url = live_vis.url()
    assert url.startswith("http://127.0.0.1:")
    page, errors, _ = open_page(browser, url, block_network=False)
    try:
        check_scene(page, runs, tmp_path / "shots", "live")
        assert not errors, errors
    finally:
        page.close()


def test_static_html_of_a_simulated_run_puts_the_hand_where_the_simulator_did(
        browser, tmp_path: Path) -> None:
    """End to end: ``bracing simulate`` writes a run; the browser's hand marker at several
    times equals the hand position the simulator recorded (its own Pinocchio, in the CSV)."""
    from bracing.cli import main
    from bracing.io import read_timeseries

    out = tmp_path / "run"
    assert main(["simulate", "fig4_braced", "--quiet", "--set", "duration_s=3",
                 "--out", str(out)]) == 0
    run = ReplayRun.from_output_dir(out)
    html = write_html([run], tmp_path / "sim.html", FPS)
    cols = read_timeseries(out)
    page, errors, requests = open_page(browser, html.resolve().as_uri(), block_network=True)
    try:
        rows = page.evaluate(READ_SCENE, [root_names([run]), list(TIMES_S), ARROW_HEAD_M])
        for t, row in zip(TIMES_S, rows, strict=True):
            k = int(np.argmin(np.abs(cols["t"] - t)))
            assert abs(cols["t"][k] - t) < 1e-9          # the frame time is a CSV sample
            want = [cols["hand_x"][k], cols["hand_y"][k], cols["hand_z"][k]]
            got = row[root_names([run])[0]]["hand"]
            assert np.abs(np.subtract(got, want)).max() < TOL_M, (t, got, want)
        page.screenshot(path=str(tmp_path / "sim.png"))
        assert not errors, errors
        assert not requests, requests
    finally:
        page.close()


# ------------------------------------------------------------- a Panda with locked joints
PANDA_GEOMS = ("panda_link5_0", "panda_hand_0", "panda_leftfinger_0", "panda_rightfinger_0")
READ_ARM = """([roots, times, names]) => {
  const visuals = (r) => viewer.scene_tree.children.meshcat.children[r].children.arm.children
    .visuals.children;
  const meshes = {};
  for (const r of roots) {
    meshes[r] = {};
    for (const g of names) {
      const o = visuals(r)[g].children['<object>'].object;  // the mesh the DAE file became
      o.geometry.computeBoundingBox();
      const b = o.geometry.boundingBox;
      meshes[r][g] = {type: o.type, vertices: o.geometry.attributes.position.count,
                      min: [b.min.x, b.min.y, b.min.z], max: [b.max.x, b.max.y, b.max.z],
                      local: o.matrix.elements.slice()};
    }
  }
  const rows = [];
  for (const t of times) {
    viewer.animator.seek(t);
    const row = {};
    for (const r of roots) {
      const hand = viewer.scene_tree.children.meshcat.children[r].children.hand_marker.object;
      row[r] = {hand: [hand.position.x, hand.position.y, hand.position.z]};
      for (const g of names) {
        const o = visuals(r)[g].object;
        row[r][g] = {p: [o.position.x, o.position.y, o.position.z],
                     q: [o.quaternion.x, o.quaternion.y, o.quaternion.z, o.quaternion.w]};
      }
    }
    rows.push(row);
  }
  return {meshes, rows};
}"""


@pytest.fixture(scope="module")
def panda_twin(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path]]:
    """``bracing simulate panda_table_{braced,free} --out`` (2 s) and ``bracing replay B
    --twin F --html``: the user's commands, for a robot with locked joints and meshes."""
    from bracing.cli import main

    tmp = tmp_path_factory.mktemp("panda")
    outs = [tmp / "braced", tmp / "free"]
    for mode, out in zip(("braced", "free"), outs, strict=True):
        assert main(["simulate", f"panda_table_{mode}", "--quiet", "--set", "duration_s=2",
                     "--out", str(out)]) == 0
    page = tmp / "panda.html"
    assert main(["replay", str(outs[0]), "--twin", str(outs[1]), "--html", str(page)]) == 0
    return page, outs


def test_panda_twin_meshes_render_where_forward_kinematics_puts_them(
        browser, panda_twin, tmp_path: Path) -> None:
    """The static page of a Panda run and its free twin (fingers and joint 3 locked, each mesh
    file stored once): in the browser every checked DAE became a mesh whose bounding box is the
    one of the same file loaded by assimp (coal), and at several times the gripper, fingers,
    forearm and hand marker sit where forward kinematics of the reduced model (built here from
    the URDF) and the simulator's own hand record put them."""
    import pinocchio as pin
    from helpers import PANDA_LOCKED, quat_matrix, reduced_panda
    from PIL import Image

    from bracing.io import read_timeseries

    page_path, outs = panda_twin
    runs = [ReplayRun.from_output_dir(o) for o in outs]
    roots = root_names(runs)
    times = [0.0, 0.5, 1.0, 2.0]
    page, errors, requests = open_page(browser, page_path.resolve().as_uri(), block_network=True)
    try:
        got = page.evaluate(READ_ARM, [roots, times, list(PANDA_GEOMS)])
        page.evaluate("viewer.animator.seek(1.0)")
        page.wait_for_timeout(300)
        shot = tmp_path / "panda_t1.png"
        page.screenshot(path=str(shot))
        assert not errors, errors
        assert not requests, requests
    finally:
        page.close()
    model, visual = reduced_panda(PANDA_LOCKED)
    data, vdata = model.createData(), visual.createData()
    for run, out, root in zip(runs, outs, roots, strict=True):
        assert run.locked_joints == PANDA_LOCKED
        for name in PANDA_GEOMS:
            mesh = got["meshes"][root][name]
            vertices = np.array(visual.geometryObjects[visual.getGeometryId(name)]
                                .geometry.vertices())
            assert mesh["type"] == "Mesh" and mesh["vertices"] > 0
            np.testing.assert_allclose(mesh["min"], vertices.min(axis=0), atol=1e-5)
            np.testing.assert_allclose(mesh["max"], vertices.max(axis=0), atol=1e-5)
            np.testing.assert_allclose(mesh["local"], np.eye(4).ravel(), atol=1e-12)
        cols = read_timeseries(out)
        for t, row in zip(times, got["rows"], strict=True):
            k = int(np.argmin(np.abs(cols["t"] - t)))
            assert abs(cols["t"][k] - t) < 1e-9  # the frame is a CSV sample
            want = [cols["hand_x"][k], cols["hand_y"][k], cols["hand_z"][k]]
            np.testing.assert_allclose(row[root]["hand"], want, atol=TOL_M)
            q = np.array([cols[f"q{j}"][k] for j in range(1, model.nq + 1)])
            pin.framesForwardKinematics(model, data, q)
            pin.updateGeometryPlacements(model, data, visual, vdata)
            for name in PANDA_GEOMS:
                pose = vdata.oMg[visual.getGeometryId(name)]
                np.testing.assert_allclose(row[root][name]["p"], pose.translation, atol=TOL_M)
                np.testing.assert_allclose(quat_matrix(row[root][name]["q"]), pose.rotation,
                                           atol=1e-5)
    # the white Panda meshes are on screen (the background gradient and grid have no such
    # pixels; measured 2 % of the view)
    rgb = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert (rgb.min(axis=2) > 190).mean() > 0.005


def test_page_without_decompression_stream_says_so_and_still_animates(browser,
                                                                        panda_twin) -> None:
    """A browser without DecompressionStream cannot inflate the meshes: the page says so in
    one sentence and plays the rest of the scene (hand, path, brace arrows) without errors."""
    page_path, _ = panda_twin
    page = browser.new_page(viewport={"width": 900, "height": 650})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.add_init_script("delete window.DecompressionStream;")
    try:
        page.goto(page_path.resolve().as_uri())
        page.wait_for_function("() => window.viewer && viewer.animator.actions.length > 0",
                               timeout=30_000)
        assert "cannot inflate the meshes" in page.inner_text("body")
        drawn = page.evaluate("""() => Object.values(viewer.scene_tree.children.meshcat.children)
            .map((r) => Object.values(r.children.arm.children.visuals.children)
            .filter((n) => n.children['<object>'] !== undefined).length)""")
        assert drawn == [0, 0]
        assert not errors, errors
    finally:
        page.close()


# ------------------------------------------------------------ meshes drawn whole (issue 14)
READ_MESHES = """(root) => {
  const visuals = viewer.scene_tree.children.meshcat.children[root].children.arm.children
    .visuals.children;
  const out = {};
  for (const g in visuals) {
    const holder = visuals[g].children['<object>'];
    if (holder === undefined) continue;
    const o = holder.object, geo = o.geometry;
    const corners = geo.index ? geo.index.count : geo.attributes.position.count;
    const mats = Array.isArray(o.material) ? o.material : [o.material];
    const isMat = (m) => !!(m && m.isMaterial);
    const groups = geo.groups.length ? geo.groups : [{start: 0, count: corners,
                                                      materialIndex: 0}];
    out[g] = {triangles: corners / 3,
              drawn: groups.filter((x) => isMat(mats[x.materialIndex]))
                           .reduce((n, x) => n + x.count / 3, 0),
              colors: mats.filter(isMat).map((m) => m.color.getHex())};
  }
  return out;
}"""


def test_every_ur5_mesh_is_drawn_whole(browser, tmp_path: Path) -> None:
    """Every UR5 visual (COLLADA, several materials each) is drawn with all the triangles
    assimp (coal) reads from its file, each under a material of its own file: meshcat's own
    COLLADA path gave some of them a nested material list, and those parts were not drawn."""
    import re as regex

    from bracing.replay import load_robot

    t = np.array([0.0, 1.0])
    run = ReplayRun(label="ur5", robot="ur5", payload_kg=0.0, t=t,
                    q=np.tile([0.0, -1.2, 1.5, -0.3, 1.57, 0.0], (2, 1)), fn=np.zeros((2, 0)),
                    brace_frames=(), surfaces=(), hand_frame="tool0",
                    target_center=[0.4, 0.1, 0.3], target_radius_m=0.05)
    html = write_html([run], tmp_path / "ur5.html", 2.0)
    page, errors, requests = open_page(browser, html.resolve().as_uri(), block_network=True)
    try:
        got = page.evaluate(READ_MESHES, root_names([run])[0])
        assert not errors, errors
        assert not requests, requests
    finally:
        page.close()
    visual = load_robot(run).visual_model
    assert sorted(got) == sorted(g.name for g in visual.geometryObjects)
    for geom in visual.geometryObjects:
        mesh = got[geom.name]
        assert mesh["drawn"] == mesh["triangles"] == geom.geometry.num_tris, (geom.name, mesh)
        # its colours are the diffuse colours its file declares (read here with a regex), to
        # one step of 1/255 per channel
        text = Path(geom.meshPath).read_text()
        declared = 255 * np.array(regex.findall(
            r'<color sid="diffuse">([\d.e-]+) ([\d.e-]+) ([\d.e-]+)', text), dtype=float)
        for color in mesh["colors"]:
            rgb = np.array([color >> 16, (color >> 8) & 255, color & 255])
            assert np.abs(declared - rgb).max(axis=1).min() <= 1.0, (geom.name, hex(color))


def test_textured_mesh_shows_its_image_and_a_dropped_one_none(browser, tmp_path: Path) -> None:
    """A COLLADA cube textured by a PNG in its folder is drawn with that image (loaded, 4 x 4
    pixels, from the page itself); a cube whose texture lies outside its folder is drawn
    without one."""
    from helpers import arm_with_meshes, collada, png

    meshes = tmp_path / "robot" / "meshes"
    meshes.mkdir(parents=True)
    (meshes / "red.png").write_bytes(png((255, 0, 0)))
    (tmp_path / "robot" / "green.png").write_bytes(png((0, 255, 0)))
    (meshes / "in.dae").write_text(collada(["red.png"]))
    (meshes / "out.dae").write_text(collada(["../green.png"]))
    urdf = arm_with_meshes(tmp_path / "robot", {"link1": "meshes/in.dae",
                                                "link2": "meshes/out.dae"})
    t = np.array([0.0, 1.0])
    run = ReplayRun(label="textured", robot=str(urdf), payload_kg=0.0, t=t,
                    q=np.tile([0.4, -0.9, 1.1, 0.6], (2, 1)), fn=np.zeros((2, 0)),
                    brace_frames=(), surfaces=(), hand_frame="hand",
                    target_center=[0.0, 0.5, 1.0], target_radius_m=0.1)
    html = write_html([run], tmp_path / "textured.html", 2.0)
    page, errors, requests = open_page(browser, html.resolve().as_uri(), block_network=True)
    try:
        page.wait_for_function("""() => { const v = viewer.scene_tree.children.meshcat.children
            .textured.children.arm.children.visuals.children;
            const m = v.link1_0.children['<object>'].object.material;
            return m.map && m.map.image && m.map.image.complete; }""", timeout=30_000)
        got = page.evaluate("""() => { const v = viewer.scene_tree.children.meshcat.children
            .textured.children.arm.children.visuals.children;
            const mat = (g) => v[g].children['<object>'].object.material;
            return {inside: [mat('link1_0').map.image.width, mat('link1_0').map.image.height,
                             mat('link1_0').map.image.src.slice(0, 22)],
                    outside: mat('link2_0').map};}""")
        assert not errors, errors
        assert not requests, requests
    finally:
        page.close()
    assert got == {"inside": [4, 4, "data:image/png;base64,"], "outside": None}
