"""Where a header's data file is, and the one policy every header reader applies to it.

Policy: a data file named in a header is resolved relative to the header's folder. Absolute paths and relative
paths that leave the header's folder (``../shared/ct.raw``) are *allowed*, because real datasets share data
files between headers that way and the file is only ever read as voxels. They are, however, *reported*: when
such a file is missing or unreadable the error message says the path was absolute or outside the header's
folder, so a dataset copied without its data (the common cause) is easy to diagnose.
"""

from __future__ import annotations

import os
from pathlib import Path

from .errors import VolumeReadError

__all__ = ["check_data_file", "resolve_data_file"]


def resolve_data_file(header_path, name: str) -> tuple[Path, str]:
    """The data file's path and a note on where it points (``''`` inside the header's folder).

    >>> path, note = resolve_data_file("/data/ct/head.nhdr", "head.raw")
    >>> str(path), note
    ('/data/ct/head.raw', '')
    >>> resolve_data_file("/data/ct/head.nhdr", "../shared/head.raw")[1]
    "outside the header's folder /data/ct"
    """
    header_path = Path(header_path)
    folder = header_path.parent
    name = name.strip()
    if not name:
        raise VolumeReadError(f"{header_path}: the data file name is empty; name the file that holds the voxels")
    given = Path(os.path.expanduser(name))
    if given.is_absolute():
        return given, "an absolute path"
    resolved = Path(os.path.normpath(folder / given))
    folder_abs = Path(os.path.normpath(folder.absolute()))
    try:
        Path(os.path.normpath(resolved.absolute())).relative_to(folder_abs)
    except ValueError:
        return resolved, f"outside the header's folder {folder}"
    return resolved, ""


def check_data_file(header_path, path: Path, note: str) -> None:
    """Raise a ``VolumeReadError`` naming the header when the data file is not a readable file."""
    if path.is_file() and os.access(path, os.R_OK):
        return
    where = f" ({note})" if note else ""
    if not path.exists():
        problem = "does not exist"
    elif path.is_dir():
        problem = "is a folder"
    else:
        problem = "is not readable"
    raise VolumeReadError(
        f"{header_path}: its data file {path}{where} {problem}; copy the data file next to the header or fix "
        "the data file name in the header"
    )
