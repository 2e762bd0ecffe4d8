"""Where a VolRay object's data and TFs come from (bpy glue, below ``scene_volumes`` and ``scene_mixture``): its
files read through the session's data cache (a sequence's file of the frame drawn), and the TF of its settings or
of one of its channels (node tree, JSON, or the default ramp over the data).

The default ramp of a sequence object (numbered files, or the time points of one 4D file) is one TF for all its
frames, as in the batch command: the ramp over the series' first file (its first time point), not over the frame
drawn, which would re-window every frame (a growing smoke would look static). ``read_source`` hands out the frame's
data key as a :class:`SourceKey`, which names that first file; ``default_tf`` reads it once (through the data cache)
and keeps the TF by the first file's path, stat and options, so later draws read nothing more.
"""

from __future__ import annotations

import json

from ..io import tf_json
from . import session, tf_tree


class SceneVolumeError(RuntimeError):
    """A VolRay object cannot be drawn; the message names the object and the fix."""


_MAX_SEQUENCE_TFS = 64


class SourceKey(tuple):
    """A data key (equal to, and hashed as, the plain tuple) of a sequence object's frame, which also names the
    file whose data sets the sequence's default TF: ``tf_source = (path, read options)`` of its first file."""

    tf_source: tuple = ()


def _with_tf_source(key, path: str, options: dict):
    out = SourceKey(key)
    out.tf_source = (path, options)
    return out


def _ramp(array):
    from ..core import transfer_function

    return transfer_function.preset_for_data("grayscale_ramp", array)  # over 0.5-99.5 %, as the batch's default


def _tf_source(key):
    """``(path, options, component)`` of the data that sets a key's default TF, or None: the data itself."""
    component = 0
    if isinstance(key, tuple) and len(key) == 3 and key[1] == "component":  # scene_mixture's channel keys
        key, component = key[0], int(key[2])
    source = getattr(key, "tf_source", ())
    return (*source, component) if source else None


def default_tf(array, key=None):
    """Grayscale ramp over the data's 0.5-99.5 % range (computed once per data key); for a sequence's frame
    (a ``SourceKey`` from ``read_source``), over its first file's, once per version of that file."""
    from ..io.data_cache import file_key

    source = _tf_source(key)
    if source is None:
        return _ramp(array) if key is None else session.current().resources.cached("default_tf", key,
                                                                                   lambda: _ramp(array))
    path, options, component = source
    resources = session.current().resources

    def make():
        _key, first = resources.data_cache.get(path, options)
        parts = getattr(first, "all_channels", (first.array,))
        return _ramp(parts[component] if component < len(parts) else first.array)

    # One table of them (not one cached entry each, which the resources keep only a few of by kind): many
    # sequence objects must not read their first files again at every draw.
    held = resources.cached("sequence_default_tfs", "table", dict)
    try:
        identity = (file_key(path, options), component)  # a stat, no read: the first file's version
        tf = held.get(identity)
        if tf is None:
            tf = make()
            if len(held) >= _MAX_SEQUENCE_TFS:
                held.pop(next(iter(held)))
            held[identity] = tf
        return tf
    except (OSError, ValueError) as exc:
        raise SceneVolumeError(f"cannot read {path!r}, the first file of the sequence, whose range sets the default "
                               f"transfer function: {exc}") from exc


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
    tf_source = None  # a sequence's first file (and options): its range sets the default TF of every frame
    if getattr(settings, "use_sequence", False) and options.pop("time_series", False):  # one 4D file's time points
        tf_source = (path, {**options, "time_index": 0})
        options = _time_point_options(path, options, settings, frame, owner, time_points)
    elif getattr(settings, "use_sequence", False):
        from ..io.sequence_frames import frame_file, sequence_of

        try:
            first = sequence_of(path)
            tf_source = (str(first.path(first.first)), options)
            path = frame_file(path, _scene_frame() if frame is None else frame, settings.frame_offset,
                              settings.frame_mode)
        except ValueError as exc:
            raise SceneVolumeError(f"{owner}: cannot follow the sequence {path!r}: {exc}; fix the object's "
                                   "VolRay source path or its frame settings") from exc
    try:
        key, volume = session.current().resources.data_cache.get(path, options)
    except (OSError, ValueError) as exc:
        advice = "; fix the object's VolRay source path" if isinstance(exc, FileNotFoundError) else ""
        raise SceneVolumeError(f"{owner}: cannot read {path!r}: {exc}{advice}") from exc
    return (key if tf_source is None else _with_tf_source(key, *tf_source)), volume
