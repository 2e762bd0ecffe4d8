"""The transfer function (TF): data value -> linear colour and extinction per world unit.

A ``TransferFunction`` holds the window (``domain``, ``gamma``, ``invert``) and, as
piecewise-linear functions of the *windowed* value ``t`` in [0, 1], a colour (a built-in
colour map or control points in linear RGB, not premultiplied) and an opacity per
reference length ``alpha_ref`` (the classical DVR TF value). The opacity is converted once,
in float64, to an extinction ``kappa = -log1p(-alpha_ref) / L_ref`` per world unit
(docs/CONVENTIONS.md, docs/NUMERICS.md). ``bake`` tabulates the TF into the LUT the
GPU samples; ``Lut.lookup`` is that same lookup in float64 for the reference renderer.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass

import numpy as np

from . import choices, colormaps
from .colormaps import COLORMAPS
from .windowing import data_range, shaped, window, window_from_level_width

__all__ = [
    "as_dict",
    "ALPHA_MAX",
    "DEFAULT_LUT_SIZE",
    "LUT_KINK_ERROR",
    "MAX_LUT_SIZE",
    "PRESETS",
    "REF_UNITS",
    "Lut",
    "TransferFunction",
    "TransferFunctionError",
    "extinction_from_opacity",
    "opacity_from_extinction",
    "preset",
    "preset_for_data",
]

ALPHA_MAX = 1.0 - 1e-12
"""Opacities are clamped to this before ``-log1p(-alpha)``: ``alpha_ref = 1`` gives the finite
``kappa * L_ref = -log1p(-ALPHA_MAX) = 27.63104`` (a segment of length L_ref keeps 1e-12 of the light)."""

DEFAULT_LUT_SIZE = 4096
"""LUT entries used unless the TF's control points need more (see ``TransferFunction.lut_size``)."""

MAX_LUT_SIZE = 16384
"""Largest LUT: OpenGL 4.1+ guarantees ``GL_MAX_TEXTURE_SIZE >= 16384`` (Blender needs 4.3)."""

REF_UNITS = choices.ids(choices.REF_UNITS)

LUT_KINK_ERROR = 2.5e-4
"""Error bound ``lut_size`` sizes the table for, at the kinks of the piecewise-linear TF."""

FORMAT_NAME = "volray-tf"
FORMAT_VERSION = 2
"""Newest ``volray-tf`` version this VolRay reads. Version 2 added ``gradient_opacity_points``; a TF
without them is still written as version 1, so older VolRays keep reading it."""


class TransferFunctionError(ValueError):
    """A transfer function (or its JSON) is invalid; the message says what and where."""


def _check_ref_length(ref_length):
    ref_length = float(ref_length)
    if not (math.isfinite(ref_length) and ref_length > 0):
        raise TransferFunctionError(f"ref_length must be a finite number > 0, got {ref_length!r}")
    return ref_length


def extinction_from_opacity(alpha_ref, ref_length):
    """Extinction per unit length from the opacity of a reference length, in float64.

    ``kappa = -log1p(-alpha) / ref_length`` with ``alpha`` clamped to ``ALPHA_MAX`` (1 - 1e-12),
    so ``alpha_ref = 1`` gives the large finite ``27.63104 / ref_length``.

    Parameters
    ----------
    alpha_ref : array_like
        Opacity of a slab ``ref_length`` thick, in [0, 1]. NaN propagates.
    ref_length : float
        Reference length ``L_ref`` (> 0), in the length unit ``kappa`` is wanted per.

    Returns
    -------
    ndarray
        float64 extinction, same shape.

    Raises
    ------
    TransferFunctionError
        If an opacity is outside [0, 1] or ``ref_length`` is not a finite positive number.

    Examples
    --------
    >>> extinction_from_opacity([0.0, 0.5, 1.0], 2.0).round(6)
    array([ 0.      ,  0.346574, 13.815522])
    """
    ref_length = _check_ref_length(ref_length)
    alpha = np.asarray(alpha_ref, dtype=np.float64)
    if np.any((alpha < 0) | (alpha > 1)):
        raise TransferFunctionError("opacity (alpha_ref) must be in [0, 1]")
    return -np.log1p(-np.minimum(alpha, ALPHA_MAX)) / ref_length


