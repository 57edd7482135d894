"""A replay page carries only what it draws (issue 14, items 1 and 9).

Each test runs the user's command, ``bracing replay fig4_braced --robot arm.urdf --brace elbow
--hand hand --html page.html``, on a copy of the paper's arm whose link3 has one more visual: a
mesh file built here (a COLLADA cube that names other files, an oversize STL, a broken mesh).
The page is then searched for what must not be in it, raw and inside every base64 and gzip blob
(commands, meshes, data: URIs), decoded recursively.
"""

from __future__ import annotations

import base64
import binascii
import contextlib
import gzip
import io
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import (
    CUBE_M,
    arm_with_meshes,
    collada,
    cube,
    decoded_commands,
    mesh_arrays,
    page_meshes,
    png,
)

REPO = Path(__file__).resolve().parent.parent
EXE = Path(sys.executable).parent / "bracing"
#: what the hostile files hold; none of it may reach a page
SECRET = "bracing-test-secret-5f0c2a91e7"
COMMENT = "bracing-test-dae-comment-83b1d4"
MESH_NODE = "/meshcat/fig4_braced_braced/arm/visuals/link3_0"  # the added visual












def replay_argv(urdf: Path, page: Path) -> list[str]:
    """The user's command: replay the Fig. 4 scenario on that arm into ``page``."""
    return ["replay", "fig4_braced", "--robot", str(urdf), "--brace", "elbow", "--hand", "hand",
            "--set", "duration_s=0.2", "--fps", "5", "--html", str(page)]


