"""Cache of loaded volumes keyed by file identity and read options (pure, no bpy).

The .blend holds only paths and options; this cache turns them into arrays once per file
version, so undo, redraws and animation frames do not re-read the disk.
"""

from __future__ import annotations

import json
import os
from collections import OrderedDict

__all__ = ["DataCache", "file_key"]


def file_key(path: str, options: dict) -> tuple:
    """Identity of a read: absolute path, size, mtime and the canonical options.

    A missing file raises ``FileNotFoundError`` with a message naming the path.
    """
    path = os.path.abspath(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"volume file not found: {path!r}; fix the object's VolRay source path") from None
    return (path, st.st_size, st.st_mtime_ns, json.dumps(options, sort_keys=True))


class DataCache:
    """Small LRU of ``VolumeData`` bounded by total array bytes.

    >>> calls = []
    >>> cache = DataCache(lambda path, **o: calls.append(path) or path, max_bytes=1 << 30)
    """

    def __init__(self, loader, max_bytes: int = 4 << 30):
        self._loader = loader
        self._max_bytes = max_bytes
        self._entries: OrderedDict = OrderedDict()

    def get(self, path: str, options: dict):
        key = file_key(path, options)
        if key in self._entries:
            self._entries.move_to_end(key)
            return key, self._entries[key]
        volume = self._loader(key[0], **options)
        self._entries[key] = volume
        self._evict()
        return key, volume

    def _evict(self):
        def nbytes(v):
            return getattr(getattr(v, "array", None), "nbytes", 0)

        while len(self._entries) > 1 and sum(nbytes(v) for v in self._entries.values()) > self._max_bytes:
            self._entries.popitem(last=False)

    def clear(self):
        self._entries.clear()

    def __len__(self):
        return len(self._entries)
