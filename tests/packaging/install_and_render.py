"""Run in a fresh bpy process: install the built zip with Blender's own operator into a temporary
user repository, enable it, disable and re-enable it, render the phantom, print a JSON summary.

    python install_and_render.py ZIP REPO_ROOT OUT_DIR      (BLENDER_USER_RESOURCES set by the caller)
"""

import json
import sys
from pathlib import Path

# isort: off
import bpy  # first: it puts Blender's own modules such as addon_utils on the path
import addon_utils
# isort: on

MODULE = "bl_ext.user_default.volray"


def main(zip_path, repo_root, out_dir):
    sys.path.insert(0, repo_root)  # only for the sample generator, not for the extension
    from samples.phantom import ensure_phantom

    result = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                                      enable_on_install=True)
    summary = {"install": sorted(result), "enabled": MODULE in bpy.context.preferences.addons}
    addon_utils.disable(MODULE)
    summary["unregistered"] = not hasattr(bpy.types.Object, "volray")
    addon_utils.enable(MODULE, default_set=True)
    summary["re_registered"] = hasattr(bpy.types.Object, "volray")
    volray = sys.modules[MODULE]
    summary["module_file"] = volray.__file__

    from importlib import import_module

    objects = import_module(MODULE + ".addon.blender.objects")
    tfm = import_module(MODULE + ".addon.core.transfer_function")
    tf_json = import_module(MODULE + ".addon.io.tf_json")
    # Not read_factory_settings: that resets the preferences and so disables the extension.
    for other in list(bpy.data.objects):
        bpy.data.objects.remove(other)
    scene = bpy.context.scene
    sample = ensure_phantom(Path(out_dir) / "samples")
    obj = objects.create_volume_object(scene.collection, "Phantom", str(sample), {},
                                       tf_json=tf_json.to_json(tfm.preset("ct_bone")))
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.location = (48.0, -160.0, 40.0)
    cam.rotation_euler = (1.45, 0.0, 0.0)
    scene.collection.objects.link(cam)
    scene.camera = cam
    scene.render.engine = "VOLRAY"
    scene.render.resolution_x = scene.render.resolution_y = 64
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_mode = "RGBA"
    scene.render.filepath = str(Path(out_dir) / "installed.exr")
    bpy.ops.render.render(write_still=True)
    last = import_module(MODULE + ".addon.blender.session").current().last_render
    summary["errors"] = list(last.errors)
    summary["stats"] = {k: v for k, v in last.stats.items() if isinstance(v, (int, float))}
    summary["exr"] = scene.render.filepath
    summary["object"] = obj.name
    print("SUMMARY " + json.dumps(summary))


if __name__ == "__main__":
    main(*sys.argv[-3:])
