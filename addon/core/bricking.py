"""Splitting volumes past the GPU's texture limit or memory budget into bricks (pure, no bpy).

A brick *owns* a box of voxel cells of the volume and *loads* that box widened by an overlap,
so every sample whose segment front lies in the owned box (and its trilinear footprint,
gradient stencil and pre-integration back sample) reads only loaded voxels. The shader
integrates exactly the segments whose front lies in the brick's owned box, on the volume's
global segment grid, so the bricked image equals the unbricked one up to float rounding.

Bricks form a rectilinear grid. Front-to-back order for any camera: sort by
``sum_axis |c_axis - e_axis|`` with ``c`` the brick's grid coordinate and ``e`` the camera's
(clamped to the grid): along any ray, every face crossing moves one axis away from the camera,
so the key strictly increases along the ray.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["GL_MIN_MAX_3D_TEXTURE_SIZE", "Brick", "plan_bricks", "brick_overlap", "brick_order_keys",
           "downsample_factor", "downsample_mean"]

#: OpenGL 4.5 guarantees at least this GL_MAX_3D_TEXTURE_SIZE; Blender's Python API exposes no
#: query for the 3D limit, so this is the size VolRay can rely on everywhere.
GL_MIN_MAX_3D_TEXTURE_SIZE = 2048


@dataclass(frozen=True)
class Brick:
    """One brick, in voxel indices (x, y, z): owned cells ``[own_lo, own_hi)``, loaded ``[load_lo, load_hi)``."""

    grid_index: tuple
    own_lo: tuple
    own_hi: tuple
    load_lo: tuple
    load_hi: tuple

    @property
    def load_shape_zyx(self) -> tuple:
        return tuple(int(h - lo) for lo, h in zip(self.load_lo[::-1], self.load_hi[::-1]))

    def slices(self) -> tuple:
        """numpy slices of the loaded voxels in an array indexed [z, y, x]."""
        return tuple(slice(lo, hi) for lo, hi in zip(self.load_lo[::-1], self.load_hi[::-1]))

    def owned_texture_box(self, shape_zyx) -> tuple:
        """The owned cells in the whole volume's texture coordinates (voxel i spans [i, i+1) / n)."""
        n = np.array(shape_zyx[::-1], dtype=np.float64)
        return tuple((np.array(self.own_lo) / n).tolist()), tuple((np.array(self.own_hi) / n).tolist())

    def texture_map(self, shape_zyx) -> tuple:
        """``(scale, offset)`` per axis: brick texture coordinate = global * scale + offset.

        >>> b = Brick((0, 0, 0), (4, 0, 0), (8, 2, 2), (2, 0, 0), (10, 2, 2))
        >>> b.texture_map((2, 2, 10))
        ((1.25, 1.0, 1.0), (-0.25, 0.0, 0.0))
        """
        n = np.array(shape_zyx[::-1], dtype=np.float64)
        m = np.array(self.load_hi, dtype=np.float64) - np.array(self.load_lo, dtype=np.float64)
        return tuple((n / m).tolist()), tuple((-np.array(self.load_lo) / m).tolist())


def brick_overlap(step_voxels: float, gradient: bool = True) -> int:
    """Voxels loaded beyond the owned box: 1 for trilinear, 1 more for the gradient stencil, and
    the step for a pre-integrated segment's back sample.

    >>> brick_overlap(0.5), brick_overlap(2.0, gradient=False)
    (3, 3)
    """
    return 1 + (1 if gradient else 0) + int(math.ceil(step_voxels))


