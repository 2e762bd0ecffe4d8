"""Draw items: what one volume needs on the GPU for one variant, and where its texture box sits.

``prepare_items`` turns a volume, its TF and the scene's step into draw items: the tables the
variant needs (LUT, pre-integration, gradient factors, occupancy) and the voxels as one texture,
as bricks (composite, over the texture limit or the GPU budget) or downsampled (other modes).
Every part comes from a ``Resources`` object, so the same code serves F12, the viewport (which
passes the session's ``ResourceCache``), tests and benchmarks (``Uncached``). No bpy.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..core.streaming import STAGING_BYTES
from . import preparation, textures
from .resource_cache import Resources, Uncached
from .textures import GpuLut, GpuVolume

__all__ = ["DrawItem", "Limits", "prepare_items", "make_draw_item", "make_bricked_items", "bake_tables",
           "preintegration_table", "bake_gradient_table", "with_scene_depth", "with_clipping_feature",
           "camera_distance"]

#: The macro-cell size in voxels: None picks it per volume (``core.skipping.macro_cell_for``); a number fixes it
#: (the skipping benchmark compares sizes with it).
MACRO_CELL: int | None = None
GRADIENT_TABLE_SIZE = 256


@dataclass
class DrawItem:
    """One volume to draw: its GPU resources and where its texture box sits in the world.

    ``preintegration`` is needed with the 'preintegrated' feature, ``occupancy`` (and
    ``macro_cell``, in voxels: the occupancy grid's) with 'skipping'; ``isovalue`` (data units) in iso mode.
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
    clipping: object = None  # with clipping: core.clipping.Clipping, world space
    channels: tuple = ()  # with channels2 .. 4: (GpuVolume, GpuLut) of channels 1 .. 3 (render/mixture.py)
    labels: object = None  # with labels: render.mixture.GpuLabels


def with_scene_depth(items, depth_texture):
    """Copies of the draw items whose rays end at opaque geometry (the 'scene_depth' feature)."""
    return [replace(it, features=tuple(sorted(set(it.features) | {"scene_depth"})), scene_depth=depth_texture)
            for it in items]


def with_clipping_feature(features, clipping) -> tuple:
    """The features, with 'clipping' exactly when ``clipping`` cuts anything (off, the program has no clip code),
    and 'crop_outside' when its crop box keeps its outside."""
    features = tuple(f for f in features if f not in ("clipping", "crop_outside"))
    if clipping is None or not clipping.active:
        return features
    return tuple(sorted(features + ("clipping",) + (("crop_outside",) if clipping.cuts_hole else ())))


def camera_distance(item: DrawItem, view) -> float:
    centre = np.asarray(item.texture_to_world, dtype=np.float64) @ np.array([0.5, 0.5, 0.5, 1.0])
    return float(-(np.asarray(view, dtype=np.float64) @ centre)[2])


# -- tables ------------------------------------------------------------------------------------------------------


def bake_gradient_table(tf, size: int = GRADIENT_TABLE_SIZE):
    """Factors of the TF's gradient-opacity function over [0, g_max] (g_max: its last point)."""
    points = np.asarray(tf.gradient_opacity_points, dtype=np.float64)
    g_max = max(float(points[-1, 0]), 1e-30)
    factors = tf.gradient_factor(np.linspace(0.0, g_max, size))
    return factors.astype(np.float32), g_max


def preintegration_table(lut):
    """The pre-integration table of a baked LUT (``core.preintegration``): its prefix integrals, at the LUT's
    own resolution and for any step (a step change rebuilds nothing)."""
    from ..core.preintegration import build_preintegration_table

    return build_preintegration_table(lut.table[:, :3], lut.table[:, 3], lo=lut.domain[0], hi=lut.domain[1])


def bake_tables(tf, voxel_size: float, features=()):
    """CPU tables a variant needs: the LUT always, the pre-integration table (of that LUT) when asked for."""
    lut = tf.bake(voxel_size=voxel_size)
    table = preintegration_table(lut) if "preintegrated" in features else None
    return lut, table


# -- items -------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Limits:
    """What one volume may use on the GPU: the largest texture edge and the bytes resident at once.
    ``stream`` forces bricks to be uploaded one at a time even within the budget (tests)."""

    max_texture_size: int = 1 << 30
    budget_bytes: int | None = None
    stream: bool = False
    staging_bytes: int = STAGING_BYTES  # the float32 copy of one upload; more voxels than / 4: bricks (composite)


def prepare_items(array, texture_to_world, tf, *, step_world: float, voxel_size: float, mode="composite",
                  features=(), isovalue=0.0, data_key=None, view=None, projection=None, limits: Limits = Limits(),
                  resources: Resources | None = None, warnings=None, name="volume", clipping=None) -> list:
    """Draw items for one volume: its tables for the variant, then its voxels as one texture,
    as bricks (composite) or downsampled (other modes, with a warning appended to ``warnings``).
    ``clipping`` (``core.clipping.Clipping``) adds the 'clipping' feature when it cuts anything.

    ``resources`` builds (and, for scene drawing, caches by ``data_key`` and TF content) every
    part; ``None`` builds everything anew (``Uncached``).
    """
    resources = Uncached() if resources is None else resources
    features = with_clipping_feature(features, clipping)
    # Anything with bake() is a TF here (benchmarks bake tables of their own); only cached drawing
    # needs the content hash, so a TF without one is keyed by identity.
    tf_key = (tf.content_hash() if hasattr(tf, "content_hash") else id(tf), voxel_size)
    lut = resources.cached("lut", tf_key, lambda: tf.bake(voxel_size=voxel_size))
    item = DrawItem(None, resources.gpu_lut(tf_key, lambda: lut), np.asarray(texture_to_world, np.float64), mode,
                    features, isovalue=isovalue, volume_size=array.shape[::-1],
                    clipping=clipping if "clipping" in features else None)
    if "preintegrated" in features:
        _add_preintegration(item, lut, tf_key, resources)
    if "gradient_opacity" in features:
        factors, item.gradient_max = resources.cached("gradient_table", tf_key, lambda: bake_gradient_table(tf))
        item.gradient_table = resources.cached("gradient_gpu", tf_key,
                                               lambda: textures.upload_gradient_table(factors))
    if "skipping" in features:
        _add_skipping(item, array, lut, tf_key, data_key, resources)
    return _place_volume(array, item, data_key, step_world / voxel_size, view, projection, limits, resources,
                         warnings, name)


def _add_preintegration(item, lut, tf_key, resources):
    """The LUT's prefix integrals as a texture: keyed by the TF alone (the table holds for every step)."""
    item.preintegration = resources.cached("preintegration", tf_key,
                                           lambda: textures.upload_preintegration(preintegration_table(lut)))


def _add_skipping(item, array, lut, tf_key, data_key, resources):
    """Occupancy of the macro cells under this TF (and, with proxy_start, the faces around visible ones)."""
    from ..core.skipping import build_macro_grid, macro_cell_for, occupancy, occupied_bounds, proxy_faces

    own = macro_cell_for(array.shape)  # the size the preparation pass builds its grid at
    cell = own if MACRO_CELL is None else MACRO_CELL
    prepared = data_key is not None and cell == own
    grid = resources.cached("macro_grid", (data_key, cell), lambda: build_macro_grid(array, cell) if not prepared
                            else preparation.prepared(array, data_key, resources).macro_grid)
    item.macro_cell = grid.cell
    occ = resources.cached("occupancy", (data_key, tf_key, cell), lambda: occupancy(grid, lut.table[:, 3],
                                                                                   lut.domain))
    item.occupancy = resources.cached("occupancy_gpu", (data_key, tf_key, cell),
                                      lambda: textures.upload_occupancy(occ))
    item.occupied_bounds = occupied_bounds(occ, cell, array.shape)
    if "proxy_start" in item.features:
        item.proxy_triangles = resources.cached("proxy_faces", (data_key, tf_key, cell),
                                                lambda: proxy_faces(occ, cell, array.shape))


def _place_volume(array, item, data_key, step_voxels, view, projection, limits: Limits, resources, warnings,
                  name) -> list:
    """Put the voxels on the GPU as one texture, as bricks (composite), or downsampled (other modes)."""
    limit, budget = limits.max_texture_size, limits.budget_bytes
    plan = _storage_plan(array, data_key, resources, warnings, name)
    nbytes = array.size * plan.bytes_per_voxel
    fits_budget = budget is None or nbytes <= budget
    fits_staging = array.size * 4 <= limits.staging_bytes or item.mode != "composite"  # others: one texture
    if max(array.shape) <= limit and fits_budget and fits_staging:
        item.volume = resources.gpu_volume(data_key, array, plan)
        return [item]
    if item.mode != "composite":
        return [_downsampled(array, item, data_key, limits, resources, warnings, name)]
    return _bricked(array, item, data_key, step_voxels, view, projection, limits, fits_budget, resources, plan)


def _storage_plan(array, data_key, resources, warnings, name):
    """How the voxels are stored (``core.texture_formats``: from their range, one streaming pass, cached by data
    key); where the format cannot hold the data's precision, a warning says by how much."""
    from ..core.texture_formats import plan_for_array

    plan = (plan_for_array(array) if data_key is None
            else resources.cached("storage_plan", data_key,
                                  lambda: preparation.prepared(array, data_key, resources, name).plan))
    if plan.note and warnings is not None:
        warnings.append(f"{name}: {plan.note}")
    return plan


def _downsampled(array, item, data_key, limits: Limits, resources, warnings, name):
    """Modes other than composite cannot be drawn in bricks: one texture, averaged down to fit (warned)."""
    from ..core.bricking import downsample_factor, downsample_mean
    from ..core.texture_formats import plan_storage

    limit, budget = limits.max_texture_size, limits.budget_bytes
    f = downsample_factor(array.shape, plan_storage(np.float32).bytes_per_voxel, limit, budget)
    if warnings is not None:
        budget_text = "no" if budget is None else f"{budget / (1 << 20):g} MiB"
        warnings.append(f"{name}: {array.shape[::-1]} voxels exceed the texture limit ({limit}) or the GPU "
                        f"budget ({budget_text}); {item.mode} mode draws it downsampled by {f} (composite mode "
                        f"draws it at full resolution in bricks)")
    small = resources.cached("downsampled", (data_key, f), lambda: downsample_mean(array, f))
    item.volume = resources.gpu_volume((data_key, "downsampled", f), small)  # the plan of its own (averaged) values
    return item


def _bricked(array, item, data_key, step_voxels, view, projection, limits: Limits, fits_budget, resources, plan):
    """Composite items, one per brick, ordered front to back; over the budget each brick is uploaded in turn.
    Every brick is stored by the whole volume's ``plan``."""
    from ..core.bricking import brick_order_keys, brick_overlap, plan_bricks

    limit, budget = limits.max_texture_size, limits.budget_bytes
    overlap = brick_overlap(step_voxels)
    resident = fits_budget and not limits.stream
    # Each brick's voxels fit the staging copy and, over the GPU budget, the budget (one brick resident).
    cap = min(limits.staging_bytes // 4, (1 << 62) if fits_budget else budget // plan.bytes_per_voxel)
    bricks = plan_bricks(array.shape, 1, limit, cap, overlap)
    view = np.eye(4) if view is None else view
    projection = np.eye(4) if projection is None else projection
    keys = brick_order_keys(bricks, camera_index_position(view, projection, item.texture_to_world, array.shape))
    distance = camera_distance(item, view)
    items = []
    for n, (brick, key) in enumerate(zip(bricks, keys, strict=True)):
        part = replace(item, features=tuple(sorted(set(item.features) | {"bricked"})),
                       brick_map=brick.texture_map(array.shape), brick_box=brick.owned_texture_box(array.shape),
                       sort_key=(distance, key))
        block = array[brick.slices()]
        if resident:
            part.volume = resources.gpu_volume((data_key, "brick", limit, overlap, n, cap), block, plan)
        else:  # over the budget: uploaded just before it is drawn, dropped after
            part.volume, part.upload = None, (lambda b=block: textures.upload_volume(b, plan))
        items.append(part)
    return items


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


# -- uncached shortcuts (tests and benchmarks) -------------------------------------------------------------------


def make_draw_item(array, texture_to_world, tf, *, step_world: float, voxel_size: float, mode="composite",
                   features=(), isovalue=0.0, clipping=None):
    """One uncached draw item with the volume in a single texture (tests and benchmarks)."""
    (item,) = prepare_items(array, texture_to_world, tf, step_world=step_world, voxel_size=voxel_size, mode=mode,
                            features=features, isovalue=isovalue, clipping=clipping)
    return item


def make_bricked_items(array, texture_to_world, tf, view, projection, *, step_world: float, voxel_size: float,
                       features=(), max_texture_size: int, brick_budget_bytes=None, lazy=False, clipping=None):
    """Uncached composite items for a volume split into bricks (addon/core/bricking.py); with ``lazy``
    each brick is uploaded just before it is drawn and dropped after."""
    return prepare_items(array, texture_to_world, tf, step_world=step_world, voxel_size=voxel_size,
                         features=features, view=view, projection=projection,
                         limits=Limits(max_texture_size, brick_budget_bytes, stream=lazy), clipping=clipping)
