"""The one ray caster: draws VolRay draw items with the GLSL shaders for a camera and reads the passes back.

Used by ``RenderEngine.render()`` (F12 and background batch) and by ``view_draw()`` (the
viewport), so both show the same integral. Needs a GPU context (``gpu``); no ``bpy``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from .draw_items import DrawItem, camera_distance
from .params import MarchSettings, pack_params
from .textures import buffer_to_array

__all__ = ["FrameResult", "draw_item", "render_frame"]


@dataclass
class FrameResult:
    """Read-back passes, row 0 at the bottom: premultiplied RGBA, depth (-1: no hit), samples."""

    color: np.ndarray
    depth: np.ndarray
    samples: np.ndarray
    truncated_rays: int
    seconds: float
    stats: dict = field(default_factory=dict)

    @property
    def total_samples(self) -> int:
        return int(self.samples.sum())


_FULLSCREEN_TRIANGLE = ((-1.0, -1.0), (3.0, -1.0), (-1.0, 3.0))


def _check_resources(item: DrawItem) -> None:
    """Each feature's resource must be on the item: a missing one would sample an unbound texture."""
    if "preintegrated" in item.features and item.preintegration is None:
        raise ValueError("the 'preintegrated' feature needs a pre-integration table on the draw item")
    if "skipping" in item.features and item.occupancy is None:
        raise ValueError("the 'skipping' feature needs an occupancy grid on the draw item")
    if "gradient_opacity" in item.features and item.gradient_table is None:
        raise ValueError("the 'gradient_opacity' feature needs a gradient table on the draw item")
    if "scene_depth" in item.features and item.scene_depth is None:
        raise ValueError("the 'scene_depth' feature needs a depth texture on the draw item")
    if item.preintegration is not None and tuple(item.preintegration.domain) != tuple(item.lut.domain):
        raise ValueError("the pre-integration table must span the LUT's domain")


def _bind_samplers(shader, item: DrawItem, proxy) -> None:
    shader.uniform_sampler("volume_tx", item.volume.texture)
    shader.uniform_sampler("lut_tx", item.lut.texture)
    if item.preintegration is not None and "preintegrated" in item.features:
        shader.uniform_sampler("preint_tx", item.preintegration.texture)
    if item.occupancy is not None and "skipping" in item.features:
        shader.uniform_sampler("occupancy_tx", item.occupancy)
    if "scene_depth" in item.features:
        shader.uniform_sampler("scene_depth_tx", item.scene_depth)
    if "gradient_opacity" in item.features:
        shader.uniform_sampler("gradient_tx", item.gradient_table)
    if proxy is not None:
        shader.uniform_sampler("proxy_tx", proxy)


def draw_item(item: DrawItem, view, projection, width, height, march: MarchSettings, shader=None):
    """Ray-cast one item into fresh RGBA32F targets; returns (rgba, aux) read back, row 0 at the bottom.

    ``shader`` defaults to the item's variant; a benchmark may pass its own program that uses
    the same resources (tools/bench/pow_variant.py).
    """
    import gpu
    from gpu_extras.batch import batch_for_shader

    from ... import gpu_shaders

    shader = shader or gpu_shaders.get_shader(item.mode, item.features)
    _check_resources(item)
    march = replace(march, isovalue=item.isovalue)
    params = pack_params(view, projection, width, height, item.texture_to_world,
                         (item.volume.scale, item.volume.offset), item.lut.domain, item.lut.size, march,
                         macro_cell=(item.macro_cell,) * 3,
                         preint_size=item.preintegration.size if item.preintegration else 0,
                         occupied_bounds=item.occupied_bounds, gradient_max=item.gradient_max,
                         volume_size=item.volume_size or item.volume.shape_zyx[::-1],
                         brick_map=item.brick_map, brick_box=item.brick_box)
    ubo = gpu.types.GPUUniformBuf(bytes(params))
    proxy = _proxy_pass(item, view, projection, width, height) if "proxy_start" in item.features else None
    color = gpu.types.GPUTexture((width, height), format="RGBA32F")
    aux = gpu.types.GPUTexture((width, height), format="RGBA32F")
    framebuffer = gpu.types.GPUFrameBuffer(color_slots=(color, aux))
    batch = batch_for_shader(shader, "TRIS", {"pos": _FULLSCREEN_TRIANGLE})
    with framebuffer.bind():
        framebuffer.clear(color=(0.0, 0.0, 0.0, 0.0))
        gpu.state.viewport_set(0, 0, width, height)
        gpu.state.blend_set("NONE")
        gpu.state.depth_test_set("NONE")
        shader.bind()
        shader.uniform_block("params", ubo)
        _bind_samplers(shader, item, proxy)
        batch.draw(shader)
        rgba = buffer_to_array(framebuffer.read_color(0, 0, width, height, 4, 0, "FLOAT"), (height, width, 4))
        aux_px = buffer_to_array(framebuffer.read_color(0, 0, width, height, 4, 1, "FLOAT"), (height, width, 4))
    return rgba, aux_px


