"""Windowing, data ranges, histograms and sanitising: the edge cases that break viewers."""

import doctest

import numpy as np
import pytest

from volray.addon.core import windowing
from volray.addon.core.windowing import (
    Histogram,
    data_range,
    histogram,
    level_width,
    sanitize_nonfinite,
    window,
    window_from_level_width,
)


def test_doctests():
    result = doctest.testmod(windowing)
    assert result.attempted > 0
    assert result.failed == 0


def test_window_linear_and_clipped():
    t = window([-5.0, 0.0, 2.5, 10.0, 15.0], 0.0, 10.0)
    np.testing.assert_array_equal(t, [0.0, 0.0, 0.25, 1.0, 1.0])
    assert t.dtype == np.float64


def test_window_constant():
    t = window(np.full((3, 3), 7.0), 0.0, 10.0)
    np.testing.assert_array_equal(t, np.full((3, 3), 0.7))


def test_window_zero_width():
    with np.errstate(all="raise"):  # no division happens
        t = window(np.array([99, 100, 101], dtype=np.int16), 100, 100)
    np.testing.assert_array_equal(t, [0.0, 1.0, 1.0])


def test_window_negative_width_is_a_step_at_lo():
    np.testing.assert_array_equal(window([4.0, 5.0, 6.0], 5.0, 1.0), [0.0, 1.0, 1.0])


def test_window_int16_no_overflow():
    v = np.array([-32768, -1, 0, 32767], dtype=np.int16)
    t = window(v, -32768, 32767)
    np.testing.assert_allclose(t, (v.astype(np.float64) + 32768) / 65535, rtol=0, atol=1e-15)
    assert t[0] == 0.0 and t[-1] == 1.0


def test_window_uint16_extremes():
    v = np.array([0, 1, 65534, 65535], dtype=np.uint16)
    t = window(v, 0, 65535)
    np.testing.assert_allclose(t, [0.0, 1 / 65535, 65534 / 65535, 1.0], rtol=0, atol=1e-15)
    # A window below the data must not wrap around (uint16 subtraction would).
    np.testing.assert_array_equal(window(v, 60000, 61000), [0.0, 0.0, 1.0, 1.0])


def test_window_int32_uint32_no_overflow():
    v = np.array([-(2**31), 2**31 - 1], dtype=np.int32)
    np.testing.assert_array_equal(window(v, -(2**31), 2**31 - 1), [0.0, 1.0])
    u = np.array([0, 2**32 - 1], dtype=np.uint32)
    np.testing.assert_array_equal(window(u, 0, 2**32 - 1), [0.0, 1.0])


def test_window_nan_documented():
    t = window(np.array([np.nan, 0.5, np.nan]), 0.0, 1.0)
    assert np.isnan(t[0]) and np.isnan(t[2])
    assert t[1] == 0.5
    assert np.isnan(window([np.nan], 1.0, 1.0)[0])  # the zero-width branch keeps NaN too
    assert np.isnan(window([np.nan], 0.0, 1.0, gamma=2.0, invert=True)[0])


def test_window_inf_clips():
    np.testing.assert_array_equal(window([np.inf, -np.inf], -1.0, 1.0), [1.0, 0.0])
    np.testing.assert_array_equal(window([np.inf, -np.inf], -1.0, 1.0, invert=True), [0.0, 1.0])


def test_window_gamma_then_invert():
    t = window([0.5], 0.0, 1.0, gamma=2.0, invert=True)
    assert t[0] == pytest.approx(0.75, abs=1e-15)


def test_window_rejects_bad_parameters():
    with pytest.raises(ValueError, match="gamma"):
        window([1.0], 0.0, 1.0, gamma=0.0)
    with pytest.raises(ValueError, match="lo"):
        window([1.0], np.nan, 1.0)


def test_window_scalar_gives_array():
    t = window(5, 0, 10)
    assert isinstance(t, np.ndarray) and t.shape == () and float(t) == 0.5


