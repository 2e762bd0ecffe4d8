"""What a viewport redraw costs (issue 15), before and after the GPU-resident path, at 1280 x 720.

    ./volray python -m tools.bench.viewport [--size 1280x720] [--runs 5] [--out docs/bench/viewport.json]

Scenes: the CT phantom (``samples/phantom.py``) and a 256^3 float32 smooth volume, each a VolRay object seen by
a camera, in Rendered mode and as the Solid-mode overlay behind a mesh (a cube in front of part of the volume).

* **before** (the read-back path this issue replaced, run here from the same building blocks): ray casting with
  ``raycast.render_frame`` (draw + colour and aux read-backs), the colour uploaded again as an RGBA16F texture,
  and for the overlay the viewport's depth read back and uploaded as a texture;
* **after**: ``viewport.render_view`` at full quality (settled: a redraw of an unchanged view) and the first
  redraw after a view change (the level progressive refinement picks for the frame budget, 1/30 s, once the
  full frame's time is learnt), the frame's texture drawn as it is.

Each redraw draws into an offscreen target standing in for the viewport. The after path never reads back, so
to time its parts the benchmark waits for the GPU with one-pixel reads of the frame's texture and of the
offscreen target (the viewport itself does not). Medians of ``--runs`` after a warm-up; shader compiles and
uploads happen before.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def _smooth_volume(n=256, seed=4):
    from .scenes import band_limited_noise

    return band_limited_noise((n, n, n), seed=seed, scale=8.0).astype(np.float32)


def _scene(bpy, name, width, height):
    """A fresh scene with one VolRay object (``name``: phantom or smooth256), a camera, and a cube before it."""
    from mathutils import Vector

    from samples.phantom import ensure_phantom
    from volray.addon.blender import objects
    from volray.addon.core import transfer_function as tfm
    from volray.addon.io import tf_json

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    if name == "phantom":
        path = ensure_phantom(ROOT / "out" / "samples")
        tf = tf_json.load_json(str(ROOT / "samples" / "phantom_ct_tf.json"))
    else:
        path = ROOT / "out" / "bench" / "smooth256.nhdr"
        if not path.exists():
            from samples.phantom import write_nrrd

            write_nrrd(path.parent, "smooth256", _smooth_volume(), (1.0, 1.0, 1.0))
        tf = tfm.TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.002), (0.5, 0.01), (0.7, 0.05),
                                                                     (1.0, 0.2)), colormap="viridis",
                                  ref_length=1.0, ref_unit="voxel")
    obj = objects.create_volume_object(scene.collection, "Volume", str(path), {}, tf_json=tf_json.to_json(tf))
    corners = np.array([list(v) for v in obj.bound_box])
    centre, radius = corners.mean(axis=0), np.linalg.norm(corners.max(0) - corners.min(0)) / 2
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    camera.location = Vector(centre) + Vector((0.6, -2.2, 0.9)) * radius
    camera.rotation_euler = (Vector(centre) - camera.location).to_track_quat("-Z", "Y").to_euler()
    camera.data.clip_end = 10 * radius
    scene.collection.objects.link(camera)
    scene.camera = camera
    bpy.ops.mesh.primitive_cube_add(size=radius * 0.5, location=tuple(Vector(centre) + Vector((0, -0.6, 0)) * 1.0))
    scene.render.resolution_x, scene.render.resolution_y = width, height
    bpy.context.view_layer.update()
    return scene


def _wait(offscreen):
    """The benchmark's sync point: a one-pixel read of the stand-in viewport (not done by the viewport)."""
    import gpu

    with offscreen.bind():
        gpu.state.active_framebuffer_get().read_color(0, 0, 1, 1, 4, 0, "FLOAT")


def _before(bpy, view, projection, width, height, offscreen, overlay, phases):
    """The read-back path: render_frame, the colour uploaded again, and (overlay) the viewport's depth read back
    and uploaded (the meshes' depth stands in for the depth Blender drew)."""
    import gpu

    from volray.addon.blender import scene_draw, scene_meshes, session, viewport
    from volray.addon.render import mesh_pass, textures

    depsgraph = bpy.context.evaluated_depsgraph_get()
    depth_texture, copies = None, 0.0
    if overlay:  # the viewport's depth buffer holds the meshes Blender drew: here, the mesh pass draws them
        meshes = mesh_pass.draw_meshes(scene_meshes.collect_meshes(depsgraph), view, projection, width, height,
                                       session.current().mesh_cache())
        _wait_texture(meshes.color)
        start = time.perf_counter()
        _rgba, depth = mesh_pass.read_meshes(meshes)
        depth_texture = textures.upload_scene_depth(depth)
        copies = time.perf_counter() - start
    start = time.perf_counter()
    frame = scene_draw.draw_scene_items(depsgraph, view, projection, width, height, True, depth_texture)
    cast = time.perf_counter() - start
    t = time.perf_counter()
    pixels = np.ascontiguousarray(frame.color, dtype=np.float32).ravel()
    texture = gpu.types.GPUTexture((width, height), format="RGBA16F",
                                   data=gpu.types.Buffer("FLOAT", pixels.size, pixels))
    copies += time.perf_counter() - t
    t = time.perf_counter()
    with offscreen.bind():
        viewport._draw_frame_texture(None, depsgraph.scene, texture)
    _wait(offscreen)
    draw = time.perf_counter() - t
    read_back = sum(frame.stats["phase_seconds"].get(k, 0.0) for k in ("read_aux", "copy"))
    phases.append({"ray_casting": cast - read_back, "copies": copies + read_back, "draw": draw,
                   "total": cast + copies + draw})


