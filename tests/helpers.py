"""Helpers shared by the test modules (one place; conftest.py keeps the fixtures).

The physics references here are *independent* of the code under test: a Pinocchio model parsed
straight from URDF text made by :func:`bracing.arms.planar_arm_urdf` (never
:class:`bracing.model.RobotModel`), the analytic forward kinematics of the planar arm, the paper's
Sec. 4.1 constants typed in by hand, and the power balance of a run. Also: the CLI runner and the
one-line-error check of the bad-input tests, the replay's synthetic run folders and page
decoders, and the synthetic meshes of the replay's safety tests.
"""

from __future__ import annotations

import base64
import gzip
import hashlib
import io
import json
import os
import re
import stat
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from bracing.arms import planar_arm_urdf
from bracing.cli import main

REPO = Path(__file__).resolve().parent.parent
URDF_PATH = REPO / "robots" / "planar4r.urdf"
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

# The paper's Sec. 4.1 constants, typed from the paper (not read from the package).
LINK_L = 0.5  # [m]
LINK_M = 1.0  # [kg]
D_JOINT = 2.9  # [N·m·s/rad]
KT, R_OHM, L_H = 0.2, 0.6, 0.1
IM, K_RED, DM_MOTOR = 1.64e-4, 3.0, 0.1
KM = K_RED * KT  # 0.6 N·m/A at the joint
JM = K_RED**2 * IM  # 1.476e-3 kg·m^2 at the joint
DM = K_RED**2 * DM_MOTOR  # 0.9 N·m·s/rad at the joint
KV = R_OHM / KM  # 1.0 V/(N·m)


def reference_model(payload_kg: float = 0.5, armature: float = 0.0) -> pin.Model:
    """A Pinocchio model of the 4R arm parsed from generated URDF text, with a given payload [kg]
    written into the file and an optional armature [kg·m^2] on every joint."""

    model = pin.buildModelFromXML(planar_arm_urdf(payload_kg=payload_kg))
    model.armature = np.full(model.nv, float(armature))
    return model


def analytic_point(q: np.ndarray, k: int, s: float = LINK_L) -> np.ndarray:
    """World position (x, y, z) [m] of the point at distance ``s`` along link ``k`` (1-based) of the
    planar arm: y = -L sum sin(cumsum q), z = L sum cos(cumsum q)."""
    c = np.cumsum(q)
    lengths = np.full(k, LINK_L)
    lengths[-1] = s
    return np.array([0.0, -np.sum(lengths * np.sin(c[:k])), np.sum(lengths * np.cos(c[:k]))])


def analytic_point_velocity(q: np.ndarray, dq: np.ndarray, k: int, s: float = LINK_L) -> np.ndarray:
    """d/dt of :func:`analytic_point` [m/s]."""
    c = np.cumsum(q)
    w = np.cumsum(dq)
    lengths = np.full(k, LINK_L)
    lengths[-1] = s
    return np.array(
        [0.0, -np.sum(lengths * np.cos(c[:k]) * w[:k]), -np.sum(lengths * np.sin(c[:k]) * w[:k])]
    )


