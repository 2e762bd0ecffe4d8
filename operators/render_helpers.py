"""Object > Render with VolRay: switch selected Volume objects (imported VDB files, fluid caches) to VolRay.

All or none: each object's VolRay settings are saved before it is switched, and a later object's
failure restores the earlier ones.
"""

import bpy
from bpy.props import EnumProperty, StringProperty

from .import_volume import NONFINITE_ITEMS, report_all


class VOLRAY_OT_volume_use_volray(bpy.types.Operator):
    """Render the selected Volume objects (imported VDB files, fluid caches) with VolRay, reading their files"""

    bl_idname = "volray.volume_use_volray"
    bl_label = "Render with VolRay"
    bl_options = {"REGISTER", "UNDO"}

    grid: StringProperty(
        name="Grid",
        description="Name of the grid to render; empty = 'density', else the first float grid",
        default="",
    )
    nonfinite: EnumProperty(
        name="NaN/Inf Values",
        description="What replaces NaN and Inf voxels (they are counted and reported either way)",
        items=NONFINITE_ITEMS,
        default="zero",
    )

    @classmethod
    def poll(cls, context):
        if not any(obj.type == "VOLUME" for obj in _volume_targets(context)):
            cls.poll_message_set("Select a Volume object (an imported .vdb or a baked fluid cache)")
            return False
        return True

    def execute(self, context):
        from ..addon.blender.importer import use_volray_for_volume_object

        messages = []
        targets = [obj for obj in _volume_targets(context) if obj.type == "VOLUME"]
        # Each object's file is read before its settings change; a later failure restores the earlier ones.
        snapshots = [(obj, _snapshot(obj.volray)) for obj in targets]
        try:
            for obj in targets:
                messages += use_volray_for_volume_object(obj, grid=self.grid or None, nonfinite=self.nonfinite)
        except (OSError, ValueError) as exc:
            for obj, values in snapshots:
                _restore(obj.volray, values)
            self.report({"ERROR"}, f"VolRay: {exc}")
            return {"CANCELLED"}
        report_all(self, messages)
        return {"FINISHED"}


_SNAPSHOT_KEYS = ("is_volume", "source_path", "read_options", "tf_json", "mode", "isovalue", "use_sequence",
                  "frame_offset", "frame_mode")


def _snapshot(settings) -> dict:
    """The VolRay settings the switch may change, to put back if it fails."""
    return {key: getattr(settings, key) for key in _SNAPSHOT_KEYS}


def _restore(settings, values: dict):
    for key, value in values.items():
        setattr(settings, key, value)


def _volume_targets(context):
    """The selected objects and the active one (a menu entry acts on the active object even if unselected)."""
    selected = list(getattr(context, "selected_objects", None) or [])
    active = getattr(context, "active_object", None) or getattr(context, "object", None)
    if active is not None and active not in selected:
        selected.append(active)
    return selected


def _menu_object(self, context):
    self.layout.operator(VOLRAY_OT_volume_use_volray.bl_idname, icon="VOLUME_DATA")


def register():
    bpy.utils.register_class(VOLRAY_OT_volume_use_volray)
    bpy.types.VIEW3D_MT_object.append(_menu_object)


def unregister():
    bpy.types.VIEW3D_MT_object.remove(_menu_object)
    bpy.utils.unregister_class(VOLRAY_OT_volume_use_volray)
