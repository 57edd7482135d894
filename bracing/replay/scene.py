"""The meshcat scene of one run or several side by side: :func:`build_scene`.

Per run, under ``/meshcat/<root>``: the arm's URDF visuals, the hand marker and its path, the
target circle, the brace surfaces, the brace points with their force arrows, and a label; all
moving parts are animated from :func:`bracing.replay.kinematics.replay_frames`. Mesh visuals are
drawn from their vertices and faces (:mod:`bracing.replay.meshes`), never from their files.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from pinocchio.visualize import MeshcatVisualizer
from pinocchio.visualize.meshcat_visualizer import hasMeshFileInfo

from bracing.errors import InvalidParameter
from bracing.replay.animation import _Animation
from bracing.replay.kinematics import DEFAULT_FPS, ReplayFrames, ReplayRobot, replay_frames
from bracing.replay.meshes import PageMeshes, load_mesh, mesh_object
from bracing.replay.run import ReplayRun, _as_runs, _unit

#: arrow length per newton of normal force [m/N]
ARROW_M_PER_N = 0.01
#: run colours, in order (braced run first, its twin second)
RUN_COLORS = (0xE67E22, 0x16A085, 0x8E44AD, 0x2980B9, 0xC0392B)
_GAP_M = 0.4  # free space between runs side by side [m]
_PATH_PIECE_S = 0.1  # the hand path grows in pieces of about this duration [s] ...
_MAX_PATH_PIECES = 300  # ... and at most this many per run


class _PlaneGeometry(mg.Geometry):
    """three.js PlaneGeometry: a w × h rectangle [m] in the local x-y plane, facing +z."""

    def __init__(self, width: float, height: float) -> None:
        super().__init__()
        self.width, self.height = width, height

    def lower(self, object_data: Any) -> dict[str, Any]:
        return {"uuid": self.uuid, "type": "PlaneGeometry", "width": self.width,
                "height": self.height}


class _TextTexture(mg.Texture):
    """meshcat's canvas text texture (``_text``): the text drawn on a 256 × 256 canvas."""

    def __init__(self, text: str, font_size: int = 40) -> None:
        super().__init__()
        self.text, self.font_size = text, font_size

    def lower(self, object_data: Any) -> dict[str, Any]:
        return {"uuid": self.uuid, "type": "_text", "text": self.text,
                "font_size": self.font_size, "font_face": "sans-serif"}


