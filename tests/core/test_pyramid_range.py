"""Pyramid levels of huge, tiny and offset values: true means, finite, in a dtype that holds them (pure numpy).

A level looks like the data, only coarser: data stored at the precision it has (README "Storage") keeps its
range and digits at every level, and no level is built with an overflow.
"""

import warnings
from contextlib import contextmanager
from fractions import Fraction

import numpy as np
import pytest

from volray.addon.core import pyramid, streaming

FLOAT32_MAX = float(np.finfo(np.float32).max)


@contextmanager
def no_numeric_warnings():
    """Any overflow / invalid / divide warning (numpy's default 'warn' errstate) fails the test."""
    with warnings.catch_warnings(), np.errstate(over="warn", invalid="warn", divide="warn", under="ignore"):
        warnings.simplefilter("error")
        yield


def reference_halve(block) -> np.ndarray:
    """Means of the 2 x 2 x 2 blocks (partial blocks at the far edges as they are) in exact rational arithmetic
    (of numbers, or of the Fractions of an earlier ``reference_halve``)."""
    values = np.asarray(block)
    shape = pyramid.level_shape(values.shape, 2)
    out = np.empty(shape, object)
    for index in np.ndindex(*shape):
        part = values[tuple(slice(2 * i, 2 * i + 2) for i in index)]
        items = [v if isinstance(v, Fraction) else Fraction(int(v) if values.dtype.kind in "iu" else float(v))
                 for v in part.ravel()]
        out[index] = sum(items) / len(items)
    return out


def as_float(reference) -> np.ndarray:
    return np.vectorize(float, otypes=[np.float64])(reference)


def ball(n: int = 32) -> np.ndarray:
    z, y, x = np.indices((n, n, n), dtype=np.float64) - (n - 1) / 2
    return np.clip(1.0 - np.sqrt(x * x + y * y + z * z) / (n / 2), 0.0, 1.0)


@pytest.mark.parametrize("shape", [(4, 6, 8), (5, 7, 3)])
def test_float32_pairs_near_the_maximum_average_to_the_true_means(shape):
    rng = np.random.default_rng(7)
    block = rng.uniform(0.9 * FLOAT32_MAX, FLOAT32_MAX, size=shape).astype(np.float32)
    block.flat[::5] = -block.flat[::5]  # mixed signs too
    with no_numeric_warnings():
        level = pyramid.halve(block)
    assert level.dtype == np.float32 and np.all(np.isfinite(level))
    expected = as_float(reference_halve(block)).astype(np.float32)  # the exact mean, rounded once
    assert np.allclose(level, expected, rtol=2e-7, atol=0)


def test_float32_ball_near_the_maximum_is_the_unscaled_ball_times_the_scale_at_every_level():
    unit = ball(40).astype(np.float32)
    scale = np.float32(3e38)
    huge = unit * scale
    with no_numeric_warnings():
        huge_levels = streaming.prepare_volume(huge, cell=8, slab_bytes=4096).levels
    unit_levels = streaming.prepare_volume(unit, cell=8, slab_bytes=4096).levels
    assert len(huge_levels) == len(unit_levels) >= 2
    for got, want in zip(huge_levels, unit_levels):
        assert got.dtype == np.float32 and np.all(np.isfinite(got))
        assert np.allclose(got.astype(np.float64), want.astype(np.float64) * float(scale), rtol=1e-6, atol=0)


def test_float64_ball_of_1e300_keeps_its_range_at_every_level():
    unit = ball(64)
    huge = unit * 1e300
    with no_numeric_warnings():
        huge_levels = streaming.prepare_volume(huge, cell=8, slab_bytes=1 << 16).levels
    unit_levels = streaming.prepare_volume(unit, cell=8).levels
    assert [lv.shape for lv in huge_levels] == [(32, 32, 32), (16, 16, 16)]
    for got, want in zip(huge_levels, unit_levels):
        assert np.finfo(got.dtype).max >= huge.max()
        assert np.all(np.isfinite(got)) and got.max() > 0.5e300
        assert np.allclose(got, want.astype(np.float64) * 1e300, rtol=1e-12, atol=0)


