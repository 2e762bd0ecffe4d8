"""The VOLRAY render engine: F12 / background batch via ``render()``, viewport via ``view_draw()``.

Both draw through ``scene_draw.draw_scene`` with the camera's matrices. What a final render leaves
(statistics, errors, captured passes) goes to the session's ``last_render``.
"""

from __future__ import annotations

import time

import bpy
import numpy as np

from ..core.camera import as_matrix
from ..core.version import volray_version
from ..render import mesh_pass
from . import scene_changes, scene_meshes, scene_volumes, session, viewport
from .preparation_progress import engine_progress
from .scene_draw import SEED_PROPERTY, choose_quality, draw_scene, jitter_seed

__all__ = ["VolRayRenderEngine", "SEED_PROPERTY", "SAMPLES_PASS", "render_size", "camera_matrices", "camera_depth"]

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
    """Blender's Z pass from ray distances: depth along the camera axis, 1e10 where no hit.

    Along a pixel's ray ``origin + t dir`` (docs/CONVENTIONS.md) the depth is ``a + t b``: ``a`` the near point's
    depth and ``b = -(view's z row) . dir``. The near point and ``far - near`` are affine in NDC
    (``core.camera.ndc_ray_basis``), so ``a`` is affine and ``b`` an affine function over the length of an affine
    vector: a few operations per pixel in float64, not an unprojection of every pixel (which cost 30 ms a
    frame at 512 x 512, a fixed cost of every final render).
    """
    from ..core.camera import ndc_ray_basis

    height, width = ray_t.shape
    v = np.asarray(view, dtype=np.float64)
    z_row, z_offset = v[2, :3], v[2, 3]
    basis = ndc_ray_basis(view, projection)
    (n0, nx, ny), (d0, dx, dy) = basis.near, basis.direction
    x = ((np.arange(width) + 0.5) / width * 2.0 - 1.0)[None, :]
    y = ((np.arange(height) + 0.5) / height * 2.0 - 1.0)[:, None]
    near_depth = -(z_row @ n0 + z_offset) - x * (z_row @ nx) - y * (z_row @ ny)
    # |d0 + x dx + y dy|, expanded so that no (height, width, 3) array is made
    length = np.sqrt(d0 @ d0 + x * x * (dx @ dx) + y * y * (dy @ dy) + 2.0 * x * (d0 @ dx) + 2.0 * y * (d0 @ dy)
                     + 2.0 * x * y * (dx @ dy))
    per_t = -(z_row @ d0 + x * (z_row @ dx) + y * (z_row @ dy)) / length
    return np.where(ray_t >= 0.0, near_depth + np.maximum(ray_t, 0.0) * per_t, 1e10).astype(np.float32)


class VolRayRenderEngine(bpy.types.RenderEngine):
    bl_idname = "VOLRAY"
    bl_label = "VolRay"
    bl_use_gpu_context = True
    bl_use_preview = False
    bl_use_postprocess = True

    def _fail(self, message: str):
        session.current().last_render.errors.append(message)
        self.report({"ERROR"}, f"VolRay: {message}")

    def render(self, depsgraph):
        last = session.current().last_render
        last.stats.clear()
        last.errors.clear()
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
        choice = meshes = None
        try:
            meshes = self._mesh_pass(depsgraph, view, projection, width, height)
            depth = meshes.depth if meshes is not None else None
            if scene.volray.max_error > 0.0:
                frame, choice = self._render_to_max_error(depsgraph, view, projection, width, height, depth)
                if frame is None:
                    return
            else:
                with engine_progress(self):  # a volume prepared here shows its progress; Esc stops it
                    frame = draw_scene(depsgraph, view, projection, width, height, viewport=False, scene_depth=depth)
            mesh_z = _over_meshes(frame, meshes, projection) if meshes is not None else None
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
        if choice is not None:
            frame.stats.update(choice.as_stats())
        self._write_result(frame, width, height, view, projection, _stamp_fields(depsgraph, frame, view, projection),
                           mesh_z)
        self.update_progress(1.0)
        # Reading, table baking, GPU upload and read-back: the draw's time outside ray casting and compiling
        # (and outside a max-error render's probes, reported apart).
        search_seconds = choice.search_seconds + choice.check_seconds if choice is not None else 0.0
        setup_seconds = max(draw_seconds - search_seconds - frame.seconds - frame.stats.get("compile_seconds", 0.0),
                            0.0)
        last.stats.update(seconds=frame.seconds, samples=frame.total_samples, truncated_rays=frame.truncated_rays,
                          width=width, height=height, draw_seconds=draw_seconds, setup_seconds=setup_seconds,
                          view_matrix=np.asarray(view, np.float64).tolist(),
                          projection_matrix=np.asarray(projection, np.float64).tolist(), **frame.stats)
        if choice is not None:
            self.report({"INFO"} if choice.certified else {"WARNING"}, f"VolRay: {choice.describe()}")
        if frame.truncated_rays:
            self.report({"WARNING"}, f"VolRay: {frame.truncated_rays} rays were cut short at the limit of "
                                     f"{frame.stats.get('max_steps', '?')} segments per ray (step "
                                     f"{frame.stats.get('step_voxels', 0.0):g} voxel); raise the step or Max Steps")
        for warning in frame.stats.get("warnings", ()):
            self.report({"WARNING"}, f"VolRay: {warning}")

    def _mesh_pass(self, depsgraph, view, projection, width, height):
        """The scene's meshes drawn on the GPU (``render.mesh_pass``), or None: none, or Meshes in Final Render off."""
        if not depsgraph.scene.volray.render_meshes:
            return None
        meshes = scene_meshes.collect_meshes(depsgraph)
        if not meshes:
            return None
        return mesh_pass.draw_meshes(meshes, view, projection, width, height, session.current().mesh_cache())

    def _render_to_max_error(self, depsgraph, view, projection, width, height, scene_depth=None):
        """Probes choose the march (``core.quality``), then the frame is drawn and certified on every pixel;
        ``(None, None)`` when cancelled."""
        from ..core.quality import certify_frame

        choice = choose_quality(depsgraph, view, projection, width, height)
        if self.test_break():
            return None, None
        self.update_progress(0.5)
        from ..render.params import STEP_VOXELS_MIN

        return certify_frame(lambda setting: draw_scene(depsgraph, view, projection, width, height, viewport=False,
                                                        setting=setting, scene_depth=scene_depth), choice,
                             min_step=STEP_VOXELS_MIN)

    def update_render_passes(self, scene=None, renderlayer=None):
        """Declare VolRay's passes so the compositor and multilayer EXR output see them."""
        self.register_pass(scene, renderlayer, "Combined", 4, "RGBA", "COLOR")
        if renderlayer.use_pass_z:
            self.register_pass(scene, renderlayer, "Depth", 1, "Z", "VALUE")
        self.register_pass(scene, renderlayer, SAMPLES_PASS, 1, "X", "VALUE")

    def _write_result(self, frame, width, height, view, projection, stamp_fields=None, mesh_z=None):
        self.add_pass(SAMPLES_PASS, 1, "X")
        result = self.begin_result(0, 0, width, height)
        layer = result.layers[0]
        # foreach_set copies the buffer at once; `rect = array` converts element by element (5 s at 512x512).
        layer.passes["Combined"].rect.foreach_set(np.ascontiguousarray(frame.color, dtype=np.float32).ravel())
        depth = camera_depth(frame.depth, view, projection)
        if mesh_z is not None:  # the nearer of the volume's first visible sample and the meshes
            depth = np.minimum(depth, mesh_z)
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
        state = session.current()
        state.last_render.passes.clear()
        if state.capture_passes:
            state.last_render.passes.update(color=frame.color, depth=depth, samples=frame.samples)

    def view_update(self, context, depsgraph):
        """What changed (data, TF, settings, camera ...): recorded, and the Rendered viewport refines anew."""
        scene_changes.record_updates(depsgraph)

    def view_draw(self, context, depsgraph):
        viewport.draw_rendered_view(self, context, depsgraph)


