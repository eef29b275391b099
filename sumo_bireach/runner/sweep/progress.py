"""A progress bar on stderr for sweeps: done/total, rate, ETA, errors. No dependency.

On a terminal the bar redraws in place (at most ten times a second); elsewhere (a log file, CI)
it prints one line every 5% of the work or every 30 s, whichever comes first.
"""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO


def format_duration(seconds: float) -> str:
    """``3h05m``, ``4m10s``, ``12s``; ``--`` when unknown."""
    if math.isnan(seconds) or seconds < 0 or math.isinf(seconds):
        return "--"
    s = round(seconds)
    if s >= 3600:
        return f"{s // 3600}h{s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


class Progress:
    """Counts finished runs of a sweep; ``already`` runs were done before this session."""

    def __init__(self, total: int, already: int = 0, enabled: bool = True,
                 stream: TextIO | None = None, label: str = "sweep") -> None:
        self.total, self.already, self.label = total, already, label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled and total > already
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.done = 0  # in this session
        self.errors = 0
        self.t0 = time.monotonic()
        self._last_draw = 0.0
        self._last_line_done = 0
        self._width = 0
        if self.enabled:
            self._draw() if self.tty else self._line()

    @property
    def rate(self) -> float:
        """Finished runs per second in this session."""
        dt = time.monotonic() - self.t0
        return self.done / dt if dt > 0 else 0.0

    @property
    def eta_s(self) -> float:
        left = self.total - self.already - self.done
        r = self.rate
        return left / r if r > 0 else float("nan")

    def update(self, n: int = 1, error: bool = False) -> None:
        self.done += n
        self.errors += int(error)
        if not self.enabled:
            return
        now = time.monotonic()
        if self.tty:
            if now - self._last_draw >= 0.1 or self._finished():
                self._draw()
                self._last_draw = now
        else:
            step = max(1, (self.total - self.already) // 20)
            if (self.done - self._last_line_done >= step or now - self._last_draw >= 30.0
                    or self._finished()):
                self._line()

    def _finished(self) -> bool:
        return self.already + self.done >= self.total

    def _text(self) -> str:
        n = self.already + self.done
        pct = 100.0 * n / self.total if self.total else 100.0
        parts = [f"{n}/{self.total}", f"{pct:3.0f}%", f"{self.rate:.2f} runs/s",
                 f"ETA {format_duration(self.eta_s)}"]
        if self.errors:
            parts.append(f"{self.errors} errors")
        return "  ".join(parts)

    def _draw(self) -> None:
        n = self.already + self.done
        bar_w = 30
        fill = int(bar_w * n / self.total) if self.total else bar_w
        text = f"{self.label} [{'#' * fill}{'.' * (bar_w - fill)}] {self._text()}"
        pad = max(0, self._width - len(text))
        self._width = len(text)
        self.stream.write("\r" + text + " " * pad)
        self.stream.flush()

    def _line(self) -> None:
        self.stream.write(f"{self.label}: {self._text()}\n")
        self.stream.flush()
        self._last_line_done = self.done
        self._last_draw = time.monotonic()

    def close(self) -> None:
        if self.enabled and self.tty:
            self._draw()
            self.stream.write("\n")
            self.stream.flush()
        self.enabled = False
