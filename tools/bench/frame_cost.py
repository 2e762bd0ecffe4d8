"""What a frame costs besides its samples (issue 19): frame time at step 2 and step 1 voxel, interleaved.

    ./volray python -m tools.bench.frame_cost [--sizes 128,512] [--scenes issue,mri] [--runs 5]
                                             [--baseline OLD_RAYCAST.py] [--out out/bench/frame_cost.json]

A frame without fixed cost takes twice as long when its samples double. Per scene and image size this times
``raycast.render_frame`` (draw and read-back, which waits for the GPU) at step 2 and step 1 voxel, frames of the
two steps alternating (so a machine whose load changes slows both alike), a warm-up frame each, then the median
of ``--runs``; it prints the ratio, the samples' ratio, the process CPU time (all threads) and the frame's own
phase breakdown (``FrameResult.stats['phase_seconds']``). Shader compile and upload happen before, apart.

``--baseline FILE`` times another ``raycast.py`` (an older one: ``git show REV:addon/render/raycast.py > FILE``)
in the same rounds, loaded as a sibling module, so before and after are measured side by side.

Scenes: ``issue`` is the issue's case (a 180 x 220 x 180 uint8 smooth volume, camera in front, a semi-opaque
TF); ``mri`` is the benchmark's real-data scene (``scenes.py``: its camera and TF).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def issue_scene():
    """The issue's volume: 180 x 220 x 180 uint8, smooth, unit voxels; front camera; semi-opaque TF."""
    from volray.addon.core.camera import look_at, perspective_matrix
    from volray.addon.core.transfer_function import TransferFunction
    from volray.addon.core.volume import index_to_object_matrix, texture_to_index_matrix

    from .scenes import band_limited_noise

    array = np.clip(band_limited_noise((180, 220, 180), seed=2, scale=6.0) * 255.0, 0, 255).astype(np.uint8)
    t2w = index_to_object_matrix((1.0, 1.0, 1.0)) @ texture_to_index_matrix(array.shape)
    tf = TransferFunction(domain=(0.0, 255.0), opacity_points=((0.0, 0.0), (0.25, 0.0), (0.4, 0.02), (0.62, 0.3),
                                                               (1.0, 0.5)), colormap="viridis", ref_length=1.0,
                          ref_unit="voxel")
    centre = (t2w @ np.array([0.5, 0.5, 0.5, 1.0]))[:3]
    view = look_at(centre + np.array([0.0, -450.0, 0.0]), centre, up=(0.0, 0.0, 1.0))

    def camera(width, height):
        return view, perspective_matrix(0.6, width / height, 200.0, 800.0)

    return array, t2w, tf, 1.0, camera


def mri_scene():
    from .scenes import make_scene, scene_camera

    scene = make_scene("mri")
    return scene.array, scene.texture_to_world, scene.tf, scene.voxel_size, lambda w, h: scene_camera(scene, w, h)


def load_baseline(path):
    spec = importlib.util.spec_from_file_location("volray.addon.render._baseline_raycast", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def measure(scene_name, sizes, runs, baseline):
    from volray.addon.render import draw_items, raycast
    from volray.addon.render.params import MarchSettings

    array, t2w, tf, voxel, camera = issue_scene() if scene_name == "issue" else mri_scene()
    rows = []
    for size in sizes:
        view, proj = camera(size, size)
        items = {step: draw_items.make_draw_item(array, t2w, tf, step_world=step * voxel, voxel_size=voxel)
                 for step in (2.0, 1.0)}
        # One cache per step: each step's frame finds what it left (the steady state of repeated frames), although
        # the two steps alternate.
        caches = {id(item): raycast.FrameCache() for item in items.values()}

        def new(it, m, view=view, proj=proj, size=size, caches=caches):
            return raycast.render_frame([it], view, proj, size, size, m, cache=caches[id(it)])

        def old(it, m, view=view, proj=proj, size=size):
            return baseline.render_frame([it], view, proj, size, size, m)

        impls = {"new": new, **({"baseline": old} if baseline is not None else {})}
        wall, cpu, phases, samples = {}, {}, {}, {}
        for rnd in range(runs + 1):  # round 0 is the warm-up
            for step, item in items.items():
                march = MarchSettings(step * voxel)
                for name, frame in impls.items():
                    c0, w0 = time.process_time(), time.perf_counter()
                    result = frame(item, march)
                    w1, c1 = time.perf_counter(), time.process_time()
                    if rnd == 0:
                        continue
                    wall.setdefault((name, step), []).append(w1 - w0)
                    cpu.setdefault((name, step), []).append(c1 - c0)
                    samples[name, step] = result.total_samples
                    for phase, seconds in result.stats.get("phase_seconds", {}).items():
                        phases.setdefault((name, step), {}).setdefault(phase, []).append(seconds)
        for name in impls:
            row = {"scene": scene_name, "size": size, "impl": name, "runs": runs}
            for step in (2.0, 1.0):
                key = f"step{step:g}"
                laps = phases.get((name, step), {})
                row[key] = {"wall_ms": statistics.median(wall[name, step]) * 1e3,
                            "cpu_ms": statistics.median(cpu[name, step]) * 1e3, "samples": samples[name, step],
                            "phases_ms": {p: statistics.median(v) * 1e3 for p, v in laps.items()}}
            row["time_ratio"] = row["step1"]["wall_ms"] / row["step2"]["wall_ms"]
            row["cpu_ratio"] = row["step1"]["cpu_ms"] / row["step2"]["cpu_ms"]
            row["samples_ratio"] = row["step1"]["samples"] / row["step2"]["samples"]
            rows.append(row)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="tools.bench.frame_cost", description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="128,512")
    p.add_argument("--scenes", default="issue,mri")
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--baseline", default="", help="another raycast.py to time in the same rounds")
    p.add_argument("--out", default=str(ROOT / "out" / "bench" / "frame_cost.json"))
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from tools.volray_dev import gpu_bench_session

    run_on_gpu = gpu_bench_session()
    baseline = load_baseline(args.baseline) if args.baseline else None
    sizes = [int(s) for s in args.sizes.split(",") if s]
    load_start = os.getloadavg()
    rows = []
    for scene in [s for s in args.scenes.split(",") if s]:
        rows += run_on_gpu(lambda scene=scene: measure(scene, sizes, args.runs, baseline))
    gl = run_on_gpu(lambda: __import__("gpu").platform.renderer_get())
    command = "./volray python -m tools.bench.frame_cost " + " ".join(sys.argv[1:] if argv is None else argv)
    result = {"rows": rows, "gl_renderer": gl, "loadavg_start": list(load_start),
              "loadavg_end": list(os.getloadavg()), "command": command}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))
    for r in rows:
        a, b = r["step2"], r["step1"]
        print(f"{r['scene']:5s} {r['size']:4d} {r['impl']:8s} step 2 {a['wall_ms']:8.2f} ms (cpu {a['cpu_ms']:8.2f}) "
              f"step 1 {b['wall_ms']:8.2f} ms (cpu {b['cpu_ms']:8.2f})  ratio {r['time_ratio']:.2f} "
              f"(cpu {r['cpu_ratio']:.2f}, samples {r['samples_ratio']:.2f})")
        for key in ("step2", "step1"):
            if r[key]["phases_ms"]:
                print("      " + key + ": " + ", ".join(f"{k} {v:.2f}" for k, v in r[key]["phases_ms"].items()))
    print(f"load average {result['loadavg_start']} -> {result['loadavg_end']}; wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
