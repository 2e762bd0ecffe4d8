"""Peer: Blender Cycles (CPU) rendering the scene as a Volume object (see blender_scene.py).

Swept: ray-marched ("biased", ``cycles.volume_biased = True``) volume integration at several step
rates (``volume_step_rate``: step = rate x voxel size) and sample counts, and Cycles' default
unbiased null-scattering integration at several sample counts. Pixel filter: box of width 0.01 px
(point samples at the pixel centre, like VolRay and the reference); no denoising, no adaptive
sampling, fixed seed, no bounces (emission-absorption has no scattering). Time per frame is the
wall time of ``bpy.ops.render.render`` (scene sync, volume grid build and path tracing: what a
batch render pays); the first render is a warm-up.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .common import parse, record, write


def settings_list(quick):
    if quick:
        marched = [(rate, spp) for rate in (1.0, 0.25) for spp in (1, 8)]
        unbiased = [8]
    else:
        marched = [(rate, spp) for rate in (2.0, 1.0, 0.5, 0.25) for spp in (1, 4, 16)]
        unbiased = [1, 4]  # null scattering is ~30x slower per sample here
    return marched, unbiased


def main(argv=None) -> int:
    args = parse(sys.argv[1:] if argv is None else argv, "cycles peer")
    import bpy

    from tools.bench.peers.blender_scene import build, render_timed
    from tools.bench.scenes import make_scene

    scene = make_scene(args.scene, args.quick)
    out = Path(args.out)
    bscene, _ = build(scene, args.size, args.size, out / "blender")
    bscene.render.engine = "CYCLES"
    c = bscene.cycles
    c.device = "CPU"
    c.use_denoising = False
    c.use_adaptive_sampling = False
    c.pixel_filter_type = "BOX"
    c.filter_width = 0.01
    c.seed = 0
    c.max_bounces = 0
    c.volume_bounces = 0
    c.transparent_max_bounces = 8
    c.volume_max_steps = 4096
    bscene.render.threads_mode = "AUTO"
    records = []
    notes = [f"Blender {bpy.app.version_string}, Cycles on the CPU ({bscene.render.threads} threads)",
             "volume_max_steps = 4096 per ray; step = volume_step_rate x voxel size (Cycles' own rule)",
             f"volume grid precision {bpy.data.volumes[0].render.precision!r} (Blender's default, not changed)"]
    marched, unbiased = settings_list(args.quick)
    exr = out / f"cycles_{scene.name}.exr"
    c.samples = 1
    c.volume_biased = True
    render_timed(bscene, exr)  # warm-up: kernel load, first sync
    runs = max(1, min(args.runs, 3))
    for biased, rate, spp in [(True, r, s) for r, s in marched] + [(False, 1.0, s) for s in unbiased]:
        c.volume_biased = biased
        c.volume_step_rate = rate
        c.samples = spp
        times = []
        for _ in range(runs):
            seconds, rgba = render_timed(bscene, exr)
            times.append(seconds)
        name = f"ray-marched rate {rate:g}" if biased else "unbiased (null scattering)"
        path = out / f"cycles_{scene.name}_{'m' if biased else 'u'}{rate:g}_{spp}.npy"
        np.save(path, rgba)
        step = rate if biased else None
        records.append(record("cycles", scene.name, f"cycles {'marched' if biased else 'unbiased'}",
                              {"volume_biased": biased, "volume_step_rate": rate, "samples": spp,
                               "step_voxels": step}, times, args.size, args.size, path))
        print(f"cycles {name} spp {spp}: {np.median(times):.3f} s, alpha max {rgba[..., 3].max():.3f}", flush=True)
    info = {"summary": "Blender Cycles (CPU path tracer) rendering the same volume as a Blender Volume object "
                       "(OpenVDB grid written with the bundled openvdb) with an emission + absorption material "
                       "driven by the baked LUT as an image texture.", "notes": notes}
    write(out, "cycles", scene.name, records, info)
    return 0


if __name__ == "__main__":
    sys.exit(main())
