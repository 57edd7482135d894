"""The project's error types. Every message is one line that names the field and what is allowed."""

from __future__ import annotations

import unicodedata

#: Unicode categories a terminal may act on instead of showing: controls (C0, DEL, C1: ESC
#: sequences, BEL, backspace, carriage return), format characters (bidirectional overrides,
#: zero-width marks) and the line and paragraph separators
_UNPRINTABLE = frozenset({"Cc", "Cf", "Zl", "Zp"})


def printable(text: str) -> str:
    """``text`` with every character a terminal could act on (an ESC sequence in a scenario
    name, a carriage return, a bidirectional override) written as its escape, as ``repr`` does:
    ``\\x1b``, ``\\r``, ``\\u202e``. Everything else, non-ASCII letters included, is kept."""
    if text.isprintable():
        return text
    out = []
    for ch in text:
        if unicodedata.category(ch) in _UNPRINTABLE:
            code = ord(ch)
            out.append({"\n": "\\n", "\r": "\\r", "\t": "\\t"}.get(ch) or (
                f"\\x{code:02x}" if code < 0x100 else
                f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}"))
        else:
            out.append(ch)
    return "".join(out)


class BracingError(Exception):
    """Base of every error `bracing` raises on purpose (the CLI prints it without traceback)."""


class InvalidParameter(BracingError, ValueError):
    """A numeric or structural parameter is out of its allowed range."""


class InvalidFrame(BracingError, KeyError):
    """A frame or link name does not exist in the robot; the message lists those that do."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class InvalidURDF(BracingError, ValueError):
    """The robot description does not parse or describes a physically impossible body."""


class ScenarioError(BracingError, ValueError):
    """A scenario file or a ``--set`` override is malformed (unknown key, wrong type, NaN, ...)."""


class UnreachableError(BracingError, ValueError):
    """No joint configuration places the hand and the brace points where the scenario asks."""


class IKBudgetExceeded(UnreachableError):
    """The inverse kinematics used up its work bound without finding the initial pose (an arm
    with many joints); the message says what was tried and how to give ``initial_q_rad``."""


class SingularBrace(BracingError, ValueError):
    """The brace constraint is singular (no joint moves the brace point along its normal)."""


class OutputRefused(InvalidParameter):
    """An output path a command may not write: a file or folder that `bracing` did not write, a
    device, a FIFO, a path under a file, or a place where no file can be made (see
    :mod:`bracing.outputs`). Nothing was written."""


class BracingWarning(UserWarning):
    """What a run accepts but does not use (an ``initial_m`` that ``initial_q_rad`` overrules):
    :func:`bracing.simulate` warns with it; the commands print it as one line."""


#: longest reason a sweep row or an optimiser's history keeps [characters]
REASON_LIMIT = 500


def one_line(text: object, limit: int | None = REASON_LIMIT) -> str:
    """``text`` as one line: every run of whitespace (newlines included: a message may quote a
    file or a library) one space, cut to ``limit`` characters with "..." (None: not cut)."""
    line = " ".join(str(text).split())
    return line if limit is None or len(line) <= limit else line[: limit - 3] + "..."