def frame_terms(
    model: pin.Model, data: pin.Data, q: np.ndarray, dq: np.ndarray, name: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(position (3,), linear LWA Jacobian (3, n), classical drift dJ/dt dq (3,)) of a frame,
    each by its own Pinocchio call on ``data``."""
    fid = model.getFrameId(name)
    pin.forwardKinematics(model, data, q, dq, np.zeros(model.nv))
    pin.updateFramePlacements(model, data)
    r = data.oMf[fid].translation.copy()
    drift = pin.getFrameClassicalAcceleration(model, data, fid, LWA).linear.copy()
    J = pin.computeFrameJacobian(model, data, q, fid, LWA)[:3].copy()
    return r, J, drift


def power_balance(result):  # type: ignore[no-untyped-def]
    """Residual (N,) [J] of the power balance along the run, and the input energy (N,) [J]."""
    model = reference_model(payload_kg=result.scenario.payload_kg, armature=JM)
    data = model.createData()
    kinetic = np.array(
        [
            0.5 * dq @ pin.crba(model, data, q) @ dq
            for q, dq in zip(result.q, result.dq, strict=True)
        ]
    )
    potential = np.array([pin.computePotentialEnergy(model, data, q) for q in result.q])
    magnetic = 0.5 * L_H * np.sum(result.i**2, axis=1)
    e_in = result.energy_in.sum(axis=1)
    resistive, viscous, friction, normal = result.losses.T
    stored = (kinetic - kinetic[0]) + (potential - potential[0]) + (magnetic - magnetic[0])
    residual = e_in - (resistive + viscous + friction - normal + stored)
    parts = dict(
        E_in=e_in[-1],
        R_i2=resistive[-1],
        viscous=viscous[-1],
        friction=friction[-1],
        normal_work=normal[-1],
        d_kin=kinetic[-1] - kinetic[0],
        d_pot=potential[-1] - potential[0],
        d_mag=magnetic[-1] - magnetic[0],
    )
    return residual, e_in, parts


def run_cli(argv: list[str], capfd: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run ``bracing`` in this process: (exit status, stdout, stderr at the file descriptors)."""
    capfd.readouterr()
    try:
        rc = main(argv)
    except SystemExit as exc:           # argparse-level errors
        rc = int(exc.code or 0)
    out, err = capfd.readouterr()
    return rc, out, err


def check_one_line_error(rc: int, out: str, err: str, must: list[str], out_dir: Path) -> str:
    lines = err.strip().splitlines()
    assert "Traceback" not in err, err
    assert rc == 2, f"exit status {rc}, stderr {err!r}"
    assert len(lines) == 1, f"stderr is not one line: {err!r}"
    line = lines[0]
    assert line.startswith("bracing: error: "), line
    for s in must:
        assert s in line, f"{s!r} not in {line!r}"
    assert not out_dir.exists(), "an output folder was left behind"
    assert not list(out_dir.parent.glob(f".{out_dir.name}*")), "a temporary folder was left behind"
    assert "energy_J" not in out
    return line


def joint_trajectory(t: np.ndarray, phase: float = 0.0) -> np.ndarray:
    """A smooth planar4r trajectory q(t) [rad], shape (N, 4)."""
    q0 = np.array([0.4, -0.9, 1.1, 0.6])
    return q0 + 0.2 * np.sin(2 * np.pi * np.outer(t, [0.5, 0.7, 0.3, 0.9]) + phase + np.arange(4))


def planar_points(q: np.ndarray, links: int) -> np.ndarray:
    """Analytic position [m] of the tip of link ``links`` (world x = 0 plane): (N, 3)."""
    c = np.cumsum(q[:, :links], axis=1)
    y, z = -LINK_L * np.sin(c).sum(axis=1), LINK_L * np.cos(c).sum(axis=1)
    return np.stack([0 * y, y, z], axis=1)


def fn_trajectory(t: np.ndarray) -> np.ndarray:
    """A normal force [N] between 10 and 30 N."""
    return 20.0 + 10.0 * np.sin(2 * np.pi * 0.5 * t)


def write_output_dir(
    out: Path,
    duration_s: float = 3.0,
    rate_hz: float = 100.0,
    mode: str = "braced",
    phase: float = 0.0,
) -> dict[str, np.ndarray]:
    """Write scenario.json and timeseries.csv of a synthetic planar4r run; return its columns."""
    out.mkdir(parents=True, exist_ok=True)
    t = np.arange(round(duration_s * rate_hz) + 1) / rate_hz
    q = joint_trajectory(t, phase)
    hand, elbow = planar_points(q, 4), planar_points(q, 2)
    cols: dict[str, np.ndarray] = {"t": t}
    for prefix in ("q", "dq", "i", "v"):
        for i in range(4):
            cols[f"{prefix}{i + 1}"] = q[:, i] if prefix == "q" else 0 * t
    if mode == "braced":
        cols["fn1"] = fn_trajectory(t)
    cols.update(
        hand_y=hand[:, 1],
        hand_z=hand[:, 2],
        hand_y_d=hand[:, 1],
        hand_z_d=hand[:, 2],
        elbow_y=elbow[:, 1],
        elbow_z=elbow[:, 2],
        extra=0 * t,
    )
    np.savetxt(
        out / "timeseries.csv",
        np.column_stack(list(cols.values())),
        delimiter=",",
        header=",".join(cols),
        comments="",
        fmt="%.17g",
    )
    scenario = {
        "name": "synthetic",
        "robot": "planar4r",
        "hand_frame": "hand",
        "payload_kg": 0.5,
        "mode": mode,
        "braces": [{"frame": "elbow", "normal": [0.0, 0.0, 2.0], "offset_m": 0.3, "mu": 0.5}],
        "target": {
            "center_m": [float(hand[:, 1].mean()), float(hand[:, 2].mean())],
            "radius_m": 0.1,
            "period_s": 3.0,
        },
    }
    (out / "scenario.json").write_text(json.dumps(scenario))
    return cols


def decoded_commands(page: str) -> list[dict]:
    """The scene commands embedded in a static replay page, decoded."""
    blobs = re.findall(r'^"([A-Za-z0-9+/=]+)",?$', page, flags=re.M)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def page_meshes(page: str) -> list[bytes]:
    """The meshes embedded in a static replay page (gzip, base64), inflated, in the order the
    commands' ``bracing_mesh`` indices count."""
    entries = re.findall(r'^\["b", "([A-Za-z0-9+/=]+)"\],?$', page, flags=re.M)
    return [gzip.decompress(base64.b64decode(b)) for b in entries]


_TYPED = {"Float32Array": "<f4", "Uint32Array": "<u4", "Uint16Array": "<u2", "Int8Array": "i1"}


def mesh_arrays(geometry: dict, meshes: list[bytes]) -> dict[str, np.ndarray]:
    """A stored BufferGeometry's arrays, read from its mesh by their byte ranges, as the page's
    script does: {"position": (V, 3), "normal": (V, 3) in [-1, 1], "uv"?, "index": (3 T,)}."""
    blob = meshes[geometry["bracing_mesh"]]
    data = geometry["data"]
    out = {}
    for name, a in [*data["attributes"].items(), ("index", data["index"])]:
        start, length = a["bracing_bytes"]
        values = np.frombuffer(blob[start:start + length], dtype=_TYPED[a["type"]])
        values = values / 127.0 if a.get("normalized") else values
        out[name] = values.reshape(-1, a["itemSize"]) if a["itemSize"] > 1 else values
    return out


def quat_matrix(xyzw: np.ndarray) -> np.ndarray:
    """The rotation matrix of a unit quaternion given as (x, y, z, w) (three.js order)."""
    x, y, z, w = np.asarray(xyzw, dtype=float) / np.linalg.norm(xyzw)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def clip_tracks(commands: list[dict]) -> dict[str, dict[str, np.ndarray]]:
    """Animation tracks per scene path: {path: {".position": (F, 3), ".quaternion": ...}}."""
    (anim,) = [c for c in commands if c["type"] == "set_animation"]
    out: dict[str, dict[str, np.ndarray]] = {}
    for a in anim["animations"]:
        for track in a["clip"]["tracks"]:
            if isinstance(track["values"], umsgpack.Ext):
                out.setdefault(a["path"], {})[track["name"]] = f32(track["values"])
    return out


def f32(ext: umsgpack.Ext) -> np.ndarray:
    assert ext.type == 0x17
    return np.frombuffer(ext.data, dtype="<f4")


# ------------------------------------------------ locked joints, meshes once, notebook, flags
PANDA_LOCKED = ("panda_joint3", "panda_finger_joint1", "panda_finger_joint2")


def reduced_panda(locked: tuple[str, ...]):
    """The Panda with ``locked`` joints held at 0 and its visuals, built here from the URDF."""
    import pinocchio as pin

    from bracing.robots import erd_share, resolve_robot

    urdf = str(resolve_robot("panda").urdf_path)
    full = pin.buildModelFromUrdf(urdf)
    visual = pin.buildGeomFromUrdf(full, urdf, pin.GeometryType.VISUAL,
                                   package_dirs=[str(erd_share())])
    ids = [full.getJointId(j) for j in locked]
    return pin.buildReducedModel(full, visual, ids, pin.neutral(full))


# ----------------------------------------------------------------------------- the files
CUBE_M = 0.1  # edge of the test cube [m]


def cube() -> tuple[np.ndarray, np.ndarray]:
    """A cube of edge CUBE_M [m] with a corner at the origin: 8 vertices, 12 triangles."""
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float) * CUBE_M
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return v, np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])


