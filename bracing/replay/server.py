"""The live viewer's server process: meshcat's bridge between ZeroMQ (scene commands from this
package) and websockets (browsers), with its web side bound to one address.

meshcat 0.3.2's own ``meshcat-server`` binds ZeroMQ to 127.0.0.1 but starts its web server with
``app.listen(port)``, i.e. on every interface (``0.0.0.0`` and ``[::]``): anyone on the network
could open the scene and its websocket. This module runs the same bridge with the web server
listening on ``--host`` only (127.0.0.1 by default); ZeroMQ always stays on 127.0.0.1, so only
processes of this machine can send scene commands. :func:`bracing.replay.start_server` starts it
as ``python -m bracing.replay.server --host HOST --parent PID`` and reads the two lines it
prints first, ``zmq_url=...`` and ``web_url=...`` (meshcat's own protocol).

With ``--parent PID`` the server lives no longer than the process that started it, however that
one ends (Ctrl-C, SIGHUP, SIGKILL): it exits when its stdin, a pipe the parent holds, reaches its
end (the kernel closes the parent's end when the parent dies), and with ``--death-signal`` the
kernel also sends it SIGTERM when the parent dies (Linux ``PR_SET_PDEATHSIG``). Both are set up
before any port is bound.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import ipaddress
import os
import signal
import socket
import sys
import threading
from collections.abc import Sequence
from typing import Any

from bracing.errors import InvalidParameter

#: where the live viewer listens unless told otherwise
LOOPBACK = "127.0.0.1"


def check_host(host: str, what: str = "host") -> str:
    """The address to listen on: an IP address (``127.0.0.1``, ``::1``, ``0.0.0.0``, ...) or
    ``localhost``; anything else raises :class:`InvalidParameter` naming ``what``."""
    if host == "localhost":
        return host
    try:
        ipaddress.ip_address(host)
    except ValueError:
        raise InvalidParameter(f"{what}: must be an IP address to listen on (127.0.0.1, ::1, "
                               f"0.0.0.0 for every interface) or localhost, got {host!r}") from None
    return host


def is_loopback(host: str) -> bool:
    """Whether only this machine can reach ``host`` (127.0.0.0/8, ::1, localhost)."""
    return host == "localhost" or ipaddress.ip_address(host).is_loopback


def url_host(host: str) -> str:
    """How a browser names the server: the machine's name for a wildcard address, brackets
    around an IPv6 address."""
    if host in ("0.0.0.0", "::"):
        return socket.gethostname()
    return f"[{host}]" if ":" in host else host


def _bridge_class() -> Any:
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class BoundBridge(ZMQWebSocketBridge):
        """meshcat's bridge whose web server listens on ``web_host`` only."""

        def __init__(self, web_host: str) -> None:
            self.web_host = web_host
            super().__init__(host=LOOPBACK)  # ZeroMQ on loopback, found port from 6000 up
            self.web_url = f"http://{url_host(web_host)}:{self.fileserver_port}/static/"

        def make_app(self) -> Any:
            app = super().make_app()
            listen, address = app.listen, self.web_host

            def listen_on_host(port: int, **kwargs: Any) -> Any:
                return listen(port, address=address, **kwargs)

            app.listen = listen_on_host  # the bridge tries ports from 7000 up with it
            return app

    return BoundBridge


_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def die_with_parent(parent_pid: int, *, death_signal: bool, stdin_fd: int | None) -> None:
    """End this process when process ``parent_pid`` ends: at the end of file descriptor
    ``stdin_fd`` (a pipe only the parent writes to; read in a thread) and, with
    ``death_signal``, by the kernel's SIGTERM when the parent dies (Linux; elsewhere the pipe
    alone). Exits at once if the parent is already gone."""
    if death_signal:
        with contextlib.suppress(OSError, AttributeError):  # not Linux: the pipe still works
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before this process could watch it
        os._exit(0)
    if stdin_fd is not None:
        def watch() -> None:
            # the parent never writes: os.read returns b"" at the pipe's end (the raw file
            # descriptor, not sys.stdin: a daemon thread must hold no lock at shutdown)
            while os.read(stdin_fd, 65536):
                pass
            os._exit(0)

        threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the bridge until terminated; print ``zmq_url=...`` and ``web_url=...`` first."""
    parser = argparse.ArgumentParser(prog="python -m bracing.replay.server",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--host", default=LOOPBACK,
                        help="address the web server listens on (default 127.0.0.1)")
    parser.add_argument("--parent", type=int, metavar="PID",
                        help="exit when this process ends (its stdin, a pipe, reaches its end)")
    parser.add_argument("--death-signal", action="store_true",
                        help="with --parent: also take SIGTERM from the kernel when it dies")
    args = parser.parse_args(argv)
    if args.parent is not None:
        die_with_parent(args.parent, death_signal=args.death_signal, stdin_fd=sys.stdin.fileno())
    try:
        host = check_host(args.host, "--host")
    except InvalidParameter as exc:
        sys.stderr.write(f"bracing: error: {exc}\n")
        return 2
    try:  # an address of another machine fails here, not after 1000 ports
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
            probe.bind((host, 0))
    except OSError as exc:
        sys.stderr.write(f"bracing: error: --host: cannot listen on {host} "
                         f"({exc.strerror or exc})\n")
        return 2
    try:
        bridge = _bridge_class()(host)
    except Exception as exc:  # meshcat raises a bare Exception when no port can be bound
        sys.stderr.write(f"bracing: error: --host: cannot listen on {host} ({exc})\n")
        return 2
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    with contextlib.suppress(KeyboardInterrupt):
        bridge.run()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
