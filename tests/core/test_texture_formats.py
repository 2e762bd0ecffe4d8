"""Voxels are stored at the precision they have and map back to data units exactly."""

import numpy as np
import pytest

from volray.addon.core.texture_formats import plan_storage, staging_float32


@pytest.mark.parametrize("dtype, fmt", [(np.uint8, "R8"), (np.int8, "R8"), (np.uint16, "R16"), (np.int16, "R16"),
                                        (np.float32, "R32F"), (np.float64, "R32F"), (np.int32, "R32F"),
                                        (">u2", "R16"), (">i2", "R16")])
def test_format_per_dtype(dtype, fmt):
    assert plan_storage(np.dtype(dtype)).texture_format == fmt


@pytest.mark.parametrize("dtype", [np.uint8, np.int8, np.uint16, np.int16])
def test_integer_round_trip_exact_through_unorm(dtype):
    """What the GPU stores (round(stored * max) as unorm) maps back to every integer exactly."""
    info = np.iinfo(dtype)
    values = np.arange(info.min, info.max + 1, dtype=dtype).reshape(1, 1, -1)
    plan = plan_storage(values.dtype)
    stored = staging_float32(values, plan)
    unorm_max = 255 if plan.texture_format == "R8" else 65535
    texel = np.rint(stored.astype(np.float64) * unorm_max) / unorm_max  # the GPU's quantisation
    back = texel.astype(np.float32) * np.float32(plan.scale) + np.float32(plan.offset)  # the shader, float32
    np.testing.assert_array_equal(np.rint(back), values.ravel())
    assert np.max(np.abs(back - values.ravel())) < 0.02


def test_staging_is_float32_in_chunks():
    a = np.arange(10, dtype=np.uint16).reshape(1, 2, 5)
    out = staging_float32(a, plan_storage(a.dtype), chunk_voxels=3)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out * 65535.0, np.arange(10), atol=1e-3)


def test_float_data_unchanged():
    a = np.array([[[-1.5, 0.0, 1e6]]], dtype=np.float32)
    np.testing.assert_array_equal(staging_float32(a, plan_storage(a.dtype)), a.ravel())
