"""The one ray caster: draws VolRay draw items with the GLSL shaders for a camera and reads the passes back.

Used by ``RenderEngine.render()`` (F12 and background batch) and by ``view_draw()`` (the
viewport), so both show the same integral. Needs a GPU context (``gpu``); no ``bpy``.

A frame costs what its samples cost, and little besides:

* a ``FrameCache`` keeps what does not change from one frame to the next: the render targets and the
  read-back buffer of each image size, each draw's uniform block (packed and uploaded again only when
  one of its inputs changes) and geometry, the full-screen batch of each program;
* rays are cast only where the volume's box can be hit: the fragment stage runs over the convex polygon
  of the box's projected corners (``coverage_triangles``, with a margin), and the pixels around it get the
  miss output by a clear; a full-screen draw (camera near or inside the box) writes every pixel itself,
  so it needs no clear;
* the passes are read back once per draw, and a single volume's are the frame's as they are (no
  compositing into a copy).

The scene's draws pass the session's cache; without one, a call builds everything anew and keeps
nothing. The pixels are the same either way (``tests/render/test_frame_cost.py``).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass, field, replace

import numpy as np

from .draw_items import DrawItem, camera_distance
from .mixture import bind_mixture_samplers, mixture_params
from .params import MarchSettings, pack_params
from .readback import read_color
from .textures import buffer_to_array

__all__ = ["FrameCache", "FrameResult", "draw_item", "render_frame"]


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
    bind_mixture_samplers(shader, item)


#: Pixels of margin around a volume's projected box in its coverage polygon: far more than the float32
#: slab test of the shader and the rasteriser's sub-pixel rounding can disagree by.
COVERAGE_MARGIN_PX = 2.0
_SQUARE = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


def _march_box(item: DrawItem):
    """Texture-space box outside which the item's shader marches nothing (the miss output: colour 0,
    aux (-1, 0, 0, 0)): the volume's box, cut to the brick's owned cells, the visible cells and a crop box that
    keeps its inside."""
    lo, hi = np.zeros(3), np.ones(3)
    boxes = [item.brick_box] if "bricked" in item.features else []
    boxes += [item.occupied_bounds] if "skipping" in item.features else []
    crops = item.clipping is not None and item.clipping.box is not None and not item.clipping.cuts_hole
    boxes += [_crop_bounds(item)] if crops else []
    for a, b in boxes:
        # The shader's slab test (ray_aabb) orders each axis' planes itself: a box given as (hi, lo) is the
        # same box to it (the empty occupancy's ((1, 1, 1), (0, 0, 0)) is the whole texture box).
        a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
        lo, hi = np.maximum(lo, np.minimum(a, b)), np.minimum(hi, np.maximum(a, b))
    return lo, hi


def _crop_bounds(item: DrawItem):
    """Texture-space bounds of the item's crop box (its corners' extent): no ray reaches a kept voxel outside."""
    box_to_world = np.asarray(item.clipping.box, np.float64)
    corners = np.array([[x, y, z, 1.0] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
    tex = corners @ (np.linalg.inv(np.asarray(item.texture_to_world, np.float64)) @ box_to_world).T
    return tex[:, :3].min(axis=0), tex[:, :3].max(axis=0)


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """Vertices of the convex hull of 2D points, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(set(map(tuple, np.asarray(points, dtype=np.float64).tolist())))
    if len(pts) < 3:
        return np.asarray(pts, dtype=np.float64).reshape(-1, 2)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.asarray(lower[:-1] + upper[:-1], dtype=np.float64)