def opacity_from_extinction(kappa, ref_length):
    """Opacity of a slab ``ref_length`` thick from an extinction; the inverse of ``extinction_from_opacity``.

    ``alpha = -expm1(-kappa * ref_length)`` (accurate for faint media, where ``1 - exp`` is not).

    Parameters
    ----------
    kappa : array_like
        Extinction per unit length, >= 0. NaN propagates.
    ref_length : float
        Reference length (> 0), in the same unit.

    Returns
    -------
    ndarray
        float64 opacity in [0, 1], same shape.

    Examples
    --------
    >>> float(opacity_from_extinction(extinction_from_opacity(1e-9, 0.5), 0.5))
    1e-09
    """
    ref_length = _check_ref_length(ref_length)
    kappa = np.asarray(kappa, dtype=np.float64)
    if np.any(kappa < 0):
        raise TransferFunctionError("extinction (kappa) must be >= 0")
    return -np.expm1(-kappa * ref_length)


def _finite(x, where):
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise TransferFunctionError(f"{where} must be a number, got {x!r}")
    try:
        value = float(x)
    except OverflowError:  # an int beyond float's range (JSON may hold one)
        raise TransferFunctionError(f"{where} must be finite, got an integer of {len(str(abs(x)))} digits") from None
    if not math.isfinite(value):
        raise TransferFunctionError(f"{where} must be finite, got {value!r}")
    return value + 0.0  # -0.0 -> 0.0, so equal TFs serialise (and hash) equally


def _points(points, where, width, value_range, position_range=(0.0, 1.0)):
    """Validate control points ``(t, value...)`` and return them as a tuple of float tuples."""
    if isinstance(points, np.ndarray):
        points = points.tolist()
    if not isinstance(points, (list, tuple)) or len(points) == 0:
        raise TransferFunctionError(f"{where} must be a non-empty list of points, got {points!r}")
    out = []
    for k, point in enumerate(points):
        if isinstance(point, np.ndarray):
            point = point.tolist()
        if not isinstance(point, (list, tuple)) or len(point) != width:
            raise TransferFunctionError(f"{where}[{k}] must be a list of {width} numbers, got {point!r}")
        row = tuple(_finite(x, f"{where}[{k}][{i}]") for i, x in enumerate(point))
        if not position_range[0] <= row[0] <= position_range[1]:
            lo_pos, hi_pos = (f"{x:g}" for x in position_range)
            raise TransferFunctionError(f"{where}[{k}]: position {row[0]!r} must be in [{lo_pos}, {hi_pos}]")
        if out and row[0] <= out[-1][0]:
            raise TransferFunctionError(
                f"{where}[{k}]: position {row[0]!r} must be greater than the previous one, {out[-1][0]!r} "
                "(positions are strictly increasing)"
            )
        lo, hi = value_range
        if not all(lo <= x <= hi for x in row[1:]):
            raise TransferFunctionError(f"{where}[{k}]: values {row[1:]} must be in [{lo}, {hi}]")
        out.append(row)
    return tuple(out)


