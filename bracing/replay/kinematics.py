"""A run sampled at the replay frame rate, and its forward kinematics per frame (Pinocchio).

Frame k is at t_k = t_0 + k / fps; q [rad] and f_n [N] are interpolated linearly in time, and the
hand, the brace points and every visual geometry are placed by forward kinematics from q.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from bracing.errors import InvalidFrame, InvalidParameter, InvalidURDF
from bracing.model import frame_id
from bracing.replay.meshes import (
    MESH_SUFFIXES,
    MeshRef,
    SafeMesh,
    check_mesh_files,
    load_mesh,
    visual_mesh_refs,
)
from bracing.replay.run import ReplayRun
from bracing.robots import resolve_robot

#: default replay frame rate [1/s]
DEFAULT_FPS = 30.0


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
class ReplayRobot:
    """The arm a run moved: its kinematic model (the run's ``locked_joints`` removed, as the
    simulation did) and its visual geometry, reduced the same way.

    Attributes:
        model: the Pinocchio model; ``model.nq`` equals the run's joint columns.
        visual_model: the URDF visuals, attached to the joints of ``model``.
        meshes: per visual that draws a mesh file (by its name in ``visual_model``), the mesh
            as a page may carry it (:func:`bracing.replay.meshes.load_mesh`).
        mesh_refs: per such visual, its file and link (how messages name it).
    """

    model: pin.Model
    visual_model: pin.GeometryModel
    meshes: Mapping[str, SafeMesh] = field(default_factory=dict)
    mesh_refs: Mapping[str, MeshRef] = field(default_factory=dict)


def load_robot(run: ReplayRun) -> ReplayRobot:
    """The one loader of the replay: the run's robot with its visuals, its locked joints held at
    their neutral value (:class:`ReplayRobot`). Loaded models are cached per robot and locks."""
    return _load_robot(run.robot, tuple(run.locked_joints))


@lru_cache(maxsize=8)
def _load_robot(spec: str, locked_joints: tuple[str, ...]) -> ReplayRobot:
    source = resolve_robot(spec)
    dirs = [str(d) for d in source.package_dirs]
    try:
        model = pin.buildModelFromUrdf(str(source.urdf_path))
    except (ValueError, RuntimeError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InvalidURDF(f"robot: cannot load '{spec}' ({first})") from None
    # every mesh file checked by its size, then read safely, before Pinocchio reads any
    refs = visual_mesh_refs(source.urdf_path, source.package_dirs)
    check_mesh_files(refs)
    meshes = {ref.geometry: load_mesh(ref.path, ref.where) for ref in refs
              if ref.path is not None and ref.path.suffix.lower() in MESH_SUFFIXES}
    try:
        visual = pin.buildGeomFromUrdf(model, str(source.urdf_path), pin.GeometryType.VISUAL,
                                       package_dirs=dirs)
    except (ValueError, RuntimeError) as exc:
        raise InvalidURDF(_visual_error(spec, str(exc), refs)) from None
    by_name = {ref.geometry: ref for ref in refs}
    for geom in visual.geometryObjects:  # in case Pinocchio found a file other than ours
        ref = by_name.get(geom.name)
        path = Path(geom.meshPath)
        if ref is None or path.suffix.lower() not in MESH_SUFFIXES:
            continue
        if ref.path is None or os.path.realpath(ref.path) != os.path.realpath(path):
            ref = MeshRef(ref.link, ref.geometry, ref.filename, path)
            check_mesh_files([ref])
            by_name[geom.name] = ref
            meshes[geom.name] = load_mesh(path, ref.where)
    if locked_joints:   # as the simulation did: held at their neutral value
        missing = [j for j in locked_joints if not model.existJointName(j)]
        if missing:
            names = ", ".join(model.names[1:])
            raise InvalidFrame(f"locked_joints: no joint {', '.join(missing)} in robot "
                               f"'{spec}'; joints: {names}")
        ids = [model.getJointId(j) for j in locked_joints]
        model, visual = pin.buildReducedModel(model, visual, ids, pin.neutral(model))
    return ReplayRobot(model, visual, meshes, by_name)


def _visual_error(spec: str, message: str, refs: list[MeshRef]) -> str:
    """Pinocchio's (or coal's) multi-line error on a robot's visuals, as one line that names
    the mesh file and its link and visual."""
    lines = [x.strip() for x in message.splitlines() if x.strip()]
    missing = re.match(r"Mesh (.*) could not be found\.", lines[0]) if lines else None
    if missing:
        for ref in refs:
            if ref.filename == missing.group(1):
                return (f"robot: {ref.where}: no such file (searched the URDF's folder and "
                        "the package folders)")
    at = next((k for k, x in enumerate(lines) if "Could not load resource" in x), None)
    if at is not None:  # coal: "message: Could not load resource PATH", then assimp's reason
        path = lines[at].split("Could not load resource", 1)[1].strip()
        reason = lines[at + 1] if at + 1 < len(lines) else ""
        why = reason if reason and not reason.startswith("Hint:") else "unreadable"
        for ref in refs:
            if ref.path is not None and os.path.realpath(ref.path) == os.path.realpath(path):
                return f"robot: {ref.where} does not load: {why}"
        return f"robot: mesh '{path}' of robot '{spec}' does not load: {why}"
    first = lines[0] if lines else "unknown error"
    return f"robot: cannot load '{spec}' with its visuals ({first})"


def _frame_id(model: pin.Model, name: str, what: str) -> int:
    if not model.existFrame(name):
        names = ", ".join(sorted({f.name for f in model.frames} - {"universe"}))
        raise InvalidFrame(f"{what}: no frame '{name}' in robot '{model.name}'; frames: {names}")
    return frame_id(model, name, what)   # a name several frames share: the link's


@dataclass(frozen=True)
class ReplayFrames:
    """A run sampled at the replay frame rate, with its forward kinematics (world frame, z up).

    Attributes:
        t: frame times [s], shape (F,); the animation time of frame k is t[k] - t[0].
        q: joint angles [rad], shape (F, nq).
        fn: normal brace forces [N], shape (F, p).
        hand: hand positions p_h [m], shape (F, 3).
        brace: brace point positions [m], shape (F, b, 3), b = len(run.brace_frames).
        brace_target: the moving brace targets [m], shape (F, b, 3) (NaN for a fixed one), or
            (F, 0, 3) when none moves.
        geom_pos: visual geometry positions [m], shape (F, G, 3).
        geom_quat: visual geometry orientations as quaternions (x, y, z, w), shape (F, G, 4).
        points: a cloud of frame positions [m] that bounds the arm over the run, shape (M, 3).
        robot: the model these positions come from; the scene draws its visuals
            (``geom_pos[:, i]`` is ``robot.visual_model.geometryObjects[i]``).
    """

    t: np.ndarray
    q: np.ndarray
    fn: np.ndarray
    hand: np.ndarray
    brace: np.ndarray
    brace_target: np.ndarray
    geom_pos: np.ndarray
    geom_quat: np.ndarray
    points: np.ndarray
    robot: ReplayRobot


def replay_frames(run: ReplayRun, fps: float = DEFAULT_FPS) -> ReplayFrames:
    """Resample a run (:func:`resample`) and compute its forward kinematics per frame."""
    robot = load_robot(run)
    model, vmodel = robot.model, robot.visual_model
    tf, qf, fnf = resample(run, fps)
    if qf.shape[1] == model.nv != model.nq:   # joint angles of continuous joints
        from bracing.model import configuration

        qf = np.array([configuration(model, th) for th in qf])
    if qf.shape[1] != model.nq:
        locked = f" with {len(run.locked_joints)} locked joints" if run.locked_joints else ""
        raise InvalidParameter(f"q: run '{run.label}' has {qf.shape[1]} joint columns but robot "
                               f"'{run.robot}'{locked} has nq = {model.nq}")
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
    targets = run.brace_targets
    keep = np.append(np.diff(run.t) > 0, True)          # as resample: the last of equal times
    target_f = (np.stack([np.stack([np.interp(tf, run.t[keep], targets[keep, j, a])
                                    for a in range(3)], axis=1)
                          for j in range(targets.shape[1])], axis=1)
                if targets.shape[0] else np.zeros((n, 0, 3)))
    return ReplayFrames(tf, qf, fnf, hand, brace, target_f, gpos, gquat, np.array(cloud), robot)