def _clip_to_rect(polygon: np.ndarray, lo, hi) -> np.ndarray:
    """A convex polygon cut to an axis-aligned rectangle (Sutherland-Hodgman)."""
    poly = [tuple(p) for p in polygon]
    for axis in (0, 1):
        for bound, inside in ((lo[axis], lambda v, b: v >= b), (hi[axis], lambda v, b: v <= b)):
            out = []
            for k, cur in enumerate(poly):
                prev = poly[k - 1]
                cur_in, prev_in = inside(cur[axis], bound), inside(prev[axis], bound)
                if cur_in != prev_in:
                    w = (bound - prev[axis]) / (cur[axis] - prev[axis])
                    out.append(tuple(prev[i] + w * (cur[i] - prev[i]) for i in (0, 1)))
                if cur_in:
                    out.append(cur)
            poly = out
            if not poly:
                return np.zeros((0, 2))
    return np.asarray(poly, dtype=np.float64)


def coverage_triangles(item: DrawItem, view, projection, width: int, height: int):
    """NDC triangles (``[3 n, 2]``) covering every pixel whose ray can reach the item's march box, with
    ``COVERAGE_MARGIN_PX`` to spare, or None: draw the whole screen (the box crosses the eye plane).

    Pixels outside get the miss output by a clear instead of a shader invocation, so the image is the
    same and a volume that fills a quarter of the frame costs a quarter of the frame's ray setups.
    A box seen from in front of the eye projects to the convex hull of its corners' images.
    """
    lo, hi = _march_box(item)
    if np.any(hi <= lo):
        return np.zeros((0, 2), dtype=np.float32)
    corners = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    to_clip = np.asarray(projection, np.float64) @ np.asarray(view, np.float64) @ np.asarray(item.texture_to_world,
                                                                                           np.float64)
    clip = corners @ to_clip.T
    w = clip[:, 3]
    if not np.all(np.isfinite(clip)):
        return None
    if np.all(w <= 0.0):  # wholly behind the eye, where no ray goes (rays leave the near plane forwards)
        return np.zeros((0, 2), dtype=np.float32)
    if np.any(w <= 1e-9 * np.abs(clip[:, :3]).max(initial=1.0)):  # across the eye plane
        return None
    size = np.array([width, height], dtype=np.float64)
    pixels = (clip[:, :2] / w[:, None] + 1.0) * 0.5 * size
    grown = (pixels[:, None, :] + COVERAGE_MARGIN_PX * _SQUARE[None]).reshape(-1, 2)  # Minkowski sum, a square
    hull = _clip_to_rect(_convex_hull(grown), (-1.0, -1.0), size + 1.0)
    if len(hull) < 3:
        return np.zeros((0, 2), dtype=np.float32)
    fan = np.stack([np.repeat(hull[:1], len(hull) - 2, axis=0), hull[1:-1], hull[2:]], axis=1).reshape(-1, 2)
    return (fan / size * 2.0 - 1.0).astype(np.float32)


