"""Turns the VolRay objects of an evaluated scene into draw items (bpy glue, thin).

Reads Blender properties into plain values and calls the core: the data cache, the TF
model and the GPU cache.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from . import gpu_cache
from .gpu_params import MarchSettings
from .gpu_renderer import DrawItem


class SceneVolumeError(RuntimeError):
    """A VolRay object cannot be drawn; the message names the object and the fix."""


@dataclass(frozen=True)
class VolumeSetup:
    name: str
    texture_to_world: np.ndarray
    world_voxel: float


def _matrix(m) -> np.ndarray:
    return np.array([list(row) for row in m], dtype=np.float64)


def world_voxel_length(matrix_world: np.ndarray, index_to_object: np.ndarray) -> float:
    """Smallest world length of one voxel step along an index axis (any rotation, scale)."""
    axes = matrix_world[:3, :3] @ index_to_object[:3, :3]
    return float(np.linalg.norm(axes, axis=0).min())


def volray_objects(depsgraph):
    """Evaluated VolRay objects with their world matrices (the depsgraph holds only visible ones)."""
    for instance in depsgraph.object_instances:
        obj = instance.object
        settings = getattr(obj, "volray", None)
        if settings is not None and settings.is_volume:
            yield obj, _matrix(instance.matrix_world)


def _default_tf(volume):
    from . import transfer_function, windowing

    lo, hi = windowing.data_range(volume.array, percentiles=(0.5, 99.5))
    return transfer_function.preset("grayscale_ramp", domain=(lo, hi))


def object_tf(obj, volume):
    from . import transfer_function

    text = obj.volray.tf_json
    if not text:
        return _default_tf(volume)
    try:
        return transfer_function.from_json(text)
    except ValueError as exc:
        raise SceneVolumeError(f"{obj.name}: its VolRay transfer function is invalid ({exc}); "
                               "reset it from a preset") from exc


def collect_draw_items(depsgraph, step_voxels: float):
    """Draw items for every visible VolRay object plus the world step for the scene.

    The step is ``step_voxels`` times the smallest world voxel length over the volumes, so
    every volume is sampled at least that finely.
    """
    items = []
    voxel_lengths = []
    for obj, matrix_world in volray_objects(depsgraph):
        settings = obj.volray
        if not settings.source_path:
            raise SceneVolumeError(f"{obj.name}: no VolRay source file is set; import a volume or set its path")
        try:
            options = json.loads(settings.read_options or "{}")
        except json.JSONDecodeError as exc:
            raise SceneVolumeError(f"{obj.name}: read options are not valid JSON ({exc})") from exc
        import bpy

        path = bpy.path.abspath(settings.source_path)
        try:
            key, volume = gpu_cache.data_cache().get(path, options)
        except (OSError, ValueError) as exc:
            raise SceneVolumeError(f"{obj.name}: cannot read {path!r}: {exc}") from exc
        world_voxel = world_voxel_length(matrix_world, volume.index_to_object)
        tf = object_tf(obj, volume)
        gpu_vol = gpu_cache.gpu_volume(key, volume.array)
        lut = gpu_cache.gpu_lut((tf.content_hash(), world_voxel), lambda: tf.bake(voxel_size=world_voxel))
        items.append(DrawItem(gpu_vol, lut, matrix_world @ volume.texture_to_object, settings.mode))
        voxel_lengths.append(world_voxel)
    step_world = step_voxels * min(voxel_lengths) if voxel_lengths else 1.0
    return items, step_world


def march_settings(scene, step_world: float, viewport: bool) -> MarchSettings:
    rs = scene.volray
    return MarchSettings(
        step_world=step_world,
        jitter=rs.jitter_viewport if viewport else rs.jitter,
        jitter_seed=scene.frame_current,
        early_termination=rs.early_termination,
        max_steps=rs.max_steps,
    )