XYZ = "".join(f'<param name="{c}" type="float"/>' for c in "XYZ")
ST = "".join(f'<param name="{c}" type="float"/>' for c in "ST")


def collada(images: list[str] = (), comment: str = "", translate=(0.0, 0.0, 0.0),
            doctype: str = "") -> str:
    """A COLLADA 1.4.1 cube with texture coordinates; its one material's diffuse is a texture
    of the first of ``images`` (each an ``<init_from>`` text), else a colour."""
    v, t = cube()
    uv = np.tile([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], (len(t), 1))
    p = " ".join(f"{t[i, k]} {3 * i + k}" for i in range(len(t)) for k in range(3))
    library = "".join(f'<image id="img{i}"><init_from>{path}</init_from></image>'
                      for i, path in enumerate(images))
    diffuse = ('<texture texture="sampler" texcoord="UV"/>' if images
               else '<color sid="diffuse">0.8 0.2 0.1 1</color>')
    return f"""<?xml version="1.0" encoding="utf-8"?>{doctype}
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
<!-- {comment} -->
<asset><unit name="meter" meter="1"/><up_axis>Z_UP</up_axis></asset>
<library_images>{library}</library_images>
<library_effects><effect id="fx"><profile_COMMON>
<newparam sid="surface"><surface type="2D"><init_from>img0</init_from></surface></newparam>
<newparam sid="sampler"><sampler2D><source>surface</source></sampler2D></newparam>
<technique sid="common"><phong><diffuse>{diffuse}</diffuse></phong></technique>
</profile_COMMON></effect></library_effects>
<library_materials><material id="mat"><instance_effect url="#fx"/></material></library_materials>
<library_geometries><geometry id="g"><mesh>
<source id="pos">
<float_array id="pos-a" count="{v.size}">{" ".join(map(str, v.ravel()))}</float_array>
<technique_common><accessor source="#pos-a" count="{len(v)}" stride="3">{XYZ}</accessor>
</technique_common></source>
<source id="uv">
<float_array id="uv-a" count="{uv.size}">{" ".join(map(str, uv.ravel()))}</float_array>
<technique_common><accessor source="#uv-a" count="{len(uv)}" stride="2">{ST}</accessor>
</technique_common></source>
<vertices id="vtx"><input semantic="POSITION" source="#pos"/></vertices>
<triangles material="m0" count="{len(t)}"><input semantic="VERTEX" source="#vtx" offset="0"/>
<input semantic="TEXCOORD" source="#uv" offset="1" set="0"/><p>{p}</p></triangles>
</mesh></geometry></library_geometries>
<library_visual_scenes><visual_scene id="scene"><node id="n">
<translate>{" ".join(map(str, translate))}</translate>
<instance_geometry url="#g"><bind_material><technique_common>
<instance_material symbol="m0" target="#mat"/></technique_common></bind_material>
</instance_geometry></node></visual_scene></library_visual_scenes>
<scene><instance_visual_scene url="#scene"/></scene>
</COLLADA>
"""


