"""Float64 CPU renderers: the converged reference and the GPU's own discretisation.

Pure numpy. Both follow docs/CONVENTIONS.md: exact ray/box intersection with the texture box
``[0, 1]^3`` mapped to world, ``GL_LINEAR`` trilinear reconstruction with clamp to edge, world
distances along world rays, linear premultiplied RGBA output with row 0 at the bottom.

``render_reference`` integrates the continuous model. Each ray is cut where it crosses a plane of
voxel centres (index ``i = 0 .. n-1`` on each axis): between two cuts the trilinear field along the
ray is one cubic polynomial in ``t`` (clamp to edge included), so

* ``mip``, ``minip``, ``average`` and ``iso`` are exact per interval (cubic fitted through 4 samples,
  extrema from its derivative, mean from its integral, first crossing of the isovalue by bisection
  on a monotone piece), no refinement needed;
* ``composite`` cuts each interval further where the cubic has an extremum or an inflection and
  where it crosses a node at which the TF table bends (``Lut.lookup`` is linear in the value between
  nodes; an exactly linear node, or one with no extinction on either side, is no cut). On such a
  piece kappa and Chat are cubic in ``t``: the optical depth (a quartic) is integrated exactly, and
  the emission ``integral Chat dA`` (``dA = kappa exp(-tau) dt``) is ``Chat_mid A`` exactly plus the
  remainder ``integral (Chat - Chat_mid) dA``, integrated by the 7-point Kronrod rule; its difference
  to the embedded 3-point Gauss rule is the piece's error estimate. A piece whose estimate
  (attenuated by the light in front of it) is over its share of ``tolerance`` (by length) is
  bisected, up to ``max_substeps`` parts. The image is the Kronrod result; ``info.error_estimate``
  (per ray, the sum over its pieces; the largest over the rays) and ``info.converged`` report it.
  Pieces behind an optical depth of 50 are not integrated (their light is below 2e-22). A
  ``classify`` that is not a ``Lut.lookup`` is taken as smooth, except at the values of its optional
  ``knots`` attribute: its optical depth is integrated on the Kronrod nodes too (spectral, exact to
  degree 6), and the estimate includes the depth's. Rays go in chunks and pieces in batches sized by
  ``memory_mb``, so the working memory does not grow with the image (``render_reference`` makes its
  rays band by band).

``render_stepped`` reproduces the GPU's segments exactly (CONVENTIONS.md, "Segments"), with plain
midpoint sampling or a pre-integration table, in float64: its difference to the reference is the
discretisation error alone, its difference to a GPU image the float32 and texture-filtering error.

Both work on the data minus one origin near the values whose digits matter (``_value_origin``: the isovalue in
iso mode, else the low end of the TF window, else the data's value nearest 0), subtracted from each voxel before
the trilinear weights, with the TF window, the isovalue and the pre-integration table moved by it: data with a
large offset (``1e14 + v``) keep the digits of ``v``, which weighted sums of the raw values would round to units of
the offset's last place (and the fitted cubics amplify that). A plain callable ``classify`` gets data values
back, rounded once; ``info.scalar`` is in data units.

Output of the non-composite modes (alpha is 1 where the ray hits the box, 0 elsewhere):

* ``mip`` / ``minip``: ``rgb = Chat(v)`` of the largest / smallest value ``v`` along the ray;
* ``average``: ``rgb = Chat(mean)`` of the mean of the value over the chord (length weighted);
* ``iso``: ``rgb = Chat(isovalue) * |n . d|`` (two-sided headlight, ``n`` the normalised world
  gradient of the reconstructed field, unshaded where the gradient is 0) at the first point with
  value ``>= isovalue``; alpha 1 only where such a point exists; ``info.scalar`` is its depth ``t``.

Measured (2-core x86 CPU, numpy 2.5): 128 x 128 perspective rays through a 64^3 smooth volume
with a smooth TF (9630 rays hit): mip 1.1 s, average 1.2 s, iso 1.5 s; ``render_stepped`` at 0.5
voxel 0.9 s. Composite on the benchmark's CT phantom (96 x 80 x 64 int16, a 16384-entry LUT, 8071
rays hit at 128 x 128): 31 s, 45 M pieces, estimated error 8.5e-12, 220 MiB peak resident (the
sub-step refinement it replaced: 376 s, 5.1 GiB, unconverged at 2.5e-4).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .camera import pixel_rays, ray_box_intersect, safe_reciprocal, world_rays_to_texture
from .choices import RENDER_MODES, ids
from .clipping import clip_interval, crop_gap, split_interval, texture_cuts
from .preintegration import quarter_positions, segment_integral_sampled
from .segment_optics import composite_front_to_back, segment_opacity
from .transfer_function import Lut, TransferFunction

__all__ = [
    "KNOWN_MODES",
    "ReferenceSettings",
    "RenderInfo",
    "StepInfo",
    "render_rays_reference",
    "render_rays_stepped",
    "render_reference",
    "render_stepped",
    "sample_trilinear",
    "sample_trilinear_gradient",
]

KNOWN_MODES = ids(RENDER_MODES)
#: Points sampled per vectorised pass (bounds memory to some tens of MB).
_BATCH_POINTS = 1 << 19
#: Inverse Vandermonde matrix of the cubic through u = 0, 1/3, 2/3, 1 (coefficients a0..a3).
_CUBIC_FIT = np.linalg.inv(np.vander(np.linspace(0.0, 1.0, 4), 4, increasing=True))
_BISECTIONS = 60


def _check_mode(mode):
    if mode not in KNOWN_MODES:
        raise ValueError(f"unknown render mode {mode!r}; known modes are {', '.join(KNOWN_MODES)}")


@dataclass(frozen=True)
class ReferenceSettings:
    """Settings of ``render_reference``.

    Attributes
    ----------
    mode : str
        One of ``KNOWN_MODES``.
    tolerance : float
        Composite: largest estimated error of any ray (any RGBA channel) the integration may leave;
        pieces over their share are bisected.
    initial_substeps, max_substeps : int
        Composite: equal parts each piece (cell interval between TF-node crossings) is first cut into,
        and the most parts bisection may cut it into.
    isovalue : float
        Iso mode: data value of the surface.
    chunk_rays : int
        Most rays integrated together (fewer when ``memory_mb`` needs it).
    memory_mb : float
        Composite: working memory budget in MiB; rays and pieces are processed in batches that fit.
    """

    mode: str = "composite"
    tolerance: float = 1e-7
    initial_substeps: int = 1
    max_substeps: int = 64
    isovalue: float = 0.5
    chunk_rays: int = 2048
    memory_mb: float = 256.0

    def __post_init__(self):
        _check_mode(self.mode)
        if self.initial_substeps < 1 or self.max_substeps < self.initial_substeps:
            raise ValueError("need 1 <= initial_substeps <= max_substeps")
        if not self.memory_mb > 0:
            raise ValueError(f"memory_mb must be positive, got {self.memory_mb}")


@dataclass
class RenderInfo:
    """What ``render_reference`` did.

    Attributes
    ----------
    mode : str
    substeps : int
        Composite: most parts any piece was cut into (1 for the exact modes).
    converged : bool
        Composite: every ray's estimated error is within the tolerance.
    max_change : float
        Composite: largest change of any RGBA channel of any ray between the two quadrature orders
        (3-point Gauss to 7-point Kronrod) of the final pieces.
    error_estimate : float
        Composite: largest estimated error of any ray (the sum over its pieces of the Gauss-Kronrod
        differences, attenuated; an upper estimate of ``max_change``).
    tolerance : float
        Composite: the tolerance it was asked for.
    rays_hit : int
    samples : int
        Trilinear samples taken.
    pieces : int
        Composite: pieces integrated (after culling and bisection: counted when cut).
    evaluations : int
        Composite: quadrature nodes evaluated (a cubic and a TF lookup each, no trilinear sample).
    scalar : ndarray
        Per ray: max / min / mean value, iso depth (``inf`` where no surface), NaN where no hit;
        zeros for composite.
    """

    mode: str
    substeps: int = 1
    converged: bool = True
    max_change: float = 0.0
    error_estimate: float = 0.0
    tolerance: float = 0.0
    rays_hit: int = 0
    samples: int = 0
    pieces: int = 0
    evaluations: int = 0
    scalar: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass
class StepInfo:
    """What ``render_stepped`` did: step, segments (non-empty) and samples taken."""

    dt: float
    segments: int = 0
    samples: int = 0
    rays_hit: int = 0


# --------------------------------------------------------------------------------------------
# Reconstruction


def _trilinear_setup(shape_zyx, tex):
    n = np.array(shape_zyx[::-1])  # (nx, ny, nz)
    p_raw = tex * n - 0.5
    p = np.clip(p_raw, 0.0, n - 1)
    i0 = np.minimum(np.floor(p).astype(np.intp), np.maximum(n - 2, 0))
    i1 = np.minimum(i0 + 1, n - 1)
    return n, p_raw, i0, i1, p - i0


def _corners(flat, n, i0, i1):
    nx, ny = n[0], n[1]
    x = (i0[..., 0], i1[..., 0])
    y = (i0[..., 1] * nx, i1[..., 1] * nx)
    z = (i0[..., 2] * (nx * ny), i1[..., 2] * (nx * ny))
    # v[c] with c = (cz, cy, cx) bits, gathered from the flattened [z, y, x] array
    return {(cz, cy, cx): flat[z[cz] + y[cy] + x[cx]] for cz in (0, 1) for cy in (0, 1) for cx in (0, 1)}


def sample_trilinear(array, tex, shift=None):
    """Trilinear value at texture coordinates ``tex`` (``[..., 3]``, x y z), like ``GL_LINEAR`` + clamp.

    Index position ``p = u n - 0.5`` clamped to ``[0, n - 1]``, the 8 neighbours interpolated
    (CONVENTIONS.md). Float64.

    The voxels are interpolated relative to ``shift``, subtracted from each before the weights: the difference
    of nearby doubles is exact, so data with a large offset (``1e14 + v``) keep the digits of ``v``, which a
    weighted sum of the raw values rounds to units of the offset's last place. With a ``shift`` (a number, or
    one per point) the result is the value minus ``shift``; ``0`` interpolates the raw values. ``None`` (the
    default) interpolates relative to each point's first corner voxel and adds it back: the value in data
    units, rounded once.

    Examples
    --------
    >>> a = np.arange(2.0)[None, None, :]  # nx = 2: voxel centres at u = 0.25 and 0.75
    >>> sample_trilinear(a, [[0.0, 0.5, 0.5], [0.5, 0.5, 0.5], [0.75, 0.5, 0.5]]).tolist()
    [0.0, 0.5, 1.0]
    >>> b, tex = a + 1e14, [[0.3, 0.5, 0.5]]  # a tenth of the way; in data units 1e14 + 0.1 rounds to 1e14 + 6/64
    >>> round(float(sample_trilinear(b, tex, shift=1e14)[0]), 12), float(sample_trilinear(b, tex)[0] - 1e14)
    (0.1, 0.09375)
    """
    array = np.asarray(array, dtype=np.float64)
    n, _, i0, i1, f = _trilinear_setup(array.shape, np.asarray(tex, dtype=np.float64))
    v = _corners(array.reshape(-1), n, i0, i1)
    base = v[0, 0, 0] if shift is None else np.asarray(shift, dtype=np.float64)
    if shift is None or np.any(base != 0.0):
        v = {c: value - base for c, value in v.items()}
    fx, fy, fz = f[..., 0], f[..., 1], f[..., 2]

    def lerp(a, b, w):
        return a + (b - a) * w

    c00 = lerp(v[0, 0, 0], v[0, 0, 1], fx)
    c01 = lerp(v[0, 1, 0], v[0, 1, 1], fx)
    c10 = lerp(v[1, 0, 0], v[1, 0, 1], fx)
    c11 = lerp(v[1, 1, 0], v[1, 1, 1], fx)
    value = lerp(lerp(c00, c01, fy), lerp(c10, c11, fy), fz)
    return value + base if shift is None else value


def sample_trilinear_gradient(array, tex):
    """Gradient of the trilinear reconstruction with respect to index coordinates (x, y, z).

    The exact derivative of the interpolant of ``sample_trilinear``; 0 along an axis where the
    position is in the clamped border (the field is constant there) or the axis has one voxel.

    Examples
    --------
    >>> a = np.arange(4.0)[None, None, :] * 2.0
    >>> sample_trilinear_gradient(a, [[0.5, 0.5, 0.5], [0.01, 0.5, 0.5]]).tolist()
    [[2.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    """
    array = np.asarray(array, dtype=np.float64)
    n, p_raw, i0, i1, f = _trilinear_setup(array.shape, np.asarray(tex, dtype=np.float64))
    v = _corners(array.reshape(-1), n, i0, i1)
    fx, fy, fz = f[..., 0], f[..., 1], f[..., 2]
    w = {0: (1 - fx, 1 - fy, 1 - fz), 1: (fx, fy, fz)}
    gx = sum((v[cz, cy, 1] - v[cz, cy, 0]) * w[cy][1] * w[cz][2] for cz in (0, 1) for cy in (0, 1))
    gy = sum((v[cz, 1, cx] - v[cz, 0, cx]) * w[cx][0] * w[cz][2] for cz in (0, 1) for cx in (0, 1))
    gz = sum((v[1, cy, cx] - v[0, cy, cx]) * w[cx][0] * w[cy][1] for cy in (0, 1) for cx in (0, 1))
    grad = np.stack([gx, gy, gz], axis=-1)
    inside = (p_raw > 0.0) & (p_raw < n - 1)
    return np.where(inside, grad, 0.0)


# --------------------------------------------------------------------------------------------
# Rays through the volume


@dataclass
class _Rays:
    """Hit rays of one chunk in texture space, with their world-distance interval and, where a crop box keeps its
    outside, the gap its chord takes out of it (``core.clipping.split_interval``; None: no gap)."""

    o_tex: np.ndarray  # (R, 3)
    d_tex: np.ndarray  # (R, 3)
    t_start: np.ndarray  # (R,)
    t_end: np.ndarray  # (R,)
    gap: tuple | None = None  # (gap_start, gap_end), each (R,), inside [t_start, t_end] or empty

    def points(self, ray, t):
        """Texture coordinates of rays ``ray`` (shape of t without its last axes) at distances t."""
        extra = (None,) * (t.ndim - ray.ndim)
        return self.o_tex[ray][(..., *extra, slice(None))] + t[..., None] * self.d_tex[ray][(..., *extra, slice(None))]

    def subset(self, idx) -> "_Rays":
        gap = None if self.gap is None else (self.gap[0][idx], self.gap[1][idx])
        return _Rays(self.o_tex[idx], self.d_tex[idx], self.t_start[idx], self.t_end[idx], gap)

    def pieces(self):
        """The kept pieces ``(first, second)`` of every ray (``split_interval``; the second empty without a gap)."""
        if self.gap is None:
            return (self.t_start, self.t_end), (self.t_end, self.t_end)
        return split_interval(self.t_start, self.t_end, *self.gap)

    def kept_length(self) -> np.ndarray:
        (a0, a1), (b0, b1) = self.pieces()
        return np.maximum(a1 - a0, 0.0) + np.maximum(b1 - b0, 0.0)

    def in_gap(self, ray, t_a, t_b) -> np.ndarray:
        """Whether the pieces ``[t_a, t_b]`` of rays ``ray`` (cut at the gap's ends) lie in the gap."""
        if self.gap is None:
            return np.zeros(np.shape(t_a), dtype=bool)
        mid = 0.5 * (t_a + t_b)
        return (mid > self.gap[0][ray]) & (mid < self.gap[1][ray])


def _texture_rays(origins, dirs, texture_to_world, clipping=None, ray_end=None):
    """Texture-space rays (``_Rays``, all of them) and which hit: their interval in the box, cut by the clip planes
    and the crop box as the shader cuts it (``core.clipping``), so nothing clipped away is integrated. A crop box
    kept outside leaves the interval whole and sets the gap its chord takes out of it; a ray kept nowhere misses."""
    o_tex, d_tex = world_rays_to_texture(origins, dirs, texture_to_world)
    t_start, t_end, hit = ray_box_intersect(o_tex, d_tex)
    gap = None
    if clipping is not None and clipping.active:
        planes, box = texture_cuts(clipping, texture_to_world)
        t_start, t_end, hit = clip_interval(o_tex, d_tex, t_start, t_end, planes, box, clipping.cuts_hole)
        if clipping.cuts_hole:
            gap = crop_gap(o_tex, d_tex, t_start, t_end, box)
    if ray_end is not None:  # opaque geometry where the rays end (the final render's meshes), world distance
        t_end = np.minimum(t_end, ray_end)
        hit = hit & (t_end > t_start)
    rays = _Rays(o_tex, d_tex, np.where(hit, t_start, 0.0), np.where(hit, t_end, 0.0), gap)
    if gap is not None:
        hit = hit & (rays.kept_length() > 0.0)
    return rays, hit


def _sample_values(array, rays, ray, t, origin):
    """Trilinear values minus ``origin`` (``_value_origin``) of rays ``ray`` at distances ``t`` (same leading shape),
    batched."""
    flat_t = t.reshape(len(ray), -1)
    out = np.empty(flat_t.shape)
    rows = max(1, _BATCH_POINTS // max(flat_t.shape[1], 1))
    for r0 in range(0, len(ray), rows):
        sl = slice(r0, r0 + rows)
        out[sl] = sample_trilinear(array, rays.points(ray[sl], flat_t[sl]), shift=origin)
    return out.reshape(t.shape)


def _classify(classify, values):
    rgb, kappa = classify(values)
    rgb = np.broadcast_to(np.asarray(rgb, dtype=np.float64), values.shape + (3,))
    kappa = np.broadcast_to(np.asarray(kappa, dtype=np.float64), values.shape)
    return rgb, kappa


# --------------------------------------------------------------------------------------------
# Values relative to an origin near the data
#
# Data with a large offset (1e14 + v, v in a window of width 1) keep the digits of v only while nothing weighs
# or adds them at the offset's size: a weighted sum of the raw values is rounded to units of the offset's last
# place (1/64 at 1e14), and the cubics fitted through 4 samples amplify that some hundredfold. So the renderers
# work on the values minus one origin near the data, subtracted from each voxel before the weights
# (``sample_trilinear``'s shift: differences of nearby doubles are exact), with the classifier, the isovalue and
# the pre-integration table moved by the same origin; they add it back only to what they report in data units
# (``info.scalar`` of mip, minip and average).


def _window_lo(classify):
    """The low end of the window of a ``Lut.lookup`` or a ``TransferFunction.classify``, else None."""
    owner, func = getattr(classify, "__self__", None), getattr(classify, "__func__", None)
    if (isinstance(owner, Lut) and func is Lut.lookup) or (
            isinstance(owner, TransferFunction) and func is TransferFunction.classify):
        return float(owner.domain[0])
    return None


def _value_origin(array, classify, mode="composite", isovalue=0.5, table=None):
    """The value the renderers subtract from the data: one near the values whose digits matter.

    The isovalue in iso mode; else the low end of the window of ``table`` (a ``PreintegrationTable``) or of a
    ``Lut.lookup`` or ``TransferFunction.classify``; else the value in the data's range nearest 0 (other callables
    see data values, see ``_Shifted``). 0 where that is not finite. Data through a window starting at 0, or data
    including 0 classified by a plain callable, are not shifted at all.
    """
    if mode == "iso":
        anchor = isovalue
    elif table is not None:
        anchor = table.lo
    else:
        anchor = _window_lo(classify)
    if anchor is None:
        anchor = 0.0
        if array.size:
            flat = array.reshape(-1)
            anchor = np.clip(0.0, np.fmin.reduce(flat), np.fmax.reduce(flat))  # NaN ignored; all NaN: NaN
    anchor = float(anchor)
    return anchor if np.isfinite(anchor) else 0.0


class _Shifted:
    """A callable ``classify`` of values given relative to ``origin``: they are added back (rounded once, to the
    data's own precision) before it sees them; its ``knots`` (data values) are moved with them."""

    def __init__(self, classify, origin):
        self.classify, self.origin = classify, origin
        knots = getattr(classify, "knots", None)
        if knots is not None:
            self.knots = np.asarray(knots, dtype=np.float64) - origin

    def __call__(self, values):
        return self.classify(np.asarray(values, dtype=np.float64) + self.origin)


def _relative(classify, origin):
    """``classify`` of values relative to ``origin``: a ``Lut.lookup`` or ``TransferFunction.classify`` with its
    window moved by ``-origin`` (exact where the window is near the origin: it stays a table lookup), any other
    callable through ``_Shifted``."""
    if origin == 0.0 or classify is None:
        return classify
    if _window_lo(classify) is not None:
        owner = classify.__self__
        lo, hi = owner.domain
        moved = (lo - origin, hi - origin)
        if isinstance(owner, TransferFunction):
            return replace(owner, domain=moved).classify
        if moved[1] > moved[0]:  # the window keeps its width (not lost in rounding far from the origin)
            return Lut(table=owner.table, domain=moved).lookup
    return _Shifted(classify, origin)


def _cell_intervals(shape_zyx, rays):
    """Cut every ray at the planes of voxel centres: intervals on which the field is one cubic.

    Returns ``(ray, slot, t_a, t_b)`` of the non-empty intervals (flattened, sorted per ray) and the
    number of slots per ray.
    """
    n = np.array(shape_zyx[::-1], dtype=np.float64)
    p0 = rays.o_tex * n - 0.5
    inv = safe_reciprocal(rays.d_tex * n)
    cuts = [rays.t_start[:, None], rays.t_end[:, None]]
    if rays.gap is not None:  # a crop box kept outside: cut at its chord's ends, and drop what lies between
        cuts += [rays.gap[0][:, None], rays.gap[1][:, None]]
    for axis in range(3):
        planes = np.arange(int(n[axis]), dtype=np.float64)
        cuts.append((planes[None, :] - p0[:, axis : axis + 1]) * inv[:, axis : axis + 1])
    t = np.concatenate(cuts, axis=1)
    t = np.sort(np.clip(t, rays.t_start[:, None], rays.t_end[:, None]), axis=1)
    t_a, t_b = t[:, :-1], t[:, 1:]
    ray, slot = np.nonzero(t_b > t_a)
    kept = ~rays.in_gap(ray, t_a[ray, slot], t_b[ray, slot])
    ray, slot = ray[kept], slot[kept]
    return ray, slot, t_a[ray, slot], t_b[ray, slot], t_a.shape[1]


# --------------------------------------------------------------------------------------------
# Reference modes on one chunk of hit rays
#
# Composite: the piecewise integral.
# A ray is cut at the planes of voxel centres (the field is one cubic between them), at the cubic's
# extrema and inflections and where the cubic crosses a node at which the TF table bends: on each
# piece a table lookup is linear in the value, so kappa and Chat are cubic in t, the optical depth is
# a quartic integrated exactly, and the emission ``integral Chat dA`` (dA = kappa exp(-tau) dt) is
# ``Chat_mid A`` exactly plus a small remainder integrated by a 3-point Gauss / 7-point Kronrod pair,
# whose difference is the error estimate. A piece over its share of the tolerance is bisected.

#: Gauss-Kronrod pair on [0, 1]: the 7-point Kronrod rule reuses the 3-point Gauss nodes (indices 1, 3, 5).
_K7_NODES = 0.5 + 0.5 * np.array([
    -0.960491268708020283423507092629, -0.774596669241483377035853079956, -0.434243749346802558002071502844, 0.0,
    0.434243749346802558002071502844, 0.774596669241483377035853079956, 0.960491268708020283423507092629])
_K7_WEIGHTS = 0.5 * np.array([
    0.104656226026467265193823857192, 0.268488089868333440728569287594, 0.401397414775962222905051818618,
    0.450916538658474142345110087045, 0.401397414775962222905051818618, 0.268488089868333440728569287594,
    0.104656226026467265193823857192])
_G3_OF_K7 = np.array([1, 3, 5])
_G3_WEIGHTS = 0.5 * np.array([5.0, 8.0, 5.0]) / 9.0
#: ``tau(node j) = sum_i S[j, i] kappa(node i)`` on [0, 1], exact for kappa a polynomial of degree < 7 (the
#: Lagrange basis of the nodes in Legendre form, integrated from 0: well conditioned, unlike monomials).
_K7_CUMULATIVE = 0.5 * np.polynomial.legendre.legval(
    2.0 * _K7_NODES - 1.0, np.polynomial.legendre.legint(
        np.linalg.solve(np.polynomial.legendre.legvander(2.0 * _K7_NODES - 1.0, 6), np.eye(7)), lbnd=-1)).T
#: A piece behind this optical depth is not integrated: its light is below exp(-50) < 2e-22.
_TAU_CUT = 50.0
#: Working memory of one piece in a batch (its scalars and 7 nodes, with temporaries), for the memory budget.
_PIECE_BYTES = 1024
#: Pieces per batch at most: their arrays stay in the CPU's cache (measured fastest near 2^14).
_BATCH_PIECES = 1 << 14
#: Rays set up together (texture-space rays and their box intervals).
_RAY_BLOCK = 1 << 16
#: Working memory of one ray's cell slot (``_cell_intervals``) and of one cell interval.
_SLOT_BYTES = 64
_INTERVAL_BYTES = 512


@dataclass(frozen=True)
class _Table:
    """A baked TF table as its lookup sees it: linear in ``w = (v - lo) scale`` between nodes ``w = 0 .. N-1``.

    Extended segment ``e`` (``e = 0``: ``w < 0``, ``e = k``: between nodes ``k - 1`` and ``k``, ``e = N``:
    ``w > N - 1``) holds ``rgba(w) = base[e] + slope[e] (w - w_ref[e])``; ``knots`` are the nodes where
    the table bends (an exactly linear node, or one with zero extinction on both sides, is no cut).
    """

    lo: float
    scale: float
    base: np.ndarray
    slope: np.ndarray
    w_ref: np.ndarray
    knots: np.ndarray
    tinted: np.ndarray  # the segment's colour varies

    @classmethod
    def of(cls, classify):
        """The table behind ``classify`` if it is a ``Lut.lookup``, else None."""
        lut = getattr(classify, "__self__", None)
        if not isinstance(lut, Lut) or getattr(classify, "__func__", None) is not Lut.lookup:
            return None
        t = np.asarray(lut.table, dtype=np.float64)
        n = len(t)
        lo, hi = (float(x) for x in lut.domain)
        slope = np.zeros((n + 1, 4))
        slope[1:n] = np.diff(t, axis=0)
        base = np.concatenate([t[:1], t])
        w_ref = np.concatenate([[0.0], np.arange(n, dtype=np.float64)])
        dark = (base[:, 3] == 0.0) & (slope[:, 3] == 0.0)  # no extinction on the segment: nothing to see
        bends = np.any(slope[:-1] != slope[1:], axis=1) & ~(dark[:-1] & dark[1:])
        knots = np.nonzero(bends)[0].astype(np.float64)
        return cls(lo, (n - 1) / (hi - lo), base, slope, w_ref, knots, np.any(slope[:, :3] != 0.0, axis=1))

    def segment(self, w):
        return np.clip(np.floor(w) + 1.0, 0, len(self.base) - 1).astype(np.intp)


def _composite_model(classify):
    """``(table, knots, lo, scale)``: a ``_Table`` for a LUT lookup, else the callable's ``knots`` (values)."""
    table = _Table.of(classify)
    if table is not None:
        return table, table.knots, table.lo, table.scale
    knots = getattr(classify, "knots", None)
    knots = np.unique(np.asarray(knots, dtype=np.float64)) if knots is not None else np.zeros(0)
    return None, knots[np.isfinite(knots)], 0.0, 1.0


def _monotone_bounds(c):
    """Ends ``u`` (``[I, 5]``) of the pieces on which the cubic ``c`` is monotone and convex or concave, values there.

    The cuts are 0, the extrema and the inflection point in (0, 1), and 1 (invalid ones at 1): on such a
    piece Newton's method from the right side converges monotonically, so crossings are found fast.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        bend = -c[:, 2] / (3.0 * c[:, 3])
    bend = np.where(np.isfinite(bend) & (bend > 0.0) & (bend < 1.0), bend, 1.0)
    u = np.sort(np.concatenate([np.zeros((len(c), 1)), _critical_points(c), bend[:, None], np.ones((len(c), 1))],
                               axis=1), axis=1)
    return u, _cubic(c[:, None, :], u)


def _crossing_counts(w_ends, knots):
    """First knot index and number of knots strictly inside each monotone piece (``[I, 4]`` each)."""
    lo = np.minimum(w_ends[:, :-1], w_ends[:, 1:])
    hi = np.maximum(w_ends[:, :-1], w_ends[:, 1:])
    j0 = np.searchsorted(knots, lo, side="right")
    return j0, np.maximum(np.searchsorted(knots, hi, side="left") - j0, 0)


#: A crossing is located to this residual of the cubic (in knot units: a cut that far off a knot costs nothing).
_CROSSING_RESIDUAL = 1e-10


def _solve_monotone(c, target, lo, hi, rising, guess, iterations=40):
    """``u`` in ``[lo, hi]`` with ``cubic(c, u) = target``, the cubic monotone there (``guess`` inside).

    Newton from the best point so far and the chord of the bracket, both kept inside the bracket, which
    shrinks with each: quadratic convergence from a good guess, no stalls from a bad one.
    """
    sign = np.where(rising, 1.0, -1.0)
    c = c * sign[:, None]
    c[:, 0] -= sign * target  # g = sign (cubic - target) increases on [lo, hi]
    g_lo, g_hi = _cubic(c, lo), _cubic(c, hi)
    x = np.clip(guess, lo, hi)
    g = _cubic(c, x)
    out = x.copy()
    idx = np.arange(len(lo))
    for _ in range(iterations):
        below = g < 0.0
        lo, g_lo = np.where(below, x, lo), np.where(below, g, g_lo)
        hi, g_hi = np.where(below, hi, x), np.where(below, g_hi, g)
        done = (np.abs(g) <= _CROSSING_RESIDUAL) | (hi - lo <= 4e-16)
        out[idx] = x
        keep = ~done
        if not keep.any():
            break
        idx, c, lo, hi, g_lo, g_hi, x, g = (a[keep] for a in (idx, c, lo, hi, g_lo, g_hi, x, g))
        slope = c[:, 1] + x * (2.0 * c[:, 2] + 3.0 * c[:, 3] * x)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = x - g / slope
            chord = lo - g_lo * (hi - lo) / (g_hi - g_lo)
        chord = np.where((chord > lo) & (chord < hi), chord, 0.5 * (lo + hi))
        x = np.where((newton > lo) & (newton < hi), newton, chord)
        g = _cubic(c, x)
    return out


def _chord_guess(u_ends, w_ends, sub, target):
    """First guesses of the crossings: the chord of each monotone piece."""
    ua, uz = u_ends[:, :-1].reshape(-1)[sub], u_ends[:, 1:].reshape(-1)[sub]
    wa, wz = w_ends[:, :-1].reshape(-1)[sub], w_ends[:, 1:].reshape(-1)[sub]
    return ua + (uz - ua) * (target - wa) / (wz - wa)


def _pieces(c, u_ends, w_ends, j0, counts, knots):
    """Pieces ``(interval, u0, u1)`` of cell intervals with cubics ``c``, in ray order, cut at the knots."""
    n_int, parts = counts.shape
    n = counts.reshape(-1)  # monotone piece s of interval i is parts * i + s
    ua, uz = u_ends[:, :-1].reshape(-1), u_ends[:, 1:].reshape(-1)
    wa, wz = w_ends[:, :-1].reshape(-1), w_ends[:, 1:].reshape(-1)
    per = n + 1  # its crossings, then its end
    offsets = np.cumsum(per) - per
    right = np.empty(int(per.sum()))
    right[offsets + n] = uz
    crossings = int(n.sum())
    if crossings:
        sp = np.repeat(np.arange(len(n)), n)
        rank = np.arange(crossings) - np.repeat(np.cumsum(n) - n, n)
        rising = wz[sp] > wa[sp]
        first = j0.reshape(-1)[sp]
        target = knots[np.where(rising, first + rank, first + n[sp] - 1 - rank)]
        guess = _chord_guess(u_ends, w_ends, sp, target)
        right[offsets[sp] + rank] = _solve_monotone(c[sp // parts], target, ua[sp], uz[sp], rising, guess)
    interval = np.repeat(np.repeat(np.arange(n_int), parts), per)
    left = np.empty_like(right)
    left[1:] = right[:-1]
    left[offsets[0::parts]] = 0.0
    bad = np.nonzero(right < left)[0]  # roots of nearly coincident crossings out of order (rounding)
    while len(bad):
        right[bad] = left[bad]
        nxt = bad[bad + 1 < len(right)] + 1
        left[nxt] = np.where(interval[nxt] == interval[nxt - 1], right[nxt - 1], left[nxt])
        bad = np.nonzero(right < left)[0]
    keep = right > left
    return interval[keep], left[keep], right[keep]


def _subdivide(interval, u0, u1, m):
    if m == 1:
        return interval, u0, u1
    k = np.arange(m) / m
    du = (u1 - u0)[:, None]
    a = (u0[:, None] + du * k).reshape(-1)
    b = np.concatenate([a.reshape(-1, m)[:, 1:], u1[:, None]], axis=1).reshape(-1)
    return np.repeat(interval, m), a, b


def _per_ray_exclusive(values, ray):
    """Sum of ``values`` before each entry within its ray's run (entries sorted by ray)."""
    total = np.cumsum(values)
    start = np.ones(len(ray), dtype=bool)
    start[1:] = ray[1:] != ray[:-1]
    first = np.maximum.accumulate(np.where(start, np.arange(len(ray)), 0))
    return total - values - (total[first] - values[first])


@dataclass
class _Chunk:
    """One chunk of rays: per cell interval its ray, world length and cubic; per ray the accumulators."""

    ray: np.ndarray
    length: np.ndarray
    cubic: np.ndarray
    ray_length: np.ndarray
    tau: np.ndarray
    colour: np.ndarray
    error: np.ndarray
    change: np.ndarray
    tau_change: np.ndarray
    substeps: int = 1
    pieces: int = 0
    evaluations: int = 0


#: Powers ``s^k`` and ``s^(k+1) / (k+1)`` (k = 0..3) at the Kronrod nodes: a local cubic and its integral there.
_K7_POWERS = np.vander(_K7_NODES, 4, increasing=True)
_K7_INTEGRALS = np.vander(_K7_NODES, 5, increasing=True)[:, 1:] / np.arange(1.0, 5.0)
#: Both rules as one matrix: ``values @ _K7_G3`` gives the Kronrod and the Gauss sums.
_K7_G3 = np.stack([_K7_WEIGHTS, np.zeros(7)], axis=1)
_K7_G3[_G3_OF_K7, 1] = _G3_WEIGHTS


def _local_cubic(c, u0, du, shift):
    """Coefficients in ``s`` of ``cubic(c, u0 + du s) - shift`` (``s`` in [0, 1] across a piece)."""
    a0, a1, a2, a3 = c.T
    out = np.empty((len(u0), 4))
    out[:, 0] = a0 + u0 * (a1 + u0 * (a2 + u0 * a3)) - shift
    out[:, 1] = du * (a1 + u0 * (2.0 * a2 + 3.0 * a3 * u0))
    out[:, 2] = du * du * (a2 + 3.0 * a3 * u0)
    out[:, 3] = du * du * du * a3
    return out


def _table_depth(table, ch, interval, u0, du, seg):
    """Local cubics ``f = w - w_ref`` of pieces on table segments ``seg`` and their exact optical depths."""
    local = _local_cubic(ch.cubic[interval], u0, du, table.w_ref[seg])
    f_integral = local @ np.array([1.0, 1.0 / 2.0, 1.0 / 3.0, 1.0 / 4.0])
    depth = (ch.length[interval] * du) * (table.base[seg, 3] + table.slope[seg, 3] * f_integral)
    return local, np.maximum(depth, 0.0)


def _table_emission(table, ch, interval, du, seg, local, depth):
    """Emission ``integral Chat dA`` of pieces and the Gauss-Kronrod difference of its remainder (``[P, 3]``)."""
    f = local @ _K7_POWERS.T
    base, slope = table.base[seg], table.slope[seg]
    scale = ch.length[interval] * du
    a, b = (scale * base[:, 3])[:, None], (scale * slope[:, 3])[:, None]
    tau = a * _K7_NODES + b * (local @ _K7_INTEGRALS.T)
    f_mid = f[:, 3].copy()
    f -= f_mid[:, None]
    g = f * (base[:, 3:4] + slope[:, 3:4] * (f + f_mid[:, None])) * np.exp(-tau)
    rest = scale[:, None] * (g @ _K7_G3)
    colour = (base[:, :3] + slope[:, :3] * f_mid[:, None]) * segment_opacity(depth)[:, None]
    return colour + slope[:, :3] * rest[:, :1], slope[:, :3] * (rest[:, :1] - rest[:, 1:])


def _batch_limit(settings):
    """Pieces integrated together: within the memory budget, and small enough to stay in the CPU's cache."""
    return max(1, min(_BATCH_PIECES, int(settings.memory_mb * 2**20 // _PIECE_BYTES)))


def _slices(count, limit):
    return [slice(a, min(a + limit, count)) for a in range(0, count, limit)]


def _table_batch(table, ch, interval, u0, u1, settings):
    seg = table.segment(_cubic(ch.cubic[interval], 0.5 * (u0 + u1)))
    m = settings.initial_substeps
    interval, u0, u1 = _subdivide(interval, u0, u1, m)
    seg = np.repeat(seg, m)
    du = u1 - u0
    local, depth = _table_depth(table, ch, interval, u0, du, seg)
    ray = ch.ray[interval]
    before = ch.tau[ray] + _per_ray_exclusive(depth, ray)
    ch.tau += np.bincount(ray, weights=depth, minlength=len(ch.tau))
    ch.pieces += len(depth)
    visible = (before < _TAU_CUT) & (depth > 0.0)
    flat = visible & ~table.tinted[seg]  # constant colour: exactly Chat A
    idx = np.nonzero(flat)[0]
    _add_rows(ch.colour, ray[idx], (np.exp(-before[idx]) * segment_opacity(depth[idx]))[:, None]
              * table.base[seg[idx], :3])
    idx = np.nonzero(visible & ~flat)[0]
    level = [(interval[idx], u0[idx], du[idx], seg[idx], local[idx], depth[idx], np.exp(-before[idx]))]
    limit = _batch_limit(settings)
    while level:
        ch.substeps = max(ch.substeps, m)
        refine = 2 * m <= settings.max_substeps
        children = []
        for interval, u0, du, seg, local, depth, weight in level:
            for sl in _slices(len(interval), limit):
                children += _table_level(table, ch, settings, refine, interval[sl], u0[sl], du[sl], seg[sl],
                                         local[sl], depth[sl], weight[sl])
        level, m = children, 2 * m


def _table_level(table, ch, settings, refine, interval, u0, du, seg, local, depth, weight):
    """Integrate pieces; accumulate those within their error share, return the halves of the others."""
    colour, change = _table_emission(table, ch, interval, du, seg, local, depth)
    ch.evaluations += _K7_NODES.size * len(interval)
    ray = ch.ray[interval]
    error = weight * np.abs(change).max(axis=1)
    split = error > 0.5 * settings.tolerance * ch.length[interval] * du / ch.ray_length[ray]
    split &= refine
    done = ~split
    _add_rows(ch.colour, ray[done], weight[done, None] * colour[done])
    _add_rows(ch.change, ray[done], weight[done, None] * change[done])
    ch.error += np.bincount(ray[done], weights=error[done], minlength=len(ch.error))
    if not split.any():
        return []
    interval, u0, du, seg, weight = interval[split], u0[split], 0.5 * du[split], seg[split], weight[split]
    _, front = _table_depth(table, ch, interval, u0, du, seg)
    interval, seg, du = np.repeat(interval, 2), np.repeat(seg, 2), np.repeat(du, 2)
    u0 = np.stack([u0, u0 + du[0::2]], 1).reshape(-1)
    weight = np.stack([weight, weight * np.exp(-front)], 1).reshape(-1)
    local, depth = _table_depth(table, ch, interval, u0, du, seg)
    ch.pieces += len(interval) // 2
    return [(interval, u0, du, seg, local, depth, weight)]


def _add_rows(target, rows, values):
    for k in range(values.shape[1]):
        target[:, k] += np.bincount(rows, weights=values[:, k], minlength=len(target))


def _generic_emission(classify, ch, interval, u0, u1):
    """Optical depth, emission and their estimated errors of pieces, classifying at the Kronrod nodes."""
    du = u1 - u0
    x = u0[:, None] + du[:, None] * _K7_NODES
    rgb, kappa = _classify(classify, _cubic(ch.cubic[interval][:, None, :], x))
    scale = (ch.length[interval] * du)[:, None]
    tau = scale * (kappa @ _K7_CUMULATIVE.T)
    depth_k = scale[:, 0] * (kappa @ _K7_WEIGHTS)
    depth_g = scale[:, 0] * (kappa[:, _G3_OF_K7] @ _G3_WEIGHTS)
    mid = rgb[:, 3]
    g = (rgb - mid[:, None, :]) * (kappa * np.exp(-tau))[..., None]
    colour_k = mid * segment_opacity(depth_k)[:, None] + scale * np.einsum("pnc,n->pc", g, _K7_WEIGHTS)
    colour_g = mid * segment_opacity(depth_g)[:, None] + scale * np.einsum(
        "pnc,n->pc", g[:, _G3_OF_K7], _G3_WEIGHTS)
    return np.maximum(depth_k, 0.0), colour_k, colour_k - colour_g, depth_k - depth_g


def _generic_batch(classify, ch, interval, u0, u1, settings):
    m = settings.initial_substeps
    interval, u0, u1 = _subdivide(interval, u0, u1, m)
    ch.pieces += len(interval)
    kept, level, limit = [], [(interval, u0, u1)], _batch_limit(settings)
    while level:
        ch.substeps = max(ch.substeps, m)
        children = []
        for interval, u0, u1 in level:
            for sl in _slices(len(interval), limit):
                i, a, b = interval[sl], u0[sl], u1[sl]
                depth, colour, change, depth_change = _generic_emission(classify, ch, i, a, b)
                ch.evaluations += _K7_NODES.size * len(i)
                error = np.abs(change).max(axis=1) + np.abs(depth_change)
                split = error > 0.5 * settings.tolerance * ch.length[i] * (b - a) / ch.ray_length[ch.ray[i]]
                split &= 2 * m <= settings.max_substeps
                done = ~split
                kept.append((i[done], a[done], depth[done], colour[done], change[done], depth_change[done],
                             error[done]))
                if split.any():
                    children.append(_subdivide(i[split], a[split], b[split], 2))
                    ch.pieces += int(split.sum())
        level, m = children, 2 * m
    # The pieces in ray order again, then front to back: the attenuation in front of each is only known now.
    interval, u0, depth, colour, change, depth_change, error = (np.concatenate(k) for k in zip(*kept))
    order = np.lexsort((u0, interval))
    interval, depth, colour, change, depth_change, error = (
        a[order] for a in (interval, depth, colour, change, depth_change, error))
    ray = ch.ray[interval]
    weight = np.exp(-(ch.tau[ray] + _per_ray_exclusive(depth, ray)))
    _add_rows(ch.colour, ray, weight[:, None] * colour)
    _add_rows(ch.change, ray, weight[:, None] * change)
    ch.error += np.bincount(ray, weights=weight * error, minlength=len(ch.error))
    ch.tau_change += np.bincount(ray, weights=depth_change, minlength=len(ch.tau))
    ch.tau += np.bincount(ray, weights=depth, minlength=len(ch.tau))


def _composite_chunk(array, classify, rays, cells, settings, origin):
    table, knots, lo, scale = _composite_model(classify)
    ray, _slot, t_a, t_b, _slots = cells
    coeffs, samples = _interval_cubics(array, rays, cells, origin)
    finite = np.all(np.isfinite(coeffs), axis=1)  # a NaN voxel makes its cells NaN: transparent, as in lookups
    if not finite.all():
        ray, t_a, t_b, coeffs = ray[finite], t_a[finite], t_b[finite], coeffs[finite]
    cubic = coeffs * scale
    cubic[:, 0] = (coeffs[:, 0] - lo) * scale
    n_rays = len(rays.t_start)
    ch = _Chunk(ray, t_b - t_a, cubic, rays.kept_length(), np.zeros(n_rays), np.zeros((n_rays, 3)),
                np.zeros(n_rays), np.zeros((n_rays, 3)), np.zeros(n_rays))
    u_ends, w_ends = _monotone_bounds(cubic)
    j0, counts = _crossing_counts(w_ends, knots)
    # Batches of consecutive intervals (so of whole or partial rays, in order) within the memory budget.
    per_interval = (counts.sum(axis=1) + counts.shape[1]) * settings.initial_substeps
    limit = _batch_limit(settings)
    ends = np.cumsum(per_interval)
    start = 0
    while start < len(ray):
        stop = max(int(np.searchsorted(ends, (ends[start - 1] if start else 0) + limit, side="right")), start + 1)
        sl = np.arange(start, stop)
        start = stop
        if table is not None:
            sl = sl[ch.tau[ray[sl]] < _TAU_CUT]  # rays already opaque: nothing behind is seen
            if not len(sl):
                continue
        sub = _Chunk(ray[sl], ch.length[sl], cubic[sl], ch.ray_length, ch.tau, ch.colour, ch.error, ch.change,
                     ch.tau_change)
        interval, u0, u1 = _pieces(cubic[sl], u_ends[sl], w_ends[sl], j0[sl], counts[sl], knots)
        if table is not None:
            _table_batch(table, sub, interval, u0, u1, settings)
        else:
            _generic_batch(classify, sub, interval, u0, u1, settings)
        ch.substeps = max(ch.substeps, sub.substeps)
        ch.pieces += sub.pieces
        ch.evaluations += sub.evaluations
    out = np.zeros((n_rays, 4))
    out[:, :3] = ch.colour
    out[:, 3] = segment_opacity(ch.tau)
    change = np.concatenate([ch.change, (np.exp(-ch.tau) * ch.tau_change)[:, None]], axis=1)
    error = ch.error + np.exp(-ch.tau) * np.abs(ch.tau_change)
    return out, ch, float(np.abs(change).max(initial=0.0)), float(error.max(initial=0.0)), samples


def _interval_cubics(array, rays, cells, origin):
    """Cubics of the field minus ``origin`` on the cell intervals (fitted to values of the data's own size)."""
    ray, _, t_a, t_b, _ = cells
    t = t_a[:, None] + (t_b - t_a)[:, None] * np.linspace(0.0, 1.0, 4)
    coeffs = _sample_values(array, rays, ray, t, origin) @ _CUBIC_FIT.T
    return coeffs, t.size


def _cubic(coeffs, u):
    a0, a1, a2, a3 = np.moveaxis(coeffs, -1, 0)
    return a0 + u * (a1 + u * (a2 + u * a3))


def _critical_points(coeffs):
    """Roots of the cubic's derivative in (0, 1), sorted, invalid ones set to 1: shape (I, 2)."""
    _, a1, a2, a3 = coeffs.T
    a, b, c = 3.0 * a3, 2.0 * a2, a1
    with np.errstate(divide="ignore", invalid="ignore"):
        # The roots do not change with the scale: normalised, b * b cannot overflow for values near 1e300.
        size = np.maximum(np.maximum(np.abs(a), np.abs(b)), np.abs(c))
        size = np.where(size > 0.0, size, 1.0)
        a, b, c = a / size, b / size, c / size
        disc = b * b - 4.0 * a * c
        # Stable quadratic roots: q = -(b + sign(b) sqrt(disc)) / 2, roots q / a and c / q.
        q = -0.5 * (b + np.copysign(np.sqrt(np.maximum(disc, 0.0)), b))
        roots = np.stack([q / a, c / q], axis=-1)
    ok = (disc >= 0.0)[:, None] & np.isfinite(roots) & (roots > 0.0) & (roots < 1.0)
    return np.sort(np.where(ok, roots, 1.0), axis=1)


def _extreme_chunk(array, classify, rays, cells, settings, origin):
    coeffs, samples = _interval_cubics(array, rays, cells, origin)
    ray, slot, _, _, slots = cells
    u = np.concatenate([np.zeros((len(ray), 1)), _critical_points(coeffs), np.ones((len(ray), 1))], axis=1)
    v = _cubic(coeffs[:, None, :], u)
    use_max = settings.mode == "mip"
    grid = np.full((len(rays.t_start), slots), -np.inf if use_max else np.inf)
    grid[ray, slot] = v.max(axis=1) if use_max else v.min(axis=1)
    value = grid.max(axis=1) if use_max else grid.min(axis=1)
    return _opaque_colour(classify, value), value, samples


def _average_chunk(array, classify, rays, cells, origin):
    coeffs, samples = _interval_cubics(array, rays, cells, origin)
    ray, _, t_a, t_b, _ = cells
    integral = (t_b - t_a) * (coeffs @ np.array([1.0, 1 / 2, 1 / 3, 1 / 4]))  # exact for the cubic
    total = np.bincount(ray, weights=integral, minlength=len(rays.t_start))
    value = total / rays.kept_length()
    return _opaque_colour(classify, value), value, samples


def _opaque_colour(classify, value):
    rgb, _ = _classify(classify, value)
    return np.concatenate([rgb, np.ones((len(value), 1))], axis=1)


def _first_crossing(coeffs, iso):
    """First u in [0, 1] with cubic(u) >= iso, for intervals known to reach iso."""
    u = np.concatenate([np.zeros((len(coeffs), 1)), _critical_points(coeffs), np.ones((len(coeffs), 1))], axis=1)
    v = _cubic(coeffs[:, None, :], u)
    piece = np.argmax(np.maximum(v[:, :-1], v[:, 1:]) >= iso, axis=1)  # cubic monotone on each piece
    rows = np.arange(len(coeffs))
    lo, hi = u[rows, piece], u[rows, piece + 1]
    already = v[rows, piece] >= iso
    for _ in range(_BISECTIONS):  # invariant: cubic(lo) < iso <= cubic(hi)
        mid = 0.5 * (lo + hi)
        above = _cubic(coeffs, mid) >= iso
        hi, lo = np.where(above, mid, hi), np.where(above, lo, mid)
    return np.where(already, u[rows, piece], hi)


def _iso_chunk(array, texture_to_world, classify, rays, cells, dirs, settings, origin):
    coeffs, samples = _interval_cubics(array, rays, cells, origin)
    ray, slot, t_a, t_b, slots = cells
    iso = settings.isovalue - origin  # relative to the origin, as the field (0 where the origin is the isovalue)
    u = np.concatenate([np.zeros((len(ray), 1)), _critical_points(coeffs), np.ones((len(ray), 1))], axis=1)
    reaches = np.zeros((len(rays.t_start), slots), dtype=bool)
    reaches[ray, slot] = _cubic(coeffs[:, None, :], u).max(axis=1) >= iso
    has_hit = reaches.any(axis=1)
    # Map (ray, first slot reaching iso) back to the flattened interval list.
    first_slot = np.argmax(reaches, axis=1)
    chosen = np.nonzero(has_hit[ray] & (slot == first_slot[ray]))[0]
    hit_rays = ray[chosen]
    depth = np.full(len(rays.t_start), np.inf)
    depth[hit_rays] = t_a[chosen] + (t_b - t_a)[chosen] * _first_crossing(coeffs[chosen], iso)
    grad_index = sample_trilinear_gradient(array, rays.points(hit_rays, depth[hit_rays]))
    shade = _headlight(grad_index, texture_to_world, array.shape, dirs[hit_rays])
    rgb, _ = _classify(classify, np.array([iso]))
    out = np.zeros((len(rays.t_start), 4))
    out[hit_rays, :3] = rgb[0] * shade[:, None]
    out[hit_rays, 3] = 1.0
    return out, depth, samples + len(hit_rays)


def _headlight(grad_index, texture_to_world, shape_zyx, dirs):
    """``|n . d|`` with n the world-space unit gradient; 1 where the gradient vanishes."""
    # index -> world linear part is M3 diag(1/n); gradients transform with its inverse transpose.
    n = np.array(shape_zyx[::-1], dtype=np.float64)
    world_to_index = np.diag(n) @ np.linalg.inv(np.asarray(texture_to_world, dtype=np.float64)[:3, :3])
    grad = grad_index @ world_to_index
    size = np.max(np.abs(grad), axis=-1, keepdims=True)  # |n . d| does not change with the scale: no overflow
    grad = grad / np.where(size > 0.0, size, 1.0)
    norm = np.linalg.norm(grad, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        shade = np.abs(np.sum(grad * dirs, axis=-1)) / norm
    return np.where(norm > 0.0, shade, 1.0)


# --------------------------------------------------------------------------------------------
# Public renderers


def _settings(settings, overrides):
    settings = ReferenceSettings() if settings is None else settings
    return replace(settings, **overrides) if overrides else settings


def render_rays_reference(array, texture_to_world, classify, origins, dirs, settings=None, clipping=None,
                          ray_end=None, **overrides):
    """Converged float64 render of arbitrary world rays (``origins``, unit ``dirs``: ``[..., 3]``).

    Parameters
    ----------
    array : array_like, shape (nz, ny, nx)
        The volume (any real dtype; used in float64).
    texture_to_world : array_like, shape (4, 4)
        Affine map of the texture box ``[0, 1]^3`` to world space.
    classify : callable
        ``values (float64 ndarray) -> (rgb [..., 3], kappa [...])`` with kappa per world unit, e.g.
        a TransferFunction's ``classify`` or a baked LUT's ``lookup``.
    origins, dirs : array_like, shape (..., 3)
        World rays; ``t`` (world distance from the origin) starts at 0.
    settings : ReferenceSettings, optional
    clipping : core.clipping.Clipping, optional
        World-space clip planes and crop box: each ray's interval is cut to them, as on the GPU.
    ray_end : array_like, shape (...), optional
        World distance at which each ray ends (opaque geometry; ``inf``: none), as the GPU's scene depth.
    **overrides
        Fields of ``ReferenceSettings`` to replace (``mode="mip"``, ``tolerance=1e-9`` ...).

    Returns
    -------
    rgba : ndarray, shape (..., 4)
        Linear premultiplied RGBA, float64.
    info : RenderInfo
        ``info.scalar`` has the rays' shape.

    Raises
    ------
    ValueError
        Unknown mode (the message lists the known ones) or bad settings.

    Examples
    --------
    A uniform unit cube with kappa = 2 seen along x: ``A = 1 - exp(-2)``.

    >>> rgba, info = render_rays_reference(
    ...     np.ones((2, 2, 2)), np.eye(4), lambda v: (np.ones(v.shape + (3,)), 2.0 * np.ones(v.shape)),
    ...     [[-1.0, 0.5, 0.5]], [[1.0, 0.0, 0.0]])
    >>> bool(abs(rgba[0, 3] - (1 - np.exp(-2.0))) < 1e-12), info.converged
    (True, True)
    """
    settings = _settings(settings, overrides)
    array = np.asarray(array, dtype=np.float64)
    origin = _value_origin(array, classify, settings.mode, settings.isovalue)
    return _render_rays(array, texture_to_world, classify, origins, dirs, settings, clipping, ray_end, origin)


def _render_rays(array, texture_to_world, classify, origins, dirs, settings, clipping, ray_end, origin):
    """``render_rays_reference`` of a float64 ``array``, working on its values minus ``origin`` (``_value_origin``)."""
    classify = _relative(classify, origin)
    origins = np.asarray(origins, dtype=np.float64)
    dirs = np.asarray(dirs, dtype=np.float64)
    shape = origins.shape[:-1]
    flat_origins, flat_dirs = origins.reshape(-1, 3), dirs.reshape(-1, 3)
    flat_ends = None if ray_end is None else np.broadcast_to(np.asarray(ray_end, np.float64), shape).reshape(-1)
    out = np.zeros((len(flat_origins), 4))
    scalar = np.full(len(flat_origins), np.nan if settings.mode != "composite" else 0.0)
    if settings.mode == "iso":
        scalar[:] = np.inf
    info = RenderInfo(mode=settings.mode)
    if settings.mode == "composite":
        info.tolerance = settings.tolerance
    # A ray has up to one cell interval per plane of voxel centres: size the chunks to the memory budget.
    per_ray = (sum(array.shape) + 2) * (_SLOT_BYTES + _INTERVAL_BYTES)
    chunk = max(1, min(settings.chunk_rays, int(settings.memory_mb * 2**20 // per_ray)))
    for b0 in range(0, len(flat_origins), _RAY_BLOCK):  # rays in blocks: working memory independent of their number
        block = slice(b0, b0 + _RAY_BLOCK)
        block_rays, hit = _texture_rays(flat_origins[block], flat_dirs[block], texture_to_world, clipping,
                                        None if flat_ends is None else flat_ends[block])
        info.rays_hit += int(hit.sum())
        hit_index = np.nonzero(hit)[0]
        for c0 in range(0, len(hit_index), chunk):
            idx = hit_index[c0 : c0 + chunk]
            rays = block_rays.subset(idx)
            cells = _cell_intervals(array.shape, rays)
            if settings.mode == "composite":
                rgba, work, change, error, samples = _composite_chunk(array, classify, rays, cells, settings, origin)
                value = np.zeros(len(idx))
                info.substeps = max(info.substeps, work.substeps)
                info.pieces += work.pieces
                info.evaluations += work.evaluations
                info.max_change = max(info.max_change, change)
                info.error_estimate = max(info.error_estimate, error)
                info.converged &= bool(error <= settings.tolerance)
            elif settings.mode in ("mip", "minip"):
                rgba, value, samples = _extreme_chunk(array, classify, rays, cells, settings, origin)
                value = value + origin  # in data units: rounded once
            elif settings.mode == "average":
                rgba, value, samples = _average_chunk(array, classify, rays, cells, origin)
                value = value + origin
            else:
                rgba, value, samples = _iso_chunk(array, texture_to_world, classify, rays, cells,
                                                  flat_dirs[block][idx], settings, origin)
            out[b0 + idx], scalar[b0 + idx] = rgba, value
            info.samples += samples
    info.scalar = scalar.reshape(shape)
    return out.reshape(shape + (4,)), info


def render_reference(array, texture_to_world, classify, view, projection, width, height, settings=None, clipping=None,
                     ray_end=None, **overrides):
    """Converged float64 reference image ``[height, width, 4]`` (row 0 = bottom) and its ``RenderInfo``.

    Rays per CONVENTIONS.md (``camera.pixel_rays``); everything else as ``render_rays_reference`` (``ray_end``:
    ``[height, width]`` world distances).

    Examples
    --------
    >>> from volray.addon.core.camera import look_at, orthographic_matrix
    >>> volume = np.array([[[1.0, 2.0]], [[3.0, 4.0]]])  # nz = 2, ny = 1, nx = 2
    >>> img, info = render_reference(volume, np.eye(4), lambda v: (np.ones(v.shape + (3,)), v),
    ...     look_at([0.5, 0.5, 3], [0.5, 0.5, 0], [0, 1, 0]), orthographic_matrix(0.5, 2, 0.1, 10), 2, 1, mode="mip")
    >>> img[..., 3].tolist(), info.scalar.round(12).tolist()
    ([[1.0, 1.0]], [[3.0, 4.0]])
    """
    settings = _settings(settings, overrides)
    array = np.asarray(array, dtype=np.float64)  # once for all bands, as the origin
    origin = _value_origin(array, classify, settings.mode, settings.isovalue)
    band = max(1, _RAY_BLOCK // max(int(width), 1))
    image, parts = None, []
    for r0 in range(0, int(height), band):  # rows in bands: the rays of a large image are never all held
        rows = slice(r0, min(r0 + band, int(height)))
        origins, dirs = pixel_rays(view, projection, width, height, rows=rows)
        ends = None if ray_end is None else np.asarray(ray_end, np.float64)[rows]
        rgba, part = _render_rays(array, texture_to_world, classify, origins, dirs, settings, clipping, ends, origin)
        if image is None:
            image = np.zeros((int(height), int(width), 4))
        image[rows] = rgba
        parts.append(part)
    if image is None:
        image = np.zeros((0, int(width), 4))
    return image, _merged_info(parts, settings, (int(height), int(width)))


def _merged_info(parts, settings, shape):
    info = RenderInfo(mode=settings.mode, tolerance=settings.tolerance if settings.mode == "composite" else 0.0)
    for part in parts:
        info.substeps = max(info.substeps, part.substeps)
        info.converged &= part.converged
        info.max_change = max(info.max_change, part.max_change)
        info.error_estimate = max(info.error_estimate, part.error_estimate)
        for name in ("rays_hit", "samples", "pieces", "evaluations"):
            setattr(info, name, getattr(info, name) + getattr(part, name))
    info.scalar = np.concatenate([p.scalar for p in parts], axis=0) if parts else np.zeros(shape)
    return info


def _segment_edges(t_start, t_end, dt, jitter):
    """Segment boundaries of CONVENTIONS.md, padded with zero-length segments: ``(R, K + 2)``."""
    count = np.ceil((t_end - t_start) / dt - jitter)  # boundaries b_k < t_end
    k = np.arange(max(int(count.max(initial=0.0)), 0) + 1, dtype=np.float64)
    b = t_start[:, None] + (k[None, :] + jitter[:, None]) * dt
    b = np.minimum(b, t_end[:, None])
    return np.concatenate([t_start[:, None], b, t_end[:, None]], axis=1)


def _stepped_piece(array, rays, t_start, t_end, dt, jitter, classify, table, info, origin):
    """Premultiplied RGBA of the segments of ``[t_start, t_end]`` per ray (zero where it is empty), counted in
    ``info``."""
    t_end = np.maximum(t_end, t_start)
    edges = _segment_edges(t_start, t_end, dt, jitter)
    length = np.diff(edges, axis=1)
    local = np.arange(len(t_start))
    if table is None:
        middle = _sample_values(array, rays, local, 0.5 * (edges[:, :-1] + edges[:, 1:]), origin)
        rgb, kappa = _classify(classify, middle)
        opacity = segment_opacity(kappa * length)
        info.samples += int(np.count_nonzero(length))
    else:  # the field at each segment's quarter points, as the shader takes it (its front shared with the last back)
        values = [_sample_values(array, rays, local, t, origin) for t in quarter_positions(edges[:, :-1], edges[:, 1:])]
        rgb, tau = segment_integral_sampled(table, values, length)
        opacity = segment_opacity(tau)
        info.samples += 5 * int(np.count_nonzero(length))
    info.segments += int(np.count_nonzero(length))
    return composite_front_to_back(rgb * opacity[..., None], opacity)


def render_rays_stepped(array, texture_to_world, classify, origins, dirs, dt, jitter=0.0, table=None, clipping=None):
    """The GPU's discretisation in float64: exact-length segments, midpoint-sampled or pre-integrated.

    Parameters
    ----------
    array, texture_to_world, classify, origins, dirs
        As ``render_rays_reference`` (``classify`` unused with a table).
    dt : float
        Step in world units.
    jitter : float or array_like
        Offset ``j`` in ``[0, 1)`` of the first boundary, per ray (broadcast to the rays' shape).
    table : PreintegrationTable, optional
        Pre-integrate with this table (``core.preintegration``: any step) instead of plain midpoint sampling:
        each segment from the field at its five quarter points, as the shader does.
    clipping : core.clipping.Clipping, optional
        Clip planes and crop box (world space), as ``render_rays_reference``.

    Returns
    -------
    rgba : ndarray, shape (..., 4)
    info : StepInfo

    Examples
    --------
    A uniform medium integrates exactly at any step (segment lengths are exact):

    >>> rgba, info = render_rays_stepped(
    ...     np.ones((2, 2, 2)), np.eye(4), lambda v: (np.ones(v.shape + (3,)), 2.0 * np.ones(v.shape)),
    ...     [[-1.0, 0.5, 0.5]], [[1.0, 0.0, 0.0]], dt=0.3, jitter=0.25)
    >>> bool(abs(rgba[0, 3] - (1 - np.exp(-2.0))) < 1e-15), info.segments
    (True, 5)
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive finite length, got {dt}")
    array = np.asarray(array, dtype=np.float64)
    origins = np.asarray(origins, dtype=np.float64)
    shape = origins.shape[:-1]
    jitter = np.broadcast_to(np.asarray(jitter, dtype=np.float64), shape).reshape(-1)
    if np.any((jitter < 0) | (jitter >= 1)):
        raise ValueError("jitter must lie in [0, 1)")
    origin = _value_origin(array, classify, table=table)
    classify = _relative(classify, origin)
    if table is not None and origin != 0.0:  # its window moved as the values: the origin is its low end
        table = replace(table, lo=table.lo - origin, hi=table.hi - origin)
    all_rays, hit = _texture_rays(origins.reshape(-1, 3), np.reshape(dirs, (-1, 3)), texture_to_world, clipping)
    out = np.zeros((len(hit), 4))
    info = StepInfo(dt=float(dt), rays_hit=int(hit.sum()))
    hit_index = np.nonzero(hit)[0]
    longest = float((all_rays.t_end - all_rays.t_start).max(initial=0.0))
    chunk = max(1, _BATCH_POINTS // (int(longest / dt) + 3))
    for c0 in range(0, len(hit_index), chunk):
        idx = hit_index[c0 : c0 + chunk]
        rays = all_rays.subset(idx)
        # Each kept piece on its own segment grid from its start, as the shader marches it; joined front to back.
        (a0, a1), (b0, b1) = rays.pieces()
        first = _stepped_piece(array, rays, a0, a1, dt, jitter[idx], classify, table, info, origin)
        second = _stepped_piece(array, rays, b0, b1, dt, jitter[idx], classify, table, info, origin) \
            if np.any(b1 > b0) else 0.0
        out[idx] = first + (1.0 - first[:, 3:4]) * second
    return out.reshape(shape + (4,)), info


def render_stepped(array, texture_to_world, classify, view, projection, width, height, dt, jitter=0.0, table=None,
                   clipping=None):
    """``render_rays_stepped`` for the pixel rays of a camera: ``[height, width, 4]`` and ``StepInfo``.

    ``jitter`` may be an ``[height, width]`` array (the shader's per-pixel jitter).

    Examples
    --------
    >>> from volray.addon.core.camera import look_at, orthographic_matrix
    >>> img, info = render_stepped(np.ones((1, 1, 1)), np.eye(4), lambda v: (np.ones(v.shape + (3,)), v),
    ...     look_at([0.5, 0.5, 3], [0.5, 0.5, 0], [0, 1, 0]), orthographic_matrix(1, 1, 0.1, 10), 2, 2, dt=0.25)
    >>> bool(np.allclose(img[..., 3], 1 - np.exp(-1.0), rtol=0, atol=1e-15)), info.segments
    (True, 16)
    """
    origins, dirs = pixel_rays(view, projection, width, height)
    return render_rays_stepped(array, texture_to_world, classify, origins, dirs, dt, jitter, table, clipping)
