"""Preparing a volume for drawing in one streaming pass with bounded memory (pure numpy, no bpy).

One pass over z-slabs of at most ``SLAB_BYTES`` of voxels gives everything the renderer derives from the data:
the value statistics the storage plan needs (``texture_formats.value_stats``), the macro-cell min/max grid of
empty-space skipping (``skipping.build_macro_grid``, bit for bit) and the first level of the resolution pyramid
(``core.pyramid``). Temporaries are a few slabs; a memory-mapped file's pages are handed back to the kernel after
each slab (``release_pages``), so its resident share stays one slab instead of growing to the whole file.

The pass is a generator (``prepare_steps``) yielding ``(voxels done, voxels in all)`` after each slab, so callers
report progress and can stop between slabs: the batch command's bar, ``RenderEngine.update_progress`` and the
import operator's modal timer (Esc) all drive the same generator. ``prepare_volume`` runs it to the end, calling
the ``progress`` callback (or the sink installed with ``reporting``) after each slab.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import mmap
from dataclasses import dataclass

import numpy as np

from . import pyramid as pyramid_levels
from .skipping import MacroGrid, macro_cell_for
from .texture_formats import StoragePlan, ValueStats, plan_storage, value_stats

__all__ = ["SLAB_BYTES", "STAGING_BYTES", "PreparationCancelled", "PreparedVolume", "prepare_steps",
           "prepare_volume", "release_pages", "reporting", "slab_ranges"]

#: Bytes of source voxels per slab of the pass: the pass's temporaries are a small multiple of this.
SLAB_BYTES = 32 << 20
#: Most bytes of the float32 copy one GPU upload needs (``gpu.types.GPUTexture`` takes FLOAT buffers only): a
#: texture with more voxels than ``STAGING_BYTES / 4`` is uploaded as bricks (``render.draw_items``).
STAGING_BYTES = 128 << 20

_sink: contextvars.ContextVar = contextvars.ContextVar("volray_preparation_sink", default=None)


class PreparationCancelled(Exception):
    """Raised by a progress callback (Esc in the import operator) to stop a preparation between slabs."""


@dataclass(frozen=True)
class PreparedVolume:
    """What one pass over a volume gives: the value statistics, their storage plan, the macro grid and the
    pyramid levels (``levels[0]`` is the 2x level; empty when the pass was asked for none)."""

    stats: ValueStats
    plan: StoragePlan
    macro_grid: MacroGrid
    levels: tuple = ()


@contextlib.contextmanager
def reporting(callback):
    """Send the progress of every preparation inside the ``with`` block to ``callback(done, total, text)``."""
    token = _sink.set(callback)
    try:
        yield
    finally:
        _sink.reset(token)


def release_pages(array) -> bool:
    """Hand a memory-mapped array's resident pages back to the kernel (they are read again from the page cache
    when touched); a no-op returning False for arrays that are not file mappings.

    >>> release_pages(np.zeros(4))
    False
    """
    base = array
    while base is not None and not isinstance(base, mmap.mmap):
        base = getattr(base, "base", None) if not isinstance(base, np.memmap) else getattr(base, "_mmap", None)
    if base is None or not hasattr(base, "madvise") or getattr(base, "closed", False):
        return False
    base.madvise(mmap.MADV_DONTNEED)
    return True


def slab_ranges(shape_zyx, itemsize: int, align: int, slab_bytes: int = SLAB_BYTES) -> list:
    """``(z0, z1)`` ranges of whole planes, ``align`` planes at a time, of about ``slab_bytes`` each.

    >>> slab_ranges((20, 4, 4), 1, 8, slab_bytes=64)
    [(0, 8), (8, 16), (16, 20)]
    """
    nz = int(shape_zyx[0])
    plane = max(1, math.prod(shape_zyx[1:]) * itemsize)
    planes = max(align, (slab_bytes // plane) // align * align)
    return [(z0, min(nz, z0 + planes)) for z0 in range(0, nz, planes)]


def _merge_stats(a: ValueStats | None, b: ValueStats) -> ValueStats:
    if a is None or not b.finite:
        return b if a is None else ValueStats(a.dtype, a.lo, a.hi, a.integral, a.float32_exact,
                                              a.nonfinite + b.nonfinite, a.int_range)
    if not a.finite:
        return ValueStats(b.dtype, b.lo, b.hi, b.integral, b.float32_exact, a.nonfinite + b.nonfinite, b.int_range)
    int_range = None
    if a.int_range is not None and b.int_range is not None:
        int_range = (min(a.int_range[0], b.int_range[0]), max(a.int_range[1], b.int_range[1]))
    return ValueStats(a.dtype, min(a.lo, b.lo), max(a.hi, b.hi), a.integral and b.integral,
                      a.float32_exact and b.float32_exact, a.nonfinite + b.nonfinite, int_range)


def _macro_cells_z(array, z0: int, z1: int, cell: int):
    """Min and max over the z footprints ``[aB - 1, (a + 1)B]`` of the cells starting in ``[z0, z1)``."""
    nz = array.shape[0]
    first, last = z0 // cell, -(-z1 // cell)
    lo = np.empty((last - first,) + array.shape[1:], array.dtype)
    hi = np.empty_like(lo)
    for n, a in enumerate(range(first, last)):
        planes = array[max(a * cell - 1, 0): min((a + 1) * cell, nz - 1) + 1]
        np.minimum.reduce(planes, axis=0, out=lo[n])
        np.maximum.reduce(planes, axis=0, out=hi[n])
    return lo, hi


def _strided_reduce(array: np.ndarray, axis: int, cell: int, reducer) -> np.ndarray:
    """``skipping._axis_reduce`` with the cells' own voxels reduced by ``cell`` strided passes instead of
    ``reduceat`` (several times faster on the last axis); the footprint's edge voxels are merged the same way."""
    n = array.shape[axis]
    cells = -(-n // cell)

    def along(index):
        key = [slice(None)] * array.ndim
        key[axis] = index
        return tuple(key)

    own = array[along(slice(0, None, cell))].copy()
    for k in range(1, cell):
        part = array[along(slice(k, None, cell))]
        head = own[along(slice(0, part.shape[axis]))]
        reducer(head, part, out=head)
    starts = np.clip(np.arange(cells) * cell - 1, 0, n - 1)
    ends = np.clip((np.arange(cells) + 1) * cell, 0, n - 1)
    reducer(own, np.take(array, starts, axis=axis), out=own)
    reducer(own, np.take(array, ends, axis=axis), out=own)
    return own


def _reduce_xy(cells_z: np.ndarray, cell: int, reducer) -> np.ndarray:
    """The y and x footprints of z-reduced cells: a slab's part of the grid, 1/cell^3 of its voxels."""
    for axis in (1, 2):
        cells_z = _strided_reduce(cells_z, axis, cell, reducer)
    return cells_z


def prepare_steps(array, cell: int | None = None, pyramid: bool = True, slab_bytes: int | None = None):
    """Generator of the pass: yields ``(voxels done, voxels in all)`` after each slab, returns a ``PreparedVolume``.
    ``cell``: the macro-cell size, default ``skipping.macro_cell_for`` the volume's shape.

    Slabs are whole multiples of ``cell`` planes (and even, for the pyramid's 2x2x2 blocks), so each macro cell
    and each pyramid block is reduced within one slab; the z footprint's extra plane on each side is read from
    the neighbouring slab, in place.
    """
    array = np.asarray(array) if not isinstance(array, np.ndarray) else array
    if array.ndim != 3 or min(array.shape) < 1:
        raise ValueError(f"volume array must be 3D with every size >= 1, got shape {array.shape}")
    cell = macro_cell_for(array.shape) if cell is None else cell
    align = cell if cell % 2 == 0 else 2 * cell
    ranges = slab_ranges(array.shape, array.dtype.itemsize, align, SLAB_BYTES if slab_bytes is None else slab_bytes)
    total = array.size
    stats = None
    lo_parts, hi_parts = [], []
    level1 = pyramid_levels.empty_level(array.shape, array.dtype) if pyramid else None
    yield 0, total
    for z0, z1 in ranges:
        slab = array[z0:z1]
        stats = _merge_stats(stats, value_stats(slab))
        lo, hi = _macro_cells_z(array, z0, z1, cell)
        lo_parts.append(_reduce_xy(lo, cell, np.minimum))
        hi_parts.append(_reduce_xy(hi, cell, np.maximum))
        del lo, hi
        if level1 is not None:
            level1[z0 // 2: -(-z1 // 2)] = pyramid_levels.halve(slab, level1.dtype)
        release_pages(array)
        yield z1 * (total // array.shape[0]), total
    grid = MacroGrid(np.concatenate(lo_parts).astype(np.float64), np.concatenate(hi_parts).astype(np.float64), cell)
    levels = pyramid_levels.coarser_levels(level1) if level1 is not None else ()
    return PreparedVolume(stats, plan_storage(array.dtype, stats), grid, levels)


def prepare_volume(array, cell: int | None = None, pyramid: bool = True, progress=None, text: str = "preparing",
                   slab_bytes: int | None = None) -> PreparedVolume:
    """Run the pass to the end; ``progress(done, total, text)`` (default: the ``reporting`` sink, if any) is called
    after each slab and may raise ``PreparationCancelled`` to stop it.

    >>> p = prepare_volume(np.arange(64, dtype=np.uint8).reshape(4, 4, 4), cell=2)
    >>> p.plan.texture_format, p.macro_grid.maximum.shape, [lv.shape for lv in p.levels]
    ('R8', (2, 2, 2), [(2, 2, 2)])
    """
    report = progress if progress is not None else _sink.get()
    steps = prepare_steps(array, cell, pyramid, slab_bytes)
    while True:
        try:
            done, total = next(steps)
        except StopIteration as finished:
            return finished.value
        if report is not None:
            try:
                report(done, total, text)
            except BaseException:
                steps.close()
                raise
