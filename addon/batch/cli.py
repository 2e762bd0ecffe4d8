"""``volray render VOLUME [options]``: batch-render a volume (or a time series) to EXR frames, no .blend needed.

One function, :func:`main`, for both routes: ``blender -c volray render ...`` (``command.py``, an installed
extension) and ``./volray render ...`` (``tools/render_cli.py``, a checkout). It runs in a bpy process with the
extension registered, and returns the exit status instead of exiting: 0 every frame written (or skipped with
--resume); 1 an input could not be read, a frame failed (also with --keep-going) or the Dask scheduler could not
be reached; 2 bad arguments; 130 / 143 stopped by SIGINT / SIGTERM (the frame in progress is not written).
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import time
from pathlib import Path

from .args import BatchUsageError, build_parser, parse_args
from .frames import shard_frames
from .job import InputError, early_termination_text, frame_error_message, plan_job, step_text
from .progress import CostSummary, FrameRecord, Progress

__all__ = ["PROG", "main", "run_dask", "run_local"]

PROG = "volray render"


class _StopFlag:
    """SIGINT / SIGTERM ask the run to stop at the next frame boundary (a frame is never half written)."""

    def __init__(self):
        self.signal = None

    def __call__(self, signum, _frame):
        self.signal = signum

    @property
    def requested(self) -> bool:
        return self.signal is not None

    @property
    def exit_status(self) -> int:
        return 128 + int(self.signal)


class _StopOnSignals:
    """Install the stop flag for SIGINT and SIGTERM while a run lasts, then put the previous handlers back.

    Put back because ``main`` may run inside a longer-lived process (Blender, a test). Off the main thread Python
    cannot install handlers: the run then stops only when killed, like any other process.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, flag: _StopFlag):
        self.flag = flag
        self.previous = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self.previous = {signum: signal.signal(signum, self.flag) for signum in self.SIGNALS}
        return self.flag

    def __exit__(self, *_exc):
        for signum, handler in self.previous.items():
            signal.signal(signum, handler)


def _say(prog: str, message: str):
    print(f"{prog}: {message}", file=sys.stderr, flush=True)


def _todo(job, args) -> tuple[list, int]:
    frames = list(job.frames)
    if args.shard is not None:
        frames = shard_frames(frames, *args.shard)
    skipped = 0
    if args.resume:
        def done(frame):
            return job.output(frame).is_file() and (not job.png or job.preview(frame).is_file())

        kept = [f for f in frames if not done(f)]
        skipped, frames = len(frames) - len(kept), kept
    return frames, skipped


def run_local(job, frames, args, stop, started) -> CostSummary:
    """Render ``frames`` of ``job`` in this process, one after the other; stops at a failure unless --keep-going."""
    from ..core.streaming import reporting
    from .frame_renderer import FrameAbandoned, FrameRenderer
    from .preparation_bar import PreparationBar

    summary = CostSummary(workers=1)
    renderer = FrameRenderer(job)
    renderer.setup()
    summary.startup_seconds = time.perf_counter() - started
    progress = Progress(len(frames))
    preparation = PreparationBar()
    run_start = time.perf_counter()
    for frame in frames:
        if stop.requested:
            break
        try:
            with reporting(preparation.update):  # a bar with ETA while a volume is prepared
                record = renderer.render(frame, abandon=lambda: stop.requested)
        except FrameAbandoned as exc:
            progress.note(str(exc))
            break
        except Exception as exc:  # noqa: BLE001  one frame failed: reported; --keep-going decides
            record = FrameRecord(frame, str(job.output(frame)), error=frame_error_message(exc))
            summary.add(record)
            progress.frame_failed(frame, record.error)
            if not args.keep_going:
                progress.note("stopping (use --keep-going to render the other frames)")
                break
            continue
        summary.add(record)
        progress.frame_done(record)
    summary.wall_seconds = time.perf_counter() - run_start + summary.startup_seconds
    return summary


