"""Frame time of a composite multi-channel volume against its channel count (issue 16; docs/DECISIONS.md).

    ./volray python -m tools.bench.channels [--size 256] [--voxels 64] [--runs 7]

Each channel is a float32 smooth-noise volume in a texture of its own (``render.mixture``); one channel is the
plain scalar program. Prints the median frame time per channel count.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def measure(size: int, voxels: int, runs: int) -> dict:
    from scenes import box_transform, camera, smooth_random_volume, smooth_tf, world_voxel

    from volray.addon.render import mixture, raycast
    from volray.addon.render.params import MarchSettings

    view, projection = camera("outside")
    t2w = box_transform()
    volumes = [smooth_random_volume((voxels,) * 3, seed=s) for s in range(4)]
    tf = smooth_tf()
    step = 0.5 * world_voxel(t2w, volumes[0].shape)
    cache, out = raycast.FrameCache(), {}
    for count in (1, 2, 3, 4):
        items = mixture.prepare_mixture_items([(v, tf) for v in volumes[:count]], t2w, step_world=step,
                                              voxel_size=step)
        settings = MarchSettings(step, early_termination=1.0)
        raycast.render_frame(items, view, projection, size, size, settings, cache=cache)  # compile, upload
        times = []
        for _ in range(runs):
            start = time.perf_counter()
            raycast.render_frame(items, view, projection, size, size, settings, cache=cache)
            times.append(time.perf_counter() - start)
        out[count] = sorted(times)[len(times) // 2]
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="tools.bench.channels", description=__doc__.splitlines()[0])
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--voxels", type=int, default=64)
    p.add_argument("--runs", type=int, default=7)
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from tools.volray_dev import gpu_bench_session

    run_on_gpu = gpu_bench_session()
    result = run_on_gpu(lambda: measure(args.size, args.voxels, args.runs))
    for count, seconds in result.items():
        print(f"{count} channel(s): {seconds * 1000:.1f} ms per frame")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