def test_level_width_roundtrip_and_floor():
    assert window_from_level_width(40, 400) == (-160.0, 240.0)
    assert level_width(*window_from_level_width(300.0, 1500.0)) == (300.0, 1500.0)
    assert window_from_level_width(3.0, -1.0) == (3.0, 3.0)
    assert level_width(5.0, 1.0) == (3.0, 0.0)


def test_data_range_plain_floats():
    lo, hi = data_range(np.array([[1, 9], [3, 4]], dtype=np.uint8))
    assert (lo, hi) == (1.0, 9.0)
    assert type(lo) is float and type(hi) is float


def test_data_range_skips_nonfinite():
    a = np.array([np.nan, -np.inf, 2.0, 3.0, np.inf, -1.0], dtype=np.float32)
    assert data_range(a) == (-1.0, 3.0)


def test_data_range_all_nan_raises_with_advice():
    with pytest.raises(ValueError, match="no finite values.*sanitize_nonfinite"):
        data_range(np.full(10, np.nan))
    with pytest.raises(ValueError, match="empty"):
        data_range(np.zeros((0, 3)))


def test_data_range_constant():
    assert data_range(np.full((5, 5, 5), 42, dtype=np.int16)) == (41.5, 42.5)
    lo, hi = data_range(np.full(4, 1e20))
    assert lo < 1e20 < hi


def test_data_range_percentiles():
    a = np.arange(1001, dtype=np.float64)
    assert data_range(a, percentiles=(0.5, 99.5)) == pytest.approx((5.0, 995.0))
    assert data_range(a, percentiles=(1, 99)) == pytest.approx((10.0, 990.0))
    with pytest.raises(ValueError, match="percentiles"):
        data_range(a, percentiles=(99, 1))


def test_data_range_percentiles_degenerate_falls_back_to_min_max():
    a = np.zeros(1000)
    a[0] = 5.0  # 99.9% zeros: the (1, 99) percentiles coincide
    assert data_range(a, percentiles=(1, 99)) == (0.0, 5.0)


def test_data_range_subsample_deterministic():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(64, 64, 64)).astype(np.float32)
    r1 = data_range(a, percentiles=(1, 99), max_samples=10_000)
    r2 = data_range(a, percentiles=(1, 99), max_samples=10_000)
    r3 = data_range(a, percentiles=(1, 99), max_samples=10_000, seed=1)
    assert r1 == r2
    assert r1 != r3
    full = data_range(a, percentiles=(1, 99), max_samples=None)
    assert r1 == pytest.approx(full, abs=0.1)  # a subsample estimates the same percentiles


def test_data_range_subsample_non_contiguous():
    a = np.arange(8 * 8 * 8, dtype=np.float64).reshape(8, 8, 8).transpose(2, 0, 1)[::2]
    lo, hi = data_range(a, max_samples=50)
    assert a.min() <= lo < hi <= a.max()


def test_12bit_and_16bit_ct_ranges():
    # 12-bit CT stored in uint16 (0..4095) and signed 16-bit HU (-1024..3071): exact ranges, and
    # the window maps the ends exactly without overflow.
    u12 = np.array([0, 1000, 4095], dtype=np.uint16)
    assert data_range(u12) == (0.0, 4095.0)
    np.testing.assert_array_equal(window(u12, *data_range(u12)), [0.0, 1000 / 4095, 1.0])
    hu = np.array([-1024, 0, 3071], dtype=np.int16)
    assert data_range(hu) == (-1024.0, 3071.0)
    np.testing.assert_array_equal(window(hu, -1024, 3071), [0.0, 1024 / 4095, 1.0])
    u16 = np.array([0, 65535], dtype=np.uint16)
    assert data_range(u16) == (0.0, 65535.0)


def test_histogram_counts_match_numpy():
    rng = np.random.default_rng(0)
    a = rng.normal(size=10_000)
    h = histogram(a, bins=32, value_range=(-3, 3))
    expected, edges = np.histogram(a, bins=32, range=(-3, 3))
    np.testing.assert_array_equal(h.counts, expected)
    np.testing.assert_array_equal(h.edges, edges)
    assert h.counts.dtype == np.int64
    assert h.outside == int(np.sum((a < -3) | (a > 3)))
    assert h.sample_fraction == 1.0


