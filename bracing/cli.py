"""The ``bracing`` command line: parsing, exit statuses, and the one-line error messages."""

# Developer note: no physics here. Each subcommand lives in ``bracing.commands.<name>`` and exposes
# ``register(subparsers)`` (adds its parser and sets ``func``) and ``run(args) -> int`` (the exit
# status). Modules are imported when the parser is built, so they must not import the simulator
# (pinocchio, numpy) at module level: ``bracing --version``, ``--help`` and ``bracing scenarios``
# stay fast.

from __future__ import annotations

import argparse
import enum
import importlib
import os
import shutil
import sys
from collections.abc import Sequence
from typing import NoReturn

from bracing.errors import BracingError, one_line, printable

#: subcommand name -> module implementing it (the order of the help's list)
COMMANDS = {
    "scenarios": "bracing.commands.scenarios",
    "robots": "bracing.commands.robots",
    "simulate": "bracing.commands.simulate",
    "replay": "bracing.commands.replay",
    "sweep": "bracing.commands.sweep",
    "optimize": "bracing.commands.optimize",
    "brace-map": "bracing.commands.brace_map",
    "pose": "bracing.commands.pose",
    "reproduce": "bracing.commands.reproduce",
}


class ExitStatus(enum.IntEnum):
    """The exit statuses of every ``bracing`` command."""

    OK = 0               #: success
    USER_ERROR = 2       #: bad input (flag, scenario field, file); nothing was written
    STOPPED_EARLY = 3    #: a run stopped before its end; its outputs are written
    INTERRUPTED = 130    #: Ctrl-C
    BROKEN_PIPE = 141    #: the reader of stdout closed it (128 + SIGPIPE, as ``cat`` exits)


#: the exit statuses as the help texts list them (tests/test_cli.py checks them against ExitStatus)
EXIT_STATUS_HELP = """\
exit status:
  0    success
  2    bad input (a flag, a scenario field, a file): one line "bracing: error: ..." on
       stderr, nothing written
  3    a run stopped early (a brace lifted off with lift_off = "stop", a Painlevé stop,
       the integration diverged): outputs written, stop_reason in summary.json, the reason
       on stderr as "bracing: run stopped early: ..."
  130  interrupted (Ctrl-C)
  141  stdout closed by its reader (bracing ... | head)"""

DESCRIPTION = """\
Simulate robot arms that brace an intermediate link (an elbow, a wrist) on a surface to save
energy and track better: a DC motor at every joint, the brace force and the hand's path
controlled together. Reproduces the paper "Merits concerning energy-consumption and
trajectory-tracking accuracy derived from elbow-bracing robot" on its 4-link arm, and runs the
same controller on any URDF arm."""

EPILOG = f"""\
{EXIT_STATUS_HELP}

where to start (in a checkout of the repository):
  make reproduce        every experiment of the paper -> results/report.md
  make test             the test suite
then:
  bracing scenarios                             the scenarios you can run
  bracing simulate fig4_braced --out out/braced timeseries.csv, summary.json [SI units]
  bracing reproduce --quick                     the paper's experiments, reduced settings
  bracing COMMAND --help                        the options of one command"""


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Raw description and epilog; the command list without argparse's ``{a,b,c}`` header line."""

    def __init__(self, prog: str) -> None:
        width = min(100, shutil.get_terminal_size().columns - 2)
        super().__init__(prog, max_help_position=24, width=width)

    def add_argument(self, action: argparse.Action) -> None:
        super().add_argument(action)
        # argparse measures the command names one indent short: reserve room for the longest
        self._action_max_length = max(self._action_max_length, 16)

    def _format_action(self, action: argparse.Action) -> str:
        text = super()._format_action(action)
        if isinstance(action, argparse._SubParsersAction):
            text = text.split("\n", 1)[1]   # drop the "COMMAND" line, keep one line per command
        return text


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2, no usage dump
        sys.stderr.write(f"bracing: error: {_message(message)}\n")
        raise SystemExit(ExitStatus.USER_ERROR)


def version() -> str:
    """The package version, read without importing the simulator (``bracing`` is lazy)."""
    import bracing

    return str(bracing.__version__)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="bracing", description=DESCRIPTION, epilog=EPILOG,
                     formatter_class=_Formatter)
    parser.add_argument("--version", action="version", version=f"bracing {version()}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser,
                                title="commands", metavar="COMMAND")
    for module in COMMANDS.values():
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name == module:  # a command not built yet
                continue
            raise
        mod.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``bracing ARGV``; returns the exit status (argparse errors raise ``SystemExit(2)``)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if hasattr(args, "engine"):   # decided once, so a fallback warns once per command
            from bracing.engines import resolve

            args.engine = resolve(args.engine)
        status = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, inside the handler below
        return status
    except BracingError as exc:
        sys.stderr.write(f"bracing: error: {_message(str(exc))}\n")
        return ExitStatus.USER_ERROR
    except KeyboardInterrupt:
        sys.stderr.write("bracing: interrupted\n")
        return ExitStatus.INTERRUPTED
    except BrokenPipeError:  # `bracing ... | head`: the reader left; end quietly like cat does
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # Python's flush at exit must not raise again
        return ExitStatus.BROKEN_PIPE




def _message(message: str) -> str:
    """A message as one line (a message that quotes a file or a library may hold newlines),
    with the characters a terminal would act on escaped (a scenario or file name may hold ESC
    sequences: they are shown, never run)."""
    return printable(one_line(message, limit=None)) or "(no message)"


if __name__ == "__main__":
    raise SystemExit(main())
