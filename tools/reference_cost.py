"""What the float64 composite reference costs on a benchmark scene: time, samples, pieces, peak memory, convergence.

    ./volray python -m tools.reference_cost ct --size 128 [--stride 1] [--json out/ref_cost.json]

One scene per process (the peak resident size is the process's: ``resource.getrusage``). The reference is
``addon.core.reference.render_rays_reference`` with its default settings (tolerance 1e-7) over the scene's
benchmark camera (``tools/bench/scenes.py``), the same table the GPU samples.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.reference_cost", description=__doc__.splitlines()[0])
    parser.add_argument("scene", help="a scene of tools/bench/scenes.py (box, ramp, sphere, smoke, ct, sharp, mri)")
    parser.add_argument("--size", type=int, default=128, help="image width and height (default 128)")
    parser.add_argument("--stride", type=int, default=1, help="integrate every stride-th pixel of each axis")
    parser.add_argument("--json", type=Path, help="also write the result here")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from tools.volray_dev import load_extension

    load_extension()
    from tools.bench.scenes import make_scene, scene_camera
    from volray.addon.core.camera import pixel_rays
    from volray.addon.core.reference import render_rays_reference

    scene = make_scene(args.scene)
    origins, dirs = pixel_rays(*scene_camera(scene, args.size, args.size), args.size, args.size)
    origins, dirs = origins[::args.stride, ::args.stride], dirs[::args.stride, ::args.stride]
    lut = scene.lut()
    wall, cpu = time.perf_counter(), time.process_time()
    _, info = render_rays_reference(scene.array, scene.texture_to_world, lut.lookup, origins, dirs)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    result = {"scene": args.scene, "size": args.size, "stride": args.stride, "seconds": round(wall, 2),
              "cpu_seconds": round(cpu, 2), "rays_hit": info.rays_hit, "samples": info.samples,
              "pieces": info.pieces, "evaluations": info.evaluations,
              "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
              "converged": info.converged, "error_estimate": info.error_estimate, "max_change": info.max_change,
              "tolerance": info.tolerance, "substeps": info.substeps}
    print(json.dumps(result))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
