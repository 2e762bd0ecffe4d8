"""VolRay methods swept by the benchmark, and the timed GPU runs (need a GPU context).

Families (``family`` in results.json):

* ``pow``: plain post-classification with the classical opacity correction
  ``1 - (1 - alpha_ref)^(dt / L_ref)`` in float32: a benchmark-only shader (``pow_variant``);
* ``extinction``: post-classification with VolRay's guarded extinction form (the product shader);
* ``preint``: VolRay's pre-integrated variant (the LUT's N x 3 prefix-integral table, built per TF, build timed);
* ``+skip``: the same with empty-space skipping; ``/R8`` ``/R16`` ``/R32F``: storage (from the dtype);
  ``et=``: early-termination threshold (default ``1 - 0.5/255``; ``1`` is off);
* ``fetch_only``: the product's benchmark mode, one trilinear fetch per step: the throughput limit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .report import timing_stats
from .scenes import cast_storage, scene_camera

DEFAULT_ET = 1.0 - 0.5 / 255.0
STEPS = (2.0, 1.0, 0.5, 0.25, 0.125)
#: The frames of the last ``run_scene`` call, ``(method name, step) -> frame()``: ``max_error`` times the fastest
#: swept setting that met its target again, interleaved with the chosen one (the machine's load changes between the
#: sweep and the ``--max-error`` frames, minutes apart: 2x on the CT phantom at 512 x 512).
LAST_FRAMES: dict = {}


@dataclass(frozen=True)
class Method:
    name: str
    family: str
    features: tuple = ()
    storage: str = ""  # "" = the scene's own dtype
    early_termination: float = DEFAULT_ET
    steps: tuple = STEPS
    mode: str = "composite"


def methods_for(scene, quick: bool) -> list:
    """The sweep for one scene (smaller for --quick)."""
    if "real" in scene.tags:  # real data: the product's plain and pre-integrated shaders, with and without skipping
        steps = scene.steps or STEPS
        return [Method("extinction", "extinction", steps=steps), Method("preint", "preint", ("preintegrated",),
                                                                        steps=steps),
                Method("extinction+skip", "extinction", ("skipping",), steps=steps),
                Method("preint+skip", "preint", ("preintegrated", "skipping"), steps=steps),
                Method("fetch_only", "fetch_only", mode="fetch_only", steps=steps)]
    out = [Method("pow", "pow"), Method("extinction", "extinction"), Method("preint", "preint", ("preintegrated",)),
           Method("fetch_only", "fetch_only", mode="fetch_only")]
    if "sparse" in scene.tags or scene.name == "sharp":
        out += [Method("extinction+skip", "extinction", ("skipping",)),
                Method("preint+skip", "preint", ("preintegrated", "skipping"))]
    if "storage" in scene.tags or scene.name == "smoke":
        own = {"int16": "R16", "uint16": "R16", "uint8": "R8"}.get(str(scene.array.dtype), "R32F")
        for fmt in ("R8", "R16", "R32F"):
            if fmt != own:
                out.append(Method(f"extinction/{fmt}", "extinction", storage=fmt,
                                  steps=STEPS if not quick else (1.0, 0.25)))
    if scene.name in ("ct", "smoke"):
        et_steps = (1.0, 0.25) if quick else (1.0, 0.5, 0.25)
        for et in (1.0, 0.99, 0.95):
            out.append(Method(f"extinction et={et:g}", "extinction", early_termination=et, steps=et_steps))
    if scene.name == "sharp":
        # At the default threshold pre-integration's error stops at early termination's bias (1.96e-3 from step
        # 1/2 on), so no swept setting meets 1e-3 and --max-error at 1e-3 (which lowers the threshold) has nothing
        # to be set beside: the same without early termination.
        out += [Method("preint et=1", "preint", ("preintegrated",), early_termination=1.0),
                Method("preint+skip et=1", "preint", ("preintegrated", "skipping"), early_termination=1.0)]
    return out


def _lattice(image, stride):
    return image[::stride, ::stride] if stride > 1 else image


def run_scene(scene, reference, methods, width, height, runs, warmup, stride, log=print) -> list:
    """Time every method and step on the GPU and measure its error; returns result records."""
    from volray.addon.render import draw_items, raycast, textures
    from volray.addon.render.params import MarchSettings

    from .floors import bench_error
    from .pow_variant import draw_pow_frame, pow_lut_table, render_pow_frame

    view, proj = scene_camera(scene, width, height)
    records = []
    LAST_FRAMES.clear()
    fetch_pairs = {}  # step_voxels -> (ray-cast time of a fetch-only frame at that step, its samples)

    def fetch_pair(step_voxels):
        # A fetch-only frame at the step, timed right after each timed frame of every other method: the throughput
        # share compares frames drawn a moment apart, not sweeps minutes apart on a shared machine.
        if step_voxels not in fetch_pairs:
            ray_cast, frame = fetch_only_draws(scene, view, proj, width, height, step_voxels)
            samples = frame().total_samples
            ray_cast()  # the GPU-only path's first draw, untimed
            fetch_pairs[step_voxels] = (ray_cast, samples)
        return fetch_pairs[step_voxels]

    for method in methods:
        array, tf, storage_info = scene.array, scene.tf, {"dtype": str(scene.array.dtype)}
        if method.storage:
            array, tf, storage_info = cast_storage(scene, method.storage)
        setups = []
        for step_voxels in method.steps:
            step = step_voxels * scene.voxel_size
            setup_start = time.perf_counter()
            item = draw_items.make_draw_item(array, scene.texture_to_world, tf, step_world=step,
                                             voxel_size=scene.voxel_size, mode=method.mode, features=method.features)
            if method.family == "pow":
                lut = tf.bake(voxel_size=scene.voxel_size)
                item.lut = textures.upload_lut(pow_lut_table(lut, scene.ref_length), lut.domain)
            setup_seconds = time.perf_counter() - setup_start
            settings = MarchSettings(step, early_termination=method.early_termination)
            # What a setting's draws keep between its frames (targets, uniform block, geometry), one cache per
            # setting, as repeated frames of one scene keep theirs, although the timed frames go round the steps.
            cache = raycast.FrameCache()

            def frame(method=method, item=item, settings=settings, cache=cache):
                if method.family == "pow":
                    return render_pow_frame(item, scene.ref_length, view, proj, width, height, settings, cache)
                return raycast.render_frame([item], view, proj, width, height, settings, cache=cache)

            def ray_cast(method=method, item=item, settings=settings, cache=cache):
                if method.family == "pow":
                    return finished_seconds(lambda: draw_pow_frame(item, scene.ref_length, view, proj, width,
                                                                   height, settings, cache))
                return finished_seconds(lambda: raycast.render_frame_gpu([item], view, proj, width, height,
                                                                         settings, cache=cache).color)

            first = frame()  # compiles the variant on first use (timed apart), then warms up
            for _ in range(max(warmup - 1, 0)):
                frame()
            ray_cast()  # the GPU-only path's first draw, untimed
            setups.append({"step_voxels": step_voxels, "step": step, "item": item, "frame": frame,
                           "ray_cast": ray_cast, "first": first, "setup_seconds": setup_seconds, "times": [],
                           "cpu": [], "whole": [], "result": first, "fetch_pair": [],
                           "pair": None if method.mode == "fetch_only" else fetch_pair(step_voxels)})
        # The timed frames go round the steps (a machine whose load changes slows every step alike). Each run
        # times the ray casting alone (draw to GPU finish), then the whole frame with its read-back.
        for _ in range(runs):
            for entry in setups:
                cpu_start = time.process_time()
                entry["times"].append(entry["ray_cast"]())
                entry["cpu"].append(time.process_time() - cpu_start)
                if entry["pair"] is not None:
                    entry["fetch_pair"].append(entry["pair"][0]())
                entry["result"] = result = entry["frame"]()
                entry["whole"].append(result.seconds)
        for entry in setups:
            item, first, result, step_voxels = entry["item"], entry["first"], entry["result"], entry["step_voxels"]
            stats = timing_stats(entry["times"])
            samples = result.total_samples
            record = {
                "renderer": "volray", "scene": scene.name, "method": method.name, "family": method.family,
                "settings": {"features": list(method.features), "storage": item.volume.texture_format,
                             "dtype": storage_info["dtype"], "early_termination": method.early_termination,
                             "jitter": False, "mode": method.mode},
                "step_voxels": step_voxels, "step_world": entry["step"], "width": width, "height": height,
                "time": stats, "cpu_time": timing_stats(entry["cpu"]),
                # A batch frame also uploads the volume and builds its tables: the whole-frame scope of the peers.
                "frame_time": timing_stats([t + entry["setup_seconds"] for t in entry["whole"]]),
                "readback_seconds": float(np.median(entry["whole"]) - stats["median"]),
                "compile_seconds": first.stats.get("compile_seconds", 0.0), "first_frame_seconds": first.seconds,
                "setup_seconds": entry["setup_seconds"], "samples": samples,
                "samples_per_second": samples / stats["median"] if stats["median"] > 0 else None,
                "truncated_rays": result.truncated_rays,
                # the fetch-only frame at this step, timed beside each of this setting's (report.fetch_share_rows)
                "fetch_pair": ({"time": timing_stats(entry["fetch_pair"]), "samples": entry["pair"][1]}
                               if entry["fetch_pair"] else None),
                "memory": {"gpu_bytes": _gpu_bytes(item), "host_peak_rss_bytes": _peak_rss()},
                "error": None,
            }
            if method.mode != "fetch_only":
                record["error"] = bench_error(_lattice(result.color, stride), reference)
            records.append(record)
            LAST_FRAMES[method.name, step_voxels] = entry["frame"]
            e = record["error"]
            log(f"  {scene.name:7s} {method.name:24s} step {step_voxels:5.3g}  {stats['median'] * 1e3:8.1f} ms  "
                f"(cpu {record['cpu_time']['median'] * 1e3:8.1f} ms)  "
                f"{samples / max(stats['median'], 1e-12) / 1e6:7.1f} M/s"
                + (f"  max {e['max_abs']:.2e}  rmse {e['rmse']:.2e}" if e else ""))
        del setups
    return records


def finished_seconds(draw) -> float:
    """Seconds of ``draw()`` (it returns the colour target it drew into) until the GPU has finished it, nothing read
    back: the scope of VTK's ``Render()`` plus ``glFinish``, and of a viewport frame."""
    from volray.addon.render import readback

    start = time.perf_counter()
    readback.wait_for(draw())
    return time.perf_counter() - start


