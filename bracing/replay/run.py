"""The replay's data contract: :class:`ReplayRun`, one run's joint angles, brace forces and scene.

A run comes from an output folder of ``bracing simulate --out DIR``
(:meth:`ReplayRun.from_output_dir`) or from a simulation result (:func:`as_replay_run`); either
way it is checked at the door, and a bad source raises :class:`ReplayError` with a one-line
message.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bracing.errors import BracingError, InvalidParameter
from bracing.io import read_timeseries


class ReplayError(BracingError, ValueError):
    """A replay source (output folder, its files or columns) is missing or malformed."""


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
        target_path: the reference r_d(t) of a target that is not a circle (waypoints, a CSV
            file) at the sample times [m], shape (N, 3), drawn instead of the circle; None for a
            circle.
        mode: ``"braced"``, ``"free"`` or ``""`` (unknown).
        brace_offsets_m: per brace, the brace point in its frame [m], shape (3,); default: the
            frame origins (empty tuple).
        hand_point_m: the hand point in the hand frame [m] (a stylus tip), shape (3,).
        locked_joints: joints the run held at their neutral value (removed from q).
        brace_targets: the brace targets that move (online or seek placement) [m], shape
            (N, b, 3), NaN for a brace whose target does not move; empty: none moves.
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
    brace_targets: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    target_path: np.ndarray | None = None

    def __post_init__(self) -> None:
        put = object.__setattr__
        if self.target_path is not None:
            path = np.asarray(self.target_path, dtype=float)
            if path.ndim != 2 or path.shape[1] != 3 or len(path) == 0 or \
                    not np.all(np.isfinite(path)):
                raise InvalidParameter(f"target_path: run '{self.label}' needs finite points "
                                       f"of shape (M, 3), got {np.shape(self.target_path)}")
            put(self, "target_path", path)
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
        targets = np.asarray(self.brace_targets, dtype=float)
        if targets.size and targets.shape != (t.size, len(frames), 3):
            raise InvalidParameter(f"brace_targets: run '{self.label}' needs shape ({t.size}, "
                                   f"{len(frames)}, 3) or none, got {np.shape(self.brace_targets)}")
        put(self, "brace_targets", targets if targets.size else np.zeros((0, len(frames), 3)))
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
        cols = read_timeseries(ts_path, what="replay", error=ReplayError)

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
        frames, surfaces, offsets = _brace_points(sc_path, get("braces"), numbers)
        p = _count_columns(cols, "fn")
        if p == 0 and mode_of(sc) == "free" and frames and not (
                "brace1_x" in cols or "elbow_y" in cols):
            # a free run whose robot lacks the scenario's brace points ran without them (the
            # time series records no brace point): it is replayed without them too
            frames, surfaces, offsets = [], [], []
        if p not in (0, len(frames)):
            raise ReplayError(f"replay: {ts_path} has {p} columns fn1..fn{p} but {sc_path} lists "
                              f"{len(frames)} braces")
        center, normal, radius, drawn = _target(get, numbers, cols, ts_path)
        name, mode = str(get("name")), mode_of(sc)
        # the moving brace targets (online or seek placement): brace<j>_target_{x,y,z}
        moving = [j for j in range(len(frames)) if f"brace{j + 1}_target_x" in cols]
        targets = np.full((cols["t"].size, len(frames), 3), np.nan)
        for j in moving:
            targets[:, j] = np.stack([cols[f"brace{j + 1}_target_{a}"] for a in "xyz"], axis=1)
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
                target_radius_m=radius,
                target_normal=normal,
                mode=mode,
                brace_offsets_m=tuple(offsets),
                hand_point_m=numbers("hand.point_m", (sc.get("hand") or {}).get(
                    "point_m", (0.0, 0.0, 0.0)), (3,)),
                locked_joints=tuple(sc.get("locked_joints") or ()),
                brace_targets=targets if moving else np.zeros((0, len(frames), 3)),
                target_path=drawn,
            )
        except InvalidParameter as exc:
            raise ReplayError(f"replay: {folder}: {exc}") from None


def _brace_points(sc_path: Path, braces: Any, numbers: Any
                  ) -> tuple[list[str], list[tuple[np.ndarray, float]], list[np.ndarray]]:
    """The brace points of a run's scenario.json ``braces``: their frames (or links), surfaces
    (unit normal, offset [m]) and points in their frames [m]."""
    if not isinstance(braces, list):
        raise ReplayError(f"replay: {sc_path} field 'braces' must be a list")
    frames: list[str] = []
    surfaces: list[tuple[np.ndarray, float]] = []
    offsets: list[np.ndarray] = []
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
    return frames, surfaces, offsets


def mode_of(scenario: dict[str, Any]) -> str:
    """The ``mode`` field of a run's scenario.json, or "" when it has none."""
    return str(scenario.get("mode", ""))


def _target(get: Callable[[str], Any], numbers: Callable[[str, Any, tuple[int, ...]], np.ndarray],
            cols: dict[str, np.ndarray], ts_path: Path
            ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray | None]:
    """(centre (3,) [m], normal (3,), radius [m], the reference's path or None) of a run's
    target, read by ``get`` and checked by ``numbers`` (:meth:`ReplayRun.from_output_dir`'s): a
    circle's fields, or a path's reference (centre: the middle of its box, radius 0)."""
    center = numbers("target.center_m", get("target.center_m"), (2, 3))
    normal = np.array([1.0, 0.0, 0.0])
    if center.size == 2:
        center = np.array([0.0, center[0], center[1]])
    elif "normal" in get("target"):
        normal = numbers("target.normal", get("target.normal"), (3,))
    radius = float(numbers("target.radius_m", get("target.radius_m"), (1,))[0])
    drawn = _reference_path(get("target"), cols, ts_path)
    if drawn is not None:
        center, radius = 0.5 * (drawn.min(axis=0) + drawn.max(axis=0)), 0.0
    return center, normal, radius, drawn


def _reference_path(target: Any, cols: dict[str, np.ndarray], ts_path: Path
                    ) -> np.ndarray | None:
    """The reference r_d(t) (N, 3) [m] of a target that is not a circle (``target.kind``
    waypoints or csv), from the time series' hand_x_d, hand_y_d, hand_z_d; None for a circle."""
    if not isinstance(target, dict) or target.get("kind", "circle") == "circle":
        return None
    missing = [c for c in ("hand_x_d", "hand_y_d", "hand_z_d") if c not in cols]
    if missing:
        raise ReplayError(f"replay: {ts_path} has no column '{missing[0]}' (the reference of "
                          "a path target)")
    return np.stack([cols["hand_x_d"], cols["hand_y_d"], cols["hand_z_d"]], axis=1)


def _count_columns(cols: dict[str, np.ndarray], prefix: str) -> int:
    n = 0
    while f"{prefix}{n + 1}" in cols:
        n += 1
    return n


def as_replay_run(obj: Any, label: str | None = None) -> ReplayRun:
    """A :class:`ReplayRun` from a run, an output folder, or a simulation result.

    A result of ``bracing.simulate`` is written with ``bracing.io.write_run`` into a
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
