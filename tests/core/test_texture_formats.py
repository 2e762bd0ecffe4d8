"""Voxels are stored at the precision their values have and map back to data units exactly (or say how far off).

The plan comes from the values (range, whole numbers, float32-exactness: one streaming pass), not only the dtype:
whole numbers whose range fits 8 / 16 bits go to R8 / R16 with an integer multiplier (every value an exact texel,
the range spanning the format); everything else to R32F, offset and scaled by a power of two into [-1, 1].
"""

import numpy as np
import pytest

from volray.addon.core.texture_formats import (
    StoragePlan,
    ValueStats,
    plan_for_array,
    plan_storage,
    staging_float32,
    value_stats,
)


@pytest.mark.parametrize("dtype, fmt", [(np.uint8, "R8"), (np.int8, "R8"), (np.uint16, "R16"), (np.int16, "R16"),
                                        (np.float32, "R32F"), (np.float64, "R32F"), (np.int32, "R32F"),
                                        (">u2", "R16"), (">i2", "R16")])
def test_format_per_dtype_without_values(dtype, fmt):
    """Without the values, the dtype's plan: an upper bound of the bytes per voxel."""
    assert plan_storage(np.dtype(dtype)).texture_format == fmt


def gpu_round_trip(array, plan: StoragePlan) -> np.ndarray:
    """What the shader's stored value maps back to: the GPU's texel (unorm rounding or float32), then the CPU's
    ``data = stored * scale + offset`` in float64."""
    stored = staging_float32(array, plan).astype(np.float64)
    if plan.texture_format in ("R8", "R16"):
        top = 255 if plan.texture_format == "R8" else 65535
        assert np.all((stored >= 0.0) & (stored <= 1.0))
        texel = np.rint(stored * top).astype(np.int64)  # the GPU's unorm conversion
        array = np.asarray(array)
        if array.dtype.kind in "biu":  # exactly, in integers (int64 values may lie beyond 2^53)
            whole = [(int(v) - plan.int_offset) * plan.multiplier for v in array.ravel()]
            assert texel.tolist() == whole  # every value is an exact texel
            return array
        np.testing.assert_array_equal(texel, (array.ravel().astype(np.float64) - plan.offset) * plan.multiplier)
        return (plan.offset + texel / plan.multiplier).reshape(np.shape(array))
    return (stored * plan.scale + plan.offset).reshape(np.shape(array))


def _whole_numbers(dtype, seed):
    """Random whole numbers over random small ranges at random offsets the dtype holds."""
    rng = np.random.default_rng(seed)
    info = np.iinfo(dtype)
    out = []
    for width in (1, 2, 7, 100, 255, 256, 4095, 65535):
        if width > int(info.max) - int(info.min):
            continue
        lo = int(rng.integers(int(info.min), int(info.max) - width, endpoint=True))
        values = lo + rng.integers(0, width + 1, size=64)
        values[:2] = (lo, lo + width)
        out.append((width, values.astype(dtype).reshape(4, 4, 4)))
    return out


@pytest.mark.parametrize("dtype", [np.uint8, np.int8, np.uint16, np.int16, np.int32, np.uint32, np.int64])
def test_whole_numbers_exact_and_spanning_the_format(dtype):
    for width, values in _whole_numbers(dtype, seed=np.dtype(dtype).itemsize):
        plan = plan_for_array(values)
        expected = "R8" if width <= 255 else "R16"
        assert plan.texture_format == expected, (dtype, width, plan)
        assert plan.exact and plan.note == ""
        top = 255 if expected == "R8" else 65535
        assert plan.multiplier == top // width and plan.multiplier * width > top // 2  # the range spans the format
        np.testing.assert_array_equal(gpu_round_trip(values, plan), values.astype(np.float64))


def test_mask_of_zeros_and_ones_is_stored_as_zero_and_full_scale():
    """The case that drew a 0/1 mask opaque: stored as 0 and 255/255, not 0 and 1/255."""
    mask = np.zeros((4, 5, 6), np.uint8)
    mask[1:3, 1:4, 2:5] = 1
    plan = plan_for_array(mask)
    assert (plan.texture_format, plan.multiplier, plan.scale, plan.offset) == ("R8", 255, 1.0, 0.0)
    assert sorted(set(staging_float32(mask, plan).tolist())) == [0.0, 1.0]


def test_float_data_of_whole_numbers_uses_the_integer_formats():
    labels = np.array([0.0, 1.0, 2.0, 3.0, 1000.0], np.float32).reshape(1, 1, 5)
    plan = plan_for_array(labels)
    assert plan.texture_format == "R16" and plan.exact
    np.testing.assert_array_equal(gpu_round_trip(labels, plan), labels)


