"""Viewport drawing: Rendered mode through the engine's ``view_draw``, and an overlay that shows
VolRay volumes in Solid and Material Preview modes over the scene, hidden behind opaque
geometry (rays end at the viewport's depth buffer). Both use the same ``scene_draw`` as F12;
the ray caster writes linear premultiplied RGBA and Blender's display transform is applied.
The overlay's draw handler is added and removed through the session.
"""

from __future__ import annotations

import bpy
import numpy as np

from ..core.camera import as_matrix
from ..render import textures
from . import scene_volumes, session
from .scene_draw import draw_scene, draw_scene_items


def viewport_matrices(context):
    rv3d = context.region_data
    return as_matrix(rv3d.view_matrix), as_matrix(rv3d.window_matrix)


def _draw_linear_image(engine, scene, color: np.ndarray):
    import gpu
    from gpu_extras.presets import draw_texture_2d

    height, width = color.shape[:2]
    pixels = np.ascontiguousarray(color, dtype=np.float32).ravel()
    texture = gpu.types.GPUTexture((width, height), format="RGBA16F",
                                   data=gpu.types.Buffer("FLOAT", pixels.size, pixels))
    gpu.state.blend_set("ALPHA_PREMULT")
    if engine is not None:
        engine.bind_display_space_shader(scene)
    draw_texture_2d(texture, (0, 0), width, height)
    if engine is not None:
        engine.unbind_display_space_shader()
    gpu.state.blend_set("NONE")


def draw_rendered_view(engine, context, depsgraph):
    """``RenderEngine.view_draw``: the whole region, the engine's display transform."""
    region = context.region
    view, projection = viewport_matrices(context)
    try:
        frame = draw_scene(depsgraph, view, projection, region.width, region.height, viewport=True)
    except scene_volumes.SceneVolumeError as exc:
        engine.report({"WARNING"}, f"VolRay: {exc}")
        return
    _draw_linear_image(engine, depsgraph.scene, frame.color)


def overlay_wanted(space) -> bool:
    """The overlay draws in Solid and Material Preview; Rendered mode is the engine's job."""
    return space is not None and space.type == "VIEW_3D" and space.shading.type in {"SOLID", "MATERIAL"}


def read_viewport_depth(width: int, height: int) -> np.ndarray:
    """The bound viewport framebuffer's depth, [H, W] in [0, 1], row 0 at the bottom."""
    import gpu

    framebuffer = gpu.state.active_framebuffer_get()
    return textures.buffer_to_array(framebuffer.read_depth(0, 0, width, height), (height, width))


def _draw_overlay():
    context = bpy.context
    if not overlay_wanted(context.space_data) or context.region_data is None:
        return
    depsgraph = context.evaluated_depsgraph_get()
    if not any(True for _ in scene_volumes.volray_objects(depsgraph)):
        return
    region = context.region
    width, height = region.width, region.height
    view, projection = viewport_matrices(context)
    depth = textures.upload_scene_depth(read_viewport_depth(width, height))
    try:
        frame = draw_scene_items(depsgraph, view, projection, width, height, viewport=True, scene_depth=depth)
    except scene_volumes.SceneVolumeError:
        return  # the object panel shows the message; a draw callback must not raise every redraw
    _draw_linear_image(None, depsgraph.scene, frame.color)


def register():
    session.current().handlers.add_draw(bpy.types.SpaceView3D, _draw_overlay, (), "WINDOW", "POST_VIEW")


def unregister():
    session.current().handlers.remove_draw(_draw_overlay)
