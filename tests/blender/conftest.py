"""Blender tier: the bpy module in background mode, a GPU context through a RenderEngine.

Every test starts from an empty factory scene (the autouse fixture), so no state leaks.
"""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

bpy = pytest.importorskip("bpy", reason="the Blender tier needs the bpy module: run it through ./volray test")


@pytest.fixture(scope="session")
def volray():
    from tools.volray_dev import registered_extension

    return registered_extension()


@pytest.fixture(autouse=True)
def empty_scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    yield bpy.context.scene
