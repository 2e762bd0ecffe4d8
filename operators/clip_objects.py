"""The clip entries of a VolRay object (object panel, "Clipping"): add one, remove one. Undoable."""

import bpy
from bpy.props import IntProperty


def _volume(context):
    obj = context.object
    return obj if obj is not None and obj.volray.is_volume else None


class VOLRAY_OT_clip_add(bpy.types.Operator):
    """Add a clip entry to the active VolRay object: choose an Empty (a plane) or an object with bounds (a crop box)"""

    bl_idname = "volray.clip_add"
    bl_label = "Add Clip Object"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return _volume(context) is not None

    def execute(self, context):
        _volume(context).volray.clip_objects.add()
        return {"FINISHED"}


class VOLRAY_OT_clip_remove(bpy.types.Operator):
    """Remove this clip entry (the clip object itself stays in the scene)"""

    bl_idname = "volray.clip_remove"
    bl_label = "Remove Clip Object"
    bl_options = {"REGISTER", "UNDO"}

    index: IntProperty(name="Index", default=0, min=0)

    @classmethod
    def poll(cls, context):
        return _volume(context) is not None

    def execute(self, context):
        entries = _volume(context).volray.clip_objects
        if self.index >= len(entries):
            self.report({"ERROR"}, f"no clip entry {self.index + 1}")
            return {"CANCELLED"}
        entries.remove(self.index)
        return {"FINISHED"}


_CLASSES = (VOLRAY_OT_clip_add, VOLRAY_OT_clip_remove)
register, unregister = bpy.utils.register_classes_factory(_CLASSES)