def fetch_only_draws(scene, view, proj, width, height, step_voxels) -> tuple:
    """``(ray_cast, frame)`` of the scene's fetch-only march at ``step_voxels``: the seconds until the GPU has finished
    a draw (``finished_seconds``), and the whole frame with its read-back (``FrameResult``)."""
    from volray.addon.render import draw_items, raycast
    from volray.addon.render.params import MarchSettings

    step = step_voxels * scene.voxel_size
    item = draw_items.make_draw_item(scene.array, scene.texture_to_world, scene.tf, step_world=step,
                                     voxel_size=scene.voxel_size, mode="fetch_only")
    settings, cache = MarchSettings(step), raycast.FrameCache()

    def ray_cast():
        return finished_seconds(lambda: raycast.render_frame_gpu([item], view, proj, width, height, settings,
                                                                 cache=cache).color)

    def frame():
        return raycast.render_frame([item], view, proj, width, height, settings, cache=cache)

    return ray_cast, frame


def drift_probe(scene, width, height, runs: int = 9) -> float:
    """Median seconds of one fixed frame (the scene's fetch-only march at step 1 voxel, drawn until the GPU has
    finished it): timed before VolRay's sweep and again after the peers, its ratio says how much the machine's
    speed drifted between the two sides' measurements (a shared machine)."""
    view, proj = scene_camera(scene, width, height)
    ray_cast, _frame = fetch_only_draws(scene, view, proj, width, height, 1.0)
    times = [ray_cast() for _ in range(runs + 2)]
    return float(np.median(times[2:]))  # the first two warm up


def _gpu_bytes(item) -> int:
    total = item.volume.gpu_bytes + item.lut.size * 16
    if item.preintegration is not None:
        total += item.preintegration.size * 3 * 16  # N x 3 RGBA32F prefix-integral table
    if item.occupancy is not None:
        total += int(np.prod(item.occupancy.size)) if hasattr(item.occupancy, "size") else 0
    return int(total)


def _peak_rss() -> int:
    import resource

    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024
