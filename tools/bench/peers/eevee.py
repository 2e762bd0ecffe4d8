"""Peer: Blender EEVEE (Next) rendering the same Volume object and material (see blender_scene.py).

EEVEE integrates volumes in a view-aligned froxel grid: ``volumetric_tile_size`` pixels per froxel
in x and y and ``volumetric_samples`` slices in depth between ``volumetric_start`` and
``volumetric_end`` (set to the volume's depth range, linear distribution), with
``taa_render_samples`` jittered sub-frames. Swept: tile size, slice count (the "volume resolution" and
"step count") and TAA samples. The LUT is interpolated linearly between its two nearest texels in nodes
(``blender_scene.build(manual_linear=True)``: EEVEE's own 'Linear' filter picks random mip levels inside
volumes, which striped the images). Headless, EEVEE runs on the same Mesa llvmpipe OpenGL through
Blender's own background GPU context; the first render (shader compilation) is a warm-up. Times as for
Cycles: ``frame_time`` the whole render call, ``time`` that minus the same render at 1 % resolution.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .common import parse, record, write


def settings_list(quick):
    """``[(tile size, slices, TAA samples)]``: coarse to fine froxels, then TAA sub-frames on the fine ones
    (each jitters the froxel grid, so they average the discretisation out)."""
    if quick:
        return [("8", 64, 1), ("4", 128, 1), ("2", 256, 1), ("2", 256, 8), ("1", 256, 4)]
    return [("8", 64, 1), ("4", 128, 1), ("2", 256, 1), ("1", 256, 1), ("2", 256, 8), ("1", 512, 4)]


def main(argv=None) -> int:
    args = parse(sys.argv[1:] if argv is None else argv, "eevee peer")
    import bpy

    from tools.bench.peers.blender_scene import build, render_timed, sync_seconds
    from tools.bench.peers.cycles import ray_cast_times
    from tools.bench.report import timing_stats
    from tools.bench.scenes import box_geometry, make_scene

    scene = make_scene(args.scene, args.quick)
    out = Path(args.out)
    bscene, cam = build(scene, args.size, args.size, out / "blender", manual_linear=True)
    engines = [e.identifier for e in bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items]
    engine = "BLENDER_EEVEE" if "BLENDER_EEVEE" in engines else "BLENDER_EEVEE_NEXT"
    bscene.render.engine = engine
    e = bscene.eevee
    centre, radius = box_geometry(scene.texture_to_world)
    distance = float(np.linalg.norm(cam["eye"] - centre))
    e.use_volume_custom_range = True
    e.volumetric_start = max(float(cam["near"]), distance - radius)
    e.volumetric_end = distance + radius
    e.volumetric_sample_distribution = 0.0
    e.use_volumetric_shadows = False
    bscene.render.filter_size = 0.0
    notes = [f"engine id {engine!r} (enum: {', '.join(engines)}), Blender {bpy.app.version_string}",
             f"froxel depth range {e.volumetric_start:.3f} .. {e.volumetric_end:.3f} world units (the volume's "
             "bounding sphere), linear slice distribution, no volume shadows, filter size 0",
             "LUT: linear interpolation between the two nearest texels, in nodes (two 'Closest' lookups)",
             "time: render call minus the same render at 1 % resolution (sync, shaders, write); frame_time: the "
             "whole render call with the EXR write",
             f"volume grid precision {bpy.data.volumes[0].render.precision!r}"]
    exr = out / f"eevee_{scene.name}.exr"
    records = []
    first = True
    runs = max(1, min(args.runs, 3))
    for tile, slices, taa in settings_list(args.quick):
        e.volumetric_tile_size = tile
        e.volumetric_samples = slices
        e.taa_render_samples = taa
        if first:
            seconds, _ = render_timed(bscene, exr)  # warm-up: shader compilation
            notes.append(f"first render (shader compilation): {seconds:.1f} s")
            first = False
        sync = sync_seconds(bscene, exr)
        times = []
        for _ in range(runs):
            seconds, rgba = render_timed(bscene, exr)
            times.append(seconds)
        path = out / f"eevee_{scene.name}_t{tile}_s{slices}_a{taa}.npy"
        np.save(path, rgba)
        slice_world = (e.volumetric_end - e.volumetric_start) / slices
        records.append(record("eevee", scene.name, "eevee", {"tile_size": int(tile), "slices": slices,
                                                            "taa_samples": taa, "slice_world": slice_world,
                                                            "step_voxels": slice_world / scene.voxel_size},
                              ray_cast_times(times, sync), args.size, args.size, path,
                              extra={"frame_time": timing_stats(times), "sync_seconds": sync}))
        print(f"eevee tile {tile} slices {slices} taa {taa}: {np.median(times):.3f} s, "
              f"alpha max {rgba[..., 3].max():.3f}", flush=True)
    info = {"summary": "Blender EEVEE (rasteriser; volumes in a view-aligned froxel grid) with the same Volume object "
                       "and emission + absorption material as the Cycles peer, rendered headless on llvmpipe.",
            "notes": notes}
    write(out, "eevee", scene.name, records, info)
    return 0


if __name__ == "__main__":
    sys.exit(main())
