"""The project's error types. Every message is one line that names the field and what is allowed."""

from __future__ import annotations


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


class SingularBrace(BracingError, ValueError):
    """The brace constraint is singular (no joint moves the brace point along its normal)."""


class OutputRefused(InvalidParameter):
    """An output path a command may not write: a file or folder that `bracing` did not write, a
    device, a FIFO, a path under a file, or a place where no file can be made (see
    :mod:`bracing.outputs`). Nothing was written."""
