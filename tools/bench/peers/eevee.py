"""Peer: Blender EEVEE (Next) rendering the same Volume object and material (see blender_scene.py).

EEVEE integrates volumes in a view-aligned froxel grid: ``volumetric_tile_size`` pixels per froxel
in x and y and ``volumetric_samples`` slices in depth between ``volumetric_start`` and
``volumetric_end`` (set to the volume's depth range, linear distribution), with
``taa_render_samples`` jittered sub-frames. Swept: tile size and slice count (the "volume
resolution" and "step count"). Headless, EEVEE runs on the same Mesa llvmpipe OpenGL through
Blender's own background GPU context; the first render (shader compilation) is a warm-up.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .common import parse, record, write

#: EEVEE samples image textures with mipmaps; inside volumes (no screen derivatives) 'Linear' picked
#: random mip levels in this setup (striped images), so the LUT is read with nearest lookup.
LUT_INTERPOLATION = "Closest"


def settings_list(quick):
    if quick:
        return [("8", 64, 1), ("2", 256, 1)]
    # TAA sub-frames (8 at tile 2, 4 at tile 1 and 512 slices) were measured once: 50-90 s a frame here and
    # no better than tile 1 without them, so the full run leaves them out to stay under ~35 min.
    return [("8", 64, 1), ("4", 128, 1), ("2", 256, 1), ("1", 256, 1), ("1", 512, 1)]


def main(argv=None) -> int:
    args = parse(sys.argv[1:] if argv is None else argv, "eevee peer")
    import bpy

    from tools.bench.peers.blender_scene import build, render_timed
    from tools.bench.scenes import box_geometry, make_scene

    scene = make_scene(args.scene, args.quick)
    out = Path(args.out)
    bscene, cam = build(scene, args.size, args.size, out / "blender", lut_interpolation=LUT_INTERPOLATION)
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
             f"LUT image texture interpolation {LUT_INTERPOLATION!r} (see LUT_INTERPOLATION)",
             "time per frame: wall time of bpy.ops.render.render (includes EEVEE's scene sync)",
             f"volume grid precision {bpy.data.volumes[0].render.precision!r} (Blender's default, not changed)"]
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
        times = []
        for _ in range(runs):
            seconds, rgba = render_timed(bscene, exr)
            times.append(seconds)
        path = out / f"eevee_{scene.name}_t{tile}_s{slices}_a{taa}.npy"
        np.save(path, rgba)
        step = (e.volumetric_end - e.volumetric_start) / slices / scene.voxel_size
        records.append(record("eevee", scene.name, "eevee", {"tile_size": int(tile), "slices": slices,
                                                            "taa_samples": taa, "step_voxels": step},
                              times, args.size, args.size, path))
        print(f"eevee tile {tile} slices {slices} taa {taa}: {np.median(times):.3f} s, "
              f"alpha max {rgba[..., 3].max():.3f}", flush=True)
    info = {"summary": "Blender EEVEE (rasteriser; volumes in a view-aligned froxel grid) with the same Volume object "
                       "and emission + absorption material as the Cycles peer, rendered headless on llvmpipe.",
            "notes": notes}
    write(out, "eevee", scene.name, records, info)
    return 0


if __name__ == "__main__":
    sys.exit(main())
