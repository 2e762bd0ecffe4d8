"""Camera math: OpenGL-style matrices, per-pixel rays and a robust ray/box slab test.

Pure numpy, float64. Conventions (docs/CONVENTIONS.md): row 0 of an image is the bottom row,
pixel centres at NDC ``(col + 0.5) / W * 2 - 1``, rays start at the near-plane point and ``t`` is
the world distance from it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "NdcRayBasis",
    "SAFE_RECIPROCAL_TINY",
    "as_matrix",
    "look_at",
    "matrix_text",
    "ndc_ray_basis",
    "origin_fraction",
    "orthographic_matrix",
    "parse_matrix",
    "perspective_matrix",
    "pixel_rays",
    "ray_box_intersect",
    "safe_reciprocal",
    "unproject",
    "world_rays_to_texture",
]

#: Direction components smaller than this are replaced by +-this before taking the reciprocal.
#: 1e-30 keeps ``(box - origin) / d`` finite in float32 too (extents up to ~1e8) while being far
#: below any real direction component, so no 0 * inf = NaN can arise in the slab test.
SAFE_RECIPROCAL_TINY = 1e-30


def perspective_matrix(fov_y, aspect, near, far) -> np.ndarray:
    """OpenGL perspective projection (eye -> clip), NDC z in [-1, 1], camera looking down -z.

    Parameters
    ----------
    fov_y : float
        Full vertical field of view in radians.
    aspect : float
        Width / height.
    near, far : float
        Positive distances of the clip planes, ``near < far``.

    Returns
    -------
    ndarray, shape (4, 4)

    Examples
    --------
    >>> p = perspective_matrix(np.pi / 2, 1.0, 1.0, 10.0)
    >>> v = p @ [0.0, 0.0, -1.0, 1.0]
    >>> float(v[2] / v[3])
    -1.0
    """
    if not 0 < near < far:
        raise ValueError(f"need 0 < near < far, got near={near}, far={far}")
    f = 1.0 / np.tan(0.5 * fov_y)
    m = np.zeros((4, 4))
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def orthographic_matrix(scale_y, aspect, near, far) -> np.ndarray:
    """OpenGL orthographic projection; ``scale_y`` is the full visible height in eye units.

    Examples
    --------
    >>> o = orthographic_matrix(2.0, 2.0, 0.0, 4.0)
    >>> (o @ [2.0, 1.0, -4.0, 1.0]).tolist()
    [1.0, 1.0, 1.0, 1.0]
    """
    if not near < far:
        raise ValueError(f"need near < far, got near={near}, far={far}")
    m = np.eye(4)
    m[0, 0] = 2.0 / (scale_y * aspect)
    m[1, 1] = 2.0 / scale_y
    m[2, 2] = -2.0 / (far - near)
    m[2, 3] = -(far + near) / (far - near)
    return m


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """View matrix (world -> eye) of a camera at ``eye`` looking at ``target`` (gluLookAt).

    Examples
    --------
    >>> v = look_at([0, 0, 5], [0, 0, 0], up=[0, 1, 0])
    >>> (v @ [0.0, 0.0, 0.0, 1.0]).tolist()
    [0.0, 0.0, -5.0, 1.0]
    """
    eye = np.asarray(eye, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - eye
    forward /= np.linalg.norm(forward)
    side = np.cross(forward, np.asarray(up, dtype=np.float64))
    norm = np.linalg.norm(side)
    if norm < 1e-12:
        raise ValueError("up vector is parallel to the viewing direction; pick another up")
    side /= norm
    true_up = np.cross(side, forward)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = side, true_up, -forward
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def pixel_rays(view, projection, width, height, rows=None):
    """World-space ray of every pixel centre: origin on the near plane, unit direction.

    Parameters
    ----------
    view, projection : array_like, shape (4, 4)
        World -> eye and eye -> clip matrices.
    width, height : int
        Image size; row 0 is the bottom row.
    rows : slice, optional
        Only these rows of the image (for an image integrated in bands); the same rays as in the whole image.

    Returns
    -------
    origins, dirs : ndarray, shape (height, width, 3) (the selected rows only, with ``rows``)

    Examples
    --------
    >>> o, d = pixel_rays(look_at([0, 0, 5], [0, 0, 0], [0, 1, 0]), orthographic_matrix(2, 1, 1, 9), 2, 2)
    >>> o[0, 0].tolist(), d[0, 0].tolist()
    ([-0.5, -0.5, 4.0], [0.0, 0.0, -1.0])
    """
    inverse = np.linalg.inv(np.asarray(projection, dtype=np.float64) @ np.asarray(view, dtype=np.float64))
    x = (np.arange(width) + 0.5) / width * 2.0 - 1.0
    y = ((np.arange(height) + 0.5) / height * 2.0 - 1.0)[slice(None) if rows is None else rows]
    ndc_x, ndc_y = np.meshgrid(x, y)  # [row, col], row 0 = bottom (y = -1 side)

    def unproject(z):
        ndc = np.stack([ndc_x, ndc_y, np.full_like(ndc_x, z), np.ones_like(ndc_x)], axis=-1)
        world = ndc @ inverse.T
        return world[..., :3] / world[..., 3:]

    near = unproject(-1.0)
    far = unproject(1.0)
    dirs = far - near
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    return near, dirs


def safe_reciprocal(d):
    """``1 / d`` with components below ``SAFE_RECIPROCAL_TINY`` replaced by +-tiny (zero -> +tiny).

    Examples
    --------
    >>> (safe_reciprocal([2.0, 0.0, -0.0]) * [1, 1e-30, 1e-30]).round(12).tolist()
    [0.5, 1.0, 1.0]
    """
    d = np.asarray(d, dtype=np.float64)
    # ``d >= 0`` is True for -0.0, so both zeros map to +tiny: a ray lying in a slab's min plane is
    # inside it and one in the max plane is outside, the same rule whatever the sign of zero.
    tiny = np.where(d >= 0.0, SAFE_RECIPROCAL_TINY, -SAFE_RECIPROCAL_TINY)
    return 1.0 / np.where(np.abs(d) < SAFE_RECIPROCAL_TINY, tiny, d)


def ray_box_intersect(origins, dirs, box_min=(0.0, 0.0, 0.0), box_max=(1.0, 1.0, 1.0)):
    """Slab test of rays ``o + t d`` against an axis-aligned box, in whatever space o, d are given.

    Robust for axis-parallel and grazing rays (safe reciprocal, no NaN). A ray lying exactly in a
    face plane follows the rule of ``safe_reciprocal``: min faces belong to the box, max faces do
    not (measure-zero cases; both give finite, NaN-free results).

    Parameters
    ----------
    origins, dirs : array_like, shape (..., 3)
        Ray origins and directions (directions need not be unit: t is in units of ``|d|``).
    box_min, box_max : array_like, shape (3,)

    Returns
    -------
    t_enter : ndarray, shape (...)
        Entry parameter clamped to ``>= 0`` (a ray starting inside enters at 0); 0 where missed.
    t_exit : ndarray, shape (...)
        Exit parameter; 0 where missed.
    hit : ndarray of bool, shape (...)
        ``t_exit > t_enter``.

    Examples
    --------
    >>> t0, t1, hit = ray_box_intersect([[-1.0, 0.5, 0.5], [0.0, 0.0, 0.5]], [[1.0, 0, 0], [1.0, 0, 0]])
    >>> t0.tolist(), t1.tolist(), hit.tolist()
    ([1.0, 0.0], [2.0, 1.0], [True, True])
    """
    origins = np.asarray(origins, dtype=np.float64)
    inv = safe_reciprocal(dirs)
    t_a = (np.asarray(box_min, dtype=np.float64) - origins) * inv
    t_b = (np.asarray(box_max, dtype=np.float64) - origins) * inv
    t_enter = np.maximum(np.max(np.minimum(t_a, t_b), axis=-1), 0.0)
    t_exit = np.min(np.maximum(t_a, t_b), axis=-1)
    hit = t_exit > t_enter
    return np.where(hit, t_enter, 0.0), np.where(hit, t_exit, 0.0), hit


def world_rays_to_texture(origins, dirs, texture_to_world):
    """Texture-space rays with the same parameter: ``tex(t) = o_tex + t d_tex`` for world distance t.

    The direction is mapped but not renormalised, so a non-uniformly scaled or rotated object
    keeps world distances along the world ray (CONVENTIONS.md).

    Parameters
    ----------
    origins, dirs : array_like, shape (..., 3)
        World-space rays (``dirs`` unit length for t to be a world distance).
    texture_to_world : array_like, shape (4, 4)
        Affine map from texture coordinates ``[0, 1]^3`` to world space.

    Returns
    -------
    o_tex, d_tex : ndarray, shape (..., 3)

    Examples
    --------
    >>> m = np.diag([2.0, 4.0, 1.0, 1.0])
    >>> o, d = world_rays_to_texture([[0.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]], m)
    >>> d.tolist()
    [[0.0, 0.25, 0.0]]
    """
    m = np.asarray(texture_to_world, dtype=np.float64)
    if m.shape != (4, 4) or not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError("texture_to_world must be an affine 4x4 matrix (last row 0 0 0 1)")
    inverse = np.linalg.inv(m)
    o_tex = np.asarray(origins, dtype=np.float64) @ inverse[:3, :3].T + inverse[:3, 3]
    d_tex = np.asarray(dirs, dtype=np.float64) @ inverse[:3, :3].T
    return o_tex, d_tex


# -- the shader's rays: affine in NDC, computed in float64 --------------------------------------------


def as_matrix(m) -> np.ndarray:
    """float64 numpy copy of a 4x4 matrix given as rows (``mathutils.Matrix``, lists, arrays).

    >>> as_matrix([[1, 0], [0, 2]]).tolist()
    [[1.0, 0.0], [0.0, 2.0]]
    """
    return np.array([list(row) for row in m], dtype=np.float64)


def matrix_text(matrix) -> str:
    """A 4x4 matrix as header text: 16 numbers, row-major, each written with ``repr`` so it reads back exactly.

    The camera of every frame is stored this way (``volray.view_matrix``, ``volray.projection_matrix``, and the
    volume's ``volray.texture_to_world``), so an image can be rendered again from its file alone.

    >>> text = matrix_text(np.diag([0.1, 1 / 3, 2.0, 1.0]))
    >>> text.split()[:2], text.split()[5]
    (['0.1', '0.0'], '0.3333333333333333')
    >>> bool(np.array_equal(parse_matrix(text), np.diag([0.1, 1 / 3, 2.0, 1.0])))
    True
    """
    values = np.asarray(matrix, dtype=np.float64)
    if values.shape != (4, 4):
        raise ValueError(f"expected a 4x4 matrix, got shape {values.shape}")
    return " ".join(repr(float(v)) for v in values.ravel())


def parse_matrix(text: str) -> np.ndarray:
    """The 4x4 float64 matrix of ``matrix_text`` (row-major)."""
    values = np.array([float(v) for v in str(text).split()], dtype=np.float64)
    if values.size != 16:
        raise ValueError(f"expected 16 numbers for a 4x4 matrix, got {values.size}")
    return values.reshape(4, 4)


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


def origin_fraction(basis: NdcRayBasis, point) -> float:
    """Where the rays' parameter origin goes: the fraction ``mu`` of the way from the near to the far plane at
    which the central ray passes closest to ``point`` (a volume's centre), in [0, 1].

    Every pixel's ray point ``near + mu (far - near)`` lies on one plane of constant depth (near and far are),
    so it is affine in NDC like both, and t measured from it stays small across the volume: float32 then keeps
    the chords' digits (t measured from the near plane loses ``|t| * 2^-24`` in every entry and exit).

    >>> b = ndc_ray_basis(np.eye(4), np.eye(4))  # near z = -1, far z = 1
    >>> origin_fraction(b, (0.0, 0.0, 0.5)), origin_fraction(b, (0.0, 0.0, 7.0))
    (0.75, 1.0)
    """
    n0, d0 = np.asarray(basis.near[0], np.float64), np.asarray(basis.direction[0], np.float64)
    length2 = float(d0 @ d0)
    if not length2 > 0.0:
        return 0.0
    return float(np.clip((np.asarray(point, np.float64) - n0) @ d0 / length2, 0.0, 1.0))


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
