"""Where draw items get their GPU resources: built anew (``Uncached``) or kept by content key (``ResourceCache``).

Both have the interface ``prepare_items`` uses (``Resources``): ``gpu_volume``, ``gpu_lut``, ``cached`` and the
``begin_draw``/``end_draw`` brackets of one frame. Nothing is built at import or construction time: GPU objects
are made while drawing, inside a GPU context. No bpy: the Blender session (``addon/blender/session.py``) owns
the one ``ResourceCache`` of a process and frees it on file load and unregister.
"""

from __future__ import annotations

import os
from collections import OrderedDict

from ... import gpu_shaders
from ..io.data_cache import DataCache
from ..io.formats import read_volume
from . import textures

__all__ = ["Resources", "Uncached", "ResourceCache", "MAX_VOLUME_BYTES", "UNUSED_DRAWS", "MAX_PER_KIND"]

#: Volume textures are kept (least recently used first out) up to this many GPU bytes, so a
#: time series plays through without keeping one texture per frame; the one just drawn stays.
MAX_VOLUME_BYTES = 2 << 30
#: A texture (and its file's arrays) not drawn in this many draws is dropped: deleted objects
#: and replaced files do not hold memory until the byte bound is reached.
UNUSED_DRAWS = 8
#: Derived resources kept per kind: TF edits make new keys, old ones age out.
MAX_PER_KIND = 8


class Resources:
    """What ``prepare_items`` asks for: one volume texture, one LUT, any other derived resource by key."""

    def gpu_volume(self, key, array, plan=None):
        """The texture of ``array`` stored by ``plan`` (``core.texture_formats``; default: the array's own)."""
        raise NotImplementedError

    def gpu_lut(self, key, bake):
        raise NotImplementedError

    def cached(self, kind: str, key, factory):
        raise NotImplementedError

    def peek(self, kind: str, key):
        """The resource of ``kind`` and ``key`` if it is held, else None (nothing is built)."""
        return None

    def begin_draw(self) -> None:
        """Called once per frame or redraw before the volumes are gathered."""

    def end_draw(self) -> None:
        """Called once per frame or redraw after the draw items are made."""


class Uncached(Resources):
    """Builds every resource anew (tests, benchmarks): nothing outlives the draw items."""

    def gpu_volume(self, _key, array, plan=None):
        return _upload(array, plan)

    def gpu_lut(self, _key, bake):
        lut = bake()
        return textures.upload_lut(lut.table, lut.domain)

    def cached(self, _kind, _key, factory):
        return factory()


def _upload(array, plan):
    # textures.upload_volume is looked up at each call, so a test can stand in for the upload.
    return textures.upload_volume(array) if plan is None else textures.upload_volume(array, plan)


def _data_key(key):
    """The data cache's key inside a volume key (keys nest: (data key, 'brick', ...))."""
    while isinstance(key, tuple) and key and isinstance(key[0], tuple):
        key = key[0]
    return key if isinstance(key, tuple) else None


def _version(data_key) -> tuple:
    """What changes when the file changes: sizes, mtimes and the data file's stat, not the options."""
    return tuple(data_key[1:3]) + tuple(data_key[4:])


def _key_path(key):
    """The file path a volume key was made from."""
    data = _data_key(key)
    return data[0] if data else None


