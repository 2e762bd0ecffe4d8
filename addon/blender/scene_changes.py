"""What a depsgraph update changed, for the viewport's refinement and the change counts (``session.changes``).

Both the render engine's ``view_update`` (Rendered viewports) and a ``depsgraph_update_post`` handler (Solid and
Material Preview overlays) feed it. Nothing is rebuilt here: the resource caches are keyed by content, so an
unchanged volume, TF or table is re-used whatever is recorded; the record only restarts refinement.
"""

from __future__ import annotations

import bpy

from . import session
from .tf_tree import TREE_IDNAME

__all__ = ["classify_update", "record_updates", "register", "unregister"]


def classify_update(update) -> str:
    """The kind of one ``DepsgraphUpdate`` (``session.ChangeLog``'s kinds)."""
    datablock = update.id
    if isinstance(datablock, bpy.types.Object):
        if getattr(update, "is_updated_geometry", False):
            return "data"
        if getattr(update, "is_updated_transform", False):
            return "camera" if datablock.type == "CAMERA" else "transform"
        return "settings"
    if isinstance(datablock, bpy.types.NodeTree):
        return "tf" if getattr(datablock, "bl_idname", "") == TREE_IDNAME else "other"
    if isinstance(datablock, bpy.types.Scene):
        return "settings"
    if isinstance(datablock, bpy.types.Camera):
        return "camera"
    if isinstance(datablock, bpy.types.Material):
        return "material"
    if isinstance(datablock, bpy.types.Mesh):
        return "data"
    return "other"


def record_updates(depsgraph) -> dict:
    """Record every update of ``depsgraph`` in the session's change log; returns their kinds counted."""
    changes = session.current().changes
    kinds: dict = {}
    for update in depsgraph.updates:
        kind = classify_update(update)
        changes.record(kind)
        kinds[kind] = kinds.get(kind, 0) + 1
    return kinds


def record_scene_changes(scene, depsgraph):
    record_updates(depsgraph)


def register():
    session.current().handlers.add("depsgraph_update_post", record_scene_changes)


def unregister():
    session.current().handlers.remove("depsgraph_update_post", record_scene_changes)
