"""The TF node tree type and its nodes: parameters as real Blender properties (saved in the .blend,
undoable, animatable), drawn in the node editor and, through the ``draw_*`` functions, in the sidebar.

Every property the evaluation reads updates through ``evaluation.node_update``, which validates the
tree (messages on the nodes) and redraws.
"""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, PointerProperty, StringProperty
from nodeitems_utils import NodeCategory, NodeItem

from ...core import tf_graph as tfe
from ...core.choices import AUTO_WINDOWS, REF_UNITS, WINDOW_MODES, enum_items
from ...core.colormaps import COLORMAPS
from .evaluation import TREE_IDNAME, last_valid_tf, node_update, on_tree_changed
from .sockets import SOCKET_IDNAMES
from .volume_info import refresh_volume_info
from .widgets import (
    copy_helper,
    curve_points,
    curve_signature,
    helper_node,
    new_helper,
    ramp_points,
    ramp_signature,
    remove_helper,
)


class VolRayTFTree(bpy.types.NodeTree):
    """VolRay transfer function: data value to colour and opacity, in data units"""

    bl_idname = TREE_IDNAME
    bl_label = "VolRay Transfer Function"
    bl_icon = "COLOR"

    def update(self):
        on_tree_changed(self)


# -- nodes ---------------------------------------------------------------------------------------------


def _error_prop():
    return StringProperty(name="Error", description="Why this node cannot be evaluated (empty when it can)",
                          default="", options={"SKIP_SAVE"})


class _TFNode:
    """What every VolRay TF node shares: its sockets from ``tf_graph.NODE_SOCKETS``, its widget helper, its message."""

    kind = ""  # the node's tf_graph kind; set on every node class (evaluation.is_volray_node reads it)
    helper_kind = None  # 'ramp' or 'curve' for nodes that show a Blender widget

    @classmethod
    def poll(cls, ntree):
        return ntree.bl_idname == TREE_IDNAME

    def init(self, context):
        inputs, outputs = tfe.NODE_SOCKETS[self.kind]
        for identifier, socket_kind in inputs:
            self.inputs.new(SOCKET_IDNAMES[socket_kind], identifier, identifier=identifier)
        for identifier, socket_kind in outputs:
            self.outputs.new(SOCKET_IDNAMES[socket_kind], identifier, identifier=identifier)
        if self.helper_kind:
            self.helper = new_helper(self.helper_kind)
        self.width = 240 if self.helper_kind else 180

    def copy(self, node):
        if self.helper_kind:
            self.helper = copy_helper(node.helper, self.helper_kind)

    def free(self):
        if self.helper_kind:
            remove_helper(self.helper)

    def draw_error(self, layout):
        if self.error_message:
            box = layout.box()
            for k, line in enumerate(_wrap(self.error_message, 40)):
                box.label(text=line, icon="ERROR" if k == 0 else "BLANK1")

    def signature(self):
        return ()


def _wrap(text, width):
    words, lines, line = text.split(), [], ""
    for word in words:
        if line and len(line) + 1 + len(word) > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}" if line else word
    return [*lines, line] if line else lines


def _volume_poll(self, obj):
    return getattr(obj, "volray", None) is not None and obj.volray.is_volume


def _volume_changed(self, context):
    refresh_volume_info(self)
    node_update(self, context)


