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
    from volray.addon.blender import session

    stats = session.current().resources.stats()
    assert stats["volumes"] == 0 and stats["shaders"] == 0


def test_volume_cache_is_bounded_and_releases_by_path(volray, monkeypatch):
    """A time series must not keep one texture per frame: the cache is an LRU bounded by GPU bytes."""
    from types import SimpleNamespace

    from volray.addon.blender import session
    from volray.addon.render import textures

    resources = session.current().resources
    resources.free_all()
    monkeypatch.setattr(textures, "upload_volume", lambda array: SimpleNamespace(gpu_bytes=array.nbytes))
    monkeypatch.setattr(resources, "max_volume_bytes", 3000)
    import numpy as np

    block = np.zeros(1000, np.uint8)
    for frame in range(10):
        resources.gpu_volume((f"/data/smoke_{frame:04d}.vdb", 1000, 0, "{}"), block)
    assert resources.stats()["volumes"] == 3
    assert resources.release_volume("/data/smoke_0009.vdb") == 1
    resources.gpu_volume((("/data/ct.nhdr", 1, 0, "{}"), "brick", 16, 3, 0), block)
    assert resources.release_volume("/data/ct.nhdr") == 1
    resources.free_all()


def test_the_session_adds_each_handler_once_and_removes_them_all(volray):
    from tools.volray_dev import registered_extension, unregister_extension
    from volray.addon.blender import session

    # Blender 5.0 has no exit_pre (the session frees its GPU objects through atexit there).
    events = [e for e in ("load_pre", "exit_pre", "depsgraph_update_post") if hasattr(bpy.app.handlers, e)]

    def volray_handlers():
        return {event: [fn.__name__ for fn in getattr(bpy.app.handlers, event)
                        if getattr(fn, "__module__", "").startswith("volray")] for event in events}

    def app_and_draw(counts):
        return counts["app"], counts["draw"]

    state = session.current()
    # depsgraph updates: TF trees revalidate (tf_tree), the viewport's change log records (scene_changes)
    expected = {"load_pre": ["_on_load_pre"], "exit_pre": ["_on_exit_pre"],
                "depsgraph_update_post": ["on_depsgraph_update", "record_scene_changes"]}
    expected = {event: expected[event] for event in events}
    app_handlers = sum(len(names) for names in expected.values())
    assert volray_handlers() == expected and app_and_draw(state.handlers.counts()) == (app_handlers, 1)
    state.open()  # opening an open session again adds nothing
    assert volray_handlers() == expected and app_and_draw(state.handlers.counts()) == (app_handlers, 1)
    cli = state.handlers.counts()["cli"]
    state.handlers.add_cli_command("volray_session_test", lambda argv: 0)
    state.handlers.add_cli_command("volray_session_test", lambda argv: 0)
    assert state.handlers.counts()["cli"] == cli + 1
    unregister_extension()
    try:
        assert not state.is_open and state.handlers.counts() == {"app": 0, "draw": 0, "cli": 0}
        assert volray_handlers() == dict.fromkeys(expected, [])
    finally:
        registered_extension()
    assert session.current() is state and volray_handlers() == expected