class ResourceCache(Resources):
    """GPU resources keyed by content, and the CPU arrays they are made from (``data_cache``).

    Volume textures: an LRU bounded by ``max_volume_bytes``, aged out after ``unused_draws`` draws without
    them, replaced at once by a newer version of their file. LUTs and other derived resources: the last
    ``max_per_kind`` of each kind. ``build_counts`` counts what was built, by kind (tests prove nothing is
    rebuilt when nothing changed).
    """

    def __init__(self, loader=read_volume, *, max_volume_bytes: int = MAX_VOLUME_BYTES,
                 unused_draws: int = UNUSED_DRAWS, max_per_kind: int = MAX_PER_KIND):
        self.max_volume_bytes = max_volume_bytes
        self.unused_draws = unused_draws
        self.max_per_kind = max_per_kind
        self.data_cache = DataCache(loader)
        self.build_counts: dict = {}
        self._volumes: OrderedDict = OrderedDict()
        self._last_drawn: dict = {}  # volume key -> generation of its last draw
        self._generation = 0
        self._luts: dict = {}
        self._tables: OrderedDict = OrderedDict()
        self._shader_module = gpu_shaders  # for release_at_exit, when this module's globals are gone

    # -- volumes ---------------------------------------------------------------------------------------------

    def gpu_volume(self, key, array, plan=None):
        """Uploaded texture for a data key; uploads once per key."""
        entry = self._volumes.get(key)
        if entry is None:
            self._drop_older_versions(key)
            entry = _upload(array, plan)
            self._volumes[key] = entry
            self._count("volume")
            self._evict_volumes()
        else:
            self._volumes.move_to_end(key)
        self._last_drawn[key] = self._generation
        return entry

    def volume_keys(self) -> tuple:
        """Keys of the textures held, least recently used first."""
        return tuple(self._volumes)

    def release_volume(self, path: str) -> int:
        """Drop the cached textures made from one file (a time series moving on); returns how many."""
        absolute = os.path.abspath(path)
        stale = [k for k in self._volumes if _key_path(k) == absolute]
        for k in stale:
            del self._volumes[k]
        return len(stale)

    def _drop_older_versions(self, key):
        """A new version of a file replaces the textures of its older versions at once."""
        new = _data_key(key)
        if new is None:
            return
        for old in [k for k in self._volumes if (d := _data_key(k)) is not None and d[0] == new[0]
                    and _version(d) != _version(new)]:
            self._forget_volume(old)

    def _evict_volumes(self):
        while len(self._volumes) > 1 and self._volume_bytes() > self.max_volume_bytes:
            self._volumes.popitem(last=False)

    def _forget_volume(self, key):
        del self._volumes[key]
        self._last_drawn.pop(key, None)

    def _volume_bytes(self) -> int:
        return sum(v.gpu_bytes for v in self._volumes.values())

    # -- draws -----------------------------------------------------------------------------------------------

    def begin_draw(self):
        self._generation += 1

    def end_draw(self):
        """Drop textures and arrays that have not been drawn for ``unused_draws`` draws."""
        for key in [k for k in self._volumes if self._last_drawn.get(k, -1) < self._generation - self.unused_draws]:
            self._forget_volume(key)
        recent = {d[0] for k in self._volumes if (d := _data_key(k)) is not None}
        recent |= {d[0] for k in self._last_drawn if (d := _data_key(k)) is not None}
        self.data_cache.forget_paths_except(recent)

    # -- tables ----------------------------------------------------------------------------------------------

    def gpu_lut(self, key, bake):
        """Uploaded LUT for a TF content key; ``bake()`` runs only when the key is new."""
        entry = self._luts.get(key)
        if entry is None:
            lut = bake()
            entry = textures.upload_lut(lut.table, lut.domain)
            self._luts[key] = entry
            while len(self._luts) > self.max_per_kind:
                del self._luts[next(iter(self._luts))]
            self._count("lut")
        return entry

    def cached(self, kind: str, key, factory):
        """Any other derived resource (pre-integration table, occupancy, macro grid) by content key."""
        full_key = (kind, key)
        entry = self._tables.get(full_key)
        if entry is None:
            entry = factory()
            self._tables[full_key] = entry
            self._count(kind)
            for old in [k for k in self._tables if k[0] == kind][:-self.max_per_kind]:
                del self._tables[old]
        else:
            self._tables.move_to_end(full_key)
        return entry

    def peek(self, kind: str, key):
        return self._tables.get((kind, key))

    def _count(self, kind: str):
        self.build_counts[kind] = self.build_counts.get(kind, 0) + 1

    # -- the whole cache -------------------------------------------------------------------------------------

    def stats(self) -> dict:
        return {"volumes": len(self._volumes), "luts": len(self._luts), "tables": len(self._tables),
                "shaders": len(gpu_shaders.compiled_variants()), "volume_bytes": self._volume_bytes()}

    def free_all(self):
        """Drop every GPU resource, compiled program and array (file load, unregister)."""
        self._clear_stores()
        gpu_shaders.free_shaders()
        self.data_cache.clear()

    def release_at_exit(self):
        """Let go of every GPU object before Blender tears its GPU module down (``exit_pre``).

        By then the bpy module is being torn down with the other modules and their globals are None, so
        this reads only attributes of this object: the shader cache is reached through the module object
        it keeps, and cleared as a plain dict.
        """
        self._clear_stores()
        shader_cache = getattr(self._shader_module, "_cache", None)
        if shader_cache is not None:
            shader_cache.clear()

    def _clear_stores(self):
        for store in (self._volumes, self._last_drawn, self._luts, self._tables):
            store.clear()
