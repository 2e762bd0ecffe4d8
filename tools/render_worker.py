"""Dask side of ``volray render --scheduler``: each worker imports bpy once and renders many frames.

bpy must run on the main thread of its process (it crashes when driven from the thread a Dask task runs in), so
every Dask worker process starts one long-lived *frame server*, ``python -m tools.render_worker --serve``, a
child process that imports bpy and builds the scene once, then renders the frames it is sent over a pipe
(one JSON line per request and per reply). ``render_frame_task(job_json, frame)`` is the Dask task: it starts
the server on first use (or when the job changes) and returns the frame's ``FrameRecord`` as a dict; a failed
frame comes back with ``error`` set instead of raising, so ``--keep-going`` works across the cluster.
"""

from __future__ import annotations

import atexit
import json
import os
import socket
import subprocess
import sys
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

_lock = threading.Lock()
_server = None


class _FrameServer:
    def __init__(self, job_json: str):
        self.job_json = job_json
        self.proc = subprocess.Popen([sys.executable, "-m", "tools.render_worker", "--serve"], cwd=str(ROOT),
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
    from volray.addon import batch

    worker = f"{socket.gethostname()}:{os.getpid()}"
    with _lock:
        try:
            if _server is None or _server.job_json != job_json or _server.proc.poll() is not None:
                _close_server()
                _server = _FrameServer(job_json)
            record = _server.render(frame)
        except Exception as exc:  # noqa: BLE001  this frame's failure; the next task restarts the server
            _close_server()
            record = batch.FrameRecord(int(frame), error=f"{type(exc).__name__}: {exc}").as_dict()
    record["worker"] = worker
    return record


def serve():
    """The frame server's loop: first line the job, then one frame per line, replies on the original stdout."""
    replies = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # Blender prints to stdout; keep the reply channel clean
    from volray.addon import batch
    from tools.batch_render import BatchJob, FrameRenderer, frame_error_message

    renderer = None
    for line in sys.stdin:
        message = json.loads(line)
        if "job" in message:
            try:
                renderer = FrameRenderer(BatchJob.from_json(message["job"]))
                renderer.setup()
                reply = {"startup_seconds": renderer.startup_seconds}
            except Exception as exc:  # noqa: BLE001  sent to the client as the setup error
                reply = {"error": frame_error_message(exc)}
        else:
            frame = int(message["frame"])
            try:
                reply = renderer.render(frame).as_dict()
            except Exception as exc:  # noqa: BLE001  sent to the client as the frame's error
                reply = batch.FrameRecord(frame, error=frame_error_message(exc)).as_dict()
        replies.write(json.dumps(reply) + "\n")
    return 0


if __name__ == "__main__":
    if sys.argv[1:] == ["--serve"]:
        sys.exit(serve())
    print("usage: python -m tools.render_worker --serve   (started by Dask workers, not by hand)", file=sys.stderr)
    sys.exit(2)
