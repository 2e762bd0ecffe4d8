"""Numbered file sequences (``smoke_0001.vdb``, ``smoke_0002.vdb`` ... or the pattern ``smoke_####.vdb``).

The frame number is the *last* run of digits in the file name (the convention of Blender and most
simulators), so ``sim_v2_0010.vdb`` is frame 10 of ``sim_v2_####.vdb``. Padding is detected: a number with a
leading zero (``0001``) fixes the width; a sequence with no zero-padded names (``smoke_1`` ... ``smoke_120``)
is unpadded. Numbers wider than the padding (``10000`` in a ``####`` sequence) belong to it.

Frames outside the files on disk follow the ``mode`` of :func:`frame_path`, named after Blender's volume
sequence modes: ``'extend'`` (default: hold the first / last frame), ``'clip'`` (nothing outside the range),
``'repeat'``, ``'ping_pong'``, and ``'error'`` (raise). A missing frame *inside* the range (a gap) holds the
nearest earlier frame in every mode except ``'error'``: a simulation that skipped writing a frame still had its
previous state.
"""

from __future__ import annotations

import bisect
import os
import re
from dataclasses import dataclass
from pathlib import Path

from ..core import choices
from ..core.choices import ids
from .errors import VolumeReadError

__all__ = ["map_frame", "FRAME_MODES", "Sequence", "find_sequence", "frame_path"]

FRAME_MODES = ids(choices.FRAME_MODES)

_HASHES = re.compile(r"#+")
_PRINTF = re.compile(r"%(0?)(\d*)d")
_LAST_NUMBER = re.compile(r"^(.*?)(\d+)(\D*)$")


@dataclass(frozen=True)
class Sequence:
    """A numbered sequence of files in one folder.

    Attributes
    ----------
    folder : Path
    prefix, suffix : str
        Text before and after the frame number (the suffix includes the extension).
    padding : int
        Digits of a zero-padded frame number; 0 for unpadded.
    frames : tuple of int
        Frame numbers found on disk, ascending.

    >>> seq = Sequence(Path("/sim"), "smoke_", ".vdb", 4, (1, 2, 3))
    >>> str(seq.path(2)), seq.first, seq.last, len(seq), seq.pattern
    ('/sim/smoke_0002.vdb', 1, 3, 3, 'smoke_####.vdb')
    """

    folder: Path
    prefix: str
    suffix: str
    padding: int
    frames: tuple

    @property
    def first(self) -> int:
        return self.frames[0]

    @property
    def last(self) -> int:
        return self.frames[-1]

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def pattern(self) -> str:
        """The sequence as a ``#`` pattern (``'#'`` alone for unpadded)."""
        return f"{self.prefix}{'#' * max(self.padding, 1)}{self.suffix}"

    def path(self, frame: int) -> Path:
        """The file name frame ``frame`` has (whether or not it exists)."""
        return self.folder / f"{self.prefix}{int(frame):0{self.padding}d}{self.suffix}"

    @property
    def paths(self) -> list[Path]:
        return [self.path(frame) for frame in self.frames]


def _accepts(digits: str, padding: int) -> bool:
    if padding == 0:
        return digits == "0" or not digits.startswith("0")
    return len(digits) == padding or (len(digits) > padding and not digits.startswith("0"))


