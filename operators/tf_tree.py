"""Operators of the TF editor: new tree, auto window, presets, JSON save/load, ParaView and Slicer import."""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ..addon.blender import tf_tree as tf_nodes
from ..addon.core import tf_graph as tfe
from ..addon.core.choices import AUTO_WINDOWS, TF_PRESETS, enum_items
from ..addon.io import tf_json

PRESET_ITEMS = enum_items(TF_PRESETS)
#: Presets whose window is the data's (the others carry their own window in Hounsfield units).
DATA_WINDOW_PERCENTILES = {p.id: p.data_window for p in TF_PRESETS if p.data_window != ()}
AUTO_WINDOW_PERCENTILES = {w.id: w.data_window for w in AUTO_WINDOWS}


def target_tree(op, context):
    """The tree an operator acts on: ``op.tree_name`` if set, else the node editor's, else the active object's."""
    name = getattr(op, "tree_name", "")
    if name:
        tree = bpy.data.node_groups.get(name)
        return tree if tf_nodes.is_tf_tree(tree) else None
    space = getattr(context, "space_data", None)
    tree = getattr(space, "edit_tree", None)
    if tf_nodes.is_tf_tree(tree):
        return tree
    obj = context.object
    if obj is not None and obj.volray.is_volume and tf_nodes.is_tf_tree(obj.volray.tf_tree):
        return obj.volray.tf_tree
    return None


def _data_window(obj, percentiles):
    from ..addon.core import windowing

    _key, volume = tf_nodes.volume_data(obj)
    return windowing.data_range(volume.array, percentiles=percentiles)


class VOLRAY_OT_tf_tree_new(bpy.types.Operator):
    """Create a transfer-function node tree for the active VolRay volume, windowed to its 0.5-99.5 % range"""

    bl_idname = "volray.tf_tree_new"
    bl_label = "New Transfer Function"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.object
        if obj is None or not obj.volray.is_volume:
            cls.poll_message_set("Select a VolRay volume object")
            return False
        return True

    def execute(self, context):
        obj = context.object
        domain = (0.0, 1.0)
        try:
            domain = _data_window(obj, (0.5, 99.5))
        except (OSError, ValueError) as exc:
            self.report({"WARNING"}, f"VolRay: cannot read {obj.name}'s data ({exc}); window set to 0 .. 1")
        tree = tf_nodes.new_default_tree(f"{obj.name} TF", obj, domain)
        vin = tf_nodes.path_nodes(tree).get(tfe.VOLUME_INPUT)
        if vin is not None:
            try:
                tf_nodes.refresh_volume_info(vin)
            except (OSError, ValueError):
                pass  # already reported above: the same read failed
        obj.volray.tf_tree = tree
        return {"FINISHED"}


class _TreeOperator:
    tree_name: StringProperty(name="Tree", description="Transfer-function tree (default: the active one)",
                              default="", options={"HIDDEN", "SKIP_SAVE"})

    def tree_or_report(self, context):
        tree = target_tree(self, context)
        if tree is None:
            what = repr(self.tree_name) if self.tree_name else "active"
            self.report({"ERROR"}, f"VolRay: no {what} transfer-function tree; create one in the VolRay sidebar panel")
        return tree


class VOLRAY_OT_tf_auto_window(_TreeOperator, bpy.types.Operator):
    """Set the window from the bound volume's data: full range or a percentile range"""

    bl_idname = "volray.tf_auto_window"
    bl_label = "Auto Window"
    bl_options = {"REGISTER", "UNDO"}

    node_name: StringProperty(name="Node", description="Window node (default: the tree's)", default="",
                              options={"HIDDEN", "SKIP_SAVE"})
    range: EnumProperty(name="Range", description="Which data range the window takes",
                        items=enum_items(AUTO_WINDOWS), default="P05")

    def execute(self, context):
        tree = self.tree_or_report(context)
        if tree is None:
            return {"CANCELLED"}
        node = tree.nodes.get(self.node_name) if self.node_name else tf_nodes.path_nodes(tree).get(tfe.WINDOW)
        if node is None or node.bl_idname != tf_nodes.VolRayTFWindowNode.bl_idname:
            self.report({"ERROR"}, "VolRay: no Window node to set; add one")
            return {"CANCELLED"}
        obj = tf_nodes.bound_volume(tree, node, context)
        if obj is None:
            self.report({"ERROR"}, "VolRay: no volume bound: set the Volume Input's volume or select a VolRay volume")
            return {"CANCELLED"}
        try:
            lo, hi = _data_window(obj, AUTO_WINDOW_PERCENTILES[self.range])
        except (OSError, ValueError) as exc:
            self.report({"ERROR"}, f"VolRay: cannot read {obj.name}'s data: {exc}")
            return {"CANCELLED"}
        from ..addon.core.windowing import level_width

        node.lo, node.hi = lo, hi
        node.level, node.width = level_width(lo, hi)
        return {"FINISHED"}


