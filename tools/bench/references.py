"""Float64 reference images for the benchmark, computed in worker processes and cached on disk.

``addon.core.reference.render_reference`` (converged composite integral, the same trilinear
reconstruction and the same baked TF table as the GPU) is slow at 512 x 512, so images are cached
under ``out/bench/cache`` keyed by a hash of the volume bytes, placement, LUT, camera and size, and
computed with one process per core (spawned, so no bpy and no GPU context is inherited). With
``stride > 1`` only the pixel centres ``[::stride, ::stride]`` are integrated (the report says so).
"""

from __future__ import annotations

import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

#: Per-scene reference settings (addon/core/reference.py: pieces between TF-node crossings, Gauss-Kronrod on each,
#: bisected until every ray's estimated error is below the tolerance).
SETTINGS = {"default": {"tolerance": 1e-7}}
#: Part of the cache file name: images of an older integration method are not reused.
METHOD = "pieces-gk7"


def _settings(name):
    return SETTINGS.get(name, SETTINGS["default"])


def _work(args):
    name, quick, width, height, stride, rows = args
    from volray.addon.core.camera import pixel_rays
    from volray.addon.core.reference import render_rays_reference

    from .scenes import make_scene, scene_camera

    scene = make_scene(name, quick)
    view, proj = scene_camera(scene, width, height)
    origins, dirs = pixel_rays(view, proj, width, height)
    origins, dirs = origins[::stride, ::stride][rows], dirs[::stride, ::stride][rows]
    rgba, info = render_rays_reference(scene.array, scene.texture_to_world, scene.lut().lookup, origins, dirs,
                                       **_settings(name))
    return rows, rgba, {"substeps": info.substeps, "converged": info.converged, "max_change": info.max_change,
                        "error_estimate": info.error_estimate, "samples": info.samples, "pieces": info.pieces,
                        "evaluations": info.evaluations}


def reference_image(scene, quick, width, height, stride, cache_dir: Path, workers=None, log=print):
    """``(image [H/stride, W/stride, 4] float64, info dict)``, from the cache when present."""
    cache_dir.mkdir(parents=True, exist_ok=True)
    key = scene.content_hash(width, height)
    path = cache_dir / f"ref_{scene.name}_{key}_{width}x{height}_s{stride}_{METHOD}.npz"
    meta = path.with_suffix(".json")
    if path.exists() and meta.exists():
        info = json.loads(meta.read_text())
        info["cached"] = True
        return np.load(path)["image"], info
    workers = workers or max(1, min(os.cpu_count() or 1, 4))
    h = len(range(0, height, stride))
    blocks = [slice(i, min(i + max(1, h // (4 * workers)), h)) for i in range(0, h, max(1, h // (4 * workers)))]
    w = len(range(0, width, stride))
    image = np.zeros((h, w, 4))
    info = {"substeps": 1, "converged": True, "max_change": 0.0, "error_estimate": 0.0, "samples": 0, "pieces": 0,
            "evaluations": 0, "settings": _settings(scene.name), "tolerance": _settings(scene.name)["tolerance"],
            "method": METHOD, "key": key, "stride": stride}
    start = time.perf_counter()
    log(f"  reference {scene.name}: {h}x{w} rays in {len(blocks)} blocks on {workers} processes ...")
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        for rows, rgba, part in pool.map(_work, [(scene.name, quick, width, height, stride, b) for b in blocks]):
            image[rows] = rgba
            info["substeps"] = max(info["substeps"], part["substeps"])
            info["converged"] = info["converged"] and part["converged"]
            info["max_change"] = max(info["max_change"], part["max_change"])
            info["error_estimate"] = max(info["error_estimate"], part["error_estimate"])
            for name in ("samples", "pieces", "evaluations"):
                info[name] += part[name]
    info["seconds"] = time.perf_counter() - start
    np.savez_compressed(path, image=image)
    meta.write_text(json.dumps(info, indent=1))
    info["cached"] = False
    return image, info
