"""What a run reports: a record per frame, the progress lines or bar, and the end-of-run cost (pure: no bpy).

Records are plain values (``as_dict`` is JSON), so a Dask worker's frame comes back to the client the same way a
local frame does.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field

import numpy as np

__all__ = ["CostSummary", "FrameRecord", "Progress", "format_duration"]


def format_duration(seconds: float) -> str:
    """``'0.42 s'``, ``'1:05'``, ``'2:03:04'``.

    >>> format_duration(0.4216), format_duration(65), format_duration(7384)
    ('0.42 s', '1:05', '2:03:04')
    """
    if seconds < 60:
        return f"{seconds:.2f} s"
    seconds = round(seconds)
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


@dataclass
class FrameRecord:
    """What rendering one frame cost: wall time of the render call, the ray casting alone, data and upload
    (``setup_seconds``: reading, LUT/table baking and GPU upload; near 0 when cached), and writing."""

    frame: int
    path: str = ""
    wall_seconds: float = 0.0
    render_seconds: float = 0.0
    raycast_seconds: float = 0.0
    setup_seconds: float = 0.0
    compile_seconds: float = 0.0
    write_seconds: float = 0.0
    samples: int = 0
    pixels: int = 0
    error: str = ""
    worker: str = ""
    startup_seconds: float = 0.0  # set on the first frame a worker renders: its one-time start-up
    notes: str = ""  # what the renderer changed (a step other than asked, rays cut short): printed with the frame

    def as_dict(self) -> dict:
        return dict(vars(self))


class Progress:
    """One line per frame for logs and pipes, or a bar with ETA on a terminal; ETA from the mean frame time.

    ``clock`` is injected (``time.perf_counter`` in use), so the lines are testable.

    >>> import io
    >>> out = io.StringIO(); clock = iter([0.0, 2.0, 4.0]).__next__
    >>> p = Progress(2, out, is_tty=False, clock=clock)
    >>> p.frame_done(FrameRecord(1, "f1.exr", wall_seconds=2.0, samples=4_000_000, raycast_seconds=1.0))
    >>> out.getvalue().strip()
    'frame 1 (1/2) 2.00 s, 4.0 M samples/s ray casting -> f1.exr; ETA 2.00 s'
    """

    def __init__(self, total: int, stream=None, is_tty: bool | None = None, clock=None):
        import time

        self.total = total
        self.stream = sys.stderr if stream is None else stream
        self.is_tty = self.stream.isatty() if is_tty is None else is_tty
        self.clock = clock or time.perf_counter
        self.start = self.clock()
        self.done = 0
        self.failed = 0

    def _eta(self) -> str:
        elapsed = self.clock() - self.start
        left = self.total - self.done - self.failed
        if self.done + self.failed == 0 or left <= 0:
            return "0.00 s" if left <= 0 else "?"
        return format_duration(elapsed / (self.done + self.failed) * left)

    def frame_done(self, record: FrameRecord):
        self.done += 1
        eta = self._eta()
        rate = record.samples / record.raycast_seconds / 1e6 if record.raycast_seconds > 0 else 0.0
        count = self.done + self.failed
        if self.is_tty:
            width = 30
            filled = int(width * count / max(self.total, 1))
            self.stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {count}/{self.total} frame "
                              f"{record.frame} {format_duration(record.wall_seconds)}  ETA {eta}   ")
            if record.notes:
                self.stream.write(f"\nframe {record.frame}: {record.notes}\n")
            if count == self.total:
                self.stream.write("\n")
        else:
            notes = f" [{record.notes}]" if record.notes else ""
            self.stream.write(f"frame {record.frame} ({count}/{self.total}) {format_duration(record.wall_seconds)}, "
                              f"{rate:.1f} M samples/s ray casting -> {record.path}{notes}; ETA {eta}\n")
        self.stream.flush()

    def frame_failed(self, frame: int, message: str):
        self.failed += 1
        prefix = "\n" if self.is_tty else ""
        self.stream.write(f"{prefix}frame {frame} FAILED ({self.done + self.failed}/{self.total}): {message}\n")
        self.stream.flush()

    def note(self, message: str):
        self.stream.write(("\n" if self.is_tty and self.done + self.failed else "") + message + "\n")
        self.stream.flush()


@dataclass
class CostSummary:
    """End-of-run cost: start-up (process, bpy, scene, first read) apart from per-frame render cost.

    ``first_frame_extra`` is the first frame's render call minus the median of the others: the one-time
    upload, shader compile and table baking that the per-frame figure should not include.

    >>> s = CostSummary(startup_seconds=1.5, wall_seconds=10.0, workers=1)
    >>> for i, w in enumerate([3.0, 1.0, 1.2]):
    ...     s.add(FrameRecord(i + 1, wall_seconds=w, render_seconds=w, raycast_seconds=0.5, samples=10**6))
    >>> s.median_render_seconds(), round(s.first_frame_extra(), 3)
    (1.1, 1.9)
    """

    startup_seconds: float = 0.0
    wall_seconds: float = 0.0
    workers: int = 1
    records: list = field(default_factory=list)
    skipped: int = 0

    def add(self, record: FrameRecord):
        self.records.append(record)

    @property
    def ok(self) -> list:
        return [r for r in self.records if not r.error]

    def median_render_seconds(self) -> float:
        ok = self.ok
        rest = [r.render_seconds for r in ok[1:]] or [r.render_seconds for r in ok]
        return float(np.median(rest)) if rest else 0.0

    def first_frame_extra(self) -> float:
        ok = self.ok
        if len(ok) < 2:
            return float("nan")
        return ok[0].render_seconds - self.median_render_seconds()

    def as_dict(self) -> dict:
        ok = self.ok
        frames = len(ok)
        samples = sum(r.samples for r in ok)
        raycast = sum(r.raycast_seconds for r in ok)
        return {
            "frames": frames,
            "failed": len(self.records) - frames,
            "skipped": self.skipped,
            "workers": self.workers,
            "wall_seconds": self.wall_seconds,
            "startup_seconds": self.startup_seconds,
            "frames_per_second": frames / self.wall_seconds if self.wall_seconds > 0 else 0.0,
            "seconds_per_frame_wall": self.wall_seconds / frames if frames else 0.0,
            "median_frame_seconds": float(np.median([r.wall_seconds for r in ok])) if ok else 0.0,
            "median_render_seconds": self.median_render_seconds(),
            "median_raycast_seconds": float(np.median([r.raycast_seconds for r in ok])) if ok else 0.0,
            "median_write_seconds": float(np.median([r.write_seconds for r in ok])) if ok else 0.0,
            "first_frame_extra_seconds": self.first_frame_extra(),
            "setup_seconds_total": sum(r.setup_seconds for r in ok),
            "compile_seconds_total": sum(r.compile_seconds for r in ok),
            "samples": samples,
            "samples_per_second_raycast": samples / raycast if raycast > 0 else 0.0,
            "samples_per_second_wall": samples / self.wall_seconds if self.wall_seconds > 0 else 0.0,
        }

    def lines(self) -> list[str]:
        d = self.as_dict()
        extra = d["first_frame_extra_seconds"]
        one_time = "n/a (one frame)" if math.isnan(extra) else format_duration(max(extra, 0.0))
        per_worker = " per worker" if d["workers"] > 1 else ""
        lines = [
            (f"{d['frames']} frames written, {d['failed']} failed, {d['skipped']} skipped (existing) "
             f"in {format_duration(d['wall_seconds'])} on {d['workers']} worker(s): "
             f"{d['frames_per_second']:.2f} frames/s, {format_duration(d['seconds_per_frame_wall'])} per frame "
             "(wall)"),
            (f"  start-up (Python, bpy, extension, scene, first read): {format_duration(d['startup_seconds'])}"
             f"{per_worker}"),
            (f"  per frame (median): render {format_duration(d['median_render_seconds'])} "
             f"(ray casting {format_duration(d['median_raycast_seconds'])}), "
             f"write {format_duration(d['median_write_seconds'])}"),
            (f"  one-time upload/compile (first frame minus median): {one_time}; data+upload+tables in all frames "
             f"{format_duration(d['setup_seconds_total'])}, shader compile "
             f"{format_duration(d['compile_seconds_total'])}"),
            (f"  {d['samples'] / 1e6:.1f} M samples: {d['samples_per_second_raycast'] / 1e6:.1f} M samples/s ray "
             f"casting, {d['samples_per_second_wall'] / 1e6:.1f} M samples/s overall"),
        ]
        return lines