def _proxy_pass(item: DrawItem, view, projection, width: int, height: int):
    """Rasterise the front faces around the visible cells: per pixel, the nearest one's world position."""
    import gpu
    from gpu_extras.batch import batch_for_shader

    from ... import gpu_shaders

    hit = gpu.types.GPUTexture((width, height), format="RGBA32F")
    depth = gpu.types.GPUTexture((width, height), format="DEPTH_COMPONENT32F")
    framebuffer = gpu.types.GPUFrameBuffer(color_slots=(hit,), depth_slot=depth)
    triangles = np.asarray(item.proxy_triangles, dtype=np.float64).reshape(-1, 3)
    with framebuffer.bind():
        framebuffer.clear(color=(0.0, 0.0, 0.0, 0.0), depth=1.0)
        if len(triangles):
            t2w = np.asarray(item.texture_to_world, dtype=np.float64)
            world = (triangles @ t2w[:3, :3].T + t2w[:3, 3]).astype(np.float32)
            # Mirroring transforms flip the winding; cull the faces that point away from the camera.
            front = "BACK" if np.linalg.det(t2w[:3, :3]) > 0 else "FRONT"
            shader = gpu_shaders.get_proxy_shader()
            batch = batch_for_shader(shader, "TRIS", {"pos": world.tolist()})
            gpu.state.viewport_set(0, 0, width, height)
            gpu.state.depth_test_set("LESS")
            gpu.state.depth_mask_set(True)
            gpu.state.face_culling_set(front)
            shader.bind()
            shader.uniform_float("view_projection", _gpu_matrix(np.asarray(projection) @ np.asarray(view)))
            batch.draw(shader)
            gpu.state.face_culling_set("NONE")
            gpu.state.depth_test_set("NONE")
            gpu.state.depth_mask_set(False)
    return hit


def _gpu_matrix(m: np.ndarray):
    from mathutils import Matrix

    return Matrix(np.asarray(m, dtype=np.float64).tolist())


def render_frame(items, view, projection, width: int, height: int, march: MarchSettings) -> FrameResult:
    """Ray-cast every item and composite them front to back (nearest box centre first).

    Volumes that do not overlap on screen, or overlap without interpenetrating, composite
    correctly; interpenetrating boxes are ordered by centre distance, not per sample.
    """
    from ... import gpu_shaders

    compile_start = time.perf_counter()
    for item in items:
        gpu_shaders.get_shader(item.mode, item.features)  # compiled once per variant; timed apart from drawing
    compile_seconds = time.perf_counter() - compile_start
    start = time.perf_counter()
    color = np.zeros((height, width, 4), dtype=np.float32)
    depth = np.full((height, width), -1.0, dtype=np.float32)
    samples = np.zeros((height, width), dtype=np.float32)
    truncated = 0
    for item in sorted(items, key=lambda it: it.sort_key or (camera_distance(it, view), 0)):
        lazy = item.volume is None and item.upload is not None
        if lazy:  # over the GPU memory budget: one brick resident at a time
            item = replace(item, volume=item.upload())
        rgba, aux = draw_item(item, view, projection, width, height, march)
        if lazy:
            item.volume = None
        color += (1.0 - color[..., 3:4]) * rgba
        hit = (aux[..., 0] >= 0.0) & (depth < 0.0)
        depth[hit] = aux[..., 0][hit]
        samples += aux[..., 1]
        truncated += int(np.count_nonzero(aux[..., 2] > 0.5))
    seconds = time.perf_counter() - start
    return FrameResult(color, depth, samples, truncated, seconds, {"compile_seconds": compile_seconds})
