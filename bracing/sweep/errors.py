"""The sweep's errors: a sweep that cannot go on, and a sweep stopped by Ctrl-C."""

from __future__ import annotations

from pathlib import Path

from bracing.errors import BracingError


class SweepError(BracingError, RuntimeError):
    """A sweep cannot go on: its store is incompatible or locked, or its executor broke down."""


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a sweep; ``done`` of ``total`` points are saved in ``path``."""

    def __init__(self, done: int, total: int, path: Path) -> None:
        super().__init__(f"sweep interrupted: {done}/{total} points saved in {path}")
        self.done, self.total, self.path = done, total, path
