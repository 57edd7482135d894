"""The live viewer's server never outlives ``bracing replay --serve`` (issue 14, item 6).

The user's command runs as a ``bracing`` process; it is then ended as a terminal, a service
manager or the OOM killer would end it (SIGHUP, SIGTERM, SIGKILL), and within a few seconds the
meshcat server it started must be gone and nothing may listen on its ports any more (read from
the kernel through psutil, and by connecting).
"""

from __future__ import annotations

import os
import re
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import write_output_dir

psutil = pytest.importorskip("psutil")

EXE = Path(sys.executable).parent / "bracing"
GONE_WITHIN_S = 10.0


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("braced")
    write_output_dir(out, duration_s=1.0)
    return out


def serve(run_dir: Path, *extra: str) -> tuple[subprocess.Popen[str], psutil.Process, list]:
    """``bracing replay RUN --serve``, started and waited for: (the bracing process, its
    meshcat server process, the server's listening (address, port) pairs)."""
    proc = subprocess.Popen([str(EXE), "replay", str(run_dir), "--serve", "--fps", "10", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line, deadline = "", time.monotonic() + 120.0
    while "meshcat: http" not in line and time.monotonic() < deadline and proc.poll() is None:
        ready, _, _ = select.select([proc.stdout], [], [], 1.0)
        if ready:
            line = proc.stdout.readline()
    if not re.search(r"http://[0-9.]+:\d+/static/", line):
        proc.kill()
        pytest.fail(f"no URL printed: {line!r}, status {proc.poll()}, {proc.stderr.read()}")
    (server,) = [p for p in psutil.Process(proc.pid).children(recursive=True)
                 if "bracing.replay.server" in " ".join(p.cmdline())]
    ports = sorted((c.laddr.ip, c.laddr.port) for c in server.net_connections(kind="inet")
                   if c.status == psutil.CONN_LISTEN)
    assert len(ports) == 2, ports  # the web side and ZeroMQ
    return proc, server, ports


def gone(server: psutil.Process) -> bool:
    """The process has ended (a zombie waiting for a reaper counts as ended)."""
    try:
        return server.status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def listening(address: str, port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(2.0)
        return s.connect_ex((address, port)) == 0


def wait_until_gone(server: psutil.Process, ports: list) -> float:
    """Seconds until the server is gone and none of its ports answers (fails after
    GONE_WITHIN_S)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < GONE_WITHIN_S:
        if gone(server) and not any(listening(a, p) for a, p in ports):
            return time.monotonic() - t0
        time.sleep(0.1)
    alive = "alive" if not gone(server) else "gone"
    open_ports = [(a, p) for a, p in ports if listening(a, p)]
    if not gone(server):
        server.kill()
    pytest.fail(f"{GONE_WITHIN_S:.0f} s after its parent ended the server is {alive} and "
                f"{open_ports} still listen")


def test_server_ends_when_bracing_is_killed_with_sigkill(run_dir: Path) -> None:
    """kill -9 of ``bracing`` gives it no chance to stop anything: the server sees the end of
    its stdin pipe (and the kernel's death signal) and exits; its ports close. 127.0.0.2 stands
    for ``--host ADDRESS`` (another address than the default, opened to no network)."""
    proc, server, ports = serve(run_dir, "--host", "127.0.0.2")
    try:
        assert "127.0.0.2" in {a for a, _ in ports}
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=10) == -signal.SIGKILL
        wait_until_gone(server, ports)
    finally:
        if proc.poll() is None:
            proc.kill()
        if not gone(server):
            server.kill()


@pytest.mark.parametrize(("signum", "status"), [(signal.SIGHUP, 129), (signal.SIGTERM, 143)])
def test_sighup_and_sigterm_stop_the_server_and_exit_128_plus_the_signal(
        run_dir: Path, signum: int, status: int) -> None:
    """A closed terminal (SIGHUP) or a service stop (SIGTERM): ``bracing`` stops its server,
    says so, and exits 128 + the signal (Ctrl-C, 130: tests/test_replay.py)."""
    proc, server, ports = serve(run_dir)
    try:
        proc.send_signal(signum)
        assert proc.wait(timeout=20) == status
        assert proc.stdout.read().strip().endswith("meshcat: stopped")
        wait_until_gone(server, ports)
    finally:
        if proc.poll() is None:
            proc.kill()
        if not gone(server):
            server.kill()


def test_server_started_by_a_process_that_died_exits_before_listening(tmp_path: Path) -> None:
    """The server checks its parent before it binds a port: started for a process that is no
    longer its parent, it exits at once and prints no address."""
    proc = subprocess.run([sys.executable, "-m", "bracing.replay.server", "--parent", "1",
                           "--death-signal"], stdin=subprocess.PIPE, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0 and "zmq_url" not in proc.stdout, proc


def test_server_exits_at_the_end_of_its_stdin(tmp_path: Path) -> None:
    """The pipe alone (as on a system without a death signal): the server's stdin ends, the
    server exits and its ports close."""
    proc = subprocess.Popen([sys.executable, "-u", "-m", "bracing.replay.server", "--parent",
                             str(os.getpid())], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        lines = [proc.stdout.readline(), proc.stdout.readline()]
        assert lines[0].startswith("zmq_url=") and lines[1].startswith("web_url="), lines
        port = int(re.search(r":(\d+)/static/", lines[1]).group(1))
        assert listening("127.0.0.1", port)
        proc.stdin.close()
        assert proc.wait(timeout=GONE_WITHIN_S) == 0
        assert not listening("127.0.0.1", port)
    finally:
        if proc.poll() is None:
            proc.kill()
