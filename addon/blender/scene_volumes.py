"""Turns the VolRay objects of an evaluated scene into draw items (bpy glue, thin).

Reads Blender properties into plain values and calls the layers below: the session's data and
GPU caches, the TF model and ``render.draw_items``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from ..core.camera import as_matrix
from ..core.choices import EVALUATED_MODES
from ..io import tf_json
from ..render import draw_items
from ..render.params import MarchSettings
from . import clip_objects, objects, session, tf_tree


class SceneVolumeError(RuntimeError):
    """A VolRay object cannot be drawn; the message names the object and the fix."""


@dataclass(frozen=True)
class VolumeSetup:
    name: str
    texture_to_world: np.ndarray
    world_voxel: float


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
            yield obj, as_matrix(instance.matrix_world)


def _default_tf(volume, key=None):
    """Grayscale ramp over the data's 0.5-99.5 % range (computed once per data key)."""
    from ..core import transfer_function, windowing

    def make():
        lo, hi = windowing.data_range(volume.array, percentiles=(0.5, 99.5))
        return transfer_function.preset("grayscale_ramp", domain=(lo, hi))

    return make() if key is None else session.current().resources.cached("default_tf", key, make)


def object_tf(obj, volume, key=None):
    """The object's TF: its node tree if set, else its JSON if set, else the default over the data's robust range.

    A tree that became invalid renders with the last TF it evaluated to (its nodes show the
    message); one that was never valid is an error.
    """

    tree = obj.volray.tf_tree
    if tree is not None:
        tf, error = tf_tree.tree_tf_or_last_valid(tree)
        if tf is None:
            raise SceneVolumeError(f"{obj.name}: its VolRay transfer-function tree {tree.name!r} is invalid "
                                   f"({error}); fix the node it names")
        return tf
    text = obj.volray.tf_json
    if not text:
        return _default_tf(volume, key)
    try:
        # Parsed once per distinct text, not at every redraw (the TF object memoises its hash too).
        return session.current().resources.cached("tf_json", text, lambda: tf_json.from_json(text))
    except ValueError as exc:
        raise SceneVolumeError(f"{obj.name}: its VolRay transfer function is invalid ({exc}); "
                               "reset it from a preset") from exc


@dataclass
class SceneVolume:
    """One VolRay object of a scene with its data, read through the data cache."""

    obj: object
    matrix_world: np.ndarray
    key: tuple
    volume: object
    world_voxel: float


def _scene_frame() -> int:
    """The frame being drawn: the context scene's (render() and the viewport run with it set)."""
    import bpy

    scene = getattr(bpy.context, "scene", None)
    return int(scene.frame_current) if scene is not None else 1


def load_object(obj, matrix_world, frame: int | None = None) -> SceneVolume:
    """Read (through the data cache) the file an object draws; for a sequence, only the current frame's file.

    ``frame`` defaults to the context scene's current frame.
    """
    import bpy

    settings = obj.volray
    if not settings.source_path:
        raise SceneVolumeError(f"{obj.name}: no VolRay source file is set; import a volume or set its path")
    try:
        options = json.loads(settings.read_options or "{}")
    except json.JSONDecodeError as exc:
        raise SceneVolumeError(f"{obj.name}: read options are not valid JSON ({exc})") from exc
    # A linked object's relative path is relative to its library's .blend, not to this file.
    library = getattr(getattr(obj, "original", obj), "library", None)
    path = bpy.path.abspath(settings.source_path, library=library)
    if getattr(settings, "use_sequence", False):
        from ..io.sequence_frames import frame_file

        try:
            path = frame_file(path, _scene_frame() if frame is None else frame, settings.frame_offset,
                              settings.frame_mode)
        except ValueError as exc:
            raise SceneVolumeError(f"{obj.name}: cannot follow the sequence {path!r}: {exc}; fix the object's "
                                   "VolRay source path or its frame settings") from exc
    try:
        key, volume = session.current().resources.data_cache.get(path, options)
    except (OSError, ValueError) as exc:
        raise SceneVolumeError(f"{obj.name}: cannot read {path!r}: {exc}") from exc
    return SceneVolume(obj, matrix_world, key, volume, world_voxel_length(matrix_world, volume.index_to_object))


