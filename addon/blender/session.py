"""The process state of the registered extension, in one object, and every handler it adds to Blender.

One ``Session`` per loaded extension, reached through :func:`current`. Registering opens it (adds its
``load_pre`` and ``exit_pre`` handlers), unregistering closes it (removes every handler added through it,
in reverse order, and frees every cached resource), so a register/unregister cycle leaves Blender as it
found it. What it holds:

* ``resources``: the ``ResourceCache`` of GPU textures and tables, with its ``DataCache`` of arrays;
* ``frames``: the ``FrameCache`` of what drawing re-uses from frame to frame (render targets, uniform blocks),
  one for the main thread (viewport, background renders) and one for a render job's thread (F12 in the UI),
  which may draw while the viewport does (see :meth:`Session.frame_cache`);
* ``last_render``: statistics, errors and (with ``capture_passes``) the passes of the last final render;
* ``scene_warnings``: the warnings of the last scene drawn (a volume drawn downsampled ...);
* ``tf_evaluations``: the TF node trees' evaluation cache and counters;
* ``histograms``: histograms of volume files, computed by operators and shown by panels;
* ``pictures``: the preview icons of the sidebar's histogram picture;
* ``handlers``: the ``bpy.app.handlers`` entries, draw handlers and command-line commands VolRay added;
* ``changes``: what the depsgraph updates changed (data, TF, settings, camera, ...) and a revision number the
  viewport's refinement restarts on;
* ``refinements``: the progressive-refinement state of each viewport region (``core.progressive``);
* ``meshes``: the mesh pass's batches and targets (``render.mesh_pass.MeshCache``), per thread as ``frames``
  (:meth:`Session.mesh_cache`), and ``mesh_frames``, the triangles read from each mesh object, by object and
  revision.

Other modules import this one and never the other way round: it is the bottom of the blender layer.
"""

from __future__ import annotations

import atexit
from dataclasses import dataclass, field

import bpy

from ..core.progressive import Refinement
from ..render.mesh_pass import MeshCache
from ..render.raycast import FrameCache
from ..render.resource_cache import ResourceCache

__all__ = ["Session", "LastRender", "TreeEvaluations", "HistogramPictures", "Handlers", "ChangeLog", "current"]


class ChangeLog:
    """What depsgraph updates changed, by kind, and a revision that grows with every relevant update.

    Kinds: ``data`` (a VolRay object's source or read options, a mesh's geometry), ``transform`` (an object
    moved), ``tf`` (a transfer-function node tree), ``settings`` (scene or object VolRay settings), ``camera``,
    ``material``, ``other``.
    """

    def __init__(self):
        self.revision = 0
        self.counts: dict = {}

    def record(self, kind: str) -> None:
        self.revision += 1
        self.counts[kind] = self.counts.get(kind, 0) + 1

    def clear(self) -> None:
        self.counts.clear()


@dataclass
class LastRender:
    """What the last final render in this process left (read by the demo, the batch renderer and tests).

    ``bpy.ops.render.render()`` returns FINISHED even when an engine reports an error, hence ``errors``.
    ``passes`` ('color' [H, W, 4], 'depth' [H, W] Blender Z, 'samples' [H, W]; row 0 at the bottom) is
    filled only while the session's ``capture_passes`` is on.
    """

    stats: dict = field(default_factory=dict)
    errors: list = field(default_factory=list)
    passes: dict = field(default_factory=dict)

    def clear(self):
        self.stats.clear()
        self.errors.clear()
        self.passes.clear()


@dataclass
class TreeEvaluations:
    """Evaluation results of the TF node trees, keyed by a tree's ``session_uid`` (valid while a file is open).

    ``stats`` counts evaluations, cache hits and validations for tests and benchmarks; they run for the
    whole process, like a profiler's counters, and are not reset with the results.
    """

    results: dict = field(default_factory=dict)  # session_uid -> (signature, tf or None, TreeError or None)
    last_valid: dict = field(default_factory=dict)  # session_uid -> last TransferFunction that evaluated
    validating: set = field(default_factory=set)  # session_uids being validated (update callbacks re-enter)
    stats: dict = field(default_factory=lambda: {"evaluations": 0, "cache_hits": 0, "validations": 0})

    def clear(self):
        self.results.clear()
        self.last_valid.clear()
        self.validating.clear()


@dataclass
class HistogramPictures:
    """The sidebar's histogram pictures: a ``bpy.utils.previews`` collection and what each picture shows."""

    keys: dict = field(default_factory=dict)  # preview name -> (histogram id, TF hash, log scale)
    stats: dict = field(default_factory=lambda: {"histogram_images": 0})
    _collection: object = None

    def collection(self):
        """The preview collection, made on first use (a panel's draw), removed by :meth:`clear`."""
        if self._collection is None:
            from bpy.utils import previews

            self._collection = previews.new()
        return self._collection

    def clear(self):
        if self._collection is not None:
            from bpy.utils import previews

            previews.remove(self._collection)
            self._collection = None
        self.keys.clear()