def replay(urdf: Path, page: Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    """The user's command as the user runs it (a ``bracing`` process)."""
    return subprocess.run([str(EXE), *replay_argv(urdf, page)], capture_output=True, text=True,
                          timeout=300, cwd=cwd)


def replay_here(urdf: Path, page: Path) -> tuple[int, str]:
    """The same command in this process (``bracing.cli.main``; seconds faster): (status,
    stderr)."""
    from bracing import cli

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        status = cli.main(replay_argv(urdf, page))
    return status, err.getvalue()


# ------------------------------------------------------------------------ searching a page
_B64 = re.compile(rb"[A-Za-z0-9+/]{16,}={0,2}")


def found_in(blob: bytes, needle: bytes, depth: int = 0) -> bool:
    """Whether ``needle`` is in ``blob``: raw, or in any base64 run (at any of its 4
    alignments), any gzip stream, or any of those nested, up to 5 levels."""
    if needle in blob:
        return True
    if depth > 5:
        return False
    if blob[:2] == b"\x1f\x8b":
        try:
            if found_in(gzip.decompress(blob), needle, depth + 1):
                return True
        except (OSError, EOFError):
            pass
    for match in _B64.finditer(blob):
        run = match.group().rstrip(b"=")
        for shift in range(4):
            part = run[shift:]
            part = part[:len(part) - len(part) % 4]
            try:
                decoded = base64.b64decode(part, validate=True)
            except binascii.Error:
                continue
            if found_in(decoded, needle, depth + 1):
                return True
    return False


def test_found_in_sees_through_base64_and_gzip() -> None:
    """The search itself: a secret nested as the tests expect a leak to look is found."""
    inner = b"data:image/png;base64," + base64.b64encode(b"xx" + SECRET.encode() + b"yy")
    outer = base64.b64encode(gzip.compress(b"\x93\xa5head" + inner))
    assert found_in(b'var meshes = [["b", "' + outer + b'"]]', SECRET.encode())
    assert not found_in(b'var meshes = [["b", "' + outer + b'"]]', b"not-there-at-all")


def geometry_of(page: str, node: str) -> tuple[dict, dict]:
    """The set_object command of ``node`` and its mesh geometry's arrays."""
    (command,) = [c for c in decoded_commands(page)
                  if c["type"] == "set_object" and c["path"] == node]
    (geometry,) = [g for g in command["object"]["geometries"] if "bracing_mesh" in g]
    return command, mesh_arrays(geometry, page_meshes(page))


# ------------------------------------------------------------------- item 1: hostile DAE
@pytest.fixture(scope="module")
def hostile(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, subprocess.CompletedProcess]:
    """Three DAEs whose texture is a secret file, named by its absolute path, by ``../`` and by
    ``file://`` (the first two also list the other route as an unused image), with a marker
    comment; the user's replay of an arm that draws them."""
    tmp = tmp_path_factory.mktemp("hostile")
    (tmp / "secret").mkdir()
    secret = tmp / "secret" / "secret.txt"
    secret.write_text(f"{SECRET}\n")
    robot = tmp / "robot"
    robot.mkdir()
    images = {"link1": [str(secret), "../secret/secret.txt"],  # the texture, then an unused one
              "link2": ["../secret/secret.txt", str(secret)],
              "link3": [f"file://{secret}"]}
    for link, names in images.items():
        (robot / f"{link}.dae").write_text(collada(names, comment=COMMENT))
    urdf = arm_with_meshes(robot, {link: f"{link}.dae" for link in images})
    page = tmp / "page.html"
    return page, replay(urdf, page, tmp)


def test_hostile_dae_leaks_no_file_it_names_into_the_page(hostile) -> None:
    """Issue 14 item 1: Pinocchio's visualiser read every file a COLLADA mesh names and stored
    it base64, and the DAE itself went in whole, comments included. Now neither the secret (by
    absolute path, ``../`` or ``file://``) nor the DAE's comment is anywhere in the page, raw
    or in any base64 or gzip blob; the cube is still drawn, from its vertices and faces."""
    page, proc = hostile
    assert proc.returncode == 0, proc.stderr
    text = page.read_text()
    raw = text.encode()
    assert not found_in(raw, SECRET.encode())
    assert not found_in(raw, COMMENT.encode())
    assert not found_in(raw, b"<COLLADA")
    command, arrays = geometry_of(text, MESH_NODE)
    _, t = cube()
    assert len(arrays["index"]) == 3 * len(t)
    np.testing.assert_allclose(np.sort(arrays["position"], axis=0)[[0, -1]],
                               [[0, 0, 0], [CUBE_M] * 3], atol=1e-7)
    assert not command["object"].get("images") and not command["object"].get("textures")


def test_hostile_dae_textures_are_dropped_in_one_line(hostile) -> None:
    _, proc = hostile
    warnings = [x for x in proc.stderr.splitlines() if "warning" in x]
    assert len(warnings) == 1, proc.stderr
    (line,) = warnings
    assert line.startswith("bracing: warning: replay: 3 texture image(s) left out")
    assert "link1.dae" in line and line.count("(outside the mesh's folder)") == 3
    assert SECRET not in proc.stderr  # names the files, never their content


# --------------------------------------------------------------- item 1: which textures
@pytest.fixture(scope="module")
def textured(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict, str]:
    """Six cubes, one per link, each textured by: a PNG in the mesh's folder (kept), a JPEG in
    a subfolder (kept), a text file named .png (dropped), and a PNG outside the folder named by
    ``../``, by its absolute path and by a symlink inside the folder (all three dropped)."""
    tmp = tmp_path_factory.mktemp("textured")
    robot, meshes = tmp / "robot", tmp / "robot" / "meshes"
    (meshes / "tex").mkdir(parents=True)
    images = {"inside.png": png((255, 0, 0)), "tex/inside.jpg": png((0, 0, 255), "JPEG")}
    for name, data in images.items():
        (meshes / name).write_bytes(data)
    (meshes / "fake.png").write_text(f"not an image: {SECRET}\n")
    outside = robot / "outside.png"
    outside.write_bytes(png((0, 255, 0)))
    (meshes / "link.png").symlink_to(outside)
    textures = {"link1": "inside.png", "link2": "tex/inside.jpg", "link3": "fake.png",
                "link4": "../outside.png", "payload": str(outside), "base_link": "link.png"}
    for link, texture in textures.items():
        (meshes / f"{link}.dae").write_text(collada([texture]))
    urdf = arm_with_meshes(robot, {link: f"meshes/{link}.dae" for link in textures})
    page = tmp / "page.html"
    status, stderr = replay_here(urdf, page)
    assert status == 0, stderr
    return page, images, stderr


def _images(page: str, node: str) -> list[bytes]:
    command, _ = geometry_of(page, node)
    out = []
    for image in command["object"].get("images", []):
        head, _, data = image["url"].partition(",")
        out.append((head, base64.b64decode(data)))
    return out


def test_texture_png_and_jpeg_inside_the_mesh_folder_are_kept(textured) -> None:
    page, images, _ = textured
    text = page.read_text()
    root = "/meshcat/fig4_braced_braced/arm/visuals"
    assert _images(text, f"{root}/link1_0") == [("data:image/png;base64",
                                                   images["inside.png"])]
    assert _images(text, f"{root}/link2_0") == [("data:image/jpeg;base64",
                                                   images["tex/inside.jpg"])]
    command, arrays = geometry_of(text, f"{root}/link1_0")
    assert arrays["uv"].shape == (len(arrays["position"]), 2)
    (material,) = command["object"]["materials"]
    assert material["map"] == command["object"]["textures"][0]["uuid"]


def test_texture_that_is_no_image_or_lies_outside_is_dropped(textured) -> None:
    page, _, stderr = textured
    text = page.read_text()
    root = "/meshcat/fig4_braced_braced/arm/visuals"
    for node in ("link3_0", "link4_0", "payload_0", "base_link_0"):
        assert _images(text, f"{root}/{node}") == [], node
        _, arrays = geometry_of(text, f"{root}/{node}")
        assert len(arrays["index"]) == 36  # the cube is drawn, untextured
    assert not found_in(text.encode(), SECRET.encode())
    assert not found_in(text.encode(), png((0, 255, 0)))  # the PNG outside, by any route
    (line,) = [x for x in stderr.splitlines() if "warning" in x]
    assert "4 texture image(s) left out" in line
    assert "'fake.png' (not a PNG or JPEG image)" in line
    assert line.count("(outside the mesh's folder)") == 3


# -------------------------------------------------------------- item 1: the size caps
def test_oversize_stl_is_refused_in_one_line_before_it_is_read(tmp_path: Path) -> None:
    """A 300 MB STL took 79 s and 4.7 GB and gave a 401 MB page. The file is sparse (no disk
    used): its size is refused from the file system, in one line that names the mesh, its link
    and the cap, and no page is written. (That nothing reads it: the next test.)"""
    big = tmp_path / "big.stl"
    with open(big, "wb") as f:
        f.truncate(300_000_000)
    urdf = arm_with_meshes(tmp_path, {"link3": "big.stl"})
    page = tmp_path / "page.html"
    proc = replay(urdf, page, tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("bracing: error: replay: ")
    assert str(big) in proc.stderr and "link 'link3'" in proc.stderr
    assert "300.0 MB" in proc.stderr and "cap of 32.0 MB" in proc.stderr
    assert not page.exists()
    # one byte over the cap is over
    with open(big, "wb") as f:
        f.truncate(32_000_001)
    status, stderr = replay_here(urdf, page)
    assert status == 2 and "32.0 MB, over the cap of 32.0 MB" in stderr and not page.exists()


def test_oversize_mesh_is_refused_without_reading_it(tmp_path: Path, monkeypatch) -> None:
    """The replay's robot loader refuses an oversize mesh before Pinocchio or this package
    open it: both are made to fail if they are asked to read it."""
    import builtins

    import pinocchio as pin

    from bracing.replay import kinematics

    big = tmp_path / "big.stl"
    with open(big, "wb") as f:
        f.truncate(64_000_000)
    urdf = arm_with_meshes(tmp_path, {"link3": "big.stl"})
    real_open = builtins.open

    def guarded_open(file, *args, **kwargs):
        assert os.path.realpath(str(file)) != str(big.resolve()), "the mesh was opened"
        return real_open(file, *args, **kwargs)

    def no_visuals(*args, **kwargs):
        raise AssertionError("Pinocchio was asked to read the visuals")

    monkeypatch.setattr(builtins, "open", guarded_open)
    monkeypatch.setattr(pin, "buildGeomFromUrdf", no_visuals)
    kinematics._load_robot.cache_clear()
    from bracing.replay import ReplayError

    with pytest.raises(ReplayError, match=r"big\.stl.*link 'link3'.*64\.0 MB.*cap of 32\.0 MB"):
        kinematics._load_robot(str(urdf), ())


def test_device_as_a_mesh_is_refused_before_it_is_read(tmp_path: Path) -> None:
    """/dev/zero is endless: a mesh must be a regular file."""
    urdf = arm_with_meshes(tmp_path, {"link3": "/dev/zero"})
    status, stderr = replay_here(urdf, tmp_path / "page.html")
    assert status == 2 and stderr.count("\n") == 1, stderr
    assert "/dev/zero" in stderr and "not a regular file" in stderr


# --------------------------------------------------- item 9: mesh errors name the mesh
@pytest.mark.parametrize(
    ("name", "content", "why"),
    [
        ("broken.stl", b"\x01" * 100, "not an STL file"),
        ("broken.dae", b"garbage, not XML", "not well-formed XML"),
        ("laughs.dae", collada(doctype='<!DOCTYPE COLLADA [<!ENTITY a "aaaaaaaaaa">'
                                       '<!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">]>')
         .encode(), "DOCTYPE"),
        ("external.dae", collada(doctype='<!DOCTYPE COLLADA [<!ENTITY x SYSTEM '
                                         '"file:///etc/hostname">]>').replace(
                                             "<!-- ", "<!-- &x; ").encode(), "DOCTYPE"),
        ("broken.obj", b"v 0 0 0\nv 1 0 0\nf 1 2 9\n", "names vertex 9 of 2"),
    ],
)
def test_broken_mesh_error_names_the_mesh_and_its_link(tmp_path: Path, name: str, content: bytes,
                                                       why: str) -> None:
    """Issue 14 item 9: the loader's error ('From file: /project/src/mesh_loader/assimp.cpp')
    did not name the mesh. Now one line names the file, its link and visual, and why."""
    (tmp_path / name).write_bytes(content)
    urdf = arm_with_meshes(tmp_path, {"link3": name})
    page = tmp_path / "page.html"
    if name == "broken.stl":  # the user's command as the user runs it
        proc = replay(urdf, page, tmp_path)
        status, stderr = proc.returncode, proc.stderr
    else:
        status, stderr = replay_here(urdf, page)
    assert status == 2, stderr
    assert stderr.count("\n") == 1 and stderr.startswith("bracing: error: "), stderr
    assert str(tmp_path / name) in stderr and "link 'link3', visual link3_0" in stderr
    assert why in stderr
    assert not page.exists()


def test_missing_mesh_error_names_the_mesh_and_its_link(tmp_path: Path) -> None:
    urdf = arm_with_meshes(tmp_path, {"link2": "nowhere.stl"})
    status, stderr = replay_here(urdf, tmp_path / "page.html")
    assert status == 2 and stderr.count("\n") == 1, stderr
    assert "'nowhere.stl' (link 'link2', visual link2_0)" in stderr
    assert "no such file" in stderr


# ----------------------------------------------------- the meshes against assimp (coal)
@pytest.mark.parametrize("arm", [
    "ur5", "xarm7",  # COLLADA and STL; the Panda's meshes: test_replay.py's page test
    *(pytest.param(a, marks=pytest.mark.slow) for a in ("ur3", "ur10", "panda", "kinova", "z1")),
])
def test_every_shipped_arm_mesh_reads_as_assimp_reads_it(arm: str) -> None:
    """Every visual mesh of the example-robot-data arms (DAE and STL): the same triangles and
    the same points (1e-6 m) as coal's assimp loader, Pinocchio's own and an independent
    parser; COLLADA node transforms applied, unit and up axis not, as assimp does here."""
    import coal
    from scipy.spatial import cKDTree

    from bracing.replay.meshes import load_mesh, visual_mesh_refs
    from bracing.robots import resolve_robot

    src = resolve_robot(arm)
    refs = visual_mesh_refs(src.urdf_path, src.package_dirs)
    assert refs
    for ref in {os.path.realpath(r.path): r for r in refs}.values():
        mesh = load_mesh(ref.path, ref.where)
        bvh = coal.MeshLoader().load(os.path.realpath(ref.path), np.ones(3))
        want = np.asarray(bvh.vertices())
        assert mesh.triangles == bvh.num_tris, ref.where
        for a, b in ((mesh.positions.astype(float), want), (want, mesh.positions)):
            assert cKDTree(b).query(a)[0].max() < 1e-6, ref.where


def test_collada_node_transforms_are_applied_as_assimp_applies_them(tmp_path: Path) -> None:
    import coal

    from bracing.replay.meshes import load_mesh

    dae = tmp_path / "moved.dae"
    dae.write_text(collada(translate=(1.0, -2.0, 0.5)).replace(
        "<unit name=\"meter\" meter=\"1\"/><up_axis>Z_UP</up_axis>",
        "<unit name=\"mm\" meter=\"0.001\"/><up_axis>Y_UP</up_axis>"))
    mesh = load_mesh(dae, "test")
    want = np.asarray(coal.MeshLoader().load(str(dae), np.ones(3)).vertices())
    got = np.unique(np.round(mesh.positions.astype(float), 6), axis=0)
    np.testing.assert_allclose(got, np.unique(np.round(want, 6), axis=0), atol=1e-7)
    np.testing.assert_allclose(mesh.positions.min(axis=0), [1.0, -2.0, 0.5], atol=1e-7)


def test_mesh_paths_resolve_as_pinocchio_resolves_them(tmp_path: Path) -> None:
    """The size check looks at the file Pinocchio will read: the resolved path of each form a
    URDF uses (relative, sub-folder, ``../``, ``package://``, ``file://``, absolute) and of the
    UR5's and xArm7's visuals is the mesh path Pinocchio's own loader finds."""
    import pinocchio as pin

    from bracing.replay.meshes import visual_mesh_refs
    from bracing.robots import resolve_robot

    robot = tmp_path / "robot"
    (robot / "sub").mkdir(parents=True)
    (tmp_path / "other").mkdir()
    for path in (robot / "a.dae", robot / "sub" / "b.dae", tmp_path / "other" / "c.dae"):
        path.write_text(collada())
    forms = {"link1": "a.dae", "link2": "sub/b.dae", "link3": "../other/c.dae",
             "link4": "package://sub/b.dae", "payload": f"file://{robot / 'a.dae'}",
             "base_link": str(tmp_path / "other" / "c.dae")}
    urdf = arm_with_meshes(robot, forms)
    cases = [(urdf, (robot,))] + [(resolve_robot(a).urdf_path, resolve_robot(a).package_dirs)
                                  for a in ("ur5", "xarm7")]
    for path, dirs in cases:
        model = pin.buildModelFromUrdf(str(path))
        visual = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.VISUAL,
                                       package_dirs=[str(d) for d in dirs])
        theirs = {g.name: os.path.realpath(g.meshPath) for g in visual.geometryObjects
                  if os.path.isfile(g.meshPath)}
        ours = {r.geometry: os.path.realpath(r.path) for r in visual_mesh_refs(path, dirs)}
        assert ours == theirs, path
