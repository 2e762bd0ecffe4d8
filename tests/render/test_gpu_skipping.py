"""Empty-space skipping over the distance field (skipping_lib.glsl): cubes of empty cells are passed with one
lookup, the segment that leaves them is taken in the same iteration, and no pixel changes."""

import numpy as np
import pytest
from gpu_harness import run_on_gpu
from scenes import box_transform, camera, sharp_tf, smooth_tf, world_voxel

W, H = 40, 32


def _blobs(n=64):
    """A few small blobs in a box that is mostly empty: macro cells up to 6 cells from a visible one."""
    z, y, x = np.meshgrid(*(np.arange(n, dtype=np.float64),) * 3, indexing="ij")
    array = np.zeros((n, n, n))
    for cz, cy, cx in ((10.0, 12.0, 50.0), (40.0, 30.0, 20.0), (55.0, 52.0, 52.0)):
        array = np.maximum(array, np.exp(-((x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2) / 20.0) - 0.05)
    return array.astype(np.float32)


def _render(array, tf, cam, features, cap=None, step_voxels=0.5):
    from volray.addon.core import skipping
    from volray.addon.render import draw_items, raycast
    from volray.addon.render.params import MarchSettings

    t2w = box_transform(size=(1.0, 1.0, 1.0), offset=(0.0, 0.0, 0.0))
    voxel = world_voxel(t2w, array.shape)
    view, proj = camera(cam)

    def job():
        saved = skipping.EMPTY_DISTANCE_CAP
        skipping.EMPTY_DISTANCE_CAP = cap or saved
        try:
            item = draw_items.make_draw_item(array, t2w, tf, step_world=step_voxels * voxel, voxel_size=voxel,
                                             features=features)
        finally:
            skipping.EMPTY_DISTANCE_CAP = saved
        settings = MarchSettings(step_voxels * voxel, early_termination=1.0, jitter=True, jitter_seed=3)
        return raycast.render_frame([item], view, proj, W, H, settings)

    return run_on_gpu(job)


@pytest.mark.parametrize("cam", ["outside", "inside", "ortho", "grazing"])
@pytest.mark.parametrize("extra", [(), ("preintegrated",), ("proxy_start",)])
def test_distance_field_skipping_changes_no_pixel(volray, cam, extra):
    array = _blobs()
    tf = sharp_tf(centre=0.5, width=0.3, ref_length=0.05) if "preintegrated" in extra else smooth_tf(0.05)
    base = tuple(f for f in extra if f == "preintegrated")
    plain = _render(array, tf, cam, base)
    skipped = _render(array, tf, cam, ("skipping",) + extra)
    assert np.abs(plain.color - skipped.color).max() < 1e-5, (cam, extra)
    if cam != "grazing":
        assert plain.color[..., 3].max() > 0.05
        assert skipped.total_samples < 0.5 * plain.total_samples, (skipped.total_samples, plain.total_samples)


def test_empty_cubes_save_the_samples_of_cell_by_cell_jumps(volray):
    """One lookup passes a cube of empty cells: fewer segments taken (each jump takes the one that leaves the
    cells it passed), the same image as cell by cell (cap 1: every empty cell its own lookup)."""
    array = _blobs()
    cube = _render(array, smooth_tf(0.05), "outside", ("skipping",))
    cells = _render(array, smooth_tf(0.05), "outside", ("skipping",), cap=1)
    assert np.abs(cube.color - cells.color).max() < 1e-6
    assert cube.total_samples < 0.8 * cells.total_samples, (cube.total_samples, cells.total_samples)
