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
    from volray.addon import gpu_cache

    assert gpu_cache.stats()["volumes"] == 0 and gpu_cache.stats()["shaders"] == 0
