"""blender tier: the bpy module in background mode, a GPU context through a RenderEngine."""

from bpy_tier import empty_scene, volray  # noqa: F401 (fixtures)
