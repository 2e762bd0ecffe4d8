"""GPU resources keyed by content: created lazily at draw time, freed on unregister and file load.

Nothing here runs at import or register time except the ``load_pre`` handler, which drops
everything that belongs to the previous file.
"""

from collections import OrderedDict

import bpy

from ... import gpu_shaders
from ..io.data_cache import DataCache

_volumes: "OrderedDict" = OrderedDict()
#: Volume textures are kept (least recently used first out) up to this many GPU bytes, so a
#: time series plays through without keeping one texture per frame; the one just drawn stays.
MAX_VOLUME_BYTES = 2 << 30
#: A texture (and its file's arrays) not drawn in this many draws is dropped: deleted objects
#: and replaced files do not hold memory until the byte bound is reached.
UNUSED_DRAWS = 8
_generation = 0
_last_drawn: dict = {}  # volume key -> generation of its last draw
_luts: dict = {}
_tables: "OrderedDict" = OrderedDict()
#: Derived resources kept per kind: TF edits make new keys, old ones age out.
MAX_PER_KIND = 8
_data_cache = None

#: How many times each kind of resource was built (tests prove nothing is rebuilt when unchanged).
build_counts: dict = {}


def data_cache() -> DataCache:
    global _data_cache
    if _data_cache is None:
        from ..io.formats import read_volume

        _data_cache = DataCache(read_volume)
    return _data_cache


def gpu_volume(key, array):
    """Uploaded texture for a data key; uploads once per key."""
    from .renderer import upload_volume

    entry = _volumes.get(key)
    if entry is None:
        _drop_older_versions(key)
        entry = upload_volume(array)
        _volumes[key] = entry
        build_counts["volume"] = build_counts.get("volume", 0) + 1
        _evict_volumes()
    else:
        _volumes.move_to_end(key)
    _last_drawn[key] = _generation
    return entry


def _data_key(key):
    """The data cache's key inside a volume key (keys nest: (data key, 'brick', ...))."""
    while isinstance(key, tuple) and key and isinstance(key[0], tuple):
        key = key[0]
    return key if isinstance(key, tuple) else None


def _version(data_key) -> tuple:
    """What changes when the file changes: sizes, mtimes and the data file's stat, not the options."""
    return tuple(data_key[1:3]) + tuple(data_key[4:])


def _drop_older_versions(key):
    """A new version of a file replaces the textures of its older versions at once."""
    new = _data_key(key)
    if new is None:
        return
    for old in [k for k in _volumes if (d := _data_key(k)) is not None and d[0] == new[0]
                and _version(d) != _version(new)]:
        del _volumes[old]
        _last_drawn.pop(old, None)


def begin_draw():
    """Called once per frame or redraw before the volumes are gathered."""
    global _generation
    _generation += 1


def end_draw():
    """Drop textures and arrays that have not been drawn for ``UNUSED_DRAWS`` draws."""
    stale = [k for k in _volumes if _last_drawn.get(k, -1) < _generation - UNUSED_DRAWS]
    for k in stale:
        del _volumes[k]
        _last_drawn.pop(k, None)
    if _data_cache is not None:
        recent = {d[0] for k in _volumes if (d := _data_key(k)) is not None}
        recent |= {d[0] for k, g in _last_drawn.items() if (d := _data_key(k)) is not None}
        _data_cache.forget_paths_except(recent)


def _evict_volumes():
    while len(_volumes) > 1 and sum(v.gpu_bytes for v in _volumes.values()) > MAX_VOLUME_BYTES:
        _volumes.popitem(last=False)


def _key_path(key):
    """The file path a volume key was made from."""
    data = _data_key(key)
    return data[0] if data else None


def release_volume(path: str) -> int:
    """Drop the cached textures made from one file (a time series moving on); returns how many."""
    import os

    absolute = os.path.abspath(path)
    stale = [k for k in _volumes if _key_path(k) == absolute]
    for k in stale:
        del _volumes[k]
    return len(stale)


def gpu_lut(key, bake):
    """Uploaded LUT for a TF content key; ``bake()`` runs only when the key is new."""
    from .renderer import upload_lut

    entry = _luts.get(key)
    if entry is None:
        lut = bake()
        entry = upload_lut(lut.table, lut.domain)
        _luts[key] = entry
        while len(_luts) > MAX_PER_KIND:
            del _luts[next(iter(_luts))]
        build_counts["lut"] = build_counts.get("lut", 0) + 1
    return entry


def cached(kind: str, key, factory):
    """Any other derived resource (pre-integration table, occupancy, macro grid) by content key."""
    full_key = (kind, key)
    entry = _tables.get(full_key)
    if entry is None:
        entry = factory()
        _tables[full_key] = entry
        build_counts[kind] = build_counts.get(kind, 0) + 1
        same_kind = [k for k in _tables if k[0] == kind]
        for old in same_kind[:-MAX_PER_KIND]:
            del _tables[old]
    else:
        _tables.move_to_end(full_key)
    return entry


def stats() -> dict:
    return {"volumes": len(_volumes), "luts": len(_luts), "tables": len(_tables),
            "shaders": len(gpu_shaders.compiled_variants()),
            "volume_bytes": sum(v.gpu_bytes for v in _volumes.values())}


def free_all():
    _volumes.clear()
    _last_drawn.clear()
    _luts.clear()
    _tables.clear()
    gpu_shaders.free_shaders()
    if _data_cache is not None:
        _data_cache.clear()


@bpy.app.handlers.persistent
def _on_load_pre(*_args):
    free_all()


@bpy.app.handlers.persistent
def _on_exit(*_args):
    # GPU objects must go before Blender tears the GPU module down. At interpreter exit module
    # functions may already be gone, so only the stores themselves are touched.
    for store in (_volumes, _last_drawn, _luts, _tables):
        if store is not None:
            store.clear()
    shader_cache = getattr(gpu_shaders, "_cache", None)
    if shader_cache is not None:
        shader_cache.clear()


def register():
    bpy.app.handlers.load_pre.append(_on_load_pre)
    if hasattr(bpy.app.handlers, "exit_pre"):
        bpy.app.handlers.exit_pre.append(_on_exit)


def unregister():
    if _on_load_pre in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.remove(_on_load_pre)
    if _on_exit in getattr(bpy.app.handlers, "exit_pre", ()):
        bpy.app.handlers.exit_pre.remove(_on_exit)
    free_all()