@dataclass(frozen=True)
class TransferFunction:
    """A 1D transfer function: window plus colour and opacity as functions of the windowed value.

    Attributes
    ----------
    domain : tuple of float
        ``(lo, hi)``, the window in data units, ``hi >= lo`` (``hi == lo`` is a step at ``lo``).
    opacity_points : tuple of (t, alpha_ref)
        Opacity per reference length in [0, 1] at windowed positions ``t`` (strictly
        increasing, in [0, 1]); piecewise linear in ``t``, constant beyond the end points.
    colormap : str or None
        Name of a built-in colour map (``colormaps.COLORMAPS``) giving the colour over ``t``.
    color_points : tuple of (t, r, g, b) or None
        Linear RGB (not premultiplied, >= 0) at positions ``t``, piecewise linear. Give either
        ``colormap`` or ``color_points``; with neither, the colour map is ``'grayscale'``.
    gamma : float
        Exponent of the window (``windowing.window``), > 0.
    invert : bool
        Reverse the window (``lo`` maps to ``t = 1``).
    ref_length : float
        ``L_ref`` (> 0): ``alpha_ref`` is the opacity of a slab this thick.
    ref_unit : {'voxel', 'world'}
        Unit of ``ref_length``: world units, or voxels of the volume's spacing (``voxel_size``
        passed to ``classify`` and ``bake``).
    gradient_opacity_points : tuple of (g, factor) or None
        Optional opacity modulation by the gradient magnitude ``g = |grad v|`` in data units per
        world unit (``g >= 0``, strictly increasing; ``factor`` in [0, 1], piecewise linear,
        constant beyond the end points): ``alpha_ref(v, g) = alpha_ref(v) * factor(g)``. None
        (the default) means no modulation, so a renderer needs no gradient (``needs_gradient``).
        The 1D LUT (``bake``) does not contain it; ``classify(..., gradient_magnitude=g)`` does.

    Examples
    --------
    >>> tf = TransferFunction(domain=(0.0, 100.0), opacity_points=((0.0, 0.0), (1.0, 0.5)))
    >>> rgb, kappa = tf.classify([50.0, 100.0])
    >>> rgb[:, 0].round(4), kappa.round(4)
    (array([0.2143, 1.    ]), array([0.2877, 0.6931]))
    """

    domain: tuple = (0.0, 1.0)
    opacity_points: tuple = ((0.0, 0.0), (1.0, 1.0))
    colormap: str | None = None
    color_points: tuple | None = None
    gamma: float = 1.0
    invert: bool = False
    ref_length: float = 1.0
    ref_unit: str = "voxel"
    gradient_opacity_points: tuple | None = None

    def __post_init__(self):
        # Normalising to plain tuples of floats makes the TF hashable and its JSON canonical.
        def set_field(name, value):
            object.__setattr__(self, name, value)

        set_field("domain", self._checked_domain(self.domain))
        set_field("opacity_points", _points(self.opacity_points, "opacity_points", 2, (0.0, 1.0)))
        set_field("colormap", self._checked_colormap())
        if self.color_points is not None:
            # Linear RGB may exceed 1 (emission brighter than white); it cannot be negative.
            set_field("color_points", _points(self.color_points, "color_points", 4, (0.0, math.inf)))
        set_field("gamma", _finite(self.gamma, "gamma"))
        if self.gamma <= 0:
            raise TransferFunctionError(f"gamma must be > 0, got {self.gamma!r}")
        if not isinstance(self.invert, (bool, np.bool_)):
            raise TransferFunctionError(f"invert must be true or false, got {self.invert!r}")
        set_field("invert", bool(self.invert))
        set_field("ref_length", _check_ref_length(_finite(self.ref_length, "ref_length")))
        if self.ref_unit not in REF_UNITS:
            raise TransferFunctionError(f"ref_unit must be one of {', '.join(REF_UNITS)}, got {self.ref_unit!r}")
        if self.gradient_opacity_points is not None:
            set_field("gradient_opacity_points", _points(self.gradient_opacity_points, "gradient_opacity_points", 2,
                                                         (0.0, 1.0), position_range=(0.0, math.inf)))

    @property
    def needs_gradient(self):
        """Whether classification depends on the gradient magnitude (``gradient_opacity_points`` is set).

        >>> TransferFunction().needs_gradient, TransferFunction(gradient_opacity_points=((0, 0), (5, 1))).needs_gradient
        (False, True)
        """
        return self.gradient_opacity_points is not None

    def gradient_factor(self, gradient_magnitude):
        """Opacity factor in [0, 1] at gradient magnitudes (data units per world unit); 1 without modulation.

        >>> TransferFunction(gradient_opacity_points=((0.0, 0.0), (10.0, 1.0))).gradient_factor([5.0, 20.0])
        array([0.5, 1. ])
        """
        g = np.asarray(gradient_magnitude, dtype=np.float64)
        if self.gradient_opacity_points is None:
            return np.ones_like(g)
        points = np.array(self.gradient_opacity_points)
        return np.interp(g, points[:, 0], points[:, 1])

    @staticmethod
    def _checked_domain(domain):
        if not isinstance(domain, (list, tuple, np.ndarray)) or len(domain) != 2:
            raise TransferFunctionError(f"domain must be two numbers (lo, hi), got {domain!r}")
        lo, hi = (_finite(x, f"domain[{i}]") for i, x in enumerate(domain))
        if hi < lo:
            raise TransferFunctionError(f"domain must have hi >= lo, got ({lo!r}, {hi!r})")
        if not math.isfinite(hi - lo):  # (v - lo) / (hi - lo) would be 0 for every value: a blank image
            raise TransferFunctionError(f"domain ({lo!r}, {hi!r}) is wider than a float64 can hold (hi - lo "
                                        "overflows); narrow it")
        return lo, hi

    def _checked_colormap(self):
        if self.colormap is not None and self.color_points is not None:
            raise TransferFunctionError("give either colormap or color_points, not both")
        if self.color_points is not None:
            return None
        name = "grayscale" if self.colormap is None else self.colormap
        if name not in COLORMAPS:
            raise TransferFunctionError(f"unknown colormap {name!r}; known colour maps: {', '.join(COLORMAPS)}")
        return name

    # -- evaluation ------------------------------------------------------------------------

    def windowed(self, values):
        """Windowed values ``t`` in [0, 1] (float64; NaN stays NaN), see ``windowing.window``.

        >>> TransferFunction(domain=(-1000.0, 1000.0)).windowed([0, 2000])
        array([0.5, 1. ])
        """
        return window(values, *self.domain, gamma=self.gamma, invert=self.invert)

    def color(self, t):
        """Linear RGB at windowed positions ``t``, float64, shape ``t.shape + (3,)``.

        >>> TransferFunction(color_points=((0.0, 1.0, 0.0, 0.0), (1.0, 0.0, 0.0, 1.0))).color([0.25])
        array([[0.75, 0.  , 0.25]])
        """
        positions, rgb = self._color_points_array()
        t = np.asarray(t, dtype=np.float64)
        return np.stack([np.interp(t, positions, rgb[:, c]) for c in range(3)], axis=-1)

    def _color_points_array(self):
        if self.colormap is not None:
            return colormaps.colormap(self.colormap)
        points = np.array(self.color_points)
        return points[:, 0], points[:, 1:]

    def opacity(self, t):
        """Opacity per reference length ``alpha_ref`` at windowed positions ``t``, float64.

        >>> TransferFunction(opacity_points=((0.5, 0.0), (1.0, 0.8))).opacity([0.0, 0.75, 1.0])
        array([0. , 0.4, 0.8])
        """
        points = np.array(self.opacity_points)
        return np.interp(np.asarray(t, dtype=np.float64), points[:, 0], points[:, 1])

    def ref_length_world(self, voxel_size=1.0):
        """``L_ref`` in world units: ``ref_length``, times ``voxel_size`` if ``ref_unit == 'voxel'``.

        >>> TransferFunction(ref_length=2.0, ref_unit="voxel").ref_length_world(0.5)
        1.0
        """
        if self.ref_unit == "world":
            return self.ref_length
        voxel_size = float(voxel_size)
        if not (math.isfinite(voxel_size) and voxel_size > 0):
            raise TransferFunctionError(f"voxel_size must be a finite number > 0, got {voxel_size!r}")
        return self.ref_length * voxel_size

    def classify(self, values, voxel_size=1.0, gradient_magnitude=None):
        """Colour and extinction of data values, evaluated exactly (no table), in float64.

        Parameters
        ----------
        values : array_like
            Data values (data units), any shape.
        voxel_size : float, optional
            World length of one voxel (the smallest spacing); used when ``ref_unit == 'voxel'``.
        gradient_magnitude : array_like, optional
            ``|grad v|`` per value (data units per world unit, broadcast with ``values``); the
            extinction is multiplied by ``gradient_factor`` of it (for faint media the same as
            scaling the opacity; scaling extinction is what the shader can do without a
            ``log1p``, and it keeps the opacity-correction formula exact). Ignored when the TF
            has no gradient opacity; without it the modulation is not applied.

        Returns
        -------
        rgb : ndarray
            float64, ``values.shape + (3,)``, linear RGB, not premultiplied.
        kappa : ndarray
            float64, ``values.shape``, extinction per world unit.
            NaN values are transparent: ``rgb = 0`` and ``kappa = 0``.

        Examples
        --------
        >>> tf = TransferFunction(opacity_points=((0.0, 0.5),), ref_length=2.0, ref_unit="world")
        >>> tf.classify([np.nan, 0.3])[1].round(6)
        array([0.      , 0.346574])
        """
        return self._classify_windowed(self.windowed(values), voxel_size, gradient_magnitude)

    def _classify_windowed(self, t, voxel_size=1.0, gradient_magnitude=None):
        """``classify`` of windowed positions ``t`` (NaN: transparent)."""
        nan = np.isnan(t)
        t = np.where(nan, 0.0, t)
        rgb = self.color(t)
        alpha = self.opacity(t)
        kappa = extinction_from_opacity(alpha, self.ref_length_world(voxel_size))
        if gradient_magnitude is not None and self.needs_gradient:
            kappa = kappa * self.gradient_factor(gradient_magnitude)
        return np.where(nan[..., None], 0.0, rgb), np.where(nan, 0.0, kappa)

    # -- baking ----------------------------------------------------------------------------

    def _kink_strength(self):
        """Largest change of slope, per unit of the window's linear coordinate ``s``, at any control point.

        The LUT is uniform in ``s = (v - lo) / (hi - lo)`` while ``t = s ** gamma`` (or ``1 - s ** gamma``),
        so a point at ``t`` sits at ``s = t ** (1 / gamma)`` (or ``(1 - t) ** (1 / gamma)``); slopes
        are the chords between neighbouring points, zero beyond the end points.
        """
        positions, rgb = self._color_points_array()
        opacity = np.array(self.opacity_points)
        return max(self._kinks(positions, rgb), self._kinks(opacity[:, 0], opacity[:, 1:]))

    def _kinks(self, t, values):
        s = (1.0 - t if self.invert else t) ** (1.0 / self.gamma)
        order = np.argsort(s)
        s, values = s[order], values[order]
        slopes = np.diff(values, axis=0) / np.maximum(np.diff(s), 1e-300)[:, None]
        zero = np.zeros((1, values.shape[1]))
        return float(np.abs(np.diff(np.concatenate([zero, slopes, zero]), axis=0)).max())

    def lut_size(self):
        """LUT size ``bake()`` uses by default: ``DEFAULT_LUT_SIZE`` (4096), more for steep TFs.

        The table is exact at its entries and linear between them. Its error comes from the
        kinks at control points, at most ``h * |slope change| / 4`` for entry spacing
        ``h = 1 / (N - 1)`` (slopes per unit of the window), so the size grows until that bound is
        ``LUT_KINK_ERROR`` (2.5e-4, 1/16 of an 8-bit step), up to ``MAX_LUT_SIZE`` (16384).

        Measured against ``classify`` at this size (``test_lut_matches_classify``; max over 600k
        values): the presets, colour <= 1.2e-4 and ``alpha_ref`` <= 1.9e-4; 200 random TFs (2-7
        opacity points >= 0.05 apart, every colour map, gamma 1-2, inverted or not), colour <= 1.3e-4
        and ``alpha_ref`` <= 4.5e-4 (the worst ones want more than 16384 entries). Two errors a
        uniform table cannot remove: (1) where ``alpha_ref`` climbs to 1, ``kappa = -log1p(-alpha)``
        jumps to 27.6 / L_ref within one entry, an ``alpha_ref`` error up to the opacity change
        across one entry (1.5e-3 for a ramp 0 -> 1 over 1% of the window, 16384 entries);
        (2) ``gamma < 1`` makes ``t = s ** gamma`` infinitely steep at the bottom of the window
        (1.8e-3 in ``alpha_ref`` for ``gamma = 0.5`` with opacity rising from ``t = 0``). A
        narrower window reduces both.

        >>> TransferFunction(opacity_points=((0.0, 0.0), (1.0, 0.5))).lut_size()
        4096
        >>> TransferFunction(opacity_points=((0.25, 0.0), (0.375, 1.0))).lut_size()  # slope 8 per window
        8001
        """
        wanted = math.ceil(self._kink_strength() / (4.0 * LUT_KINK_ERROR)) + 1
        return int(min(max(DEFAULT_LUT_SIZE, wanted), MAX_LUT_SIZE))

    def lut_domain(self):
        """Domain of the baked table: ``domain``, widened below ``lo`` if it has zero width.

        A zero-width window is a step at ``lo``; the table cannot divide by ``hi - lo = 0``, so it
        spans ``(lo - d, lo)`` with ``d = max(|lo|, 1) * 2**-20`` (above float32 resolution, so the
        GPU resolves it): values ``>= lo`` get the ``t = 1`` entry, values ``<= lo - d`` the ``t = 0`` one.

        >>> TransferFunction(domain=(5.0, 5.0)).lut_domain()
        (4.999995231628418, 5.0)
        """
        lo, hi = self.domain
        if hi > lo:
            return lo, hi
        return lo - max(abs(lo), 1.0) * 2.0**-20, lo

    def bake(self, size=None, voxel_size=1.0):
        """Tabulate the TF into the GPU's LUT (docs/CONVENTIONS.md, "Baked table").

        Parameters
        ----------
        size : int, optional
            Number of entries ``N`` (2 .. ``MAX_LUT_SIZE``); default ``lut_size()``.
        voxel_size : float, optional
            World length of one voxel, for ``ref_unit == 'voxel'``.

        Returns
        -------
        Lut
            Entry ``i`` holds ``classify(lo + i / (N - 1) * (hi - lo))`` over ``lut_domain()``.

        Examples
        --------
        >>> lut = TransferFunction(domain=(0.0, 10.0)).bake(size=3)
        >>> lut.table
        array([[ 0.        ,  0.        ,  0.        ,  0.        ],
               [ 0.21429917,  0.21429917,  0.21429917,  0.6931472 ],
               [ 1.        ,  1.        ,  1.        , 27.631042  ]],
              dtype=float32)
        """
        n = self.lut_size() if size is None else int(size)
        if not 2 <= n <= MAX_LUT_SIZE:
            raise TransferFunctionError(f"LUT size must be in 2 .. {MAX_LUT_SIZE}, got {size!r}")
        lo, hi = self.lut_domain()
        fraction = np.arange(n) / (n - 1)
        if self.domain[1] > self.domain[0]:  # the entries' windowed positions from their fractions, never through data
            # units, where an offset window (1e14 + [0, 1]) would round them to a staircase of 1/64 of its width
            rgb, kappa = self._classify_windowed(shaped(fraction, self.gamma, self.invert), voxel_size)
        else:  # a zero-width window's table spans (lo - d, lo): the step is at its last entry
            values = lo + fraction * (hi - lo)
            values[-1] = hi  # exactly, so the last entry is classified at the end of the window
            rgb, kappa = self.classify(values, voxel_size)
        table = np.empty((n, 4), dtype=np.float32)
        with np.errstate(over="ignore"):  # reported just below, with what to do
            table[:, :3] = rgb
            table[:, 3] = kappa
        if not np.all(np.isfinite(table[:, :3])):
            raise TransferFunctionError("a colour overflows float32 (beyond 3.4e38): use colours of a sane size "
                                        "(linear RGB, 1 is white)")
        if not np.all(np.isfinite(table)):
            raise TransferFunctionError(
                f"the extinction overflows float32 (ref_length {self.ref_length_world(voxel_size)!r} world units "
                "is too small): use a larger ref_length"
            )
        table.flags.writeable = False
        return Lut(table=table, domain=(lo, hi))

    def content_hash(self):
        """Stable hex SHA-256 of the TF's canonical JSON, for caching baked tables.

        Equal TFs have equal hashes across runs and machines (floats are written exactly).

        >>> TransferFunction().content_hash() == TransferFunction(colormap="grayscale").content_hash()
        True
        """
        # Memoised: the TF is immutable, and draw code asks for the hash of the same TF every frame.
        cached = self.__dict__.get("_content_hash")
        if cached is None:
            cached = hashlib.sha256(_canonical_json(self).encode("utf-8")).hexdigest()
            object.__setattr__(self, "_content_hash", cached)
        return cached


