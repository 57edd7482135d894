"""The task of one run in world coordinates: the arm's plane, the hand target (the circle of
Eq. 26-27, or a path through waypoints given in the scenario or a CSV file), the hand and brace
gains of Eq. 24 and the brace targets, built from a scenario and a robot.

Planar arms: scenario positions are 2-D, (h, w) = the point's world coordinates along the plane's
horizontal u and vertical v (:class:`PlaneFrame`); for the paper's arm (joints about x) they are
the world (y, z). The coordinate along the joint axis is that of the robot point the position
belongs to (the hand, a brace point), which does not change as the arm moves. Spatial arms take
3-D world positions.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bracing.constraint import PlaneSurface
from bracing.control import CircleTarget, HandTarget, PathTarget
from bracing.errors import InvalidParameter, ScenarioError
from bracing.model import RobotModel
from bracing.scenario import Scenario, check_waypoints

_AXIS_NAMES = "xyz"


def _positive(vec: np.ndarray) -> np.ndarray:
    """The unit vector with its largest component positive."""
    vec = vec / np.linalg.norm(vec)
    return vec * np.sign(vec[int(np.argmax(np.abs(vec)))])


@dataclass(frozen=True)
class PlaneFrame:
    """The plane a planar arm moves in.

    Attributes:
        axis: a (3,), the joints' common axis, the plane's normal [-].
        u: in-plane horizontal unit vector (3,) [-]: a x z up to sign, largest component positive;
            for a vertical axis (a horizontal plane), x projected on the plane.
        v: in-plane vertical unit vector (3,) [-]: the world z projected on the plane; for a
            horizontal plane, a x u up to sign.
    """

    axis: np.ndarray
    u: np.ndarray
    v: np.ndarray

    @classmethod
    def from_axis(cls, axis: np.ndarray) -> PlaneFrame:
        a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        z = np.array([0.0, 0.0, 1.0])
        up = z - (z @ a) * a
        if np.linalg.norm(up) > 1e-9:
            v = up / np.linalg.norm(up)
            u = _positive(np.cross(v, a))
        else:
            x = np.array([1.0, 0.0, 0.0])
            u = _positive(x - (x @ a) * a)
            v = _positive(np.cross(a, u))
        return cls(a, u, v)

    @property
    def projection(self) -> np.ndarray:
        """u u^T + v v^T (3, 3): the projection onto the plane [-]."""
        return np.outer(self.u, self.u) + np.outer(self.v, self.v)

    @property
    def axis_names(self) -> tuple[str, str]:
        """Names of the 2-D coordinates: world axis names when u, v are world axes, else
        ``("h", "v")``."""
        names = []
        for e in (self.u, self.v):
            k = int(np.argmax(np.abs(e)))
            names.append(_AXIS_NAMES[k] if abs(abs(e[k]) - 1.0) < 1e-12 else "")
        return (names[0], names[1]) if all(names) else ("h", "v")

    @property
    def world_rows(self) -> tuple[int, int] | None:
        """The world rows (u, v) when both are world axes (e.g. (1, 2) for y-z), else None."""
        rows = []
        for e in (self.u, self.v):
            k = int(np.argmax(np.abs(e)))
            if abs(e[k] - 1.0) > 1e-12:
                return None
            rows.append(k)
        return rows[0], rows[1]

    def to_world(self, hw: np.ndarray, along: float) -> np.ndarray:
        """World point (3,) [m] of plane coordinates (h, w) [m] at ``along`` [m] on the axis."""
        return along * self.axis + hw[0] * self.u + hw[1] * self.v

    def to_plane(self, r: np.ndarray) -> np.ndarray:
        """Plane coordinates (h, w) [m] of a world point."""
        return np.array([float(r @ self.u), float(r @ self.v)])


@dataclass(frozen=True)
class Task:
    """Everything of Eq. 24-28 in world coordinates.

    Attributes:
        plane: the arm's plane, or None for a spatial arm.
        target: the hand target: the circle of Eq. 26-27 or a path (``target.kind``).
        hand_projection: S (3, 3) onto the hand's task directions [-] (the plane, or the
            selected world axes); the hand error e of Eq. 32 is |S (r - r_d)|.
        hand_axes: world axes of the task when they are world axes, e.g. (1, 2); else (0, 1, 2).
        hand_Kp, hand_Kd: K_p4 S [N/m], K_d4 S [N s/m] (3, 3).
        surfaces: one plane n . r = d per brace point.
        brace_targets: r_d of every brace point (p, 3) [m] (NaN rows: none given).
        brace_Kp, brace_Kd: (p, 3, 3) K_p2y, K_d2y times the projection onto the surface plane
            and the controlled axes [N/m], [N s/m].
        fn_desired: f_nd (p,) [N] (Eq. 28).
        seek_directions: (p, 2, 3) the unit directions a seeking brace (``placement =
            "seek"``) searches along [-]: its controlled axes projected into its surface, made
            orthonormal in axis order (y for the paper's arm, x and y on a horizontal table);
            zero rows for the other braces and unused slots.
    """

    plane: PlaneFrame | None
    target: HandTarget
    hand_projection: np.ndarray
    hand_axes: tuple[int, ...]
    hand_Kp: np.ndarray
    hand_Kd: np.ndarray
    surfaces: tuple[PlaneSurface, ...]
    brace_targets: np.ndarray
    brace_Kp: np.ndarray
    brace_Kd: np.ndarray
    fn_desired: np.ndarray
    seek_directions: np.ndarray

    @property
    def circle(self) -> HandTarget:
        """The hand target under its earlier name (:attr:`target`; a path has ``center`` and
        ``points`` too)."""
        return self.target

    @classmethod
    def build(cls, scenario: Scenario, robot: RobotModel) -> Task:
        """The task of ``scenario`` on ``robot`` (validated: one-line errors naming the field)."""
        sc = scenario
        axis = robot.planar_axis()
        plane = PlaneFrame.from_axis(axis) if axis is not None else None
        geo = Geometry(robot, plane)
        # the hand's task directions
        if sc.hand.axes:
            for a in sc.hand.axes:
                if a not in (0, 1, 2):
                    raise ScenarioError(
                        f"hand.axes: axes are 0 (x), 1 (y), 2 (z); got {list(sc.hand.axes)}")
            if plane is not None:   # an axis along the joints' axis: the hand cannot move on it
                inside = [a for a in range(3) if abs(plane.axis[a]) < 1.0 - 1e-9]
                across = [a for a in sc.hand.axes if a not in inside]
                if across:
                    h, w = plane.axis_names
                    raise ScenarioError(
                        f"hand.axes: the arm moves in its {h}-{w} plane; it cannot move the "
                        f"hand along world axis {across[0]}; allowed: {inside} (or [] for the "
                        "plane)")
            S = np.diag([1.0 if k in sc.hand.axes else 0.0 for k in range(3)])
            hand_axes = tuple(sc.hand.axes)
        elif plane is not None:
            S = plane.projection
            rows = plane.world_rows
            hand_axes = rows if rows is not None else (0, 1, 2)
        else:
            S, hand_axes = np.eye(3), (0, 1, 2)
        target = hand_target(sc, robot, geo)
        # brace points (Eq. 2, 24, 28)
        surfaces = []
        for k, b in enumerate(sc.braces):
            try:
                surfaces.append(PlaneSurface(tuple(b.normal), b.surface_offset_m))  # type: ignore[arg-type]
            except InvalidParameter as exc:
                raise InvalidParameter(f"braces[{k}].{exc}") from None
        p = robot.p
        targets = np.full((p, 3), np.nan)
        kp, kd = np.zeros((p, 3, 3)), np.zeros((p, 3, 3))
        seek = np.zeros((p, 2, 3))
        for k in range(p):
            b, surf = sc.braces[k], surfaces[k]
            given = b.target_m if b.target_m is not None else b.initial_m
            if given is not None:
                targets[k] = geo.world_point(given, f"braces[{k}].target_m", robot.brace_fids[k])
            if b.axes:
                if any(a not in (0, 1, 2) for a in b.axes):
                    raise ScenarioError(
                        f"braces[{k}].axes: axes are 0 (x), 1 (y), 2 (z); got {list(b.axes)}")
                select = np.diag([1.0 if a in b.axes else 0.0 for a in range(3)])
            else:
                select = S
            # the brace position term of Eq. 24 acts within the surface, on the chosen axes
            un = surf.unit_normal
            proj = select @ (np.eye(3) - np.outer(un, un))
            for name, val in (("kp", b.kp), ("kd", b.kd)):
                if not (math.isfinite(val) and val >= 0):
                    raise InvalidParameter(f"braces[{k}].{name}: must be >= 0, got {val}")
            kp[k], kd[k] = b.kp * proj, b.kd * proj
            if b.placement == "seek":
                if not isinstance(target, CircleTarget):   # its scored window is in periods
                    raise ScenarioError(
                        f"braces[{k}].placement: 'seek' scores its predictions over whole "
                        f"periods of a circle target (placement.window_periods); target.kind "
                        f"'{sc.target.kind}' has none; use 'fixed' or 'online'")
                seek[k] = search_directions(select, un, k, b.axes)
        for name, val in (("kp", sc.hand.kp), ("kd", sc.hand.kd)):
            if not (math.isfinite(val) and val >= 0):
                raise InvalidParameter(f"hand.{name}: must be >= 0, got {val}")
        return cls(plane=plane, target=target, hand_projection=S, hand_axes=hand_axes,
                   hand_Kp=sc.hand.kp * S, hand_Kd=sc.hand.kd * S, surfaces=tuple(surfaces),
                   brace_targets=targets, brace_Kp=kp, brace_Kd=kd,
                   fn_desired=np.array([b.fn_desired_N for b in sc.braces[:p]], dtype=float),
                   seek_directions=seek)


def search_directions(select: np.ndarray, unit_normal: np.ndarray, k: int,
                      axes: tuple[int, ...]) -> np.ndarray:
    """(2, 3) the seek's search directions of brace k [-]: the columns of (I - n n^T) S (S the
    axes the brace term of Eq. 24 acts on, n the surface's unit normal), orthonormal in axis
    order (Gram-Schmidt), at most two; a zero second row when the surface leaves one."""
    cols = (np.eye(3) - np.outer(unit_normal, unit_normal)) @ select
    found: list[np.ndarray] = []
    for c in range(3):
        d = cols[:, c] - sum((cols[:, c] @ e) * e for e in found)
        if np.linalg.norm(d) > 1e-9 and len(found) < 2:
            found.append(d / np.linalg.norm(d))
    if not found:
        raise ScenarioError(
            f"braces[{k}].placement: 'seek' needs a direction in the brace's surface on which "
            f"its position term acts (braces[{k}].axes, or the hand's task axes); the axes "
            f"{list(axes) or 'of the hand'} have none")
    out = np.zeros((2, 3))
    out[:len(found)] = found
    return out


def hand_target(sc: Scenario, robot: RobotModel, geo: Geometry) -> HandTarget:
    """The hand target of ``sc`` in the world: the circle of Eq. 26-27 (``kind = "circle"``) or
    the clamped spline through the waypoints of ``target.times_s``/``points_m`` or of the CSV
    file ``target.file`` (docs/assumptions.md, row 62)."""
    tg = sc.target
    if tg.kind == "circle":
        center = geo.world_point(tg.center_m, "target.center_m", robot.hand_fid)
        plane = geo.plane
        if plane is not None and len(tg.center_m) == 2:
            u, v = plane.u, plane.v
        else:
            u, v = np.asarray(tg.u, float), np.asarray(tg.v, float)
            if u.shape != (3,) or v.shape != (3,) or abs(u @ v) > 1e-9 or \
                    abs(np.linalg.norm(u) - 1) > 1e-9 or abs(np.linalg.norm(v) - 1) > 1e-9:
                raise ScenarioError("target.u, target.v: need two orthonormal 3-vectors")
        return CircleTarget(tuple(center), tg.radius_m, tg.period_s, tuple(u), tuple(v))
    if tg.kind == "waypoints":
        times, points, field_name = list(tg.times_s), [list(p) for p in tg.points_m], "points_m"
    else:
        times, points = read_waypoints_csv(Path(tg.file), geo.plane)
        field_name = "file"
    if geo.plane is None and any(len(p) != 3 for p in points):
        raise ScenarioError(f"target.{field_name}: the robot is spatial; give 3 coordinates "
                            "(x, y, z) in m per waypoint")
    world = np.array([geo.world_point(p, f"target.{field_name}", robot.hand_fid)
                      for p in points])
    return PathTarget.through(times, world)


def csv_header(plane: PlaneFrame | None) -> list[str]:
    """The header of a waypoint CSV file (``target.file``): ``t_s,x_m,y_m,z_m`` for a spatial
    arm, ``t_s`` and the plane's two coordinates for a planar one (``t_s,y_m,z_m`` for the
    paper's arm; ``t_s,h_m,v_m`` for a plane that is not spanned by world axes)."""
    if plane is None:
        return ["t_s", "x_m", "y_m", "z_m"]
    h, w = plane.axis_names
    return ["t_s", f"{h}_m", f"{w}_m"]


def read_waypoints_csv(path: Path, plane: PlaneFrame | None) -> tuple[list[float],
                                                                     list[list[float]]]:
    """(times [s], points [m]) of a waypoint CSV file: a header row (:func:`csv_header`), then
    one waypoint per row; blank lines are skipped. Every problem is a one-line ScenarioError
    naming ``target.file``, the file and the row."""
    want = csv_header(plane)
    where = f"target.file: {path}"
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"target.file: no file '{path}' (a path relative to the scenario "
                            "file)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{where}: cannot be read ({type(exc).__name__})") from None
    rows = [(k, r) for k, r in enumerate(csv.reader(text.splitlines()), start=1)
            if r and any(c.strip() for c in r)]
    if not rows:
        raise ScenarioError(f"{where}: empty; need the header {','.join(want)} and a row per "
                            "waypoint")
    line, header = rows[0]
    header = [c.strip() for c in header]
    if header != want:
        raise ScenarioError(f"{where}: line {line}: the header must be {','.join(want)} for "
                            f"this robot, got {','.join(header)}")
    times, points = [], []
    for line, row in rows[1:]:
        try:
            values = [float(c) for c in row]
        except ValueError:
            values = []
        if len(values) != len(want) or not all(math.isfinite(v) for v in values):
            raise ScenarioError(f"{where}: line {line}: need {len(want)} finite numbers "
                                f"({','.join(want)}), got {','.join(row)[:80]}")
        times.append(values[0])
        points.append(values[1:])
    try:
        check_waypoints(times, [len(p) for p in points], "target")
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {str(exc).removeprefix('target.')}") from None
    return times, points


