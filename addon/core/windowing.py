"""Windowing (contrast limits), data ranges, histograms and non-finite sanitising.

Everything here computes in float64, so integer CT/MR volumes (int16, uint16, int32,
uint32) never overflow or wrap, and returns plain Python floats where a UI needs numbers.
Huge volumes are sampled with a deterministic subsample, so the same data always gives
the same defaults.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .streaming import release_pages

__all__ = [
    "Histogram",
    "data_range",
    "histogram",
    "level_width",
    "sanitize_nonfinite",
    "window",
    "window_from_level_width",
]

DEFAULT_MAX_SAMPLES = 2_000_000


def _finite_float(x, name):
    value = float(x)
    if not np.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {x!r}")
    return value


def window(values, lo, hi, gamma=1.0, invert=False):
    """Map data values to [0, 1] through the window ``[lo, hi]``.

    ``t = ((clip(v, lo, hi) - lo) / (hi - lo)) ** gamma``, then ``t = 1 - t`` if ``invert``.
    Values are clipped *before* scaling and the arithmetic is float64, so integer inputs
    never overflow.

    Parameters
    ----------
    values : array_like
        Data values (any real dtype).
    lo, hi : float
        Window limits in data units. A zero or negative width (``hi <= lo``) is a step:
        values ``>= lo`` map to 1, values below to 0 (no division happens).
    gamma : float, optional
        Exponent applied to the windowed value (> 0); 1 is linear.
    invert : bool, optional
        Map ``lo`` to 1 and ``hi`` to 0 (applied after ``gamma``).

    Returns
    -------
    ndarray
        float64, same shape as ``values``, in [0, 1]. NaN stays NaN: it is never turned
        into a number here, so callers decide (``TransferFunction.classify`` makes it
        transparent; ``sanitize_nonfinite`` replaces it at import). ``+Inf`` maps to 1 and
        ``-Inf`` to 0 (before ``invert``).

    Examples
    --------
    >>> window(np.array([-1000, 0, 40, 500], dtype=np.int16), -160, 240)
    array([0. , 0.4, 0.5, 1. ])
    >>> window([0.0, 0.25, 1.0], 0.0, 1.0, gamma=2.0, invert=True)
    array([1.    , 0.9375, 0.    ])
    >>> window([1.0, 2.0, 3.0], 2.0, 2.0)  # zero width: a step at lo
    array([0., 1., 1.])
    >>> window([np.nan, np.inf, -np.inf], 0.0, 1.0)
    array([nan,  1.,  0.])
    """
    lo = _finite_float(lo, "lo")
    hi = _finite_float(hi, "hi")
    gamma = _finite_float(gamma, "gamma")
    if gamma <= 0:
        raise ValueError(f"gamma must be > 0, got {gamma!r}")
    v = np.asarray(values, dtype=np.float64)
    width = hi - lo
    if width > 0:
        # Clipping first keeps +-Inf finite and the quotient in [0, 1] (rounding is monotonic).
        t = (np.clip(v, lo, hi) - lo) / width
    else:
        t = np.where(np.isnan(v), np.nan, (v >= lo).astype(np.float64))
    return shaped(t, gamma, invert)


def shaped(fraction, gamma=1.0, invert=False):
    """The windowed value of a fraction ``(v - lo) / (hi - lo)`` of the window: ``fraction ** gamma``, then
    ``1 - t`` if ``invert`` (``window`` after its quotient; a table's entries are fractions of its window, which
    in data units an offset window such as ``1e14 + [0, 1]`` would round).

    >>> shaped([0.0, 0.25, 1.0], gamma=2.0, invert=True)
    array([1.    , 0.9375, 0.    ])
    """
    t = np.asarray(fraction, dtype=np.float64)
    if gamma != 1.0:
        t = t**gamma
    if invert:
        t = 1.0 - t
    return np.asarray(t, dtype=np.float64)


def window_from_level_width(level, width):
    """Window limits ``(lo, hi)`` from a level (centre) and a width, width floored at 0.

    Parameters
    ----------
    level, width : float
        Centre and width in data units (radiology convention).

    Returns
    -------
    tuple of float
        ``(level - width / 2, level + width / 2)``.

    Examples
    --------
    >>> window_from_level_width(40, 400)  # CT soft-tissue window
    (-160.0, 240.0)
    >>> window_from_level_width(10, -5)
    (10.0, 10.0)
    """
    level = _finite_float(level, "level")
    half = max(_finite_float(width, "width"), 0.0) / 2.0
    return level - half, level + half


def level_width(lo, hi):
    """Level (centre) and width of the window ``[lo, hi]``; the inverse of ``window_from_level_width``.

    Parameters
    ----------
    lo, hi : float
        Window limits in data units.

    Returns
    -------
    tuple of float
        ``((lo + hi) / 2, max(hi - lo, 0))``.

    Examples
    --------
    >>> level_width(-160, 240)
    (40.0, 400.0)
    """
    lo = _finite_float(lo, "lo")
    hi = _finite_float(hi, "hi")
    return 0.5 * (lo + hi), max(hi - lo, 0.0)


def _subsample(array, max_samples, seed):
    """A deterministic 1D sample of at most ``max_samples`` values (all of them if fewer).

    Random flat indices (with replacement, sorted for memory locality) rather than a stride:
    a stride that divides a row length would sample the same columns over and over.
    Fancy indexing through ``unravel_index`` never copies the whole array, whatever its layout.
    """
    a = np.asarray(array)
    if max_samples is None or a.size <= max_samples:
        return a.reshape(-1)
    if max_samples < 1:
        raise ValueError(f"max_samples must be >= 1 or None, got {max_samples!r}")
    rng = np.random.default_rng(seed)
    flat_index = np.sort(rng.integers(0, a.size, size=int(max_samples)))
    sample = a[np.unravel_index(flat_index, a.shape)]
    release_pages(a)  # the sample touched most pages of a memory-mapped file: hand them back
    return sample


def _finite_values(sample):
    sample = np.asarray(sample)
    if sample.dtype.kind in "biu":
        return sample.astype(np.float64)
    return sample[np.isfinite(sample)].astype(np.float64)


def _widen_constant(c):
    # c +- 0.5 centres a constant volume in its window (t = 0.5, visible); beyond 2**52 the
    # half-width grows with the float64 spacing so the range never collapses.
    half = max(0.5, 4.0 * float(np.spacing(abs(c))))
    return c - half, c + half


def data_range(array, percentiles=None, max_samples=DEFAULT_MAX_SAMPLES, seed=0):
    """Default window ``(lo, hi)`` of a volume, ignoring NaN and +-Inf.

    Parameters
    ----------
    array : array_like
        The data, any shape and real dtype.
    percentiles : tuple of float, optional
        ``(p_lo, p_hi)`` in [0, 100], e.g. ``(0.5, 99.5)`` or ``(1, 99)``, to ignore outliers.
        If None, the finite minimum and maximum.
    max_samples : int or None, optional
        Arrays with more elements are estimated from a deterministic random subsample of this
        many values (so the extremes of a huge volume may be slightly inside the true ones).
        None uses every value.
    seed : int, optional
        Seed of the subsample; the same data and seed always give the same range.

    Returns
    -------
    tuple of float
        Plain Python floats with ``lo < hi``. Constant data ``c`` gives ``(c - 0.5, c + 0.5)``
        (widened to a few float64 steps when ``|c| > 2**52``). Percentiles that coincide (data
        that is mostly one value) fall back to the sample's minimum and maximum, then to the
        constant rule.

    Raises
    ------
    ValueError
        If the data is empty or has no finite value; sanitise it first (``sanitize_nonfinite``)
        or set the window by hand.

    Examples
    --------
    >>> data_range(np.array([3, -1024, 2000], dtype=np.int16))
    (-1024.0, 2000.0)
    >>> data_range([np.nan, 1.0, np.inf, 5.0])
    (1.0, 5.0)
    >>> data_range(np.full((4, 4, 4), 7, dtype=np.uint8))
    (6.5, 7.5)
    >>> data_range(np.arange(101), percentiles=(1, 99))
    (1.0, 99.0)
    """
    a = np.asarray(array)
    if a.size == 0:
        raise ValueError("cannot compute a data range of an empty array")
    values = _finite_values(_subsample(a, max_samples, seed))
    if values.size == 0:
        raise ValueError(
            f"the data has no finite values (all {a.size} are NaN or Inf): replace them with "
            "sanitize_nonfinite(array, fill=0.0) or set the window limits by hand"
        )
    lo, hi = float(values.min()), float(values.max())
    if percentiles is not None and lo < hi:
        p_lo, p_hi = _check_percentiles(percentiles)
        q_lo, q_hi = (float(q) for q in np.percentile(values, [p_lo, p_hi]))
        if q_lo < q_hi:
            lo, hi = q_lo, q_hi
    if lo == hi:
        return _widen_constant(lo)
    return lo, hi


def _check_percentiles(percentiles):
    p_lo, p_hi = (float(p) for p in percentiles)
    if not 0.0 <= p_lo < p_hi <= 100.0:
        raise ValueError(f"percentiles must satisfy 0 <= low < high <= 100, got {tuple(percentiles)!r}")
    return p_lo, p_hi


@dataclass(frozen=True, eq=False)
class Histogram:
    """A histogram of finite data values, with the non-finite ones counted apart.

    Attributes
    ----------
    edges : ndarray
        float64, shape ``(bins + 1,)``, bin edges in data units.
    counts : ndarray
        int64, shape ``(bins,)``; the last bin includes its right edge (as ``numpy.histogram``).
    log_counts : ndarray
        float64, ``log10(1 + counts)``, for display of CT-like data dominated by air.
    log : bool
        Whether the display should use ``log_counts`` (see ``display_counts``).
    nonfinite : int
        NaN and +-Inf values in the (sub)sample, not in any bin.
    outside : int
        Finite values outside ``edges[0] .. edges[-1]``, not in any bin.
    sample_fraction : float
        Sampled values / all values (1.0 when every value was used); scale counts by its
        inverse to estimate counts of the whole volume.
    """

    edges: np.ndarray
    counts: np.ndarray
    log_counts: np.ndarray
    log: bool
    nonfinite: int
    outside: int
    sample_fraction: float

    @property
    def display_counts(self):
        """``log_counts`` if ``log`` else ``counts`` (as float64)."""
        return self.log_counts if self.log else self.counts.astype(np.float64)

    @property
    def centers(self):
        """Bin centres in data units."""
        return 0.5 * (self.edges[:-1] + self.edges[1:])


def histogram(array, bins=256, value_range=None, log=False, max_samples=DEFAULT_MAX_SAMPLES, seed=0):
    """Histogram of the finite values of a volume (deterministically subsampled when huge).

    Parameters
    ----------
    array : array_like
        The data, any shape and real dtype.
    bins : int, optional
        Number of equal-width bins (>= 1).
    value_range : tuple of float, optional
        ``(lo, hi)`` of the bins in data units; default ``data_range`` of the same sample.
    log : bool, optional
        Mark the histogram for logarithmic display (``display_counts``).
    max_samples : int or None, optional
        Arrays with more elements are histogrammed from a deterministic subsample of this
        many values (``sample_fraction`` says how many); None uses every value.
    seed : int, optional
        Seed of the subsample.

    Returns
    -------
    Histogram

    Raises
    ------
    ValueError
        If ``value_range`` is None and the data has no finite value (see ``data_range``).

    Examples
    --------
    >>> h = histogram([0.0, 0.1, 0.9, 1.0, np.nan], bins=2, value_range=(0, 1))
    >>> h.counts, h.nonfinite
    (array([2, 2]), 1)
    >>> h.edges
    array([0. , 0.5, 1. ])
    >>> histogram([0, 9, 99], bins=1, value_range=(0, 100), log=True).display_counts
    array([0.60205999])
    """
    bins = int(bins)
    if bins < 1:
        raise ValueError(f"bins must be >= 1, got {bins}")
    a = np.asarray(array)
    sample = _subsample(a, max_samples, seed)
    values = _finite_values(sample)
    if value_range is None:
        lo, hi = data_range(values, max_samples=None)
    else:
        lo, hi = (_finite_float(x, "value_range") for x in value_range)
        if not lo < hi:
            raise ValueError(f"value_range must have lo < hi, got {tuple(value_range)!r}")
    counts, edges = np.histogram(values, bins=bins, range=(lo, hi))
    counts = counts.astype(np.int64)
    return Histogram(
        edges=edges.astype(np.float64),
        counts=counts,
        log_counts=np.log10(1.0 + counts),
        log=bool(log),
        nonfinite=int(sample.size - values.size),
        outside=int(values.size - counts.sum()),
        sample_fraction=sample.size / a.size if a.size else 1.0,
    )


def _fill_value(array, finite_mask, fill):
    if fill == "zero":
        return 0.0
    if fill == "min":
        if not finite_mask.any():
            raise ValueError("fill='min' needs at least one finite value; all values are NaN or Inf: use fill='zero'")
        return float(array[finite_mask].min())
    try:
        return _finite_float(fill, "fill")
    except (TypeError, ValueError) as exc:
        raise ValueError(f"fill must be 'min', 'zero' or a finite number, got {fill!r}") from exc


def sanitize_nonfinite(array, fill="min"):
    """Replace NaN and +-Inf voxels so that nothing non-finite reaches the renderer.

    Parameters
    ----------
    array : ndarray
        The volume. Integer and boolean arrays cannot hold NaN and are returned as they are.
    fill : {'min', 'zero'} or float, optional
        Replacement: the minimum of the finite values (usually background), 0, or a number.

    Returns
    -------
    array : ndarray
        A new array if anything was replaced, otherwise the input object itself.
    count : int
        How many values were non-finite (report it to the user).

    Raises
    ------
    ValueError
        If ``fill`` is not valid, is not finite or does not fit the dtype, or if
        ``fill='min'`` and there is no finite value.
    TypeError
        If the dtype is not real numeric.

    Examples
    --------
    >>> a = np.array([2.0, np.nan, -np.inf, 5.0], dtype=np.float32)
    >>> sanitize_nonfinite(a)
    (array([2., 2., 2., 5.], dtype=float32), 2)
    >>> sanitize_nonfinite(a, fill=-1.0)[0]
    array([ 2., -1., -1.,  5.], dtype=float32)
    >>> b = np.arange(3, dtype=np.int16)
    >>> sanitize_nonfinite(b)[0] is b
    True
    """
    a = np.asarray(array)
    if a.dtype.kind in "biu":
        return array, 0
    if a.dtype.kind != "f":
        raise TypeError(f"sanitize_nonfinite needs a real numeric array, got dtype {a.dtype}")
    finite = np.isfinite(a)
    count = int(a.size - np.count_nonzero(finite))
    if count == 0:
        return array, 0
    value = _fill_value(a, finite, fill)
    with np.errstate(over="ignore"):  # the overflow is the condition reported just below
        fits = np.isfinite(a.dtype.type(value))
    if not fits:
        raise ValueError(f"fill value {value!r} does not fit dtype {a.dtype}")
    out = a.copy()
    out[~finite] = value
    return out, count
