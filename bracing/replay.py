"""Replay runs in meshcat: the arm, its brace surfaces, the target circle, the hand's path and the
normal brace forces, animated in time, as a self-contained HTML file or in a live viewer.

Symbols: q [rad] joint angles, f_n [N] normal brace forces, (n, d) a brace surface n·x = d with unit
normal n and offset d [m], p_h [m] the hand position, fps [1/s] the replay frame rate. Positions
are computed here by forward kinematics from q, so they are exact for the model.

Scene graph (meshcat paths, world z up, metres), one root per run, the roots side by side:

    /meshcat/<root>                 a static offset per run (the first run sits at the origin)
        arm/visuals/<geom>          the URDF visuals (pinocchio MeshcatVisualizer), animated
        hand_marker                 a small sphere whose position is p_h(t) in the run's frame
        hand_path/p<k>              pieces of the hand's path, each shown once the hand passed it
        target                      the target circle (a line loop)
        surface_<j>                 a thin plate on brace surface j (top face on n·x = d)
        brace_<j>                   at brace point j: a sphere and an arrow along n_j whose length
                                    is ``arrow_m_per_n`` · f_n,j(t) (drawn when the run has f_n)
        label                       the run's label over a plate in the run's colour

The static HTML holds meshcat's viewer script and every scene command (msgpack, base64) and
decodes them in order when the page loads: no server, no network, and meshcat's "Open Controls →
Animations" panel gives play / pause / reset and a time slider.
"""

from __future__ import annotations

import base64
import contextlib
import html
import io
import json
import math
import os
import re
import secrets
import subprocess
import tempfile
import threading
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import umsgpack
from meshcat.servers.tree import SceneTree, find_node, walk
from pinocchio.visualize import MeshcatVisualizer

from bracing.errors import BracingError, InvalidFrame, InvalidParameter, InvalidURDF
from bracing.robots import resolve_robot

#: arrow length per newton of normal force [m/N]
ARROW_M_PER_N = 0.01
#: default replay frame rate [1/s]
DEFAULT_FPS = 30.0
#: run colours, in order (braced run first, its twin second)
RUN_COLORS = (0xE67E22, 0x16A085, 0x8E44AD, 0x2980B9, 0xC0392B)
_GAP_M = 0.4  # free space between runs side by side [m]
_PATH_PIECE_S = 0.1  # the hand path grows in pieces of about this duration [s] ...
_MAX_PATH_PIECES = 300  # ... and at most this many per run
_F32_EXT = 0x17  # meshcat's msgpack extension code for a Float32Array


class ReplayError(BracingError, ValueError):
    """A replay source (output folder, its files or columns) is missing or malformed."""


# ----------------------------------------------------------------------------------- the data


