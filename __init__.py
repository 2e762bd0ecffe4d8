"""VolRay: scientific direct volume rendering for Blender.

Importing this package loads nothing of Blender's: the modules that register classes are
imported inside :func:`register`, so the pure layers (``addon.core``, ``addon.io``) can be
used from plain Python under the same package name as inside Blender.
"""


def _modules():
    """The modules with a register()/unregister() pair, in registration order.

    Properties come before anything that reads them, the TF tree type before the operators and
    panels that use it; unregister runs in reverse.
    """
    from .addon.blender import engine, panels, properties, sidebar, tf_tree, viewport
    from .addon.render import resource_cache
    from .operators import import_volume
    from .operators import tf_tree as tf_tree_ops

    return (properties, resource_cache, tf_tree, engine, viewport, import_volume, tf_tree_ops, panels, sidebar)


def register():
    for module in _modules():
        module.register()


def unregister():
    for module in reversed(_modules()):
        module.unregister()