class Handlers:
    """Every callback VolRay adds to Blender, so that closing the session removes exactly those.

    App handlers (``bpy.app.handlers.<event>``) are added once each, marked persistent (they must
    survive file loads); draw handlers and command-line commands keep the handle Blender returns.
    """

    def __init__(self):
        self._app: list = []  # (event, fn), in the order added
        self._draw: list = []  # (fn, space type, handle, region type)
        self._cli: list = []  # (identifier, handle)

    def add(self, event: str, fn) -> None:
        """``fn`` in ``bpy.app.handlers.<event>``, once, persistent."""
        handlers = getattr(bpy.app.handlers, event, None)
        if handlers is None:  # an event this Blender lacks: nothing to add, nothing to remove later
            return
        fn = bpy.app.handlers.persistent(fn)
        if fn not in handlers:
            handlers.append(fn)
        if (event, fn) not in self._app:
            self._app.append((event, fn))

    def remove(self, event: str, fn) -> None:
        handlers = getattr(bpy.app.handlers, event, ())
        if fn in handlers:
            handlers.remove(fn)
        if (event, fn) in self._app:
            self._app.remove((event, fn))

    def add_draw(self, space, fn, args=(), region_type: str = "WINDOW", draw_type: str = "POST_VIEW") -> None:
        """``fn`` as a draw handler of a space type (``bpy.types.SpaceView3D`` ...), once."""
        if any(entry[0] is fn for entry in self._draw):
            return
        handle = space.draw_handler_add(fn, args, region_type, draw_type)
        self._draw.append((fn, space, handle, region_type))

    def remove_draw(self, fn) -> None:
        for entry in [e for e in self._draw if e[0] is fn]:
            _fn, space, handle, region_type = entry
            space.draw_handler_remove(handle, region_type)
            self._draw.remove(entry)

    def add_cli_command(self, identifier: str, execute) -> None:
        """A ``blender -c IDENTIFIER`` command (``bpy.utils.register_cli_command``), added once."""
        if any(entry[0] == identifier for entry in self._cli):
            return
        self._cli.append((identifier, bpy.utils.register_cli_command(identifier, execute)))

    def remove_cli_command(self, identifier: str) -> None:
        for entry in [e for e in self._cli if e[0] == identifier]:
            bpy.utils.unregister_cli_command(entry[1])
            self._cli.remove(entry)

    def remove_all(self) -> None:
        """Remove what is left, newest first (the reverse of registration)."""
        for identifier, _handle in reversed(list(self._cli)):
            self.remove_cli_command(identifier)
        for fn, *_rest in reversed(list(self._draw)):
            self.remove_draw(fn)
        for event, fn in reversed(list(self._app)):
            self.remove(event, fn)

    def counts(self) -> dict:
        return {"app": len(self._app), "draw": len(self._draw), "cli": len(self._cli)}


class Session:
    """VolRay's state in this process; see the module docstring for what each attribute holds."""

    def __init__(self):
        self.resources = ResourceCache()
        self.frames = {"main": FrameCache(), "job": FrameCache()}
        self.last_render = LastRender()
        #: Batch rendering sets this to get the last frame's passes as arrays in ``last_render.passes``.
        self.capture_passes = False
        self.scene_warnings: list = []
        self.tf_evaluations = TreeEvaluations()
        self.histograms: dict = {}  # (absolute path, read options JSON) -> windowing.Histogram
        self.pictures = HistogramPictures()
        self.handlers = Handlers()
        self.changes = ChangeLog()
        self.refinements: dict = {}
        self.meshes = {"main": MeshCache(), "job": MeshCache()}
        self.mesh_frames: dict = {}
        self.is_open = False
        self._on_exit_pre = _exit_handler(self)

    def open(self) -> None:
        """Start the session (register): the handlers that free a file's state when another is loaded
        or Blender exits."""
        self.handlers.add("load_pre", _on_load_pre)
        if hasattr(bpy.app.handlers, "exit_pre"):
            self.handlers.add("exit_pre", self._on_exit_pre)
        else:
            # Blender 5.0 has no exit_pre: without this, the GPU objects held here are freed by the last
            # garbage collection of interpreter exit, after the GPU module is gone, and the process ends in a
            # segmentation fault (seen in every background render). atexit runs before that teardown.
            atexit.unregister(self._on_exit_pre)  # once, however often the session is opened
            atexit.register(self._on_exit_pre)
        self.is_open = True

    def close(self) -> None:
        """End the session (unregister): every handler removed, every resource and cached result freed."""
        self.handlers.remove_all()
        atexit.unregister(self._on_exit_pre)
        self.forget_file()
        self.pictures.clear()
        self.last_render.clear()
        self.capture_passes = False
        self.is_open = False

    def frame_cache(self) -> FrameCache:
        """The frame cache of the calling thread: the main thread's, or the render job's (Blender runs one
        render job at a time, on a thread of its own, while the main thread may draw viewports)."""
        import threading

        return self.frames["main" if threading.current_thread() is threading.main_thread() else "job"]

    def forget_file(self) -> None:
        """Drop everything that belongs to the open file (a file is about to load, or the session ends)."""
        self.resources.free_all()
        for cache in self.frames.values():
            cache.clear()
        self.tf_evaluations.clear()
        self.histograms.clear()
        self.scene_warnings.clear()
        self.refinements.clear()
        for cache in self.meshes.values():
            cache.clear()
        self.mesh_frames.clear()

    def mesh_cache(self) -> MeshCache:
        """The mesh pass's cache of the calling thread (batches are drawn in that thread's GPU context)."""
        import threading

        return self.meshes["main" if threading.current_thread() is threading.main_thread() else "job"]

    def refinement(self, key) -> Refinement:
        """The progressive-refinement state of one viewport region (``key``: the region's pointer)."""
        state = self.refinements.get(key)
        if state is None:
            state = self.refinements[key] = Refinement()
        return state


def _on_load_pre(*_args):
    _session.forget_file()


def _exit_handler(session: Session):
    """The ``exit_pre`` handler of a session: a closure, because Blender runs it while the bpy module is being
    torn down, when module globals (``_session`` among them) are already None."""

    def _on_exit_pre(*_args):
        session.resources.release_at_exit()
        for cache in session.frames.values():
            cache.clear()
        for cache in session.meshes.values():
            cache.clear()

    return _on_exit_pre


_session = Session()


def current() -> Session:
    """The session of this loaded extension (the one way other modules reach VolRay's process state)."""
    return _session


def register():
    _session.open()


def unregister():
    _session.close()
