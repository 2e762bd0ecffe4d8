"""The pure layers import in a Python where Blender's modules cannot be imported.

Every module under ``addon/core/`` and ``addon/io/`` is imported with ``bpy``, ``gpu``, ``bmesh``,
``mathutils`` (and their helpers) made unimportable. There is no allow-list: a new module in
those folders is checked the day it is added, and one that imports bpy fails here.
"""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PURE_FOLDERS = ("addon/core", "addon/io")
BLOCKED = ("bpy", "gpu", "bmesh", "mathutils", "bpy_extras", "gpu_extras", "nodeitems_utils", "addon_utils")


def pure_modules() -> list[str]:
    names = []
    for folder in PURE_FOLDERS:
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            names.append(".".join(("volray", *parts)))
    return names


def import_blocked(modules: list[str]) -> subprocess.CompletedProcess:
    code = ("import sys\n"
            f"for blocked in {BLOCKED!r}:\n"
            "    sys.modules[blocked] = None\n"
            f"sys.path.insert(0, {str(ROOT)!r})\n"
            "from tools.volray_dev import load_extension\n"
            "load_extension()\n"
            "import importlib\n"
            f"for name in {modules!r}:\n"
            "    importlib.import_module(name)\n"
            "print('ok', len(sys.modules))\n")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd="/")


def test_pure_layers_import_without_blender():
    modules = pure_modules()
    assert "volray.addon.core.segment_optics" in modules and "volray.addon.io.raw" in modules
    result = import_blocked(modules)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("ok")


def test_the_check_fails_on_a_module_that_imports_bpy(tmp_path):
    """The import guard itself works: a bpy import in a pure folder would be caught."""
    result = import_blocked(["volray.addon.blender.engine"])
    assert result.returncode != 0 and "bpy" in result.stderr
