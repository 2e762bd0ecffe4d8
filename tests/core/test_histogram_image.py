"""The histogram picture: bar heights equal the (scaled) counts, the TF is drawn in data units."""

import doctest

import numpy as np
import pytest

from volray.addon.core import histogram_image as hi
from volray.addon.core.transfer_function import TransferFunction
from volray.addon.core.windowing import histogram


def test_doctests():
    assert doctest.testmod(hi).failed == 0


def picture_bar_heights(img, strip_height):
    plot = img[strip_height + 1:, :, :3]
    is_bar = np.all(np.isclose(plot, hi.BAR), axis=-1)
    return is_bar.sum(axis=0)


def known_histogram():
    data = np.repeat(np.arange(8.0) + 0.5, [5, 0, 10, 20, 1, 0, 3, 40])
    return histogram(data, bins=8, value_range=(0.0, 8.0))


def test_bar_heights_equal_counts():
    h = known_histogram()
    assert h.counts.tolist() == [5, 0, 10, 20, 1, 0, 3, 40]
    assert hi.bar_heights(h, 8, 40).tolist() == [5, 0, 10, 20, 1, 0, 3, 40]  # plot height == max count
    assert hi.bar_heights(h, 8, 80).tolist() == [10, 0, 20, 40, 2, 0, 6, 80]
    np.testing.assert_array_equal(hi.bar_heights(h, 16, 40), np.repeat(h.counts, 2))  # 2 columns per bin
    log = hi.bar_heights(h, 8, 100, log=True)
    np.testing.assert_array_equal(log, np.rint(np.log10(1 + h.counts) / np.log10(41) * 100))


def test_picture_bars_are_the_counts():
    h = known_histogram()
    tf = TransferFunction(domain=(100.0, 200.0), opacity_points=((0.0, 0.0),))  # curve and lines off the plot
    img = hi.histogram_image(h, tf, width=8, height=10 + 1 + 40, strip_height=10)
    assert img.shape == (51, 8, 4) and img.dtype == np.float32 and np.all(img[..., 3] == 1)
    # The zero-opacity curve sits on the bottom plot row: bars there are hidden by it.
    heights = picture_bar_heights(img, 10)
    np.testing.assert_array_equal(heights, np.maximum(h.counts - 1, 0))


def test_colour_strip_and_curve_follow_the_tf_in_data_units():
    h = histogram(np.linspace(0.0, 100.0, 1000), bins=100, value_range=(0.0, 100.0))
    tf = TransferFunction(domain=(25.0, 75.0), colormap="viridis", opacity_points=((0.0, 0.0), (1.0, 1.0)))
    img = hi.histogram_image(h, tf, width=100, height=61, strip_height=10)
    values = np.arange(100) + 0.5
    np.testing.assert_allclose(img[0, :, :3], tf.color(tf.windowed(values)), atol=1e-6)
    plot = img[11:]
    curve_rows = [np.flatnonzero(np.all(np.isclose(plot[:, c, :3], hi.CURVE), axis=-1)) for c in range(100)]
    assert curve_rows[10].tolist() == [0]  # below the window: alpha 0
    assert curve_rows[90].tolist() == [49]  # above: alpha 1 at the top row
    assert 24 in curve_rows[50]  # half way: alpha ~0.5
    for limit in (25, 75):  # window limits drawn at their data values
        assert np.all(np.isclose(plot[:, limit, :3], hi.WINDOW_LINE), axis=-1).sum() >= 40


def test_too_small_picture():
    with pytest.raises(ValueError, match="picture too small"):
        hi.histogram_image(known_histogram(), TransferFunction(), width=8, height=12, strip_height=10)
