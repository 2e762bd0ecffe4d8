"""GPU uploads: the volume as a 3D texture, the LUT and the derived tables as 1D/2D/3D textures, and reading
a ``gpu.types.Buffer`` back into numpy. Needs a GPU context (``gpu`` is imported where a texture is made); no bpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.streaming import release_pages
from ..core.texture_formats import StoragePlan, plan_for_array, staging_float32

__all__ = ["GpuVolume", "GpuLut", "upload_volume", "upload_lut", "upload_preintegration", "upload_gradient_table",
           "upload_scene_depth", "upload_occupancy", "buffer_to_array"]


def _linear_clamped(texture) -> None:
    """Linear filtering, clamp to edge, where the API allows it (5.3); on 5.0 the shaders filter
    by hand (``VOLRAY_MANUAL_FILTER``) and the default sampler already clamps to edge."""
    if hasattr(texture, "filter_mode"):
        texture.filter_mode(True)
        texture.extend_mode("EXTEND")


def buffer_to_array(buffer, shape, copy: bool = True) -> np.ndarray:
    """numpy copy of a ``gpu.types.Buffer`` in its memory order (``copy=False``: a view that keeps the
    buffer alive, for a buffer nothing writes to again, such as a fresh ``read_color`` result).

    ``np.asarray`` of a multi-dimensional Buffer permutes values on bpy 5.0 (right on 5.3), so
    the buffer is flattened first, which is right on both.
    """
    buffer.dimensions = int(np.prod(shape))
    array = np.asarray(buffer, dtype=np.float32).reshape(shape)
    return array.copy() if copy else array


@dataclass
class GpuVolume:
    """A volume uploaded as a 3D texture, with the map from stored texels to data units
    (``data = stored * scale + offset``; ``plan`` says how exact it is)."""

    texture: object
    scale: float
    offset: float
    texture_format: str
    shape_zyx: tuple
    gpu_bytes: int
    plan: StoragePlan = None


@dataclass
class GpuLut:
    texture: object
    domain: tuple
    size: int


def upload_volume(array: np.ndarray, plan: StoragePlan | None = None) -> GpuVolume:
    """Upload at the values' precision (``core.texture_formats``: R8 / R16 / R32F, offset and scaled into the
    format); ``plan`` defaults to the array's own (one streaming pass over it). Bricks of one volume pass the
    whole volume's plan. The float32 staging copy is written straight into the GPU buffer and dies here; a
    memory-mapped ``array`` (a brick of a file) gives its pages back after the copy."""
    import gpu

    plan = plan_for_array(array) if plan is None else plan
    nz, ny, nx = array.shape
    buffer = gpu.types.Buffer("FLOAT", array.size)
    staging_float32(array, plan, out=np.asarray(buffer))
    release_pages(array)
    texture = gpu.types.GPUTexture((nx, ny, nz), format=plan.texture_format, data=buffer)
    del buffer
    _linear_clamped(texture)
    return GpuVolume(texture, plan.scale, plan.offset, plan.texture_format, array.shape,
                     array.size * plan.bytes_per_voxel, plan)


def upload_lut(table: np.ndarray, domain) -> GpuLut:
    """1D RGBA32F table: rgb = colour, a = extinction per world unit (docs/CONVENTIONS.md)."""
    import gpu

    table = np.ascontiguousarray(table, dtype=np.float32)
    if table.ndim != 2 or table.shape[1] != 4 or table.shape[0] < 2:
        raise ValueError(f"LUT must have shape (N >= 2, 4), got {table.shape}")
    buffer = gpu.types.Buffer("FLOAT", table.size, table.ravel())
    texture = gpu.types.GPUTexture(table.shape[0], format="RGBA32F", data=buffer)
    _linear_clamped(texture)
    return GpuLut(texture, (float(domain[0]), float(domain[1])), table.shape[0])


def upload_preintegration(table) -> GpuLut:
    """``N x 3`` RGBA32F texture of a ``PreintegrationTable`` (x = LUT entry, y = row: prefix sums, their
    rounding remainders, the entries; ``docs/CONVENTIONS.md``), read with texelFetch: no filtering."""
    import gpu

    rgba = table.as_rgba32()  # (3, N, 4): rows are the texture's y
    n = rgba.shape[1]
    return GpuLut(gpu.types.GPUTexture((n, 3), format="RGBA32F", data=gpu.types.Buffer("FLOAT", rgba.size,
                                                                                       rgba.ravel())),
                  (table.lo, table.hi), n)


def upload_gradient_table(factors: np.ndarray):
    """R32F 1D texture of gradient-opacity factors (``draw_items.bake_gradient_table``)."""
    import gpu

    data = np.ascontiguousarray(factors, dtype=np.float32)
    return gpu.types.GPUTexture(data.size, format="R32F", data=gpu.types.Buffer("FLOAT", data.size, data))


def upload_scene_depth(depth: np.ndarray):
    """R32F texture of a window-space depth buffer ``[H, W]`` in [0, 1] (1 = nothing drawn)."""
    import gpu

    height, width = depth.shape
    data = np.ascontiguousarray(depth, dtype=np.float32).ravel()
    texture = gpu.types.GPUTexture((width, height), format="R32F", data=gpu.types.Buffer("FLOAT", data.size, data))
    return texture


def upload_occupancy(occupancy: np.ndarray):
    """3D R8 texture of the macro cells' distance to a visible one (``core.skipping.empty_distance`` / 255: 0 on
    the visible cells), read with texelFetch (no filtering) by skipping_lib.glsl."""
    import gpu

    from ..core import skipping

    cz, cy, cx = occupancy.shape
    distance = skipping.empty_distance(occupancy, skipping.EMPTY_DISTANCE_CAP)
    data = (distance.astype(np.float32) / np.float32(255.0)).ravel()  # R8: k / 255, read back as k
    texture = gpu.types.GPUTexture((cx, cy, cz), format="R8", data=gpu.types.Buffer("FLOAT", data.size, data))
    return texture
