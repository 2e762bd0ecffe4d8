"""The batch command's progress of a volume's preparation: a bar with ETA on a terminal, a line per tenth in logs
(pure: no bpy). ``core.streaming.reporting(bar.update)`` routes every preparation's progress here."""

from __future__ import annotations

import sys
import time

from .progress import format_duration

__all__ = ["PreparationBar"]


class PreparationBar:
    """``update(done, total, text)`` after each slab; the bar ends with a newline when ``done == total``.

    >>> import io
    >>> out = io.StringIO(); clock = iter([0.0, 1.0, 2.0]).__next__
    >>> bar = PreparationBar(out, is_tty=False, clock=clock)
    >>> for done in (0, 50, 100): bar.update(done, 100, "preparing ct")
    >>> print(out.getvalue().strip())
    preparing ct: 0% (0.00 s, ETA ?)
    preparing ct: 50% (1.00 s, ETA 1.00 s)
    preparing ct: 100% (2.00 s, ETA 0.00 s)
    """

    def __init__(self, stream=None, is_tty: bool | None = None, clock=None):
        self.stream = sys.stderr if stream is None else stream
        self.is_tty = self.stream.isatty() if is_tty is None else is_tty
        self.clock = clock or time.perf_counter
        self.start = None
        self.last_tenth = -1

    def update(self, done: int, total: int, text: str = "preparing"):
        now = self.clock()
        if self.start is None or done <= 0:
            self.start, self.last_tenth = now, -1
        elapsed = now - self.start
        fraction = done / total if total else 1.0
        eta = format_duration(elapsed / fraction * (1.0 - fraction)) if fraction > 0 else "?"
        if self.is_tty:
            filled = int(30 * fraction)
            self.stream.write(f"\r{text} [{'#' * filled}{'.' * (30 - filled)}] {fraction:4.0%} ETA {eta}   ")
            if done >= total:
                self.stream.write("\n")
                self.start = None
        else:
            tenth = int(fraction * 10)
            if tenth > self.last_tenth:
                self.last_tenth = tenth
                self.stream.write(f"{text}: {fraction:.0%} ({format_duration(elapsed)}, ETA {eta})\n")
            if done >= total:
                self.start = None
        self.stream.flush()