@dataclass(frozen=True, eq=False)
class Lut:
    """A baked TF table, as the GPU samples it.

    Attributes
    ----------
    table : ndarray
        float32, shape ``(N, 4)``: ``rgb = Chat`` (linear, not premultiplied), ``a = kappa`` per
        world unit, at values ``lo + i / (N - 1) * (hi - lo)`` (read-only).
    domain : tuple of float
        ``(lo, hi)`` with ``hi > lo`` (see ``TransferFunction.lut_domain``).
    """

    table: np.ndarray
    domain: tuple

    @property
    def size(self):
        """Number of entries ``N``."""
        return int(self.table.shape[0])

    def lookup(self, values):
        """The GPU's clamped, linearly interpolated table lookup, in float64.

        ``t = clamp((v - lo) / (hi - lo), 0, 1)``, ``x = t * (N - 1)``, interpolate entries
        ``floor(x)`` and ``floor(x) + 1`` with weight ``x - floor(x)`` (a 1D texture with linear
        filtering, clamp-to-edge, at ``(x + 0.5) / N``). The float32 entries are used as stored.
        Hardware filtering computes the weight in fixed point with 8 fractional bits (NVIDIA
        documents this; an error up to 1/512 of the step between two entries), which this exact
        lerp does not model; a shader that needs more does the lerp itself from two fetches. NaN values
        are transparent (``rgb = 0``, ``kappa = 0``), as in ``TransferFunction.classify``.

        Parameters
        ----------
        values : array_like
            Data values (data units), any shape.

        Returns
        -------
        rgb : ndarray
            float64, ``values.shape + (3,)``.
        kappa : ndarray
            float64, ``values.shape``.

        Examples
        --------
        >>> lut = Lut(table=np.array([[0, 0, 0, 0], [1, 1, 1, 4]], dtype=np.float32), domain=(0.0, 2.0))
        >>> lut.lookup([-1.0, 0.5, 9.0])[1]
        array([0., 1., 4.])
        """
        lo, hi = self.domain
        v = np.asarray(values, dtype=np.float64)
        nan = np.isnan(v)
        t = np.clip((np.where(nan, lo, v) - lo) / (hi - lo), 0.0, 1.0)
        x = t * (self.size - 1)
        i0 = np.minimum(np.floor(x).astype(np.intp), self.size - 2)
        f = (x - i0)[..., None]
        table = self.table.astype(np.float64)
        rgba = np.where(nan[..., None], 0.0, table[i0] * (1.0 - f) + table[i0 + 1] * f)
        return rgba[..., :3], rgba[..., 3]