def _pose(rotation: np.ndarray | None = None, translation: Any = (0.0, 0.0, 0.0),
          scale: Any = (1.0, 1.0, 1.0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = (np.eye(3) if rotation is None else rotation) * np.asarray(scale, dtype=float)
    T[:3, 3] = translation
    return T


def _frame_with(axis: np.ndarray, column: int) -> np.ndarray:
    """A rotation whose column ``column`` is the unit vector ``axis`` (right-handed)."""
    a = axis / np.linalg.norm(axis)
    ref = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    b = ref - np.dot(ref, a) * a
    b /= np.linalg.norm(b)
    c = np.cross(a, b)
    cols = {0: (a, b, c), 1: (c, a, b), 2: (b, c, a)}[column]
    return np.stack(cols, axis=1)


def _slug(label: str, taken: set[str]) -> str:
    base = re.sub(r"[^A-Za-z0-9_-]+", "_", label).strip("_") or "run"
    name, i = base, 2
    while name in taken:
        name, i = f"{base}_{i}", i + 1
    taken.add(name)
    return name


def root_names(runs: Sequence[ReplayRun]) -> list[str]:
    """The scene root of each run, under ``/meshcat`` (derived from the labels, made unique)."""
    taken: set[str] = set()
    return [_slug(r.label, taken) for r in runs]


def _circle(center: np.ndarray, normal: np.ndarray, radius: float, n: int = 96) -> np.ndarray:
    R = _frame_with(normal, 2)
    phi = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return center + radius * (np.outer(np.cos(phi), R[:, 0]) + np.outer(np.sin(phi), R[:, 1]))


@dataclass(frozen=True)
class _Layout:
    view: np.ndarray  # unit vector from the scene towards the camera
    side: np.ndarray  # unit vector along which the runs sit side by side
    offsets: list[np.ndarray]
    target: np.ndarray  # the camera's orbit centre [m]
    distance_m: float


def _layout(runs: Sequence[ReplayRun], frames: Sequence[ReplayFrames]) -> _Layout:
    normal = runs[0].target_normal  # look at the target circle face on, from slightly above
    up = np.array([0.0, 0.0, 0.3])
    view = _unit(normal + up, "view") if abs(normal[2]) < 0.9 else _unit([0.0, -0.5, 1.0], "view")
    side = np.cross([0.0, 0.0, 1.0], view)
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-9 else np.array([0.0, 1.0, 0.0])
    clouds = []
    for r, f in zip(runs, frames, strict=True):
        label = _label_center(r, f)
        clouds.append(np.vstack([f.points, f.hand, _target_points(r, 16),
                                 label + 0.31 * side + [0, 0, 0.1], label - 0.31 * side]))
    offsets, edge = [], 0.0
    for i, cloud in enumerate(clouds):
        s = cloud @ side
        shift = 0.0 if i == 0 else edge + _GAP_M - float(s.min())
        offsets.append(shift * side)
        edge = float(s.max()) + shift
    every = np.vstack([c + o for c, o in zip(clouds, offsets, strict=True)])
    lo, hi = every.min(axis=0), every.max(axis=0)
    target = (lo + hi) / 2.0
    width = float(np.ptp(every @ side))
    height = float(np.ptp(every[:, 2]))
    half_fov = math.radians(37.5)  # meshcat's default camera: 75° vertical field of view
    distance = 0.62 * max(height, width / 1.5, 0.5) / math.tan(half_fov) + 0.5 * float(
        np.ptp(every @ view))
    return _Layout(view, side, offsets, target, distance)


def _material(color: int, opacity: float = 1.0, kind: type = mg.MeshLambertMaterial) -> Any:
    return kind(color=color, opacity=opacity, transparent=opacity < 1.0)


def build_scene(vis: meshcat.Visualizer, runs: Any, fps: float = DEFAULT_FPS, *,
                arrow_m_per_n: float = ARROW_M_PER_N) -> list[str]:
    """Draw the runs into a meshcat visualizer (live or recording) and set their animation.

    Args:
        vis: the visualizer; its scene under ``/meshcat`` is replaced.
        runs: a :class:`ReplayRun`, an output folder, or a sequence of them (side by side).
        fps: replay frame rate [1/s].
        arrow_m_per_n: brace-force arrow length per newton [m/N].

    Returns:
        The root name of each run under ``/meshcat`` (see :func:`root_names`).
    """
    run_list = _as_runs(runs)
    if not (arrow_m_per_n >= 0 and math.isfinite(arrow_m_per_n)):
        raise InvalidParameter(f"arrow_m_per_n: must be >= 0 m/N, got {arrow_m_per_n}")
    frames = [replay_frames(r, fps) for r in run_list]
    layout = _layout(run_list, frames)
    roots = root_names(run_list)
    anim = _Animation(fps, max(len(f.t) for f in frames))
    page = PageMeshes()
    vis.delete()
    for i, (run, fr, root) in enumerate(zip(run_list, frames, roots, strict=True)):
        color = RUN_COLORS[i % len(RUN_COLORS)]
        vis[root].set_transform(_pose(translation=layout.offsets[i] - layout.target))
        _draw_arm(vis, anim, fr, root, page)
        _draw_hand(vis, anim, fr, root, color, fps)
        _draw_braces(vis, anim, run, fr, root, arrow_m_per_n)
        _draw_static(vis, run, fr, root, color, layout)
    # meshcat's orbit controls always turn about the scene origin: shift the scene instead
    vis["/Grid"].set_transform(_pose(translation=(0.0, 0.0, -layout.target[2])))
    vis["/Axes"].set_transform(_pose(translation=-layout.target))
    rel = layout.view * layout.distance_m  # the camera's position, z up
    vis["/Cameras/default/rotated/<object>"].set_property("position", [rel[0], rel[2], -rel[1]])
    vis.set_animation(anim, play=True, repetitions=1_000_000)
    page.report()
    return roots


def _visual_material(geom: pin.GeometryObject) -> mg.MeshPhongMaterial:
    """The material Pinocchio's meshcat visualiser gives a visual: its URDF colour (or
    Pinocchio's default grey), its opacity, and its Phong terms when the URDF overrides them."""
    def to_int(c: Any) -> int:
        return int(c[0] * 255) * 256**2 + int(c[1] * 255) * 256 + int(c[2] * 255)

    rgba = np.asarray(geom.meshColor, dtype=float)
    material = mg.MeshPhongMaterial(color=to_int(rgba))
    if float(rgba[3]) != 1.0:
        material.transparent, material.opacity = True, float(rgba[3])
    phong = geom.meshMaterial
    if geom.overrideMaterial and isinstance(phong, pin.GeometryPhongMaterial):
        material.properties.update(emissive=to_int(phong.meshEmissionColor),
                                   specular=to_int(phong.meshSpecularColor),
                                   shininess=phong.meshShininess * 100.0)
    return material


class _Visualizer(MeshcatVisualizer):
    """Pinocchio's meshcat visualiser, except that a mesh file is never sent as it is: each is
    drawn from its :class:`bracing.replay.meshes.SafeMesh` (vertices and faces, textures only
    from the mesh's own folder), counted against the page's cap."""

    def __init__(self, robot: ReplayRobot, page: PageMeshes) -> None:
        super().__init__(robot.model, pin.GeometryModel(), robot.visual_model)
        self.robot, self.page = robot, page

    def loadViewerGeometryObject(self, geometry_object: pin.GeometryObject,  # noqa: N802
                                 geometry_type: pin.GeometryType, color: Any = None) -> None:
        if not hasMeshFileInfo(geometry_object):
            super().loadViewerGeometryObject(geometry_object, geometry_type, color)
            return
        mesh = self.robot.meshes.get(geometry_object.name)
        ref = self.robot.mesh_refs.get(geometry_object.name)
        where = ref.where if ref is not None else f"mesh '{geometry_object.meshPath}'"
        if mesh is None:  # a visual no URDF <mesh> named (cannot happen for a URDF robot)
            mesh = load_mesh(Path(geometry_object.meshPath), where)
        self.page.add(mesh, where)
        node = self.viewer[self.getViewerNodeName(geometry_object, geometry_type)]
        # the file's own materials, as meshcat drew a COLLADA file, unless the URDF sets one
        node.set_object(mesh_object(mesh, _visual_material(geometry_object),
                                    use_file_materials=not geometry_object.overrideMaterial))


def _draw_arm(vis: meshcat.Visualizer, anim: _Animation, fr: ReplayFrames, root: str,
              page: PageMeshes) -> None:
    robot = fr.robot  # the model the frames were computed with (locked joints removed)
    viz = _Visualizer(robot, page)
    viz.initViewer(viewer=vis, open=False)
    viz.loadViewerModel(rootNodeName=f"{root}/arm")
    viz.display(fr.q[0])
    for i, geom in enumerate(robot.visual_model.geometryObjects):
        path = vis[viz.getViewerNodeName(geom, pin.GeometryType.VISUAL)].path.lower()
        anim.track(path, "position", "vector3", fr.geom_pos[:, i])
        anim.track(path, "quaternion", "quaternion", fr.geom_quat[:, i])


def _draw_hand(vis: meshcat.Visualizer, anim: _Animation, fr: ReplayFrames, root: str,
               color: int, fps: float) -> None:
    marker = vis[f"{root}/hand_marker"]
    marker.set_object(mg.Sphere(0.012), _material(color))
    marker.set_transform(_pose(translation=fr.hand[0]))
    anim.track(marker.path.lower(), "position", "vector3", fr.hand)
    n = len(fr.t)
    if n < 2:
        return
    step = max(1, round(_PATH_PIECE_S * fps), math.ceil((n - 1) / _MAX_PATH_PIECES))
    material = mg.LineBasicMaterial(color=color, linewidth=2)
    for k, a in enumerate(range(0, n - 1, step)):
        b = min(a + step, n - 1)
        piece = vis[f"{root}/hand_path/p{k:04d}"]
        piece.set_object(mg.Line(mg.PointsGeometry(fr.hand[a:b + 1].T.astype(np.float32)),
                                 material))
        piece.set_property("visible", False)
        # a clip per piece: a live server sends the animation before the objects, so tracks
        # must bind to their own node's path, not to a child found by name
        anim.track(piece.path.lower(), "visible", "boolean", [False, True],
                   frames=np.array([0.0, b]))


#: brace-force arrow: cone length [m], shaft radius [m]
ARROW_HEAD_M, ARROW_SHAFT_R_M = 0.05, 0.01


def _draw_braces(vis: meshcat.Visualizer, anim: _Animation, run: ReplayRun, fr: ReplayFrames,
                 root: str, arrow_m_per_n: float) -> None:
    """Brace points, and the surface's force on the arm, f_n n, as an arrow whose tip is at
    the brace point and whose tail is ``arrow_m_per_n`` · f_n behind it (inside the surface,
    clear of the arm). In node ``brace_j`` local y is n; the tail is at y = -s, s the signed
    arrow length [m]; the shaft runs from the tail to the cone, the cone ends at y = 0."""
    head_h, tiny = ARROW_HEAD_M, 1e-6
    for j, (normal, _d) in enumerate(run.surfaces):
        if fr.brace_target.shape[1] and np.all(np.isfinite(fr.brace_target[:, j])):
            # the moving target b_j(t) of Eq. 24 (online or seek placement): a disc on the surface
            mark = vis[f"{root}/brace_target_{j}"]
            mark.set_transform(_pose(_frame_with(normal, 1), fr.brace_target[0, j]))
            mark["disc"].set_object(mg.Cylinder(0.003, radius=0.03), _material(0x27AE60, 0.8))
            anim.track(mark.path.lower(), "position", "vector3", fr.brace_target[:, j])
        node = vis[f"{root}/brace_{j}"]
        node.set_transform(_pose(_frame_with(normal, 1), fr.brace[0, j]))  # local y = n
        anim.track(node.path.lower(), "position", "vector3", fr.brace[:, j])
        node["point"].set_object(mg.Sphere(0.018), _material(0x34495E))
        if fr.fn.shape[1] == 0:
            continue
        s = arrow_m_per_n * fr.fn[:, j]  # signed arrow length [m]
        sign = np.where(s < 0, -1.0, 1.0)
        head = np.minimum(head_h, np.abs(s))  # the cone shrinks for short arrows
        ones, zeros = np.ones_like(s), np.zeros_like(s)
        shaft_pos = np.stack([zeros, -s, zeros], axis=1)
        shaft_scale = np.stack([ones, sign * np.maximum(np.abs(s) - head, tiny), ones], axis=1)
        k = np.maximum(head / head_h, tiny)
        head_pos = np.stack([zeros, -sign * head, zeros], axis=1)
        head_scale = np.stack([k, sign * k, k], axis=1)
        color = _material(0xF1C40F)
        node["shaft"].set_transform(_pose(translation=shaft_pos[0], scale=shaft_scale[0]))
        node["shaft/geom"].set_transform(_pose(translation=(0.0, 0.5, 0.0)))
        node["shaft/geom"].set_object(mg.Cylinder(1.0, radius=ARROW_SHAFT_R_M), color)
        node["head"].set_transform(_pose(translation=head_pos[0], scale=head_scale[0]))
        node["head/geom"].set_transform(_pose(translation=(0.0, head_h / 2, 0.0)))
        node["head/geom"].set_object(mg.Cylinder(head_h, radiusTop=0.0,
                                                 radiusBottom=2.5 * ARROW_SHAFT_R_M), color)
        for part, prop, values in (("shaft", "position", shaft_pos),
                                   ("shaft", "scale", shaft_scale),
                                   ("head", "position", head_pos), ("head", "scale", head_scale)):
            anim.track(node[part].path.lower(), prop, "vector3", values)


def _target_points(run: ReplayRun, n: int = 96) -> np.ndarray:
    """The drawn target [m]: ``n`` points of the circle, or the path of the reference (a
    target that is not a circle), shape (M, 3)."""
    if run.target_path is not None:
        return run.target_path
    return _circle(run.target_center, run.target_normal, run.target_radius_m, n)


def _label_center(run: ReplayRun, fr: ReplayFrames) -> np.ndarray:
    """Where a run's label goes [m]: 0.2 m over the highest point of its arm and target."""
    ring_top = (float(run.target_path[:, 2].max()) if run.target_path is not None
                else run.target_center[2] + run.target_radius_m)
    mid = fr.points.mean(axis=0)
    return np.array([mid[0], mid[1], max(float(fr.points[:, 2].max()), ring_top) + 0.2])


def _draw_static(vis: meshcat.Visualizer, run: ReplayRun, fr: ReplayFrames, root: str,
                 color: int, layout: _Layout) -> None:
    thick_m = 0.004
    for j, (normal, d) in enumerate(run.surfaces):
        # a plate along the runs' side axis, past the brace point's travel by 0.3 m each way
        u = layout.side - float(layout.side @ normal) * normal
        u = u / np.linalg.norm(u) if np.linalg.norm(u) > 1e-6 else _frame_with(normal, 2)[:, 0]
        w = np.cross(normal, u)
        pts = fr.brace[:, j]
        center = pts.mean(axis=0)
        center = center - (float(normal @ center) - d + 0.5 * thick_m) * normal
        size = [float(np.ptp(pts @ u)) + 0.6, max(0.3, float(np.ptp(pts @ w)) + 0.3), thick_m]
        surface = vis[f"{root}/surface_{j}"]
        surface.set_object(mg.Box(size), _material(0x8D6E63, 0.6))
        surface.set_transform(_pose(np.stack([u, w, normal], axis=1), center))
    ring = _target_points(run)
    line = mg.Line if run.target_path is not None else mg.LineLoop   # a path is not closed
    vis[f"{root}/target"].set_object(line(mg.PointsGeometry(ring.T.astype(np.float32)),
                                          mg.LineBasicMaterial(color=0x27AE60)))
    z = layout.view  # the label faces the camera, its local y up
    y = np.array([0.0, 0.0, 1.0]) - z[2] * z
    y = y / np.linalg.norm(y) if np.linalg.norm(y) > 1e-6 else np.cross(z, layout.side)
    R = np.stack([np.cross(y, z), y, z], axis=1)
    label = vis[f"{root}/label"]
    label.set_transform(_pose(R, _label_center(run, fr)))
    label["plate"].set_transform(_pose(translation=(0.0, 0.0, -0.002)))
    label["plate"].set_object(mg.Box([0.62, 0.12, 0.002]),
                              _material(color, 0.35, mg.MeshBasicMaterial))
    label["text"].set_object(_PlaneGeometry(0.62, 0.62),
                             mg.MeshBasicMaterial(map=_TextTexture(run.label), transparent=True))