def find_sequence(path_or_pattern) -> Sequence:
    """Find the sequence a file belongs to, or the files a pattern names.

    Parameters
    ----------
    path_or_pattern : str or path-like
        One member (``/sim/smoke_0001.vdb``, which need not exist itself) or a pattern with ``#`` for the
        digits (``/sim/smoke_####.vdb``) or printf style (``smoke_%04d.vdb``).

    Returns
    -------
    Sequence

    Raises
    ------
    VolumeReadError
        No frame number in the name, folder missing, or no file matches.

    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> for n in (1, 2, 4, 10): _ = (folder / f"smoke_{n:04d}.vdb").write_bytes(b"")
    >>> _ = (folder / "smoke_0003.vdb.bak").write_bytes(b""); _ = (folder / "fire_0001.vdb").write_bytes(b"")
    >>> seq = find_sequence(folder / "smoke_0002.vdb")
    >>> seq.prefix, seq.suffix, seq.padding, seq.frames
    ('smoke_', '.vdb', 4, (1, 2, 4, 10))
    >>> find_sequence(folder / "smoke_####.vdb").frames == seq.frames
    True
    >>> import shutil; shutil.rmtree(folder)
    """
    given = Path(str(path_or_pattern))
    folder, name = given.parent, given.name
    hashes = list(_HASHES.finditer(name))
    printf = list(_PRINTF.finditer(name))
    if hashes:
        run = hashes[-1]
        prefix, suffix, padding = name[: run.start()], name[run.end() :], len(run.group())
        # A single '#' means "any width", like an unpadded sequence.
        padding = 0 if padding == 1 else padding
    elif printf:
        run = printf[-1]
        prefix, suffix = name[: run.start()], name[run.end() :]
        padding = int(run.group(2)) if run.group(1) and run.group(2) else 0
    else:
        match = _LAST_NUMBER.match(name)
        if not match:
            raise VolumeReadError(
                f"{given}: the file name has no frame number; a sequence needs names like name_0001.vdb"
            )
        prefix, digits, suffix = match.groups()
        padding = len(digits) if digits.startswith("0") and len(digits) > 1 else None
    if not folder.is_dir():
        raise VolumeReadError(f"{given}: folder {folder} does not exist; check the path")
    member = re.compile(re.escape(prefix) + r"(\d+)" + re.escape(suffix) + r"\Z")
    try:
        names = [entry.name for entry in os.scandir(folder) if entry.is_file()]
    except OSError as err:
        raise VolumeReadError(f"{folder}: cannot list the folder ({err.strerror}); check its permissions") from None
    found = [(m.group(1), entry) for entry in names if (m := member.match(entry))]
    if padding is None:
        # "smoke_1000.vdb": a full-width member of a padded sequence if same-width siblings have leading zeros.
        padded = any(d.startswith("0") and len(d) == len(digits) for d, _ in found)
        padding = len(digits) if padded else 0
    frames = sorted({int(d) for d, _ in found if _accepts(d, padding)})
    if not frames:
        shown = f"{prefix}{'#' * max(padding, 1)}{suffix}"
        raise VolumeReadError(f"{folder}: no files match {shown!r}; check the folder and the name pattern")
    return Sequence(folder=folder, prefix=prefix, suffix=suffix, padding=padding, frames=tuple(frames))


def frame_path(seq: Sequence, frame: int, mode: str = "extend") -> Path | None:
    """The file to show at ``frame``.

    Parameters
    ----------
    seq : Sequence
    frame : int
        Frame number in the files' numbering.
    mode : {'extend', 'clip', 'repeat', 'ping_pong', 'error'}
        Outside ``[first, last]``: hold the end frame, return ``None``, wrap around, bounce, or raise.
        A gap inside the range holds the nearest earlier frame (``'error'`` raises).

    Returns
    -------
    Path or None

    >>> seq = Sequence(Path("/sim"), "f", ".vdb", 2, (1, 2, 3, 5))
    >>> [frame_path(seq, f).name for f in (0, 4, 9)]
    ['f01.vdb', 'f03.vdb', 'f05.vdb']
    >>> frame_path(seq, 9, "clip") is None, frame_path(seq, 6, "repeat").name, frame_path(seq, 6, "ping_pong").name
    (True, 'f01.vdb', 'f03.vdb')
    >>> frame_path(seq, 4, "error")
    Traceback (most recent call last):
    ...
    volray.addon.io.errors.VolumeReadError: frame 4 of f##.vdb is missing (the files have frames 1-5, 4 frames)...
    """
    number = map_frame(seq.frames, frame, mode, seq.pattern)
    return None if number is None else seq.path(number)


def map_frame(frames, frame: int, mode: str = "extend", name: str = "the sequence") -> int | None:
    """The number among ``frames`` (sorted frame numbers) shown at ``frame``, by ``mode`` (see ``frame_path``);
    None in ``'clip'`` mode outside them. Also maps the time points of one 4D file (``frames = 1 .. N``).

    >>> [map_frame((1, 2, 3), f, m) for f, m in ((0, "extend"), (5, "repeat"), (4, "ping_pong"), (7, "clip"))]
    [1, 2, 2, None]
    """
    mode = str(mode).lower()
    if mode not in FRAME_MODES:
        raise ValueError(f"unknown frame mode {mode!r}; known: {', '.join(FRAME_MODES)}")
    if not frames:
        raise VolumeReadError(f"{name}: the sequence has no frames")
    frame = int(frame)
    first, last = frames[0], frames[-1]
    span = last - first + 1
    if mode == "error" and frame not in frames:
        raise VolumeReadError(
            f"frame {frame} of {name} is missing (the files have frames {first}-{last}, {len(frames)} frames); "
            "choose another frame mode to hold or wrap"
        )
    if not first <= frame <= last:
        if mode == "clip":
            return None
        if mode == "repeat":
            frame = first + (frame - first) % span
        elif mode == "ping_pong":
            period = 2 * (span - 1)
            offset = (frame - first) % period if period else 0
            frame = first + (offset if offset < span else period - offset)
        else:
            frame = min(max(frame, first), last)
    # Hold the nearest earlier frame across gaps.
    return frames[bisect.bisect_right(frames, frame) - 1]
