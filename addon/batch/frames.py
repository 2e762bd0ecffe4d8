"""Frames and their files: shards, output names, hidden temporaries and the atomic write (pure: no bpy).

A frame's file is a function of the frame number alone (never of which frames a run renders), so ``--shard``,
``--resume`` and a Dask cluster write the same names as one process; every file is written under a hidden
temporary name and renamed, so a file with its final name is always complete.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

__all__ = ["atomic_write", "has_frame_number", "output_folder_problem", "output_path", "shard_frames",
           "stale_temporaries", "temporary_path"]


def shard_frames(frames, index: int, count: int) -> list[int]:
    """Every ``count``-th frame starting with the ``index``-th: shards ``0 .. count-1`` partition ``frames``.

    >>> [shard_frames(range(1, 8), i, 3) for i in range(3)]
    [[1, 4, 7], [2, 5], [3, 6]]
    """
    return list(frames)[index::count]


_HASH_RUN = re.compile(r"#+")


def output_path(pattern: str, frame: int) -> Path:
    """The file of ``frame``: the last run of ``#`` in the name becomes the zero-padded frame number.

    A pattern without ``#`` is returned as it is (one frame only; ``parse_args``' caller checks that).
    Negative frames keep their sign (``-001``, like Blender).

    >>> str(output_path("out/frame_####.exr", 7)), str(output_path("out/f_#.exr", 12)), str(output_path("a.exr", 3))
    ('out/frame_0007.exr', 'out/f_12.exr', 'a.exr')
    """
    folder, name = os.path.split(str(pattern))
    runs = list(_HASH_RUN.finditer(name))
    if not runs:
        return Path(pattern)
    run = runs[-1]
    width = len(run.group())
    number = f"-{abs(int(frame)):0{max(width - 1, 1)}d}" if frame < 0 else f"{int(frame):0{width}d}"
    return Path(folder) / (name[: run.start()] + number + name[run.end() :])


def has_frame_number(pattern: str) -> bool:
    return bool(_HASH_RUN.search(os.path.basename(str(pattern))))


def temporary_path(path) -> Path:
    """A hidden name in the same folder (so ``os.replace`` is atomic) that keeps the extension and the process id.

    >>> temporary_path("out/frame_0001.exr").name.startswith(".frame_0001.") and str(temporary_path("a.png"))[-8:]
    '.tmp.png'
    """
    path = Path(path)
    return path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")


def stale_temporaries(path) -> list[Path]:
    """Temporary files of ``path`` left by killed runs (any process id)."""
    path = Path(path)
    pattern = re.compile(re.escape(f".{path.stem}.") + r"\d+" + re.escape(f".tmp{path.suffix}") + r"\Z")
    try:
        return sorted(p for p in path.parent.iterdir() if pattern.match(p.name))
    except FileNotFoundError:
        return []


def atomic_write(path, write) -> Path:
    """Call ``write(temporary)`` and rename the complete file to ``path``; on any error leave no file behind.

    The temporary file sits in the same folder (``os.replace`` is atomic there) and is flushed to disk before
    the rename, so ``path`` is either the old file, absent, or the whole new file, even if the process is
    killed. Temporaries of ``path`` from killed runs are removed first.

    >>> import tempfile
    >>> folder = Path(tempfile.mkdtemp())
    >>> atomic_write(folder / "a.txt", lambda tmp: tmp.write_text("ok")).read_text()
    'ok'
    >>> def broken(tmp):
    ...     tmp.write_text("half"); raise OSError("disk full")
    >>> atomic_write(folder / "b.txt", broken)
    Traceback (most recent call last):
    ...
    OSError: disk full
    >>> sorted(p.name for p in folder.iterdir())
    ['a.txt']
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    for stale in stale_temporaries(path):
        stale.unlink(missing_ok=True)
    tmp = temporary_path(path)
    try:
        write(tmp)
        if not tmp.is_file():
            raise OSError(f"the writer did not create {tmp}")
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def output_folder_problem(out) -> str | None:
    """Why the frames of ``out`` (a path pattern) could not be written, found before any data is read: the folder
    they go to (or its nearest existing ancestor, where it is still to be made) is a file, or not writable.
    None where nothing is in the way.

    >>> import tempfile, shutil
    >>> folder = Path(tempfile.mkdtemp()); _ = (folder / "f").write_text("x")
    >>> output_folder_problem(folder / "new" / "a_####.exr") is None
    True
    >>> output_folder_problem(folder / "f" / "a.exr").endswith("f is a file, not a folder")
    True
    >>> shutil.rmtree(folder)
    """
    target = Path(out).absolute().parent
    existing = next((p for p in (target, *target.parents) if p.exists()), None)
    if existing is None:
        return None
    if not existing.is_dir():
        return f"{existing} is a file, not a folder"
    if not os.access(existing, os.W_OK | os.X_OK):
        return f"cannot write into {existing} (permission denied); choose another --out"
    return None

