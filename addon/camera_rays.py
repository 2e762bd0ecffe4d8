"""Pixel rays as affine functions of NDC, computed in float64 for the shader."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["NdcRayBasis", "as_matrix", "ndc_ray_basis", "unproject"]


def as_matrix(m) -> np.ndarray:
    """float64 numpy copy of a 4x4 matrix given as rows (``mathutils.Matrix``, lists, arrays).

    >>> as_matrix([[1, 0], [0, 2]]).tolist()
    [[1.0, 0.0], [0.0, 2.0]]
    """
    return np.array([list(row) for row in m], dtype=np.float64)


def unproject(view_projection_inverse: np.ndarray, ndc_xyz) -> np.ndarray:
    """World point of an NDC point: homogeneous inverse projection with the divide.

    >>> unproject(np.eye(4), [0.5, -0.5, 1.0])
    array([ 0.5, -0.5,  1. ])
    """
    p = view_projection_inverse @ np.append(np.asarray(ndc_xyz, dtype=np.float64), 1.0)
    return p[:3] / p[3]


@dataclass(frozen=True)
class NdcRayBasis:
    """``near(x, y) = n0 + x nx + y ny`` and ``far - near = d0 + x dx + y dy`` for NDC (x, y).

    Both are exactly affine in NDC for perspective and orthographic projections, because each
    is the unprojection of a plane of constant NDC depth.
    """

    near: tuple
    direction: tuple


def ndc_ray_basis(view, projection) -> NdcRayBasis:
    """Affine ray basis for a camera (Blender view matrix and OpenGL-style projection).

    >>> b = ndc_ray_basis(np.eye(4), np.eye(4))
    >>> [v.tolist() for v in b.direction]
    [[0.0, 0.0, 2.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    """
    inv = np.linalg.inv(np.asarray(projection, dtype=np.float64) @ np.asarray(view, dtype=np.float64))

    def plane(z):
        p0 = unproject(inv, (0.0, 0.0, z))
        return p0, unproject(inv, (1.0, 0.0, z)) - p0, unproject(inv, (0.0, 1.0, z)) - p0

    near = plane(-1.0)
    far = plane(1.0)
    direction = tuple(f - n for f, n in zip(far, near))
    return NdcRayBasis(near=near, direction=direction)
