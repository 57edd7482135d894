"""Stage 5: the placement tables of the online braces (beyond the paper): for each payload of a
grid, where each brace point is sent. An online brace reads them from an optimal-brace map
(``braces.N.map``, the file format of :mod:`bracing.brace_map`) or from its
``online_targets``; a fixed brace holds its target on every row."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bracing.errors import BracingError, ScenarioError
from bracing.scenario import SCENARIO_DIR
from bracing.stages.setup import RunSetup


def placement_tables(setup: RunSetup) -> tuple[np.ndarray, np.ndarray]:
    """(payload grid (m,) [kg], brace targets (p, m, 3) [m]) of the online braces; fixed
    braces hold their target on every row."""
    sc, p = setup.scenario, setup.robot.p
    per_brace: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for k, b in enumerate(sc.braces[:p]):
        if b.placement == "online":
            per_brace[k] = online_map(setup, k)
    grid = (np.unique(np.concatenate([m for m, _ in per_brace.values()])) if per_brace
            else np.array([0.0]))
    table = np.repeat(setup.task.brace_targets[:p, None, :], len(grid), axis=1)
    for k, (m, targets) in per_brace.items():
        for c in range(3):
            table[k, :, c] = np.interp(grid, m, targets[:, c])
    return grid, table


def online_map(setup: RunSetup, k: int) -> tuple[np.ndarray, np.ndarray]:
    """T_k(m) of online brace k: (payloads (m,) [kg], world targets (m, 3) [m]), checked to
    lie on the brace's surface."""
    sc, geo = setup.scenario, setup.geometry
    b, fid = sc.braces[k], setup.robot.brace_fids[k]
    if b.map:
        payloads, points = targets_from_map(setup, k, resolve_map(b.map, k))
    else:
        rows = [list(r) for r in b.online_targets]
        if any(len(r) not in (3, 4) for r in rows):
            raise ScenarioError(f"braces[{k}].online_targets: rows are [payload_kg, h, w] "
                                "(planar) or [payload_kg, x, y, z]")
        payloads = np.array([r[0] for r in rows], dtype=float)
        points = np.array([geo.world_point(r[1:], f"braces[{k}].online_targets", fid)
                           for r in rows])
    order = np.argsort(payloads)
    payloads, points = payloads[order], points[order]
    if np.any(np.diff(payloads) <= 0):
        raise ScenarioError(f"braces[{k}].online_targets: payloads must differ")
    surf = setup.task.surfaces[k]
    off = np.abs(points @ surf.n - surf.offset_m) / np.linalg.norm(surf.n)
    if np.any(off > 1e-6):
        raise ScenarioError(f"braces[{k}]: an online brace target is {off.max():.3g} m off "
                            "its surface")
    return payloads, points


def targets_from_map(setup: RunSetup, k: int, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Brace k's targets per payload from an optimal-brace map (``bracing brace-map``): the
    map's y_d2 for this run's circle centre, on the brace's surface at its target's height.

    A map holds y_d2 along the floor of a planar arm (the paper's Sec. 4.6); a spatial arm
    gives ``online_targets`` (a map over both in-plane coordinates would be read here).
    """
    from bracing.brace_map import BraceMap

    task = setup.task
    plane = task.plane
    if plane is None:
        raise ScenarioError(f"braces[{k}].map: an optimal-brace map holds y_d2 along the "
                            "floor of a planar arm; give online_targets for a spatial arm")
    bmap = BraceMap.load(path)
    center_h = float(plane.to_plane(task.target.center)[0])
    height = float(plane.to_plane(task.brace_targets[k])[1])
    fid = setup.robot.brace_fids[k]
    payloads = np.asarray(bmap.payloads_kg, dtype=float)
    try:
        yd2 = [bmap.target(center_h, float(m)) for m in payloads]
    except BracingError as exc:
        raise ScenarioError(f"braces[{k}].map: {exc}") from None
    points = np.array([setup.geometry.world_point([y, height], f"braces[{k}].map", fid)
                       for y in yd2])
    return payloads, points


def resolve_map(path: str, k: int) -> Path:
    """A map file: as given (relative to the working folder), else in scenarios/ or the
    project folder."""
    p = Path(path).expanduser()
    for cand in (p, SCENARIO_DIR / p, SCENARIO_DIR.parent / p):
        if cand.is_file():
            return cand
    raise ScenarioError(f"braces[{k}].map: no file '{path}' (relative to the working "
                        "folder, scenarios/ or the project)")
