"""Viewport drawing: Rendered mode through the engine's ``view_draw``, and an overlay that shows
VolRay volumes in Solid and Material Preview modes over the scene, hidden behind opaque meshes
(rays end at the depth of VolRay's own mesh pass, drawn on the GPU). Both use the same draw items and march
as F12, stay on the GPU (the frame's texture is drawn as it is: no read-back, no upload), and refine
progressively (``core.progressive``): a coarse level right after a change, within the frame-time budget, then
finer ones until the image equals the final render's. The overlay's draw handler is added and removed through
the session.
"""

from __future__ import annotations

import time

import bpy
import numpy as np

from ..core.camera import as_matrix
from ..render import mesh_pass, raycast
from . import scene_meshes, scene_volumes, session
from .scene_draw import draw_scene_gpu


def viewport_matrices(context):
    rv3d = context.region_data
    return as_matrix(rv3d.view_matrix), as_matrix(rv3d.window_matrix)


def _draw_frame_texture(engine, scene, texture):
    """Draw a frame's GPU texture over the whole region (stretched from a coarse level's size), premultiplied,
    through the engine's display transform where there is one. Nothing is read back."""
    import gpu
    from gpu_extras.presets import draw_texture_2d
    from mathutils import Matrix

    gpu.state.blend_set("ALPHA_PREMULT")
    gpu.state.depth_test_set("NONE")
    if engine is not None:
        engine.bind_display_space_shader(scene)
    with gpu.matrix.push_pop(), gpu.matrix.push_pop_projection():
        gpu.matrix.load_matrix(Matrix.Identity(4))  # normalised device coordinates, in any draw callback
        gpu.matrix.load_projection_matrix(Matrix.Identity(4))
        draw_texture_2d(texture, (-1.0, -1.0), 2.0, 2.0)
    if engine is not None:
        engine.unbind_display_space_shader()
    gpu.state.blend_set("NONE")


#: Coarse levels draw a volume with more voxels than this from its cached pyramid level (issue 20): 2^23 voxels,
#: a 4096 x 4096 x 2048 volume's 16x level; the full level always draws the data itself.
PREVIEW_TEXELS = 1 << 23


def view_signature(view, projection, width: int, height: int, scene) -> tuple:
    """What the image depends on apart from content-keyed resources: refinement restarts when it changes."""
    return (np.asarray(view, np.float64).tobytes(), np.asarray(projection, np.float64).tobytes(), int(width),
            int(height), session.current().changes.revision, scene.frame_current)


def render_view(depsgraph, view, projection, width: int, height: int, key, with_meshes: bool, clock=time.perf_counter,
                draw_meshes: bool = False):
    """One viewport redraw, on the GPU: the refinement level for this view, the mesh pass's depth where the rays
    end (``with_meshes``: the overlay, over Blender's own meshes), the volumes, and with ``draw_meshes`` (Rendered
    mode, as F12 with Meshes in Final Render) the volumes over the meshes' colour. Returns ``(GPUFrame, level,
    more)``; ``more``: a finer level follows."""
    scene = depsgraph.scene
    state = session.current()
    refinement = state.refinement(key)
    level = refinement.level_for(view_signature(view, projection, width, height, scene),
                                 float(scene.volray.frame_budget), clock())
    w, h = level.size(width, height)
    targets = None
    if with_meshes or draw_meshes:
        meshes = scene_meshes.collect_meshes(depsgraph)
        if meshes:
            targets = mesh_pass.draw_meshes(meshes, view, projection, w, h, state.mesh_cache())
    frame = draw_scene_gpu(depsgraph, view, projection, w, h, scene_depth=targets.depth if targets else None,
                           step_scale=level.step_scale, preview_texels=None if level.final else PREVIEW_TEXELS)
    if draw_meshes and targets is not None:
        frame.color = raycast.over_on_gpu(frame.color, targets.color, w, h, state.frame_cache())
    return frame, level, refinement.advance()


def draw_rendered_view(engine, context, depsgraph):
    """``RenderEngine.view_draw``: the whole region, refined progressively, the engine's display transform."""
    region = context.region
    view, projection = viewport_matrices(context)
    try:
        frame, _level, more = render_view(depsgraph, view, projection, region.width, region.height,
                                          ("rendered", region.as_pointer()), with_meshes=False,
                                          draw_meshes=depsgraph.scene.volray.render_meshes)
    except scene_volumes.SceneVolumeError as exc:
        engine.report({"WARNING"}, f"VolRay: {exc}")
        return
    _draw_frame_texture(engine, depsgraph.scene, frame.color)
    if more:
        engine.tag_redraw()


def overlay_wanted(space) -> bool:
    """The overlay draws in Solid and Material Preview; Rendered mode is the engine's job."""
    return space is not None and space.type == "VIEW_3D" and space.shading.type in {"SOLID", "MATERIAL"}


def _draw_overlay():
    context = bpy.context
    if not overlay_wanted(context.space_data) or context.region_data is None:
        return
    depsgraph = context.evaluated_depsgraph_get()
    if not any(True for _ in scene_volumes.volray_objects(depsgraph)):
        return
    region = context.region
    view, projection = viewport_matrices(context)
    try:
        frame, _level, more = render_view(depsgraph, view, projection, region.width, region.height,
                                          ("overlay", region.as_pointer()), with_meshes=True)
    except scene_volumes.SceneVolumeError:
        return  # the object panel shows the message; a draw callback must not raise every redraw
    _draw_frame_texture(None, depsgraph.scene, frame.color)
    if more:
        region.tag_redraw()


def register():
    session.current().handlers.add_draw(bpy.types.SpaceView3D, _draw_overlay, (), "WINDOW", "POST_VIEW")


def unregister():
    session.current().handlers.remove_draw(_draw_overlay)
