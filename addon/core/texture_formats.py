"""GPU storage of voxel data at the precision it has (pure, no bpy).

8-bit integers go to R8, 16-bit integers to R16 (normalised), everything else to R32F. The
shader maps the stored value back to data units with ``data = stored * scale + offset``,
which is exact for the integer formats, so windowing stays in the shader and changing the
window never re-uploads.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["StoragePlan", "plan_storage", "staging_float32"]


@dataclass(frozen=True)
class StoragePlan:
    """How one volume is stored on the GPU.

    >>> plan_storage(np.dtype(np.int16))
    StoragePlan(texture_format='R16', scale=65535.0, offset=-32768.0, bytes_per_voxel=2)
    """

    texture_format: str
    scale: float
    offset: float
    bytes_per_voxel: int

    def to_stored(self, values: np.ndarray) -> np.ndarray:
        """Inverse of the shader's map, in float64 (for tests and for the staging copy)."""
        return (np.asarray(values, dtype=np.float64) - self.offset) / self.scale


_INTEGER_PLANS = {
    np.dtype(np.bool_): StoragePlan("R8", 255.0, 0.0, 1),
    np.dtype(np.uint8): StoragePlan("R8", 255.0, 0.0, 1),
    np.dtype(np.int8): StoragePlan("R8", 255.0, -128.0, 1),
    np.dtype(np.uint16): StoragePlan("R16", 65535.0, 0.0, 2),
    np.dtype(np.int16): StoragePlan("R16", 65535.0, -32768.0, 2),
}


def plan_storage(dtype) -> StoragePlan:
    """Texture format and value map for an array dtype (byte order does not matter).

    >>> plan_storage(np.dtype('>u2')).texture_format
    'R16'
    >>> plan_storage(np.dtype(np.float64)).texture_format
    'R32F'
    """
    dtype = np.dtype(dtype).newbyteorder("=")
    if dtype == np.dtype(np.bool_):
        return _INTEGER_PLANS[dtype]
    plan = _INTEGER_PLANS.get(dtype)
    # 32-bit integers and float64 lose digits in R32F beyond 2^24 / float32 precision;
    # that is the texture's limit, stated in the README.
    return plan if plan is not None else StoragePlan("R32F", 1.0, 0.0, 4)


def staging_float32(array: np.ndarray, plan: StoragePlan, chunk_voxels: int = 1 << 22) -> np.ndarray:
    """Float32 copy in the stored units, filled in chunks so no float64 copy of the volume exists.

    ``gpu.types.GPUTexture`` accepts only FLOAT buffers, whatever the texture format, so this
    transient copy is unavoidable; the caller frees it right after the upload.

    >>> staging_float32(np.array([[[0, 255]]], np.uint8), plan_storage(np.uint8)).tolist()
    [0.0, 1.0]
    """
    flat = np.ascontiguousarray(array).reshape(-1)
    out = np.empty(flat.size, dtype=np.float32)
    inv_scale = 1.0 / plan.scale
    for start in range(0, flat.size, chunk_voxels):
        block = flat[start:start + chunk_voxels].astype(np.float64)
        out[start:start + chunk_voxels] = (block - plan.offset) * inv_scale
    return out
