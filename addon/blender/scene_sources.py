"""Where a VolRay object's data and TFs come from (bpy glue, below ``scene_volumes`` and ``scene_mixture``): its
files read through the session's data cache (a sequence's file of the frame drawn), and the TF of its settings or
of one of its channels (node tree, JSON, or the default ramp over the data)."""

from __future__ import annotations

import json

from ..io import tf_json
from . import session, tf_tree


class SceneVolumeError(RuntimeError):
    """A VolRay object cannot be drawn; the message names the object and the fix."""


def default_tf(array, key=None):
    """Grayscale ramp over the data's 0.5-99.5 % range (computed once per data key)."""
    from ..core import transfer_function, windowing

    def make():
        lo, hi = windowing.data_range(array, percentiles=(0.5, 99.5))
        return transfer_function.preset("grayscale_ramp", domain=(lo, hi))

    return make() if key is None else session.current().resources.cached("default_tf", key, make)


def settings_tf(settings, owner: str, default):
    """The TF of anything with ``tf_tree`` and ``tf_json`` (an object's settings, one of its channels): the tree,
    else the JSON, else ``default()``. ``owner`` names it in the errors."""
    tree = settings.tf_tree
    if tree is not None:
        tf, error = tf_tree.tree_tf_or_last_valid(tree)
        if tf is None:
            raise SceneVolumeError(f"{owner}: its VolRay transfer-function tree {tree.name!r} is invalid "
                                   f"({error}); fix the node it names")
        return tf
    text = settings.tf_json
    if not text:
        return default()
    try:
        # Parsed once per distinct text, not at every redraw (the TF object memoises its hash too).
        return session.current().resources.cached("tf_json", text, lambda: tf_json.from_json(text))
    except ValueError as exc:
        raise SceneVolumeError(f"{owner}: its VolRay transfer function is invalid ({exc}); "
                               "reset it from a preset") from exc


def _scene_frame() -> int:
    """The frame being drawn: the context scene's (render() and the viewport run with it set)."""
    import bpy

    scene = getattr(bpy.context, "scene", None)
    return int(scene.frame_current) if scene is not None else 1


def _time_point_options(path: str, options: dict, settings, frame, owner: str, time_points=None) -> dict:
    """The read options of the time point the frame shows, from the file's count of them (stored at import; else
    its first time point's metadata, read through the data cache)."""
    from ..io.sequence_frames import frame_time_index

    try:
        count = int(time_points or 0)
        if count < 1:
            _key, first = session.current().resources.data_cache.get(path, {**options, "time_index": 0})
            count = int(first.metadata.get("time_points", 1) or 1)
        index = frame_time_index(count, _scene_frame() if frame is None else frame, settings.frame_offset,
                                 settings.frame_mode)
    except (OSError, ValueError) as exc:
        raise SceneVolumeError(f"{owner}: cannot follow the time points of {path!r}: {exc}") from exc
    return {**options, "time_index": index}


def read_source(obj, source_path: str, read_options: str, frame: int | None = None, owner: str = ""):
    """``(data key, volume)`` of one of the object's sources (its own or a channel's file) through the data cache;
    a sequence object's source is the file of ``frame``. ``owner`` names it in the errors (default the object)."""
    import bpy

    owner = owner or obj.name
    settings = obj.volray
    try:
        options = json.loads(read_options or "{}")
    except json.JSONDecodeError as exc:
        raise SceneVolumeError(f"{owner}: read options are not valid JSON ({exc})") from exc
    # A linked object's relative path is relative to its library's .blend, not to this file.
    library = getattr(getattr(obj, "original", obj), "library", None)
    path = bpy.path.abspath(source_path, library=library)
    time_points = options.pop("time_points", None)  # io.sequence_frames.TIME_POINTS_OPTION
    if getattr(settings, "use_sequence", False) and options.pop("time_series", False):  # one 4D file's time points
        options = _time_point_options(path, options, settings, frame, owner, time_points)
    elif getattr(settings, "use_sequence", False):
        from ..io.sequence_frames import frame_file

        try:
            path = frame_file(path, _scene_frame() if frame is None else frame, settings.frame_offset,
                              settings.frame_mode)
        except ValueError as exc:
            raise SceneVolumeError(f"{owner}: cannot follow the sequence {path!r}: {exc}; fix the object's "
                                   "VolRay source path or its frame settings") from exc
    try:
        return session.current().resources.data_cache.get(path, options)
    except (OSError, ValueError) as exc:
        raise SceneVolumeError(f"{owner}: cannot read {path!r}: {exc}") from exc
