"""The viewport's first image of a large volume once its pyramid is cached (issue 20), measured in a fresh process.

    ./volray python -m tools.bench.viewport_preview RAW --shape X,Y,Z [--dtype uint8] [--size 1280x720]
                                                    [--out docs/bench/viewport_preview.json]

1. A first process imports the raw file (``import_volume``: one streaming pass that also stores the resolution
   pyramid beside the data, or under ``$VOLRAY_CACHE_DIR``), adds a camera and saves a .blend.
2. A second, fresh process opens that .blend and times ``viewport.render_view`` once, the first redraw after
   opening: the refinement level for an unknown frame time is the coarsest, and it draws the cached pyramid level
   (``render.preparation.preview_level``), not the data. The time runs from the call until a one-pixel read of
   the frame's texture says the GPU is done (the viewport itself never reads back). Peak memory of that process
   comes from ``resource.getrusage``.

Generate a test volume with ``python -m tools.bench.large_volumes`` (its files go under /tmp/volray_large).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

_IMPORT = """
import sys, time, json
sys.path[:0] = [{root!r}, {support!r}]
import bpy
from tools.volray_dev import registered_extension
registered_extension()
from mathutils import Vector
from volray.addon.blender.importer import import_volume
bpy.ops.wm.read_homefile(use_empty=True)
start = time.perf_counter()
obj = import_volume({raw!r}, raw_options={{"shape": {shape!r}, "dtype": {dtype!r}}})
seconds = time.perf_counter() - start
centre = obj.matrix_world @ Vector([sum(v[i] for v in obj.bound_box) / 8 for i in range(3)])
radius = max(obj.dimensions) * 0.9
cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
bpy.context.scene.collection.objects.link(cam)
cam.location = centre + Vector((0.0, -2.0, 0.8)) * radius
cam.rotation_euler = (centre - cam.location).to_track_quat("-Z", "Y").to_euler()
cam.data.clip_end = 20 * radius
bpy.context.scene.camera = cam
bpy.ops.wm.save_as_mainfile(filepath={blend!r})
print(json.dumps({{"import_seconds": seconds}}))
"""

_FIRST_REDRAW = """
import sys, time, json, resource
sys.path[:0] = [{root!r}, {support!r}]
import bpy
from tools.volray_dev import registered_extension
registered_extension()
opened = time.perf_counter()
bpy.ops.wm.open_mainfile(filepath={blend!r})
from gpu_harness import run_on_gpu
from volray.addon.blender import session, viewport
from volray.addon.blender.engine import camera_matrices
scene = bpy.context.scene

def job():
    import gpu
    depsgraph = bpy.context.evaluated_depsgraph_get()
    view, projection = camera_matrices(depsgraph, scene.camera, {width}, {height})
    before = session.current().resources.build_counts.get("pyramid_level", 0)
    start = time.perf_counter()
    frame, level, _more = viewport.render_view(depsgraph, view, projection, {width}, {height}, "preview", False)
    framebuffer = gpu.types.GPUFrameBuffer(color_slots=(frame.color,))
    with framebuffer.bind():
        framebuffer.read_color(0, 0, 1, 1, 4, 0, "FLOAT")  # the benchmark's wait for the GPU
    return {{"first_redraw_seconds": time.perf_counter() - start, "level": [level.stride, level.step_scale],
            "image": [frame.width, frame.height],
            "from_pyramid": session.current().resources.build_counts.get("pyramid_level", 0) > before}}

result = run_on_gpu(job)
result["open_to_first_image_seconds"] = time.perf_counter() - opened
result["peak_rss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps(result))
"""


def _run(code: str) -> dict:
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(done.stderr[-3000:])
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("raw", type=Path)
    parser.add_argument("--shape", required=True, help="X,Y,Z voxels")
    parser.add_argument("--dtype", default="uint8")
    parser.add_argument("--size", default="1280x720")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "bench" / "viewport_preview.json")
    args = parser.parse_args(argv)
    shape = tuple(int(v) for v in args.shape.split(","))
    width, height = (int(v) for v in args.size.lower().split("x"))
    paths = {"root": str(ROOT), "support": str(ROOT / "tests" / "support")}
    with tempfile.TemporaryDirectory(prefix="volray_preview_") as tmp:
        blend = str(Path(tmp) / "preview.blend")
        imported = _run(_IMPORT.format(raw=str(args.raw.resolve()), shape=shape, dtype=args.dtype, blend=blend,
                                       **paths))
        first = _run(_FIRST_REDRAW.format(blend=blend, width=width, height=height, **paths))
    from tools.bench.runner import machine_info

    record = {"machine": {**machine_info(), "loadavg": list(os.getloadavg())},
              "command": "./volray python -m tools.bench.viewport_preview " + " ".join(argv or sys.argv[1:]),
              "volume": {"file": args.raw.name, "shape_xyz": list(shape), "dtype": args.dtype,
                         "bytes": args.raw.stat().st_size}, "size": [width, height], **imported, **first}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1))
    print(json.dumps({k: v for k, v in record.items() if k != "machine"}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