class FrameCache:
    """GPU objects that outlive a frame while nothing about them changes (no bpy; the session owns one).

    * render targets (RGBA32F colour and aux; the proxy pass's hit and depth) and the read-back buffer per
      image size, the ``max_sizes`` most recent sizes;
    * per draw slot (an item's place in the frame's front-to-back order), the uniform block and the
      key it was packed from: an unchanged draw re-uses it, a changed one is packed and updated in place;
    * the full-screen batch per program, and the proxy pass's batch per item geometry.

    ``created`` counts what was built or uploaded, by kind, so tests can prove that an unchanged frame
    re-uses everything. Textures and buffers are shared between Blender's GPU contexts; framebuffers are
    not, so they are made per draw (a few microseconds) around the cached textures.
    """

    def __init__(self, max_sizes: int = 4):
        self.max_sizes = max_sizes
        self.created = {"targets": 0, "clears": 0, "proxy_targets": 0, "uniform_buffers": 0, "uniform_updates": 0,
                        "params_packed": 0, "batches": 0, "coverage_batches": 0, "proxy_batches": 0,
                        "read_buffers": 0, "accumulation": 0}
        self._targets: OrderedDict = OrderedDict()
        self._proxy_targets: OrderedDict = OrderedDict()
        self._read_buffers: OrderedDict = OrderedDict()
        self._accumulation: OrderedDict = OrderedDict()
        self._uniforms: list = []  # per slot: (uniform buffer, key)
        self._coverage: list = []  # per slot: (key, shader, batch, partial)
        self._batches: dict = {}  # id(shader) -> (shader, batch)
        self._proxy_batches: OrderedDict = OrderedDict()  # key -> (triangles, batch)

    def _sized(self, store: OrderedDict, kind: str, width: int, height: int, make):
        key = (int(width), int(height))
        entry = store.get(key)
        if entry is None:
            entry = make(key)
            store[key] = entry
            self.created[kind] += 1
            while len(store) > self.max_sizes:
                store.popitem(last=False)
        else:
            store.move_to_end(key)
        return entry

    def targets(self, width: int, height: int) -> _Targets:
        """The RGBA32F colour and aux textures of one image size."""
        import gpu

        return self._sized(self._targets, "targets", width, height, lambda size: _Targets(
            gpu.types.GPUTexture(size, format="RGBA32F"), gpu.types.GPUTexture(size, format="RGBA32F")))

    def accumulation(self, width: int, height: int, layer: int = 0):
        """An RGBA32F texture frames are composited on, on the GPU: layer 0 for several volumes
        (``render_frame_gpu``), layer 1 for volumes over meshes (``over_on_gpu``)."""
        import gpu

        return self._sized(self._accumulation, "accumulation", width, height, lambda size: (
            gpu.types.GPUTexture(size, format="RGBA32F"), gpu.types.GPUTexture(size, format="RGBA32F")))[layer]

    def read_buffer(self, width: int, height: int):
        """``(buffer, view)``: a ``gpu.types.Buffer`` that read-backs of one size fill, and a numpy view of it
        (``[height, width, 4]`` float32). Each read is copied out of it, so no array the caller keeps holds
        Blender memory (a Buffer still alive when Blender exits is reported as a leak)."""
        import gpu

        def make(size):
            buffer = gpu.types.Buffer("FLOAT", size[0] * size[1] * 4)
            return buffer, buffer_to_array(buffer, (size[1], size[0], 4), copy=False)

        return self._sized(self._read_buffers, "read_buffers", width, height, make)

    def proxy_targets(self, width: int, height: int):
        """``(hit, depth)`` textures of the proxy pass for one image size."""
        import gpu

        return self._sized(self._proxy_targets, "proxy_targets", width, height, lambda size: (
            gpu.types.GPUTexture(size, format="RGBA32F"), gpu.types.GPUTexture(size, format="DEPTH_COMPONENT32F")))

    def uniform_block(self, slot: int, key, pack):
        """The uniform buffer of draw slot ``slot`` holding ``pack()``; packed and uploaded only when ``key``
        differs from the slot's last one."""
        import gpu

        while len(self._uniforms) <= slot:
            self._uniforms.append(None)
        entry = self._uniforms[slot]
        if entry is not None and entry[1] == key:
            return entry[0]
        data = bytes(pack())
        self.created["params_packed"] += 1
        if entry is None:
            ubo = gpu.types.GPUUniformBuf(data)
            self.created["uniform_buffers"] += 1
        else:
            ubo = entry[0]
            ubo.update(data)
            self.created["uniform_updates"] += 1
        self._uniforms[slot] = (ubo, key)
        return ubo

    def coverage(self, slot: int, key, shader, triangles):
        """``(batch or None, partial)`` of draw slot ``slot``: the coverage polygon of ``triangles()``
        (``coverage_triangles``) for ``shader``, made again only when ``key`` or the program changed.
        ``partial``: pixels outside are not drawn, so the targets must be cleared first."""
        from gpu_extras.batch import batch_for_shader

        while len(self._coverage) <= slot:
            self._coverage.append(None)
        entry = self._coverage[slot]
        if entry is not None and entry[0] == key and entry[1] is shader:
            return entry[2], entry[3]
        tris = triangles()
        if tris is None:
            batch, partial = self.batch(shader), False
        elif len(tris) == 0:
            batch, partial = None, True
        else:
            batch, partial = batch_for_shader(shader, "TRIS", {"pos": tris.tolist()}), True
            self.created["coverage_batches"] += 1
        self._coverage[slot] = (key, shader, batch, partial)
        return batch, partial

    def batch(self, shader):
        """The full-screen triangle for ``shader``."""
        from gpu_extras.batch import batch_for_shader

        entry = self._batches.get(id(shader))
        if entry is None or entry[0] is not shader:
            entry = (shader, batch_for_shader(shader, "TRIS", {"pos": _FULLSCREEN_TRIANGLE}))
            self._batches[id(shader)] = entry
            self.created["batches"] += 1
        return entry[1]

    def proxy_batch(self, shader, triangles, texture_to_world):
        """The proxy faces of an item in world space, as a batch for the proxy program (None: no faces)."""
        from gpu_extras.batch import batch_for_shader

        t2w = np.asarray(texture_to_world, dtype=np.float64)
        key = (id(shader), id(triangles), t2w.tobytes())
        entry = self._proxy_batches.get(key)
        if entry is not None and entry[0] is triangles and entry[1] is shader:
            self._proxy_batches.move_to_end(key)
            return entry[2]
        tris = np.asarray(triangles, dtype=np.float64).reshape(-1, 3)
        batch = None
        if len(tris):
            world = (tris @ t2w[:3, :3].T + t2w[:3, 3]).astype(np.float32)
            batch = batch_for_shader(shader, "TRIS", {"pos": world.tolist()})
        self._proxy_batches[key] = (triangles, shader, batch)
        self.created["proxy_batches"] += 1
        while len(self._proxy_batches) > 4 * self.max_sizes:
            self._proxy_batches.popitem(last=False)
        return batch

    def stats(self) -> dict:
        """What is held now: image sizes, textures, uniform buffers, batches."""
        return {"sizes": len(self._targets), "textures": 2 * len(self._targets) + 2 * len(self._proxy_targets),
                "uniform_buffers": sum(entry is not None for entry in self._uniforms),
                "batches": len(self._batches) + len(self._proxy_batches)
                + sum(entry is not None and entry[2] is not None for entry in self._coverage)}

    def clear(self) -> None:
        """Let go of every GPU object (file load, unregister, exit)."""
        for store in (self._targets, self._proxy_targets, self._read_buffers, self._accumulation, self._batches,
                      self._proxy_batches):
            store.clear()
        self._uniforms.clear()
        self._coverage.clear()