# -- canonical description (the hash's identity; io/tf_json.py writes and reads it as text) -----------------


def as_dict(tf):
    """The TF as plain values in the ``volray-tf`` document layout (docs/TF_JSON.md), keys in file order.

    >>> as_dict(TransferFunction())["format"], as_dict(TransferFunction())["version"]
    ('volray-tf', 1)
    """
    version = 2 if tf.gradient_opacity_points is not None else 1  # the oldest version that holds the TF
    d = {"format": FORMAT_NAME, "version": version, "domain": list(tf.domain), "gamma": tf.gamma}
    d["invert"] = tf.invert
    if tf.colormap is not None:
        d["colormap"] = tf.colormap
    else:
        d["color_points"] = [list(p) for p in tf.color_points]
    d["opacity_points"] = [list(p) for p in tf.opacity_points]
    d["ref_length"] = tf.ref_length
    d["ref_unit"] = tf.ref_unit
    if tf.gradient_opacity_points is not None:
        d["gradient_opacity_points"] = [list(p) for p in tf.gradient_opacity_points]
    return d


def _canonical_json(tf):
    return json.dumps(as_dict(tf), sort_keys=True, separators=(",", ":"), allow_nan=False)


# -- presets ---------------------------------------------------------------------------------
# Each preset is a shape in windowed coordinates t plus a default window; ``preset(name, domain)``
# keeps the shape and stretches it over another window. CT windows are in Hounsfield units (HU).

