"""Runs a function inside a GPU context on every supported Blender (5.0 has no ``gpu.init()``).

A throw-away RenderEngine with ``bl_use_gpu_context`` calls the function in ``render()``; its
return value or exception comes back to the test.
"""

import bpy


class _Harness(bpy.types.RenderEngine):
    bl_idname = "VOLRAY_TEST_HARNESS"
    bl_label = "VolRay test harness"
    bl_use_gpu_context = True
    job = None
    outcome = None

    def render(self, depsgraph):
        try:
            _Harness.outcome = ("ok", _Harness.job())
        except BaseException as exc:  # handed to the test, which re-raises it
            _Harness.outcome = ("error", exc)


def run_on_gpu(job):
    """Call ``job()`` with a live GPU context and return its result (re-raising its error)."""
    if not _Harness.is_registered:
        bpy.utils.register_class(_Harness)
    scene = bpy.context.scene
    if scene.camera is None:
        cam = bpy.data.objects.new("HarnessCamera", bpy.data.cameras.new("HarnessCamera"))
        scene.collection.objects.link(cam)
        scene.camera = cam
    previous = scene.render.engine
    scene.render.engine = _Harness.bl_idname
    scene.render.resolution_x = scene.render.resolution_y = 4
    _Harness.job, _Harness.outcome = job, None
    try:
        bpy.ops.render.render()
    finally:
        scene.render.engine = previous
    if _Harness.outcome is None:
        raise RuntimeError("the harness engine's render() was not called")
    status, value = _Harness.outcome
    if status == "error":
        raise value
    return value
