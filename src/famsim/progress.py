"""A small progress line for long work, on standard error: count, label, elapsed and ETA."""

from __future__ import annotations

import sys
import threading
import time
from typing import TextIO


class Progress:
    """``with Progress(total, "validating") as bar: ... bar.advance("pam-23mm-linear")``.

    On a terminal the line is redrawn in place; elsewhere (CI logs) each step is one line.
    """

    def __init__(self, total: int, label: str, stream: TextIO | None = None) -> None:
        self.total = total
        self.label = label
        self.stream = stream or sys.stderr
        self.done = 0
        self.start = time.perf_counter()
        self.interactive = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._lock = threading.Lock()  # runs may report from worker threads
        self._last_line = 0.0

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.interactive:
            self.stream.write("\n")
            self.stream.flush()

    def advance(self, what: str = "", count: int = 1) -> None:
        """Count ``count`` more units done; ``what`` names the latest."""
        with self._lock:
            self.done = min(self.total, self.done + count)
            now = time.perf_counter()
            # a log gets at most a line a second, and always the last one
            if not self.interactive and now - self._last_line < 1.0 and self.done < self.total:
                return
            self._last_line = now
            self._draw(what)

    def _draw(self, what: str) -> None:
        elapsed = time.perf_counter() - self.start
        remaining = elapsed / max(self.done, 1) * (self.total - self.done)
        width = 24
        filled = int(width * self.done / max(self.total, 1))
        bar = "#" * filled + "-" * (width - filled)
        line = (
            f"{self.label} [{bar}] {self.done}/{self.total} {what} ({elapsed:.1f} s, ETA {remaining:.1f} s)"
        )
        if self.interactive:
            self.stream.write("\r" + line.ljust(100))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()