def _frozen(value):
    """A hashable, comparable copy of ``pack_params`` arguments (arrays by shape, type and bytes)."""
    if isinstance(value, np.ndarray):
        return ("array", value.shape, value.dtype.str, value.tobytes())
    if isinstance(value, (tuple, list)):
        return tuple(_frozen(v) for v in value)
    if isinstance(value, dict):
        return tuple((k, _frozen(v)) for k, v in sorted(value.items()))
    if isinstance(value, np.generic):
        return value.item()
    return value


def draw_item(item: DrawItem, view, projection, width, height, march: MarchSettings, shader=None,
              cache: FrameCache | None = None, slot: int = 0, timings: dict | None = None):
    """Ray-cast one item; returns (rgba, aux) read back, row 0 at the bottom.

    ``shader`` defaults to the item's variant; a benchmark may pass its own program that uses
    the same resources (tools/bench/pow_variant.py). ``cache`` keeps the targets, the uniform block
    of draw ``slot`` and the batch for the next frame (none: made anew and dropped). The arrays are
    the caller's (numpy copies of the read-back). ``timings`` (a dict) gets the seconds of each phase
    added: ``prepare`` (uniform block, geometry, targets), ``clear``, ``draw`` (the draw call and the
    colour read-back, which waits for it), ``read_aux`` and ``copy`` (read-backs into numpy arrays).
    """
    cache = FrameCache() if cache is None else cache
    clock = _Clock(timings)
    framebuffer, width, height = draw_item_on_gpu(item, view, projection, width, height, march, shader, cache, slot,
                                                  clock)
    with framebuffer.bind():
        buffer, pixels = cache.read_buffer(width, height)
        read_color(framebuffer, width, height, 0, data=buffer)  # waits for the draw
        clock.lap("draw")
        rgba = pixels.copy()
        clock.lap("copy")
        read_color(framebuffer, width, height, 1, data=buffer)
        clock.lap("read_aux")
        aux_px = pixels.copy()
        clock.lap("copy")
    return rgba, aux_px


