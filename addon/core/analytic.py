"""Analytic test scenes with closed-form images, for the reference renderer and the GPU.

Pure numpy (plus ``math.erfc``). Each scene is an ``AnalyticScene``: the volume array (sampled at
voxel centres), ``texture_to_world``, a ``classify`` callable and ``exact(origins, dirs)``, the
closed-form premultiplied RGBA of world rays (unit directions, ``t >= 0`` from the origin, the
near-plane convention). ``camera_rays`` gives the hard camera placements: outside, inside, rays in
a face plane, rays along and grazing an edge.

* ``uniform_box_scene``: ``C = Chat (1 - exp(-kappa L))``, ``A = 1 - exp(-kappa L)``, L the chord.
* ``ramp_scene``: a linear ramp along x with a linear TF; trilinear reconstruction is exact for it
  (including the clamp-to-edge border, which the closed form models), see ``ramp_segment``.
* ``sphere_scene``: extinction ``kappa = k0 (1 - r^2 / R^2)`` inside a sphere, constant colour:
  ``tau`` along a chord in closed form, ``C = Chat (1 - exp(-tau))``. The volume stores ``r^2``,
  which trilinear interpolation does not reproduce exactly (error ``h^2 / 4`` per axis), so this
  scene measures grid convergence (second order in the voxel size ``h``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .camera import ray_box_intersect, world_rays_to_texture
from .volume import index_to_object_matrix, texture_to_index_matrix

__all__ = [
    "AnalyticScene",
    "camera_rays",
    "ramp_scene",
    "ramp_segment",
    "sphere_scene",
    "uniform_box_scene",
]


@dataclass(frozen=True)
class AnalyticScene:
    """A volume with a closed-form image: ``exact(origins, dirs) -> rgba [..., 4]``."""

    name: str
    array: np.ndarray
    texture_to_world: np.ndarray
    classify: Callable
    exact: Callable


def _texture_to_world(shape_zyx, spacing, matrix_world):
    m = np.eye(4) if matrix_world is None else np.asarray(matrix_world, dtype=np.float64)
    return m @ index_to_object_matrix(spacing) @ texture_to_index_matrix(shape_zyx)


def _chords(origins, dirs, texture_to_world):
    o_tex, d_tex = world_rays_to_texture(origins, dirs, texture_to_world)
    return (o_tex, d_tex, *ray_box_intersect(o_tex, d_tex))


def _rgba(colour, opacity):
    return np.concatenate([colour, opacity[..., None]], axis=-1)


def uniform_box_scene(
    shape=(4, 5, 6), colour=(0.8, 0.4, 0.2), kappa=1.5, spacing=(1.0, 1.0, 1.0), matrix_world=None
) -> AnalyticScene:
    """Constant medium filling the box: ``A = 1 - exp(-kappa L)``, ``C = Chat A`` for chord ``L``.

    Examples
    --------
    >>> s = uniform_box_scene(shape=(1, 1, 2), kappa=1.0, spacing=(0.5, 1, 1))  # x extent 1
    >>> float(s.exact(np.array([[-1.0, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.0]]))[0, 3].round(12))
    0.632120558829
    """
    colour = np.asarray(colour, dtype=np.float64)
    m = _texture_to_world(shape, spacing, matrix_world)

    def classify(values):
        return np.broadcast_to(colour, np.shape(values) + (3,)), np.full(np.shape(values), float(kappa))

    def exact(origins, dirs):
        *_, t0, t1, _ = _chords(origins, dirs, m)
        opacity = -np.expm1(-kappa * (t1 - t0))
        return _rgba(colour * opacity[..., None], opacity)

    return AnalyticScene("uniform box", np.ones(shape), m, classify, exact)


def _exp_quadratic_integral(k0, k1, length):
    """``E = integral_0^L exp(-(k0 t + k1 t^2 / 2)) dt`` (k0 >= 0), elementwise.

    ``k1 > 0``: completing the square, ``E = sqrt(pi / (2 k1)) exp(z0^2) (erfc(z0) - erfc(z1))`` with
    ``z0 = k0 / sqrt(2 k1)``, ``z1 = z0 + L sqrt(k1 / 2)``. ``k1 < 0`` needs the imaginary error
    function, which neither numpy nor ``math`` has: 48-point Gauss-Legendre on the entire integrand
    instead (agrees with the erfc form to ~1e-15 where both apply, see the tests). ``k1 = 0``:
    ``(1 - exp(-k0 L)) / k0``.
    """
    k0, k1, length = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (k0, k1, length)))
    nodes, weights = np.polynomial.legendre.leggauss(48)
    t = 0.5 * length[..., None] * (nodes + 1.0)
    gauss = 0.5 * length * np.sum(weights * np.exp(-(k0[..., None] * t + 0.5 * k1[..., None] * t * t)), axis=-1)
    erfc = np.frompyfunc(math.erfc, 1, 1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        z0 = k0 / np.sqrt(2.0 * k1)
        z1 = z0 + length * np.sqrt(0.5 * k1)
        closed = (
            np.sqrt(np.pi / (2.0 * k1))
            * np.exp(z0 * z0)
            * (np.asarray(erfc(z0), dtype=float) - np.asarray(erfc(z1), dtype=float))
        )
    use_closed = (k1 > 0) & (z0 < 20.0)  # exp(z0^2) erfc(z0) stays accurate well below z0 = 26
    return np.where(use_closed, closed, gauss)


def ramp_segment(kappa0, kappa1, colour0, colour1, length):
    """Associated colour and optical depth of a segment where kappa and Chat change linearly in t.

    Derivation. With ``kappa(t) = k0 + k1 t`` (``k1 = (kappa1 - kappa0) / L``) and
    ``Chat(t) = c0 + c1 t``, the optical depth from the entry is ``tau(t) = k0 t + k1 t^2 / 2`` and
    ``tau = tau(L) = L (kappa0 + kappa1) / 2``. The emitted light is
    ``C = integral_0^L Chat kappa exp(-tau(t)) dt``; since ``kappa exp(-tau) = -d/dt exp(-tau)``,
    integrating by parts gives

        C = Chat(0) - Chat(L) exp(-tau) + c1 E,   E = integral_0^L exp(-tau(t)) dt,

    and E is the Gaussian integral of ``_exp_quadratic_integral`` (erfc form). For optically thin
    segments (``tau < 0.01``) the three terms cancel, so there the integral is evaluated directly
    with 16-point Gauss-Legendre on its nearly polynomial integrand. For constant kappa
    this reduces to ``C = c0 (1 - e) + c1 ((1 - e) / kappa - L e)``, ``e = exp(-kappa L)``.

    Parameters
    ----------
    kappa0, kappa1 : array_like
        Extinction at the entry and the exit of the segment.
    colour0, colour1 : array_like, shape (..., 3)
        Chat at the entry and the exit.
    length : array_like
        Segment length (world units, >= 0).

    Returns
    -------
    colour : ndarray, shape (..., 3)
    tau : ndarray

    Examples
    --------
    >>> c, tau = ramp_segment(2.0, 2.0, [1.0, 1, 1], [1.0, 1, 1], 0.5)
    >>> c.round(12).tolist(), float(tau)
    ([0.632120558829, 0.632120558829, 0.632120558829], 1.0)
    """
    kappa0, kappa1, length = (np.asarray(a, dtype=np.float64) for a in (kappa0, kappa1, length))
    colour0, colour1 = np.asarray(colour0, dtype=np.float64), np.asarray(colour1, dtype=np.float64)
    tau = 0.5 * length * (kappa0 + kappa1)
    safe_length = np.where(length > 0, length, 1.0)
    k1 = (kappa1 - kappa0) / safe_length
    e = _exp_quadratic_integral(kappa0, k1, length)
    c1 = (colour1 - colour0) / safe_length[..., None]
    by_parts = colour0 - colour1 * np.exp(-tau)[..., None] + c1 * e[..., None]
    # By parts cancels O(1) terms down to O(tau): below tau = 0.01 integrate directly instead (the
    # integrand is then nearly polynomial, so Gauss-Legendre is exact to rounding).
    nodes, weights = np.polynomial.legendre.leggauss(16)
    t = 0.5 * length[..., None] * (nodes + 1.0)  # (..., G)
    kappa_t = kappa0[..., None] + k1[..., None] * t
    depth_t = kappa0[..., None] * t + 0.5 * k1[..., None] * t * t
    chat_t = colour0[..., None, :] + c1[..., None, :] * t[..., None]
    direct = 0.5 * length[..., None] * np.einsum("...g,...gc->...c", weights * kappa_t * np.exp(-depth_t), chat_t)
    colour = np.where((tau < 0.01)[..., None], direct, by_parts)
    return np.where((length > 0)[..., None], colour, 0.0), tau


def ramp_scene(
    shape=(4, 4, 8),
    value_range=(0.0, 1.0),
    kappa_range=(0.5, 3.0),
    colour_range=((1.0, 0.2, 0.0), (0.0, 0.5, 1.0)),
    spacing=(1.0, 1.0, 1.0),
    matrix_world=None,
) -> AnalyticScene:
    """Values ramp linearly along x from the first to the last voxel centre; the TF is linear in value.

    ``value(i) = lo + (hi - lo) i / (nx - 1)`` at voxel centres, ``kappa`` and ``Chat`` linear in the
    value over ``value_range``. Trilinear reconstruction gives exactly that ramp between the first
    and last centre and (clamp to edge) the end values in the half-voxel borders. Along a ray the
    index coordinate x is linear in t, so the chord splits into at most three pieces (constant,
    linear, constant), each integrated by ``ramp_segment`` and composited front to back.

    Examples
    --------
    >>> s = ramp_scene(shape=(1, 1, 3))
    >>> s.array[0, 0].tolist()
    [0.0, 0.5, 1.0]
    """
    nx = shape[2]
    if nx < 2:
        raise ValueError("the ramp needs at least 2 voxels along x")
    lo, hi = value_range
    k_lo, k_hi = kappa_range
    c_lo, c_hi = (np.asarray(c, dtype=np.float64) for c in colour_range)
    m = _texture_to_world(shape, spacing, matrix_world)
    array = np.broadcast_to(lo + (hi - lo) * np.arange(nx) / (nx - 1), shape).copy()

    def tf(values):
        w = (np.asarray(values, dtype=np.float64) - lo) / (hi - lo)
        return c_lo + (c_hi - c_lo) * w[..., None], k_lo + (k_hi - k_lo) * w

    def field(p_x):
        return lo + (hi - lo) * np.clip(p_x, 0.0, nx - 1) / (nx - 1)

    def exact(origins, dirs):
        o_tex, d_tex, t0, t1, hit = _chords(origins, dirs, m)
        p0, pd = o_tex[..., 0] * nx - 0.5, d_tex[..., 0] * nx
        with np.errstate(divide="ignore", invalid="ignore"):
            cuts = np.sort(np.stack([(0.0 - p0) / pd, (nx - 1.0 - p0) / pd], axis=-1), axis=-1)
        cuts = np.where(np.isfinite(cuts), cuts, t0[..., None])
        edges = np.concatenate([t0[..., None], np.clip(cuts, t0[..., None], t1[..., None]), t1[..., None]], -1)
        colour = np.zeros(t0.shape + (3,))
        depth = np.zeros(t0.shape)
        for a, b in zip(np.moveaxis(edges[..., :-1], -1, 0), np.moveaxis(edges[..., 1:], -1, 0)):
            (c_a, k_a), (c_b, k_b) = tf(field(p0 + a * pd)), tf(field(p0 + b * pd))
            c, tau = ramp_segment(k_a, k_b, c_a, c_b, b - a)
            colour += np.exp(-depth)[..., None] * c
            depth += tau
        opacity = -np.expm1(-depth)
        return _rgba(np.where(hit[..., None], colour, 0.0), np.where(hit, opacity, 0.0))

    return AnalyticScene("linear ramp", array, m, tf, exact)


def sphere_scene(n=32, radius=0.4, k0=4.0, colour=(0.3, 0.6, 0.9), size=1.0, matrix_world=None) -> AnalyticScene:
    """Sphere of radius ``radius * size`` centred in the cube ``[0, size]^3``, ``kappa = k0 (1 - r^2/R^2)``.

    The volume stores ``r^2`` (world units) at the voxel centres; ``classify`` maps it to
    ``kappa = k0 max(0, 1 - s / R^2)``. ``matrix_world`` must be a similarity (rotation, uniform
    scale, translation) for the closed form to hold; distances then scale with it.

    Along a ray ``x = o + t d`` with ``u = t - t_c`` measured from the closest approach to the centre,
    ``r^2 = u^2 + rho^2``, and over the part ``[u_a, u_b]`` of the chord inside the sphere (and at
    ``t >= 0``)

        tau = k0 [(u_b - u_a) (1 - rho^2 / R^2) - (u_b^3 - u_a^3) / (3 R^2)].

    Examples
    --------
    >>> s = sphere_scene(n=8, radius=0.5, k0=1.0)
    >>> float(s.exact(np.array([[0.5, 0.5, -1.0]]), np.array([[0.0, 0.0, 1.0]]))[0, 3].round(12))  # tau = 2/3
    0.486582880967
    """
    h = size / n
    m_world = np.eye(4) if matrix_world is None else np.asarray(matrix_world, dtype=np.float64)
    scale = float(np.cbrt(abs(np.linalg.det(m_world[:3, :3]))))
    index_to_object = index_to_object_matrix((h, h, h), origin=(0.5 * h,) * 3)  # box [0, size]^3
    m = m_world @ index_to_object @ texture_to_index_matrix((n, n, n))
    r_world = radius * size * scale
    centre = (m_world @ np.array([0.5 * size] * 3 + [1.0]))[:3]
    idx = np.arange(n)
    grid = np.stack(np.meshgrid(idx, idx, idx, indexing="ij")[::-1], axis=-1).reshape(-1, 3)  # (x, y, z)
    world = (np.c_[grid, np.ones(len(grid))] @ (m_world @ index_to_object).T)[:, :3]
    array = np.sum((world - centre) ** 2, axis=1).reshape(n, n, n)
    colour = np.asarray(colour, dtype=np.float64)

    def classify(values):
        values = np.asarray(values, dtype=np.float64)
        return np.broadcast_to(colour, values.shape + (3,)), k0 * np.maximum(0.0, 1.0 - values / r_world**2)

    def exact(origins, dirs):
        oc = np.asarray(origins, dtype=np.float64) - centre
        d = np.asarray(dirs, dtype=np.float64)
        t_c = -np.sum(oc * d, axis=-1)
        rho2 = np.sum((oc + t_c[..., None] * d) ** 2, axis=-1)
        half = np.sqrt(np.maximum(r_world**2 - rho2, 0.0))
        u_a = np.maximum(-half, -t_c)  # the ray starts at t = 0
        u_b = np.maximum(half, u_a)
        tau = k0 * ((u_b - u_a) * (1.0 - rho2 / r_world**2) - (u_b**3 - u_a**3) / (3.0 * r_world**2))
        opacity = -np.expm1(-np.maximum(tau, 0.0))
        return _rgba(colour * opacity[..., None], opacity)

    return AnalyticScene("radial sphere", array, m, classify, exact)


def camera_rays(texture_to_world, kind, count=5):
    """World rays for the hard placements: ``outside``, ``inside``, ``face``, ``edge``.

    * ``outside``: a fan from a point outside the box towards points spread over the box;
    * ``inside``: a fan in all directions from a point inside the box;
    * ``face``: rays lying in the face plane ``u_z = 0``, parallel to x, and diagonal in that plane;
    * ``edge``: rays along the edge ``u_y = u_z = 0`` and rays that graze that edge from outside.

    Returns ``(origins, dirs)`` of shape ``(count, count, 3)``, world space, unit directions.

    Examples
    --------
    >>> o, d = camera_rays(np.eye(4), "face", count=2)
    >>> o[..., 2].tolist(), bool(np.allclose(np.linalg.norm(d, axis=-1), 1))
    ([[0.0, 0.0], [0.0, 0.0]], True)
    """
    m = np.asarray(texture_to_world, dtype=np.float64)
    a, b = np.meshgrid(np.linspace(0.1, 0.9, count), np.linspace(0.1, 0.9, count))
    zero, one = np.zeros_like(a), np.ones_like(a)
    if kind == "outside":
        o_tex = np.broadcast_to([1.7, 1.4, -0.9], a.shape + (3,))
        d_tex = np.stack([a, b, 0.5 * one], axis=-1) - o_tex
    elif kind == "inside":
        o_tex = np.broadcast_to([0.4, 0.55, 0.6], a.shape + (3,))
        theta, phi = np.pi * a, 2.0 * np.pi * b
        d_tex = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=-1)
    elif kind == "face":
        o_tex = np.stack([np.where(a < 0.5, -0.5, -0.5 * one), b, zero], axis=-1)
        d_tex = np.stack([one, np.where(a < 0.5, 0.0, a - 0.5), zero], axis=-1)
    elif kind == "edge":
        # Half the rays run along the edge y = z = 0; the others come from outside (y < 0, z > 0)
        # and touch the box only at the edge point (a, 0, 0): a chord of length zero.
        along = a < 0.5
        o_tex = np.where(along[..., None], np.stack([-one, zero, zero], axis=-1), np.stack([a, -b, b], axis=-1))
        d_tex = np.where(along[..., None], np.stack([one, zero, zero], axis=-1), np.stack([zero, one, -one], axis=-1))
    else:
        raise ValueError(f"unknown camera kind {kind!r}; known kinds are outside, inside, face, edge")
    origins = o_tex @ m[:3, :3].T + m[:3, 3]
    dirs = d_tex @ m[:3, :3].T
    return origins, dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)
