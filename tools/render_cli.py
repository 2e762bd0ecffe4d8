"""``./volray render VOLUME [options]``: batch-render a volume (or a time series) to EXR frames, no .blend needed.

Run ``./volray render --help`` for every option. Exit status: 0 every frame written (or skipped with --resume);
1 an input could not be read, a frame failed (also with --keep-going) or the Dask scheduler could not be reached;
2 bad arguments; 130 / 143 stopped by SIGINT / SIGTERM (the frame in progress is not written).
"""

from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from volray.addon import batch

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


def _say(message: str):
    print(f"{PROG}: {message}", file=sys.stderr, flush=True)


def _todo(job, args) -> tuple[list, int]:
    frames = list(job.frames)
    if args.shard is not None:
        frames = batch.shard_frames(frames, *args.shard)
    skipped = 0
    if args.resume:
        def done(frame):
            return job.output(frame).is_file() and (not job.png or job.preview(frame).is_file())

        kept = [f for f in frames if not done(f)]
        skipped, frames = len(frames) - len(kept), kept
    return frames, skipped


def run_local(job, frames, args, stop, started) -> batch.CostSummary:
    from tools.batch_render import FrameAbandoned, FrameRenderer, frame_error_message

    summary = batch.CostSummary(workers=1)
    renderer = FrameRenderer(job)
    renderer.setup()
    summary.startup_seconds = time.perf_counter() - started
    progress = batch.Progress(len(frames))
    run_start = time.perf_counter()
    for frame in frames:
        if stop.requested:
            break
        try:
            record = renderer.render(frame, abandon=lambda: stop.requested)
        except FrameAbandoned as exc:
            progress.note(str(exc))
            break
        except Exception as exc:  # noqa: BLE001  one frame failed: reported; --keep-going decides
            record = batch.FrameRecord(frame, str(job.output(frame)), error=frame_error_message(exc))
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


def run_dask(job, frames, args, stop, started) -> batch.CostSummary:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise RuntimeError("--scheduler needs dask.distributed: pip install 'dask[distributed]'") from None
    from tools.render_worker import render_frame_task

    try:
        client = Client(args.scheduler, timeout="30s")
    except (OSError, TimeoutError) as exc:
        raise ConnectionError(f"cannot reach the Dask scheduler {args.scheduler}: {exc}") from None
    summary = batch.CostSummary()
    try:
        summary.workers = len(client.scheduler_info().get("workers", {}))
        progress = batch.Progress(len(frames))
        progress.note(f"sending {len(frames)} frames to {summary.workers} Dask worker(s) at {args.scheduler}")
        job_json = job.to_json()
        key = job.job_hash()
        futures = [client.submit(render_frame_task, job_json, frame, key=f"volray-{key}-{frame}", pure=False)
                   for frame in frames]
        startups = {}
        for future in as_completed(futures):
            try:
                result = future.result()
            except Exception as exc:  # noqa: BLE001  the worker itself died: the frame failed
                frame = int(str(future.key).rsplit("-", 1)[1])
                result = batch.FrameRecord(frame, str(job.output(frame)),
                                           error=f"Dask worker failed: {type(exc).__name__}: {exc}").as_dict()
            record = batch.FrameRecord(**result)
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


def main(argv=None) -> int:
    started = time.perf_counter()
    argv = sys.argv[1:] if argv is None else argv
    stats_path = None
    if "--stats" in argv:  # machine-readable summary for benchmarks: --stats FILE (kept out of --help's groups)
        i = argv.index("--stats")
        if i + 1 >= len(argv):
            batch.build_parser(PROG).error("--stats needs a file name")
        stats_path = Path(argv[i + 1])
        argv = argv[:i] + argv[i + 2:]
    args = batch.parse_args(argv, PROG)
    stop = _StopFlag()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    from tools.batch_render import InputError, plan_job

    try:
        job = plan_job(args)
    except batch.BatchUsageError as exc:
        args.parser.error(str(exc))
    except InputError as exc:
        _say(f"error: {exc}")
        return 1
    frames, skipped = _todo(job, args)
    shard = f", shard {args.shard[0]}/{args.shard[1]}" if args.shard else ""
    _say(f"{len(frames)} of {len(job.frames)} frames to render ({skipped} exist{shard}): {job.width}x{job.height}, "
         f"{job.mode}, step {job.step:g} voxel, engine {job.engine}, {'half' if job.half else 'float'} EXR -> "
         f"{job.out}")
    if not frames:
        _say("nothing to do")
        summary = batch.CostSummary(skipped=skipped)
    else:
        try:
            runner = run_dask if args.scheduler else run_local
            summary = runner(job, frames, args, stop, started)
        except InputError as exc:
            _say(f"error: {exc}")
            return 1
        except (ConnectionError, RuntimeError) as exc:
            _say(f"error: {exc}")
            return 1
        summary.skipped = skipped
        for line in summary.lines():
            print(line, flush=True)
    if stats_path is not None:
        stats_path.write_text(json.dumps({"summary": summary.as_dict(),
                                          "frames": [r.as_dict() for r in summary.records]}, indent=1))
    failed = [r.frame for r in summary.records if r.error]
    if stop.requested:
        _say(f"stopped by signal {stop.signal}; finished frames are complete, the frame in progress was not written")
        return stop.exit_status
    if failed:
        _say(f"error: {len(failed)} frame(s) failed: {', '.join(map(str, failed))}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