def test_float64_offset_data_keeps_its_digits():
    rng = np.random.default_rng(2)
    data = 1e6 + rng.random((40, 6, 10)) * 1e-3  # float32 holds 1e6 to 1/16 only: the ripple would be gone
    with no_numeric_warnings():
        levels = pyramid.coarser_levels(pyramid.halve(data))
    assert len(levels) == 2
    want = data
    for level in levels:
        want = reference_halve(want)
        ripple = as_float((want - Fraction(10**6)) * 1000)
        assert np.allclose((level - 1e6) * 1000, ripple, rtol=0, atol=1e-6)  # 1e-6 of the ripple's size


def test_float64_near_its_maximum_and_float32_subnormals_average_to_the_true_means():
    rng = np.random.default_rng(4)
    top = rng.uniform(0.5, 1.0, (4, 4, 5)) * np.finfo(np.float64).max
    tiny = (rng.integers(0, 40, (4, 4, 5)) * np.finfo(np.float32).smallest_subnormal).astype(np.float32)
    with no_numeric_warnings():
        levels = pyramid.halve(top), pyramid.halve(tiny)
    for level, block in zip(levels, (top, tiny)):
        assert level.dtype == (np.float64 if block.dtype == np.float64 else np.float32)
        assert np.all(np.isfinite(level))
        expected = as_float(reference_halve(block)).astype(level.dtype)
        assert np.allclose(level, expected, rtol=1e-15, atol=0)


def test_levels_of_float_data_hold_its_values():
    assert pyramid.level_dtype(np.float64) == np.float64
    assert pyramid.level_dtype(np.dtype(">f8")) == np.float64
    assert pyramid.level_dtype(np.float32) == np.float32 and pyramid.level_dtype(np.float16) == np.float32
    for dtype in (np.float32, np.float64):
        assert pyramid.empty_level((5, 4, 3), dtype).dtype == pyramid.level_dtype(dtype)


@pytest.mark.parametrize("dtype,base", [(np.int32, 2**30), (np.uint32, 2**32 - 100), (np.int64, 2**62),
                                        (np.int64, -(2**63) + 3), (np.uint64, 2**64 - 100)])
def test_offset_whole_numbers_over_16_bits_keep_their_digits(dtype, base):
    rng = np.random.default_rng(5)
    steps = rng.integers(0, 60, (5, 6, 7))
    block = np.array([[[base + int(s) for s in row] for row in plane] for plane in steps], dtype=dtype)
    with no_numeric_warnings():
        level = pyramid.halve(block)
    assert level.dtype == dtype
    rounded = [int(round(m)) for m in reference_halve(block).ravel()]  # round half to even, as np.rint
    assert level.ravel().tolist() == rounded


def test_whole_numbers_up_to_16_bits_keep_their_dtype():
    for dtype in (np.uint8, np.int8, np.uint16, np.int16):
        assert pyramid.level_dtype(dtype) == dtype
    assert pyramid.level_dtype(np.bool_) == np.uint8


@pytest.mark.parametrize("scale, offset, dtype", [(5e36, 0.0, np.float32), (1e300, 0.0, np.float64),
                                                  (1.0, 1e12, np.float64), (1.0, 2.0**30, np.int32)])
def test_the_downsample_over_the_gpus_limits_keeps_range_and_digits_as_the_levels_do(scale, offset, dtype):
    """``bricking.downsample_mean`` (a volume over the texture or memory limits, drawn coarser) had the levels'
    defect: float32 sums overflowed near 3.4e38, float64 and int32 means were cast to float32 (1e300 became inf,
    2^30 + k lost k)."""
    from volray.addon.core.bricking import downsample_mean

    rng = np.random.default_rng(7)
    unit = rng.integers(0, 60, (5, 6, 7)).astype(np.float64)
    array = (unit * scale + offset).astype(dtype)
    with no_numeric_warnings():
        small = downsample_mean(array, 3)
    assert np.all(np.isfinite(small))
    expected = np.array([[[float(np.mean(array[z:z + 3, y:y + 3, x:x + 3].astype(np.float64)))
                           for x in range(0, 7, 3)] for y in range(0, 6, 3)] for z in range(0, 5, 3)])
    # Within the data's own digits: a few ulps of the values (the float64 sums of offset values round there).
    np.testing.assert_allclose(small.astype(np.float64) - offset, expected - offset, rtol=1e-6,
                               atol=max(1e-6 * scale, 8 * float(np.spacing(np.float64(offset)))))
