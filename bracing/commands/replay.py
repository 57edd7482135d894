"""The ``bracing replay`` command: a run (or two side by side) in meshcat, as an offline HTML
page or in a live viewer."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bracing.commands.args import (
    ROBOT_FLAGS,
    add_robot_flags,
    given_robot_flags,
    scenario_overrides,
)
from bracing.commands.simulate import add_engine_flag, limit_warnings, warn
from bracing.errors import InvalidParameter

if TYPE_CHECKING:  # bracing.replay pulls in meshcat and pinocchio: import it only to run
    from bracing.replay import ReplayRun

#: ``--twin`` given without DIR
AUTO_TWIN = "\0auto"
_SIMULATOR_MODULES = {"bracing.scenario", "bracing.simulation", "bracing.io"}


DESCRIPTION = """\
Replay a run in 3-D: the arm, its brace surfaces and forces, the target circle and the hand's
path, animated over time.

SOURCE is an output folder written by "bracing simulate SCENARIO --out DIR", or a scenario (a
name in scenarios/ or a file), which is simulated first. --twin adds a second run beside the
first: without DIR the scenario's free twin (the same scenario with mode=free, also simulated),
with DIR that output folder. --html writes one self-contained page that opens from disk without
a server or network; --serve starts a live viewer and prints its address; it listens on this
machine only (127.0.0.1) unless --host names another address. Ctrl-C stops it (exit status
130; SIGTERM 143, SIGHUP 129), and its server never outlives this command, even if it is
killed.
"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "replay", help="replay a run in meshcat (self-contained HTML or a live viewer)",
        description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", metavar="SOURCE",
                   help="output folder of 'bracing simulate', or a scenario name or file")
    p.add_argument("--html", metavar="FILE", type=Path,
                   help="write a self-contained HTML replay (opens from file://, no server); "
                        "a new or empty file, or a page bracing wrote")
    p.add_argument("--serve", action="store_true",
                   help="serve a live meshcat viewer and print its URL; Ctrl-C stops")
    p.add_argument("--host", default=None, metavar="ADDRESS",
                   help="address the live viewer listens on (default 127.0.0.1: this machine "
                        "only; 0.0.0.0 shares it with every network this machine is on)")
    p.add_argument("--twin", metavar="DIR", nargs="?", const=AUTO_TWIN, default=None,
                   help="replay a second run side by side: without DIR the free twin of a "
                        "scenario SOURCE (mode=free); with DIR that output folder")
    p.add_argument("--fps", type=float, default=30.0, help="replay frame rate [1/s] (default 30)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario override, repeatable (scenario SOURCE only)")
    add_robot_flags(p, "scenario SOURCE only")
    add_engine_flag(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from bracing import outputs, replay
    from bracing.replay.server import LOOPBACK, check_host

    if args.html is None and not args.serve:
        raise replay.ReplayError("replay: nothing to do; give --html FILE, --serve, or both")
    if not args.fps > 0:
        raise InvalidParameter(f"--fps: must be > 0 frames per second, got {args.fps}")
    host = LOOPBACK if args.host is None else check_host(args.host, "--host")
    if args.host is not None and not args.serve:
        raise InvalidParameter("--host: applies to the live viewer; give --serve too")
    if args.html is not None:   # before anything is simulated
        outputs.check_file(args.html, outputs.HTML, "--html")
    runs = load_runs(args.source, args.twin, args.overrides, args)
    if args.html is not None:
        path = replay.write_html(runs, args.html, args.fps, flag="--html")
        print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB, "
              f"{' | '.join(r.label for r in runs)})")
    if args.serve:
        return _serve_until_interrupted(runs, args.fps, host)
    return 0


