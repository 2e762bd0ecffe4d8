"""The one scene drawing function, for F12 (``render()``), Rendered viewports (``view_draw()``) and the overlay.

The engine and the viewport both import this module (and not each other), so every way a scene is
drawn ray-casts the same draw items with the same march settings.
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

from ..render import draw_items, raycast
from . import scene_volumes, session

#: Scene ID property added to the frame number to seed the jitter (``volray render --seed``; 0 when absent).
SEED_PROPERTY = "volray_jitter_seed_offset"


def draw_scene(depsgraph, view, projection, width, height, viewport: bool, setting=None,
               scene_depth=None) -> raycast.FrameResult:
    """Ray-cast every visible VolRay object of an evaluated scene for one camera, read back (final renders).

    ``setting`` (a ``core.quality.QualitySetting``) replaces the scene's step, pre-integration and early
    termination: what a max-error render chose (``choose_quality``). ``scene_depth``: a window-depth texture of
    opaque geometry of this size (``render.mesh_pass``) where the rays end.
    """
    return draw_scene_items(depsgraph, view, projection, width, height, viewport, scene_depth, setting)


def draw_scene_items(depsgraph, view, projection, width, height, viewport: bool, scene_depth=None, setting=None):
    """``draw_scene`` with an optional depth texture of opaque geometry that ends the rays."""
    scene = depsgraph.scene
    items, march, step_world = _scene_march(depsgraph, view, projection, viewport, scene_depth, setting)
    frame = raycast.render_frame(items, view, projection, width, height, march, cache=session.current().frame_cache())
    frame.stats.update(step_world=step_world, volumes=len(items), warnings=list(session.current().scene_warnings),
                       storage=storage_summary(items), **scene_volumes.march_stats(scene, march, setting))
    return frame


def draw_scene_gpu(depsgraph, view, projection, width, height, scene_depth=None, step_scale: float = 1.0,
                   preview_texels: int | None = None):
    """The viewport's frame: the same draw items and march, composited on the GPU and never read back
    (``raycast.GPUFrame``). ``step_scale`` lengthens the step of a coarse progressive level, and
    ``preview_texels`` lets it draw large volumes from a cached pyramid level."""
    scene = depsgraph.scene
    setting = None
    if step_scale != 1.0:
        from ..core.quality import QualitySetting

        setting = QualitySetting(scene.volray.step_voxels * step_scale, scene.volray.preintegrated,
                                 scene.volray.early_termination, scene.volray.exact_filter)
    items, march, step_world = _scene_march(depsgraph, view, projection, True, scene_depth, setting, preview_texels)
    frame = raycast.render_frame_gpu(items, view, projection, width, height, march,
                                     cache=session.current().frame_cache())
    frame.stats.update(step_world=step_world, warnings=list(session.current().scene_warnings))
    return frame


def _scene_march(depsgraph, view, projection, viewport: bool, scene_depth, setting, preview_texels=None):
    """The scene's draw items (rays ending at ``scene_depth`` where given), march settings and world step."""
    scene = depsgraph.scene
    step_voxels = scene.volray.step_voxels if setting is None else setting.step_voxels
    items, step_world = scene_volumes.collect_draw_items(depsgraph, step_voxels, view, projection, setting,
                                                         preview_texels)
    if scene_depth is not None:
        items = draw_items.with_scene_depth(items, scene_depth)
    march = with_seed_offset(scene_volumes.march_settings(scene, step_world, viewport, setting), scene)
    return items, march, step_world


def choose_quality(depsgraph, view, projection, width, height):
    """The cheapest march of the scene whose estimated max error is at most its Max Error (``core.quality``).

    Probes render the same camera on a lattice of about every 4th pixel (the projection does not depend on the
    image size at a fixed aspect). Pre-integration is tried only where an object composites and the scene's
    *Method* is "fastest" (the one choice that compares measured times).
    """
    from ..core.quality import choose_quality as choose
    from ..core.quality import probe_size
    from ..render.params import STEP_VOXELS_MIN

    scene = depsgraph.scene
    probe_width, probe_height = probe_size(width, height)
    composites = any(obj.volray.mode == "composite" for obj, _m in scene_volumes.volray_objects(depsgraph))

    def probe(setting):
        frame = draw_scene(depsgraph, view, projection, probe_width, probe_height, viewport=False, setting=setting)
        return SimpleNamespace(color=frame.color, seconds=frame.seconds, samples=frame.total_samples)

    timed = composites and scene.volray.max_error_method == "fastest"  # else plain only: no timing in the choice
    return choose(probe, float(scene.volray.max_error), methods=(False, True) if timed else (False,),
                  min_step=STEP_VOXELS_MIN)


def storage_summary(items) -> list:
    """How each drawn texture holds its values (format, map, error in data units: ``StoragePlan.describe``)."""
    seen = []
    for item in items:
        plan = getattr(item.volume, "plan", None) if item.volume is not None else None
        text = plan.describe() if plan is not None else None
        if text and text not in seen:
            seen.append(text)
    return seen


def jitter_seed(scene) -> int:
    """The frame's jitter seed: its number plus the scene's ``SEED_PROPERTY``."""
    return scene.frame_current + int(scene.get(SEED_PROPERTY, 0))


def with_seed_offset(march, scene):
    """Jitter seed = frame + the scene's ``SEED_PROPERTY`` (``volray render --seed``)."""
    offset = int(scene.get(SEED_PROPERTY, 0))
    return replace(march, jitter_seed=march.jitter_seed + offset) if offset else march
