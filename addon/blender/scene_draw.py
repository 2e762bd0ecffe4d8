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


def draw_scene(depsgraph, view, projection, width, height, viewport: bool, setting=None) -> raycast.FrameResult:
    """Ray-cast every visible VolRay object of an evaluated scene for one camera.

    ``setting`` (a ``core.quality.QualitySetting``) replaces the scene's step, pre-integration and early
    termination: what a max-error render chose (``choose_quality``).
    """
    return draw_scene_items(depsgraph, view, projection, width, height, viewport, setting=setting)


def draw_scene_items(depsgraph, view, projection, width, height, viewport: bool, scene_depth=None, setting=None):
    """``draw_scene`` with an optional depth texture of opaque geometry that ends the rays (the overlay)."""
    scene = depsgraph.scene
    step_voxels = scene.volray.step_voxels if setting is None else setting.step_voxels
    items, step_world = scene_volumes.collect_draw_items(depsgraph, step_voxels, view, projection, setting)
    if scene_depth is not None:
        items = draw_items.with_scene_depth(items, scene_depth)
    march = scene_volumes.march_settings(scene, step_world, viewport, setting)
    march = with_seed_offset(march, scene)
    frame = raycast.render_frame(items, view, projection, width, height, march, cache=session.current().frame_cache())
    frame.stats.update(step_world=step_world, volumes=len(items), warnings=list(session.current().scene_warnings),
                       storage=storage_summary(items), **scene_volumes.march_stats(scene, march, setting))
    return frame


def choose_quality(depsgraph, view, projection, width, height):
    """The cheapest march of the scene whose estimated max error is at most its Max Error (``core.quality``).

    Probes render the same camera on a lattice of about every 4th pixel (the projection does not depend on the
    image size at a fixed aspect). Pre-integration is tried only where an object composites.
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

    return choose(probe, float(scene.volray.max_error), methods=(False, True) if composites else (False,),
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
