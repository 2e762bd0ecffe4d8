"""``./volray demo``: render the bundled CT phantom through VolRay's engine to EXR and PNG.

Runs in the bpy module, in background mode, through ``bpy.ops.render.render()`` exactly
like a user's F12 / batch render. Exit code 0 on success, 1 with a message on failure.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from volray.addon.io import tf_json

ROOT = Path(__file__).resolve().parents[1]


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="volray demo", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "out"), help="output folder (default: out/)")
    parser.add_argument("--size", type=int, default=512, help="image width and height in pixels (default 512)")
    parser.add_argument("--tf", default=str(ROOT / "samples" / "phantom_ct_tf.json"),
                        help="transfer function: a VolRay TF JSON file or a preset name (default: the sample's TF)")
    return parser.parse_args(argv)


def load_tf(spec: str):
    from volray.addon.core import transfer_function

    if spec in transfer_function.PRESETS:
        return transfer_function.preset(spec)
    return tf_json.load_json(spec)


def build_scene(bpy, volray, sample: Path, size: int, tf):
    from volray.addon.blender import objects

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    obj = objects.create_volume_object(scene.collection, "Phantom", str(sample), {},
                                       tf_json=tf_json.to_json(tf))
    obj.volray.shading = True
    centre, radius = _bounds_sphere(obj)
    cam_data = bpy.data.cameras.new("Camera")
    cam_data.lens = 50.0
    cam_data.clip_start = radius * 0.05
    cam_data.clip_end = radius * 20.0
    camera = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(camera)
    distance = radius / math.tan(cam_data.angle / 2.0) * 0.8
    direction = (0.55, -0.75, 0.35)
    norm = math.sqrt(sum(d * d for d in direction))
    from mathutils import Vector

    camera.location = Vector(centre) + Vector(direction) * (distance / norm)
    camera.rotation_euler = (Vector(centre) - camera.location).to_track_quat("-Z", "Y").to_euler()
    scene.camera = camera
    add_cutaway(bpy, scene, obj, Vector(centre), Vector(direction))
    scene.render.engine = "VOLRAY"
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True
    scene.view_settings.view_transform = "Standard"
    scene.volray.jitter = True  # seeded by frame: deterministic, no wood-grain rings
    return scene


def add_cutaway(bpy, scene, obj, centre, towards_camera):
    """A clip plane (an Empty) through the centre, turned away from the camera: one near quarter is cut away, so the
    inside shows beside the shaded outside. Its local Z axis points to the side kept."""
    from mathutils import Vector

    empty = bpy.data.objects.new("Cut-away", None)
    empty.empty_display_type = "SINGLE_ARROW"
    empty.location = centre
    empty.rotation_mode = "QUATERNION"
    side = towards_camera.cross(Vector((0.0, 0.0, 1.0))).normalized()  # horizontal, across the view
    empty.rotation_quaternion = (side - 0.6 * towards_camera.normalized()).to_track_quat("Z", "Y")
    scene.collection.objects.link(empty)
    entry = obj.volray.clip_objects.add()
    entry.object, entry.keep = empty, "inside"


def _bounds_sphere(obj):
    from mathutils import Vector

    corners = [obj.matrix_world @ Vector(c) for c in obj.bound_box]
    centre = sum(corners, Vector()) / 8.0
    return tuple(centre), max((c - centre).length for c in corners)


def render(bpy, scene, exr: Path, png: Path):
    settings = scene.render.image_settings
    settings.file_format = "OPEN_EXR"
    settings.color_mode = "RGBA"
    settings.color_depth = "32"
    scene.render.filepath = str(exr)
    bpy.ops.render.render(write_still=True)
    settings.file_format = "PNG"
    settings.color_mode = "RGBA"
    settings.color_depth = "8"
    bpy.data.images["Render Result"].save_render(str(png), scene=scene)


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    start = time.perf_counter()
    import bpy

    from samples.phantom import ensure_phantom
    from tools.volray_dev import registered_extension

    volray = registered_extension()
    from volray.addon.blender import session

    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    sample = ensure_phantom(out / "samples")
    try:
        tf = load_tf(args.tf)
    except (OSError, ValueError) as exc:
        print(f"volray demo: cannot use transfer function {args.tf!r}: {exc}", file=sys.stderr)
        return 1
    scene = build_scene(bpy, volray, sample, args.size, tf)
    exr, png = out / "demo.exr", out / "demo.png"
    for stale in (exr, png):
        stale.unlink(missing_ok=True)
    render(bpy, scene, exr, png)
    last = session.current().last_render
    if last.errors or not exr.exists():
        reason = "; ".join(last.errors) or "no EXR was written"
        print(f"volray demo: render failed: {reason}", file=sys.stderr)
        return 1
    stats = last.stats
    total = time.perf_counter() - start
    print(f"VolRay demo: {sample.name} ({stats['width']}x{stats['height']}, step {scene.volray.step_voxels} voxel)")
    print(f"  EXR: {exr}")
    print(f"  PNG: {png}")
    print(f"  ray casting: {stats['seconds']:.3f} s, {stats['samples']:,} samples, "
          f"{stats['samples'] / stats['seconds'] / 1e6:.1f} M samples/s; whole demo {total:.2f} s")
    if stats["truncated_rays"]:
        print(f"  warning: {stats['truncated_rays']} rays were truncated at the step limit")
    return 0


def run() -> int:
    """main() with every failure turned into one clear line (VOLRAY_DEBUG=1 shows the traceback)."""
    import os
    import traceback

    try:
        return main()
    except Exception as exc:  # the demo's promise: exit 1 with a message, never a bare traceback
        if os.environ.get("VOLRAY_DEBUG"):
            traceback.print_exc()
        print(f"volray demo: failed: {type(exc).__name__}: {exc} (VOLRAY_DEBUG=1 shows the traceback)",
              file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(run())
