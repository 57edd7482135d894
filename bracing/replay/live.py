"""The live replay: a local meshcat-server subprocess, started, served to and stopped."""

from __future__ import annotations

import contextlib
import io
import subprocess
import threading
from typing import Any

import meshcat

from bracing.replay.kinematics import DEFAULT_FPS
from bracing.replay.run import _as_runs
from bracing.replay.scene import ARROW_M_PER_N, build_scene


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