def draw_item_on_gpu(item: DrawItem, view, projection, width, height, march: MarchSettings, shader=None,
                     cache: FrameCache | None = None, slot: int = 0, clock=None):
    """Ray-cast one item into the cache's targets of this size and read nothing back; returns the framebuffer of
    the targets (colour slot 0: linear premultiplied RGBA; slot 1: ray depth, samples, truncated) and the size."""
    import gpu

    from ... import gpu_shaders

    clock = clock or _Clock(None)
    cache = FrameCache() if cache is None else cache
    shader = shader or gpu_shaders.get_shader(item.mode, item.features)
    _check_resources(item)
    march = replace(march, isovalue=item.isovalue)
    args = (view, projection, width, height, item.texture_to_world, (item.volume.scale, item.volume.offset),
            item.lut.domain, item.lut.size, march)
    kwargs = {"macro_cell": (item.macro_cell,) * 3,
              "preint_size": item.preintegration.size if item.preintegration else 0,
              "occupied_bounds": item.occupied_bounds, "gradient_max": item.gradient_max,
              "volume_size": item.volume_size or item.volume.shape_zyx[::-1],
              "brick_map": item.brick_map, "brick_box": item.brick_box, "clipping": item.clipping,
              **mixture_params(item)}
    key = _frozen((args, kwargs))  # everything the block is packed from, so an unchanged key is an unchanged block
    ubo = cache.uniform_block(slot, key, lambda: pack_params(*args, **kwargs))
    proxy = _proxy_pass(item, view, projection, width, height, cache) if "proxy_start" in item.features else None
    targets = cache.targets(width, height)
    color, aux = targets.color, targets.aux
    # The polygon depends on the camera, the size and the box only (not on the step or the TF).
    coverage_key = _frozen((view, projection, width, height, item.texture_to_world, item.features, item.brick_box,
                            item.occupied_bounds, item.clipping))
    batch, partial = cache.coverage(slot, coverage_key, shader,
                                    lambda: coverage_triangles(item, view, projection, width, height))
    framebuffer = gpu.types.GPUFrameBuffer(color_slots=(color, aux))
    clock.lap("prepare")
    if partial:
        # Pixels the polygon leaves out must hold the miss output. They still do when the last draw into these
        # targets had the same polygon (an unchanged single-volume frame); otherwise clear.
        if targets.outside != coverage_key:
            color.clear(format="FLOAT", value=(0.0, 0.0, 0.0, 0.0))
            aux.clear(format="FLOAT", value=(-1.0, 0.0, 0.0, 0.0))
            cache.created["clears"] += 1
            clock.lap("clear")
        targets.outside = coverage_key
    else:  # a full-screen draw writes every pixel
        targets.outside = None
    with framebuffer.bind():
        gpu.state.viewport_set(0, 0, width, height)
        gpu.state.blend_set("NONE")
        gpu.state.depth_test_set("NONE")
        if batch is not None:
            shader.bind()
            shader.uniform_block("params", ubo)
            _bind_samplers(shader, item, proxy)
            batch.draw(shader)
    return framebuffer, width, height


