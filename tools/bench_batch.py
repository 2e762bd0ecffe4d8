"""Batch-rendering benchmark: a 36-frame orbit at 512x512 of the sample CT phantom, through ``volray render``.

Measures, on this machine:

* one process: start-up (Python, bpy, extension, scene, first read) apart from the per-frame cost (render call,
  ray casting, EXR write) and the first frame's one-time upload / shader compile;
* the same command on a Dask ``LocalCluster`` (loopback, 2 worker processes with 1 thread each): wall time,
  speed-up over one process, and each worker's start-up; the files are checked to be byte-identical.

    python -m tools.bench_batch [--frames 36] [--size 512] [--out out/bench_batch] [--workers 2]

Prints a table and writes ``bench_batch.json`` in the output folder. Each run is a fresh process (the cost a
user pays); numbers are single runs, not medians: the frame count already averages the per-frame figure.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _render(args, out: Path, extra=()):
    stats = out / "stats.json"
    command = [sys.executable, "-m", "tools.render_cli", str(args.volume), "--tf", "ct_bone", "--camera",
               f"orbit:{args.frames}", "--size", f"{args.size}x{args.size}", "--step", "0.5",  # fixed, as recorded
               "--out", str(out / "f_####.exr"),
               "--stats", str(stats), *extra]
    start = time.perf_counter()
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    if result.returncode != 0:
        raise SystemExit(f"render failed ({result.returncode}):\n{result.stderr[-3000:]}")
    data = json.loads(stats.read_text())
    data["process_wall_seconds"] = wall
    return data


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="bench_batch", description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=36)
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "bench_batch")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from samples.phantom import ensure_phantom

    args.out.mkdir(parents=True, exist_ok=True)
    args.volume = ensure_phantom(args.out / "samples")
    single_dir, dask_dir = args.out / "single", args.out / "dask"
    for folder in (single_dir, dask_dir):
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir()

    single = _render(args, single_dir)
    from distributed import LocalCluster

    cluster_start = time.perf_counter()
    with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster:
        cluster_seconds = time.perf_counter() - cluster_start
        dask = _render(args, dask_dir, ("--scheduler", cluster.scheduler_address))
    identical = all((single_dir / p.name).read_bytes() == p.read_bytes() for p in sorted(dask_dir.glob("*.exr")))
    files = len(list(dask_dir.glob("*.exr")))

    s, d = single["summary"], dask["summary"]
    workers = {}
    for frame in dask["frames"]:
        workers.setdefault(frame["worker"], []).append(frame)
    report = {
        "machine": {"cpus": os.cpu_count(), "renderer": "Mesa llvmpipe (CPU OpenGL)", "python": sys.version.split()[0]},
        "scene": {"volume": args.volume.name, "frames": args.frames, "size": f"{args.size}x{args.size}",
                  "tf": "ct_bone", "mode": "composite", "step_voxels": 0.5, "jitter": True},
        "single_process": {
            "process_wall_seconds": single["process_wall_seconds"], "render_loop_wall_seconds": s["wall_seconds"],
            "frames_per_second": s["frames_per_second"], "startup_seconds": s["startup_seconds"],
            "first_frame_extra_seconds": s["first_frame_extra_seconds"],
            "median_frame_seconds": s["median_frame_seconds"], "median_render_seconds": s["median_render_seconds"],
            "median_raycast_seconds": s["median_raycast_seconds"], "median_write_seconds": s["median_write_seconds"],
            "samples": s["samples"], "samples_per_second_raycast": s["samples_per_second_raycast"]},
        "dask": {
            "workers": d["workers"], "cluster_start_seconds": cluster_seconds,
            "process_wall_seconds": dask["process_wall_seconds"], "frames_per_second": d["frames_per_second"],
            "worker_startup_seconds": sorted(f["startup_seconds"] for f in dask["frames"] if f["startup_seconds"]),
            "frames_per_worker": {w: len(fs) for w, fs in workers.items()},
            "median_frame_seconds": d["median_frame_seconds"],
            "median_raycast_seconds": d["median_raycast_seconds"],
            "speedup_wall": single["process_wall_seconds"] / dask["process_wall_seconds"],
            "speedup_per_frame": s["median_frame_seconds"] / d["median_frame_seconds"] * d["workers"],
            "files_identical_to_single_process": identical and files == args.frames},
    }
    (args.out / "bench_batch.json").write_text(json.dumps(report, indent=1))
    sp, dk = report["single_process"], report["dask"]
    print(f"VolRay batch benchmark: {args.frames}-frame orbit, {args.size}x{args.size}, {args.volume.name}, "
          f"{os.cpu_count()} CPUs, llvmpipe")
    print(f"  one process : {sp['process_wall_seconds']:.1f} s total, {sp['frames_per_second']:.2f} frames/s "
          f"(render loop incl. start-up)")
    print(f"                start-up {sp['startup_seconds']:.2f} s; first-frame upload/compile "
          f"{sp['first_frame_extra_seconds']:.2f} s; per frame {sp['median_frame_seconds']:.3f} s = render "
          f"{sp['median_render_seconds']:.3f} s (ray casting {sp['median_raycast_seconds']:.3f} s) + write "
          f"{sp['median_write_seconds']:.3f} s; {sp['samples_per_second_raycast'] / 1e6:.1f} M samples/s")
    print(f"  Dask x{dk['workers']}     : {dk['process_wall_seconds']:.1f} s total (cluster start "
          f"{dk['cluster_start_seconds']:.1f} s not included), {dk['frames_per_second']:.2f} frames/s; worker "
          f"start-up {', '.join(f'{x:.2f}' for x in dk['worker_startup_seconds'])} s; per frame "
          f"{dk['median_frame_seconds']:.3f} s on each worker; frames per worker "
          f"{list(dk['frames_per_worker'].values())}")
    print(f"  speed-up    : {dk['speedup_wall']:.2f}x wall; per-frame throughput {dk['speedup_per_frame']:.2f}x; "
          f"files identical: {dk['files_identical_to_single_process']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
