"""``bracing sweep --scheduler`` pointed at a port that answers but is no Dask scheduler (issue 14,
item 5): a web server, or a listener that accepts and never says a word. Dask's own timeout bounds
only the TCP connection, not the handshake after it, so the command used to wait forever and
leave a store with only its header. It must end within ``--connect-timeout``, exit 2 with one
line, and leave nothing behind.

The servers are real processes on free loopback ports (the port is the one the server bound, as
it reports it: no race for a port). No duration is asserted: the subprocess timeout is only a
generous guard against the hang itself.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("distributed")

EXE = Path(sys.executable).parent / "bracing"
SILENT_LISTENER = """
import socket, sys
s = socket.socket()
s.bind(("127.0.0.1", 0))
s.listen(8)
print(s.getsockname()[1], flush=True)
held = []
while True:                     # accept every connection and never answer it
    held.append(s.accept()[0])
"""


def _serve(argv: list[str]) -> Iterator[int]:
    """Start a server that prints its port first; yield the port once it accepts; stop it."""
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        port = int(line.split("port ")[1].split()[0]) if "port " in line else int(line)
        for _ in range(200):   # listening by the time it printed; check anyway
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.05)
        yield port
    finally:
        proc.kill()
        proc.wait(timeout=10)


@pytest.fixture
def http_server() -> Iterator[int]:
    """``python -m http.server`` on a free loopback port."""
    yield from _serve([sys.executable, "-u", "-m", "http.server", "0", "--bind", "127.0.0.1"])


@pytest.fixture
def silent_listener() -> Iterator[int]:
    """A TCP listener that accepts and never answers."""
    yield from _serve([sys.executable, "-u", "-c", SILENT_LISTENER])


def _sweep(tmp_path: Path, port: int, timeout_s: float) -> subprocess.CompletedProcess[str]:
    argv = [str(EXE), "sweep", "--yd2", "0.4", "--centers", "0.9,0.5", "--payloads", "0",
            "--scheduler", f"127.0.0.1:{port}", "--connect-timeout", f"{timeout_s:g}",
            "--out", str(tmp_path / "s.csv"), "--no-progress"]
    # generous: start-up (imports) on a loaded machine, plus the timeout; the hang was forever
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout_s + 90,
                          cwd=tmp_path)


@pytest.mark.parametrize("server", ["http_server", "silent_listener"])
def test_a_port_that_is_no_scheduler_ends_in_the_timeout_with_nothing_left(
        server: str, request: pytest.FixtureRequest, tmp_path: Path) -> None:
    port = request.getfixturevalue(server)
    proc = _sweep(tmp_path, port, 2.0)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr == (
        f"bracing: error: the server at tcp://127.0.0.1:{port} accepted the connection but "
        f"gave no Dask handshake within 2 s; is it a Dask scheduler? check the address\n")
    assert proc.stdout == ""
    assert list(tmp_path.iterdir()) == []     # no store, no provenance record


def test_a_closed_port_still_says_it_cannot_connect(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    proc = _sweep(tmp_path, port, 1.0)
    assert proc.returncode == 2
    assert proc.stderr == (
        f"bracing: error: cannot connect to the Dask scheduler at tcp://127.0.0.1:{port} "
        f"within 1 s; check the address and that the scheduler is running\n")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", ["601", "1e9", "inf", "nan", "0", "-1", "soon"])
def test_the_connect_timeout_is_bounded(value: str, tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    from bracing.cli import main

    argv = ["sweep", "--scheduler", "127.0.0.1:1", "--connect-timeout", value,
            "--out", str(tmp_path / "s.csv")]
    assert main(argv) == 2
    assert capsys.readouterr().err == (
        f"bracing: error: --connect-timeout: expected a number of seconds > 0 and <= 600, "
        f"got {value!r}\n")
    assert list(tmp_path.iterdir()) == []


def test_run_sweep_bounds_the_connect_timeout_too(tmp_path: Path) -> None:
    import sweep_points

    from bracing.errors import InvalidParameter
    from bracing.sweep import SweepPoint, run_sweep

    with pytest.raises(InvalidParameter, match=r"^`connect_timeout_s` must be a number of "
                                               r"seconds > 0 and <= 600, got 601$"):
        run_sweep([SweepPoint(0.4, (0.9, 0.5), 0.0)], sweep_points.square, tmp_path / "s.csv",
                  scheduler="127.0.0.1:1", fields=["E_star_J"], connect_timeout_s=601)
    assert list(tmp_path.iterdir()) == []