class _Targets:
    """Render targets of one size, and the coverage key whose outside pixels hold the miss output (None: no
    draw has left them so known)."""

    __slots__ = ("color", "aux", "outside")

    def __init__(self, color, aux):
        self.color, self.aux, self.outside = color, aux, None


class _Clock:
    """Adds the seconds since the last lap to ``timings[name]`` (nothing without a dict)."""

    def __init__(self, timings):
        self.timings = timings
        self.last = time.perf_counter()

    def lap(self, name: str) -> None:
        if self.timings is not None:
            now = time.perf_counter()
            self.timings[name] = self.timings.get(name, 0.0) + now - self.last
            self.last = now


def _proxy_pass(item: DrawItem, view, projection, width: int, height: int, cache: FrameCache):
    """Rasterise the front faces around the visible cells: per pixel, the nearest one's world position."""
    import gpu

    from ... import gpu_shaders

    hit, depth = cache.proxy_targets(width, height)
    framebuffer = gpu.types.GPUFrameBuffer(color_slots=(hit,), depth_slot=depth)
    shader = gpu_shaders.get_proxy_shader()
    batch = cache.proxy_batch(shader, item.proxy_triangles, item.texture_to_world)
    with framebuffer.bind():
        framebuffer.clear(color=(0.0, 0.0, 0.0, 0.0), depth=1.0)
        if batch is not None:
            t2w = np.asarray(item.texture_to_world, dtype=np.float64)
            # Mirroring transforms flip the winding; cull the faces that point away from the camera.
            front = "BACK" if np.linalg.det(t2w[:3, :3]) > 0 else "FRONT"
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


def _compiled_front_to_back(items, view) -> tuple:
    """``(compile seconds, items nearest first)``: every variant compiled before drawing (timed apart), and the
    order frames composite in (box centre distance, or the bricks' own key)."""
    from ... import gpu_shaders

    start = time.perf_counter()
    for item in items:
        gpu_shaders.get_shader(item.mode, item.features)  # compiled once per variant
    ordered = sorted(items, key=lambda it: it.sort_key or (camera_distance(it, view), 0))
    return time.perf_counter() - start, ordered


def render_frame(items, view, projection, width: int, height: int, march: MarchSettings,
                 cache: FrameCache | None = None) -> FrameResult:
    """Ray-cast every item and composite them front to back (nearest box centre first).

    Volumes that do not overlap on screen, or overlap without interpenetrating, composite
    correctly; interpenetrating boxes are ordered by centre distance, not per sample. ``cache``
    (the session's, a benchmark's) keeps the GPU objects an unchanged next frame re-uses.
    """

    cache = FrameCache() if cache is None else cache
    compile_seconds, ordered = _compiled_front_to_back(items, view)
    start = time.perf_counter()
    phases: dict = {}
    color = depth = samples = None
    truncated = 0
    for slot, item in enumerate(ordered):
        lazy = item.volume is None and item.upload is not None
        if lazy:  # over the GPU memory budget: one brick resident at a time
            item = replace(item, volume=item.upload())
        rgba, aux = draw_item(item, view, projection, width, height, march, cache=cache, slot=slot, timings=phases)
        if lazy:
            item.volume = None
        clock = _Clock(phases)
        ray_depth = aux[..., 0]
        if color is None:  # the nearest volume's passes are the frame's as they are (nothing to composite)
            color, samples = rgba, aux[..., 1]
            depth = np.where(ray_depth >= 0.0, ray_depth, np.float32(-1.0))
        else:
            color = color + (1.0 - color[..., 3:4]) * rgba
            depth = np.where((ray_depth >= 0.0) & (depth < 0.0), ray_depth, depth)
            samples = samples + aux[..., 1]
        truncated += int(np.count_nonzero(aux[..., 2] > 0.5))
        clock.lap("composite")
    if color is None:
        color = np.zeros((height, width, 4), dtype=np.float32)
        depth = np.full((height, width), -1.0, dtype=np.float32)
        samples = np.zeros((height, width), dtype=np.float32)
    samples = np.ascontiguousarray(samples)
    seconds = time.perf_counter() - start
    return FrameResult(color, depth, samples, truncated, seconds, {"compile_seconds": compile_seconds,
                                                                   "phase_seconds": phases})


