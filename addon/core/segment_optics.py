"""Segment opacity and front-to-back compositing: the per-sample numerics of the ray integral.

Pure numpy, no ``bpy``. The float64 functions are the reference; the ``_f32`` functions emulate
the GLSL shader formula of ``docs/CONVENTIONS.md`` operation by operation in float32, so the
guards (Taylor series for faint media, clamp for opaque media, accumulate form of the
transmittance, two-level sums) can be tested on the CPU.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "COMPOSITE_BLOCK",
    "OPTICAL_DEPTH_CLAMP",
    "TAYLOR_LIMIT",
    "composite_front_to_back",
    "composite_front_to_back_f32",
    "naive_opacity_f32",
    "segment_opacity",
    "segment_opacity_f32",
]

#: Largest optical depth per segment: exp(-80) is below float32 resolution of 1, so A is 1.
OPTICAL_DEPTH_CLAMP = 80.0
#: Segments the shader sums in one block before folding it into the total (``COMPOSITE_BLOCK`` in
#: gpu_shaders/composite_lib.glsl; a test checks they agree).
COMPOSITE_BLOCK = 64
#: Below this optical depth the shader uses the Taylor series; its truncation error there is
#: x^3 / 24 relative (1.1e-6), and ``1 - exp(-x)`` above it loses at most ~2e-6 to cancellation.
TAYLOR_LIMIT = 0.03


def segment_opacity(x):
    """Opacity ``A = 1 - exp(-x)`` of a segment with optical depth ``x = kappa * dt``, float64.

    Uses ``-expm1(-x)`` so faint media keep full relative precision, with ``x`` clamped to
    ``[0, 80]`` so infinite extinction gives ``A = 1`` instead of NaN.

    Parameters
    ----------
    x : array_like
        Optical depth (non-negative; ``inf`` allowed).

    Returns
    -------
    ndarray
        Opacity in ``[0, 1]``, float64.

    Examples
    --------
    >>> segment_opacity([0.0, 1e-12, 1.0, np.inf]).round(15).tolist()
    [0.0, 1e-12, 0.632120558828558, 1.0]
    """
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, OPTICAL_DEPTH_CLAMP)
    return -np.expm1(-x)


def segment_opacity_f32(x):
    """Float32 emulation of the shader's ``segment_opacity`` (CONVENTIONS.md), operation by operation.

    ``x = min(x, 80)``; ``A = x - x^2/2 + x^3/6`` if ``x < 0.03`` else ``1 - exp(-x)``, every
    operation rounded to float32. GLSL has no ``expm1``; the series keeps the relative error
    below 1e-5 for faint media where ``1 - exp(-x)`` would cancel.

    Parameters
    ----------
    x : array_like
        Optical depth, converted to float32 first (as the shader receives it).

    Returns
    -------
    ndarray
        Opacity, float32.

    Examples
    --------
    >>> a = segment_opacity_f32([1e-9, 0.5, np.inf])
    >>> a.dtype, bool(abs(a[0] / 1e-9 - 1) < 1e-6), float(a[2])
    (dtype('float32'), True, 1.0)
    """
    f = np.float32
    x = np.minimum(np.asarray(x, dtype=f), f(OPTICAL_DEPTH_CLAMP))
    x2 = x * x
    taylor = x - x2 * f(0.5) + x2 * x * f(1.0 / 6.0)
    direct = f(1.0) - np.exp(-x)
    return np.where(x < f(TAYLOR_LIMIT), taylor, direct).astype(f)


def naive_opacity_f32(alpha, ratio):
    """Classical opacity correction ``1 - (1 - alpha)^ratio`` in float32: the form VolRay does NOT use.

    Kept so tests can show the failure the extinction form prevents: ``1 - alpha`` rounds to 1
    in float32 for ``alpha`` below ~6e-8, so faint media vanish (100% error) and lose several
    digits well above that.

    Parameters
    ----------
    alpha : array_like
        Opacity for the reference step.
    ratio : array_like
        New step divided by the reference step.

    Returns
    -------
    ndarray
        Corrected opacity, float32.

    Examples
    --------
    >>> float(naive_opacity_f32(1e-9, 1.0))
    0.0
    """
    f = np.float32
    alpha = np.asarray(alpha, dtype=f)
    return (f(1.0) - np.power(f(1.0) - alpha, np.asarray(ratio, dtype=f))).astype(f)


def _composite(colors, opacities, dtype, block=None):
    colors = np.asarray(colors, dtype=dtype)
    opacities = np.asarray(opacities, dtype=dtype)
    if colors.shape[:-1] != opacities.shape or colors.shape[-1] != 3:
        raise ValueError(f"colors must have shape opacities.shape + (3,), got {colors.shape} and {opacities.shape}")
    # Samples along the last axis of opacities; move them first so each step is one vector op.
    c = np.moveaxis(colors, -2, 0)
    a = np.moveaxis(opacities, -1, 0)
    acc_c = np.zeros(c.shape[1:], dtype=dtype)
    acc_a = np.zeros(a.shape[1:], dtype=dtype)
    one = dtype(1.0)
    if not block:
        for c_i, a_i in zip(c, a):
            # Accumulate A rather than multiply T = prod(1 - A): the product is stuck at 1 in float32
            # when every 1 - A_i rounds to 1 (tiny steps), the sum is not.
            remaining = one - acc_a
            acc_c += remaining[..., None] * c_i
            acc_a += remaining * a_i
        return np.concatenate([acc_c, acc_a[..., None]], axis=-1)
    # Two levels, as the shader (gpu_shaders/composite_lib.glsl): a block of at most `block`
    # segments in a plain sum, folded into the total; `remaining` is 1 - total A at the last fold.
    block_c, block_a = np.zeros_like(acc_c), np.zeros_like(acc_a)
    remaining = np.ones_like(acc_a)
    for k, (c_i, a_i) in enumerate(zip(c, a), start=1):
        w = remaining - block_a
        block_c += w[..., None] * c_i
        block_a += w * a_i
        if k % block == 0:
            acc_c, acc_a = acc_c + block_c, acc_a + block_a
            block_c, block_a = np.zeros_like(acc_c), np.zeros_like(acc_a)
            remaining = one - acc_a
    return np.concatenate([acc_c + block_c, (acc_a + block_a)[..., None]], axis=-1)


def composite_front_to_back(colors, opacities):
    """Front-to-back compositing of associated colours along the last sample axis, float64.

    ``C_acc += (1 - A_acc) C_i``, ``A_acc += (1 - A_acc) A_i`` (CONVENTIONS.md), vectorised over
    any leading (ray) axes.

    Parameters
    ----------
    colors : array_like, shape (..., n, 3)
        Associated (premultiplied) colour of each segment, ``C_i = Chat_i * A_i``.
    opacities : array_like, shape (..., n)
        Opacity ``A_i`` of each segment, front first.

    Returns
    -------
    ndarray, shape (..., 4)
        Premultiplied RGBA.

    Examples
    --------
    >>> composite_front_to_back([[0.5, 0, 0], [0, 0.25, 0]], [0.5, 0.5]).tolist()
    [0.5, 0.125, 0.0, 0.75]
    """
    return _composite(colors, opacities, np.float64)


def composite_front_to_back_f32(colors, opacities, block=COMPOSITE_BLOCK):
    """Float32 emulation of the shader's compositing loop (``composite_front_to_back`` in float32).

    ``block`` (the shader's ``COMPOSITE_BLOCK``) sums in two levels like ``gpu_shaders/composite_lib.glsl``:
    each segment adds ``w C_i``, ``w A_i`` with ``w = remaining - A_block`` into a block, which is folded into
    the total every ``block`` segments (``remaining = 1 - A_total`` after each fold); the result is
    total + block. ``block=None`` is the single plain sum, which drifts by up to ~1e-3 (relative) over
    65,000 faint segments (the shader folds every ``block`` loop steps, jumps over empty space included;
    without jumps that is every ``block`` segments, as here).

    Examples
    --------
    >>> rgba = composite_front_to_back_f32([[0.5, 0, 0], [0, 0.25, 0]], [0.5, 0.5])
    >>> rgba.dtype, rgba.tolist()
    (dtype('float32'), [0.5, 0.125, 0.0, 0.75])
    """
    return _composite(colors, opacities, np.float32, block)
