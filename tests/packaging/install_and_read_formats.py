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


def _sibling(name: str):
    """A script of this folder, loaded by path (the script runs with -P: its folder is not on sys.path, so the
    checkout cannot stand in for the installed extension)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(zip_path, out_dir, volumes):
    user = Path(os.environ["BLENDER_USER_RESOURCES"])
    finder = OnlyTheExtensionsWheels(user)
    sys.meta_path.insert(0, finder)
    summary = {"preloaded": [name for name in BUNDLED if name in sys.modules]}
    import bpy

    result, commands = _sibling("install_and_command").install_extension(bpy, zip_path)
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
