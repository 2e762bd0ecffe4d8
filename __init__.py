"""VolRay: scientific direct volume rendering for Blender.

The extension registers its modules in one ordered list and unregisters them in reverse.
"""

from .addon import properties, engine, gpu_cache, panels, viewport
from .operators import import_ops

# Order matters: properties before anything that reads them; unregister runs in reverse.
_MODULES = (properties, gpu_cache, engine, viewport, import_ops, panels)


def register():
    for module in _MODULES:
        module.register()


def unregister():
    for module in reversed(_MODULES):
        module.unregister()
