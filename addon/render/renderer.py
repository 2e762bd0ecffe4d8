"""The one renderer core: ray-casts VolRay volumes with the GLSL shaders for a camera.

Used by ``RenderEngine.render()`` (F12 and background batch) and by ``view_draw()`` (the
viewport), so both show the same integral. Needs a GPU context (``gpu``); no ``bpy``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from .params import MarchSettings, pack_params
from ..core.texture_formats import plan_storage, staging_float32

__all__ = ["GpuVolume", "GpuLut", "DrawItem", "FrameResult", "upload_volume", "upload_lut", "render_frame",
           "buffer_to_array"]


def _linear_clamped(texture) -> None:
    """Linear filtering, clamp to edge, where the API allows it (5.3); on 5.0 the shaders filter
    by hand (``VOLRAY_MANUAL_FILTER``) and the default sampler already clamps to edge."""
    if hasattr(texture, "filter_mode"):
        texture.filter_mode(True)
        texture.extend_mode("EXTEND")


def buffer_to_array(buffer, shape) -> np.ndarray:
    """numpy copy of a ``gpu.types.Buffer`` in its memory order.

    ``np.asarray`` of a multi-dimensional Buffer permutes values on bpy 5.0 (right on 5.3), so
    the buffer is flattened first, which is right on both.
    """
    buffer.dimensions = int(np.prod(shape))
    return np.asarray(buffer, dtype=np.float32).reshape(shape).copy()


@dataclass
class GpuVolume:
    """A volume uploaded as a 3D texture, with the map from stored texels to data units."""

    texture: object
    scale: float
    offset: float
    texture_format: str
    shape_zyx: tuple
    gpu_bytes: int


@dataclass
class GpuLut:
    texture: object
    domain: tuple
    size: int


def upload_volume(array: np.ndarray) -> GpuVolume:
    """Upload at the data's precision (R8 / R16 / R32F); the float32 staging copy dies here."""
    import gpu

    plan = plan_storage(array.dtype)
    nz, ny, nx = array.shape
    staging = staging_float32(array, plan)
    buffer = gpu.types.Buffer("FLOAT", staging.size, staging)
    del staging
    texture = gpu.types.GPUTexture((nx, ny, nz), format=plan.texture_format, data=buffer)
    del buffer
    _linear_clamped(texture)
    return GpuVolume(texture, plan.scale, plan.offset, plan.texture_format, array.shape,
                     array.size * plan.bytes_per_voxel)


def upload_lut(table: np.ndarray, domain) -> GpuLut:
    """1D RGBA32F table: rgb = colour, a = extinction per world unit (docs/CONVENTIONS.md)."""
    import gpu

    table = np.ascontiguousarray(table, dtype=np.float32)
    if table.ndim != 2 or table.shape[1] != 4 or table.shape[0] < 2:
        raise ValueError(f"LUT must have shape (N >= 2, 4), got {table.shape}")
    buffer = gpu.types.Buffer("FLOAT", table.size, table.ravel())
    texture = gpu.types.GPUTexture(table.shape[0], format="RGBA32F", data=buffer)
    _linear_clamped(texture)
    return GpuLut(texture, (float(domain[0]), float(domain[1])), table.shape[0])


def upload_preintegration(table) -> GpuLut:
    """2D RGBA32F texture of a ``PreintegrationTable``: x = front value, y = back value."""
    import gpu

    rgba = np.ascontiguousarray(table.as_rgba32())
    n = rgba.shape[0]
    texture = gpu.types.GPUTexture((n, n), format="RGBA32F", data=gpu.types.Buffer("FLOAT", rgba.size, rgba.ravel()))
    _linear_clamped(texture)
    return GpuLut(texture, (table.lo, table.hi), n)


GRADIENT_TABLE_SIZE = 256


def bake_gradient_table(tf, size: int = GRADIENT_TABLE_SIZE):
    """Factors of the TF's gradient-opacity function over [0, g_max] (g_max: its last point)."""
    points = np.asarray(tf.gradient_opacity_points, dtype=np.float64)
    g_max = max(float(points[-1, 0]), 1e-30)
    factors = tf.gradient_factor(np.linspace(0.0, g_max, size))
    return factors.astype(np.float32), g_max


def upload_gradient_table(factors: np.ndarray):
    import gpu

    data = np.ascontiguousarray(factors, dtype=np.float32)
    return gpu.types.GPUTexture(data.size, format="R32F", data=gpu.types.Buffer("FLOAT", data.size, data))