def run_dask(job, frames, args, stop, started) -> CostSummary:
    """Send ``frames`` to the workers of the Dask scheduler ``args.scheduler`` (see ``dask_worker``)."""
    from distributed import Client, as_completed

    from . import dask_worker

    try:
        client = Client(args.scheduler, timeout="30s")
    except (OSError, TimeoutError) as exc:
        raise ConnectionError(f"cannot reach the Dask scheduler {args.scheduler}: {exc}") from None
    summary = CostSummary()
    try:
        summary.workers = len(client.scheduler_info().get("workers", {}))
        progress = Progress(len(frames))
        progress.note(f"sending {len(frames)} frames to {summary.workers} Dask worker(s) at {args.scheduler}")
        task = dask_worker.submittable_task()
        root = str(dask_worker.PACKAGE_ROOT)
        job_json = job.to_json()
        key = job.job_hash()
        futures = [client.submit(task, root, job_json, frame, key=f"volray-{key}-{frame}", pure=False)
                   for frame in frames]
        startups = {}
        for future in as_completed(futures):
            try:
                result = future.result()
            except Exception as exc:  # noqa: BLE001  the worker itself died: the frame failed
                frame = int(str(future.key).rsplit("-", 1)[1])
                result = FrameRecord(frame, str(job.output(frame)),
                                     error=f"Dask worker failed: {type(exc).__name__}: {exc}").as_dict()
            record = FrameRecord(**result)
            summary.add(record)
            if record.startup_seconds:
                startups[record.worker] = record.startup_seconds
            if record.error:
                progress.frame_failed(record.frame, f"{record.error} (worker {record.worker})")
                if not args.keep_going:
                    progress.note("stopping (use --keep-going to render the other frames)")
                    client.cancel(futures)
                    break
            else:
                progress.frame_done(record)
            if stop.requested:
                client.cancel(futures)
                break
        summary.startup_seconds = max(startups.values(), default=0.0)
    finally:
        client.close()
    summary.records.sort(key=lambda r: r.frame)
    summary.wall_seconds = time.perf_counter() - started
    return summary


def _check_dask(parser):
    """--scheduler needs ``distributed``, which is optional: say what to install (a usage error, exit 2)."""
    try:
        import distributed  # noqa: F401
    except ImportError as exc:
        parser.error(f"--scheduler needs Dask's distributed package, which this Python cannot import ({exc}): "
                     f"install it with {Path(sys.executable).name} -m pip install 'dask[distributed]' (this Python "
                     f"is {sys.executable}), or render without --scheduler")


def main(argv=None, prog: str = PROG, *, started: float | None = None) -> int:
    """Run one ``volray render`` command line in this bpy process (the extension registered) and return its status.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``render`` (``sys.argv[1:]`` when omitted).
    prog : str
        The command's name in the usage and messages.
    started : float, optional
        ``time.perf_counter()`` when the caller began (before importing bpy and registering the extension), so the
        reported start-up includes that; default: now.

    Returns
    -------
    int
        The exit status: 0, 1, 2, or 128 + the signal that stopped the run.
    """
    started = time.perf_counter() if started is None else started
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        return _run(argv, prog, started)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2), with its message already printed
        if exc.code is None or isinstance(exc.code, int):
            return exc.code or 0
        print(exc.code, file=sys.stderr)
        return 1


def _run(argv: list, prog: str, started: float) -> int:
    stats_path = None
    if "--stats" in argv:  # machine-readable summary for benchmarks: --stats FILE (kept out of --help's groups)
        i = argv.index("--stats")
        if i + 1 >= len(argv):
            build_parser(prog).error("--stats needs a file name")
        stats_path = Path(argv[i + 1])
        argv = argv[:i] + argv[i + 2:]
    args = parse_args(argv, prog)
    if args.scheduler:
        _check_dask(args.parser)
    with _StopOnSignals(_StopFlag()) as stop:
        try:
            job = plan_job(args)
        except BatchUsageError as exc:
            args.parser.error(str(exc))
        except InputError as exc:
            _say(prog, f"error: {exc}")
            return 1
        frames, skipped = _todo(job, args)
        shard = f", shard {args.shard[0]}/{args.shard[1]}" if args.shard else ""
        _say(prog, f"{len(frames)} of {len(job.frames)} frames to render ({skipped} exist{shard}): "
                   f"{job.width}x{job.height}, {job.mode}, {step_text(job)}, "
                   f"{early_termination_text(job)}, engine {job.engine}, "
                   f"{'half' if job.half else 'float'} EXR -> {job.out}")
        for note in job.notes:
            _say(prog, note)
        if not frames:
            _say(prog, "nothing to do")
            summary = CostSummary(skipped=skipped)
        else:
            try:
                runner = run_dask if args.scheduler else run_local
                summary = runner(job, frames, args, stop, started)
            except (InputError, ConnectionError, RuntimeError) as exc:
                _say(prog, f"error: {exc}")
                return 1
            summary.skipped = skipped
            for line in summary.lines():
                print(line, flush=True)
        if stats_path is not None:
            stats_path.write_text(json.dumps({"summary": summary.as_dict(),
                                              "frames": [r.as_dict() for r in summary.records]}, indent=1))
        failed = [r.frame for r in summary.records if r.error]
        if stop.requested:
            _say(prog, f"stopped by signal {stop.signal}; finished frames are complete, the frame in progress was "
                       "not written")
            return stop.exit_status
        if failed:
            _say(prog, f"error: {len(failed)} frame(s) failed: {', '.join(map(str, failed))}")
            return 1
        return 0
