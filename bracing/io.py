"""Output folders of a run: ``timeseries.csv``, ``summary.json``, ``scenario.json`` and the
manifest of the three (:data:`bracing.outputs.MANIFEST`).

A folder is written whole or not at all (:func:`bracing.outputs.write_folder`): everything goes
into a temporary sibling folder that is renamed into place at the end, so a failure leaves no
half-written output behind, and only a folder that a run wrote is ever replaced.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from bracing import outputs
from bracing.errors import BracingError

if TYPE_CHECKING:   # readers (the replay) need no simulator at import time
    from bracing.result import SimulationResult


def timeseries_columns(result: SimulationResult) -> tuple[list[str], np.ndarray]:
    """Column names and the (N, ncol) table of ``timeseries.csv`` (SI units)."""
    n, p = result.n, result.p
    names = ["t"] + [f"q{j}" for j in range(1, n + 1)] + [f"dq{j}" for j in range(1, n + 1)]
    names += [f"i{j}" for j in range(1, n + 1)] + [f"v{j}" for j in range(1, n + 1)]
    names += [f"fn{k}" for k in range(1, p + 1)]
    cols = [result.t[:, None], result.q, result.dq, result.i, result.v, result.fn]
    names += ["hand_y", "hand_z", "hand_y_d", "hand_z_d"]
    cols += [result.hand[:, 1:3], result.hand_d[:, 1:3]]
    nb = result.brace.shape[1]
    if nb:
        names += ["elbow_y", "elbow_z"]
        cols.append(result.brace[:, 0, 1:3])
    names += ["hand_x", "hand_x_d"]
    cols += [result.hand[:, :1], result.hand_d[:, :1]]
    for k in range(nb):
        names += [f"brace{k + 1}_x", f"brace{k + 1}_y", f"brace{k + 1}_z", f"C{k + 1}"]
        cols += [result.brace[:, k, :], result.constraint[:, k:k + 1]]
    names += [f"E{j}" for j in range(1, n + 1)] + ["E"]
    cols += [result.energy_in, result.energy_in.sum(axis=1, keepdims=True)]
    sc = result.scenario
    if len(result.payload_kg) == len(result.t) and (sc.payload_schedule or sc.estimator.enabled):
        names.append("payload_kg")
        cols.append(result.payload_kg[:, None])
    if len(result.payload_est_kg) == len(result.t) and sc.estimator.enabled:
        names.append("payload_est_kg")
        cols.append(result.payload_est_kg[:, None])
    goals = result.brace_goal()
    for k, b in enumerate(sc.braces[:nb]):
        if b.placement in ("online", "seek"):
            names += [f"brace{k + 1}_target_x", f"brace{k + 1}_target_y",
                      f"brace{k + 1}_target_z"]
            cols.append(result.brace_target[:, k, :])
        if b.placement == "seek":      # the planner's goal, towards which the target moves
            names += [f"brace{k + 1}_goal_x", f"brace{k + 1}_goal_y", f"brace{k + 1}_goal_z"]
            cols.append(goals[:, k, :])
    return names, np.hstack(cols)


@contextlib.contextmanager
def atomic_dir(out_dir: str | os.PathLike[str], marker: str | None = None) -> Iterator[Path]:
    """:func:`bracing.outputs.write_folder` under its earlier name: a run folder (``marker``
    ``summary.json``) or a reproduction (``results.json``)."""
    kind = outputs.REPRODUCTION if marker == "results.json" else outputs.RUN
    with outputs.write_folder(out_dir, kind) as tmp:
        yield tmp


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike[str]) -> Iterator[Path]:
    """:func:`bracing.outputs.write_file` under its earlier name, the kind told by the suffix
    (.html, .png, .parquet; any other replaces only a missing or empty file)."""
    kinds = {".html": outputs.HTML, ".png": outputs.PNG, ".parquet": outputs.PARQUET}
    with outputs.write_file(path, kinds.get(Path(path).suffix.lower(), outputs.NEW_FILE)) as tmp:
        yield tmp


def write_run(result: SimulationResult, out_dir: str | Path, summary: dict[str, Any] | None = None,
              *, flag: str = "out_dir") -> Path:
    """Write ``timeseries.csv``, ``summary.json``, ``scenario.json`` and the manifest of the
    three into ``out_dir``: a new folder, an empty one, or one a run wrote (see
    :func:`bracing.outputs.check_folder`; ``flag`` names the path in its messages)."""
    out = Path(out_dir)
    summary = result.summary() if summary is None else summary
    names, table = timeseries_columns(result)
    with outputs.write_folder(out, outputs.RUN, flag) as tmp:
        np.savetxt(tmp / "timeseries.csv", table, delimiter=",", header=",".join(names),
                   comments="", fmt="%.10g")
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        (tmp / "scenario.json").write_text(json.dumps(result.scenario.to_dict(), indent=2) + "\n")
    return out


def read_timeseries(path: str | Path, what: str = "run folder",
                    error: type[BracingError] = BracingError) -> dict[str, np.ndarray]:
    """``timeseries.csv`` (or any numeric CSV with one header row) as a dict of columns.

    Args:
        path: the file, or the run folder holding it.
        what: how a one-line error message starts.
        error: the error type raised for a missing or malformed file.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "timeseries.csv"
    if not path.is_file():
        raise error(f"{what}: no file {path}")
    try:
        with path.open(encoding="utf-8") as fh:
            names = [c.strip() for c in fh.readline().strip().split(",")]
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise error(f"{what}: {path} is not a numeric CSV with a header row ({first})") from None
    if data.shape[0] == 0:
        raise error(f"{what}: {path} has no data rows")
    if data.shape[1] != len(names):
        raise error(f"{what}: {path} has {len(names)} header names but {data.shape[1]} columns")
    return {name: data[:, i] for i, name in enumerate(names)}
