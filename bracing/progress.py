"""A one-line progress display on stderr (simulated time, wall time, time left)."""

from __future__ import annotations

import sys
import time
from typing import TextIO

from bracing.errors import printable


class ProgressLine:
    """Progress of one run over ``total`` units (simulated seconds), redrawn at most 10×/s."""

    def __init__(self, label: str, total: float, stream: TextIO | None = None) -> None:
        self.label, self.total = printable(label), float(total)
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self._last = 0.0
        self.enabled = self.stream.isatty() if hasattr(self.stream, "isatty") else False

    def update(self, done: float) -> None:
        now = time.perf_counter()
        if not self.enabled or (now - self._last < 0.1 and done < self.total):
            return
        self._last = now
        frac = min(1.0, done / self.total) if self.total else 1.0
        el = now - self.t0
        left = el / frac - el if frac > 0 else float("nan")
        bar = "#" * int(30 * frac)
        self.stream.write(f"\r{self.label}: [{bar:<30s}] {done:6.2f}/{self.total:g} s  "
                          f"{el:5.1f} s elapsed, {left:5.1f} s left")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
