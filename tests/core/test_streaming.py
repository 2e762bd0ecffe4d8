"""The streaming preparation pass: the same facts as the whole-array functions, slab by slab, and cancellable."""

import numpy as np
import pytest

from volray.addon.core import pyramid, streaming
from volray.addon.core.bricking import downsample_mean
from volray.addon.core.skipping import build_macro_grid
from volray.addon.core.texture_formats import plan_for_array, plan_storage, staging_float32, value_stats


@pytest.mark.parametrize("dtype", [np.uint8, np.int16, np.uint16, np.float32, np.float64])
@pytest.mark.parametrize("cell", [8, 3])
def test_pass_equals_whole_array_functions(dtype, cell):
    rng = np.random.default_rng(3)
    array = (rng.normal(size=(37, 21, 19)) * 40 + 60).astype(dtype)
    result = streaming.prepare_volume(array, cell=cell, slab_bytes=64)  # a slab of a few planes
    whole = build_macro_grid(array, cell)
    assert np.array_equal(result.macro_grid.minimum, whole.minimum)
    assert np.array_equal(result.macro_grid.maximum, whole.maximum)
    assert result.stats == value_stats(array) and result.plan == plan_for_array(array)


def test_nonfinite_values_are_counted_across_slabs():
    array = np.ones((10, 4, 4), np.float32)
    array[1, 0, 0] = array[9, 3, 3] = np.nan
    assert streaming.prepare_volume(array, cell=2, slab_bytes=16).stats.nonfinite == 2


def test_pyramid_levels_average_like_downsample_mean():
    rng = np.random.default_rng(1)
    array = rng.random((35, 18, 41)).astype(np.float32)
    levels = streaming.prepare_volume(array, cell=8, slab_bytes=512).levels
    assert np.allclose(levels[0], downsample_mean(array, 2), rtol=1e-6)
    assert np.allclose(levels[1], downsample_mean(downsample_mean(array, 2), 2), rtol=1e-6)
    assert max(levels[-1].shape) <= pyramid.MIN_EDGE < max(levels[-2].shape)


def test_integer_levels_are_rounded_means_in_the_data_type():
    array = np.arange(2 * 2 * 4, dtype=np.uint8).reshape(2, 2, 4) * 10
    level = pyramid.halve(array)
    assert level.dtype == np.uint8
    assert level.tolist() == np.rint(downsample_mean(array, 2)).astype(int).tolist() == [[[65, 85]]]


def test_cancel_stops_between_slabs():
    seen = []

    def progress(done, total, text):
        seen.append(done)
        if done > 0:
            raise streaming.PreparationCancelled

    with pytest.raises(streaming.PreparationCancelled):
        streaming.prepare_volume(np.zeros((64, 8, 8), np.uint8), slab_bytes=512, progress=progress)
    assert seen == [0, 8 * 8 * 8]


def test_reporting_sink_gets_every_slab():
    seen = []
    with streaming.reporting(lambda done, total, text: seen.append((done, total))):
        streaming.prepare_volume(np.zeros((32, 4, 4), np.uint8), slab_bytes=128)
    assert seen[0] == (0, 512) and seen[-1] == (512, 512) and len(seen) == 5


def test_memory_mapped_pages_are_released_and_still_read(tmp_path):
    path = tmp_path / "v.raw"
    np.arange(4096, dtype=np.uint16).tofile(path)
    array = np.memmap(path, np.uint16, "r", shape=(16, 16, 16))
    assert int(array[3, 2, 1]) == 3 * 256 + 2 * 16 + 1
    assert streaming.release_pages(array[2:5])
    assert int(array[3, 2, 1]) == 3 * 256 + 2 * 16 + 1


@pytest.mark.parametrize("values", [(0, 255), (3, 40), (-128, 127), (-32768, 32767), (7, 30000), (-5, 90)])
def test_fast_integer_staging_gives_exact_texels(values):
    lo, hi = values
    dtype = np.int16 if min(values) < -128 or max(values) > 255 else (np.int8 if lo < 0 else np.uint8)
    if hi > 255 and lo >= 0:
        dtype = np.uint16
    array = np.linspace(lo, hi, 891).round().astype(dtype).reshape(9, 11, 9)
    for plan in (plan_for_array(array), plan_storage(array.dtype)):
        top = 255 if plan.texture_format == "R8" else 65535
        stored = staging_float32(array, plan, chunk_voxels=100).astype(np.float64)
        assert stored.min() >= 0.0 and stored.max() <= 1.0
        expected = ((array.astype(np.int64) - int(plan.offset)) * plan.multiplier).ravel()
        assert np.array_equal(np.rint(stored * top).astype(np.int64), expected)


def test_staging_writes_into_a_given_buffer():
    array = np.arange(24, dtype=np.uint8).reshape(2, 3, 4)
    out = np.zeros(24, np.float32)
    staging_float32(array[:, 1:], plan_storage(np.uint8), out=out[:16])
    assert np.allclose(out[:16] * 255, array[:, 1:].ravel()) and not out[16:].any()
