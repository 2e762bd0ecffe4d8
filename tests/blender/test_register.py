"""register -> unregister -> register in one process leaves Blender as it found it."""

import bpy


def volray_state():
    return {
        "object_prop": hasattr(bpy.types.Object, "volray"),
        "scene_prop": hasattr(bpy.types.Scene, "volray"),
        "engine": "VOLRAY" in {e.bl_idname for e in bpy.types.RenderEngine.__subclasses__()
                               if getattr(e, "is_registered", False) and hasattr(e, "bl_idname")},
        "load_handler": any(getattr(h, "__module__", "").startswith("volray") for h in bpy.app.handlers.load_pre),
    }


def test_register_unregister_register(volray):
    from tools.volray_dev import registered_extension, unregister_extension

    assert all(volray_state().values())
    unregister_extension()
    try:
        assert not any(volray_state().values()), volray_state()
    finally:
        registered_extension()
    assert all(volray_state().values())
    bpy.context.scene.render.engine = "VOLRAY"
    assert bpy.context.scene.render.engine == "VOLRAY"


def test_many_cycles_free_gpu_caches(volray):
    from tools.volray_dev import registered_extension, unregister_extension

    for _ in range(5):
        unregister_extension()
        registered_extension()
    from volray.addon.render import resource_cache

    assert resource_cache.stats()["volumes"] == 0 and resource_cache.stats()["shaders"] == 0


def test_volume_cache_is_bounded_and_releases_by_path(volray, monkeypatch):
    """A time series must not keep one texture per frame: the cache is an LRU bounded by GPU bytes."""
    from types import SimpleNamespace

    from volray.addon.render import resource_cache, renderer

    resource_cache.free_all()
    monkeypatch.setattr(renderer, "upload_volume", lambda array: SimpleNamespace(gpu_bytes=array.nbytes))
    monkeypatch.setattr(resource_cache, "MAX_VOLUME_BYTES", 3000)
    import numpy as np

    block = np.zeros(1000, np.uint8)
    for frame in range(10):
        resource_cache.gpu_volume((f"/data/smoke_{frame:04d}.vdb", 1000, 0, "{}"), block)
    assert resource_cache.stats()["volumes"] == 3
    assert resource_cache.release_volume("/data/smoke_0009.vdb") == 1
    resource_cache.gpu_volume((("/data/ct.nhdr", 1, 0, "{}"), "brick", 16, 3, 0), block)
    assert resource_cache.release_volume("/data/ct.nhdr") == 1
    resource_cache.free_all()