def object_features(obj_settings, render_settings, tf=None) -> tuple:
    """Shader features for one object: only what it uses is compiled in."""
    if obj_settings.mode in EVALUATED_MODES:
        return ("sampled",) if getattr(obj_settings, "evaluation", "exact") == "sampled" else ()
    if obj_settings.mode != "composite":
        return ()
    features = []
    if tf is not None and tf.needs_gradient:
        features.append("gradient_opacity")
    if render_settings.preintegrated:
        features.append("preintegrated")
    if render_settings.skipping:
        features.append("skipping")
        if render_settings.proxy_start:
            features.append("proxy_start")
    if obj_settings.shading:
        features.append("shading")
    return tuple(features)


def _draw_items(sv: SceneVolume, render_settings, step_world: float, view, projection, clipping=None) -> list:
    state = session.current()
    settings = sv.obj.volray
    tf = object_tf(sv.obj, sv.volume, sv.key)
    limits = draw_items.Limits(render_settings.max_texture_size, render_settings.gpu_memory_mb * (1 << 20))
    return draw_items.prepare_items(
        sv.volume.array, sv.matrix_world @ sv.volume.texture_to_object, tf, step_world=step_world,
        voxel_size=sv.world_voxel, mode=settings.mode, features=object_features(settings, render_settings, tf),
        isovalue=objects.isovalue_of(sv.obj), data_key=sv.key, view=view, projection=projection, limits=limits,
        resources=state.resources, warnings=state.scene_warnings, name=sv.obj.name, clipping=clipping)


def collect_draw_items(depsgraph, step_voxels: float, view=None, projection=None, setting=None):
    """Draw items for every visible VolRay object plus the world step for the scene.

    The step is ``step_voxels`` times the smallest world voxel length over the volumes, so
    every volume is sampled at least that finely. ``view`` and ``projection`` order the bricks
    of volumes too large for one texture. The draw's warnings go to the session's ``scene_warnings``.
    ``setting`` (a ``core.quality.QualitySetting``) overrides the scene's pre-integration (max-error renders).
    """
    state = session.current()
    state.scene_warnings.clear()
    state.resources.begin_draw()
    frame = depsgraph.scene.frame_current  # the evaluated scene's frame, also in batch and farm renders
    volumes = [load_object(obj, matrix_world, frame) for obj, matrix_world in volray_objects(depsgraph)]
    step_world = step_voxels * min(sv.world_voxel for sv in volumes) if volumes else 1.0
    render_settings = depsgraph.scene.volray
    if setting is not None:
        render_settings = _WithPreintegration(render_settings, setting.preintegrated)
    view = np.eye(4) if view is None else view
    projection = np.eye(4) if projection is None else projection
    items = []
    for sv in volumes:
        clipping = clip_objects.object_clipping(sv.obj, depsgraph, state.scene_warnings)  # this frame's matrices
        items += _draw_items(sv, render_settings, step_world, view, projection, clipping)
    state.resources.end_draw()
    return items, step_world


class _WithPreintegration:
    """The scene's render settings with another pre-integration flag (read-only; nothing is written back)."""

    def __init__(self, settings, preintegrated: bool):
        self._settings, self.preintegrated = settings, bool(preintegrated)

    def __getattr__(self, name):
        return getattr(self._settings, name)


def march_settings(scene, step_world: float, viewport: bool, setting=None) -> MarchSettings:
    """The scene's march; ``setting`` (a ``core.quality.QualitySetting``) overrides its early termination."""
    rs = scene.volray
    return MarchSettings(
        step_world=step_world,
        jitter=rs.jitter_viewport if viewport else rs.jitter,
        jitter_seed=scene.frame_current,
        early_termination=float(rs.early_termination if setting is None else setting.early_termination),
        max_steps=int(rs.max_steps),
    )


def march_stats(scene, march: MarchSettings, setting=None) -> dict:
    """The march settings a frame was actually drawn with, for the render stats and the batch metadata.

    The properties are float32 (0.001 is stored as 0.0010000000475), so these are the values used, not the
    ones asked for; ``early_termination_bias`` bounds the colour lost behind the rays (1 - threshold).
    """
    threshold = float(march.early_termination)
    step_voxels = float(scene.volray.step_voxels if setting is None else setting.step_voxels)
    return {"step_voxels": step_voxels, "max_steps": int(march.max_steps),
            "early_termination": threshold, "early_termination_bias": max(1.0 - threshold, 0.0)}
