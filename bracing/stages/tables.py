"""Stage 5: the placement tables of the online braces (beyond the paper): for each payload of a
grid, where each brace point is sent. An online brace reads them from an optimal-brace map
(``braces.N.map``, the file format of :mod:`bracing.brace_map`) or from its
``online_targets``; a fixed brace holds its target on every row (so does a seeking brace: it
reads no table, :attr:`bracing.task.Task.seek_directions` instead).

Outside its table's payloads an online brace holds the target of the nearest end (both
engines, :mod:`bracing.problem`): a payload, or its estimate, beyond the map is not an error
mid-run, but after the run one warning line per brace says what was used
(:func:`placement_warnings`)."""

from __future__ import annotations

import sys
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
    """Brace k's targets per payload from an optimal-brace map (``bracing brace-map``), at the
    map's own payloads.

    A ``yd2`` map (a planar arm, the paper's Sec. 4.6) gives y_d2 for this run's circle
    centre, placed on the brace's surface at its target's height; a ``brace_point`` map (a
    spatial arm) gives the brace target (x, y, z) itself, made for this run's circle centre.
    A centre outside the map, or a map of the other kind, is a one-line ScenarioError.
    """
    from bracing.brace_map import HOLDS_POINT, BraceMap

    task = setup.task
    plane = task.plane
    try:
        bmap = BraceMap.load(path)
    except BracingError as exc:
        raise ScenarioError(f"braces[{k}].map: {exc}") from None
    payloads = np.asarray(bmap.payloads_kg, dtype=float)
    if bmap.holds == HOLDS_POINT:
        if plane is not None:
            raise ScenarioError(f"braces[{k}].map: the map holds brace points (x, y, z) of a "
                                "spatial arm; a planar arm reads a y_d2 map")
        try:
            points = np.array([bmap.point(float(m), task.target.center) for m in payloads])
        except BracingError as exc:
            raise ScenarioError(f"braces[{k}].map: {exc}") from None
        return payloads, points
    if plane is None:
        raise ScenarioError(f"braces[{k}].map: the map holds y_d2 along the floor of a planar "
                            "arm; a spatial arm reads a map made by `bracing brace-map` on a "
                            "spatial scenario (brace points), or gives online_targets")
    center_h = float(plane.to_plane(task.target.center)[0])
    height = float(plane.to_plane(task.brace_targets[k])[1])
    fid = setup.robot.brace_fids[k]
    try:
        yd2 = [bmap.target(center_h, float(m)) for m in payloads]
    except BracingError as exc:
        raise ScenarioError(f"braces[{k}].map: {exc}") from None
    points = np.array([setup.geometry.world_point([y, height], f"braces[{k}].map", fid)
                       for y in yd2])
    return payloads, points


#: how far [kg] beyond its table's payloads the controller's payload may go unwarned (noise)
EDGE_SLACK_KG = 1e-9
#: the warnings already written by this process (one line is written once)
_WARNED: set[str] = set()


def placement_warnings(setup: RunSetup, used_kg: np.ndarray) -> list[str]:
    """One line per online brace whose controller used payloads [kg] beyond its table's: the
    largest (smallest) payload seen and the end whose target it held instead.

    Args:
        setup: the run.
        used_kg: the payload the controller used at each output sample (N,) [kg]: its
            estimate m_hat with the estimator on, else the plant's m(t).
    """
    sc = setup.scenario
    used = np.asarray(used_kg, dtype=float)
    used = used[np.isfinite(used)]
    lines: list[str] = []
    if used.size == 0:
        return lines
    what = "payload estimate" if sc.estimator.enabled else "payload"
    for k, b in enumerate(sc.braces[:setup.robot.p]):
        if b.placement != "online":
            continue
        payloads, _ = online_map(setup, k)
        lo, hi = float(payloads[0]), float(payloads[-1])
        source = f"map {b.map}" if b.map else "online_targets"
        for seen, edge, side in ((float(used.max()), hi, "above"),
                                 (float(used.min()), lo, "below")):
            if (side == "above" and seen > edge + EDGE_SLACK_KG) or (
                    side == "below" and seen < edge - EDGE_SLACK_KG):
                lines.append(
                    f"braces[{k}]: the {what} reached {seen:.4g} kg, {side} the {lo:g}-{hi:g} "
                    f"kg of its {source}; the brace target for {edge:g} kg was used {side} "
                    f"{edge:g} kg")
    return lines


def warn_placement(setup: RunSetup, used_kg: np.ndarray) -> None:
    """Write :func:`placement_warnings` to stderr (``bracing: warning: ...``), each line once
    per process (a study's runs repeat it)."""
    if not any(b.placement == "online" for b in setup.scenario.braces):
        return
    for line in placement_warnings(setup, used_kg):
        if line not in _WARNED:
            _WARNED.add(line)
            sys.stderr.write(f"bracing: warning: {line}\n")


def resolve_map(path: str, k: int) -> Path:
    """A map file: as given (relative to the working folder), else in scenarios/ or the
    project folder."""
    p = Path(path).expanduser()
    for cand in (p, SCENARIO_DIR / p, SCENARIO_DIR.parent / p):
        if cand.is_file():
            return cand
    raise ScenarioError(f"braces[{k}].map: no file '{path}' (relative to the working "
                        "folder, scenarios/ or the project)")

