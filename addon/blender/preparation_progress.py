"""A volume's preparation shown by a render engine: ``update_progress`` and the status text (bpy glue, thin).

``with engine_progress(engine): ...`` routes every preparation inside (``core.streaming.reporting``) to the
engine: the progress bar of the render (or of the viewport's job), ``update_stats`` text naming the volume, and
Esc (``engine.test_break()``), which stops the pass between slabs; nothing is cached from a stopped pass.
"""

from __future__ import annotations

import contextlib

from ..core.streaming import PreparationCancelled, reporting

__all__ = ["engine_progress"]


@contextlib.contextmanager
def engine_progress(engine):
    def report(done, total, text):
        share = done / total if total else 1.0
        engine.update_progress(share)
        engine.update_stats("", f"VolRay: {text} {share:.0%}")
        if engine.test_break():
            raise PreparationCancelled(f"stopped (Esc) while {text}")

    with reporting(report):
        yield
