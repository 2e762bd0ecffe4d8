"""The VOLRAY render engine: F12 / background batch via ``render()``, viewport via ``view_draw()``.

Both call the same renderer core (``gpu_renderer.render_frame``) with the camera's matrices.
"""

from __future__ import annotations

import time
from dataclasses import replace

import bpy
import numpy as np

from ..render import renderer as gpu_renderer
from . import scene_volumes
from ..core.camera import as_matrix

#: Statistics and error of the last final render in this process (read by the demo, CLI and tests):
#: ``bpy.ops.render.render()`` returns FINISHED even when an engine reports an error.
last_render_stats: dict = {}
last_render_error: list = []
#: Batch rendering (tools/batch_render.py) sets this to get the last frame's passes as arrays in
#: ``last_render_passes`` ('color' [H, W, 4], 'depth' [H, W] Blender Z, 'samples' [H, W]; row 0 at the bottom).
capture_passes: bool = False
last_render_passes: dict = {}
#: Scene ID property added to the frame number to seed the jitter (``volray render --seed``; 0 when absent).
SEED_PROPERTY = "volray_jitter_seed_offset"

#: Diagnostic pass: volume samples classified per pixel (skipped empty space is not counted).
SAMPLES_PASS = "VolRay Samples"


def render_size(scene) -> tuple:
    r = scene.render
    return (max(1, int(r.resolution_x * r.resolution_percentage / 100)),
            max(1, int(r.resolution_y * r.resolution_percentage / 100)))


def camera_matrices(depsgraph, camera, width: int, height: int):
    """Blender view and projection matrices of a camera object for a render size."""
    r = depsgraph.scene.render
    view = as_matrix(camera.matrix_world.inverted())
    projection = as_matrix(camera.calc_matrix_camera(depsgraph, x=width, y=height,
                                                   scale_x=r.pixel_aspect_x, scale_y=r.pixel_aspect_y))
    return view, projection


def camera_depth(ray_t: np.ndarray, view, projection) -> np.ndarray:
    """Blender's Z pass from ray distances: depth along the camera axis, 1e10 where no hit."""
    from ..core.camera import pixel_rays

    height, width = ray_t.shape
    origins, dirs = pixel_rays(view, projection, width, height)
    points = origins + np.maximum(ray_t, 0.0)[..., None] * dirs
    eye_z = points @ np.asarray(view)[2, :3] + np.asarray(view)[2, 3]
    return np.where(ray_t >= 0.0, -eye_z, 1e10).astype(np.float32)


def draw_scene(depsgraph, view, projection, width, height, viewport: bool) -> gpu_renderer.FrameResult:
    """The one drawing function for render(), view_draw() and the viewport overlay."""
    return draw_scene_items(depsgraph, view, projection, width, height, viewport)


def draw_scene_items(depsgraph, view, projection, width, height, viewport: bool, scene_depth=None):
    """``draw_scene`` with an optional depth texture of opaque geometry that ends the rays."""
    scene = depsgraph.scene
    items, step_world = scene_volumes.collect_draw_items(depsgraph, scene.volray.step_voxels, view, projection)
    if scene_depth is not None:
        items = gpu_renderer.with_scene_depth(items, scene_depth)
    march = scene_volumes.march_settings(scene, step_world, viewport)
    march = _with_seed_offset(march, scene)
    frame = gpu_renderer.render_frame(items, view, projection, width, height, march)
    frame.stats.update(step_world=step_world, volumes=len(items), warnings=list(scene_volumes.last_warnings))
    return frame


