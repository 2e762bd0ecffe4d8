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
* ``composite`` cuts each interval into ``m`` sub-steps with 3 nodes each: the optical depth by
  Simpson (at the midpoint from the quadratic through the nodes), the emission as
  ``integral Chat(tau) exp(-tau) dtau`` in each sub-step's own optical depth with Chat quadratic in
  tau (exact for constant colour at any optical thickness), doubling ``m`` until the largest change
  of any RGBA channel in the chunk is below ``tolerance``. Smooth TFs converge at third to fourth
  order; a TF with kinks (a piecewise-linear LUT) at second order, so it may reach ``max_substeps``
  first, which the returned info reports (``converged=False``).

``render_stepped`` reproduces the GPU's segments exactly (CONVENTIONS.md, "Segments"), with plain
midpoint sampling or a pre-integration table, in float64: its difference to the reference is the
discretisation error alone, its difference to a GPU image the float32 and texture-filtering error.

Output of the non-composite modes (alpha is 1 where the ray hits the box, 0 elsewhere):

* ``mip`` / ``minip``: ``rgb = Chat(v)`` of the largest / smallest value ``v`` along the ray;
* ``average``: ``rgb = Chat(mean)`` of the mean of the value over the chord (length weighted);
* ``iso``: ``rgb = Chat(isovalue) * |n . d|`` (two-sided headlight, ``n`` the normalised world
  gradient of the reconstructed field, unshaded where the gradient is 0) at the first point with
  value ``>= isovalue``; alpha 1 only where such a point exists; ``info.scalar`` is its depth ``t``.

