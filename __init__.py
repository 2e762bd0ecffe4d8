"""VolRay: scientific direct volume rendering for Blender.

The extension registers its modules in one ordered list and unregisters them in reverse.
"""

from .addon import properties, engine, gpu_cache, panels, tf_nodes, tf_ops, tf_panel, viewport
from .operators import import_ops

# Order matters: properties before anything that reads them (the TF tree type before the operators
# and panels that use it); unregister runs in reverse.
_MODULES = (properties, gpu_cache, tf_nodes, engine, viewport, import_ops, tf_ops, panels, tf_panel)


def register():
    for module in _MODULES:
        module.register()


def unregister():
    for module in reversed(_MODULES):
        module.unregister()
