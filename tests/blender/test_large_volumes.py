"""Volumes past the texture limit or the GPU budget, through the real engine (limits lowered in
the test so small data takes the same path): bricks give the one-texture image; other modes
downsample with a warning that states the factor; nothing crashes, nothing is blank."""

import bpy  # noqa: E402 (the tier conftest fails without it)
import numpy as np
from scenes import smooth_random_volume, smooth_tf

from volray.addon.io import tf_json


def write_volume(folder, array):
    nz, ny, nx = array.shape
    (folder / "vol.raw").write_bytes(np.ascontiguousarray(array, dtype="<f4").tobytes())
    (folder / "vol.nhdr").write_text(f"NRRD0004\ntype: float\ndimension: 3\nsizes: {nx} {ny} {nz}\n"
                                     "spacings: 0.05 0.05 0.05\nendian: little\nencoding: raw\ndata file: vol.raw\n")
    return folder / "vol.nhdr"


def scene_with_volume(tmp_path, mode="composite"):
    from mathutils import Vector

    from volray.addon.blender import objects

    scene = bpy.context.scene
    path = write_volume(tmp_path, smooth_random_volume())
    obj = objects.create_volume_object(scene.collection, "Big", str(path), {}, tf_json=tf_json.to_json(smooth_tf()))
    obj.volray.mode = mode
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.location = (3.0, -3.2, 2.4)
    cam.rotation_euler = (Vector((0.7, 0.6, 0.5)) - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.collection.objects.link(cam)
    scene.camera = cam
    scene.render.engine = "VOLRAY"
    scene.render.resolution_x, scene.render.resolution_y = 48, 40
    scene.render.resolution_percentage = 100
    scene.volray.early_termination = 1.0
    return scene, obj


def render(scene):
    from volray.addon.blender import session

    state = session.current()
    state.capture_passes = True
    try:
        bpy.ops.render.render()
    finally:
        state.capture_passes = False
    assert not state.last_render.errors, state.last_render.errors
    return state.last_render.passes["color"].copy(), dict(state.last_render.stats)


def test_bricks_through_the_engine_equal_one_texture(volray, tmp_path):
    scene, _obj = scene_with_volume(tmp_path)
    whole, stats_whole = render(scene)
    scene.volray.max_texture_size = 16  # the volume is 28 x 24 x 20
    bricked, stats_bricked = render(scene)
    assert stats_bricked["volumes"] >= 8 and stats_whole["volumes"] == 1
    assert whole[..., 3].max() > 0.2
    assert np.abs(bricked - whole).max() < 2e-5
    assert stats_bricked["samples"] == stats_whole["samples"]


def test_over_budget_bricks_are_streamed(volray, tmp_path):
    """72 x 64 x 64 float32 voxels (1.2 MiB) with a 1 MiB budget: drawn brick by brick, none kept."""
    from volray.addon.blender import session

    resources = session.current().resources
    scene, obj = scene_with_volume(tmp_path)
    obj.volray.source_path = str(write_volume(tmp_path, smooth_random_volume(shape=(64, 64, 72), seed=4)))
    whole, _ = render(scene)
    resources.free_all()
    scene.volray.gpu_memory_mb = 1
    streamed, stats = render(scene)
    assert stats["volumes"] >= 2
    assert resources.stats()["volumes"] == 0, "streamed bricks must not stay on the GPU"
    assert np.abs(streamed - whole).max() < 2e-5


def test_other_modes_downsample_with_a_warning(volray, tmp_path):
    scene, _obj = scene_with_volume(tmp_path, mode="mip")
    full, _ = render(scene)
    scene.volray.max_texture_size = 16
    small, stats = render(scene)
    assert any("downsampled by 2" in w for w in stats["warnings"]), stats["warnings"]
    hit = full[..., 3] > 0
    assert hit.sum() > 100 and np.isfinite(small).all()
    np.testing.assert_array_equal(small[..., 3] > 0, hit)  # same box, lower resolution inside
    assert 0 < np.abs(small - full)[hit].mean() < 0.05