def _vec(value: Any, size: int, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise InvalidParameter(f"{what}: need {size} finite numbers, got {value!r}")
    return arr


def _unit(value: Any, what: str) -> np.ndarray:
    arr = _vec(value, 3, what)
    norm = float(np.linalg.norm(arr))
    if norm < 1e-12:
        raise InvalidParameter(f"{what}: the normal must not be zero, got {value!r}")
    return arr / norm


@dataclass(frozen=True, eq=False)
class ReplayRun:
    """One run to replay: joint angles and brace forces over time, and what the scene shows.

    Attributes:
        label: the run's name in the scene (e.g. ``"fig5 (braced)"``).
        robot: robot spec for :func:`bracing.robots.resolve_robot` (``planar4r``, ``erd:ur5``, ...).
        payload_kg: payload mass [kg] (the replay only needs kinematics; kept for labels).
        t: sample times [s], shape (N,), non-decreasing.
        q: joint angles [rad], shape (N, nq).
        fn: normal brace forces [N], shape (N, p), p = len(brace_frames) or 0 (free arm).
        brace_frames: the brace frame names, one per surface.
        surfaces: per brace, (unit normal n (3,), offset d [m]) of the surface n·x = d.
        hand_frame: the frame whose path is drawn.
        target_center: centre of the target circle in the world [m], shape (3,).
        target_radius_m: radius of the target circle [m].
        target_normal: unit normal of the circle's plane, shape (3,).
        mode: ``"braced"``, ``"free"`` or ``""`` (unknown).
        brace_offsets_m: per brace, the brace point in its frame [m], shape (3,); default: the
            frame origins (empty tuple).
        hand_point_m: the hand point in the hand frame [m] (a stylus tip), shape (3,).
        locked_joints: joints the run held at their neutral value (removed from q).
    """

    label: str
    robot: str
    payload_kg: float
    t: np.ndarray
    q: np.ndarray
    fn: np.ndarray
    brace_frames: tuple[str, ...]
    surfaces: tuple[tuple[np.ndarray, float], ...]
    hand_frame: str
    target_center: np.ndarray
    target_radius_m: float
    target_normal: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    mode: str = ""
    brace_offsets_m: tuple[np.ndarray, ...] = ()
    hand_point_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    locked_joints: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        put = object.__setattr__
        put(self, "hand_point_m", _vec(self.hand_point_m, 3, "hand_point_m"))
        put(self, "locked_joints", tuple(str(j) for j in self.locked_joints))
        t = np.asarray(self.t, dtype=float).reshape(-1)
        if t.size == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
            raise InvalidParameter(
                f"t: run '{self.label}' needs >= 1 finite, non-decreasing times [s]")
        q = np.asarray(self.q, dtype=float)
        q = q.reshape(t.size, -1) if q.ndim == 1 else q
        if q.ndim != 2 or q.shape[0] != t.size or q.shape[1] == 0 or not np.all(np.isfinite(q)):
            raise InvalidParameter(f"q: run '{self.label}' needs finite joint angles of shape "
                                   f"({t.size}, nq), got {np.shape(self.q)}")
        frames = tuple(str(f) for f in self.brace_frames)
        fn = np.asarray(self.fn, dtype=float)
        fn = fn.reshape(t.size, -1) if fn.ndim < 2 and fn.size in (0, t.size) else fn
        if fn.ndim != 2 or fn.shape[0] != t.size or fn.shape[1] not in (0, len(frames)):
            raise InvalidParameter(f"fn: run '{self.label}' needs shape ({t.size}, {len(frames)}) "
                                   f"or ({t.size}, 0), got {np.shape(self.fn)}")
        if not np.all(np.isfinite(fn)):
            raise InvalidParameter(f"fn: run '{self.label}' has non-finite forces")
        if len(self.surfaces) != len(frames):
            raise InvalidParameter(f"surfaces: run '{self.label}' needs one (normal, offset_m) "
                                   f"per brace frame ({len(frames)}), got {len(self.surfaces)}")
        surfaces = tuple((_unit(n, f"surfaces[{j}].normal"), float(d))
                         for j, (n, d) in enumerate(self.surfaces))
        if not (self.target_radius_m >= 0 and math.isfinite(self.target_radius_m)):
            raise InvalidParameter(f"target_radius_m: must be >= 0 m, got {self.target_radius_m}")
        if not self.payload_kg >= 0:
            raise InvalidParameter(f"payload_kg: must be >= 0 kg, got {self.payload_kg}")
        given = self.brace_offsets_m or [(0.0, 0.0, 0.0)] * len(frames)
        offsets = tuple(_vec(o, 3, f"brace_offsets_m[{j}]") for j, o in enumerate(given))
        if len(offsets) != len(frames):
            raise InvalidParameter(f"brace_offsets_m: run '{self.label}' needs one offset per "
                                   f"brace frame ({len(frames)}), got {len(offsets)}")
        put(self, "brace_offsets_m", offsets)
        put(self, "t", t)
        put(self, "q", q)
        put(self, "fn", fn)
        put(self, "brace_frames", frames)
        put(self, "surfaces", surfaces)
        put(self, "target_center", _vec(self.target_center, 3, "target_center"))
        put(self, "target_normal", _unit(self.target_normal, "target_normal"))
        put(self, "target_radius_m", float(self.target_radius_m))
        put(self, "payload_kg", float(self.payload_kg))

    @property
    def duration_s(self) -> float:
        """Length of the run [s]."""
        return float(self.t[-1] - self.t[0])

    @classmethod
    def from_output_dir(cls, path: str | os.PathLike[str], label: str | None = None) -> ReplayRun:
        """Read an output folder of ``bracing simulate --out DIR``.

        Args:
            path: the folder holding ``scenario.json`` and ``timeseries.csv``.
            label: the run's label; default ``"<name> (<mode>)"`` from the scenario.

        Raises:
            ReplayError: a file, field or column is missing or malformed (one-line message).
        """
        folder = Path(path)
        if not folder.is_dir():
            raise ReplayError(f"replay: '{folder}' is not a folder")
        sc_path, ts_path = folder / "scenario.json", folder / "timeseries.csv"
        for f in (sc_path, ts_path):
            if not f.is_file():
                raise ReplayError(f"replay: {f} is missing (expected an output folder of "
                                  "`bracing simulate --out DIR`)")
        try:
            sc = json.loads(sc_path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ReplayError(f"replay: {sc_path} is not valid JSON ({exc})") from None
        if not isinstance(sc, dict):
            raise ReplayError(f"replay: {sc_path} must hold a JSON object")
        cols = _read_timeseries(ts_path)

        def get(key: str) -> Any:
            node: Any = sc
            for part in key.split("."):
                if not isinstance(node, dict) or part not in node:
                    raise ReplayError(f"replay: {sc_path} has no field '{key}'")
                node = node[part]
            return node

        def numbers(key: str, value: Any, sizes: tuple[int, ...]) -> np.ndarray:
            try:
                arr = np.asarray(value, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                arr = np.zeros(0)
            if arr.size not in sizes or not np.all(np.isfinite(arr)):
                raise ReplayError(f"replay: {sc_path} field '{key}' must be "
                                  f"{' or '.join(map(str, sizes))} numbers, got {value!r}")
            return arr

        nq = _count_columns(cols, "q")
        if nq == 0:
            raise ReplayError(f"replay: {ts_path} has no column 'q1'")
        if "t" not in cols:
            raise ReplayError(f"replay: {ts_path} has no column 't'")
        braces = get("braces")
        if not isinstance(braces, list):
            raise ReplayError(f"replay: {sc_path} field 'braces' must be a list")
        frames, surfaces, offsets = [], [], []
        for j, brace in enumerate(braces):
            if not isinstance(brace, dict):
                raise ReplayError(f"replay: {sc_path} field 'braces[{j}]' must be an object")
            # a brace point is a frame, or a point point_m [m] in a link's frame
            frame = brace.get("frame") if brace.get("frame") is not None else brace.get("link")
            offset = brace.get("offset_m", brace.get("surface_offset_m"))  # both spellings
            for key, value in (("frame", frame), ("normal", brace.get("normal")),
                               ("offset_m", offset)):
                if value is None:
                    raise ReplayError(f"replay: {sc_path} has no field 'braces[{j}].{key}'")
            frames.append(str(frame))
            normal = numbers(f"braces[{j}].normal", brace["normal"], (3,))
            surfaces.append((normal, float(numbers(f"braces[{j}].offset_m", offset, (1,))[0])))
            point = brace.get("point_m")   # the point in the frame (or link) [m]
            offsets.append(np.zeros(3) if point is None else
                           numbers(f"braces[{j}].point_m", point, (3,)))
        p = _count_columns(cols, "fn")
        if p not in (0, len(frames)):
            raise ReplayError(f"replay: {ts_path} has {p} columns fn1..fn{p} but {sc_path} lists "
                              f"{len(frames)} braces")
        center = numbers("target.center_m", get("target.center_m"), (2, 3))
        normal = np.array([1.0, 0.0, 0.0])
        if center.size == 2:
            center = np.array([0.0, center[0], center[1]])
        elif "normal" in get("target"):
            normal = numbers("target.normal", get("target.normal"), (3,))
        name, mode = str(get("name")), str(sc.get("mode", ""))
        try:
            return cls(
                label=label if label is not None else (f"{name} ({mode})" if mode else name),
                robot=str(get("robot")),
                payload_kg=float(numbers("payload_kg", get("payload_kg"), (1,))[0]),
                t=cols["t"],
                q=np.stack([cols[f"q{i}"] for i in range(1, nq + 1)], axis=1),
                fn=np.stack([cols[f"fn{j}"] for j in range(1, p + 1)], axis=1) if p else
                np.zeros((cols["t"].size, 0)),
                brace_frames=tuple(frames),
                surfaces=tuple(surfaces),
                hand_frame=str(get("hand_frame")),
                target_center=center,
                target_radius_m=float(numbers("target.radius_m", get("target.radius_m"), (1,))[0]),
                target_normal=normal,
                mode=mode,
                brace_offsets_m=tuple(offsets),
                hand_point_m=numbers("hand.point_m", (sc.get("hand") or {}).get(
                    "point_m", (0.0, 0.0, 0.0)), (3,)),
                locked_joints=tuple(sc.get("locked_joints") or ()),
            )
        except InvalidParameter as exc:
            raise ReplayError(f"replay: {folder}: {exc}") from None


def _read_timeseries(path: Path) -> dict[str, np.ndarray]:
    """Columns of a CSV file with one header row, by name."""
    try:
        with path.open(encoding="utf-8") as fh:
            names = [c.strip() for c in fh.readline().strip().split(",")]
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ReplayError(
            f"replay: {path} is not a numeric CSV with a header row ({first})") from None
    if data.shape[0] == 0:
        raise ReplayError(f"replay: {path} has no data rows")
    if data.shape[1] != len(names):
        raise ReplayError(
            f"replay: {path} has {len(names)} header names but {data.shape[1]} columns")
    return {name: data[:, i] for i, name in enumerate(names)}


def _count_columns(cols: dict[str, np.ndarray], prefix: str) -> int:
    n = 0
    while f"{prefix}{n + 1}" in cols:
        n += 1
    return n


def as_replay_run(obj: Any, label: str | None = None) -> ReplayRun:
    """A :class:`ReplayRun` from a run, an output folder, or a simulation result.

    A result of ``bracing.simulate.simulate`` is written with ``bracing.io.write_run`` into a
    temporary folder and read back, so every source goes through the same data contract.
    """
    if isinstance(obj, ReplayRun):
        return obj
    if isinstance(obj, (str, os.PathLike)):
        return ReplayRun.from_output_dir(obj, label)
    from bracing.io import write_run  # the simulator's writer; lazily: replay does not need it

    with tempfile.TemporaryDirectory(prefix="bracing-replay-") as tmp:
        write_run(obj, tmp)
        return ReplayRun.from_output_dir(tmp, label)


def _as_runs(runs: Any) -> list[ReplayRun]:
    items = [runs] if isinstance(runs, (ReplayRun, str, os.PathLike)) or not isinstance(
        runs, Iterable) else list(runs)
    if not items:
        raise InvalidParameter("runs: need at least one run to replay")
    return [as_replay_run(r) for r in items]


# ---------------------------------------------------------------------- sampling and kinematics


def resample(run: ReplayRun, fps: float = DEFAULT_FPS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample a run at the replay frame rate by linear interpolation in time.

    Frame k is at t_k = t_0 + k / fps for k = 0 .. floor((t_end - t_0) · fps); a 30 s run at
    30 fps has 901 frames. Of samples with equal times (events) the last one is kept.

    Returns:
        (t (F,) [s], q (F, nq) [rad], fn (F, p) [N]).
    """
    if not (fps > 0 and math.isfinite(fps)):
        raise InvalidParameter(f"fps: must be > 0 frames per second, got {fps}")
    keep = np.append(np.diff(run.t) > 0, True)
    t, q, fn = run.t[keep], run.q[keep], run.fn[keep]
    n_frames = math.floor(run.duration_s * fps + 1e-9) + 1
    tf = t[0] + np.arange(n_frames) / fps
    qf = np.stack([np.interp(tf, t, col) for col in q.T], axis=1)
    fnf = (np.stack([np.interp(tf, t, col) for col in fn.T], axis=1) if fn.shape[1]
           else np.zeros((n_frames, 0)))
    return tf, qf, fnf


@dataclass(frozen=True)
class _Robot:
    model: pin.Model
    visual_model: pin.GeometryModel


@lru_cache(maxsize=8)
def _load_robot(spec: str, locked_joints: tuple[str, ...] = ()) -> _Robot:
    source = resolve_robot(spec)
    dirs = [str(d) for d in source.package_dirs]
    try:
        model = pin.buildModelFromUrdf(str(source.urdf_path))
        visual = pin.buildGeomFromUrdf(model, str(source.urdf_path), pin.GeometryType.VISUAL,
                                       package_dirs=dirs)
    except (ValueError, RuntimeError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InvalidURDF(f"robot: cannot load '{spec}' with its visuals ({first})") from None
    if locked_joints:   # as the simulation did: held at their neutral value
        missing = [j for j in locked_joints if not model.existJointName(j)]
        if missing:
            raise InvalidFrame(f"locked_joints: no joint {missing} in robot '{spec}'")
        ids = [model.getJointId(j) for j in locked_joints]
        model, visual = pin.buildReducedModel(model, visual, ids, pin.neutral(model))
    return _Robot(model, visual)


def _frame_id(model: pin.Model, name: str, what: str) -> int:
    if not model.existFrame(name):
        names = ", ".join(sorted({f.name for f in model.frames} - {"universe"}))
        raise InvalidFrame(f"{what}: no frame '{name}' in robot '{model.name}'; frames: {names}")
    return int(model.getFrameId(name))


@dataclass(frozen=True)
class ReplayFrames:
    """A run sampled at the replay frame rate, with its forward kinematics (world frame, z up).

    Attributes:
        t: frame times [s], shape (F,); the animation time of frame k is t[k] - t[0].
        q: joint angles [rad], shape (F, nq).
        fn: normal brace forces [N], shape (F, p).
        hand: hand positions p_h [m], shape (F, 3).
        brace: brace point positions [m], shape (F, b, 3), b = len(run.brace_frames).
        geom_pos: visual geometry positions [m], shape (F, G, 3).
        geom_quat: visual geometry orientations as quaternions (x, y, z, w), shape (F, G, 4).
        points: a cloud of frame positions [m] that bounds the arm over the run, shape (M, 3).
    """

    t: np.ndarray
    q: np.ndarray
    fn: np.ndarray
    hand: np.ndarray
    brace: np.ndarray
    geom_pos: np.ndarray
    geom_quat: np.ndarray
    points: np.ndarray


def replay_frames(run: ReplayRun, fps: float = DEFAULT_FPS) -> ReplayFrames:
    """Resample a run (:func:`resample`) and compute its forward kinematics per frame."""
    robot = _load_robot(run.robot, run.locked_joints)
    model, vmodel = robot.model, robot.visual_model
    tf, qf, fnf = resample(run, fps)
    if qf.shape[1] != model.nq:
        raise InvalidParameter(f"q: run '{run.label}' has {qf.shape[1]} joint columns but robot "
                               f"'{run.robot}' has nq = {model.nq}")
    hand_id = _frame_id(model, run.hand_frame, "hand_frame")
    brace_ids = [_frame_id(model, f, "brace_frames") for f in run.brace_frames]
    data, vdata = model.createData(), vmodel.createData()
    n, g = len(tf), vmodel.ngeoms
    hand, brace = np.empty((n, 3)), np.empty((n, len(brace_ids), 3))
    gpos, gquat = np.empty((n, g, 3)), np.empty((n, g, 4))
    stride = max(1, n // 60)
    cloud: list[np.ndarray] = []
    for k in range(n):
        pin.framesForwardKinematics(model, data, qf[k])
        pin.updateGeometryPlacements(model, data, vmodel, vdata)
        hpose = data.oMf[hand_id]
        hand[k] = hpose.rotation @ run.hand_point_m + hpose.translation
        for j, fid in enumerate(brace_ids):
            pose = data.oMf[fid]
            brace[k, j] = pose.rotation @ run.brace_offsets_m[j] + pose.translation
        for i, pose in enumerate(vdata.oMg):
            gpos[k, i] = pose.translation
            gquat[k, i] = pin.Quaternion(pose.rotation).coeffs()  # (x, y, z, w)
        if k % stride == 0 or k == n - 1:
            cloud.extend(f.translation.copy() for f in data.oMf)
    return ReplayFrames(tf, qf, fnf, hand, brace, gpos, gquat, np.array(cloud))


# ------------------------------------------------------------------------- scene construction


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


def _f32(arr: np.ndarray) -> umsgpack.Ext:
    """A float array as msgpack extension that meshcat's viewer decodes into a Float32Array."""
    return umsgpack.Ext(_F32_EXT, np.ascontiguousarray(arr, dtype="<f4").tobytes())


class _Animation:
    """Keyframe tracks per scene path, lowered like ``meshcat.animation.Animation`` but with
    compact ``times`` / ``values`` Float32Arrays (three.js ``KeyframeTrack`` JSON)."""

    def __init__(self, fps: float, n_frames: int) -> None:
        self.fps = fps
        self.duration_s = max(n_frames - 1, 1) / fps
        self.frames = np.arange(n_frames, dtype=float)
        self.clips: dict[str, list[dict[str, Any]]] = {}

    def track(self, path: str, prop: str, jstype: str, values: Any,
              frames: np.ndarray | None = None) -> None:
        """Add a track: ``prop`` is ``position`` / ``quaternion`` / ``scale`` / ``visible``;
        values (F, k) floats, or a list of bools with their ``frames``."""
        times = self.frames if frames is None else np.asarray(frames, dtype=float)
        vals = values if isinstance(values, list) else _f32(np.asarray(values).reshape(-1))
        self.clips.setdefault(path, []).append(
            {"name": "." + prop, "type": jstype,
             "times": _f32(times), "values": vals})

    def lower(self) -> list[dict[str, Any]]:
        return [{"path": path, "clip": {"fps": self.fps, "name": "default",
                                        "duration": self.duration_s, "tracks": tracks}}
                for path, tracks in self.clips.items()]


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
        clouds.append(np.vstack([f.points, f.hand, _circle(r.target_center, r.target_normal,
                                                           r.target_radius_m, 16),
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
    vis.delete()
    for i, (run, fr, root) in enumerate(zip(run_list, frames, roots, strict=True)):
        color = RUN_COLORS[i % len(RUN_COLORS)]
        vis[root].set_transform(_pose(translation=layout.offsets[i] - layout.target))
        _draw_arm(vis, anim, run, fr, root)
        _draw_hand(vis, anim, fr, root, color, fps)
        _draw_braces(vis, anim, run, fr, root, arrow_m_per_n)
        _draw_static(vis, run, fr, root, color, layout)
    # meshcat's orbit controls always turn about the scene origin: shift the scene instead
    vis["/Grid"].set_transform(_pose(translation=(0.0, 0.0, -layout.target[2])))
    vis["/Axes"].set_transform(_pose(translation=-layout.target))
    rel = layout.view * layout.distance_m  # the camera's position, z up
    vis["/Cameras/default/rotated/<object>"].set_property("position", [rel[0], rel[2], -rel[1]])
    vis.set_animation(anim, play=True, repetitions=1_000_000)
    return roots


def _draw_arm(vis: meshcat.Visualizer, anim: _Animation, run: ReplayRun, fr: ReplayFrames,
              root: str) -> None:
    robot = _load_robot(run.robot)
    viz = MeshcatVisualizer(robot.model, pin.GeometryModel(), robot.visual_model)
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


def _label_center(run: ReplayRun, fr: ReplayFrames) -> np.ndarray:
    """Where a run's label goes [m]: 0.2 m over the highest point of its arm and circle."""
    ring_top = run.target_center[2] + run.target_radius_m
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
    ring = _circle(run.target_center, run.target_normal, run.target_radius_m)
    vis[f"{root}/target"].set_object(mg.LineLoop(mg.PointsGeometry(ring.T.astype(np.float32)),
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


# ----------------------------------------------------------------- static HTML without a server


class _SceneRecorder:
    """Stands in for meshcat's ``ViewerWindow``: keeps the scene tree in process, the way
    meshcat-server does, and writes the static HTML itself (no server process, no ports)."""

    web_url = ""

    def __init__(self) -> None:
        self.tree = SceneTree()
        self.animation: bytes | None = None

    def send(self, command: Any) -> None:
        data = command.lower()
        kind, path = data["type"], [p for p in data["path"].split("/") if p]
        packed = umsgpack.packb(data)
        if kind == "set_animation":
            self.animation = packed
        elif kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_object":
            node = find_node(self.tree, path)
            node.object, node.properties = packed, []
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()

    def commands(self) -> list[bytes]:
        """Every scene command in the order a viewer must apply them (the animation last)."""
        out: list[bytes] = []
        for node in walk(self.tree):
            out.extend(x for x in (node.object, *node.properties, node.transform) if x is not None)
        return out + ([self.animation] if self.animation is not None else [])

    def get_scene(self, title: str = "bracing replay") -> str:
        return _static_html(self.commands(), title)


@lru_cache(maxsize=1)
def _viewer_js() -> str:
    """meshcat's viewer bundle (three.js and the viewer), as meshcat-server embeds it."""
    return (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text(
        encoding="utf-8")


_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var commands = [
{commands}
  ];
  for (var i = 0; i < commands.length; i++) {{
    var s = atob(commands[i]), b = new Uint8Array(s.length);
    for (var j = 0; j < s.length; j++) b[j] = s.charCodeAt(j);
    viewer.handle_command_bytearray(b);
  }}
}})();
</script>
</body>
</html>
"""


def _static_html(commands: Sequence[bytes], title: str) -> str:
    blobs = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in commands)
    return _PAGE.format(title=html.escape(title), viewer_js=_viewer_js(), commands=blobs)


def scene_html(runs: Any, fps: float = DEFAULT_FPS, *, arrow_m_per_n: float = ARROW_M_PER_N,
               title: str | None = None) -> str:
    """The self-contained HTML replay of one run or several side by side (:func:`build_scene`)."""
    recorder = _SceneRecorder()
    vis = meshcat.Visualizer(window=recorder)
    run_list = _as_runs(runs)
    build_scene(vis, run_list, fps, arrow_m_per_n=arrow_m_per_n)
    return recorder.get_scene(title or " | ".join(r.label for r in run_list))


def _write_atomic(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and os.replace."""
    path = Path(path).expanduser()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "x", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


def write_html(runs: Any, path: str | os.PathLike[str], fps: float = DEFAULT_FPS, *,
               arrow_m_per_n: float = ARROW_M_PER_N) -> Path:
    """Write the static HTML replay to ``path`` (atomically: the file is whole or untouched).

    Returns:
        The path written.
    """
    text = scene_html(runs, fps, arrow_m_per_n=arrow_m_per_n)
    try:
        return _write_atomic(Path(path), text)
    except OSError as exc:
        raise ReplayError(f"replay: cannot write {path} ({exc.strerror or exc})") from None


@dataclass(frozen=True)
class ReplayView:
    """A replay for a notebook cell: the static HTML in an iframe (``srcdoc``), no server.

    Attributes:
        html: the self-contained replay page.
        height_px: height of the iframe [px].
    """

    html: str
    height_px: int = 480

    def _repr_html_(self) -> str:
        srcdoc = self.html.replace("&", "&amp;").replace('"', "&quot;")
        return (f'<div style="height: {self.height_px}px; width: 100%; resize: both; '
                f'overflow: hidden"><iframe srcdoc="{srcdoc}" style="width: 100%; height: 100%; '
                'border: none"></iframe></div>')

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the page to ``path`` (atomically)."""
        return _write_atomic(Path(path), self.html)


def show(runs: Any, fps: float = DEFAULT_FPS, *, height_px: int = 480,
         arrow_m_per_n: float = ARROW_M_PER_N) -> ReplayView:
    """Replay one run (or several side by side) in a notebook cell: ``bracing.replay.show(run)``.

    Args:
        runs: a :class:`ReplayRun`, an output folder, a simulation result, or a sequence of them.
        fps: replay frame rate [1/s].
        height_px: height of the cell's viewer [px].
        arrow_m_per_n: brace-force arrow length per newton [m/N].
    """
    return ReplayView(scene_html(runs, fps, arrow_m_per_n=arrow_m_per_n), height_px)


# ------------------------------------------------------------------------------ live viewer


def start_server() -> meshcat.Visualizer:
    """Start a meshcat-server subprocess on localhost and connect to it (its URL: ``vis.url()``).

    The server's console output is drained in a thread so it never blocks; stop it with
    :func:`stop_server` (it also stops when this Python process exits).
    """
    with contextlib.redirect_stdout(io.StringIO()):
        vis = meshcat.Visualizer()
    proc = getattr(vis.window, "server_proc", None)
    for stream in (getattr(proc, "stdout", None), getattr(proc, "stderr", None)):
        if stream is not None:
            threading.Thread(target=lambda s=stream: [None for _ in iter(s.readline, b"")],
                             daemon=True).start()
    return vis


def stop_server(vis: meshcat.Visualizer, timeout_s: float = 5.0) -> None:
    """Stop the meshcat-server process that ``vis`` started (no-op for other visualizers)."""
    proc = getattr(vis.window, "server_proc", None)
    if proc is not None and proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:  # a stuck server is killed
            proc.kill()
            proc.wait(timeout=timeout_s)


def serve(runs: Any, fps: float = DEFAULT_FPS, *, vis: meshcat.Visualizer | None = None,
          arrow_m_per_n: float = ARROW_M_PER_N) -> meshcat.Visualizer:
    """Show the runs in a live meshcat viewer (a new local server unless ``vis`` is given).

    Returns:
        The visualizer; open ``vis.url()`` in a browser.
    """
    run_list = _as_runs(runs)
    vis = start_server() if vis is None else vis
    build_scene(vis, run_list, fps, arrow_m_per_n=arrow_m_per_n)
    return vis


__all__ = [
    "ARROW_HEAD_M",
    "ARROW_M_PER_N",
    "DEFAULT_FPS",
    "ReplayError",
    "ReplayFrames",
    "ReplayRun",
    "ReplayView",
    "as_replay_run",
    "build_scene",
    "replay_frames",
    "resample",
    "root_names",
    "scene_html",
    "serve",
    "show",
    "start_server",
    "stop_server",
    "write_html",
]