def upload_scene_depth(depth: np.ndarray):
    """R32F texture of a window-space depth buffer ``[H, W]`` in [0, 1] (1 = nothing drawn)."""
    import gpu

    height, width = depth.shape
    data = np.ascontiguousarray(depth, dtype=np.float32).ravel()
    texture = gpu.types.GPUTexture((width, height), format="R32F", data=gpu.types.Buffer("FLOAT", data.size, data))
    return texture


def with_scene_depth(items, depth_texture):
    """Copies of the draw items whose rays end at opaque geometry (the 'scene_depth' feature)."""
    return [replace(it, features=tuple(sorted(set(it.features) | {"scene_depth"})), scene_depth=depth_texture)
            for it in items]


def upload_occupancy(occupancy: np.ndarray):
    """3D R8 texture of macro-cell occupancy (0/1), read with texelFetch (no filtering)."""
    import gpu

    cz, cy, cx = occupancy.shape
    data = np.ascontiguousarray(occupancy, dtype=np.float32).ravel()
    texture = gpu.types.GPUTexture((cx, cy, cz), format="R8", data=gpu.types.Buffer("FLOAT", data.size, data))
    return texture


@dataclass
class DrawItem:
    """One volume to draw: its GPU resources and where its texture box sits in the world.

    ``preintegration`` is needed with the 'preintegrated' feature, ``occupancy`` (and
    ``macro_cell``, in voxels) with 'skipping'; ``isovalue`` (data units) in iso mode.
    """

    volume: GpuVolume
    lut: GpuLut
    texture_to_world: np.ndarray
    mode: str = "composite"
    features: tuple = ()
    preintegration: GpuLut = None
    occupancy: object = None
    macro_cell: int = 8
    isovalue: float = 0.0
    scene_depth: object = None  # R32F window-depth texture [0, 1]; rays end there
    occupied_bounds: tuple = ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))  # with skipping: box of visible cells
    gradient_table: object = None  # with gradient_opacity: R32F 1D factors over [0, gradient_max]
    gradient_max: float = 1.0
    volume_size: tuple = None  # voxels (x, y, z) of the whole volume; default: the texture's
    brick_map: tuple = ((1.0, 1.0, 1.0), (0.0, 0.0, 0.0))  # bricked: volume tex -> brick tex
    brick_box: tuple = ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))  # bricked: owned cells, volume tex coords
    sort_key: tuple = None  # front-to-back order; default: distance of the box centre
    upload: object = None  # bricks over the memory budget: called to upload just before drawing
    proxy_triangles: np.ndarray = None  # with proxy_start: faces around visible cells, texture coords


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


def draw_item(item: DrawItem, view, projection, width, height, march: MarchSettings, shader=None):
    """Ray-cast one item into fresh RGBA32F targets; returns (rgba, aux) read back, row 0 at the bottom.

    ``shader`` defaults to the item's variant; a benchmark may pass its own program that uses
    the same resources (tools/bench/pow_variant.py).
    """
    import gpu
    from gpu_extras.batch import batch_for_shader

    from ...gpu_shaders import get_shader

    shader = shader or get_shader(item.mode, item.features)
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
        batch.draw(shader)
        rgba = buffer_to_array(framebuffer.read_color(0, 0, width, height, 4, 0, "FLOAT"), (height, width, 4))
        aux_px = buffer_to_array(framebuffer.read_color(0, 0, width, height, 4, 1, "FLOAT"), (height, width, 4))
    return rgba, aux_px


def _proxy_pass(item: DrawItem, view, projection, width: int, height: int):
    """Rasterise the front faces around the visible cells: per pixel, the nearest one's world position."""
    import gpu
    from gpu_extras.batch import batch_for_shader

    from ...gpu_shaders import get_proxy_shader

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
            shader = get_proxy_shader()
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


def camera_distance(item: DrawItem, view) -> float:
    centre = np.asarray(item.texture_to_world, dtype=np.float64) @ np.array([0.5, 0.5, 0.5, 1.0])
    return float(-(np.asarray(view, dtype=np.float64) @ centre)[2])


def render_frame(items, view, projection, width: int, height: int, march: MarchSettings) -> FrameResult:
    """Ray-cast every item and composite them front to back (nearest box centre first).

    Volumes that do not overlap on screen, or overlap without interpenetrating, composite
    correctly; interpenetrating boxes are ordered by centre distance, not per sample.
    """
    from ...gpu_shaders import get_shader

    compile_start = time.perf_counter()
    for item in items:
        get_shader(item.mode, item.features)  # compiled once per variant; timed apart from drawing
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