def _over_meshes(frame, meshes, projection) -> np.ndarray:
    """Composite the frame's volumes over the meshes' colour (their rays already end at the meshes); returns the
    meshes' Z pass for the depth (the final render reads back: only viewports must not)."""
    rgba, window_depth = mesh_pass.read_meshes(meshes)
    frame.color = frame.color + (1.0 - frame.color[..., 3:4]) * rgba
    frame.stats["meshes_seconds"] = meshes.seconds
    return mesh_pass.window_depth_to_z(window_depth, projection)


def _object_tf_hash(obj, loaded) -> str:
    """The TF hash an image records for an object: its own TF's, or for channels and a label map every
    channel's TF hash and the label rows, joined by '+' (the batch command's EXR lists them the same way)."""
    from . import scene_mixture

    if not scene_mixture.uses_mixture(obj.volray):
        return scene_volumes.object_tf(obj, loaded.volume, loaded.key).content_hash()
    mix = scene_mixture.resolve_mixture(loaded)
    parts = [c.tf.content_hash() for c in mix.channels]
    if mix.labels is not None:  # (array, rows, smooth): the rows' colours, opacities and visibility
        import hashlib

        parts.append("labels:" + hashlib.sha256(repr(mix.labels[1:]).encode()).hexdigest()[:16])
    return "+".join(parts)


def _stamp_fields(depsgraph, frame, view=None, projection=None) -> dict:
    """VolRay's metadata for the image files Blender writes (no timings, so files can be bit-identical); with the
    camera's matrices (row-major, 16 numbers written with repr: they read back exactly)."""
    from ..core.camera import matrix_text

    scene = depsgraph.scene
    modes, hashes = [], []
    for obj, matrix_world in scene_volumes.volray_objects(depsgraph):
        loaded = scene_volumes.load_object(obj, matrix_world)  # from the data cache: the draw just read it
        modes.append(obj.volray.mode)
        hashes.append(_object_tf_hash(obj, loaded))
    return {"VolRay Version": volray_version(), "VolRay Engine": "gpu", "VolRay Mode": ",".join(modes),
            "VolRay TF Hash": ",".join(hashes),
            "VolRay Step": f"{frame.stats.get('step_voxels', scene.volray.step_voxels):g} voxels",
            "VolRay Step World": repr(float(frame.stats.get("step_world", 0.0))),
            "VolRay Jitter": f"seed {jitter_seed(scene)}" if scene.volray.jitter else "off",
            "VolRay Early Termination": repr(float(frame.stats.get("early_termination",
                                                                   scene.volray.early_termination))),
            **({"VolRay Max Error": frame.stats["max_error_summary"]} if "max_error_summary" in frame.stats else {}),
            **({} if view is None else {"VolRay View Matrix": matrix_text(view),
                                        "VolRay Projection Matrix": matrix_text(projection)})}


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