def png(color=(255, 0, 0), fmt: str = "PNG") -> bytes:
    from PIL import Image

    out = io.BytesIO()
    Image.new("RGB", (4, 4), color).save(out, fmt)
    return out.getvalue()


def arm_with_meshes(folder: Path, meshes: dict[str, str]) -> Path:
    """The paper's arm (robots/planar4r.urdf) with one more visual per link: ``meshes`` maps a
    link name to a mesh filename (relative to ``folder``, where the URDF is written)."""
    text = (REPO / "robots" / "planar4r.urdf").read_text()
    for link, filename in meshes.items():
        visual = (f'\n    <visual><origin xyz="0 0.05 0.1"/><geometry><mesh filename="{filename}"/>'
                  '</geometry></visual>')
        tag, empty = f'<link name="{link}">', f'<link name="{link}"/>'
        if empty in text:  # a link with nothing in it yet
            text = text.replace(empty, f"{tag}{visual}\n  </link>")
        else:
            assert text.count(tag) == 1
            text = text.replace(tag, tag + visual)
    urdf = folder / "arm.urdf"
    urdf.write_text(text)
    return urdf


# ----------------------------------------------------------------------------- outputs
def snapshot(folder: Path) -> dict[str, tuple[str, str]]:
    """Every entry under ``folder`` (not following symlinks): its type and content hash."""
    out: dict[str, tuple[str, str]] = {}
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            st = p.lstat()
            rel = str(p.relative_to(folder))
            if stat.S_ISLNK(st.st_mode):
                out[rel] = ("link", os.readlink(p))
            elif stat.S_ISREG(st.st_mode):
                out[rel] = ("file", hashlib.sha256(p.read_bytes()).hexdigest())
            elif stat.S_ISDIR(st.st_mode):
                out[rel] = ("dir", "")
            else:
                out[rel] = (stat.filemode(st.st_mode)[0], str(st.st_rdev))
    return out
