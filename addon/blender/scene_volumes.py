"""Turns the VolRay objects of an evaluated scene into draw items (bpy glue, thin).

Reads Blender properties into plain values and calls the layers below: the session's data and
GPU caches, the TF model and ``render.draw_items``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.camera import as_matrix
from ..core.choices import EVALUATED_MODES
from ..render import draw_items
from ..render.params import MarchSettings
from . import clip_objects, objects, scene_mixture, session
from .scene_sources import SceneVolumeError, read_source, settings_tf
from .scene_sources import default_tf as _default_tf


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


def object_tf(obj, volume, key=None):
    """The object's TF: its node tree if set, else its JSON if set, else the default over the data's robust range.

    A tree that became invalid renders with the last TF it evaluated to (its nodes show the
    message); one that was never valid is an error.
    """
    return settings_tf(obj.volray, obj.name, lambda: _default_tf(volume.array, key))


@dataclass
class SceneVolume:
    """One VolRay object of a scene with its data, read through the data cache."""

    obj: object
    matrix_world: np.ndarray
    key: tuple
    volume: object
    world_voxel: float
    frame: int | None = None  # the frame read (a sequence's channels read the same one)
    preview: object = None  # a coarse viewport level: a pyramid level drawn instead (render.preparation.PreviewLevel)


def load_object(obj, matrix_world, frame: int | None = None) -> SceneVolume:
    """Read (through the data cache) the file an object draws; for a sequence, only the current frame's file.

    ``frame`` defaults to the context scene's current frame.
    """
    settings = obj.volray
    if not settings.source_path:
        raise SceneVolumeError(f"{obj.name}: no VolRay source file is set; import a volume or set its path")
    key, volume = read_source(obj, settings.source_path, settings.read_options, frame)
    return SceneVolume(obj, matrix_world, key, volume, world_voxel_length(matrix_world, volume.index_to_object),
                       frame)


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
    if getattr(render_settings, "exact_filter", False):
        features.append("exact_filter")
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
    limits = draw_items.Limits(render_settings.max_texture_size, render_settings.gpu_memory_mb * (1 << 20))
    # A pyramid level: the same box, fewer voxels. The TF stays baked for the data's voxel (an opacity per voxel
    # means per data voxel), so a level looks like the data, only coarser.
    array, key, voxel_size = sv.volume.array, sv.key, sv.world_voxel
    if sv.preview is not None:
        array, key = sv.preview.array, sv.preview.key
    if scene_mixture.uses_mixture(settings):
        mix = scene_mixture.resolve_mixture(sv, state.scene_warnings)
        if mix.single_channel() is None:  # several channels or a label map: one mixture item
            return scene_mixture.mixture_draw_items(sv, mix, render_settings, step_world, clipping, limits)
        array, key, tf = mix.single_channel()  # one channel drawn: every scalar feature stays available
    else:
        tf = object_tf(sv.obj, sv.volume, sv.key)
    return draw_items.prepare_items(
        array, sv.matrix_world @ sv.volume.texture_to_object, tf, step_world=step_world,
        voxel_size=voxel_size, mode=settings.mode, features=object_features(settings, render_settings, tf),
        isovalue=objects.isovalue_of(sv.obj), data_key=key, view=view, projection=projection, limits=limits,
        resources=state.resources, warnings=state.scene_warnings, name=sv.obj.name, clipping=clipping)


def collect_draw_items(depsgraph, step_voxels: float, view=None, projection=None, setting=None,
                       preview_texels: int | None = None):
    """Draw items for every visible VolRay object plus the world step for the scene.

    The step is ``step_voxels`` times the smallest world voxel length over the volumes, so
    every volume is sampled at least that finely. ``view`` and ``projection`` order the bricks
    of volumes too large for one texture. The draw's warnings go to the session's ``scene_warnings``.
    ``setting`` (a ``core.quality.QualitySetting``) overrides the scene's pre-integration and filter (max-error
    renders). ``preview_texels`` (a coarse viewport level): a scalar volume with more voxels is drawn from its
    stored pyramid level with at most that many, where one is cached (``render.preparation.preview_level``).
    """
    state = session.current()
    state.scene_warnings.clear()
    state.resources.begin_draw()
    frame = depsgraph.scene.frame_current  # the evaluated scene's frame, also in batch and farm renders
    volumes = [load_object(obj, matrix_world, frame) for obj, matrix_world in volray_objects(depsgraph)]
    level = int(getattr(depsgraph.scene.volray, "render_level", 1))
    if level > 1:  # the user's resolution for final renders (and so the settled viewport)
        volumes = [_at_level(sv, level, state.resources, state.scene_warnings) for sv in volumes]
    if preview_texels:
        volumes = [sv if sv.preview is not None else _with_preview(sv, preview_texels, state.resources)
                   for sv in volumes]
    step_world = step_voxels * min(sv.world_voxel for sv in volumes) if volumes else 1.0
    render_settings = depsgraph.scene.volray
    if setting is not None:
        render_settings = _WithQuality(render_settings, setting)
    view = np.eye(4) if view is None else view
    projection = np.eye(4) if projection is None else projection
    items = []
    for sv in volumes:
        clipping = clip_objects.object_clipping(sv.obj, depsgraph, state.scene_warnings)  # this frame's matrices
        items += _draw_items(sv, render_settings, step_world, view, projection, clipping)
    state.resources.end_draw()
    return items, step_world


def _at_level(sv: SceneVolume, factor: int, resources, warnings) -> SceneVolume:
    """``sv`` drawn from its pyramid level ``factor`` (built and stored once if it is not), or, where it cannot
    be, from the data with a warning."""
    from ..render import preparation

    if scene_mixture.uses_mixture(sv.obj.volray) or sv.obj.volray.mode != "composite":
        warnings.append(f"{sv.obj.name}: Render Level {factor}x is for composite volumes; drawn at full resolution")
        return sv
    if factor not in preparation.ensure_pyramid(sv.key, sv.volume.array, resources, sv.obj.name):
        warnings.append(f"{sv.obj.name}: no {factor}x pyramid level (the data is too small, or not read from a "
                        "file); drawn at full resolution")
        return sv
    return _with_preview(sv, max(1, sv.volume.array.size // factor ** 3), resources)


def _with_preview(sv: SceneVolume, max_texels: int, resources) -> SceneVolume:
    """``sv`` drawn from its cached pyramid level of at most ``max_texels`` voxels, where it has one."""
    from dataclasses import replace

    from ..render import preparation

    if scene_mixture.uses_mixture(sv.obj.volray) or sv.obj.volray.mode != "composite":
        return sv  # pyramids average one scalar field: what composite previews (MIP would need max levels)
    level = preparation.preview_level(sv.key, sv.volume.array.shape, max_texels, resources)
    return sv if level is None else replace(sv, preview=level)


class _WithQuality:
    """The scene's render settings with a quality setting's pre-integration and filter (read-only; nothing is
    written back)."""

    def __init__(self, settings, setting):
        self._settings = settings
        self.preintegrated = bool(setting.preintegrated)
        self.exact_filter = bool(getattr(setting, "exact_filter", False))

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