@dataclass
class GPUFrame:
    """A frame that stays on the GPU: ``color`` is an RGBA32F texture (linear premultiplied, row 0 at the bottom),
    valid until the next frame of the same size is drawn with the same cache. ``seconds``: the CPU time to issue
    it (the GPU runs on; nothing waits for it)."""

    color: object
    width: int
    height: int
    seconds: float
    stats: dict = field(default_factory=dict)


def render_frame_gpu(items, view, projection, width: int, height: int, march: MarchSettings,
                     cache: FrameCache | None = None) -> GPUFrame:
    """``render_frame`` for the viewport: the same draws, composited on the GPU, nothing read back.

    One volume: its colour target is the frame. Several: each is drawn, then copied far to near onto an
    accumulation texture with premultiplied "over" blending, the same front-to-back composite as ``render_frame``.
    """
    import gpu

    from ... import gpu_shaders

    cache = FrameCache() if cache is None else cache
    compile_seconds, ordered = _compiled_front_to_back(items, view)
    start = time.perf_counter()
    if not ordered:
        color = cache.accumulation(width, height)
        color.clear(format="FLOAT", value=(0.0, 0.0, 0.0, 0.0))
    elif len(ordered) == 1 and ordered[0].volume is not None:
        draw_item_on_gpu(ordered[0], view, projection, width, height, march, cache=cache)
        color = cache.targets(width, height).color
    else:
        color = _composite_on_gpu(ordered, view, projection, width, height, march, cache, gpu, gpu_shaders)
    return GPUFrame(color, int(width), int(height), time.perf_counter() - start,
                    {"compile_seconds": compile_seconds, "volumes": len(ordered)})


def _composite_on_gpu(ordered, view, projection, width, height, march, cache, gpu, gpu_shaders):
    accumulation = cache.accumulation(width, height)
    accumulation.clear(format="FLOAT", value=(0.0, 0.0, 0.0, 0.0))
    blit = gpu_shaders.get_blit_shader()
    target = gpu.types.GPUFrameBuffer(color_slots=(accumulation,))
    for slot in reversed(range(len(ordered))):  # far to near: "over" each nearer volume
        item = ordered[slot]
        lazy = item.volume is None and item.upload is not None
        if lazy:  # over the GPU memory budget: one brick resident at a time
            item = replace(item, volume=item.upload())
        draw_item_on_gpu(item, view, projection, width, height, march, cache=cache, slot=slot)
        with target.bind():
            gpu.state.viewport_set(0, 0, width, height)
            gpu.state.blend_set("ALPHA_PREMULT")
            blit.bind()
            blit.uniform_sampler("frame_tx", cache.targets(width, height).color)
            cache.batch(blit).draw(blit)
            gpu.state.blend_set("NONE")
    return accumulation


def over_on_gpu(front, back, width: int, height: int, cache: FrameCache):
    """``front`` over ``back`` (premultiplied RGBA textures of one size) into a texture of the cache, on the GPU:
    a Rendered viewport's volumes over the scene's meshes."""
    import gpu

    from ... import gpu_shaders

    out = cache.accumulation(width, height, layer=1)
    blit = gpu_shaders.get_blit_shader()
    target = gpu.types.GPUFrameBuffer(color_slots=(out,))
    with target.bind():
        gpu.state.viewport_set(0, 0, width, height)
        blit.bind()
        for texture, blend in ((back, "NONE"), (front, "ALPHA_PREMULT")):
            gpu.state.blend_set(blend)
            blit.uniform_sampler("frame_tx", texture)
            cache.batch(blit).draw(blit)
        gpu.state.blend_set("NONE")
    return out
