"""Volume data as VolRay's core sees it: a dense array plus its physical placement."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["VolumeData", "index_to_object_matrix", "texture_to_index_matrix"]


def index_to_object_matrix(spacing, origin=(0.0, 0.0, 0.0), direction=None) -> np.ndarray:
    """4x4 matrix mapping index coordinates ``(i, j, k, 1)`` to object space.

    ``object = direction @ diag(spacing) @ index + origin`` (NRRD / MetaImage convention).

    >>> index_to_object_matrix((2.0, 1.0, 0.5), (1.0, 0.0, 0.0)) @ [1, 1, 1, 1]
    array([3. , 1. , 0.5, 1. ])
    """
    spacing = np.asarray(spacing, dtype=np.float64)
    if spacing.shape != (3,) or not np.all(np.isfinite(spacing)) or np.any(spacing <= 0):
        raise ValueError(f"spacing must be three positive finite numbers, got {spacing.tolist()}")
    m = np.eye(4)
    d = np.eye(3) if direction is None else np.asarray(direction, dtype=np.float64)
    m[:3, :3] = d @ np.diag(spacing)
    m[:3, 3] = np.asarray(origin, dtype=np.float64)
    return m


def texture_to_index_matrix(shape_zyx) -> np.ndarray:
    """4x4 matrix mapping texture coordinates ``[0, 1]^3`` to index coordinates.

    The texture box ``[0, 1]`` spans index ``[-0.5, n - 0.5]`` (cell-centred voxels).

    >>> texture_to_index_matrix((4, 2, 8)) @ [0.5, 0.5, 0.5, 1]
    array([3.5, 0.5, 1.5, 1. ])
    """
    nz, ny, nx = shape_zyx
    m = np.eye(4)
    m[:3, :3] = np.diag([nx, ny, nz]).astype(np.float64)
    m[:3, 3] = -0.5
    return m


@dataclass
class VolumeData:
    """A dense scalar volume indexed ``[z, y, x]`` with its index-to-object transform.

    Attributes
    ----------
    array : ndarray
        Shape ``(nz, ny, nx)``, C order, stored at the precision it has (uint8, uint16, float32 ...).
    index_to_object : ndarray
        4x4 float64, maps ``(i, j, k, 1)`` to object space (see ``index_to_object_matrix``).
    source : str
        Where the data came from (path or description), for messages.
    """

    array: np.ndarray
    index_to_object: np.ndarray = field(default_factory=lambda: np.eye(4))
    source: str = ""

    def __post_init__(self):
        if self.array.ndim != 3 or min(self.array.shape) < 1:
            raise ValueError(f"volume array must be 3D with every size >= 1, got shape {self.array.shape}")

    @property
    def shape_xyz(self) -> tuple[int, int, int]:
        nz, ny, nx = self.array.shape
        return nx, ny, nz

    @property
    def spacing(self) -> np.ndarray:
        """Length of each index axis in object units (x, y, z)."""
        return np.linalg.norm(self.index_to_object[:3, :3], axis=0)

    @property
    def texture_to_object(self) -> np.ndarray:
        return self.index_to_object @ texture_to_index_matrix(self.array.shape)
