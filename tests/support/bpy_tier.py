"""Fixtures of the tiers that need Blender (render, blender, batch, packaging).

Importing this module without the ``bpy`` module is an error, not a skip: a tier that cannot run
must fail loudly, or a green run could hide that nothing was tested.
"""

import pytest

try:
    import bpy
except ImportError as exc:  # pragma: no cover - the message is the point
    raise ImportError("this test tier needs Blender's bpy module; run it through './volray test', which sets up "
                      f"the virtual environment with the pinned bpy ({exc})") from exc


@pytest.fixture(scope="session")
def volray():
    """The checkout as the registered ``volray`` extension in this bpy process."""
    from tools.volray_dev import registered_extension

    return registered_extension()


@pytest.fixture(autouse=True)
def empty_scene():
    """Every test starts from an empty factory scene, so no state leaks between tests."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    yield bpy.context.scene