class VolRayRenderEngine(bpy.types.RenderEngine):
    bl_idname = "VOLRAY"
    bl_label = "VolRay"
    bl_use_gpu_context = True
    bl_use_preview = False
    bl_use_postprocess = True

    def _fail(self, message: str):
        last_render_error.append(message)
        self.report({"ERROR"}, f"VolRay: {message}")

    def render(self, depsgraph):
        last_render_stats.clear()
        last_render_error.clear()
        scene = depsgraph.scene
        width, height = render_size(scene)
        if scene.camera is None:
            self._fail("the scene has no active camera; add one or set Scene > Camera")
            return
        # The evaluated camera: the original's matrix is stale during `blender -b -a` (animated cameras).
        view, projection = camera_matrices(depsgraph, scene.camera.evaluated_get(depsgraph), width, height)
        self.update_progress(0.0)
        if self.test_break():  # Esc, or a cancelled job: nothing is drawn or written
            return
        draw_start = time.perf_counter()
        try:
            frame = draw_scene(depsgraph, view, projection, width, height, viewport=False)
        except scene_volumes.SceneVolumeError as exc:
            self._fail(str(exc))
            return
        except Exception as exc:  # a shader compile error or out of memory: report it, leave the scene as it is
            # (an exception escaping render() also crashes Blender 5.0 with the GPU context held)
            self._fail(f"rendering failed: {type(exc).__name__}: {exc}")
            return
        draw_seconds = time.perf_counter() - draw_start
        if self.test_break():
            return
        self._write_result(frame, width, height, view, projection, _stamp_fields(depsgraph, frame))
        self.update_progress(1.0)
        # Reading, table baking, GPU upload and read-back: the draw's time outside ray casting and compiling.
        setup_seconds = max(draw_seconds - frame.seconds - frame.stats.get("compile_seconds", 0.0), 0.0)
        last_render_stats.update(seconds=frame.seconds, samples=frame.total_samples,
                                 truncated_rays=frame.truncated_rays, width=width, height=height,
                                 draw_seconds=draw_seconds, setup_seconds=setup_seconds, **frame.stats)
        if frame.truncated_rays:
            self.report({"WARNING"}, f"VolRay: {frame.truncated_rays} rays hit the step limit; "
                                     "raise the step or Max Steps")
        for warning in frame.stats.get("warnings", ()):
            self.report({"WARNING"}, f"VolRay: {warning}")

    def update_render_passes(self, scene=None, renderlayer=None):
        """Declare VolRay's passes so the compositor and multilayer EXR output see them."""
        self.register_pass(scene, renderlayer, "Combined", 4, "RGBA", "COLOR")
        if renderlayer.use_pass_z:
            self.register_pass(scene, renderlayer, "Depth", 1, "Z", "VALUE")
        self.register_pass(scene, renderlayer, SAMPLES_PASS, 1, "X", "VALUE")

    def _write_result(self, frame, width, height, view, projection, stamp_fields=None):
        self.add_pass(SAMPLES_PASS, 1, "X")
        result = self.begin_result(0, 0, width, height)
        layer = result.layers[0]
        # foreach_set copies the buffer at once; `rect = array` converts element by element (5 s at 512x512).
        layer.passes["Combined"].rect.foreach_set(np.ascontiguousarray(frame.color, dtype=np.float32).ravel())
        depth = camera_depth(frame.depth, view, projection)
        depth_pass = layer.passes.find_by_name("Depth", "")
        if depth_pass is not None:
            depth_pass.rect.foreach_set(np.ascontiguousarray(depth, dtype=np.float32).ravel())
        samples_pass = layer.passes.find_by_name(SAMPLES_PASS, "")
        if samples_pass is not None:
            samples_pass.rect.foreach_set(np.ascontiguousarray(frame.samples, dtype=np.float32).ravel())
        self.end_result(result)
        stamped = self.get_result()  # the frame's whole result: its stamp data goes into Blender's files
        for name, value in (stamp_fields or {}).items():
            stamped.stamp_data_add_field(name, value)  # written when Output > Metadata has any field on
        last_render_passes.clear()
        if capture_passes:
            last_render_passes.update(color=frame.color, depth=depth, samples=frame.samples)

    def view_update(self, context, depsgraph):
        pass

    def view_draw(self, context, depsgraph):
        from . import viewport

        viewport.draw_rendered_view(self, context, depsgraph)


def _with_seed_offset(march, scene):
    """Jitter seed = frame + the scene's ``SEED_PROPERTY`` (``volray render --seed``)."""
    offset = int(scene.get(SEED_PROPERTY, 0))
    return replace(march, jitter_seed=march.jitter_seed + offset) if offset else march


def _stamp_fields(depsgraph, frame) -> dict:
    """VolRay's metadata for the image files Blender writes (no timings, so files can be bit-identical)."""
    from ..batch import volray_version

    scene = depsgraph.scene
    modes, hashes = [], []
    for obj, matrix_world in scene_volumes.volray_objects(depsgraph):
        loaded = scene_volumes._load(obj, matrix_world)  # from the data cache: the draw just read it
        modes.append(obj.volray.mode)
        hashes.append(scene_volumes.object_tf(obj, loaded.volume, loaded.key).content_hash())
    seed = scene.frame_current + int(scene.get(SEED_PROPERTY, 0))
    return {"VolRay Version": volray_version(), "VolRay Engine": "gpu", "VolRay Mode": ",".join(modes),
            "VolRay TF Hash": ",".join(hashes), "VolRay Step": f"{scene.volray.step_voxels:g} voxels",
            "VolRay Step World": repr(float(frame.stats.get("step_world", 0.0))),
            "VolRay Jitter": f"seed {seed}" if scene.volray.jitter else "off"}


def get_panels():
    """Built-in panels that make sense with VolRay (render dimensions, output, camera)."""
    exclude = {"VIEWLAYER_PT_filter", "VIEWLAYER_PT_layer_passes"}
    panels = []
    for panel in bpy.types.Panel.__subclasses__():
        if hasattr(panel, "COMPAT_ENGINES") and "BLENDER_RENDER" in panel.COMPAT_ENGINES:
            if panel.__name__ not in exclude:
                panels.append(panel)
    return panels


def register():
    bpy.utils.register_class(VolRayRenderEngine)
    for panel in get_panels():
        panel.COMPAT_ENGINES.add("VOLRAY")


def unregister():
    for panel in get_panels():
        panel.COMPAT_ENGINES.discard("VOLRAY")
    bpy.utils.unregister_class(VolRayRenderEngine)
