"""Cache of loaded volumes keyed by file identity and read options (pure, no bpy).

The .blend holds only paths and options; this cache turns them into arrays once per file
version, so undo, redraws and animation frames do not re-read the disk. A version is the
file's size and mtime and, for detached headers (.nhdr, .mhd), those of the data file the
header names: an exporter that rewrites only the voxels is noticed.
"""

from __future__ import annotations

import json
import os
from collections import OrderedDict

__all__ = ["DataCache", "file_key", "file_stat"]


def file_stat(path: str) -> tuple:
    """``(absolute path, size, mtime_ns)``; a missing file raises with a message naming it."""
    path = os.path.abspath(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"volume file not found: {path!r}") from None
    return (path, st.st_size, st.st_mtime_ns)


def file_key(path: str, options: dict) -> tuple:
    """Identity of a read before the header is parsed: absolute path, size, mtime, canonical options."""
    return (*file_stat(path), json.dumps(options, sort_keys=True))


def _data_file_stat(volume) -> tuple:
    data_file = (getattr(volume, "metadata", None) or {}).get("data_file")
    if not data_file or os.path.abspath(data_file) == os.path.abspath(getattr(volume, "source", "") or ""):
        return ()
    try:
        return file_stat(data_file)
    except FileNotFoundError:
        return (os.path.abspath(data_file), -1, -1)


class DataCache:
    """Small LRU of ``VolumeData`` bounded by total array bytes.

    ``get`` returns ``(key, volume)``: the key is ``file_key`` plus the data file's stat, so it
    changes whenever the voxels may have changed (the GPU cache keys textures by it).

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "v.raw"; _ = p.write_bytes(b"x")
    >>> reads = []
    >>> cache = DataCache(lambda path, **o: reads.append(path) or object())
    >>> _ = cache.get(str(p), {}); _ = cache.get(str(p), {}); len(reads)
    1
    """

    def __init__(self, loader, max_bytes: int = 4 << 30):
        self._loader = loader
        self._max_bytes = max_bytes
        self._entries: OrderedDict = OrderedDict()  # file_key -> (volume, data-file stat)

    def get(self, path: str, options: dict):
        key = file_key(path, options)
        entry = self._entries.get(key)
        if entry is not None and _data_file_stat(entry[0]) == entry[1]:
            self._entries.move_to_end(key)
            return key + (entry[1],), entry[0]
        volume = self._loader(key[0], **options)
        entry = (volume, _data_file_stat(volume))
        self._entries[key] = entry
        self._entries.move_to_end(key)
        self._evict()
        return key + (entry[1],), volume

    def _evict(self):
        def nbytes(entry):
            return getattr(getattr(entry[0], "array", None), "nbytes", 0)

        while len(self._entries) > 1 and sum(nbytes(e) for e in self._entries.values()) > self._max_bytes:
            self._entries.popitem(last=False)

    def forget_paths_except(self, keep_paths) -> int:
        """Drop entries of files no longer drawn (deleted objects, replaced sources); returns how many."""
        stale = [k for k in self._entries if k[0] not in keep_paths]
        for k in stale:
            del self._entries[k]
        return len(stale)

    def clear(self):
        self._entries.clear()

    def __len__(self):
        return len(self._entries)