class VolRayTFVolumeInputNode(_TFNode, bpy.types.Node):
    """The volume this transfer function is edited for: its data range and histogram"""

    bl_idname = "VolRayTFVolumeInputNode"
    bl_label = "Volume Input"
    bl_icon = "VOLUME_DATA"
    kind = tfe.VOLUME_INPUT

    error_message: _error_prop()
    volume: PointerProperty(name="Volume", description="VolRay volume object whose data range and histogram "
                            "are shown and used by the auto-window buttons", type=bpy.types.Object,
                            poll=_volume_poll, update=_volume_changed)
    data_min: FloatProperty(name="Minimum", description="Smallest finite data value (data units)", default=0.0)
    data_max: FloatProperty(name="Maximum", description="Largest finite data value (data units)", default=1.0)
    data_p_lo: FloatProperty(name="0.5 %", description="0.5th percentile of the data (data units)", default=0.0)
    data_p_hi: FloatProperty(name="99.5 %", description="99.5th percentile of the data (data units)", default=1.0)
    summary: StringProperty(name="Summary", description="Voxel count and histogram summary of the bound volume",
                            default="")

    def draw_buttons(self, context, layout):
        self.draw_error(layout)
        layout.prop(self, "volume", text="")
        col = layout.column(align=True)
        col.label(text=f"Range {self.data_min:.6g} .. {self.data_max:.6g}")
        col.label(text=f"0.5-99.5 % {self.data_p_lo:.6g} .. {self.data_p_hi:.6g}")
        if self.summary:
            col.label(text=self.summary)
        op = layout.operator("volray.tf_refresh_volume", text="Refresh", icon="FILE_REFRESH")
        op.tree_name, op.node_name = self.id_data.name, self.name

    def params(self):
        return tfe.VolumeInputParams(volume_name=self.volume.name if self.volume else "",
                                     data_range=(self.data_min, self.data_max))

    def signature(self):
        return (self.volume.name if self.volume else "",)


def _window_mode_changed(self, context):
    from ...core.windowing import level_width, window_from_level_width

    # Keep both parameterisations equal, so switching mode never moves the window.
    if self.mode == "LEVEL_WIDTH":
        self.level, self.width = level_width(self.lo, self.hi) if self.hi >= self.lo else (self.level, self.width)
    else:
        self.lo, self.hi = window_from_level_width(self.level, self.width)
    node_update(self, context)


class VolRayTFWindowNode(_TFNode, bpy.types.Node):
    """Window in data units: maps data values to t in [0, 1] (min/max or level/width, gamma, invert)"""

    bl_idname = "VolRayTFWindowNode"
    bl_label = "Window"
    bl_icon = "SEQ_HISTOGRAM"
    kind = tfe.WINDOW

    error_message: _error_prop()
    mode: EnumProperty(name="Mode", description="How the window is given",
                       items=enum_items(WINDOW_MODES, upper=True),
                       default="MIN_MAX", update=_window_mode_changed)
    lo: FloatProperty(name="Min", description="Data value mapped to t = 0 (data units)", default=0.0,
                      update=node_update)
    hi: FloatProperty(name="Max", description="Data value mapped to t = 1 (data units)", default=1.0,
                      update=node_update)
    level: FloatProperty(name="Level", description="Centre of the window (data units)", default=0.5,
                         update=node_update)
    width: FloatProperty(name="Width", description="Width of the window (data units)", default=1.0, min=0.0,
                         update=node_update)
    gamma: FloatProperty(name="Gamma", description="Exponent applied to the windowed value: t = s ** gamma",
                         default=1.0, min=1e-3, soft_min=0.1, soft_max=10.0, update=node_update)
    invert: BoolProperty(name="Invert", description="Reverse the window (Min maps to t = 1)", default=False,
                         update=node_update)

    def draw_buttons(self, context, layout):
        self.draw_error(layout)
        draw_window(layout, self)

    def params(self):
        return tfe.WindowParams(lo=self.lo, hi=self.hi, level=self.level, width=self.width,
                                mode=self.mode.lower(), gamma=self.gamma, invert=self.invert)

    def signature(self):
        return (self.mode, self.lo, self.hi, self.level, self.width, self.gamma, self.invert)


def draw_window(layout, node):
    layout.prop(node, "mode", text="")
    col = layout.column(align=True)
    if node.mode == "MIN_MAX":
        col.prop(node, "lo")
        col.prop(node, "hi")
    else:
        col.prop(node, "level")
        col.prop(node, "width")
    row = layout.row(align=True)
    row.prop(node, "gamma")
    row.prop(node, "invert", toggle=True)
    row = layout.row(align=True)
    for window in AUTO_WINDOWS:
        op = row.operator("volray.tf_auto_window", text="Full" if window.id == "FULL" else window.label)
        op.tree_name, op.node_name, op.range = node.id_data.name, node.name, window.id


