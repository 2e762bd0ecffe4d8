"""VolRay: scientific direct volume rendering for Blender.

Importing this package loads nothing of Blender's: the modules that register classes are
imported inside :func:`register`, so the pure layers (``addon.core``, ``addon.io``) can be
used from plain Python under the same package name as inside Blender.
"""


def _modules():
    """The modules with a register()/unregister() pair, in registration order.

    The session first (every handler is added through it) and last out; properties before anything
    that reads them, the TF tree type before the operators and panels that use it; unregister runs
    in reverse.
    """
    from .addon.batch import command
    from .addon.blender import (
        engine,
        panels,
        preferences,
        properties,
        scene_changes,
        session,
        sidebar,
        tf_tree,
        viewport,
    )
    from .operators import clip_objects, import_volume, mixture, render_helpers, tf_files
    from .operators import tf_tree as tf_tree_ops

    return (session, preferences, properties, tf_tree, scene_changes, engine, viewport, import_volume, render_helpers,
            tf_tree_ops, tf_files, clip_objects, mixture, panels, sidebar, command)


def register():
    for module in _modules():
        module.register()


def unregister():
    for module in reversed(_modules()):
        module.unregister()