CT_BONE_WINDOW = window_from_level_width(500.0, 2000.0)  # (-500, 1500) HU
CT_SOFT_TISSUE_WINDOW = window_from_level_width(40.0, 400.0)  # (-160, 240) HU, the radiology soft-tissue window


def _ct_bone(domain):
    # t = (HU + 500) / 2000: nothing below 150 HU (t 0.325), cancellous bone ~300 HU (t 0.4)
    # faint, cortical bone >= 700 HU (t 0.6) nearly opaque; dark red marrow to ivory.
    return TransferFunction(
        domain=domain or CT_BONE_WINDOW,
        opacity_points=((0.325, 0.0), (0.4, 0.15), (0.6, 0.9), (1.0, 0.95)),
        color_points=((0.325, 0.45, 0.14, 0.07), (0.45, 0.85, 0.55, 0.35), (0.75, 1.0, 0.93, 0.80)),
    )


def _ct_soft_tissue(domain):
    # t = (HU + 160) / 400: air and fat (< -80 HU, t 0.2) clear, soft tissue 0..60 HU (t 0.4..0.55)
    # faint, enhanced vessels and bone at the top of the window more opaque.
    return TransferFunction(
        domain=domain or CT_SOFT_TISSUE_WINDOW,
        opacity_points=((0.2, 0.0), (0.4, 0.02), (0.55, 0.08), (0.8, 0.15), (1.0, 0.6)),
        color_points=((0.2, 0.55, 0.2, 0.1), (0.5, 0.85, 0.35, 0.25), (0.8, 1.0, 0.75, 0.6), (1.0, 1.0, 0.95, 0.9)),
    )


