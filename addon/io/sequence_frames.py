"""Frame following for numbered volume sequences (pure, no bpy).

A VolRay object that is a sequence stores one member (``smoke_0001.vdb``) or a pattern (``smoke_####.vdb``)
as its source path, a frame offset and a frame mode. The file drawn at scene frame ``f`` is frame
``f + offset`` of the sequence, mapped by :func:`addon.readers.sequence.frame_path` (hold the ends, repeat,
ping-pong, or fail outside the files on disk; gaps hold the previous file). Only that one file is read: the
data cache is keyed by file path, so each frame is its own entry.

Blender's own Volume data-blocks count frames differently (``file = mode(scene - frame_start + 1, 1..duration)
+ frame_offset``); :func:`blender_volume_sequence` and :func:`from_blender_volume` translate between the two.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..core.choices import OBJECT_FRAME_MODES, ids
from .errors import VolumeReadError
from .sequence import Sequence, find_sequence, frame_path, map_frame

__all__ = ["FRAME_MODES", "TIME_POINTS_OPTION", "TIME_SERIES_OPTION", "blender_volume_sequence", "frame_file",
           "frame_time_index", "from_blender_volume", "sequence_of"]

#: Read options of an object that follows the time points of one 4D file (NIfTI, TIFF) instead of numbered files,
#: and their count (stored at import, so a redraw reads nothing to find it): the reader never sees them; the
#: frame picks ``time_index`` (:func:`frame_time_index`).
TIME_SERIES_OPTION = "time_series"
TIME_POINTS_OPTION = "time_points"

#: Frame modes an object can use (``'clip'``, which shows nothing outside the files, needs the renderer to skip
#: an object, which it cannot yet; :func:`from_blender_volume` maps Blender's CLIP to ``'extend'`` and says so).
FRAME_MODES = ids(OBJECT_FRAME_MODES)
_BLENDER_MODES = {"extend": "EXTEND", "repeat": "REPEAT", "ping_pong": "PING_PONG", "error": "EXTEND"}

# (path or pattern, folder mtime) -> Sequence: redraws do not list the folder again until a file is added or
# removed (which changes the folder's mtime).
_found: dict = {}
_MAX_FOUND = 64


def sequence_of(path_or_pattern) -> Sequence:
    """:func:`~addon.readers.sequence.find_sequence`, cached until the folder changes.

    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> for n in (3, 4): _ = (folder / f"fog_{n:03d}.vdb").write_bytes(b"")
    >>> sequence_of(folder / "fog_003.vdb").frames
    (3, 4)
    >>> import shutil; shutil.rmtree(folder)
    """
    path = Path(str(path_or_pattern))
    try:
        stamp = os.stat(path.parent).st_mtime_ns
    except OSError:
        stamp = None  # find_sequence names the missing folder
    key = (str(path), stamp)
    seq = _found.get(key)
    if seq is None:
        seq = find_sequence(path)
        if len(_found) >= _MAX_FOUND:
            _found.clear()
        _found[key] = seq
    return seq


def frame_time_index(time_points: int, scene_frame: int, frame_offset: int = 0, mode: str = "extend") -> int:
    """The time point (0-based) of a 4D file drawn at ``scene_frame``: time point ``k`` is frame ``k + 1``, shifted
    by ``frame_offset`` and mapped like a sequence's files (hold the ends, repeat, ping-pong, or fail).

    >>> [frame_time_index(3, f) for f in (0, 1, 3, 9)], frame_time_index(3, 4, mode="repeat")
    ([0, 0, 2, 2], 0)
    """
    number = map_frame(tuple(range(1, int(time_points) + 1)), int(scene_frame) + int(frame_offset), mode,
                       f"the file's {int(time_points)} time points")
    return 0 if number is None else number - 1


def frame_file(path_or_pattern, scene_frame: int, frame_offset: int = 0, mode: str = "extend") -> str:
    """The file of a sequence drawn at ``scene_frame``.

    Parameters
    ----------
    path_or_pattern : str or path-like
        Any member of the sequence or a ``#`` / printf pattern.
    scene_frame : int
    frame_offset : int
        File frame = scene frame + offset.
    mode : {'extend', 'repeat', 'ping_pong', 'error'}

    Raises
    ------
    VolumeReadError
        No sequence there, or a missing frame in ``'error'`` mode.

    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> for n in (1, 2, 3): _ = (folder / f"smoke_{n:04d}.vdb").write_bytes(b"")
    >>> [pathlib.Path(frame_file(folder / "smoke_0001.vdb", f)).name for f in (0, 2, 7)]
    ['smoke_0001.vdb', 'smoke_0002.vdb', 'smoke_0003.vdb']
    >>> pathlib.Path(frame_file(folder / "smoke_####.vdb", 5, frame_offset=-3)).name
    'smoke_0002.vdb'
    >>> pathlib.Path(frame_file(folder / "smoke_0001.vdb", 4, mode="repeat")).name
    'smoke_0001.vdb'
    >>> import shutil; shutil.rmtree(folder)
    """
    mode = str(mode).lower()
    if mode not in FRAME_MODES:
        raise ValueError(f"unknown frame mode {mode!r}; known: {', '.join(FRAME_MODES)}")
    seq = sequence_of(path_or_pattern)
    found = frame_path(seq, int(scene_frame) + int(frame_offset), mode)
    if found is None:  # only 'clip' returns None, and it is not an object mode
        raise VolumeReadError(f"{seq.pattern}: no file for frame {scene_frame}")
    return str(found)


def blender_volume_sequence(seq: Sequence, frame_offset: int = 0, mode: str = "extend") -> dict:
    """Blender Volume data-block sequence settings that show the same file as VolRay at every frame.

    Blender: ``file = clamp_or_wrap(scene - frame_start + 1, 1..frame_duration) + frame_offset``. Gaps differ
    (Blender shows nothing for a missing file, VolRay holds the previous one).

    >>> seq = Sequence(Path("/sim"), "smoke_", ".vdb", 4, (5, 6, 7, 8))
    >>> blender_volume_sequence(seq, frame_offset=2)
    {'frame_start': 3, 'frame_duration': 4, 'frame_offset': 4, 'sequence_mode': 'EXTEND'}
    """
    return {"frame_start": seq.first - int(frame_offset), "frame_duration": seq.last - seq.first + 1,
            "frame_offset": seq.first - 1, "sequence_mode": _BLENDER_MODES[str(mode).lower()]}


def from_blender_volume(frame_start: int, frame_offset: int, sequence_mode: str) -> tuple[int, str, str]:
    """VolRay's ``(frame_offset, mode, note)`` for a Blender Volume's sequence settings.

    Exact inside the files' range when the files are frames ``frame_offset + 1 .. frame_offset + duration``
    (what Blender's own import and fluid caches write). ``note`` is empty unless something could not be kept.

    >>> from_blender_volume(1, 0, "REPEAT")
    (0, 'repeat', '')
    >>> from_blender_volume(10, 0, "CLIP")[:2]
    (-9, 'extend')
    """
    offset = int(frame_offset) + 1 - int(frame_start)
    mode = {"EXTEND": "extend", "REPEAT": "repeat", "PING_PONG": "ping_pong", "CLIP": "extend"}.get(sequence_mode)
    if mode is None:
        raise ValueError(f"unknown Blender volume sequence mode {sequence_mode!r}")
    note = ("the Volume's sequence mode is Clip; VolRay holds the first and last frame outside the files"
            if sequence_mode == "CLIP" else "")
    return offset, mode, note
