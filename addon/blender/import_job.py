"""A cancellable import: the import operator's modal timer steps it, Esc stops it (bpy glue, thin).

``ImportJob`` drives ``importer.import_volume_steps`` for one or more files: ``step(seconds)`` advances the
current file's preparation for about that long and says what is left; ``cancel()`` closes the running import
(which makes nothing before its last step) and removes the objects of the files already imported, so a
cancelled import leaves the scene as it was, like a failed one.
"""

from __future__ import annotations

import time

import bpy

from . import importer

__all__ = ["ImportJob", "remove_object"]


def remove_object(obj):
    """Delete an object made by an import, and its data when nothing else uses it."""
    data = obj.data
    bpy.data.objects.remove(obj)
    if isinstance(data, bpy.types.Mesh) and data.users == 0:
        bpy.data.meshes.remove(data)
    elif isinstance(data, bpy.types.Volume) and data.users == 0:
        bpy.data.volumes.remove(data)


class ImportJob:
    """The imports of ``paths`` (keyword arguments per path from ``kwargs_for(path)``), stepped from a timer.

    ``fraction`` and ``text`` describe the progress (for ``window_manager.progress_update`` and the status bar);
    ``results`` holds the ``ImportResult`` of every finished file.
    """

    def __init__(self, paths, collection, kwargs_for, clock=time.perf_counter):
        self.paths = list(paths)
        self.collection = collection
        self.kwargs_for = kwargs_for
        self.clock = clock
        self.results = []
        self.fraction = 0.0
        self.text = "VolRay: reading"
        self._steps = None

    @property
    def done(self) -> bool:
        return len(self.results) == len(self.paths)

    def step(self, seconds: float = 0.1) -> bool:
        """Advance for about ``seconds``; True once every file is imported. Read errors propagate, after the
        objects of the files already imported are removed."""
        end = self.clock() + seconds
        try:
            while not self.done:  # at least one slab per step, however slow
                self._advance()
                if self.clock() >= end:
                    break
        except BaseException:
            self.cancel()
            raise
        return self.done

    def _advance(self):
        index = len(self.results)
        path = self.paths[index]
        if self._steps is None:
            self._steps = importer.import_volume_steps(path, self.collection, **self.kwargs_for(path))
        try:
            done, total, text = next(self._steps)
        except StopIteration as finished:
            self._steps = None
            self.results.append(finished.value)
            self.fraction = len(self.results) / len(self.paths)
            return
        share = done / total if total else 1.0
        self.fraction = (index + share) / len(self.paths)
        self.text = f"VolRay: {text} {share:.0%} (file {index + 1} of {len(self.paths)}; Esc cancels)"

    def cancel(self):
        """Stop: the running import makes nothing, the finished ones are removed."""
        if self._steps is not None:
            self._steps.close()
            self._steps = None
        for result in self.results:
            remove_object(result.object)
        self.results.clear()