@pytest.mark.parametrize("case", ["subnormal", "huge", "offset", "negative offset", "spans zero", "tiny range"])
def test_float32_stored_exactly_in_stored_units_within_one(case):
    rng = np.random.default_rng(5)
    base = rng.random(500)
    values = {"subnormal": base * 1e-39, "huge": base * 3e38, "offset": 1e6 + base,
              "negative offset": -5e4 - 0.25 * base, "spans zero": base - 0.3, "tiny range": 1.0 + 1e-6 * base}[case]
    values = values.astype(np.float32)
    plan = plan_for_array(values)
    assert plan.texture_format == "R32F" and plan.exact, plan
    stored = plan.to_stored(values)
    assert np.abs(stored).max() <= 1.0 and np.abs(stored).max() > 0.5  # the range spans [-1, 1]
    assert np.abs(stored[stored != 0]).min() >= 2.0**-126 or case == "spans zero"  # no subnormal stored values
    np.testing.assert_array_equal(gpu_round_trip(values, plan), values.astype(np.float64))
    assert np.log2(plan.scale) == np.round(np.log2(plan.scale))  # a power of two: exact scaling


def test_offset_keeps_relative_precision_of_the_variation():
    """Values 2^30 + 0..60 (int32): 24 bits in R32F would lose them; offset into R8 they are exact."""
    values = (2**30 + np.arange(61)).astype(np.int32).reshape(1, 1, 61)
    plan = plan_for_array(values)
    assert plan.texture_format == "R8" and plan.offset == 2.0**30 and plan.multiplier == 4
    np.testing.assert_array_equal(gpu_round_trip(values, plan), values.astype(np.float64))


@pytest.mark.parametrize("values, bound", [
    (np.array([-(2**40), 2**40], np.int64), 2.0**40 * 2.0**-25),
    (np.array([0, 2**31 - 1], np.uint32), 2.0**30 * 2.0**-25),
    (1.0 + np.linspace(0.0, 1e-3, 97), 2.0**-9 * 2.0**-25),
])
def test_what_r32f_cannot_hold_is_reported_with_its_error(values, bound):
    """Whole numbers over more than 2^25 and float64 values with more than 24 significant bits lose digits in
    R32F: the plan says so, with the largest error in data units, and that bound holds."""
    values = np.asarray(values).reshape(1, 1, -1)
    if values.dtype.kind in "iu":
        values = np.concatenate([values, np.random.default_rng(1).integers(values.min(), values.max(), (1, 1, 200),
                                                                           dtype=values.dtype)], axis=2)
    plan = plan_for_array(values)
    assert plan.texture_format == "R32F" and not plan.exact
    assert plan.max_error == pytest.approx(bound)
    assert "data units off" in plan.note and f"{plan.max_error:.3g}" in plan.note
    back = staging_float32(values, plan).astype(np.float64) * plan.scale + plan.offset
    assert np.abs(back - values.astype(np.float64)).max() <= plan.max_error
    assert "up to" in plan.describe()


def test_float64_holding_float32_values_is_exact():
    values = np.random.default_rng(2).random(300).astype(np.float32).astype(np.float64)
    plan = plan_for_array(values)
    assert plan.exact
    np.testing.assert_array_equal(gpu_round_trip(values, plan), values)


def test_value_stats_streams_and_skips_nonfinite():
    a = np.random.default_rng(3).normal(size=(9, 8, 7)).astype(np.float32)
    a[2, 3, 4], a[5, 0, 0] = np.nan, -np.inf
    stats = value_stats(a, chunk_voxels=50)  # many chunks
    finite = a[np.isfinite(a)]
    assert (stats.lo, stats.hi, stats.nonfinite) == (float(finite.min()), float(finite.max()), 2)
    assert not stats.integral and stats.float32_exact
    assert value_stats(np.full((2, 2, 2), np.nan)).finite is False
    assert plan_for_array(np.full((2, 2, 2), np.nan)).texture_format == "R32F"
    s = value_stats(np.arange(24, dtype=np.int64).reshape(2, 3, 4)[:, ::2, ::-1], chunk_voxels=3)  # strided view
    assert (s.lo, s.hi, s.integral) == (0.0, 23.0, True)


def test_constant_volume():
    plan = plan_for_array(np.full((3, 3, 3), 7.5, np.float32))
    assert plan.exact and staging_float32(np.full((3, 3, 3), 7.5, np.float32), plan).max() <= 1.0
    plan = plan_for_array(np.full((3, 3, 3), -12, np.int16))
    assert plan.texture_format == "R8" and plan.offset == -12.0


def test_staging_is_float32_in_chunks():
    a = np.arange(10, dtype=np.uint16).reshape(1, 2, 5)
    plan = plan_storage(a.dtype)
    out = staging_float32(a, plan, chunk_voxels=3)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out * 65535.0, np.arange(10), atol=1e-3)


def test_stats_given_plan_is_the_values_plan():
    stats = ValueStats("uint16", 100.0, 355.0, True, True)
    plan = plan_storage(np.uint16, stats)
    assert (plan.texture_format, plan.offset, plan.multiplier) == ("R8", 100.0, 1)
