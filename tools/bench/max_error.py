"""Error-bounded quality in the benchmark: ``core.quality.choose_quality`` on each scene, for each target error.

The probes and the final frame go through the product's draw items and ray caster, with the product's default
features (empty-space skipping on; the certificate keeps it or turns it off, whichever draws the frame at twice
the chosen step faster: ``certify_frame(check_skipping=True)``), no jitter, as the sweep. A record (family
``max_error``) holds what was chosen,
the estimate, the measured error of the full frame against the float64 reference, the final frame's time (median
of ``runs``), the search's (every probe, wall clock, once) and the certificate's (the frame at twice the step).
``report.max_error_rows`` sets them beside the fastest swept setting that met the same target.
"""

from __future__ import annotations

import time
from types import SimpleNamespace

from .methods import _lattice
from .report import timing_stats
from .scenes import scene_camera

TARGETS = (1 / 255, 1e-3)


def _renderer(scene, view, proj):
    from volray.addon.render import draw_items, raycast
    from volray.addon.render.params import MarchSettings

    items, caches = {}, {}

    def render(setting, width, height):
        # One item per method, uploaded once, as the engine's resource cache keeps them (the step only sets
        # the march; it reaches the item for bricking, which these scenes do not need).
        key = (setting.preintegrated, setting.exact_filter, setting.skipping)
        if key not in items:
            features = (("preintegrated",) if setting.preintegrated else ()) + (
                ("skipping",) if setting.skipping else ()) + (("exact_filter",) if setting.exact_filter else ())
            items[key] = draw_items.make_draw_item(scene.array, scene.texture_to_world, scene.tf,
                                                   step_world=scene.voxel_size, voxel_size=scene.voxel_size,
                                                   features=features)
            caches[key] = raycast.FrameCache()
        march = MarchSettings(setting.step_voxels * scene.voxel_size, early_termination=setting.early_termination)
        return raycast.render_frame([items[key]], view, proj, width, height, march, cache=caches[key])

    return render


def _fastest_met(sweep, target):
    """The fastest swept record (any method but fetch-only) whose measured max error met ``target``, or None."""
    met = [r for r in sweep or () if r.get("error") and r["method"] != "fetch_only"
           and r["error"]["max_abs"] <= target]
    return min(met, key=lambda r: r["time"]["median"]) if met else None


def run_max_error(scene, reference, width, height, stride, runs, targets=TARGETS, log=print, sweep=None,
                  frames=None) -> list:
    """One record per target: the choice, its estimate and measured error, final and search times.

    ``sweep`` (the records of ``methods.run_scene`` for this scene and size) and ``frames`` (its ``LAST_FRAMES``):
    the fastest swept setting that met the target is timed again, its frames interleaved with the chosen
    setting's (``fastest_swept`` in the record), so the two times are measured under the same load."""
    from volray.addon.core.metrics import image_error
    from volray.addon.core.quality import certify_frame, choose_quality, probe_size
    from volray.addon.render.params import STEP_VOXELS_MIN

    view, proj = scene_camera(scene, width, height)
    render = _renderer(scene, view, proj)
    probe_w, probe_h = probe_size(width, height)
    records = []
    for target in targets:
        def probe(setting):
            frame = render(setting, probe_w, probe_h)
            return SimpleNamespace(color=frame.color, seconds=frame.seconds, samples=frame.total_samples)

        start = time.perf_counter()
        choice = choose_quality(probe, target, min_step=STEP_VOXELS_MIN)
        search_wall = time.perf_counter() - start
        _frame, choice = certify_frame(lambda setting: render(setting, width, height), choice, check_skipping=True)
        fastest = _fastest_met(sweep, target)
        again = (frames or {}).get((fastest["method"], fastest["step_voxels"])) if fastest else None
        chosen_frames, fastest_times = [], []
        for _ in range(runs):  # interleaved: the chosen setting, then the fastest swept one
            chosen_frames.append(render(choice.setting, width, height))
            if again is not None:
                fastest_times.append(again().seconds)
        stats = timing_stats([f.seconds for f in chosen_frames])
        error = image_error(_lattice(chosen_frames[-1].color, stride), reference)
        s = choice.setting
        records.append({
            "renderer": "volray", "scene": scene.name, "method": "max_error", "family": "max_error",
            "target": target, "width": width, "height": height, "step_voxels": s.step_voxels,
            "settings": {"preintegrated": s.preintegrated, "early_termination": s.early_termination,
                         "exact_filter": s.exact_filter, "skipping": s.skipping,
                         "features": (["preintegrated"] if s.preintegrated else []) + (["skipping"] if s.skipping
                                                                                       else []),
                         "jitter": False, "probe_size": [probe_w, probe_h]},
            "estimate": choice.estimate, "certified": choice.certified, "order": choice.order,
            "probes": choice.probes, "search_seconds": search_wall, "check_seconds": choice.check_seconds,
            "search_raycast_seconds": sum(p["seconds"] for p in choice.probes),
            "time": stats, "samples": chosen_frames[-1].total_samples, "error": error,
            "meets_target": bool(error["max_abs"] <= target),
            "fastest_swept": None if fastest is None else {
                "method": fastest["method"], "step_voxels": fastest["step_voxels"],
                "sweep_time": fastest["time"], "time": timing_stats(fastest_times) if fastest_times else None}})
        log(f"  {scene.name:7s} max error {target:.3g}: {s.describe()}, estimate {choice.estimate:.2e}, measured "
            f"{error['max_abs']:.2e} ({'ok' if error['max_abs'] <= target else 'OVER'}), frame "
            f"{stats['median'] * 1e3:.1f} ms, search {search_wall * 1e3:.0f} ms ({len(choice.probes)} probes), "
            f"check {choice.check_seconds * 1e3:.0f} ms")
    return records