COLORMAP_ITEMS = tuple((name, name.replace("_", " ").title(), f"Built-in colour map {name}") for name in COLORMAPS) + (
    ("CUSTOM", "Custom", "Blender colour ramp (its colours are linear RGB; its alpha is ignored)"),)


class VolRayTFColorMapNode(_TFNode, bpy.types.Node):
    """Colour over the windowed value: a built-in colour map or a custom colour ramp"""

    bl_idname = "VolRayTFColorMapNode"
    bl_label = "Colour Map"
    bl_icon = "COLOR"
    kind = tfe.COLORMAP
    helper_kind = "ramp"

    error_message: _error_prop()
    colormap: EnumProperty(name="Colour Map", description="Colour over the windowed value t",
                           items=COLORMAP_ITEMS, default="grayscale", update=node_update)
    helper: PointerProperty(name="Ramp Holder", description="Hidden node group holding the custom colour ramp",
                            type=bpy.types.NodeTree)

    def draw_buttons(self, context, layout):
        self.draw_error(layout)
        draw_colormap(layout, self)

    @property
    def ramp(self):
        node = helper_node(self, "Ramp")
        return None if node is None else node.color_ramp

    def params(self):
        if self.colormap != "CUSTOM":
            return tfe.ColormapParams(colormap=self.colormap)
        if self.ramp is None:
            return tfe.ColormapParams(colormap=None, color_points=None)
        return tfe.ColormapParams(colormap=None, color_points=ramp_points(self.ramp))

    def signature(self):
        ramp = self.ramp
        if self.colormap != "CUSTOM" or ramp is None:
            return (self.colormap,)
        return (self.colormap, *ramp_signature(ramp))


def draw_colormap(layout, node):
    layout.prop(node, "colormap", text="")
    if node.colormap == "CUSTOM":
        ramp_node = helper_node(node, "Ramp")
        if ramp_node is None:
            layout.label(text="The ramp holder is missing: re-add this node", icon="ERROR")
        else:
            layout.template_color_ramp(ramp_node, "color_ramp", expand=True)


REF_UNIT_ITEMS = enum_items(REF_UNITS)


class VolRayTFOpacityNode(_TFNode, bpy.types.Node):
    """Opacity per reference length L_ref over the windowed value (a curve times a scale)"""

    bl_idname = "VolRayTFOpacityNode"
    bl_label = "Opacity"
    bl_icon = "MOD_OPACITY"
    kind = tfe.OPACITY_NODE
    helper_kind = "curve"

    error_message: _error_prop()
    helper: PointerProperty(name="Curve Holder", description="Hidden node group holding the opacity curve",
                            type=bpy.types.NodeTree)
    scale: FloatProperty(name="Scale", description="Opacity at the top of the curve: alpha_ref = scale * curve "
                         "(small values give fine control of faint media)", default=1.0, min=0.0, max=1.0,
                         precision=4, update=node_update)
    ref_length: FloatProperty(name="L_ref", description="Reference length: alpha_ref is the opacity of a slab "
                              "this thick (independent of the step)", default=1.0, min=1e-6, soft_max=100.0,
                              precision=4, update=node_update)
    ref_unit: EnumProperty(name="Unit", description="Unit of L_ref", items=REF_UNIT_ITEMS, default="voxel",
                           update=node_update)

    def draw_buttons(self, context, layout):
        self.draw_error(layout)
        draw_opacity(layout, self)

    @property
    def mapping(self):
        node = helper_node(self, "Curve")
        return None if node is None else node.mapping

    def params(self):
        points = curve_points(self.mapping) if self.mapping is not None else ()
        return tfe.OpacityParams(points=points, scale=self.scale, ref_length=self.ref_length, ref_unit=self.ref_unit)

    def signature(self):
        return (self.scale, self.ref_length, self.ref_unit, curve_signature(self.mapping))


