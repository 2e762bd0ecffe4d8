"""Load the repository as the ``volray`` package in a bpy-module process (demo, tests, CLI).

Inside Blender the extension system imports it as ``bl_ext.<repo>.volray``; outside, the
repository folder may have any name, so it is imported by path under a fixed name.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "volray"


def load_extension(root: Path = ROOT, name: str = PACKAGE):
    """Import (once) and return the extension package."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, root / "__init__.py", submodule_search_locations=[str(root)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def registered_extension():
    """Import and register the extension in this bpy process, once."""
    module = load_extension()
    if not getattr(module, "_volray_dev_registered", False):
        module.register()
        module._volray_dev_registered = True
    return module


def gpu_bench_session():
    """The extension registered over an empty factory scene, with ``tests/support`` importable; returns the GPU
    harness's ``run_on_gpu`` (the benchmarks that draw through Blender's ``gpu`` module start here)."""
    import bpy

    for path in (ROOT, ROOT / "tests" / "support"):
        if str(path) not in sys.path:
            sys.path.insert(0, str(path))
    from gpu_harness import run_on_gpu

    registered_extension()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return run_on_gpu


def unregister_extension():
    module = sys.modules.get(PACKAGE)
    if module is not None and getattr(module, "_volray_dev_registered", False):
        module.unregister()
        module._volray_dev_registered = False
