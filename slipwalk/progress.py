"""A small progress bar on stderr (no dependency), quiet when stderr is not a terminal."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["ProgressBar"]


class ProgressBar:
    """Prints ``label [#####.....] 42% 3.1 s / 7.4 s`` at most ``rate`` times a second.

    Args:
        total: The quantity at completion (for example simulated seconds).
        label: Text before the bar.
        unit: Unit of ``total`` shown after the counts.
        enabled: Show it; by default only when the stream is a terminal.
    """

    def __init__(
        self,
        total: float,
        label: str = "",
        unit: str = "s",
        *,
        enabled: bool | None = None,
        stream: TextIO | None = None,
        rate: float = 5.0,
    ) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.total = max(total, 1e-12)
        self.label = label
        self.unit = unit
        self._period = 1.0 / rate
        self._last = -float("inf")
        self._t0 = time.monotonic()

    def update(self, done: float, extra: str = "") -> None:
        """Redraw if the last draw is older than the refresh period."""
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < self._period:
            return
        self._last = now
        frac = min(max(done / self.total, 0.0), 1.0)
        width = 30
        bar = "#" * int(frac * width) + "." * (width - int(frac * width))
        elapsed = now - self._t0
        text = (
            f"\r{self.label} [{bar}] {100 * frac:3.0f}% {done:.1f}/{self.total:.1f} "
            f"{self.unit} ({elapsed:.0f} s) {extra}"
        )
        self.stream.write(text.ljust(100)[:120])
        self.stream.flush()

    def close(self) -> None:
        """End the line."""
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