def ref_length_label(node):
    """What the node shows for L_ref, e.g. ``'alpha_ref per 1 voxel'``."""
    unit = "voxel" if node.ref_unit == "voxel" else "world unit"
    plural = "" if node.ref_length == 1.0 else "s"
    return f"alpha_ref per {node.ref_length:.4g} {unit}{plural}"


def draw_opacity(layout, node):
    curve_node = helper_node(node, "Curve")
    if curve_node is None:
        layout.label(text="The curve holder is missing: re-add this node", icon="ERROR")
    else:
        layout.template_curve_mapping(curve_node, "mapping")
    layout.prop(node, "scale")
    row = layout.row(align=True)
    row.prop(node, "ref_length")
    row.prop(node, "ref_unit", text="")
    layout.label(text=ref_length_label(node))


class VolRayTFGradientOpacityNode(_TFNode, bpy.types.Node):
    """Opacity factor over the gradient magnitude; connecting it turns on gradients in the renderer"""

    bl_idname = "VolRayTFGradientOpacityNode"
    bl_label = "Gradient Opacity"
    bl_icon = "MOD_SMOOTH"
    kind = tfe.GRADIENT_OPACITY
    helper_kind = "curve"

    error_message: _error_prop()
    helper: PointerProperty(name="Curve Holder", description="Hidden node group holding the gradient curve",
                            type=bpy.types.NodeTree)
    max_gradient: FloatProperty(name="Max Gradient", description="Gradient magnitude at the right end of the "
                                "curve (data units per world unit)", default=1.0, min=1e-9, update=node_update)

    def draw_buttons(self, context, layout):
        self.draw_error(layout)
        curve_node = helper_node(self, "Curve")
        if curve_node is not None:
            layout.template_curve_mapping(curve_node, "mapping")
        layout.prop(self, "max_gradient")

    @property
    def mapping(self):
        node = helper_node(self, "Curve")
        return None if node is None else node.mapping

    def params(self):
        points = curve_points(self.mapping) if self.mapping is not None else ((0.0, 1.0),)
        return tfe.GradientOpacityParams(points=tuple((x * self.max_gradient, y) for x, y in points))

    def signature(self):
        return (self.max_gradient, curve_signature(self.mapping))


class VolRayTFOutputNode(_TFNode, bpy.types.Node):
    """The transfer function the volume is rendered with"""

    bl_idname = "VolRayTFOutputNode"
    bl_label = "Output"
    bl_icon = "OUTPUT"
    kind = tfe.OUTPUT

    error_message: _error_prop()

    def draw_buttons(self, context, layout):
        self.draw_error(layout)
        tf = last_valid_tf(self.id_data)
        if tf is not None:
            layout.label(text=f"Window {tf.domain[0]:.5g} .. {tf.domain[1]:.5g}")
            layout.label(text="Gradient opacity: on" if tf.needs_gradient else "Gradient opacity: off")

    def params(self):
        return None


NODE_CLASSES = (VolRayTFVolumeInputNode, VolRayTFWindowNode, VolRayTFColorMapNode, VolRayTFOpacityNode,
                VolRayTFGradientOpacityNode, VolRayTFOutputNode)


# -- the Add menu --------------------------------------------------------------------------------------


class VolRayNodeCategory(NodeCategory):
    @classmethod
    def poll(cls, context):
        return getattr(context.space_data, "tree_type", "") == TREE_IDNAME


NODE_CATEGORIES = [
    VolRayNodeCategory("VOLRAY_TF_INPUT", "Input", items=[NodeItem(VolRayTFVolumeInputNode.bl_idname)]),
    VolRayNodeCategory("VOLRAY_TF_MAP", "Transfer Function", items=[
        NodeItem(VolRayTFWindowNode.bl_idname), NodeItem(VolRayTFColorMapNode.bl_idname),
        NodeItem(VolRayTFOpacityNode.bl_idname), NodeItem(VolRayTFGradientOpacityNode.bl_idname)]),
    VolRayNodeCategory("VOLRAY_TF_OUTPUT", "Output", items=[NodeItem(VolRayTFOutputNode.bl_idname)]),
]
