"""The resolution pyramid: a volume averaged 2x, 4x, 8x ... per axis, for a quick first image (pure numpy).

Level ``k`` (factor ``2^k``) averages ``2 x 2 x 2`` blocks of level ``k - 1``; a block cut by the volume's far
edge averages the voxels it has (as ``bricking.downsample_mean``). Levels of whole-number data up to 16 bits are
stored in the data's dtype, rounded to the nearest integer, so the pyramid costs at most 1/7 of the data's bytes;
other data is stored as float32. Each level spans the same physical box as the data (texture coordinates
``[0, 1]``), so a level draws with the volume's own ``texture_to_object``; where a size is odd the coarse
voxels are up to half a fine voxel wider than the data's. Levels are previews: the final render draws the data.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["MIN_EDGE", "coarser_levels", "empty_level", "factor_for_budget", "halve", "level_dtype",
           "level_shape"]

#: The pyramid stops once a level's largest edge is at most this many voxels.
MIN_EDGE = 16
_ROUNDED = {np.dtype(t) for t in (np.uint8, np.int8, np.uint16, np.int16, np.bool_)}
#: Accumulators that hold a sum of 8 values exactly.
_SUM_DTYPE = {1: np.int16, 2: np.int32}


def level_dtype(dtype) -> np.dtype:
    """Storage dtype of the levels of data of ``dtype``.

    >>> level_dtype(np.uint16), level_dtype(np.float64)
    (dtype('uint16'), dtype('float32'))
    """
    dtype = np.dtype(dtype).newbyteorder("=")
    return np.dtype(np.uint8) if dtype == np.bool_ else (dtype if dtype in _ROUNDED else np.dtype(np.float32))


def level_shape(shape_zyx, factor: int) -> tuple:
    """Voxels of the level of ``factor`` (a power of two).

    >>> level_shape((5, 8, 9), 4)
    (2, 2, 3)
    """
    return tuple(-(-int(n) // factor) for n in shape_zyx)


def empty_level(shape_zyx, dtype) -> np.ndarray:
    """The 2x level's array, to be filled slab by slab (``halve``)."""
    return np.empty(level_shape(shape_zyx, 2), level_dtype(dtype))


def _pair_sum(a: np.ndarray, axis: int, acc) -> np.ndarray:
    """Sums of neighbouring pairs along ``axis`` in ``acc`` (one add over the data; an odd last one is copied)."""
    n = a.shape[axis]
    shape = list(a.shape)
    shape[axis] = -(-n // 2)
    out = np.empty(shape, acc)

    def part(start, stop=None, step=None):
        index = [slice(None)] * 3
        index[axis] = slice(start, stop, step)
        return tuple(index)

    np.add(a[part(0, n - 1, 2)], a[part(1, n, 2)], out=out[part(0, n // 2)], dtype=acc)
    if n % 2:
        out[part(n // 2, None)] = a[part(n - 1, None)]
    return out


def _pair_counts(n: int) -> np.ndarray:
    counts = np.full(-(-n // 2), 2, np.int8)
    if n % 2:
        counts[-1] = 1
    return counts


def halve(block: np.ndarray, dtype=None) -> np.ndarray:
    """Means of the ``2 x 2 x 2`` blocks of ``block`` (partial blocks at its far edges averaged as they are).

    >>> halve(np.arange(8, dtype=np.uint8).reshape(2, 2, 2)).tolist()
    [[[4]]]
    >>> halve(np.arange(3, dtype=np.float32).reshape(1, 1, 3)).tolist()
    [[[0.5, 2.0]]]
    """
    dtype = level_dtype(block.dtype) if dtype is None else np.dtype(dtype)
    if block.dtype == np.bool_:
        block = block.view(np.uint8)
    acc = _SUM_DTYPE.get(block.dtype.itemsize, np.float64) if block.dtype.kind in "iu" else (
        np.float64 if block.dtype.itemsize > 4 else np.float32)
    sums = block
    for axis in range(3):
        sums = _pair_sum(sums, axis, acc)
    counts = np.ones((1, 1, 1), np.int8)
    for axis, n in enumerate(block.shape):
        shape = [1, 1, 1]
        shape[axis] = -(-n // 2)
        counts = counts * _pair_counts(n).reshape(shape)
    mean = sums / counts.astype(np.float32)
    if dtype.kind in "iu":
        mean = np.rint(mean)
    return mean.astype(dtype)


def coarser_levels(level1: np.ndarray) -> tuple:
    """The pyramid from its 2x level: 2x, 4x, ... until the largest edge is at most ``MIN_EDGE``.

    >>> [lv.shape for lv in coarser_levels(np.zeros((20, 40, 64), np.uint8))]
    [(20, 40, 64), (10, 20, 32), (5, 10, 16)]
    """
    levels = [level1]
    while max(levels[-1].shape) > MIN_EDGE and max(levels[-1].shape) > 1:
        levels.append(halve(levels[-1]))
    return tuple(levels)


def factor_for_budget(shape_zyx, max_texels: int, finest: int = 1) -> int:
    """The smallest power-of-two factor (at least ``finest``) whose level has at most ``max_texels`` voxels.

    >>> factor_for_budget((512, 1024, 1024), 64 << 20), factor_for_budget((512, 1024, 1024), 1 << 20)
    (2, 8)
    """
    factor = max(1, int(finest))
    while math.prod(level_shape(shape_zyx, factor)) > max(1, int(max_texels)) and max(level_shape(
            shape_zyx, factor)) > 1:
        factor *= 2
    return factor
