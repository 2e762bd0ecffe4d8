"""TF files: save and load VolRay TF JSON (docs/TF_JSON.md), import ParaView colour-map JSON and 3D Slicer .vp."""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import BoolProperty, FloatProperty, StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ..addon.blender import tf_tree as tf_nodes
from ..addon.io import tf_json
from .tf_tree import TreeOperator, data_window


class VOLRAY_OT_tf_save_json(TreeOperator, bpy.types.Operator, ExportHelper):
    """Save the transfer function as VolRay JSON (docs/TF_JSON.md)"""

    bl_idname = "volray.tf_save_json"
    bl_label = "Save Transfer Function"
    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    def execute(self, context):
        from ..addon.core import transfer_function

        tree = self.tree_or_report(context)
        if tree is None:
            return {"CANCELLED"}
        try:
            tf_json.save_json(tf_nodes.tree_tf(tree), self.filepath)
        except transfer_function.TransferFunctionError as exc:
            self.report({"ERROR"}, f"VolRay: the tree cannot be saved: {exc}")
            return {"CANCELLED"}
        except OSError as exc:
            self.report({"ERROR"}, f"VolRay: cannot write {self.filepath!r}: {exc}")
            return {"CANCELLED"}
        return {"FINISHED"}


class _LoadOperator(TreeOperator, ImportHelper):
    """Reads a TF file (``load``) into the tree, optionally rescaled to the bound volume's data range."""

    bl_options = {"REGISTER", "UNDO"}

    def load(self, path):
        raise NotImplementedError

    def execute(self, context):
        from ..addon.core.transfer_function import TransferFunctionError

        tree = self.tree_or_report(context)
        if tree is None:
            return {"CANCELLED"}
        try:
            tf, notes = self.load(self.filepath)
        except TransferFunctionError as exc:
            self.report({"ERROR"}, f"VolRay: {exc}")
            return {"CANCELLED"}
        except OSError as exc:
            self.report({"ERROR"}, f"VolRay: cannot read {self.filepath!r}: {exc}")
            return {"CANCELLED"}
        if getattr(self, "rescale_to_data", False):
            obj = tf_nodes.bound_volume(tree, None, context)
            if obj is None:
                self.report({"WARNING"}, "VolRay: no bound volume to rescale to; the file's range is kept")
            else:
                from dataclasses import replace

                tf = replace(tf, domain=data_window(obj, None))
        tf_nodes.apply_tf(tree, tf)
        for note in notes:
            self.report({"INFO"}, f"VolRay import: {note}")
        return {"FINISHED"}


class VOLRAY_OT_tf_load_json(_LoadOperator, bpy.types.Operator):
    """Load a transfer function from VolRay JSON into the tree"""

    bl_idname = "volray.tf_load_json"
    bl_label = "Load Transfer Function"
    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    def load(self, path):
        return tf_json.load_json(path), ()


_UNIT_DISTANCE = dict(name="Opacity Unit Distance", description="Distance, in world units, the file's opacities "
                      "are per (VTK's scalar opacity unit distance, 1 unless you changed it there); becomes L_ref",
                      default=1.0, min=1e-9)


class VOLRAY_OT_tf_import_paraview(_LoadOperator, bpy.types.Operator):
    """Import a ParaView colour-map JSON file (RGBPoints and Points in data units) into the tree"""

    bl_idname = "volray.tf_import_paraview"
    bl_label = "Import ParaView Colour Map"
    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})
    map_name: StringProperty(name="Name", description="Colour map to take from the file (default: the first)",
                             default="")
    unit_distance: FloatProperty(**_UNIT_DISTANCE)
    rescale_to_data: BoolProperty(name="Rescale to Data", description="Stretch the map over the bound volume's "
                                  "full data range (like ParaView's rescale) instead of the file's values",
                                  default=False)

    def load(self, path):
        from ..addon.io.paraview_slicer import parse_paraview_json

        imported = parse_paraview_json(Path(path).read_text(encoding="utf-8"), name=self.map_name or None,
                                       unit_distance=self.unit_distance, source=str(path))
        return imported.tf, imported.notes


class VOLRAY_OT_tf_import_slicer_vp(_LoadOperator, bpy.types.Operator):
    """Import a 3D Slicer volume property (.vp) file into the tree"""

    bl_idname = "volray.tf_import_slicer_vp"
    bl_label = "Import Slicer Volume Property"
    filename_ext = ".vp"
    filter_glob: StringProperty(default="*.vp;*.txt", options={"HIDDEN"})
    unit_distance: FloatProperty(**_UNIT_DISTANCE)

    def load(self, path):
        from ..addon.io.paraview_slicer import parse_slicer_vp

        imported = parse_slicer_vp(Path(path).read_text(encoding="utf-8"), unit_distance=self.unit_distance,
                                   source=str(path), name=Path(path).stem)
        return imported.tf, imported.notes


_CLASSES = (VOLRAY_OT_tf_save_json, VOLRAY_OT_tf_load_json, VOLRAY_OT_tf_import_paraview, VOLRAY_OT_tf_import_slicer_vp)
register, unregister = bpy.utils.register_classes_factory(_CLASSES)
