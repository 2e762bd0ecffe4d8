"""VolRay core and Blender glue.

Modules without a ``bpy`` import (the pure core) are usable from plain Python with numpy;
``tests/core/test_pure_imports.py`` proves it.
"""
