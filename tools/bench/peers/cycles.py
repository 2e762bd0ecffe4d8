"""Peer: Blender Cycles (CPU) rendering the scene as a Volume object (see blender_scene.py).

Set up as an expert would for an emission-absorption volume: grid at FULL precision and the LUT image in
full floats (blender_scene.py), no denoising, no adaptive sampling, no bounces (no scattering), pixel
filter a box of width 0.01 px (point samples at the pixel centre, like VolRay and the reference). Swept:
ray-marched ("biased", ``volume_biased = True``) integration at several step rates (``volume_step_rate``:
step = rate x voxel size) and sample counts, and the unbiased integrator (null scattering) at several
sample counts. Each timed run has its own seed: the first two images give the noise at that spp
(``floors.noise_floor``), so noise is measured against spp on every scene.

Times: ``frame_time`` is the wall time of ``bpy.ops.render.render(write_still=True)`` (scene sync, grid
build, path tracing, EXR write: what a batch render pays); ``time`` (ray casting) is that minus the same
render at 1 % resolution (``blender_scene.sync_seconds``: sync, grid build and write without the pixels).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .common import parse, record, write


def settings_list(quick):
    """``[(biased, step rate, spp)]``: marched at coarse to fine steps and 1 to 64 spp; unbiased at 4 to 64."""
    if quick:
        marched = [(rate, spp) for rate in (1.0, 0.25) for spp in (1, 8, 64)]
        unbiased = [4, 16]
    else:
        marched = [(rate, spp) for rate in (1.0, 0.5, 0.25) for spp in (1, 4, 16)]
        unbiased = [4, 16]
    return [(True, r, s) for r, s in marched] + [(False, 1.0, s) for s in unbiased]


def ray_cast_times(times, sync):
    """Render call minus sync, at least 10 % of the call (the sync estimate is itself a noisy render)."""
    return [max(t - sync, 0.1 * t) for t in times]


def configure(bscene):
    c = bscene.cycles
    c.device = "CPU"
    c.use_denoising = False
    c.use_adaptive_sampling = False
    c.pixel_filter_type = "BOX"
    c.filter_width = 0.01
    c.max_bounces = 0
    c.volume_bounces = 0
    c.transparent_max_bounces = 8
    c.volume_max_steps = 4096
    bscene.render.threads_mode = "AUTO"
    return c


def measure(bscene, c, setting, runs, exr, out, scene_name):
    """Timed renders of one setting (seed = run index); returns (times, sync seconds, [first, second] images)."""
    from tools.bench.peers.blender_scene import render_timed, sync_seconds

    c.volume_biased, c.volume_step_rate, c.samples = setting
    sync = sync_seconds(bscene, exr)
    times, images = [], []
    for run in range(max(runs, 2)):
        c.seed = run
        seconds, rgba = render_timed(bscene, exr)
        times.append(seconds)
        if len(images) < 2:
            images.append(rgba)
    tag = f"{'m' if setting[0] else 'u'}{setting[1]:g}_{setting[2]}"
    paths = [out / f"cycles_{scene_name}_{tag}{suffix}.npy" for suffix in ("", "_seed1")]
    for path, image in zip(paths, images, strict=True):
        np.save(path, image)
    return times, sync, paths


def main(argv=None) -> int:
    args = parse(sys.argv[1:] if argv is None else argv, "cycles peer")
    import bpy

    from tools.bench.peers.blender_scene import build, render_timed
    from tools.bench.report import timing_stats
    from tools.bench.scenes import make_scene

    scene = make_scene(args.scene, args.quick)
    out = Path(args.out)
    bscene, _ = build(scene, args.size, args.size, out / "blender")
    bscene.render.engine = "CYCLES"
    c = configure(bscene)
    volume = bpy.data.volumes[0]
    notes = [f"Blender {bpy.app.version_string}, Cycles on the CPU ({bscene.render.threads} threads)",
             "volume_max_steps = 4096 per ray; step = volume_step_rate x voxel size (Cycles' own rule)",
             f"volume grid precision {volume.render.precision!r}; LUT image half precision "
             f"{bpy.data.images['volray_lut'].use_half_precision}",
             "time: render call minus the same render at 1 % resolution (sync, grid build, write); "
             "frame_time: the whole render call with the EXR write; each run its own seed"]
    exr = out / f"cycles_{scene.name}.exr"
    c.samples, c.volume_biased = 1, True
    first, _ = render_timed(bscene, exr)  # warm-up: kernel load, first sync
    notes.append(f"first render (kernel load, first sync): {first:.2f} s")
    records = []
    for setting in settings_list(args.quick):
        biased, rate, spp = setting
        times, sync, paths = measure(bscene, c, setting, max(1, min(args.runs, 3)), exr, out, scene.name)
        rec = record("cycles", scene.name, f"cycles {'marched' if biased else 'unbiased'}",
                     {"volume_biased": biased, "volume_step_rate": rate, "samples": spp,
                      "step_voxels": rate if biased else None}, ray_cast_times(times, sync),
                     args.size, args.size, paths[0],
                     extra={"frame_time": timing_stats(times), "sync_seconds": sync,
                            "noise_image_path": str(paths[1]), "first_frame_seconds": first})
        records.append(rec)
        print(f"cycles {rec['method']} rate {rate:g} spp {spp}: {np.median(times):.3f} s (sync {sync:.3f} s)",
              flush=True)
    info = {"summary": "Blender Cycles (CPU path tracer) rendering the same volume as a Blender Volume object "
                       "(OpenVDB grid written with the bundled openvdb, FULL precision) with an emission + "
                       "absorption material driven by the baked LUT as a float image texture.", "notes": notes}
    write(out, "cycles", scene.name, records, info)
    return 0


if __name__ == "__main__":
    sys.exit(main())