def _wait_texture(texture):
    import gpu

    framebuffer = gpu.types.GPUFrameBuffer(color_slots=(texture,))
    with framebuffer.bind():
        framebuffer.read_color(0, 0, 1, 1, 4, 0, "FLOAT")


def _after(bpy, view, projection, width, height, offscreen, overlay, phases, key):
    """One viewport redraw on the GPU path; returns True while refinement goes on."""
    from volray.addon.blender import viewport

    depsgraph = bpy.context.evaluated_depsgraph_get()
    start = time.perf_counter()
    frame, level, more = viewport.render_view(depsgraph, view, projection, width, height, key, overlay)
    _wait_texture(frame.color)
    cast = time.perf_counter() - start
    t = time.perf_counter()
    with offscreen.bind():
        viewport._draw_frame_texture(None, depsgraph.scene, frame.color)
    _wait(offscreen)
    draw = time.perf_counter() - t
    phases.append({"ray_casting": cast, "copies": 0.0, "draw": draw, "total": cast + draw,
                   "level": [level.stride, level.step_scale]})
    return more


def _settle(bpy, view, projection, width, height, offscreen, overlay, key):
    while _after(bpy, view, projection, width, height, offscreen, overlay, [], key):
        pass


def _nudge(angle):
    """A small turn of the view about its vertical axis."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s, 0.0], [0.0, 1.0, 0.0, 0.0], [-s, 0.0, c, 0.0], [0.0, 0.0, 0.0, 1.0]])


def _median(rows, key):
    return statistics.median(r[key] for r in rows)


def measure(bpy, scene, name, width, height, runs, overlay):
    """Inside a GPU context (the scene was made before: a GPU job must not load or build scenes)."""
    import gpu

    from volray.addon.blender import session
    from volray.addon.blender.engine import camera_matrices

    depsgraph = bpy.context.evaluated_depsgraph_get()
    view, projection = camera_matrices(depsgraph, scene.camera, width, height)
    offscreen = gpu.types.GPUOffScreen(width, height)
    before, settled, first = [], [], []
    for _ in range(2):  # warm-up: compiles, uploads, tables
        _before(bpy, view, projection, width, height, offscreen, overlay, [])
    session.current().refinements.clear()
    key = ("bench", name, overlay)
    for _ in range(2):  # settle twice: the chain's redraws teach refinement the full frame's time
        _settle(bpy, view, projection, width, height, offscreen, overlay, key)
        _settle(bpy, view @ _nudge(1e-3), projection, width, height, offscreen, overlay, key)
    _settle(bpy, view, projection, width, height, offscreen, overlay, key)
    for run in range(runs):
        _before(bpy, view, projection, width, height, offscreen, overlay, before)
        _after(bpy, view, projection, width, height, offscreen, overlay, settled, key)  # unchanged: full quality
        moved = view @ _nudge(1e-3 * (run + 2))  # a view change: refinement restarts at the level that fits
        if _after(bpy, moved, projection, width, height, offscreen, overlay, first, key):
            _settle(bpy, moved, projection, width, height, offscreen, overlay, key)
        _settle(bpy, view, projection, width, height, offscreen, overlay, key)
    offscreen.free()
    out = {"scene": name, "mode": "overlay" if overlay else "rendered", "width": width, "height": height,
           "runs": runs}
    for label, rows in (("before", before), ("after_settled", settled), ("after_first_redraw", first)):
        out[label] = {k: _median(rows, k) for k in ("ray_casting", "copies", "draw", "total")}
    out["after_first_redraw"]["level"] = first[-1]["level"]
    out["first_redraw_share_of_full"] = out["after_first_redraw"]["total"] / out["after_settled"]["total"]
    out["settled_speedup_vs_before"] = out["before"]["total"] / out["after_settled"]["total"]
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", default="1280x720")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "bench" / "viewport.json")
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.size.lower().split("x"))
    for path in (ROOT, ROOT / "tests" / "support"):
        if str(path) not in sys.path:
            sys.path.insert(0, str(path))
    import bpy
    from gpu_harness import run_on_gpu

    from tools.volray_dev import registered_extension

    registered_extension()
    import os

    load_start = os.getloadavg()
    results = []
    for name in ("phantom", "smooth256"):
        scene = _scene(bpy, name, width, height)
        for overlay in (False, True):
            row = run_on_gpu(lambda name=name, overlay=overlay, scene=scene: measure(bpy, scene, name, width, height,
                                                                                     args.runs, overlay))
            results.append(row)
            b, s, f = row["before"], row["after_settled"], row["after_first_redraw"]
            print(f"{name:9s} {row['mode']:8s} before {b['total'] * 1e3:7.1f} ms (cast {b['ray_casting'] * 1e3:6.1f}, "
                  f"copies {b['copies'] * 1e3:6.1f}, draw {b['draw'] * 1e3:5.1f}) | after settled "
                  f"{s['total'] * 1e3:7.1f} ms | first redraw {f['total'] * 1e3:6.1f} ms at level {f['level']} "
                  f"= {row['first_redraw_share_of_full']:.2f} of full", flush=True)
    from tools.bench.runner import machine_info

    args.out.parent.mkdir(parents=True, exist_ok=True)
    machine = {**machine_info(), "loadavg_start": list(load_start), "loadavg_end": list(os.getloadavg())}
    args.out.write_text(json.dumps({"machine": machine, "command": "./volray python -m tools.bench.viewport "
                                    + " ".join(argv or sys.argv[1:]), "results": results}, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