def test_histogram_default_range_is_data_range():
    h = histogram(np.array([2, 4, 4, 10], dtype=np.int16), bins=4)
    assert h.edges[0] == 2.0 and h.edges[-1] == 10.0
    np.testing.assert_array_equal(h.counts, [1, 2, 0, 1])
    assert h.counts.sum() == 4 and h.outside == 0


def test_histogram_nonfinite_counted_separately():
    a = np.array([0.5, np.nan, np.inf, -np.inf, 0.25])
    h = histogram(a, bins=2, value_range=(0, 1))
    assert h.nonfinite == 3
    assert h.counts.sum() == 2


def test_histogram_log():
    a = np.concatenate([np.zeros(999), np.ones(9)])
    h = histogram(a, bins=2, value_range=(0, 1), log=True)
    np.testing.assert_allclose(h.log_counts, [3.0, 1.0])
    np.testing.assert_allclose(h.display_counts, [3.0, 1.0])
    assert not histogram(a, bins=2, value_range=(0, 1)).log
    np.testing.assert_array_equal(histogram(a, bins=2, value_range=(0, 1)).display_counts, [999.0, 9.0])


def test_histogram_subsample():
    a = np.arange(100_000, dtype=np.float32)
    h = histogram(a, bins=10, value_range=(0, 100_000), max_samples=1000)
    assert isinstance(h, Histogram)
    assert h.counts.sum() == 1000
    assert h.sample_fraction == pytest.approx(0.01)
    assert h.counts.min() > 50  # uniform data: every bin gets about 100 samples
    h2 = histogram(a, bins=10, value_range=(0, 100_000), max_samples=1000)
    np.testing.assert_array_equal(h.counts, h2.counts)


def test_histogram_bad_arguments():
    with pytest.raises(ValueError, match="bins"):
        histogram([1.0], bins=0)
    with pytest.raises(ValueError, match="value_range"):
        histogram([1.0], value_range=(1, 1))


def test_sanitize_nonfinite_min():
    a = np.array([[3.0, np.nan], [np.inf, -2.0]], dtype=np.float32)
    out, count = sanitize_nonfinite(a)
    assert count == 2
    np.testing.assert_array_equal(out, [[3.0, -2.0], [-2.0, -2.0]])
    assert out.dtype == np.float32
    assert np.isnan(a[0, 1])  # the input is not modified


def test_sanitize_nonfinite_zero_and_value():
    a = np.array([1.0, np.nan, -np.inf])
    np.testing.assert_array_equal(sanitize_nonfinite(a, fill="zero")[0], [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(sanitize_nonfinite(a, fill=-7.5)[0], [1.0, -7.5, -7.5])


def test_sanitize_nonfinite_returns_same_object_when_clean():
    a = np.array([1.0, 2.0])
    out, count = sanitize_nonfinite(a)
    assert out is a and count == 0


def test_sanitize_nonfinite_integer_unchanged():
    for dtype in (np.uint8, np.int16, np.uint16, np.int32, bool):
        a = np.ones(4, dtype=dtype)
        out, count = sanitize_nonfinite(a)
        assert out is a and count == 0


def test_sanitize_nonfinite_errors():
    with pytest.raises(ValueError, match="fill='zero'"):
        sanitize_nonfinite(np.full(3, np.nan))
    assert sanitize_nonfinite(np.full(3, np.nan), fill="zero")[1] == 3
    with pytest.raises(ValueError, match="fill must be"):
        sanitize_nonfinite(np.array([np.nan]), fill="max")
    with pytest.raises(ValueError, match="fill must be"):
        sanitize_nonfinite(np.array([np.nan]), fill=np.inf)
    with pytest.raises(ValueError, match="does not fit"):
        sanitize_nonfinite(np.array([np.nan], dtype=np.float16), fill=1e6)
    with pytest.raises(TypeError, match="real numeric"):
        sanitize_nonfinite(np.array(["a"]))
