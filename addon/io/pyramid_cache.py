"""The resolution pyramid on disk, keyed by the data's content signature (pure: numpy and files, no bpy).

A pyramid is a folder of ``level_<factor>.npy`` files and ``pyramid.json``. It lives beside the data
(``<data folder>/.volray_cache/<file name>.<signature>/``), or under a cache folder the user sets (the batch
command's ``--cache-folder``, the ``VOLRAY_CACHE_DIR`` environment variable), or, where the data's folder is
read-only, under ``~/.cache/volray``. The signature hashes the read options, the file's size and 64 blocks of
64 KiB spread over it (the first and last included), so it is computed in milliseconds for any size and changes
when the layout, the size or any sampled block changes. The file is the one holding the voxels: for a detached
header (``.nhdr``, ``.mhd``) the data file it names (``render.preparation`` passes that one).

An edit that keeps the size and touches no sampled block does not change the signature, so ``pyramid.json``
also records the data file's size and modification time (``st_mtime_ns``) when the levels were made from it:
a pyramid whose recorded size or mtime differs from the file's now is stale (:func:`stored_factors` finds no
levels and :func:`store_levels` replaces it), which matters because the pyramid does not only draw previews:
a final render at a coarser Render Level (the batch command's ``--level``) draws a stored level. The trade-off:
a copy that keeps the mtime (``cp -p``, ``rsync -t``) or a file whose mtime is set back still reuses the levels
(found by the same signature), while a plain copy, or a ``touch`` that changes nothing, rebuilds them once. A
pyramid whose file is not known (:func:`cache_folder` was not asked for it in this process) is not checked.
Levels are written to a temporary folder and renamed, so a pyramid is whole or absent.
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

#: Cache folder (str) -> the data file whose pyramid it holds, with the file's stat when the folder was found
#: (just after the data was read): what ``store_levels`` records and ``stored_factors`` checks.
_watched: dict = {}
_MAX_WATCHED = 256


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
        target = Path(chosen) / name
    else:
        beside = Path(path).resolve().parent / ".volray_cache"
        target = beside / name if _writable(beside) else Path.home() / ".cache" / "volray" / name
    _watch(target, path)
    return target


def _file_stat(path) -> dict | None:
    """What ``pyramid.json`` records of the data file (None when it cannot be read)."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return {"path": os.path.abspath(path), "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def _watch(target: Path, path) -> None:
    """Remember that ``target`` holds the pyramid of ``path`` (and the file's stat now, before its levels are
    made: an edit while they are built leaves them stale)."""
    key = str(target)
    if key not in _watched and len(_watched) >= _MAX_WATCHED:
        _watched.pop(next(iter(_watched)))
    _watched[key] = _file_stat(path) or {"path": os.path.abspath(path), "size": -1, "mtime_ns": -1}


def _is_fresh(target: Path, meta: dict) -> bool:
    """Whether the levels in ``target`` were made from the data file as it is now: its recorded size and mtime
    are the file's (the file watched for ``target``, else the one recorded). A pyramid of no known file counts as
    fresh; one written without a record (before the record existed) does not, once its file is known."""
    watched = _watched.get(str(target))
    recorded = meta.get("data_file")
    if not isinstance(recorded, dict):
        return watched is None
    now = _file_stat(watched["path"] if watched is not None else recorded.get("path", ""))
    return now is not None and (now["size"], now["mtime_ns"]) == (recorded.get("size"), recorded.get("mtime_ns"))


def store_levels(target: Path, levels, shape_zyx) -> Path:
    """Write ``levels`` (2x, 4x, ...) to ``target`` at once (temporary folder, then rename), with the size and
    mtime of the data file watched for ``target`` (:func:`cache_folder`). A whole pyramid there is kept, unless
    it is stale (:func:`stored_factors`): then it is replaced."""
    target = Path(target)
    if stored_factors(target) or _whole_without_levels(target):
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=".tmp-", dir=target.parent))
    try:
        factors = []
        for k, level in enumerate(levels, start=1):
            np.save(work / f"level_{2 ** k}.npy", np.ascontiguousarray(level))
            factors.append(2 ** k)
        meta = {"format": _FORMAT, "shape_zyx": list(shape_zyx), "factors": factors}
        watched = _watched.get(str(target))
        if watched is not None:
            meta["data_file"] = dict(watched)
        (work / "pyramid.json").write_text(json.dumps(meta))
        _replace_folder(work, target)
    except OSError:
        shutil.rmtree(work, ignore_errors=True)
        if not stored_factors(target):
            raise
    return target


def _whole_without_levels(target: Path) -> bool:
    """A fresh ``pyramid.json`` that lists no levels (the data had none to make): nothing to write again."""
    meta = _read_meta(target)
    return meta is not None and not meta.get("factors") and _is_fresh(target, meta)


def _replace_folder(work: Path, target: Path) -> None:
    """Rename ``work`` to ``target``; a stale pyramid there is moved aside first and removed (memory maps of its
    levels stay valid)."""
    try:
        os.replace(work, target)
        return
    except OSError:
        if not target.exists():
            raise
    stale = Path(tempfile.mkdtemp(prefix=".stale-", dir=target.parent))
    try:
        os.replace(target, stale / "old")
    except FileNotFoundError:
        pass  # another process moved it already
    try:
        os.replace(work, target)
    except OSError:
        if not stored_factors(target):  # another process put a fresh pyramid there first: that one is kept
            raise
        shutil.rmtree(work, ignore_errors=True)
    finally:
        shutil.rmtree(stale, ignore_errors=True)


def _read_meta(target: Path) -> dict | None:
    try:
        meta = json.loads((Path(target) / "pyramid.json").read_text())
    except (OSError, ValueError):
        return None
    return meta if isinstance(meta, dict) and meta.get("format") == _FORMAT else None


def stored_factors(target: Path) -> tuple:
    """The factors stored in ``target`` (empty when there is no whole pyramid there, or when it is stale: the
    recorded size or mtime of its data file is not the file's now)."""
    meta = _read_meta(target)
    if meta is None or not _is_fresh(Path(target), meta):
        return ()
    return tuple(int(f) for f in meta.get("factors", ()))


def load_level(target: Path, factor: int):
    """The level of ``factor`` as a read-only memory map, or None when it is not stored."""
    if factor not in stored_factors(target):
        return None
    return np.load(Path(target) / f"level_{factor}.npy", mmap_mode="r")