def _axis_cuts(n: int, limit: int, overlap: int) -> list:
    """Owned intervals along one axis so that each loaded interval fits ``limit`` voxels."""
    if n <= limit:
        return [(0, n)]
    own = limit - 2 * overlap
    if own < 1:
        raise ValueError(f"a brick of at most {limit} voxels cannot hold the {overlap}-voxel overlap on both sides")
    count = math.ceil(n / own)
    edges = np.linspace(0, n, count + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def plan_bricks(shape_zyx, bytes_per_voxel: int, max_texture_size: int = GL_MIN_MAX_3D_TEXTURE_SIZE,
                brick_budget_bytes: int | None = None, overlap: int = 3) -> list:
    """Bricks for a volume: one brick when it fits, else a grid where every loaded box fits both
    the texture size limit and (if given) the per-brick byte budget.

    >>> [b.own_lo for b in plan_bricks((4, 4, 20), 1, max_texture_size=12, overlap=2)]
    [(0, 0, 0), (7, 0, 0), (13, 0, 0)]
    """
    shape_xyz = tuple(int(s) for s in shape_zyx[::-1])
    if min(shape_xyz) < 1:
        raise ValueError(f"volume must have every size >= 1, got {shape_xyz}")
    limit = int(max_texture_size)
    while True:
        cuts = [_axis_cuts(n, limit, overlap) for n in shape_xyz]
        bricks = _bricks_from_cuts(cuts, shape_xyz, overlap)
        largest = max(int(np.prod(b.load_shape_zyx)) for b in bricks) * bytes_per_voxel
        if brick_budget_bytes is None or largest <= brick_budget_bytes:
            return bricks
        # Shrink the brick edge until the largest brick fits the budget.
        limit = max(2 * overlap + 1, int(limit * 0.8))
        if limit == 2 * overlap + 1 and largest > brick_budget_bytes:
            raise ValueError(f"a {brick_budget_bytes}-byte brick budget is too small for bricks with a "
                             f"{overlap}-voxel overlap; raise the GPU memory budget")


def _bricks_from_cuts(cuts, shape_xyz, overlap) -> list:
    bricks = []
    for iz, (z0, z1) in enumerate(cuts[2]):
        for iy, (y0, y1) in enumerate(cuts[1]):
            for ix, (x0, x1) in enumerate(cuts[0]):
                own_lo, own_hi = (x0, y0, z0), (x1, y1, z1)
                load_lo = tuple(max(0, a - overlap) for a in own_lo)
                load_hi = tuple(min(n, b + overlap) for b, n in zip(own_hi, shape_xyz))
                bricks.append(Brick((ix, iy, iz), own_lo, own_hi, load_lo, load_hi))
    return bricks


def brick_order_keys(bricks, camera_index_xyz) -> list:
    """Front-to-back keys (smaller first) for a camera at ``camera_index_xyz`` (volume index space).

    >>> bricks = plan_bricks((1, 1, 30), 1, max_texture_size=14, overlap=2)
    >>> brick_order_keys(bricks, (40.0, 0.0, 0.0)), brick_order_keys(bricks, (12.0, 0.0, 0.0))
    ([3, 2, 1], [1, 0, 1])
    """
    keys = [0] * len(bricks)
    for axis in range(3):
        starts = sorted({b.own_lo[axis] for b in bricks})
        ends = sorted({b.own_hi[axis] for b in bricks})
        # The camera's cell-centred index position; voxel i's cell spans [i - 0.5, i + 0.5).
        e_pos = camera_index_xyz[axis] + 0.5
        if e_pos < starts[0]:
            e = -1
        elif e_pos >= ends[-1]:
            e = len(starts)
        else:
            e = max(i for i, lo in enumerate(starts) if lo <= e_pos)
        for n, b in enumerate(bricks):
            keys[n] += abs(b.grid_index[axis] - e)
    return keys


def downsample_factor(shape_zyx, bytes_per_voxel: int, max_texture_size: int, budget_bytes: int | None) -> int:
    """Smallest integer factor that makes the volume one texture within the limits.

    >>> downsample_factor((100, 100, 300), 2, 128, None)
    3
    """
    f = max(1, math.ceil(max(shape_zyx) / max_texture_size))
    while budget_bytes is not None and math.prod(-(-s // f) for s in shape_zyx) * bytes_per_voxel > budget_bytes:
        f += 1
    return f


def downsample_mean(array: np.ndarray, factor: int) -> np.ndarray:
    """Block mean over ``factor^3`` blocks (partial blocks at the far edges averaged as they are), summed in float64
    (float32 sums overflow near 3.4e38) and kept in float64 where float32 cannot hold the means (float64 data,
    integers over 16 bits: 1e300, 2^30 + k), else float32, as the data is stored at the precision it has.

    >>> downsample_mean(np.arange(8, dtype=np.float32).reshape(2, 2, 2), 2).tolist()
    [[[3.5]]]
    >>> downsample_mean(np.full((2, 2, 2), 1e300), 2).tolist(), downsample_mean(np.full((2, 1, 1), 3e38, np.float32), 2)
    ([[[1e+300]]], array([[[3.e+38]]], dtype=float32))
    """
    if factor == 1:
        return array
    wide = array.dtype.itemsize > (2 if array.dtype.kind in "iub" else 4)
    out = array
    for axis in range(3):
        n = out.shape[axis]
        starts = np.arange(0, n, factor)
        sums = np.add.reduceat(out, starts, axis=axis, dtype=np.float64)  # no float64 copy of the whole array
        counts = np.minimum(starts + factor, n) - starts
        shape = [1, 1, 1]
        shape[axis] = len(counts)
        out = sums / counts.reshape(shape)
    return out if wide else out.astype(np.float32)
