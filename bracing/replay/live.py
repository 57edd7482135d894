"""The live replay: a local meshcat server process (:mod:`bracing.replay.server`), started,
served to and stopped.

The server's web side listens on one address, 127.0.0.1 unless ``host`` says otherwise, and its
ZeroMQ side (the scene commands) on 127.0.0.1 always. The server never outlives this process:
it exits when its stdin, a pipe this process holds, ends (a kill -9 of this process included),
and, when started from the main thread, the kernel sends it SIGTERM when this process dies.
"""

from __future__ import annotations

import atexit
import contextlib
import io
import os
import select
import subprocess
import sys
import threading
import time
from typing import Any

import meshcat

from bracing.replay.kinematics import DEFAULT_FPS
from bracing.replay.run import ReplayError, _as_runs
from bracing.replay.scene import ARROW_M_PER_N, build_scene
from bracing.replay.server import LOOPBACK, check_host, is_loopback

_START_TIMEOUT_S = 60.0  # the server imports tornado and zmq: seconds on a loaded machine


def share_warning(host: str, url: str) -> str | None:
    """The one-line warning for a viewer that other machines can reach (None on loopback)."""
    if is_loopback(host):
        return None
    return (f"bracing: warning: the live viewer at {url} listens on {host}: anyone who can reach "
            "this machine on that address can watch the scene")


def _read_line(proc: subprocess.Popen[bytes], prefix: str, deadline: float) -> str:
    """The server's next stdout line, which must start with ``prefix``."""
    assert proc.stdout is not None
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 0.5)
        if ready:
            line = proc.stdout.readline().decode("utf-8", "replace").strip()
            if line.startswith(prefix):
                return line[len(prefix):]
            if not line and proc.poll() is not None:
                break
        elif proc.poll() is not None:
            break
    err = b""
    if proc.poll() is not None and proc.stderr is not None:
        err = proc.stderr.read()
    else:
        proc.kill()
        proc.wait()
    lines = [x for x in err.decode("utf-8", "replace").splitlines() if x.strip()]
    why = lines[-1].removeprefix("bracing: error: ") if lines else (
        f"no '{prefix}' line within {_START_TIMEOUT_S:.0f} s")
    raise ReplayError(f"replay: the live viewer did not start: {why}")


def _drain(stream: Any) -> None:
    """Read a pipe to its end in a thread, so that the server never blocks on a full pipe."""
    threading.Thread(target=lambda: [None for _ in iter(stream.readline, b"")],
                     daemon=True).start()


def start_server(host: str = LOOPBACK) -> meshcat.Visualizer:
    """Start a meshcat server process and connect to it (its URL: ``vis.url()``).

    Args:
        host: the address its web server listens on: 127.0.0.1 (only this machine), another
            address of this machine, or 0.0.0.0 / :: for every interface (shares the viewer).

    The server's console output is drained in threads so it never blocks; stop it with
    :func:`stop_server` (it also ends when this Python process ends, however it ends).
    """
    check_host(host)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    argv = [sys.executable, "-u", "-m", "bracing.replay.server", "--host", host,
            "--parent", str(os.getpid())]
    if threading.current_thread() is threading.main_thread():
        # the kernel's signal follows the thread that started the child: only the main thread
        # lives as long as this process
        argv.append("--death-signal")
    proc = subprocess.Popen(argv, stdin=subprocess.PIPE,  # its end stops the server
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                            bufsize=0,  # unbuffered pipes: select() sees every line
                            start_new_session=True)  # Ctrl-C in a notebook spares the server
    deadline = time.monotonic() + _START_TIMEOUT_S
    zmq_url = _read_line(proc, "zmq_url=", deadline)
    web_url = _read_line(proc, "web_url=", deadline)
    atexit.register(_kill, proc)
    for stream in (proc.stdout, proc.stderr):
        _drain(stream)
    with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL
        vis = meshcat.Visualizer(zmq_url=zmq_url)
    vis.window.server_proc = proc
    vis.window.web_url = web_url
    return vis


def _kill(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def stop_server(vis: meshcat.Visualizer, timeout_s: float = 5.0) -> None:
    """Stop the server process that ``vis`` started (no-op for other visualizers)."""
    proc = getattr(vis.window, "server_proc", None)
    if proc is not None and proc.poll() is None:
        if proc.stdin is not None:
            with contextlib.suppress(OSError):
                proc.stdin.close()
        proc.terminate()
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:  # a stuck server is killed
            proc.kill()
            proc.wait(timeout=timeout_s)


def serve(runs: Any, fps: float = DEFAULT_FPS, *, vis: meshcat.Visualizer | None = None,
          arrow_m_per_n: float = ARROW_M_PER_N, host: str = LOOPBACK) -> meshcat.Visualizer:
    """Show the runs in a live meshcat viewer (a new server on ``host`` unless ``vis`` is given).

    Returns:
        The visualizer; open ``vis.url()`` in a browser.
    """
    run_list = _as_runs(runs)
    vis = start_server(host) if vis is None else vis
    build_scene(vis, run_list, fps, arrow_m_per_n=arrow_m_per_n)
    return vis
