"""File > Import entries for VolRay volumes."""

import os

import bpy
from bpy.props import StringProperty
from bpy_extras.io_utils import ImportHelper


class VOLRAY_OT_import_volume(bpy.types.Operator, ImportHelper):
    """Import a volume file (.nhdr, .mhd, .raw with size and type in its name, .vdb) as a VolRay object"""

    bl_idname = "volray.import_volume"
    bl_label = "Import Volume (VolRay)"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default="*.nhdr;*.nrrd;*.mhd;*.mha;*.raw;*.raw.gz;*.vdb", options={"HIDDEN"})

    def execute(self, context):
        from ..addon.objects import create_volume_object
        from ..addon.readers.errors import VolumeReadError

        name = os.path.basename(self.filepath).split(".")[0] or "Volume"
        try:
            obj = create_volume_object(context.collection, name, self.filepath, {})
        except (VolumeReadError, OSError, ValueError) as exc:
            self.report({"ERROR"}, f"VolRay import failed: {exc}")
            return {"CANCELLED"}
        for other in context.view_layer.objects.selected:
            other.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        return {"FINISHED"}


def _menu_import(self, context):
    self.layout.operator(VOLRAY_OT_import_volume.bl_idname, text="Volume (VolRay: raw, NRRD, MetaImage, VDB)")


def register():
    bpy.utils.register_class(VOLRAY_OT_import_volume)
    bpy.types.TOPBAR_MT_file_import.append(_menu_import)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(_menu_import)
    bpy.utils.unregister_class(VOLRAY_OT_import_volume)
