"""Pre-integration table: exact segment integrals for linear scalar ramps (RTVG 4.5-4.8).

Pure numpy, float64. The table layout is the one of docs/CONVENTIONS.md: ``N x N`` over the LUT
positions, indexed ``[back, front]``, storing ``rgb = C / A`` and ``a = tau`` for a segment of
length ``dt``.

How an entry is computed
------------------------
The TF between LUT nodes is the linear interpolation the GPU applies, so along a segment whose
scalar goes linearly from node ``f`` to node ``b`` (``d = |b - f|`` cells) kappa and Chat are
piecewise linear in ``t`` with kinks exactly where the ramp crosses a node, and each crossed cell
takes the same length ``L = dt / d``. So, for every ``d``:

1. each LUT cell, traversed upwards and downwards over length ``L``, is integrated exactly up to
   quadrature error: it is cut into ``M`` sub-pieces of optical depth <= 0.5 and each sub-piece is
   integrated with 5-point Gauss-Legendre on the smooth integrand ``Chat kappa exp(-tau(t))``
   (``tau`` is the exact quadratic within the cell), then the sub-pieces are composited;
2. the ``d`` consecutive cells of every window are composited front to back,
   ``C = sum_i C_i exp(-sum_{j<i} tau_j)``, with the optical depths summed directly (not as
   differences of prefix sums, which would lose faint windows next to dense ones).

The self-attenuation inside the segment is thus included exactly. The diagonal (``s_f == s_b``)
is the closed form ``tau = kappa dt``, ``rgb = Chat``. Work is ``O(N^3 / 3)`` for step 2 plus
``O(N^2 M)`` for step 1, all vectorised per ``d``.

Measured (2-core x86 CPU, numpy 2.5, N = 256, Gaussian kappa peak of width 0.02 plus a ramp, three
varying colour channels, dt = 0.1): build 0.20 s with the largest ``kappa dt`` = 5, 0.31 s at 50 and
0.87 s at 500 (more sub-pieces for opaque cells). Largest relative error of ``C = rgb * A`` and of
``tau`` over 17 pairs (full range both ways, neighbours, across the peak, random) against
brute-force quadrature of the same piecewise-linear TF (kink-aligned trapezoid, Richardson, refined
to 1e-13): 2.6e-14. ``tests/core/test_preintegration.py`` asserts 1e-9 (colour) and 1e-12 (tau).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .segment_optics import segment_opacity

__all__ = ["PreintegrationTable", "build_preintegration_table", "preintegrated_lookup"]

#: Largest optical depth of one Gauss-Legendre sub-piece; 5-point GL is exact to ~1e-15 below it.
_MAX_SUBPIECE_DEPTH = 0.5
#: Cap on sub-pieces per cell (reached only for kappa * dt above ~2000 per cell: fully opaque).
_MAX_SUBPIECES = 4096
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(5)
#: Cells x sub-pieces handled per vectorised pass in ``_cell_pieces`` (bounds memory to ~10 MB).
_BLOCK_ELEMENTS = 1 << 16


@dataclass(frozen=True)
class PreintegrationTable:
    """Pre-integrated segment table for one TF and one step ``dt``.

    Attributes
    ----------
    rgb : ndarray, shape (N, N, 3)
        ``C / A`` per ``[back, front]`` pair (``Chat(s_f)`` where ``A == 0``).
    tau : ndarray, shape (N, N)
        Optical depth of a full segment of length ``dt``.
    dt : float
        Segment length (world units) the table was built for.
    lo, hi : float
        Data values of the first and last LUT position.
    """

    rgb: np.ndarray
    tau: np.ndarray
    dt: float
    lo: float = 0.0
    hi: float = 1.0

    @property
    def size(self) -> int:
        return self.tau.shape[0]

    def as_rgba32(self) -> np.ndarray:
        """The GPU texture: ``(N, N, 4)`` float32, rows = back value, ``a = tau``."""
        return np.concatenate([self.rgb, self.tau[..., None]], axis=-1).astype(np.float32)


def _cell_pieces(k_a, k_b, c_a, c_b, length):
    """Associated colour and optical depth of each LUT cell traversed over ``length``.

    ``k_a, c_a`` are kappa and Chat where the ramp enters the cell, ``k_b, c_b`` where it leaves
    (shapes ``(P,)`` and ``(P, 3)``). Returns ``(C (P, 3), tau (P,))``.
    """
    tau_piece = 0.5 * length * (k_a + k_b)
    m = int(np.clip(np.ceil(tau_piece.max() / _MAX_SUBPIECE_DEPTH), 1, _MAX_SUBPIECES))
    h = length / m
    dk = (k_b - k_a) / length  # d kappa / d t, constant within the cell
    dc = (c_b - c_a) / length
    x = 0.5 * h * (_GL_NODES + 1.0)  # (G,) local offsets within a sub-piece
    w = 0.5 * h * _GL_WEIGHTS
    colour = np.zeros_like(c_a)
    depth_so_far = np.zeros_like(k_a)
    block = max(1, _BLOCK_ELEMENTS // k_a.shape[0])  # sub-pieces per pass, to bound memory
    for j0 in range(0, m, block):
        starts = np.arange(j0, min(j0 + block, m)) * h  # (B,)
        k_start = k_a[:, None] + dk[:, None] * starts  # (P, B)
        t_abs = starts[:, None] + x  # (B, G) offset from the cell entry
        kappa = k_a[:, None, None] + dk[:, None, None] * t_abs  # (P, B, G)
        tau_local = k_start[..., None] * x + 0.5 * dk[:, None, None] * x * x
        chat = c_a[:, None, None, :] + dc[:, None, None, :] * t_abs[None, :, :, None]  # (P, B, G, 3)
        sub_c = np.einsum("pbgc,g->pbc", chat * (kappa * np.exp(-tau_local))[..., None], w)
        sub_tau = h * (k_start + 0.5 * dk[:, None] * h)
        before = depth_so_far[:, None] + np.cumsum(sub_tau, axis=1) - sub_tau
        colour += np.einsum("pbc,pb->pc", sub_c, np.exp(-before))
        depth_so_far += sub_tau.sum(axis=1)
    return colour, tau_piece


def _windows(colour, tau, d):
    """Front-to-back composite of every run of ``d`` consecutive pieces: ``(C (P-d+1, 3), tau)``."""
    index = np.arange(colour.shape[0] - d + 1)[:, None] + np.arange(d)
    t = tau[index]  # (W, d)
    before = np.cumsum(t, axis=1) - t
    c = np.einsum("wdc,wd->wc", colour[index], np.exp(-before))
    return c, t.sum(axis=1)


def build_preintegration_table(rgb, kappa, dt, lo=0.0, hi=1.0, size=None) -> PreintegrationTable:
    """Pre-integrated ``[back, front]`` table of a TF sampled at its N LUT positions.

    Parameters
    ----------
    rgb : array_like, shape (N, 3)
        ``Chat`` at the values ``lo + i / (N - 1) * (hi - lo)``.
    kappa : array_like, shape (N,)
        Extinction per world unit at the same values (non-negative, finite).
    dt : float
        Segment length in world units.
    lo, hi : float
        Value range of the LUT (stored for the lookup).
    size : int, optional
        Table size if it should differ from N; the TF is then resampled piecewise linearly onto
        ``size`` positions first (the table represents that resampled TF).

    Returns
    -------
    PreintegrationTable

    Examples
    --------
    A constant TF gives the uniform-medium closed form everywhere:

    >>> t = build_preintegration_table(np.full((4, 3), 0.5), np.full(4, 2.0), dt=0.25)
    >>> bool(np.allclose(t.tau, 0.5)), bool(np.allclose(t.rgb, 0.5))
    (True, True)
    """
    rgb = np.asarray(rgb, dtype=np.float64)
    kappa = np.asarray(kappa, dtype=np.float64)
    n = kappa.shape[0]
    if rgb.shape != (n, 3) or n < 2:
        raise ValueError(f"need rgb (N, 3) and kappa (N,) with N >= 2, got {rgb.shape} and {kappa.shape}")
    if not (np.all(np.isfinite(kappa)) and np.all(kappa >= 0) and np.all(np.isfinite(rgb))):
        raise ValueError("kappa must be finite and non-negative and rgb finite")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive finite length, got {dt}")
    if size is not None and size != n:
        old = np.linspace(0.0, 1.0, n)
        new = np.linspace(0.0, 1.0, size)
        rgb = np.stack([np.interp(new, old, rgb[:, c]) for c in range(3)], axis=-1)
        kappa = np.interp(new, old, kappa)
        n = size

    colour = np.empty((n, n, 3))
    tau = np.empty((n, n))
    diag = np.arange(n)
    tau[diag, diag] = kappa * dt
    colour[diag, diag] = rgb * segment_opacity(kappa * dt)[:, None]
    for d in range(1, n):
        length = dt / d
        up_c, up_tau = _cell_pieces(kappa[:-1], kappa[1:], rgb[:-1], rgb[1:], length)
        down_c, down_tau = _cell_pieces(kappa[1:], kappa[:-1], rgb[1:], rgb[:-1], length)
        front = np.arange(n - d)
        c, t = _windows(up_c, up_tau, d)  # ramp from front f up to back f + d
        colour[front + d, front], tau[front + d, front] = c, t
        c, t = _windows(down_c[::-1], down_tau[::-1], d)  # window g starts at front n - 1 - g
        colour[n - 1 - d - front, n - 1 - front], tau[n - 1 - d - front, n - 1 - front] = c, t

    opacity = segment_opacity(tau)
    front_rgb = np.broadcast_to(rgb[None, :, :], colour.shape)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(opacity[..., None] > 0, colour / opacity[..., None], front_rgb)
    return PreintegrationTable(rgb=ratio, tau=tau, dt=float(dt), lo=float(lo), hi=float(hi))


def _texel_position(values, lo, hi, n):
    t = np.clip((np.asarray(values, dtype=np.float64) - lo) / (hi - lo), 0.0, 1.0)
    p = t * (n - 1)  # GPU coordinate (t (N-1) + 0.5) / N minus the half-texel centre offset
    i0 = np.minimum(np.floor(p).astype(np.intp), n - 2)
    return i0, p - i0


def preintegrated_lookup(table: PreintegrationTable, s_f, s_b):
    """Bilinear lookup of ``(rgb, tau)`` for segments with front value ``s_f`` and back value ``s_b``.

    Identical to a GPU ``GL_LINEAR`` fetch of the table texture at texel-centred coordinates
    ``((t (N-1) + 0.5) / N)`` with ``t = clamp((v - lo) / (hi - lo), 0, 1)`` (in float64, without
    the GPU's reduced filtering-weight precision).

    Parameters
    ----------
    table : PreintegrationTable
    s_f, s_b : array_like
        Data values at the segment's front and back ends (same shape).

    Returns
    -------
    rgb : ndarray, shape (..., 3)
    tau : ndarray, shape (...)
        Optical depth of a full ``dt`` segment; scale by ``l / dt`` for a segment of length ``l``.

    Examples
    --------
    >>> t = build_preintegration_table(np.eye(3)[[0, 1]], np.array([1.0, 3.0]), dt=1.0)
    >>> rgb, tau = preintegrated_lookup(t, [0.0, 1.0, 0.5], [0.0, 1.0, 0.5])
    >>> tau.tolist()
    [1.0, 3.0, 2.0]
    """
    n = table.size
    f0, wf = _texel_position(s_f, table.lo, table.hi, n)
    b0, wb = _texel_position(s_b, table.lo, table.hi, n)

    def bilinear(grid):
        wf_, wb_ = (wf, wb) if grid.ndim == 2 else (wf[..., None], wb[..., None])
        top = grid[b0, f0] * (1 - wf_) + grid[b0, f0 + 1] * wf_
        bottom = grid[b0 + 1, f0] * (1 - wf_) + grid[b0 + 1, f0 + 1] * wf_
        return top * (1 - wb_) + bottom * wb_

    return bilinear(table.rgb), bilinear(table.tau)
