"""The EXR file of one batch frame: its channels, its metadata and how it is written (pure: numpy, no bpy).

One part, scanline, ZIP: ``R G B A`` (linear, premultiplied; FLOAT, or HALF with ``--half``), ``Z`` (Blender's Z:
distance along the camera axis, 1e10 where nothing was hit) and ``samples`` (volume samples per pixel), both
always FLOAT, plus ``volray.*`` string attributes. Written by :mod:`..io.exr` (numpy and zlib only), so an
installed extension needs no package Blender does not ship.
"""

from __future__ import annotations

import numpy as np

from ..core.camera import matrix_text, parse_matrix
from ..io.exr import write_exr

__all__ = ["EXR_CHANNELS", "exr_metadata", "matrix_text", "parse_matrix", "write_frame_exr"]

#: Channel names of VolRay's batch EXR.
EXR_CHANNELS = ("R", "G", "B", "A", "Z", "samples")


def exr_metadata(values: dict) -> dict:
    """Header attributes ``volray.<key>``: plain strings, in sorted order, and no time stamps.

    Nothing time-dependent goes in (no date, no render time, no host), so the same inputs give
    bit-identical files; timings are printed, not stored.

    >>> exr_metadata({"mode": "mip", "step_voxels": 0.5})
    {'volray.mode': 'mip', 'volray.step_voxels': '0.5'}
    """
    return {f"volray.{key}": str(values[key]) for key in sorted(values)}


HALF_MAX = float(np.finfo(np.float16).max)  # 65504


def half_overflow(color) -> str | None:
    """What ``--half`` clamps in ``color`` (values beyond 65504, which half floats would store as inf), or None.

    >>> half_overflow(np.array([[[1e6, 0.5, 0.0, 1.0]]])), half_overflow(np.zeros((1, 1, 4))) is None
    ('1 RGBA value(s) beyond 65504 (half float) clamped to it; write float EXR (no --half) to keep them', True)
    """
    count = int(np.count_nonzero(np.abs(np.asarray(color, dtype=np.float32)) > HALF_MAX))
    if not count:
        return None
    return (f"{count} RGBA value(s) beyond {HALF_MAX:g} (half float) clamped to it; write float EXR (no --half) to "
            "keep them")


def write_frame_exr(path, color, depth, samples, *, half: bool = False, metadata: dict | None = None) -> None:
    """Write one frame as an OpenEXR file (exactly at ``path``; use ``frames.atomic_write`` around it).

    Parameters
    ----------
    path : str or Path
        The file to write.
    color : ndarray, shape (H, W, 4)
        Linear, premultiplied RGBA, row 0 at the bottom (VolRay's image convention).
    depth : ndarray, shape (H, W)
        Blender's Z: distance along the camera axis, 1e10 where no hit.
    samples : ndarray, shape (H, W)
        Volume samples per pixel.
    half : bool
        Store R, G, B, A as HALF; Z and samples are always FLOAT (half cannot hold 1e10, nor counts above 2048
        exactly).
    metadata : dict
        Extra string attributes (see ``exr_metadata``).

    >>> import tempfile, pathlib
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "f.exr"
    >>> write_frame_exr(path, np.zeros((2, 3, 4)), np.full((2, 3), 1e10), np.zeros((2, 3)))
    >>> path.read_bytes()[:4] == bytes([0x76, 0x2F, 0x31, 0x01])
    True
    """
    color = np.asarray(color, dtype=np.float32)
    height, width = color.shape[:2]
    rgba_type = np.float16 if half else np.float32
    if half:  # beyond half's range a cast gives inf: clamped (half_overflow says so in the log and the metadata)
        color = np.clip(color, -HALF_MAX, HALF_MAX)
    # EXR scanlines run top to bottom; VolRay images have row 0 at the bottom.
    channels = {name: color[::-1, :, i].astype(rgba_type) for i, name in enumerate("RGBA")}
    channels["Z"] = np.asarray(depth, dtype=np.float32).reshape(height, width)[::-1]
    channels["samples"] = np.asarray(samples, dtype=np.float32).reshape(height, width)[::-1]
    write_exr(path, channels, compression="zip", attributes=metadata or {})
