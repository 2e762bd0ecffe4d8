"""Dask side of ``volray render --scheduler``: each worker imports bpy once and renders many frames.

bpy must run on the main thread of its process (it crashes when driven from the thread a Dask task runs in), so
every Dask worker process starts one long-lived *frame server*: a child process that imports bpy, registers the
extension and builds the scene once, then renders the frames it is sent over a pipe (one JSON line per request
and per reply). :func:`render_frame_task` is the Dask task: it starts the server on first use (or when the job
changes) and returns the frame's ``FrameRecord`` as a dict; a failed frame comes back with ``error`` set instead of
raising, so ``--keep-going`` works across the cluster.

The workers cannot import this package by name, so the client submits :func:`submittable_task`, which unpickles
as ``dask_entry.py`` loaded by its path (see there); the scheduler and the workers need the VolRay files at the
client's path. The frame server is ``python -P .../dask_entry.py --serve`` run by the worker's Python, which
therefore needs the ``bpy`` module: a checkout's virtual environment, or any Python with ``pip install bpy`` of
the client's Blender version. A Blender binary cannot be a Dask worker: its own Python has no bpy module (and
the bpy module has no ``blender`` binary to start instead).
"""

from __future__ import annotations

import atexit
import json
import operator
import os
import runpy
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from .progress import FrameRecord

__all__ = ["ENTRY", "PACKAGE_ROOT", "render_frame_task", "serve", "submittable_task"]

#: The file a worker reaches the package through (by path), and the package's folder.
ENTRY = Path(__file__).resolve().with_name("dask_entry.py")
PACKAGE_ROOT = Path(__file__).resolve().parents[2]
_PACKAGE = __name__.removesuffix(".addon.batch.dask_worker")

_lock = threading.Lock()
_server = None


# -- the client side: what is submitted --------------------------------------------------------------------------


class _RunPath:
    """Pickles as ``runpy.run_path(path)``: the file's names, the file run like an imported module."""

    def __init__(self, path: str):
        self.path = path

    def __reduce__(self):
        return runpy.run_path, (self.path,)


class _EntryTask:
    """The Dask task function, ``f(package_root, job_json, frame) -> dict``; pickles as ``dask_entry``'s
    ``task_entry`` looked up in that file run by path, so no import of this package by name is needed."""

    def __init__(self, entry: Path):
        self.entry = str(entry)

    def __reduce__(self):
        return operator.getitem, (_RunPath(self.entry), "task_entry")

    def __call__(self, package_root: str, job_json: str, frame: int) -> dict:
        return runpy.run_path(self.entry)["task_entry"](package_root, job_json, frame)


def submittable_task() -> _EntryTask:
    """What the client submits for each frame, with ``(str(PACKAGE_ROOT), job_json, frame)``."""
    return _EntryTask(ENTRY)


# -- the Dask task (in the worker process, no bpy) -------------------------------------------------------------------


class _FrameServer:
    def __init__(self, job_json: str):
        self.job_json = job_json
        # -P: the script's folder (addon/batch) must not go on sys.path, its modules would shadow others.
        self.proc = subprocess.Popen([sys.executable, "-P", str(ENTRY), "--serve"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1)
        reply = self._ask({"job": job_json})
        if "error" in reply:
            self.close()
            raise RuntimeError(reply["error"])
        self.startup_seconds = float(reply["startup_seconds"])
        self.frames_rendered = 0

    def _ask(self, message: dict) -> dict:
        self.proc.stdin.write(json.dumps(message) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            code = self.proc.wait()
            raise RuntimeError(f"the VolRay frame server exited (status {code}); see the worker's log")
        return json.loads(line)

    def render(self, frame: int) -> dict:
        record = self._ask({"frame": int(frame)})
        if self.frames_rendered == 0:
            record["startup_seconds"] = self.startup_seconds
        self.frames_rendered += 1
        return record

    def close(self):
        if self.proc.poll() is None:
            self.proc.stdin.close()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()


def _close_server():
    global _server
    if _server is not None:
        _server.close()
        _server = None


atexit.register(_close_server)


def render_frame_task(job_json: str, frame: int) -> dict:
    """Render one frame on this Dask worker (its frame server renders; bpy is imported once per worker)."""
    global _server
    worker = f"{socket.gethostname()}:{os.getpid()}"
    with _lock:
        try:
            if _server is None or _server.job_json != job_json or _server.proc.poll() is not None:
                _close_server()
                _server = _FrameServer(job_json)
            record = _server.render(frame)
        except Exception as exc:  # noqa: BLE001  this frame's failure; the next task restarts the server
            _close_server()
            record = FrameRecord(int(frame), error=f"{type(exc).__name__}: {exc}").as_dict()
    record["worker"] = worker
    return record


# -- the frame server (a child of the worker, with bpy) ---------------------------------------------------------------


def _register_extension():
    """Register this package in the frame server (the server is the command's caller); returns why not, or None."""
    try:
        import bpy  # noqa: F401
    except ImportError as exc:
        return (f"the VolRay frame server cannot import bpy in {sys.executable} ({exc}): Dask workers must run a "
                "Python that has the bpy module (a VolRay checkout's .venv, or pip install bpy of the client's "
                "Blender version); a Blender binary's own Python has none")
    try:
        sys.modules[_PACKAGE].register()
    except Exception as exc:  # noqa: BLE001  sent to the client as the setup error
        return f"the VolRay extension did not register in the frame server: {type(exc).__name__}: {exc}"
    return None


def serve() -> int:
    """The frame server's loop: first line the job, then one frame per line, replies on the original stdout."""
    started = time.perf_counter()  # the worker's start-up includes importing bpy and registering
    replies = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # Blender prints to stdout; keep the reply channel clean
    from .frame_renderer import FrameRenderer
    from .job import BatchJob, frame_error_message

    setup_error = _register_extension()
    renderer = None
    try:
        for line in sys.stdin:
            message = json.loads(line)
            if "job" in message:
                if setup_error:
                    reply = {"error": setup_error}
                else:
                    try:
                        renderer = FrameRenderer(BatchJob.from_json(message["job"]))
                        renderer.setup()
                        reply = {"startup_seconds": time.perf_counter() - started}
                    except Exception as exc:  # noqa: BLE001  sent to the client as the setup error
                        reply = {"error": frame_error_message(exc)}
            else:
                frame = int(message["frame"])
                try:
                    reply = renderer.render(frame).as_dict()
                except Exception as exc:  # noqa: BLE001  sent to the client as the frame's error
                    reply = FrameRecord(frame, error=frame_error_message(exc)).as_dict()
            replies.write(json.dumps(reply) + "\n")
    finally:
        if setup_error is None:
            sys.modules[_PACKAGE].unregister()
    return 0
