"""MIP / MinIP / average / isosurface benchmark: error against step and time, for the exact per-cell evaluation
(the default) and the sampled one (the 'sampled' shader feature). A script, not a test.

    ./volray python -m tools.bench_modes [--size 256] [--runs 5] [--modes mip iso] [--out out/bench/modes.json]

Each scene is rendered by the GPU at steps of 2, 1, 1/2, 1/4 and 1/8 voxel with both evaluations, and compared
with the float64 reference (core/reference.py: exact per cell for these modes): max abs error and RMSE of the
linear premultiplied RGBA, in 1/255. Times are the median ray-casting time of ``--runs`` frames after a warm-up
frame (compile and upload apart), on whatever GPU (or llvmpipe) the process gets.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "support"))

STEPS = (2.0, 1.0, 0.5, 0.25, 0.125)


def scenes(n: int):
    """name -> (array, lo, hi): int16 white noise (extrema and crossings between every pair of samples) and a
    smooth band-limited field (what real data looks like to these modes)."""
    from scenes import smooth_random_volume

    noise = np.rint(np.random.default_rng(7).normal(0.0, 300.0, (n, n, n))).astype(np.int16)
    smooth = smooth_random_volume(shape=(n, n, n), seed=2, scale=n / 16.0)
    out = {}
    for name, array in (("int16 noise", noise), ("smooth float32", smooth)):
        lo, hi = (float(x) for x in np.percentile(array, [1.0, 99.0]))
        out[name] = (array, lo, hi)
    return out


def tf_over(lo, hi):
    from volray.addon.core.transfer_function import TransferFunction

    return TransferFunction(domain=(lo, hi), opacity_points=((0.0, 0.0), (1.0, 0.8)), colormap="viridis",
                            ref_length=1.0, ref_unit="voxel")


def camera():
    from volray.addon.core.camera import look_at, perspective_matrix

    return look_at((2.2, -2.6, 1.9), (0.5, 0.5, 0.5)), perspective_matrix(0.55, 1.0, 0.1, 20.0)


def gpu_series(array, tf, mode, isovalue, size, runs):
    """(step, evaluation) -> (image, median seconds, samples) for every step and both evaluations."""
    from gpu_harness import run_on_gpu

    from volray.addon.render import draw_items, raycast
    from volray.addon.render.params import MarchSettings

    view, proj = camera()
    voxel = 1.0 / array.shape[2]

    def job():
        out = {}
        for evaluation, features in (("exact", ()), ("sampled", ("sampled",))):
            for step_voxels in STEPS:
                step = step_voxels * voxel
                item = draw_items.make_draw_item(array, np.eye(4), tf, step_world=step, voxel_size=voxel, mode=mode,
                                                 features=features, isovalue=isovalue)
                march = MarchSettings(step, max_steps=65000)
                first = raycast.render_frame([item], view, proj, size, size, march)
                frames = [raycast.render_frame([item], view, proj, size, size, march) for _ in range(runs)]
                out[step_voxels, evaluation] = (first.color, statistics.median(f.seconds for f in frames),
                                                first.total_samples, first.truncated_rays)
        return out

    return run_on_gpu(job)


def reference_image(array, tf, mode, isovalue, size):
    from volray.addon.core.reference import render_reference

    view, proj = camera()
    start = time.perf_counter()
    image, _ = render_reference(array, np.eye(4), tf.bake(voxel_size=1.0 / array.shape[2]).lookup, view, proj,
                                size, size, mode=mode, isovalue=isovalue)
    return image, time.perf_counter() - start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=256, help="image width = height (default 256)")
    parser.add_argument("--voxels", type=int, default=64, help="volume edge in voxels (default 64)")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--modes", nargs="+", default=["mip", "iso"], choices=["mip", "minip", "average", "iso"])
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "bench" / "modes.json")
    args = parser.parse_args(argv)
    from tools.volray_dev import registered_extension

    registered_extension()
    import gpu

    rows = []
    for scene, (array, lo, hi) in scenes(args.voxels).items():
        tf = tf_over(lo, hi)
        iso = lo + 0.6 * (hi - lo)
        for mode in args.modes:
            ref, ref_seconds = reference_image(array, tf, mode, iso, args.size)
            series = gpu_series(array, tf, mode, iso, args.size, args.runs)
            for (step, evaluation), (image, seconds, samples, truncated) in sorted(series.items()):
                diff = np.abs(image.astype(np.float64) - ref)
                rows.append({"scene": scene, "mode": mode, "evaluation": evaluation, "step_voxels": step,
                             "max_255": round(float(diff.max()) * 255, 3),
                             "rmse_255": round(float(np.sqrt(np.mean(diff**2))) * 255, 4),
                             "frame_seconds": round(seconds, 5), "samples": samples, "truncated_rays": truncated,
                             "reference_seconds": round(ref_seconds, 2)})
                r = rows[-1]
                print(f"{scene:15s} {mode:7s} {evaluation:7s} step {step:5.3f}  max {r['max_255']:8.3f}/255  "
                      f"RMSE {r['rmse_255']:7.4f}/255  {r['frame_seconds'] * 1e3:8.2f} ms", flush=True)
    meta = {"size": args.size, "voxels": args.voxels, "runs": args.runs, "machine": platform.machine(),
            "gpu": f"{gpu.platform.vendor_get()} {gpu.platform.renderer_get()}" if hasattr(gpu, "platform") else "",
            "command": "./volray python -m tools.bench_modes " + " ".join(argv if argv is not None else sys.argv[1:])}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    print(f"wrote {args.out} ({meta['gpu']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