def _mri(domain):
    # MR intensities have no absolute scale: pass the volume's data_range(..., percentiles=(1, 99)).
    # The lowest 15% (background noise) is clear.
    return TransferFunction(
        domain=domain or (0.0, 1.0),
        opacity_points=((0.15, 0.0), (0.5, 0.05), (1.0, 0.3)),
        colormap="grayscale",
    )


def _smoke_density(domain):
    # A physical medium: extinction proportional to density, reaching alpha_ref = 0.1 per voxel at
    # the top of the window. Opacity points sampled from 1 - exp(-c t) keep kappa linear in t.
    c = -math.log1p(-0.1)
    ts = [i / 16 for i in range(17)]
    return TransferFunction(
        domain=domain or (0.0, 1.0),
        opacity_points=tuple((t, -math.expm1(-c * t)) for t in ts),
        color_points=((0.0, 0.9, 0.9, 0.9),),
    )


def _grayscale_ramp(domain):
    return TransferFunction(domain=domain or (0.0, 1.0), opacity_points=((0.0, 0.0), (1.0, 1.0)), colormap="grayscale")


_PRESET_BUILDERS = {
    "ct_bone": _ct_bone,
    "ct_soft_tissue": _ct_soft_tissue,
    "mri": _mri,
    "smoke_density": _smoke_density,
    "grayscale_ramp": _grayscale_ramp,
}
# In the order of the one preset table (choices.TF_PRESETS); a preset there without a builder fails at import.
PRESETS = {name: _PRESET_BUILDERS[name] for name in choices.ids(choices.TF_PRESETS)}
"""Preset builders, ``name -> f(domain or None) -> TransferFunction``; use ``preset(name, domain)``."""


