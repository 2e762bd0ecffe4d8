"""Large-volume paths on small data (a tiny staging budget): uploads in bricks that each fit the float32 staging
copy give the one-texture image; a file's pyramid is stored by the preparation and found by the viewport's call."""

import numpy as np
import pytest
from gpu_harness import run_on_gpu
from scenes import camera, smooth_random_volume, smooth_tf, world_voxel

W, H = 40, 32


def _render(array, tf, view, proj, limits, resources=None, data_key=None, features=("skipping",)):
    from volray.addon.render import draw_items, raycast
    from volray.addon.render.params import MarchSettings

    t2w = np.diag([2.0, 2.0, 2.0, 1.0]) @ np.array([[1, 0, 0, -0.5], [0, 1, 0, -0.5], [0, 0, 1, -0.5], [0, 0, 0, 1]])
    voxel = world_voxel(t2w, array.shape)

    def job():
        items = draw_items.prepare_items(array, t2w, tf, step_world=0.5 * voxel, voxel_size=voxel, features=features,
                                         view=view, projection=proj, limits=limits, resources=resources,
                                         data_key=data_key)
        frame = raycast.render_frame(items, view, proj, W, H, MarchSettings(0.5 * voxel, early_termination=1.0))
        return frame, [it.volume.shape_zyx if it.volume is not None else None for it in items]

    return run_on_gpu(job)


@pytest.mark.parametrize("features", [(), ("skipping",)])
def test_staging_budget_bricks_equal_one_texture(features):
    from volray.addon.render.draw_items import Limits

    array = smooth_random_volume((24, 20, 28))
    tf = smooth_tf()
    view, proj = camera("outside")
    whole, shapes = _render(array, tf, view, proj, Limits(), features=features)
    staging = 4 * 3000  # float32 bytes of at most 3000 voxels per upload
    bricked, brick_shapes = _render(array, tf, view, proj, Limits(staging_bytes=staging), features=features)
    assert len(shapes) == 1 and len(brick_shapes) >= 8
    assert all(int(np.prod(s)) * 4 <= staging for s in brick_shapes)
    assert np.abs(bricked.color - whole.color).max() < 2e-5
    assert whole.color[..., 3].max() > 0.05
    if not features:  # every segment of the volume's grid is integrated once, by the brick owning its front
        np.testing.assert_array_equal(bricked.samples, whole.samples)
    else:  # each brick restarts the walk over empty cells, so the segment found leaving them may differ
        assert abs(float(bricked.samples.sum()) / float(whole.samples.sum()) - 1.0) < 0.01


def test_preparation_stores_the_pyramid_and_preview_level_reads_it(tmp_path, monkeypatch):
    from volray.addon.io import pyramid_cache
    from volray.addon.io.data_cache import file_key
    from volray.addon.render import preparation
    from volray.addon.render.resource_cache import ResourceCache

    monkeypatch.setenv(pyramid_cache.CACHE_ENV, str(tmp_path / "cache"))
    array = (smooth_random_volume((32, 32, 40)) * 200).astype(np.uint8)
    path = tmp_path / "v.raw"
    array.tofile(path)
    key = file_key(str(path), {"shape": [40, 32, 32]}) + ((),)
    resources = ResourceCache()
    assert preparation.preview_level(key, array.shape, 4096, resources) is None  # nothing stored yet
    assert preparation.ensure_pyramid(key, array, resources) == (2, 4)
    level = preparation.preview_level(key, array.shape, 4096, resources)
    assert level.factor == 4 and level.array.shape == (8, 8, 10) and level.key == (key, "pyramid", 4)
    assert preparation.preview_level(key, array.shape, array.size, resources) is None  # the data fits
    fresh = ResourceCache()  # another session: read from disk, no pass over the data
    assert preparation.preview_level(key, array.shape, 10_000, fresh).factor == 2
    assert "prepared" not in fresh.build_counts
