"""The resolution pyramid on disk, keyed by the data's content signature (pure: numpy and files, no bpy).

A pyramid is a folder of ``level_<factor>.npy`` files and ``pyramid.json``. It lives beside the data
(``<data folder>/.volray_cache/<file name>.<signature>/``), or under a cache folder the user sets (the batch
command's ``--cache-folder``, the ``VOLRAY_CACHE_DIR`` environment variable), or, where the data's folder is
read-only, under ``~/.cache/volray``. The signature hashes the read options, the file's size and 64 blocks of
64 KiB spread over it (the first and last included), so it is computed in milliseconds for any size, survives
copies and renames, and changes when the layout, the size or any sampled block changes. An edit that keeps the
size and touches no sampled block is not seen; the pyramid only ever draws previews, the final image always
comes from the data. Levels are written to a temporary folder and renamed, so a pyramid is whole or absent.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["CACHE_ENV", "cache_folder", "content_signature", "load_level", "stored_factors", "store_levels"]

CACHE_ENV = "VOLRAY_CACHE_DIR"
_SAMPLES = 64
_BLOCK = 64 << 10
#: In the signature: 2 since levels keep float64 and integers over 16 bits (format 1 stored them as float32).
_FORMAT = 2


def content_signature(path, options_text: str = "") -> str:
    """Hex signature of a file's content (sampled) and the options it is read with.

    >>> import tempfile, os
    >>> fd, name = tempfile.mkstemp(); _ = os.write(fd, b"abc" * 1000); os.close(fd)
    >>> content_signature(name) == content_signature(name), content_signature(name) == content_signature(name, "x")
    (True, False)
    >>> os.remove(name)
    """
    size = os.path.getsize(path)
    digest = hashlib.blake2b(f"{_FORMAT}|{size}|{options_text}".encode(), digest_size=16)
    with open(path, "rb") as f:
        positions = {0, max(0, size - _BLOCK)} | {size * k // _SAMPLES for k in range(1, _SAMPLES)}
        for position in sorted(positions):
            f.seek(position)
            digest.update(f.read(_BLOCK))
    return digest.hexdigest()


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(folder, os.W_OK)


#: The cache folder the user set (the extension's preference, the batch command's --cache-folder); None: unset.
_user_folder: list = [None]


def set_cache_folder(folder) -> None:
    """Set (a path) or clear (None or "") the user's cache folder for every pyramid written or read after."""
    _user_folder[0] = str(folder) if folder else None


def cache_folder(path, signature: str, folder=None) -> Path:
    """Where the pyramid of ``path`` with ``signature`` lives: ``folder``, else the user's folder
    (:func:`set_cache_folder`), else ``$VOLRAY_CACHE_DIR``, else beside the data, else ``~/.cache/volray`` (the
    first that can be written, for the last two)."""
    name = f"{Path(path).name}.{signature}"
    chosen = folder or _user_folder[0] or os.environ.get(CACHE_ENV)
    if chosen:
        return Path(chosen) / name
    beside = Path(path).resolve().parent / ".volray_cache"
    if _writable(beside):
        return beside / name
    return Path.home() / ".cache" / "volray" / name


def store_levels(target: Path, levels, shape_zyx) -> Path:
    """Write ``levels`` (2x, 4x, ...) to ``target`` at once (temporary folder, then rename)."""
    target = Path(target)
    if (target / "pyramid.json").exists():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=".tmp-", dir=target.parent))
    try:
        factors = []
        for k, level in enumerate(levels, start=1):
            np.save(work / f"level_{2 ** k}.npy", np.ascontiguousarray(level))
            factors.append(2 ** k)
        (work / "pyramid.json").write_text(json.dumps({"format": _FORMAT, "shape_zyx": list(shape_zyx),
                                                       "factors": factors}))
        os.replace(work, target)
    except OSError:
        shutil.rmtree(work, ignore_errors=True)
        if not (target / "pyramid.json").exists():
            raise
    return target


def stored_factors(target: Path) -> tuple:
    """The factors stored in ``target`` (empty when there is no whole pyramid there)."""
    try:
        meta = json.loads((Path(target) / "pyramid.json").read_text())
    except (OSError, ValueError):
        return ()
    return tuple(int(f) for f in meta.get("factors", ())) if meta.get("format") == _FORMAT else ()


def load_level(target: Path, factor: int):
    """The level of ``factor`` as a read-only memory map, or None when it is not stored."""
    if factor not in stored_factors(target):
        return None
    return np.load(Path(target) / f"level_{factor}.npy", mmap_mode="r")
