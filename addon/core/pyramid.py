"""The resolution pyramid: a volume averaged 2x, 4x, 8x ... per axis, for a quick first image (pure numpy).

Level ``k`` (factor ``2^k``) averages ``2 x 2 x 2`` blocks of level ``k - 1``; a block cut by the volume's far
edge averages the voxels it has (as ``bricking.downsample_mean``). A level holds the values the data holds, as
the data is stored at the precision it has (README "Storage"): whole-number data is stored in its own dtype,
rounded to the nearest integer (ties to even, exactly also for 64-bit integers), float64 data as float64, other
data as float32, so the pyramid costs at most 1/7 of the data's bytes and huge, tiny and offset values keep
their range and digits. Means are computed without overflow: float32 pairs are summed in float32 and, where a
block's sums overflow, again in float64; float64 sums that overflow are taken of the values times 1/8. Each
level spans the same physical box as the data (texture coordinates ``[0, 1]``), so a level draws with the
volume's own ``texture_to_object``; where a size is odd the coarse voxels are up to half a fine voxel wider
than the data's. Levels are previews: the final render draws the data.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["MIN_EDGE", "coarser_levels", "empty_level", "factor_for_budget", "halve", "level_dtype",
           "level_shape"]

#: The pyramid stops once a level's largest edge is at most this many voxels.
MIN_EDGE = 16
#: Accumulators that hold a sum of 8 values exactly (wider whole numbers: float64, or exactly ``_exact_means``).
_SUM_DTYPE = {1: np.int16, 2: np.int32}


def level_dtype(dtype) -> np.dtype:
    """Storage dtype of the levels of data of ``dtype``: one that holds the data's values and their means.

    >>> level_dtype(np.uint16), level_dtype(np.int64), level_dtype(np.float16), level_dtype(">f8")
    (dtype('uint16'), dtype('int64'), dtype('float32'), dtype('float64'))
    """
    dtype = np.dtype(dtype).newbyteorder("=")
    if dtype == np.bool_:
        return np.dtype(np.uint8)
    return dtype if dtype.kind in "iu" or (dtype.kind == "f" and dtype.itemsize > 4) else np.dtype(np.float32)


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


def _block_sums(block: np.ndarray, acc) -> np.ndarray:
    sums = block
    for axis in range(3):
        sums = _pair_sum(sums, axis, acc)
    return sums


def _block_counts(shape) -> np.ndarray:
    """Voxels in each ``2 x 2 x 2`` block (1, 2, 4 or 8), broadcastable to the level's shape."""
    counts = np.ones((1, 1, 1), np.int8)
    for axis, n in enumerate(shape):
        per_axis = np.full(-(-n // 2), 2, np.int8)
        if n % 2:
            per_axis[-1] = 1
        counts = counts * per_axis.reshape([-1 if a == axis else 1 for a in range(3)])
    return counts


def _float_means(block: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Block means of float data, finite wherever the data is (a sum may overflow, a mean never does)."""
    acc = block.dtype.newbyteorder("=") if block.dtype.itemsize > 4 else np.dtype(np.float32)
    try:
        with np.errstate(over="raise"):  # the hardware's overflow flag: no pass over the data to find out
            sums = _block_sums(block, acc)
    except FloatingPointError:
        if acc.itemsize == 4:  # float64 holds float32 values exactly and their sums far finer than float32
            return _block_sums(block, np.float64) / counts
        # 8 values of v / 8 sum without overflow; v / 8 is exact but for |v| < 2^-1019 (up to 3 bits lost there)
        return _block_sums(block * acc.type(0.125), acc) * (acc.type(8) / counts).astype(acc)
    return sums / counts.astype(acc)


def _exact_means(block: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Block means of 64-bit integers rounded to the nearest (ties to even) exactly, in the block's dtype.

    Each value is ``8 * (v >> 3) + (v & 7)``: the sums of ``v >> 3`` fit the dtype (at most 8 values of at most
    2^60 or 2^61) and the sums of ``v & 7`` are small, so nothing is rounded before the mean's own rounding.
    """
    dtype = block.dtype
    high = _block_sums(block >> 3, dtype)
    low = _block_sums((block & 7).astype(np.int16), np.int16)
    whole, part = np.divmod(low, counts.astype(np.int16))
    base = high * (8 // counts).astype(dtype) + whole.astype(dtype)
    up = (2 * part > counts) | ((2 * part == counts) & (base & 1 == 1))
    return base + up.astype(dtype)  # base + 1 fits: part > 0 only where whole < 7


def halve(block: np.ndarray, dtype=None) -> np.ndarray:
    """Means of the ``2 x 2 x 2`` blocks of ``block`` (partial blocks at its far edges averaged as they are).

    >>> halve(np.arange(8, dtype=np.uint8).reshape(2, 2, 2)).tolist()
    [[[4]]]
    >>> halve(np.arange(3, dtype=np.float32).reshape(1, 1, 3)).tolist()
    [[[0.5, 2.0]]]
    >>> bool(halve(np.full((2, 2, 2), 3e38, np.float32)) == np.float32(3e38)), halve(np.full((1, 1, 2), 1e300))
    (True, array([[[1.e+300]]]))
    """
    dtype = level_dtype(block.dtype) if dtype is None else np.dtype(dtype)
    if block.dtype == np.bool_:
        block = block.view(np.uint8)
    counts = _block_counts(block.shape)
    if block.dtype.kind in "iu" and block.dtype.itemsize == 8 and dtype.kind in "iu":
        return _exact_means(block.astype(block.dtype.newbyteorder("="), copy=False), counts).astype(dtype)
    if block.dtype.kind in "iu":  # sums exact in the accumulator (float64: 8 values of up to 32 bits)
        mean = _block_sums(block, _SUM_DTYPE.get(block.dtype.itemsize, np.float64)) / counts.astype(np.float32)
    else:
        mean = _float_means(block, counts)
    if dtype.kind in "iu":
        mean = np.rint(mean)
    return mean.astype(dtype, copy=False)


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
