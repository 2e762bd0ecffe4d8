"""What the readers built on bundled libraries (nibabel, pydicom, tifffile) share: a lazy import with a clear
error, the voxel types VolRay keeps, and per-axis units.

The libraries ship as wheels inside the extension (``blender_manifest.toml``); they are imported only when a file
of their format is read, so the other readers and the pure-import check do not depend on them.
"""

from __future__ import annotations

import importlib

import numpy as np

from ..core.choices import DTYPES
from .errors import VolumeReadError

__all__ = ["LENGTH_UNITS", "length_in", "rescaled", "require", "volume_array"]

_KEPT = {np.dtype(t.numpy) for t in DTYPES}
#: Length units as microscopy and medical files spell them, in metres.
LENGTH_UNITS = {"m": 1.0, "meter": 1.0, "cm": 1e-2, "mm": 1e-3, "millimeter": 1e-3, "µm": 1e-6, "\u03bcm": 1e-6,
                "um": 1e-6, "micron": 1e-6, "micrometer": 1e-6, "nm": 1e-9, "nanometer": 1e-9, "å": 1e-10,
                "angstrom": 1e-10, "pm": 1e-12, "inch": 0.0254, "in": 0.0254}


def require(module: str, what: str):
    """Import ``module`` for reading ``what``; a missing library is a ``VolumeReadError`` saying what to do."""
    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise VolumeReadError(f"{what}: reading it needs the {module} library, which VolRay's extension bundles; "
                              f"it could not be imported ({err}); reinstall the extension") from None


def length_in(value: float, unit: str | None, target: str | None) -> float:
    """``value`` in ``unit`` expressed in ``target`` (unknown or missing units: unchanged).

    >>> length_in(2.0, "nm", "µm"), length_in(3.0, "pixel", "µm")
    (0.002, 3.0)
    """
    source = LENGTH_UNITS.get(str(unit or "").strip().lower())
    goal = LENGTH_UNITS.get(str(target or "").strip().lower())
    return float(value) * source / goal if source and goal else float(value)


def volume_array(array: np.ndarray, what: str) -> np.ndarray:
    """``array`` as a voxel type VolRay keeps: bool to uint8, float16 to float32, 64-bit integers to int32 when
    their values fit (else float64, stated by the storage plan); complex and other types are refused.

    >>> volume_array(np.array([True, False]), "m").dtype.name, volume_array(np.arange(3, dtype=">i8"), "m").dtype.name
    ('uint8', 'int32')
    """
    dtype = array.dtype
    if dtype.newbyteorder("=") in _KEPT:
        return array if dtype.isnative else array.astype(dtype.newbyteorder("="))
    if dtype.kind == "b":
        return array.astype(np.uint8)
    if dtype.kind == "f" and dtype.itemsize < 4:
        return array.astype(np.float32)
    if dtype.kind in "iu" and array.size:
        lo, hi = int(array.min()), int(array.max())
        info = np.iinfo(np.int32)
        return array.astype(np.int32 if info.min <= lo and hi <= info.max else np.float64)
    if dtype.kind in "iu":
        return array.astype(np.int32)
    raise VolumeReadError(f"{what}: voxels of type {dtype} are not supported; use integers or real numbers")


def rescaled(stored: np.ndarray, slope, intercept, what: str) -> np.ndarray:
    """``stored * slope + intercept`` (scalars, or one per z-slab): integers when every slope is 1 and every
    intercept whole (int16 when the range fits, else int32: exact, and stored exactly on the GPU), else float32.

    >>> hu = rescaled(np.array([[[0, 4095]]], np.uint16), 1.0, -1024.0, "ct")
    >>> hu.tolist(), hu.dtype.name
    ([[[-1024, 3071]]], 'int16')
    >>> rescaled(np.array([[[0, 4]]], np.int16), 0.5, -1.0, "mr").tolist()
    [[[-1.0, 1.0]]]
    """
    slopes = np.broadcast_to(np.asarray(slope, dtype=np.float64), stored.shape[:1])
    intercepts = np.broadcast_to(np.asarray(intercept, dtype=np.float64), stored.shape[:1])
    if not (np.all(np.isfinite(slopes)) and np.all(np.isfinite(intercepts))):
        raise VolumeReadError(f"{what}: the rescale slope or intercept is not a finite number")
    if np.all(slopes == 1) and np.all(intercepts == np.round(intercepts)) and stored.dtype.kind in "iub":
        if np.all(intercepts == 0):
            return volume_array(stored, what)
        lo = float(stored.min()) + intercepts.min() if stored.size else 0.0
        hi = float(stored.max()) + intercepts.max() if stored.size else 0.0
        dtype = np.int16 if -32768 <= lo and hi <= 32767 else np.int32
        if not (np.iinfo(np.int32).min <= lo and hi <= np.iinfo(np.int32).max):
            dtype = np.float64
        out = stored.astype(dtype)
        out += intercepts.astype(dtype)[:, None, None]
        return out
    out = stored.astype(np.float32)
    out *= slopes.astype(np.float32)[:, None, None]
    out += intercepts.astype(np.float32)[:, None, None]
    return out