def preset(name, domain=None):
    """A built-in transfer function, over its default window or over ``domain``.

    Parameters
    ----------
    name : str
        One of ``PRESETS``: ``'ct_bone'`` (default window -500..1500 HU), ``'ct_soft_tissue'``
        (-160..240 HU, level 40 width 400), ``'mri'``, ``'smoke_density'``, ``'grayscale_ramp'``
        (default window 0..1: pass the data's range).
    domain : tuple of float, optional
        ``(lo, hi)`` in data units; the preset's shape in ``t`` is stretched over it.

    Returns
    -------
    TransferFunction

    Raises
    ------
    ValueError
        If ``name`` is not a preset; the message lists the known ones.

    Examples
    --------
    >>> preset("ct_soft_tissue").domain
    (-160.0, 240.0)
    >>> preset("mri", domain=(0, 4095)).domain
    (0.0, 4095.0)
    """
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; known presets: {', '.join(PRESETS)}")
    return PRESETS[name](None if domain is None else tuple(domain))


def preset_for_data(name, array, domain=None):
    """``preset(name)`` fitted to a volume as the preset table says (``choices.TF_PRESETS`` ``data_window``): over
    the data's percentiles (MRI 1-99 %, grayscale 0.5-99.5 %), its full range (smoke density), or the preset's own
    window in data units (CT, Hounsfield); ``domain`` (the user's window) wins over all of them.

    >>> data = np.arange(1001.0)
    >>> preset_for_data("mri", data).domain, preset_for_data("smoke_density", data).domain
    ((10.0, 990.0), (0.0, 1000.0))
    >>> preset_for_data("ct_bone", data).domain, preset_for_data("mri", data, domain=(5, 6)).domain
    ((-500.0, 1500.0), (5.0, 6.0))
    """
    if domain is None:
        window = choices.by_id(choices.TF_PRESETS, name).data_window
        if window != ():
            domain = data_range(array, percentiles=window)
    return preset(name, domain=domain)