def load_runs(source: str, twin: str | None = None, overrides: Sequence[str] = (),
              robot_flags: argparse.Namespace | None = None) -> list[ReplayRun]:
    """The runs that ``bracing replay`` shows: SOURCE, and its twin if asked for.

    Args:
        source: an output folder, or a scenario name or file (simulated).
        twin: None, :data:`AUTO_TWIN` (the scenario's free twin) or an output folder.
        overrides: ``KEY=VALUE`` scenario overrides (scenario SOURCE only).
        robot_flags: parsed ``--robot/--brace/--hand`` (attributes ``robot``, ``brace``,
            ``hand``; scenario SOURCE only), as ``bracing simulate`` takes them.
    """
    from bracing.replay import ReplayError, ReplayRun

    flags = given_robot_flags(robot_flags) if robot_flags is not None else []
    engine = getattr(robot_flags, "engine", None)
    folder = Path(source).expanduser()
    if folder.is_dir():
        if overrides:
            raise ReplayError("replay: --set applies to a scenario SOURCE, not to an output folder")
        if flags:
            raise ReplayError(f"replay: {'/'.join(flags)} apply to a scenario SOURCE, not to an "
                              "output folder (its run already has a robot)")
        if twin == AUTO_TWIN:
            raise ReplayError("replay: --twin needs DIR (the twin's output folder) when SOURCE "
                              "is an output folder")
        runs = [ReplayRun.from_output_dir(folder)]
    else:
        overrides = [*_robot_overrides(source, robot_flags), *overrides]
        runs = [_simulated(source, overrides, engine)]
        if twin == AUTO_TWIN:
            twin_mode = "braced" if runs[0].mode == "free" else "free"
            runs.append(_simulated(source, [*overrides, f"mode={twin_mode}"], engine))
    if twin is not None and twin != AUTO_TWIN:
        twin_dir = Path(twin).expanduser()
        if not twin_dir.is_dir():
            raise ReplayError(f"replay: --twin '{twin}' is not an output folder")
        runs.append(ReplayRun.from_output_dir(twin_dir))
    return runs


def _robot_overrides(spec: str, robot_flags: argparse.Namespace | None) -> list[str]:
    """``--robot/--brace/--hand/--payload-frame`` as ``--set`` overrides, exactly as every
    command reads them (:func:`bracing.commands.args.scenario_overrides`)."""
    if robot_flags is None:
        return []
    return list(scenario_overrides(argparse.Namespace(
        **{n: getattr(robot_flags, n, None) for n in ROBOT_FLAGS}), spec))


def _simulated(spec: str, overrides: list[str], engine: str | None = None) -> ReplayRun:
    """Simulate a scenario into a temporary output folder and read it back."""
    from bracing.replay import ReplayError, ReplayRun

    try:
        from bracing.io import write_run
        from bracing.scenario import load_scenario
        from bracing.simulation import Simulation
    except ImportError as exc:
        if exc.name not in _SIMULATOR_MODULES:
            raise
        raise ReplayError(f"replay: SOURCE '{spec}' is not an output folder, and scenarios cannot "
                          f"be simulated here yet ({exc.name} is missing)") from None
    scenario = load_scenario(spec, overrides or None)  # its errors name the scenario names
    sim = Simulation(scenario)
    warn(sim.warnings)
    result = sim.run(engine=engine)
    limit_warnings(result)
    with tempfile.TemporaryDirectory(prefix="bracing-replay-") as tmp:
        write_run(result, tmp)
        return ReplayRun.from_output_dir(tmp)


class _Stopped(KeyboardInterrupt):
    """SIGTERM or SIGHUP while serving (Ctrl-C raises a plain KeyboardInterrupt)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


#: the signals that stop the live viewer besides Ctrl-C; it then exits with 128 + the signal
_STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


def _serve_until_interrupted(runs: Sequence[ReplayRun], fps: float, host: str) -> int:
    """Serve the runs live on ``host`` until Ctrl-C, SIGTERM or SIGHUP, then stop the server.

    Returns:
        The exit status, 128 + the signal: 130 (Ctrl-C), 143 (SIGTERM), 129 (SIGHUP). However
        this process ends (kill -9 included), the server ends with it
        (:func:`bracing.replay.start_server`).
    """
    from bracing import replay
    from bracing.replay.live import share_warning

    def stop(signum: int, frame: Any) -> None:
        raise _Stopped(signum)

    previous = {s: signal.signal(s, stop) for s in _STOP_SIGNALS}
    vis = None
    try:
        vis = replay.start_server(host)
        replay.serve(runs, fps, vis=vis)
        warning = share_warning(host, vis.url())
        if warning:
            sys.stderr.write(warning + "\n")
        print(f"meshcat: {vis.url()}  (Ctrl-C to stop)", flush=True)
        while True:
            time.sleep(3600)
    except KeyboardInterrupt as exc:
        signum = exc.signum if isinstance(exc, _Stopped) else signal.SIGINT
        with contextlib.suppress(OSError):  # after SIGHUP the terminal may be gone
            print("meshcat: stopped", flush=True)
        return 128 + int(signum)
    finally:
        if vis is not None:
            replay.stop_server(vis)
        for s, handler in previous.items():
            signal.signal(s, handler)
