"""Run in a fresh bpy process: install the built zip into an empty user folder and read a NIfTI file, a DICOM
folder and an OME-TIFF through the installed extension, with nibabel, pydicom, tifffile and their dependencies
importable only from the wheels the extension installed (the test venv's copies are refused). Each volume is
imported with ``import_volume`` and rendered with the installed ``blender -c volray render`` command. Prints a
JSON summary.

    python -P install_and_read_formats.py ZIP OUT_DIR VOLUME...     (BLENDER_USER_RESOURCES set by the caller)
"""

import importlib.machinery
import json
import os
import sys
from pathlib import Path

BUNDLED = ("nibabel", "pydicom", "tifffile", "packaging", "importlib_resources", "typing_extensions")
MODULE = "bl_ext.user_default.volray"


class OnlyTheExtensionsWheels:
    """A meta-path finder that finds the bundled libraries only under Blender's extension site-packages."""

    def __init__(self, root: Path):
        self.root = root
        self.refused = []

    def find_spec(self, name, path=None, target=None):
        if name not in BUNDLED:
            return None  # submodules follow their package's __path__, which is then the extension's
        sites = sorted(self.root.glob("extensions/.local/lib/python*/site-packages"))
        spec = importlib.machinery.PathFinder.find_spec(name, [str(s) for s in sites]) if sites else None
        if spec is None:
            self.refused.append(name)
            raise ImportError(f"{name}: only the extension's wheels may provide it")
        return spec


def main(zip_path, out_dir, volumes):
    user = Path(os.environ["BLENDER_USER_RESOURCES"])
    finder = OnlyTheExtensionsWheels(user)
    sys.meta_path.insert(0, finder)
    summary = {"preloaded": [name for name in BUNDLED if name in sys.modules]}
    import bpy

    commands = {}
    register = bpy.utils.register_cli_command

    def capture(name, fn):
        commands[name] = fn
        return register(name, fn)

    bpy.utils.register_cli_command = capture
    try:
        result = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                                          enable_on_install=True)
    finally:
        bpy.utils.register_cli_command = register
    summary["install"] = sorted(result)
    summary["module_file"] = getattr(sys.modules.get(MODULE), "__file__", None)
    importer = __import__(MODULE + ".addon.blender.importer", fromlist=["import_volume"])
    summary["imports"], summary["renders"] = [], []
    for k, volume in enumerate(volumes):
        obj = importer.import_volume(volume)
        summary["imports"].append({"name": obj.name, "format": json.loads(obj.volray.read_options or "{}"),
                                   "dimensions": list(obj.dimensions)})
        out = str(Path(out_dir) / f"format_{k}.exr")
        summary["renders"].append([commands["volray"](["render", volume, "--camera", "iso", "--size", "24x24",
                                                       "--out", out]), out])
    summary["libraries"] = {name: getattr(sys.modules.get(name), "__file__", None) for name in BUNDLED}
    summary["refused"] = sorted(set(finder.refused))
    print("SUMMARY " + json.dumps(summary))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3:])
