"""GPU resources, caches and handlers over a long session (issue 9, item 2): the fast version of tools/soak.py.

Bounds asserted (measured by ``tools.soak``, which runs 50 cycles and 2 x 200 frames):

* after each of 20 register/unregister cycles (each rendering a frame): no VolRay GPU object, cache entry,
  handler or overlay left; RSS grows less than 30 MiB over the cycles;
* over 40 frames with a new TF every frame and the mode changed every 5: after the caches fill (frame 20) the
  live GPU textures, shaders, uniform buffers and frame buffers and every cache size stay constant, and RSS grows
  less than 10 MiB (measured: under 1 MiB);
* loading a file (``load_pre``) frees every cached GPU resource;
* a deleted object's texture leaves the cache once the volume budget is spent (the LRU, with a lowered budget),
  and after ``ResourceCache.unused_draws`` draws without it; a replaced file's texture is released at once.
"""

import os

import bpy  # noqa: E402 (the tier conftest fails without it)
import numpy as np
import pytest

from tools import soak


def test_register_cycles_leave_nothing_behind(volray, tmp_path):
    registered = soak.handler_counts()
    assert registered["volray"] > 0 and registered["overlay"] == 1
    rows = soak.register_cycles(20, tmp_path)
    assert len(rows) == 21 and all(not r["error"] for r in rows)
    assert rows[1]["seconds"] > 0  # a frame really was rendered in the cycle
    assert soak.check_cycles(rows) == []
    for row in rows[1:]:
        assert {k: row[k] for k in soak.GPU_TYPES} == dict.fromkeys(soak.GPU_TYPES, 0)
        assert row["cache_volumes"] == row["cache_shaders"] == row["cache_data"] == 0
        assert row["handlers_volray"] == 0 and row["handlers_overlay"] == 0
    assert soak.growth(rows, "rss_mib", 1) < soak.CYCLE_RSS_GROWTH_MIB
    # registered again at the end, with the same handlers and overlay as before
    assert hasattr(bpy.types.Object, "volray")
    assert soak.handler_counts()["volray"] == registered["volray"] and soak.handler_counts()["overlay"] == 1


def test_unregister_removes_types_and_handlers(volray):
    from tools.volray_dev import registered_extension, unregister_extension

    unregister_extension()
    try:
        assert not hasattr(bpy.types.Object, "volray") and not hasattr(bpy.types.Scene, "volray")
        assert soak.handler_counts()["volray"] == 0 and soak.handler_counts()["overlay"] == 0
    finally:
        registered_extension()


def test_many_frames_keep_gpu_objects_and_caches_constant(volray, tmp_path):
    from volray.addon.blender import session

    rows = soak.render_frames(40, tmp_path, tf_every=1, mode_every=5, measure_every=5)
    assert all(not r["error"] for r in rows), [r["error"] for r in rows if r["error"]]
    assert soak.check_frames(rows, warmup=20, rss_bound=10.0) == []
    last = rows[-1]
    # The bounded caches were exercised: 40 TFs went through caches that keep MAX_PER_KIND of them.
    assert last["cache_luts"] == session.current().resources.max_per_kind
    assert last["cache_shaders"] == len(soak.MODES)
    assert last["GPUShader"] == len(soak.MODES)
    # Frame buffers do not outlive the frame; the frame caches keep one uniform buffer per draw slot and the
    # targets of each image size (issue 19); cached textures are bounded.
    frames = [cache.stats() for cache in session.current().frames.values()]
    assert last["GPUFrameBuffer"] == 0
    assert last["GPUUniformBuf"] == sum(f["uniform_buffers"] for f in frames) <= 2
    assert 0 < last["GPUTexture"] <= (last["cache_volumes"] + last["cache_luts"] + last["cache_tables"]
                                      + sum(f["textures"] for f in frames))


def test_file_load_frees_cached_gpu_resources(volray, tmp_path):
    from volray.addon.blender import session

    resources = session.current().resources
    soak.build_scene(tmp_path)
    blend = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    assert soak.render()[1] == ""
    assert resources.stats()["volumes"] == 1 and soak.gpu_objects()["GPUTexture"] > 0
    bpy.ops.wm.open_mainfile(filepath=str(blend))  # load_pre: everything of the previous file goes
    assert resources.stats() == {"volumes": 0, "luts": 0, "tables": 0, "shaders": 0, "volume_bytes": 0}
    assert soak.gpu_objects() == dict.fromkeys(soak.GPU_TYPES, 0)
    assert soak.render()[1] == ""  # and the reopened file renders, re-reading its data
    assert resources.stats()["volumes"] == 1


def _frame_color():
    from volray.addon.blender import session

    state = session.current()
    state.capture_passes = True
    try:
        assert soak.render()[1] == ""
        return np.array(state.last_render.passes["color"])
    finally:
        state.capture_passes = False
        state.last_render.passes.clear()


def test_reloaded_file_renders_the_new_data(volray, tmp_path):
    soak.build_scene(tmp_path)
    before = _frame_color()
    soak.write_volume(tmp_path, seed=2)  # header and data file rewritten, as an exporter saves them
    after = _frame_color()
    assert np.abs(after - before).max() > 1e-3


def test_replaced_data_file_behind_an_unchanged_header_is_read_again(volray, tmp_path):
    soak.build_scene(tmp_path)
    before = _frame_color()
    replacement = tmp_path / "new.raw"
    replacement.write_bytes(soak.volume_array(seed=2).astype("<f4").tobytes())
    os.replace(replacement, tmp_path / "blob.raw")  # only the voxels change; blob.nhdr is untouched
    after = _frame_color()
    assert np.abs(after - before).max() > 1e-3


def test_reloaded_file_replaces_its_texture_in_the_cache(volray, tmp_path):
    from volray.addon.blender import session

    soak.build_scene(tmp_path)
    for seed in range(1, 4):
        soak.write_volume(tmp_path, seed=seed)
        assert soak.render()[1] == ""
    assert session.current().resources.stats()["volumes"] == 1


def test_deleted_object_texture_leaves_the_cache(volray, tmp_path):
    from volray.addon.blender import objects, session

    resources = session.current().resources
    obj = soak.build_scene(tmp_path)
    assert soak.render()[1] == ""
    bpy.data.objects.remove(obj)
    other = soak.write_volume(tmp_path, name="other", seed=5)
    objects.create_volume_object(bpy.context.scene.collection, "Other", str(other), {}, tf_json=soak.tf_text(1))
    for _ in range(resources.max_per_kind + 1):  # "over time": more frames than any cache keeps entries
        assert soak.render()[1] == ""
    assert resources.stats()["volumes"] == 1


def test_deleted_object_texture_ages_out_of_the_volume_lru(volray, tmp_path, monkeypatch):
    from volray.addon.blender import objects, session

    resources = session.current().resources
    if not hasattr(resources, "max_volume_bytes"):
        pytest.skip("this resource cache has no volume budget")
    obj = soak.build_scene(tmp_path)
    assert soak.render()[1] == ""
    old_keys = set(resources.volume_keys())
    monkeypatch.setattr(resources, "max_volume_bytes", 1)  # one volume's worth: the LRU keeps only the last drawn
    bpy.data.objects.remove(obj)
    other = soak.write_volume(tmp_path, name="other", seed=5)
    objects.create_volume_object(bpy.context.scene.collection, "Other", str(other), {}, tf_json=soak.tf_text(1))
    assert soak.render()[1] == ""
    assert resources.stats()["volumes"] == 1 and not old_keys & set(resources.volume_keys())
