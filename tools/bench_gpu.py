"""GPU ray-caster benchmark (issue 4): frame time and samples/s per variant, and what skipping and
early termination save on a sparse volume. A script, not a test.

    ./volray python -m tools.bench_gpu [--size 512] [--runs 5] [--out out/bench/gpu.json]

Timings are medians of ``--runs`` frames after one warm-up frame; shader compilation is timed
apart (the first draw of a variant). "samples" are the volume samples the shader classified
(read back per pixel), so skipped empty space and early termination are credited.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "support"))


def smooth_volume(n: int, seed: int = 1) -> np.ndarray:
    from scenes import smooth_random_volume

    return smooth_random_volume(shape=(n, n, n), seed=seed, scale=n / 12.0)


def sparse_volume(n: int) -> np.ndarray:
    """Smoke-like: a few soft blobs filling ~5 % of the box, zero elsewhere."""
    field = smooth_volume(n, seed=5)
    return np.where(field > 0.75, (field - 0.75) * 4.0, 0.0).astype(np.float32)


def tf_for(kind: str):
    from volray.addon.core.transfer_function import TransferFunction

    if kind == "sparse":
        return TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (0.05, 0.0), (1.0, 0.5)),
                                colormap="inferno", ref_length=1.0, ref_unit="voxel")
    return TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (0.4, 0.0), (0.8, 0.3), (1.0, 0.6)),
                            colormap="viridis", ref_length=1.0, ref_unit="voxel")


def measure(array, tf, mode, features, size, runs, step_voxels=0.5, early_termination=1.0 - 0.5 / 255):
    from gpu_harness import run_on_gpu
    from scenes import camera

    from volray.addon.render import draw_items, raycast
    from volray.addon.render.params import MarchSettings

    n = array.shape[2]
    t2w = np.eye(4)
    voxel = 1.0 / n
    view, proj = camera("outside")
    step = step_voxels * voxel

    def job():
        t0 = time.perf_counter()
        item = draw_items.make_draw_item(array, t2w, tf, step_world=step, voxel_size=voxel, mode=mode,
                                         features=features, isovalue=0.6)
        setup = time.perf_counter() - t0
        march = MarchSettings(step, early_termination=early_termination)
        first = raycast.render_frame([item], view, proj, size, size, march)
        frames = [raycast.render_frame([item], view, proj, size, size, march) for _ in range(runs)]
        return setup, first, frames

    setup, first, frames = run_on_gpu(job)
    seconds = statistics.median(f.seconds for f in frames)
    samples = frames[0].total_samples
    return {"mode": mode, "features": list(features), "volume": f"{n}^3 {array.dtype}", "size": size,
            "step_voxels": step_voxels, "early_termination": early_termination,
            "setup_seconds": round(setup, 4), "compile_seconds": round(first.stats["compile_seconds"], 4),
            "frame_seconds": round(seconds, 4), "samples": samples,
            "msamples_per_second": round(samples / seconds / 1e6, 1), "truncated_rays": frames[0].truncated_rays}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--volumes", default="128,256", help="edge lengths of the cubic test volumes")
    parser.add_argument("--out", default=str(ROOT / "out" / "bench" / "gpu.json"))
    args = parser.parse_args(argv)
    from tools.volray_dev import registered_extension

    registered_extension()
    rows = []
    variants = [("fetch_only", ()), ("composite", ()), ("composite", ("preintegrated",)),
                ("composite", ("shading",)), ("mip", ()), ("average", ()), ("iso", ())]
    for n in (int(v) for v in args.volumes.split(",")):
        dense = smooth_volume(n)
        for mode, features in variants:
            rows.append(measure(dense, tf_for("dense"), mode, features, args.size, args.runs))
            print(json.dumps(rows[-1]), flush=True)
    sparse = sparse_volume(int(args.volumes.split(",")[0]))
    for features, ert in [((), 1.0), ((), 1.0 - 0.5 / 255), (("skipping",), 1.0), (("skipping",), 1.0 - 0.5 / 255),
                          (("skipping", "proxy_start"), 1.0 - 0.5 / 255)]:
        row = measure(sparse, tf_for("sparse"), "composite", features, args.size, args.runs, early_termination=ert)
        row["scene"] = "sparse"
        rows.append(row)
        print(json.dumps(row), flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