Measured (2-core x86 CPU, numpy 2.5): 128 x 128 perspective rays through a 64^3 smooth volume
with a smooth TF (9630 rays hit): composite 5.0 s, converged to 1e-7 at 4 sub-steps per cell
(9.1 M samples); mip 1.1 s, average 1.2 s, iso 1.5 s; ``render_stepped`` at 0.5 voxel 0.9 s.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .camera import pixel_rays, ray_box_intersect, safe_reciprocal, world_rays_to_texture
from .choices import RENDER_MODES, ids
from .preintegration import preintegrated_lookup
from .segment_optics import composite_front_to_back, segment_opacity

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
        Composite: stop doubling the sub-steps when no RGBA channel of any ray changes more.
    initial_substeps, max_substeps : int
        Composite: Simpson sub-steps per cell interval at the first level, and the cap.
    isovalue : float
        Iso mode: data value of the surface.
    chunk_rays : int
        Rays integrated together (memory bound; refinement is decided per chunk).
    """

    mode: str = "composite"
    tolerance: float = 1e-7
    initial_substeps: int = 2
    max_substeps: int = 64
    isovalue: float = 0.5
    chunk_rays: int = 2048

    def __post_init__(self):
        _check_mode(self.mode)
        if self.initial_substeps < 1 or self.max_substeps < self.initial_substeps:
            raise ValueError("need 1 <= initial_substeps <= max_substeps")


@dataclass
class RenderInfo:
    """What ``render_reference`` did.

    Attributes
    ----------
    mode : str
    substeps : int
        Largest number of Simpson sub-steps per cell interval used (1 for the exact modes).
    converged : bool
        Composite: every chunk met the tolerance before ``max_substeps``.
    max_change : float
        Composite: largest change at the last doubling, over all chunks.
    rays_hit : int
    samples : int
        Trilinear samples taken.
    scalar : ndarray
        Per ray: max / min / mean value, iso depth (``inf`` where no surface), NaN where no hit;
        zeros for composite.
    """

    mode: str
    substeps: int = 1
    converged: bool = True
    max_change: float = 0.0
    rays_hit: int = 0
    samples: int = 0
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


def sample_trilinear(array, tex):
    """Trilinear value at texture coordinates ``tex`` (``[..., 3]``, x y z), like ``GL_LINEAR`` + clamp.

    Index position ``p = u n - 0.5`` clamped to ``[0, n - 1]``, the 8 neighbours interpolated
    (CONVENTIONS.md). Float64.

    Examples
    --------
    >>> a = np.arange(2.0)[None, None, :]  # nx = 2: voxel centres at u = 0.25 and 0.75
    >>> sample_trilinear(a, [[0.0, 0.5, 0.5], [0.5, 0.5, 0.5], [0.75, 0.5, 0.5]]).tolist()
    [0.0, 0.5, 1.0]
    """
    array = np.asarray(array, dtype=np.float64)
    n, _, i0, i1, f = _trilinear_setup(array.shape, np.asarray(tex, dtype=np.float64))
    v = _corners(array.reshape(-1), n, i0, i1)
    fx, fy, fz = f[..., 0], f[..., 1], f[..., 2]

    def lerp(a, b, w):
        return a + (b - a) * w

    c00 = lerp(v[0, 0, 0], v[0, 0, 1], fx)
    c01 = lerp(v[0, 1, 0], v[0, 1, 1], fx)
    c10 = lerp(v[1, 0, 0], v[1, 0, 1], fx)
    c11 = lerp(v[1, 1, 0], v[1, 1, 1], fx)
    return lerp(lerp(c00, c01, fy), lerp(c10, c11, fy), fz)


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
    """Hit rays of one chunk in texture space, with their world-distance interval."""

    o_tex: np.ndarray  # (R, 3)
    d_tex: np.ndarray  # (R, 3)
    t_start: np.ndarray  # (R,)
    t_end: np.ndarray  # (R,)

    def points(self, ray, t):
        """Texture coordinates of rays ``ray`` (shape of t without its last axes) at distances t."""
        extra = (None,) * (t.ndim - ray.ndim)
        return self.o_tex[ray][(..., *extra, slice(None))] + t[..., None] * self.d_tex[ray][(..., *extra, slice(None))]


def _texture_rays(origins, dirs, texture_to_world):
    o_tex, d_tex = world_rays_to_texture(origins, dirs, texture_to_world)
    t_start, t_end, hit = ray_box_intersect(o_tex, d_tex)
    return o_tex, d_tex, t_start, t_end, hit


def _sample_values(array, rays, ray, t):
    """Trilinear values of rays ``ray`` at distances ``t`` (same leading shape), batched."""
    flat_t = t.reshape(len(ray), -1)
    out = np.empty(flat_t.shape)
    rows = max(1, _BATCH_POINTS // max(flat_t.shape[1], 1))
    for r0 in range(0, len(ray), rows):
        sl = slice(r0, r0 + rows)
        out[sl] = sample_trilinear(array, rays.points(ray[sl], flat_t[sl]))
    return out.reshape(t.shape)


def _classify(classify, values):
    rgb, kappa = classify(values)
    rgb = np.broadcast_to(np.asarray(rgb, dtype=np.float64), values.shape + (3,))
    kappa = np.broadcast_to(np.asarray(kappa, dtype=np.float64), values.shape)
    return rgb, kappa


def _cell_intervals(shape_zyx, rays):
    """Cut every ray at the planes of voxel centres: intervals on which the field is one cubic.

    Returns ``(ray, slot, t_a, t_b)`` of the non-empty intervals (flattened, sorted per ray) and the
    number of slots per ray.
    """
    n = np.array(shape_zyx[::-1], dtype=np.float64)
    p0 = rays.o_tex * n - 0.5
    inv = safe_reciprocal(rays.d_tex * n)
    cuts = [rays.t_start[:, None], rays.t_end[:, None]]
    for axis in range(3):
        planes = np.arange(int(n[axis]), dtype=np.float64)
        cuts.append((planes[None, :] - p0[:, axis : axis + 1]) * inv[:, axis : axis + 1])
    t = np.concatenate(cuts, axis=1)
    t = np.sort(np.clip(t, rays.t_start[:, None], rays.t_end[:, None]), axis=1)
    t_a, t_b = t[:, :-1], t[:, 1:]
    ray, slot = np.nonzero(t_b > t_a)
    return ray, slot, t_a[ray, slot], t_b[ray, slot], t_a.shape[1]


# --------------------------------------------------------------------------------------------
# Reference modes on one chunk of hit rays


def _composite_level(array, classify, rays, cells, m):
    ray, slot, t_a, t_b, slots = cells
    u = np.linspace(0.0, 1.0, 2 * m + 1)
    length = t_b - t_a
    t = t_a[:, None] + length[:, None] * u
    rgb, kappa = _classify(classify, _sample_values(array, rays, ray, t))
    h = (length / m)[:, None]
    k0, km, k1 = kappa[:, 0:-1:2], kappa[:, 1::2], kappa[:, 2::2]
    d_tau = h / 6.0 * (k0 + 4.0 * km + k1)  # Simpson per sub-step
    half_tau = h / 24.0 * (5.0 * k0 + 8.0 * km - k1)  # quadratic through the nodes, first half
    interval_tau = d_tau.sum(axis=1)
    # Optical depth in front of each interval: exclusive cumulative sum per ray (on the slot grid,
    # so sums never run across rays and lose precision).
    grid = np.zeros((len(rays.t_start), slots))
    grid[ray, slot] = interval_tau
    before = (np.cumsum(grid, axis=1) - grid)[ray, slot]
    tau_front = before[:, None] + np.cumsum(d_tau, axis=1) - d_tau
    c0, cm, c1 = rgb[:, 0:-1:2], rgb[:, 1::2], rgb[:, 2::2]
    local = _emission_in_depth(c0, cm, c1, half_tau, d_tau)
    colour = (np.exp(-tau_front)[..., None] * local).sum(axis=1)
    out = np.zeros((len(rays.t_start), 4))
    for c in range(3):
        out[:, c] = np.bincount(ray, weights=colour[:, c], minlength=len(rays.t_start))
    out[:, 3] = segment_opacity(grid.sum(axis=1))
    return out, t.size


def _exp_moments(depth):
    """``mu_k = integral_0^T tau^k exp(-tau) dtau`` for k = 0, 1, 2, accurate for small and large T."""
    # mu_k = k! exp(-T) sum_{j > k} T^j / j!: the series has no cancellation for small T; the
    # closed forms 1 - e (1 + T ...) do for large T, and cancel badly below T ~ 1.
    e = np.exp(-depth)
    small = depth < 1.0
    t = np.where(small, depth, 0.0)
    term = t.copy()
    series = [np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)]
    for j in range(1, 26):  # term = T^j / j!
        for k in range(3):
            if j > k:
                series[k] = series[k] + term
        term = term * t / (j + 1)
    mu0 = np.where(small, e * series[0], -np.expm1(-depth))
    mu1 = np.where(small, e * series[1], 1.0 - e * (1.0 + depth))
    mu2 = np.where(small, 2.0 * e * series[2], 2.0 - e * (depth * depth + 2.0 * depth + 2.0))
    return mu0, mu1, mu2


def _emission_in_depth(c0, cm, c1, mid_depth, depth):
    """``integral_0^T Chat(tau) exp(-tau) dtau`` over one sub-step, in its own optical depth.

    The change of variable ``dA = kappa exp(-tau) dt = exp(-tau) dtau`` makes the rule exact for a
    constant colour whatever kappa does (optically thick cells need no refinement). Chat is taken
    quadratic in tau through the three nodes (depths 0, ``mid_depth``, ``depth``) when the middle
    node is well inside, else linear on each half, which stays well-posed when kappa vanishes on
    part of the sub-step (then the nodes' depths nearly coincide).
    """
    a, total = mid_depth[..., None], depth[..., None]
    mu0, mu1, mu2 = (m[..., None] for m in _exp_moments(depth))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = a / total
        f01 = (cm - c0) / a
        f012 = ((c1 - cm) / (total - a) - f01) / total
        quadratic = c0 * mu0 + f01 * mu1 + f012 * (mu2 - a * mu1)
    well_posed = (ratio > 0.25) & (ratio < 0.75)
    return np.where(well_posed, quadratic, _emission_two_halves(c0, cm, c1, mid_depth, depth))


def _emission_two_halves(c0, cm, c1, mid_depth, depth):
    second = np.maximum(depth - mid_depth, 0.0)
    mu0_a, mu1_a, _ = _exp_moments(mid_depth)
    mu0_b, mu1_b, _ = _exp_moments(second)
    with np.errstate(divide="ignore", invalid="ignore"):
        slope_a = np.where(mid_depth > 0, mu1_a / mid_depth, 0.0)[..., None]
        slope_b = np.where(second > 0, mu1_b / second, 0.0)[..., None]
    first = c0 * mu0_a[..., None] + (cm - c0) * slope_a
    rest = cm * mu0_b[..., None] + (c1 - cm) * slope_b
    return first + np.exp(-mid_depth)[..., None] * rest


def _composite_chunk(array, classify, rays, cells, settings):
    m = settings.initial_substeps
    image, samples = _composite_level(array, classify, rays, cells, m)
    change = np.inf
    while m * 2 <= settings.max_substeps:
        m *= 2
        finer, n_samples = _composite_level(array, classify, rays, cells, m)
        samples += n_samples
        change = float(np.max(np.abs(finer - image))) if finer.size else 0.0
        image = finer
        if change <= settings.tolerance:
            break
    return image, np.zeros(len(rays.t_start)), m, change <= settings.tolerance, change, samples


def _interval_cubics(array, rays, cells):
    ray, _, t_a, t_b, _ = cells
    t = t_a[:, None] + (t_b - t_a)[:, None] * np.linspace(0.0, 1.0, 4)
    coeffs = _sample_values(array, rays, ray, t) @ _CUBIC_FIT.T
    return coeffs, t.size


def _cubic(coeffs, u):
    a0, a1, a2, a3 = np.moveaxis(coeffs, -1, 0)
    return a0 + u * (a1 + u * (a2 + u * a3))


def _critical_points(coeffs):
    """Roots of the cubic's derivative in (0, 1), sorted, invalid ones set to 1: shape (I, 2)."""
    _, a1, a2, a3 = coeffs.T
    a, b, c = 3.0 * a3, 2.0 * a2, a1
    disc = b * b - 4.0 * a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        # Stable quadratic roots: q = -(b + sign(b) sqrt(disc)) / 2, roots q / a and c / q.
        q = -0.5 * (b + np.copysign(np.sqrt(np.maximum(disc, 0.0)), b))
        roots = np.stack([q / a, c / q], axis=-1)
    ok = (disc >= 0.0)[:, None] & np.isfinite(roots) & (roots > 0.0) & (roots < 1.0)
    return np.sort(np.where(ok, roots, 1.0), axis=1)


def _extreme_chunk(array, classify, rays, cells, settings):
    coeffs, samples = _interval_cubics(array, rays, cells)
    ray, slot, _, _, slots = cells
    u = np.concatenate([np.zeros((len(ray), 1)), _critical_points(coeffs), np.ones((len(ray), 1))], axis=1)
    v = _cubic(coeffs[:, None, :], u)
    use_max = settings.mode == "mip"
    grid = np.full((len(rays.t_start), slots), -np.inf if use_max else np.inf)
    grid[ray, slot] = v.max(axis=1) if use_max else v.min(axis=1)
    value = grid.max(axis=1) if use_max else grid.min(axis=1)
    return _opaque_colour(classify, value), value, samples


def _average_chunk(array, classify, rays, cells):
    coeffs, samples = _interval_cubics(array, rays, cells)
    ray, _, t_a, t_b, _ = cells
    integral = (t_b - t_a) * (coeffs @ np.array([1.0, 1 / 2, 1 / 3, 1 / 4]))  # exact for the cubic
    total = np.bincount(ray, weights=integral, minlength=len(rays.t_start))
    value = total / (rays.t_end - rays.t_start)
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


def _iso_chunk(array, texture_to_world, classify, rays, cells, dirs, settings):
    coeffs, samples = _interval_cubics(array, rays, cells)
    ray, slot, t_a, t_b, slots = cells
    iso = settings.isovalue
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
    norm = np.linalg.norm(grad, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        shade = np.abs(np.sum(grad * dirs, axis=-1)) / norm
    return np.where(norm > 0.0, shade, 1.0)


# --------------------------------------------------------------------------------------------
# Public renderers


def _settings(settings, overrides):
    settings = ReferenceSettings() if settings is None else settings
    return replace(settings, **overrides) if overrides else settings


def render_rays_reference(array, texture_to_world, classify, origins, dirs, settings=None, **overrides):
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
    origins = np.asarray(origins, dtype=np.float64)
    dirs = np.asarray(dirs, dtype=np.float64)
    shape = origins.shape[:-1]
    o_tex, d_tex, t_start, t_end, hit = _texture_rays(origins.reshape(-1, 3), dirs.reshape(-1, 3), texture_to_world)
    out = np.zeros((len(hit), 4))
    scalar = np.full(len(hit), np.nan if settings.mode != "composite" else 0.0)
    if settings.mode == "iso":
        scalar[:] = np.inf
    info = RenderInfo(mode=settings.mode, rays_hit=int(hit.sum()))
    hit_index = np.nonzero(hit)[0]
    flat_dirs = dirs.reshape(-1, 3)
    for c0 in range(0, len(hit_index), settings.chunk_rays):
        idx = hit_index[c0 : c0 + settings.chunk_rays]
        rays = _Rays(o_tex[idx], d_tex[idx], t_start[idx], t_end[idx])
        cells = _cell_intervals(array.shape, rays)
        if settings.mode == "composite":
            rgba, value, m, ok, change, samples = _composite_chunk(array, classify, rays, cells, settings)
            info.substeps = max(info.substeps, m)
            info.converged &= bool(ok)
            info.max_change = max(info.max_change, change)
        elif settings.mode in ("mip", "minip"):
            rgba, value, samples = _extreme_chunk(array, classify, rays, cells, settings)
        elif settings.mode == "average":
            rgba, value, samples = _average_chunk(array, classify, rays, cells)
        else:
            rgba, value, samples = _iso_chunk(array, texture_to_world, classify, rays, cells, flat_dirs[idx], settings)
        out[idx], scalar[idx] = rgba, value
        info.samples += samples
    info.scalar = scalar.reshape(shape)
    return out.reshape(shape + (4,)), info


def render_reference(array, texture_to_world, classify, view, projection, width, height, settings=None, **overrides):
    """Converged float64 reference image ``[height, width, 4]`` (row 0 = bottom) and its ``RenderInfo``.

    Rays per CONVENTIONS.md (``camera.pixel_rays``); everything else as ``render_rays_reference``.

    Examples
    --------
    >>> from volray.addon.core.camera import look_at, orthographic_matrix
    >>> volume = np.array([[[1.0, 2.0]], [[3.0, 4.0]]])  # nz = 2, ny = 1, nx = 2
    >>> img, info = render_reference(volume, np.eye(4), lambda v: (np.ones(v.shape + (3,)), v),
    ...     look_at([0.5, 0.5, 3], [0.5, 0.5, 0], [0, 1, 0]), orthographic_matrix(0.5, 2, 0.1, 10), 2, 1, mode="mip")
    >>> img[..., 3].tolist(), info.scalar.round(12).tolist()
    ([[1.0, 1.0]], [[3.0, 4.0]])
    """
    origins, dirs = pixel_rays(view, projection, width, height)
    return render_rays_reference(array, texture_to_world, classify, origins, dirs, settings, **overrides)


def _segment_edges(t_start, t_end, dt, jitter):
    """Segment boundaries of CONVENTIONS.md, padded with zero-length segments: ``(R, K + 2)``."""
    count = np.ceil((t_end - t_start) / dt - jitter)  # boundaries b_k < t_end
    k = np.arange(max(int(count.max(initial=0.0)), 0) + 1, dtype=np.float64)
    b = t_start[:, None] + (k[None, :] + jitter[:, None]) * dt
    b = np.minimum(b, t_end[:, None])
    return np.concatenate([t_start[:, None], b, t_end[:, None]], axis=1)


def render_rays_stepped(array, texture_to_world, classify, origins, dirs, dt, jitter=0.0, table=None):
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
        Pre-integrate with this table (built for ``dt``) instead of plain midpoint sampling.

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
    if table is not None and not np.isclose(table.dt, dt, rtol=1e-12, atol=0.0):
        raise ValueError(f"the pre-integration table was built for dt={table.dt}, not dt={dt}; rebuild it")
    array = np.asarray(array, dtype=np.float64)
    origins = np.asarray(origins, dtype=np.float64)
    shape = origins.shape[:-1]
    jitter = np.broadcast_to(np.asarray(jitter, dtype=np.float64), shape).reshape(-1)
    if np.any((jitter < 0) | (jitter >= 1)):
        raise ValueError("jitter must lie in [0, 1)")
    o_tex, d_tex, t_start, t_end, hit = _texture_rays(
        origins.reshape(-1, 3), np.reshape(dirs, (-1, 3)), texture_to_world
    )
    out = np.zeros((len(hit), 4))
    info = StepInfo(dt=float(dt), rays_hit=int(hit.sum()))
    hit_index = np.nonzero(hit)[0]
    longest = float((t_end - t_start).max(initial=0.0))
    chunk = max(1, _BATCH_POINTS // (int(longest / dt) + 3))
    for c0 in range(0, len(hit_index), chunk):
        idx = hit_index[c0 : c0 + chunk]
        rays = _Rays(o_tex[idx], d_tex[idx], t_start[idx], t_end[idx])
        edges = _segment_edges(rays.t_start, rays.t_end, dt, jitter[idx])
        length = np.diff(edges, axis=1)
        local = np.arange(len(idx))
        if table is None:
            middle = _sample_values(array, rays, local, 0.5 * (edges[:, :-1] + edges[:, 1:]))
            rgb, kappa = _classify(classify, middle)
            opacity = segment_opacity(kappa * length)
            info.samples += int(np.count_nonzero(length))
        else:
            front = _sample_values(array, rays, local, edges[:, :-1])
            back = _sample_values(array, rays, local, edges[:, 1:])
            rgb, tau = preintegrated_lookup(table, front, back)
            opacity = segment_opacity(tau * (length / dt))
            info.samples += 2 * int(np.count_nonzero(length))
        info.segments += int(np.count_nonzero(length))
        out[idx] = composite_front_to_back(rgb * opacity[..., None], opacity)
    return out.reshape(shape + (4,)), info


def render_stepped(array, texture_to_world, classify, view, projection, width, height, dt, jitter=0.0, table=None):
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
    return render_rays_stepped(array, texture_to_world, classify, origins, dirs, dt, jitter, table)