class VOLRAY_OT_tf_refresh_volume(_TreeOperator, bpy.types.Operator):
    """Read the bound volume's data range and histogram again"""

    bl_idname = "volray.tf_refresh_volume"
    bl_label = "Refresh Volume Info"
    bl_options = {"REGISTER"}

    node_name: StringProperty(name="Node", default="", options={"HIDDEN", "SKIP_SAVE"})

    def execute(self, context):
        tree = self.tree_or_report(context)
        if tree is None:
            return {"CANCELLED"}
        node = tree.nodes.get(self.node_name) if self.node_name else tf_nodes.path_nodes(tree).get(tfe.VOLUME_INPUT)
        if node is None or node.bl_idname != tf_nodes.VolRayTFVolumeInputNode.bl_idname:
            self.report({"ERROR"}, "VolRay: no Volume Input node in this tree")
            return {"CANCELLED"}
        if node.volume is None and context.object is not None and context.object.volray.is_volume:
            node.volume = context.object  # its update reads the data
        try:
            tf_nodes.refresh_volume_info(node)
        except (OSError, ValueError) as exc:
            self.report({"ERROR"}, f"VolRay: cannot read the volume's data: {exc}")
            return {"CANCELLED"}
        tf_nodes.tag_redraw()
        return {"FINISHED"}


class VOLRAY_OT_tf_apply_preset(_TreeOperator, bpy.types.Operator):
    """Replace the tree's transfer function by a built-in preset"""

    bl_idname = "volray.tf_apply_preset"
    bl_label = "Apply TF Preset"
    bl_options = {"REGISTER", "UNDO"}

    preset: EnumProperty(name="Preset", description="Built-in transfer function", items=PRESET_ITEMS)

    def execute(self, context):
        from ..addon.core import transfer_function

        tree = self.tree_or_report(context)
        if tree is None:
            return {"CANCELLED"}
        domain = None
        if self.preset in DATA_WINDOW_PERCENTILES:
            obj = tf_nodes.bound_volume(tree, None, context)
            if obj is not None:
                try:
                    domain = _data_window(obj, DATA_WINDOW_PERCENTILES[self.preset])
                except (OSError, ValueError) as exc:
                    self.report({"WARNING"}, f"VolRay: cannot read {obj.name}'s data ({exc}): preset window 0 .. 1")
        tf_nodes.apply_tf(tree, transfer_function.preset(self.preset, domain))
        return {"FINISHED"}


class VOLRAY_OT_tf_save_json(_TreeOperator, bpy.types.Operator, ExportHelper):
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


class _LoadOperator(_TreeOperator, ImportHelper):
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

                tf = replace(tf, domain=_data_window(obj, None))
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
        from ..addon.core import transfer_function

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


_CLASSES = (VOLRAY_OT_tf_tree_new, VOLRAY_OT_tf_auto_window, VOLRAY_OT_tf_refresh_volume, VOLRAY_OT_tf_apply_preset,
            VOLRAY_OT_tf_save_json, VOLRAY_OT_tf_load_json, VOLRAY_OT_tf_import_paraview,
            VOLRAY_OT_tf_import_slicer_vp)
register, unregister = bpy.utils.register_classes_factory(_CLASSES)
