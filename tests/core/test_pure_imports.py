"""The pure core imports in a Python where bpy, gpu and mathutils are absent.

Every module under addon/ is pure except the Blender glue listed here; a new glue module
must be added to GLUE on purpose, so the boundary stays visible.
"""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
GLUE = {"properties", "engine", "gpu_cache", "panels", "viewport", "objects", "scene_volumes", "node_tree",
        "tf_nodes", "ui", "histogram_image", "tf_ops", "tf_panel", "import_volume"}


def pure_modules():
    names = []
    for path in sorted((ROOT / "addon").rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        if rel.name == "__init__":
            rel = rel.parent
        if rel.name not in GLUE:
            names.append(".".join(rel.parts))
    return names


def test_core_imports_without_bpy():
    modules = pure_modules()
    assert "addon.volume" in modules and len(modules) > 5
    code = ("import sys\n"
            "for blocked in ('bpy', 'gpu', 'mathutils', 'bpy_extras', 'gpu_extras'):\n"
            "    sys.modules[blocked] = None\n"
            f"sys.path.insert(0, {str(ROOT)!r})\n"
            "import importlib\n"
            f"for name in {modules!r}:\n"
            "    importlib.import_module(name)\n"
            "print('ok', len(sys.modules))\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd="/")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("ok")