#: Pre-integration table size: the table is N^2 RGBA32F (256: 1 MiB) and bilinear, so its
#: error is second order in the value spacing; see tests/blender/test_gpu_modes.py.
PREINTEGRATION_SIZE = 256
MACRO_CELL = 8


def preintegration_table(tf, voxel_size: float, step_world: float, size: int = PREINTEGRATION_SIZE):
    """The pre-integration table of a TF for one step, over the LUT's domain."""
    from ..core.preintegration import build_preintegration_table

    small = tf.bake(size=size, voxel_size=voxel_size)
    return build_preintegration_table(small.table[:, :3].astype(np.float64), small.table[:, 3].astype(np.float64),
                                      step_world, lo=small.domain[0], hi=small.domain[1])


def bake_tables(tf, voxel_size: float, step_world: float, features=(), preint_size: int = PREINTEGRATION_SIZE):
    """CPU tables a variant needs: the LUT always, the pre-integration table when asked for."""
    lut = tf.bake(voxel_size=voxel_size)
    table = preintegration_table(tf, voxel_size, step_world, preint_size) if "preintegrated" in features else None
    return lut, table


def camera_index_position(view, projection, texture_to_world, shape_zyx) -> np.ndarray:
    """Where rays come from, in the volume's voxel index space (for brick ordering).

    Orthographic rays are parallel: their 'eye' is far behind the camera along its axis.
    """
    from ..core.volume import texture_to_index_matrix

    camera_to_world = np.linalg.inv(np.asarray(view, np.float64))
    eye = camera_to_world[:3, 3]
    if abs(np.asarray(projection, np.float64)[3, 3] - 1.0) < 1e-12:  # orthographic
        eye = eye + camera_to_world[:3, 2] * 1e9
    world_to_index = texture_to_index_matrix(shape_zyx) @ np.linalg.inv(np.asarray(texture_to_world, np.float64))
    return (world_to_index @ np.append(eye, 1.0))[:3]


class Uncached:
    """Builds every resource anew (tests, benchmarks). Scene drawing passes the ``gpu_cache``
    module instead, which has the same three functions and keeps what it built."""

    @staticmethod
    def cached(_kind, _key, factory):
        return factory()

    @staticmethod
    def gpu_volume(_key, array):
        return upload_volume(array)

    @staticmethod
    def gpu_lut(_key, bake):
        lut = bake()
        return upload_lut(lut.table, lut.domain)


@dataclass(frozen=True)
class Limits:
    """What one volume may use on the GPU: the largest texture edge and the bytes resident at once.
    ``stream`` forces bricks to be uploaded one at a time even within the budget (tests)."""

    max_texture_size: int = 1 << 30
    budget_bytes: int | None = None
    stream: bool = False


def prepare_items(array, texture_to_world, tf, *, step_world: float, voxel_size: float, mode="composite",
                  features=(), isovalue=0.0, data_key=None, view=None, projection=None, limits: Limits = Limits(),
                  resources=Uncached, warnings=None, name="volume") -> list:
    """Draw items for one volume: its tables for the variant, then its voxels as one texture,
    as bricks (composite) or downsampled (other modes, with a warning appended to ``warnings``).

    ``resources`` builds (and, for scene drawing, caches by ``data_key`` and TF content) every
    part; the same code serves F12, the viewport, tests and benchmarks.
    """
    from ..core.skipping import build_macro_grid, occupancy, occupied_bounds, proxy_faces

    features = tuple(features)
    # Anything with bake() is a TF here (benchmarks bake tables of their own); only cached drawing
    # needs the content hash, so a TF without one is keyed by identity.
    tf_key = (tf.content_hash() if hasattr(tf, "content_hash") else id(tf), voxel_size)
    lut = resources.cached("lut", tf_key, lambda: tf.bake(voxel_size=voxel_size))
    item = DrawItem(None, resources.gpu_lut(tf_key, lambda: lut), np.asarray(texture_to_world, np.float64), mode,
                    features, isovalue=isovalue, macro_cell=MACRO_CELL, volume_size=array.shape[::-1])
    if "preintegrated" in features:
        size = PREINTEGRATION_SIZE
        item.preintegration = resources.cached(
            "preintegration", (tf_key, step_world, size),
            lambda: upload_preintegration(preintegration_table(tf, voxel_size, step_world, size)))
    if "gradient_opacity" in features:
        factors, item.gradient_max = resources.cached("gradient_table", tf_key, lambda: bake_gradient_table(tf))
        item.gradient_table = resources.cached("gradient_gpu", tf_key, lambda: upload_gradient_table(factors))
    if "skipping" in features:
        cell = MACRO_CELL
        grid = resources.cached("macro_grid", (data_key, cell), lambda: build_macro_grid(array, cell))
        occ = resources.cached("occupancy", (data_key, tf_key, cell), lambda: occupancy(grid, lut.table[:, 3],
                                                                                       lut.domain))
        item.occupancy = resources.cached("occupancy_gpu", (data_key, tf_key, cell), lambda: upload_occupancy(occ))
        item.occupied_bounds = occupied_bounds(occ, cell, array.shape)
        if "proxy_start" in features:
            item.proxy_triangles = resources.cached("proxy_faces", (data_key, tf_key, cell),
                                                    lambda: proxy_faces(occ, cell, array.shape))
    return _place_volume(array, item, data_key, step_world / voxel_size, view, projection, limits, resources,
                         warnings, name)


