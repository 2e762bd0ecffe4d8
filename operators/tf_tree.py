"""Operators of the TF editor that act on a tree: new tree, auto window, refresh the volume info, apply a preset.

``TreeOperator`` and ``data_window`` are shared with the file operators (``operators/tf_files.py``).
"""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty, StringProperty

from ..addon.blender import tf_tree as tf_nodes
from ..addon.core import tf_graph as tfe
from ..addon.core.choices import AUTO_WINDOWS, TF_PRESETS, enum_items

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


def data_window(obj, percentiles):
    """The bound volume's data range between two percentiles (None: the full finite range)."""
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
            domain = data_window(obj, (0.5, 99.5))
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


class TreeOperator:
    """An operator on one TF tree: ``tree_name``, or the active tree (``target_tree``)."""

    tree_name: StringProperty(name="Tree", description="Transfer-function tree (default: the active one)",
                              default="", options={"HIDDEN", "SKIP_SAVE"})

    def tree_or_report(self, context):
        tree = target_tree(self, context)
        if tree is None:
            what = repr(self.tree_name) if self.tree_name else "active"
            self.report({"ERROR"}, f"VolRay: no {what} transfer-function tree; create one in the VolRay sidebar panel")
        return tree


class VOLRAY_OT_tf_auto_window(TreeOperator, bpy.types.Operator):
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
            lo, hi = data_window(obj, AUTO_WINDOW_PERCENTILES[self.range])
        except (OSError, ValueError) as exc:
            self.report({"ERROR"}, f"VolRay: cannot read {obj.name}'s data: {exc}")
            return {"CANCELLED"}
        from ..addon.core.windowing import level_width

        node.lo, node.hi = lo, hi
        node.level, node.width = level_width(lo, hi)
        return {"FINISHED"}


class VOLRAY_OT_tf_refresh_volume(TreeOperator, bpy.types.Operator):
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


class VOLRAY_OT_tf_apply_preset(TreeOperator, bpy.types.Operator):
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
                    domain = data_window(obj, DATA_WINDOW_PERCENTILES[self.preset])
                except (OSError, ValueError) as exc:
                    self.report({"WARNING"}, f"VolRay: cannot read {obj.name}'s data ({exc}): preset window 0 .. 1")
        tf_nodes.apply_tf(tree, transfer_function.preset(self.preset, domain))
        return {"FINISHED"}


_CLASSES = (VOLRAY_OT_tf_tree_new, VOLRAY_OT_tf_auto_window, VOLRAY_OT_tf_refresh_volume, VOLRAY_OT_tf_apply_preset)
register, unregister = bpy.utils.register_classes_factory(_CLASSES)
