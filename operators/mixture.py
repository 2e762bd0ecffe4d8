"""The object panel's channel list and label table: add and remove entries, import label names and colours from a
3D Slicer colour table or an ITK-SNAP label file. Undoable; a table that cannot be read changes nothing."""

import bpy
from bpy.props import IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from ..addon.core.channels import MAX_CHANNELS


def _volume(context):
    obj = context.object
    return obj if obj is not None and obj.volray.is_volume else None


class _OnVolume:
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return _volume(context) is not None


class VOLRAY_OT_channel_add(_OnVolume, bpy.types.Operator):
    """Add a channel to the active VolRay object (the first add also lists the object's own file as channel 1);
    set its file, component or grid, and its TF"""

    bl_idname = "volray.channel_add"
    bl_label = "Add Channel"

    def execute(self, context):
        channels = _volume(context).volray.mixture.channels
        if len(channels) >= MAX_CHANNELS:
            self.report({"ERROR"}, f"an object holds at most {MAX_CHANNELS} channels")
            return {"CANCELLED"}
        if not channels:
            channels.add().name = "Channel 1"  # the object's own file, as before
        channel = channels.add()
        channel.name = f"Channel {len(channels)}"
        return {"FINISHED"}


class VOLRAY_OT_channel_remove(_OnVolume, bpy.types.Operator):
    """Remove this channel (its file stays); with one channel left the object is a scalar volume again"""

    bl_idname = "volray.channel_remove"
    bl_label = "Remove Channel"

    index: IntProperty(name="Index", default=0, min=0)

    def execute(self, context):
        channels = _volume(context).volray.mixture.channels
        if self.index >= len(channels):
            self.report({"ERROR"}, f"no channel {self.index + 1}")
            return {"CANCELLED"}
        channels.remove(self.index)
        return {"FINISHED"}


class VOLRAY_OT_channel_tf_load(_OnVolume, bpy.types.Operator, ImportHelper):
    """Load a VolRay TF JSON file (docs/TF_JSON.md) as this channel's transfer function (used when it has no TF
    tree)"""

    bl_idname = "volray.channel_tf_load"
    bl_label = "Load Channel TF"

    index: IntProperty(name="Index", default=0, min=0, options={"HIDDEN"})
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    def execute(self, context):
        from ..addon.io import tf_json

        channels = _volume(context).volray.mixture.channels
        if self.index >= len(channels):
            self.report({"ERROR"}, f"no channel {self.index + 1}")
            return {"CANCELLED"}
        try:
            tf = tf_json.load_json(bpy.path.abspath(self.filepath))
        except (OSError, ValueError) as exc:
            self.report({"ERROR"}, f"VolRay: cannot use {self.filepath!r} as a TF: {exc}")
            return {"CANCELLED"}
        channels[self.index].tf_json = tf_json.to_json(tf)
        return {"FINISHED"}


class VOLRAY_OT_label_add(_OnVolume, bpy.types.Operator):
    """Add a row to the label table (the next free value)"""

    bl_idname = "volray.label_add"
    bl_label = "Add Label"

    def execute(self, context):
        labels = _volume(context).volray.mixture.labels
        value = max((row.value for row in labels), default=0) + 1
        row = labels.add()
        row.value, row.name = value, f"label {value}"
        return {"FINISHED"}


class VOLRAY_OT_label_remove(_OnVolume, bpy.types.Operator):
    """Remove this label row (its voxels are then drawn in the fallback colour and listed)"""

    bl_idname = "volray.label_remove"
    bl_label = "Remove Label"

    index: IntProperty(name="Index", default=0, min=0)

    def execute(self, context):
        labels = _volume(context).volray.mixture.labels
        if self.index >= len(labels):
            self.report({"ERROR"}, f"no label row {self.index + 1}")
            return {"CANCELLED"}
        labels.remove(self.index)
        return {"FINISHED"}


class VOLRAY_OT_label_table_import(_OnVolume, bpy.types.Operator, ImportHelper):
    """Replace the label table by a 3D Slicer colour table (.ctbl, .txt) or an ITK-SNAP label file"""

    bl_idname = "volray.label_table_import"
    bl_label = "Import Colour Table"

    filter_glob: StringProperty(default="*.ctbl;*.txt;*.label;*.lut", options={"HIDDEN"})

    def execute(self, context):
        from ..addon.blender.mixture_setup import fill_label_table
        from ..addon.io.color_tables import ColorTableError, read_color_table

        path = bpy.path.abspath(self.filepath)
        try:
            table = read_color_table(path)
        except ColorTableError as exc:
            self.report({"ERROR"}, f"VolRay: {exc}")
            return {"CANCELLED"}
        fill_label_table(_volume(context).volray.mixture, table, self.filepath)
        self.report({"INFO"}, f"VolRay: {len(table.entries)} labels from {bpy.path.basename(path)}")
        return {"FINISHED"}


_CLASSES = (VOLRAY_OT_channel_add, VOLRAY_OT_channel_remove, VOLRAY_OT_channel_tf_load, VOLRAY_OT_label_add,
            VOLRAY_OT_label_remove, VOLRAY_OT_label_table_import)
register, unregister = bpy.utils.register_classes_factory(_CLASSES)
