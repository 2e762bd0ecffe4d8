"""The TF editor's histogram picture: histogram bars, the opacity curve and a colour strip (pure numpy).

The picture is an RGBA float32 array ``[row, col, 4]``, row 0 at the bottom (Blender image and
preview convention, docs/CONVENTIONS.md), in linear RGB. Its x axis is the histogram's value
range in **data units**: column ``c`` shows the value ``lo + (c + 0.5) / width * (hi - lo)``.
From the bottom up: the colour strip (the TF's colour at each column's value), one dark row,
then the plot: grey bars with heights proportional to the (linear or log) counts, the window
limits as vertical lines and the opacity ``alpha_ref`` curve (0 at the bottom of the plot, 1 at
the top).
"""

from __future__ import annotations

import numpy as np

__all__ = ["BACKGROUND", "BAR", "CURVE", "WINDOW_LINE", "bar_heights", "column_values", "histogram_image"]

BACKGROUND = (0.02, 0.02, 0.02)
BAR = (0.25, 0.25, 0.25)
CURVE = (1.0, 0.55, 0.05)
WINDOW_LINE = (0.1, 0.45, 1.0)


def column_values(edges, width):
    """Data value at the centre of each of ``width`` columns spanning ``edges[0] .. edges[-1]``.

    >>> column_values(np.array([0.0, 5.0, 10.0]), 4).tolist()
    [1.25, 3.75, 6.25, 8.75]
    """
    lo, hi = float(edges[0]), float(edges[-1])
    return lo + (np.arange(width) + 0.5) / width * (hi - lo)


def bar_heights(histogram, width, plot_height, log=False):
    """Bar height in pixels per column: ``round(count / max_count * plot_height)`` of the column's bin.

    ``log`` uses ``log10(1 + count)`` instead of ``count``. With ``width == bins`` column ``c``
    is bin ``c``.

    >>> from volray.addon.core.windowing import histogram
    >>> bar_heights(histogram([0, 0, 0, 1], bins=2, value_range=(0, 2)), 2, 30).tolist()
    [30, 10]
    """
    counts = histogram.log_counts if log else histogram.counts.astype(np.float64)
    bins = len(counts)
    values = column_values(histogram.edges, width)
    index = np.clip(np.searchsorted(histogram.edges, values, side="right") - 1, 0, bins - 1)
    peak = counts.max()
    if peak <= 0:
        return np.zeros(width, dtype=np.int64)
    return np.rint(counts[index] / peak * plot_height).astype(np.int64)


def histogram_image(histogram, tf, width=256, height=128, log=False, strip_height=10):
    """Picture of a histogram with a transfer function drawn over it.

    Parameters
    ----------
    histogram : windowing.Histogram
        Its edges give the x axis (data units).
    tf : transfer_function.TransferFunction
        Drawn as the colour strip, the opacity curve and the window limits.
    width, height : int
        Picture size in pixels (``height > strip_height + 2``).
    log : bool
        Bars from ``log10(1 + count)`` instead of counts.
    strip_height : int
        Rows of the colour strip at the bottom.

    Returns
    -------
    ndarray
        float32, ``(height, width, 4)``, row 0 at the bottom, alpha 1.

    Examples
    --------
    >>> from volray.addon.core.windowing import histogram
    >>> from volray.addon.core.transfer_function import TransferFunction
    >>> img = histogram_image(histogram(np.arange(100.0), bins=16), TransferFunction(domain=(0.0, 99.0)), 16, 40)
    >>> img.shape, img.dtype
    ((40, 16, 4), dtype('float32'))
    """
    width, height, strip_height = int(width), int(height), int(strip_height)
    if width < 2 or height < strip_height + 3:
        raise ValueError(f"picture too small: {width}x{height} with a {strip_height}-row strip")
    img = np.empty((height, width, 4), dtype=np.float32)
    img[..., :3] = BACKGROUND
    img[..., 3] = 1.0
    values = column_values(histogram.edges, width)
    rgb = tf.color(tf.windowed(values))
    img[:strip_height, :, :3] = rgb[None, :, :]

    plot_bottom = strip_height + 1
    plot_height = height - plot_bottom
    heights = bar_heights(histogram, width, plot_height, log)
    rows = np.arange(plot_height)[:, None]
    bars = rows < heights[None, :]
    plot = img[plot_bottom:]
    plot[bars, :3] = BAR

    lo, hi = histogram.edges[0], histogram.edges[-1]
    for limit in tf.domain:
        if lo <= limit <= hi:
            col = min(int((limit - lo) / (hi - lo) * width), width - 1)
            plot[:, col, :3] = WINDOW_LINE

    alpha = tf.opacity(tf.windowed(values))
    curve_rows = np.rint(alpha * (plot_height - 1)).astype(np.int64)
    for c in range(width):
        # Join each column to its neighbour so steep parts of the curve stay connected.
        r0 = curve_rows[c]
        r1 = curve_rows[c - 1] if c else r0
        a, b = min(r0, r1), max(r0, r1)
        plot[a:b + 1, c, :3] = CURVE
    return img
