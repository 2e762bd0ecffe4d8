"""Viewport drawing in Rendered mode: the same ``draw_scene`` as F12, shown through Blender's
display transform (the ray caster writes linear, premultiplied RGBA)."""

from __future__ import annotations

import numpy as np

from . import scene_volumes


def _matrix(m) -> np.ndarray:
    return np.array([list(row) for row in m], dtype=np.float64)


def viewport_matrices(context):
    rv3d = context.region_data
    return _matrix(rv3d.view_matrix), _matrix(rv3d.window_matrix)


def draw_rendered_view(engine, context, depsgraph):
    import gpu
    from gpu_extras.presets import draw_texture_2d

    from .engine import draw_scene

    region = context.region
    width, height = region.width, region.height
    view, projection = viewport_matrices(context)
    try:
        frame = draw_scene(depsgraph, view, projection, width, height, viewport=True)
    except scene_volumes.SceneVolumeError as exc:
        engine.report({"WARNING"}, f"VolRay: {exc}")
        return
    pixels = np.ascontiguousarray(frame.color, dtype=np.float32).ravel()
    texture = gpu.types.GPUTexture((width, height), format="RGBA16F",
                                   data=gpu.types.Buffer("FLOAT", pixels.size, pixels))
    gpu.state.blend_set("ALPHA_PREMULT")
    engine.bind_display_space_shader(depsgraph.scene)
    draw_texture_2d(texture, (0, 0), width, height)
    engine.unbind_display_space_shader()
    gpu.state.blend_set("NONE")
