"""Clip planes and a crop box: the cuts of one volume's rays, the same on the GPU and in the reference (pure numpy).

A ``Clipping`` holds world-space cuts; ``texture_cuts`` maps them into the volume's texture space (where the
shader's ray lives, with the same parameter t: world distance), and ``clip_interval`` cuts each ray's interval
``[t_start, t_end]`` to them exactly as ``gpu_shaders/clip_lib.glsl`` does. Conventions: docs/CONVENTIONS.md,
"Clipping".

* A plane ``(a, b, c, d)`` keeps the points with ``a x + b y + c z + d >= 0`` (its normal ``(a, b, c)`` points
  into the kept side; points on the plane are kept).
* The crop box is ``box_to_world``: an affine map of the unit cube ``[0, 1]^3`` onto the box (any rotation,
  scale or shear), so an object's bounds and a voxel-index box are one kind of box. It keeps its inside, or with
  ``box_outside`` its outside: then the box's chord is a *gap* in the ray's interval, which leaves up to two pieces
  (``split_interval``), each marched and integrated exactly and joined front to back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import safe_reciprocal

__all__ = ["MAX_CLIP_PLANES", "CROP_FACE_TOLERANCE", "Clipping", "box_chord", "crop_gap", "box_from_bounds",
           "box_from_index", "clip_interval", "plane_from_matrix", "plane_from_point_normal", "split_interval",
           "texture_cuts"]

#: Most clip planes per volume (the shader's uniform array ``clip_planes`` has this many entries).
MAX_CLIP_PLANES = 8
#: The padding of unused plane slots: ``0 x + 1 >= 0`` keeps everything, exactly.
_KEEP_ALL = (0.0, 0.0, 0.0, 1.0)


def _rows(matrix) -> tuple:
    return tuple(tuple(float(v) for v in row) for row in np.asarray(matrix, dtype=np.float64))


@dataclass(frozen=True)
class Clipping:
    """World-space cuts of one volume (hashable: the frame cache keys uniform blocks by them).

    ``planes``: up to ``MAX_CLIP_PLANES`` tuples ``(a, b, c, d)``; ``box``: the rows of ``box_to_world``, or None;
    ``box_outside``: the box keeps its outside (cuts a hole) instead of its inside.
    """

    planes: tuple = ()
    box: tuple | None = None
    box_outside: bool = False

    def __post_init__(self):
        if len(self.planes) > MAX_CLIP_PLANES:
            raise ValueError(f"at most {MAX_CLIP_PLANES} clip planes per volume, got {len(self.planes)}")
        if self.box_outside and self.box is None:
            raise ValueError("box_outside needs a crop box")

    @property
    def active(self) -> bool:
        return bool(self.planes) or self.box is not None

    @property
    def cuts_hole(self) -> bool:
        """The crop box keeps its outside: rays may have two kept pieces (the shader's 'crop_outside' feature)."""
        return self.box is not None and self.box_outside


def plane_from_point_normal(point, normal) -> tuple:
    """The world plane through ``point`` keeping the side ``normal`` points to.

    >>> plane_from_point_normal((0, 0, 2), (0, 0, 5))
    (0.0, 0.0, 1.0, -2.0)
    """
    n = np.asarray(normal, dtype=np.float64)
    length = float(np.linalg.norm(n))
    if not (np.isfinite(length) and length > 0.0):
        raise ValueError(f"a clip plane's normal must be a non-zero finite vector, got {tuple(normal)}")
    n = n / length
    return (*(float(v) for v in n), float(-n @ np.asarray(point, dtype=np.float64)))


def plane_from_matrix(matrix_world, keep_positive: bool = True) -> tuple:
    """The local XY plane of an object (an Empty), keeping the side its local Z axis points to (or the other).

    The plane ``z_local >= 0`` in world space is row 2 of ``inverse(matrix_world)`` (planes map with the inverse
    transpose), so a scaled or sheared empty still cuts at its XY plane.

    >>> m = np.eye(4); m[:3, 3] = (1, 2, 3)
    >>> plane_from_matrix(m), plane_from_matrix(m, keep_positive=False)
    ((0.0, 0.0, 1.0, -3.0), (-0.0, -0.0, -1.0, 3.0))
    """
    m = np.asarray(matrix_world, dtype=np.float64)
    if abs(np.linalg.det(m[:3, :3])) < 1e-300:
        raise ValueError("the clip object's transform is degenerate (zero scale)")
    plane = np.linalg.inv(m)[2]
    plane = plane / np.linalg.norm(plane[:3])
    return tuple(float(v) for v in (plane if keep_positive else -plane))


def box_from_bounds(matrix_world, lo, hi) -> tuple:
    """``box_to_world`` of an object's local bounds ``[lo, hi]`` (its bounding box, rotated with the object).

    >>> box_from_bounds(np.eye(4), (-1, -1, -1), (1, 1, 1))[0]
    (2.0, 0.0, 0.0, -1.0)
    """
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if not np.all(hi > lo):
        raise ValueError(f"the crop box is empty: bounds {tuple(lo)} .. {tuple(hi)}")
    unit_to_local = np.diag([*(hi - lo), 1.0])
    unit_to_local[:3, 3] = lo
    box = np.asarray(matrix_world, dtype=np.float64) @ unit_to_local
    if abs(np.linalg.det(box[:3, :3])) < 1e-300:
        raise ValueError("the crop object's transform is degenerate (zero scale)")
    return _rows(box)


def box_from_index(lo_ijk, hi_ijk, index_to_world) -> tuple:
    """``box_to_world`` of a box in voxel index coordinates (voxel centres at integers; the volume is
    ``-0.5 .. n - 0.5``)."""
    return box_from_bounds(index_to_world, lo_ijk, hi_ijk)


def texture_cuts(clipping: Clipping | None, texture_to_world) -> tuple[np.ndarray, np.ndarray]:
    """The cuts in texture space: ``planes`` ``(MAX_CLIP_PLANES, 4)`` (unused slots keep everything) and
    ``texture_to_box`` (4x4; the identity without a box: the texture box itself, which cuts nothing).

    A world plane ``P`` keeps ``P . (T p) >= 0`` for texture points p, so its texture-space plane is ``P T``
    (the inverse transpose of world_to_texture); it is scaled to a unit normal, so float32 keeps its digits.
    """
    t2w = np.asarray(texture_to_world, dtype=np.float64)
    planes = np.tile(np.asarray(_KEEP_ALL), (MAX_CLIP_PLANES, 1))
    box = np.eye(4)
    if clipping is not None:
        for i, plane in enumerate(clipping.planes):
            p = np.asarray(plane, dtype=np.float64) @ t2w
            planes[i] = p / np.linalg.norm(p[:3])
        if clipping.box is not None:
            box = np.linalg.inv(np.asarray(clipping.box, dtype=np.float64)) @ t2w
    return planes, box


def box_chord(o_tex, d_tex, texture_to_box):
    """``(t_enter, t_exit)`` of texture-space rays in the box ``texture_to_box`` maps onto ``[0, 1]^3`` (the shader's
    ``ray_aabb``: the entry clamped to ``t >= 0``; no chord where ``t_exit <= t_enter``)."""
    box = np.asarray(texture_to_box, dtype=np.float64)
    o_box = np.asarray(o_tex, dtype=np.float64) @ box[:3, :3].T + box[:3, 3]
    inv = safe_reciprocal(np.asarray(d_tex, dtype=np.float64) @ box[:3, :3].T)
    t_a, t_b = (0.0 - o_box) * inv, (1.0 - o_box) * inv
    return np.maximum(np.max(np.minimum(t_a, t_b), axis=-1), 0.0), np.min(np.maximum(t_a, t_b), axis=-1)


#: A point this close to a crop box's faces (in the box's own units, its edges 1) counts as inside it where a box
#: kept outside splits a ray (``crop_gap``): far above float32's rounding of a point on a shared face (1e-7), far
#: below any box anyone draws on purpose.
CROP_FACE_TOLERANCE = 1e-5


def crop_gap(o_tex, d_tex, t_start, t_end, texture_to_box):
    """The gap a crop box kept outside takes out of the intervals ``[t_start, t_end]``: the box's chord
    (``box_chord``), reaching back to ``t_start`` where the ray enters there inside the box (its faces grown by
    ``CROP_FACE_TOLERANCE``), and on to ``t_end`` where it leaves inside it. A box sharing the volume's faces then
    keeps no sliver of a few ulps in front of or behind it, which MIP and MinIP would draw as a full pixel.

    >>> box = np.diag([2.0, 1.0, 1.0, 1.0])  # texture x in [0, 1/2] -> the box's [0, 1]
    >>> o, d = np.array([[0.25, -1.0, 0.5]] * 2), np.array([[0.0, 1.0, 0.0]] * 2)
    >>> crop_gap(o, d, np.array([1.0 - 1e-6, 0.5]), np.array([2.0, 2.0]), box)  # enters 1e-6 before the box, 0.5
    (array([0.999999, 1.      ]), array([2., 2.]))
    """
    o_tex, d_tex = np.asarray(o_tex, dtype=np.float64), np.asarray(d_tex, dtype=np.float64)
    t0, t1 = np.asarray(t_start, dtype=np.float64), np.asarray(t_end, dtype=np.float64)
    g0, g1 = box_chord(o_tex, d_tex, texture_to_box)
    chord = g0 < g1
    g0 = np.where(chord & _in_box(o_tex + t0[..., None] * d_tex, texture_to_box), np.minimum(g0, t0), g0)
    g1 = np.where(chord & _in_box(o_tex + t1[..., None] * d_tex, texture_to_box), np.maximum(g1, t1), g1)
    return g0, g1


def _in_box(points_tex, texture_to_box) -> np.ndarray:
    box = np.asarray(texture_to_box, dtype=np.float64)
    q = points_tex @ box[:3, :3].T + box[:3, 3]
    return np.all((q >= -CROP_FACE_TOLERANCE) & (q <= 1.0 + CROP_FACE_TOLERANCE), axis=-1)


def clip_interval(o_tex, d_tex, t_start, t_end, planes, texture_to_box, box_outside=False):
    """Cut the intervals ``[t_start, t_end]`` of texture-space rays ``o + t d`` to ``texture_cuts``' planes and box.

    Returns ``(t_start, t_end, hit)`` like ``camera.ray_box_intersect`` (zeros where nothing is left). The rule is
    the shader's: per plane ``t = -(P.o + P_w) / (P.d)`` with the safe reciprocal; a plane facing along the ray
    (``P.d >= 0``, zero included) moves the start, one facing against it the end. With ``box_outside`` the box
    cuts nothing here: its chord is the gap ``split_interval`` takes out.

    >>> planes, box = texture_cuts(Clipping(((-1.0, 0.0, 0.0, 0.25),)), np.eye(4))
    >>> clip_interval(np.array([[-1.0, 0.5, 0.5]]), np.array([[1.0, 0, 0]]), np.array([1.0]), np.array([2.0]),
    ...               planes, box)
    (array([1.]), array([1.25]), array([ True]))
    """
    o_tex, d_tex = np.asarray(o_tex, dtype=np.float64), np.asarray(d_tex, dtype=np.float64)
    t0, t1 = np.array(t_start, dtype=np.float64), np.array(t_end, dtype=np.float64)
    for plane in np.asarray(planes, dtype=np.float64):
        num = o_tex @ plane[:3] + plane[3]
        den = d_tex @ plane[:3]
        t = -num * safe_reciprocal(den)
        t1 = np.where(den < 0.0, np.minimum(t1, t), t1)
        t0 = np.where(den < 0.0, t0, np.maximum(t0, t))
    if not box_outside:
        box_in, box_out = box_chord(o_tex, d_tex, texture_to_box)
        t0, t1 = np.maximum(t0, box_in), np.minimum(t1, box_out)
    hit = t1 > t0
    return np.where(hit, t0, 0.0), np.where(hit, t1, 0.0), hit


def split_interval(t_start, t_end, gap_start, gap_end):
    """The pieces of ``[t_start, t_end]`` outside the gap ``(gap_start, gap_end)`` (none where the gap is empty):
    ``(first, second)``, each a ``(start, end)`` pair of arrays, empty where ``end <= start``. As the shader's
    ``main()`` splits a ray at a crop box kept outside: the first piece ends at the gap's entry, the second starts
    at its exit, and without a gap the first piece is the whole interval.

    >>> split_interval(np.array([0.0, 0.0]), np.array([4.0, 4.0]), np.array([1.0, 5.0]), np.array([3.0, 6.0]))
    ((array([0., 0.]), array([1., 4.])), (array([3., 4.]), array([4., 4.])))
    """
    t0, t1 = np.asarray(t_start, dtype=np.float64), np.asarray(t_end, dtype=np.float64)
    g0, g1 = np.asarray(gap_start, dtype=np.float64), np.asarray(gap_end, dtype=np.float64)
    gap = (g0 < g1) & (g0 < t1) & (g1 > t0)
    first_end = np.where(gap, np.minimum(t1, g0), t1)
    second_start = np.where(gap, np.maximum(t0, g1), t1)
    return (t0, first_end), (second_start, t1)
