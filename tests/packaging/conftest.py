"""Packaging tier: Blender's own extension tool from the bpy module (fails without bpy)."""

import bpy_tier  # noqa: F401 (fails the tier when bpy is missing)