def _place_volume(array, item, data_key, step_voxels, view, projection, limits: Limits, resources, warnings,
                  name) -> list:
    """Put the voxels on the GPU as one texture, as bricks (composite), or downsampled (other modes)."""
    from ..core.bricking import brick_order_keys, brick_overlap, downsample_factor, downsample_mean, plan_bricks
    from ..core.texture_formats import plan_storage

    limit, budget = limits.max_texture_size, limits.budget_bytes
    nbytes = array.size * plan_storage(array.dtype).bytes_per_voxel
    fits_budget = budget is None or nbytes <= budget
    if max(array.shape) <= limit and fits_budget:
        item.volume = resources.gpu_volume(data_key, array)
        return [item]
    if item.mode != "composite":
        f = downsample_factor(array.shape, plan_storage(np.float32).bytes_per_voxel, limit, budget)
        if warnings is not None:
            budget_text = "no" if budget is None else f"{budget / (1 << 20):g} MiB"
            warnings.append(f"{name}: {array.shape[::-1]} voxels exceed the texture limit ({limit}) or the GPU "
                            f"budget ({budget_text}); {item.mode} mode draws it downsampled by {f} (composite mode "
                            f"draws it at full resolution in bricks)")
        small = resources.cached("downsampled", (data_key, f), lambda: downsample_mean(array, f))
        item.volume = resources.gpu_volume((data_key, "downsampled", f), small)
        return [item]
    overlap = brick_overlap(step_voxels)
    resident = fits_budget and not limits.stream
    bricks = plan_bricks(array.shape, plan_storage(array.dtype).bytes_per_voxel, limit,
                         None if fits_budget else budget, overlap)
    view = np.eye(4) if view is None else view
    projection = np.eye(4) if projection is None else projection
    keys = brick_order_keys(bricks, camera_index_position(view, projection, item.texture_to_world, array.shape))
    distance = camera_distance(item, view)
    items = []
    for n, (brick, key) in enumerate(zip(bricks, keys)):
        part = replace(item, features=tuple(sorted(set(item.features) | {"bricked"})),
                       brick_map=brick.texture_map(array.shape), brick_box=brick.owned_texture_box(array.shape),
                       sort_key=(distance, key))
        block = array[brick.slices()]
        if resident:
            part.volume = resources.gpu_volume((data_key, "brick", limit, overlap, n), np.ascontiguousarray(block))
        else:  # over the budget: uploaded just before it is drawn, dropped after
            part.volume, part.upload = None, (lambda b=block: upload_volume(np.ascontiguousarray(b)))
        items.append(part)
    return items


def make_draw_item(array, texture_to_world, tf, *, step_world: float, voxel_size: float, mode="composite",
                   features=(), isovalue=0.0):
    """One uncached draw item with the volume in a single texture (tests and benchmarks)."""
    (item,) = prepare_items(array, texture_to_world, tf, step_world=step_world, voxel_size=voxel_size, mode=mode,
                            features=features, isovalue=isovalue)
    return item


def make_bricked_items(array, texture_to_world, tf, view, projection, *, step_world: float, voxel_size: float,
                       features=(), max_texture_size: int, brick_budget_bytes=None, lazy=False):
    """Uncached composite items for a volume split into bricks (addon/bricking.py); with ``lazy``
    each brick is uploaded just before it is drawn and dropped after."""
    return prepare_items(array, texture_to_world, tf, step_world=step_world, voxel_size=voxel_size,
                         features=features, view=view, projection=projection,
                         limits=Limits(max_texture_size, brick_budget_bytes, stream=lazy))
