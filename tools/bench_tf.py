"""Benchmark: latency from a TF property change to ready GPU tables, and frame time with/without a change.

    .venv/bin/python tools/bench_tf.py [--runs 15]

Per run: set the Window node's ``hi`` (its update callback validates the tree), evaluate the tree
(``tf_nodes.tree_tf``), bake the LUT at its default size (``TransferFunction.lut_size``, >= 4096 entries, as
drawing does), upload it, build the pre-integration table of that LUT (``draw_items.preintegration_table``:
its prefix integrals, for every step) and upload it (``textures.upload_preintegration``). GPU work
runs inside a throw-away render engine (the only headless GPU context). Then the F12 frame
time (64x64, ``bpy.ops.render.render``) with nothing changed and with a pending window change.
Medians in milliseconds are printed.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=15)
    args = parser.parse_args(argv)

    import bpy
    import numpy as np

    from tools.volray_dev import registered_extension

    registered_extension()
    from volray.addon.blender import objects, session
    from volray.addon.blender import tf_tree as tf_nodes

    bpy.ops.wm.read_factory_settings(use_empty=True)
    folder = Path(tempfile.mkdtemp())
    array = np.linspace(0.0, 100.0, 32 * 32 * 32, dtype=np.float32).reshape(32, 32, 32)
    (folder / "v.raw").write_bytes(array.tobytes())
    (folder / "v.nhdr").write_text("NRRD0004\ntype: float\ndimension: 3\nsizes: 32 32 32\nspacings: 0.03 0.03 0.03\n"
                                   "endian: little\nencoding: raw\ndata file: v.raw\n")
    scene = bpy.context.scene
    obj = objects.create_volume_object(scene.collection, "Vol", str(folder / "v.nhdr"), {})
    bpy.context.view_layer.objects.active = obj
    bpy.ops.volray.tf_tree_new()
    tree = obj.volray.tf_tree
    window = tree.nodes["Window"]

    timings = {k: [] for k in ("property_change", "evaluate", "bake_lut", "upload_lut", "preint_table",
                               "upload_preint", "total")}

    def job():
        from volray.addon.render.draw_items import preintegration_table
        from volray.addon.render.textures import upload_lut, upload_preintegration

        for run in range(args.runs):
            t0 = time.perf_counter()
            window.hi = 90.0 + 0.1 * run  # the update callback validates (evaluates) the tree
            t1 = time.perf_counter()
            tf = tf_nodes.tree_tf(tree)
            t2 = time.perf_counter()
            lut = tf.bake(voxel_size=0.03)
            t3 = time.perf_counter()
            upload_lut(lut.table, lut.domain)
            t4 = time.perf_counter()
            table = preintegration_table(lut)  # the same for every step: a step change builds nothing
            t5 = time.perf_counter()
            upload_preintegration(table)
            t6 = time.perf_counter()
            for key, dt in zip(timings, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5, t6 - t0),
                               strict=True):
                timings[key].append(dt)

    class BenchEngine(bpy.types.RenderEngine):
        bl_idname = "VOLRAY_BENCH"
        bl_label = "VolRay bench"
        bl_use_gpu_context = True
        error = None

        def render(self, depsgraph):
            try:
                job()
            except BaseException as exc:  # re-raised below, outside Blender's render call
                BenchEngine.error = exc

    bpy.utils.register_class(BenchEngine)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.5, -2.5, 0.5)
    cam.rotation_euler = (1.5708, 0.0, 0.0)
    scene.camera = cam
    scene.render.resolution_x = scene.render.resolution_y = 64
    scene.render.resolution_percentage = 100
    scene.render.engine = "VOLRAY_BENCH"
    bpy.ops.render.render()
    if BenchEngine.error is not None:
        raise BenchEngine.error
    bpy.utils.unregister_class(BenchEngine)

    scene.render.engine = "VOLRAY"
    frames = {"frame_unchanged": [], "frame_after_change": []}
    bpy.ops.render.render()  # warm up: upload the volume, compile the shader
    for run in range(args.runs):
        t0 = time.perf_counter()
        bpy.ops.render.render()
        frames["frame_unchanged"].append(time.perf_counter() - t0)
        window.hi = 80.0 + 0.1 * run
        t0 = time.perf_counter()
        bpy.ops.render.render()
        frames["frame_after_change"].append(time.perf_counter() - t0)
    if session.current().last_render.errors:
        raise RuntimeError(session.current().last_render.errors)

    print(f"VolRay TF latency, median of {args.runs} runs (ms):")
    for key, values in {**timings, **frames}.items():
        print(f"  {key:20s} {1000 * statistics.median(values):9.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