class Geometry:
    """Scenario coordinates <-> world coordinates for one robot (see the module docstring).

    Args:
        robot: the robot (its neutral pose fixes each point's coordinate along the axis).
        plane: the arm's plane, or None (spatial).
    """

    def __init__(self, robot: RobotModel, plane: PlaneFrame | None) -> None:
        self.robot, self.plane = robot, plane

    def along(self, fid: int | None) -> float:
        """Coordinate [m] along the plane's axis of frame ``fid`` (of the first joint: None)."""
        assert self.plane is not None
        import pinocchio as pin

        model, data = self.robot.model, self.robot.data
        pin.framesForwardKinematics(model, data, pin.neutral(model))
        r = data.oMi[1].translation if fid is None else data.oMf[fid].translation
        return float(r @ self.plane.axis)

    def world_point(self, vec: Any, field_name: str, fid: int | None = None) -> np.ndarray:
        """A scenario position [m] in the world: 2-D (h, w) in the arm's plane (at the axis
        coordinate of frame ``fid``), or 3-D (x, y, z)."""
        try:
            arr = np.asarray(vec, dtype=float)
        except (TypeError, ValueError):
            raise ScenarioError(f"{field_name}: need 2 (planar) or 3 coordinates in m, "
                                f"got {vec}") from None
        if arr.shape == (2,):
            if self.plane is None:
                raise ScenarioError(
                    f"{field_name}: the robot is spatial; give 3 coordinates (x, y, z) in m")
            return self.plane.to_world(arr, self.along(fid))
        if arr.shape == (3,):
            return arr.copy()
        raise ScenarioError(f"{field_name}: need 2 (planar) or 3 coordinates in m, got {vec}")

    def shown(self, r: np.ndarray, decimals: int = 4) -> list[float]:
        """A world point as the scenario writes it (2-D for a planar arm), rounded to
        ``decimals`` places of a metre (0.1 mm by default, for messages)."""
        flat = self.plane.to_plane(r) if self.plane is not None else r
        return [round(float(x), decimals) + 0.0 for x in flat]
