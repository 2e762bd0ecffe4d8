"""Empty-space skipping: a macro-cell min/max grid per volume and a TF-dependent occupancy.

Pure numpy. The min/max grid is built once per volume; the occupancy (which cells the TF
makes visible at all) is rebuilt whenever the TF or window changes, in microseconds to
milliseconds, from a range-maximum query over the LUT's extinction.

A macro cell ``(a, b, c)`` covers texture coordinates ``[a B / n, min((a + 1) B, n) / n]`` per
axis. Trilinear reconstruction anywhere in that region reads voxels ``a B - 1 .. (a + 1) B``
(clamped), so the cell's range is taken over that widened footprint: every reconstructed
value inside the cell lies in ``[min, max]``. A cell whose whole value range has zero
extinction contributes exactly nothing, so skipping it changes no pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MacroGrid", "build_macro_grid", "occupancy", "occupied_bounds", "range_max_table", "empty_distance",
           "EMPTY_DISTANCE_CAP", "MAX_MACRO_CELLS", "macro_cell_for"]

#: The largest distance ``empty_distance`` gives: farther cells get this, less than theirs (safe: a smaller empty
#: cube). It bounds the build to 16 growth passes (under 0.05 s for a 128^3 grid) and still passes 31 cells a lookup.
EMPTY_DISTANCE_CAP = 16

#: The most cells a macro grid gets: its occupancy and distance field are rebuilt on every TF edit, about 24 ms for
#: 2^18 cells on this machine (a 512^3 volume at 8-voxel cells, the largest grid a fixed size of 8 gave).
MAX_MACRO_CELLS = 1 << 18
#: The finest macro cell: 2 voxels, whose trilinear footprint (4 voxels a side) still leaves most cells of a
#: sparse volume empty.
MIN_MACRO_CELL = 2


def macro_cell_for(shape, max_cells: int = MAX_MACRO_CELLS) -> int:
    """The macro-cell size (voxels, a power of two) for a volume of ``shape`` (zyx): the smallest from
    ``MIN_MACRO_CELL`` whose grid has at most ``max_cells`` cells. Finer cells find more of the empty space, and
    the march's cost per segment does not grow with them (on llvmpipe every lane runs the lookup in every
    iteration): with skipping, cells of 2 voxels take 0.67x the time of cells of 8 on the benchmark's sparse smoke
    (56 x 64 x 64) and 0.74x on the CT phantom (96 x 80 x 64), and the same on a dense volume (384 x 384, step 1/2:
    ``tools/bench/skipping_speed.py --alt cell8=gpu_shaders:8``).

    >>> macro_cell_for((56, 64, 64)), macro_cell_for((189, 233, 197)), macro_cell_for((512, 512, 512))
    (2, 4, 8)
    >>> macro_cell_for((2048, 2048, 2048))
    32
    """
    cell = MIN_MACRO_CELL
    while int(np.prod([-(-int(n) // cell) for n in shape])) > max_cells:
        cell *= 2
    return cell


@dataclass(frozen=True)
class MacroGrid:
    """Per-macro-cell minimum and maximum (data units), shape ``(cz, cy, cx)``, float64 (float32 would merge the
    values of offset data, such as int32 values near 2^30, and hide cells the TF shows)."""

    minimum: np.ndarray
    maximum: np.ndarray
    cell: int

    @property
    def shape_xyz(self) -> tuple:
        cz, cy, cx = self.minimum.shape
        return cx, cy, cz


def _axis_reduce(array: np.ndarray, axis: int, cell: int, reducer) -> np.ndarray:
    """Reduce along one axis over each cell's widened footprint [aB - 1, (a + 1)B] (clamped)."""
    n = array.shape[axis]
    cells = -(-n // cell)
    starts = np.clip(np.arange(cells) * cell - 1, 0, n - 1)
    ends = np.clip((np.arange(cells) + 1) * cell, 0, n - 1)  # inclusive
    # reduceat over [start, end + 1); footprints overlap by two voxels, so reduce twice:
    # once over the cell's own voxels, then merge each cell with its neighbours' edge voxels.
    own = reducer.reduceat(array, np.arange(cells) * cell, axis=axis)
    lower = np.take(array, starts, axis=axis)
    upper = np.take(array, ends, axis=axis)
    return reducer(reducer(own, lower), upper)


def build_macro_grid(array: np.ndarray, cell: int = 8) -> MacroGrid:
    """Min/max over each macro cell's trilinear footprint, computed in the data's dtype.

    >>> a = np.zeros((4, 4, 4), np.uint8); a[3, 3, 3] = 9
    >>> g = build_macro_grid(a, cell=2)
    >>> g.maximum[:, :, :].astype(int).tolist()
    [[[0, 0], [0, 0]], [[0, 0], [0, 9]]]
    >>> g2 = build_macro_grid(a, cell=3)  # the footprint reaches one voxel into the next cell
    >>> g2.maximum.astype(int).ravel().tolist()
    [9, 9, 9, 9, 9, 9, 9, 9]
    """
    if cell < 1:
        raise ValueError(f"macro-cell size must be >= 1 voxel, got {cell}")
    lo = hi = np.ascontiguousarray(array)
    for axis in range(3):
        lo = _axis_reduce(lo, axis, cell, np.minimum)
        hi = _axis_reduce(hi, axis, cell, np.maximum)
    return MacroGrid(lo.astype(np.float64), hi.astype(np.float64), cell)


def range_max_table(values: np.ndarray) -> list:
    """Sparse table for O(1) range-maximum queries: level j holds max over windows of 2^j."""
    levels = [np.asarray(values, dtype=np.float64)]
    width = 1
    while 2 * width <= len(values):
        prev = levels[-1]
        levels.append(np.maximum(prev[:-width], prev[width:]))
        width *= 2
    return levels


def _range_max(levels: list, first: np.ndarray, last: np.ndarray) -> np.ndarray:
    length = last - first + 1
    level = np.floor(np.log2(length)).astype(np.intp)
    out = np.empty(first.shape, dtype=np.float64)
    for j in np.unique(level):
        sel = level == j
        table = levels[j]
        out[sel] = np.maximum(table[first[sel]], table[last[sel] - (1 << j) + 1])
    return out


def occupancy(grid: MacroGrid, lut_kappa: np.ndarray, lut_domain) -> np.ndarray:
    """1 where the TF gives any extinction over the cell's value range, else 0 (uint8, zyx).

    The LUT is linear between entries at ``lo + i / (N - 1) (hi - lo)`` and clamped outside,
    so the largest extinction over ``[vmin, vmax]`` is the largest entry from
    ``floor(i(vmin))`` to ``ceil(i(vmax))``.

    >>> g = MacroGrid(np.array([[[0.0, 5.0]]], np.float32), np.array([[[1.0, 6.0]]], np.float32), 8)
    >>> occupancy(g, np.array([0.0, 0.0, 0.0, 2.0]), (0.0, 6.0)).tolist()
    [[[0, 1]]]
    """
    kappa = np.asarray(lut_kappa, dtype=np.float64)
    n = kappa.size
    lo, hi = float(lut_domain[0]), float(lut_domain[1])
    scale = (n - 1) / (hi - lo) if hi > lo else 0.0

    def index(v, rounding):
        pos = np.clip((v.astype(np.float64) - lo) * scale, 0.0, n - 1)
        return np.clip(rounding(pos).astype(np.intp), 0, n - 1)

    first = index(grid.minimum.ravel(), np.floor)
    last = np.maximum(index(grid.maximum.ravel(), np.ceil), first)
    visible = _range_max(range_max_table(kappa), first, last) > 0.0
    return visible.reshape(grid.minimum.shape).astype(np.uint8)


def empty_distance(occupancy_grid: np.ndarray, cap: int = EMPTY_DISTANCE_CAP) -> np.ndarray:
    """Chebyshev distance in cells from each macro cell to the nearest visible one (0 on the visible cells, at most
    ``cap``; ``cap`` everywhere when none is visible), uint8 zyx. Around a cell at distance ``k >= 1`` the cube of
    ``2k - 1`` cells per axis is all empty: the shader passes over it with one lookup.

    >>> occ = np.zeros((1, 1, 6), np.uint8); occ[0, 0, 1] = 1
    >>> empty_distance(occ).ravel().tolist()
    [1, 0, 1, 2, 3, 4]
    >>> empty_distance(occ, cap=2).ravel().tolist()
    [1, 0, 1, 2, 2, 2]
    """
    near = np.asarray(occupancy_grid, dtype=bool)
    distance = np.full(near.shape, cap, dtype=np.uint8)
    distance[near] = 0
    for k in range(1, cap):  # grow the visible cells by one cell (a 3 x 3 x 3 max, one axis at a time) per k
        if near.all() or not near.any():
            break
        grown = near.copy()
        for axis in range(3):
            step = grown.copy()
            lead = [slice(None)] * 3
            lag = [slice(None)] * 3
            lead[axis], lag[axis] = slice(1, None), slice(None, -1)
            step[tuple(lag)] |= grown[tuple(lead)]
            step[tuple(lead)] |= grown[tuple(lag)]
            grown = step
        distance[grown & ~near] = k
        near = grown
    return distance


def occupied_bounds(occupancy_grid: np.ndarray, cell: int, shape_zyx) -> tuple:
    """Texture-space box ``(lo_xyz, hi_xyz)`` around the visible macro cells; empty box if none.

    >>> occ = np.zeros((2, 2, 2), np.uint8); occ[1, 0, 1] = 1
    >>> occupied_bounds(occ, 4, (6, 8, 8))
    ((0.5, 0.0, 0.6666666666666666), (1.0, 0.5, 1.0))
    """
    nz, ny, nx = shape_zyx
    z, y, x = np.nonzero(occupancy_grid)
    if x.size == 0:
        return (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)
    n = np.array([nx, ny, nz], dtype=np.float64)
    lo = np.array([x.min(), y.min(), z.min()]) * cell / n
    hi = np.minimum((np.array([x.max(), y.max(), z.max()]) + 1) * cell, n) / n
    return tuple(lo.tolist()), tuple(hi.tolist())


def proxy_faces(occupancy_grid: np.ndarray, cell: int, shape_zyx) -> np.ndarray:
    """Triangles (texture coordinates, ``(T, 3, 3)`` float32) of the faces between visible macro
    cells and empty cells or the outside, each wound so its normal points out of the visible
    region: rasterising the front faces gives every ray its first visible cell (object-order
    empty-space skipping).

    >>> occ = np.zeros((1, 1, 2), np.uint8); occ[0, 0, 0] = 1
    >>> proxy_faces(occ, 4, (4, 4, 8)).shape   # one cube: 6 faces, 12 triangles
    (12, 3, 3)
    """
    occ = np.asarray(occupancy_grid, dtype=bool)
    nz, ny, nx = shape_zyx
    n = np.array([nx, ny, nz], dtype=np.float64)
    cz, cy, cx = occ.shape
    edges = [np.minimum(np.arange(c + 1) * cell, size) / size for c, size in zip((cx, cy, cz), n)]
    padded = np.pad(occ, 1)
    quads = []
    for axis in range(3):  # axis in xyz; the array is zyx
        arr_axis = 2 - axis
        for side in (-1, 1):
            neighbour = np.roll(padded, -side, axis=arr_axis)[1:-1, 1:-1, 1:-1]
            kz, ky, kx = np.nonzero(occ & ~neighbour)
            if kx.size == 0:
                continue
            idx = np.stack([kx, ky, kz], axis=1)
            quads.append(_face_quads(idx, axis, side, edges))
    if not quads:
        return np.zeros((0, 3, 3), np.float32)
    q = np.concatenate(quads)  # (F, 4, 3), counter-clockwise seen from outside
    return np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]).astype(np.float32)


def _face_quads(idx: np.ndarray, axis: int, side: int, edges) -> np.ndarray:
    """Quads of the ``side`` face along ``axis`` of cells ``idx`` (x, y, z), outward-facing CCW."""
    u, v = [a for a in range(3) if a != axis]
    plane = edges[axis][idx[:, axis] + (1 if side > 0 else 0)]
    u0, u1 = edges[u][idx[:, u]], edges[u][idx[:, u] + 1]
    v0, v1 = edges[v][idx[:, v]], edges[v][idx[:, v] + 1]
    corners = [(u0, v0), (u1, v0), (u1, v1), (u0, v1)]
    # (u, v, axis) is right-handed for axis x (y, z) and z (x, y); for y, (x, z) is left-handed.
    right_handed = axis != 1
    if (side > 0) != right_handed:
        corners = corners[::-1]
    quad = np.zeros((len(idx), 4, 3))
    for k, (cu, cv) in enumerate(corners):
        quad[:, k, axis] = plane
        quad[:, k, u] = cu
        quad[:, k, v] = cv
    return quad
