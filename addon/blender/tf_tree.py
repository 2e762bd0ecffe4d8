"""The VolRay transfer-function node tree (bpy glue): tree, sockets, nodes, evaluation cache.

Nodes hold their parameters as real Blender properties (saved in the .blend, undoable,
animatable). The Colour Map's custom ramp and the Opacity / Gradient Opacity curves use
Blender's own widgets, which only exist on data-blocks: each such node owns a hidden helper
shader node group (name starting with ``.VolRayTF``) holding one Colour Ramp or Float Curve
node, created in ``init``/``copy`` and removed in ``free``.

``tree_tf(tree)`` reads the tree into ``tf_tree_eval`` dataclasses and evaluates it. Results
are cached per tree under a signature of every value the nodes hold (cheap to read), so a
draw with nothing changed never re-evaluates (``stats`` counts evaluations and hits).
"""

from __future__ import annotations

import bpy
import nodeitems_utils
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, PointerProperty, StringProperty
from nodeitems_utils import NodeCategory, NodeItem

from ..core import tf_graph as tfe
from ..core.choices import AUTO_WINDOWS, REF_UNITS, WINDOW_MODES, enum_items
from ..core.colormaps import COLORMAPS

TREE_IDNAME = "VolRayTransferFunctionTree"
HELPER_PREFIX = ".VolRayTF"
CURVE_SAMPLES = 257  # CurveMapping's own table has 256 segments
ERROR_COLOR = (0.6, 0.12, 0.1)

stats = {"evaluations": 0, "cache_hits": 0, "validations": 0}
"""Counters for tests and benchmarks: tree evaluations, cache hits, validations (update callbacks)."""

_cache: dict = {}  # tree session_uid -> (signature, tf or None, TreeError or None)
_last_valid: dict = {}  # tree session_uid -> last TransferFunction that evaluated
_validating = set()


def is_tf_tree(tree):
    return tree is not None and getattr(tree, "bl_idname", "") == TREE_IDNAME


# -- live updates ------------------------------------------------------------------------------------


def tag_redraw():
    """Redraw every 3D view and node editor (viewport renders re-collect their TF on draw)."""
    for wm in bpy.data.window_managers:
        for window in wm.windows:
            for area in window.screen.areas:
                if area.type in {"VIEW_3D", "NODE_EDITOR"}:
                    area.tag_redraw()


def on_tree_changed(tree):
    """Validate the tree (messages on nodes) and redraw; called by every update path."""
    if not is_tf_tree(tree) or tree.session_uid in _validating:
        return
    _validating.add(tree.session_uid)
    try:
        validate(tree)
    finally:
        _validating.discard(tree.session_uid)
    tag_redraw()


def _node_update(self, context):
    on_tree_changed(self.id_data)


# -- sockets -----------------------------------------------------------------------------------------


class _Socket:
    def draw(self, context, layout, node, text):
        layout.label(text=text)

    @classmethod
    def draw_color_simple(cls):
        return cls.socket_color


class VolRayValuesSocket(_Socket, bpy.types.NodeSocket):
    """Data values of the bound volume, in data units"""

    bl_idname = "VolRayNodeSocketValues"
    bl_label = "Data Values"
    socket_color = (0.63, 0.63, 0.63, 1.0)


class VolRayWindowedSocket(_Socket, bpy.types.NodeSocket):
    """Windowed value t in [0, 1]"""

    bl_idname = "VolRayNodeSocketWindowed"
    bl_label = "Windowed Value"
    socket_color = (0.2, 0.6, 1.0, 1.0)


class VolRayColorSocket(_Socket, bpy.types.NodeSocket):
    """Colour over the windowed value"""

    bl_idname = "VolRayNodeSocketColor"
    bl_label = "Colour"
    socket_color = (0.78, 0.78, 0.16, 1.0)


class VolRayOpacitySocket(_Socket, bpy.types.NodeSocket):
    """Opacity per reference length over the windowed value"""

    bl_idname = "VolRayNodeSocketOpacity"
    bl_label = "Opacity"
    socket_color = (0.9, 0.9, 0.9, 1.0)


class VolRayGradientSocket(_Socket, bpy.types.NodeSocket):
    """Opacity factor over the gradient magnitude"""

    bl_idname = "VolRayNodeSocketGradient"
    bl_label = "Gradient Opacity"
    socket_color = (0.85, 0.4, 0.85, 1.0)


SOCKET_IDNAMES = {tfe.VALUES: VolRayValuesSocket.bl_idname, tfe.WINDOWED: VolRayWindowedSocket.bl_idname,
                  tfe.COLOR: VolRayColorSocket.bl_idname, tfe.OPACITY: VolRayOpacitySocket.bl_idname,
                  tfe.GRADIENT: VolRayGradientSocket.bl_idname}


# -- tree --------------------------------------------------------------------------------------------


class VolRayTFTree(bpy.types.NodeTree):
    """VolRay transfer function: data value to colour and opacity, in data units"""

    bl_idname = TREE_IDNAME
    bl_label = "VolRay Transfer Function"
    bl_icon = "COLOR"

    def update(self):
        on_tree_changed(self)


# -- helper data-blocks for Blender's widgets ----------------------------------------------------------


def _new_helper(kind):
    group = bpy.data.node_groups.new(f"{HELPER_PREFIX} {kind}", "ShaderNodeTree")
    if kind == "ramp":
        node = group.nodes.new("ShaderNodeValToRGB")
        node.name = "Ramp"
    else:
        node = group.nodes.new("ShaderNodeFloatCurve")
        node.name = "Curve"
        mapping = node.mapping
        mapping.extend = "HORIZONTAL"  # constant beyond the end points, like the TF model
        for point in mapping.curves[0].points:
            point.handle_type = "VECTOR"  # piecewise linear: read back exactly as its control points
        mapping.update()
    return group


def _copy_helper(group, kind):
    return group.copy() if group is not None else _new_helper(kind)


def _remove_helper(group):
    if group is not None and group.name in bpy.data.node_groups and group.users <= 1:
        bpy.data.node_groups.remove(group)


def _helper_node(node, name):
    group = node.helper
    return None if group is None else group.nodes.get(name)


def set_curve_points(mapping, points):
    """Make the curve's control points ``points`` (x, y), all with vector handles (straight segments)."""
    points = [(float(x), float(y)) for x, y in points]
    if len(points) == 1:
        points = [(0.0, points[0][1]), (1.0, points[0][1])]
    curve = mapping.curves[0]
    while len(curve.points) > max(len(points), 2):
        curve.points.remove(curve.points[-1])
    while len(curve.points) < len(points):
        curve.points.new(0.5, 0.5)
    for point, (x, y) in zip(curve.points, points):
        point.location = (x, y)
        point.handle_type = "VECTOR"
    mapping.update()


def curve_points(mapping):
    """The curve as ``(x, y)`` control points of a piecewise-linear function on [0, 1], y clipped to [0, 1].

    All-vector-handle curves are straight between their points and are returned as those points
    (exact); any other curve is sampled at ``CURVE_SAMPLES`` positions and simplified.
    """
    curve = mapping.curves[0]
    pts = [(float(p.location[0]), float(p.location[1])) for p in curve.points]
    xs = [x for x, _ in pts]
    linear = all(p.handle_type == "VECTOR" for p in curve.points)
    increasing = all(b > a for a, b in zip(xs, xs[1:]))
    covers = mapping.extend == "HORIZONTAL" or (xs[0] <= 0.0 and xs[-1] >= 1.0)
    if linear and increasing and covers and all(0.0 <= x <= 1.0 for x in xs):
        return tuple((x, min(max(y, 0.0), 1.0)) for x, y in pts)
    mapping.initialize()
    t = np.linspace(0.0, 1.0, CURVE_SAMPLES)
    y = np.clip([mapping.evaluate(curve, float(x)) for x in t], 0.0, 1.0)
    return tfe.simplify_points(np.column_stack([t, y]), tolerance=1e-6)


def set_ramp_points(ramp, color_points):
    """Make the ramp linear RGB with one element per ``(t, r, g, b)`` point (colours clipped to [0, 1])."""
    ramp.interpolation = "LINEAR"
    ramp.color_mode = "RGB"
    elements = ramp.elements
    while len(elements) > 1:
        elements.remove(elements[-1])
    first = True
    for t, r, g, b in color_points:
        element = elements[0] if first else elements.new(float(t))
        element.position = float(t)
        element.color = (min(r, 1.0), min(g, 1.0), min(b, 1.0), 1.0)
        first = False


def ramp_points(ramp):
    """The ramp as linear-RGB ``(t, r, g, b)`` points: its elements if linear RGB, else sampled."""
    elements = list(ramp.elements)
    positions = [float(e.position) for e in elements]
    increasing = all(b > a for a, b in zip(positions, positions[1:]))
    if ramp.interpolation == "LINEAR" and ramp.color_mode == "RGB" and increasing:
        return tuple((p, *(max(float(c), 0.0) for c in e.color[:3])) for p, e in zip(positions, elements))
    t = np.linspace(0.0, 1.0, CURVE_SAMPLES)
    rgb = np.array([ramp.evaluate(float(x))[:3] for x in t], dtype=np.float64).clip(0.0, None)
    return tfe.simplify_points(np.column_stack([t, rgb]), tolerance=1e-5)


# -- nodes ---------------------------------------------------------------------------------------------


def _error_prop():
    return StringProperty(name="Error", description="Why this node cannot be evaluated (empty when it can)",
                          default="", options={"SKIP_SAVE"})


class _TFNode:
    kind = ""
    helper_kind = None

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
            self.helper = _new_helper(self.helper_kind)
        self.width = 240 if self.helper_kind else 180

    def copy(self, node):
        if self.helper_kind:
            self.helper = _copy_helper(node.helper, self.helper_kind)

    def free(self):
        if self.helper_kind:
            _remove_helper(self.helper)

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
    _node_update(self, context)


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
    from ..core.windowing import level_width, window_from_level_width

    # Keep both parameterisations equal, so switching mode never moves the window.
    if self.mode == "LEVEL_WIDTH":
        self.level, self.width = level_width(self.lo, self.hi) if self.hi >= self.lo else (self.level, self.width)
    else:
        self.lo, self.hi = window_from_level_width(self.level, self.width)
    _node_update(self, context)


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
                      update=_node_update)
    hi: FloatProperty(name="Max", description="Data value mapped to t = 1 (data units)", default=1.0,
                      update=_node_update)
    level: FloatProperty(name="Level", description="Centre of the window (data units)", default=0.5,
                         update=_node_update)
    width: FloatProperty(name="Width", description="Width of the window (data units)", default=1.0, min=0.0,
                         update=_node_update)
    gamma: FloatProperty(name="Gamma", description="Exponent applied to the windowed value: t = s ** gamma",
                         default=1.0, min=1e-3, soft_min=0.1, soft_max=10.0, update=_node_update)
    invert: BoolProperty(name="Invert", description="Reverse the window (Min maps to t = 1)", default=False,
                         update=_node_update)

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
                           items=COLORMAP_ITEMS, default="grayscale", update=_node_update)
    helper: PointerProperty(name="Ramp Holder", description="Hidden node group holding the custom colour ramp",
                            type=bpy.types.NodeTree)

    def draw_buttons(self, context, layout):
        self.draw_error(layout)
        draw_colormap(layout, self)

    @property
    def ramp(self):
        node = _helper_node(self, "Ramp")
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
        return (self.colormap, ramp.interpolation, ramp.color_mode, ramp.hue_interpolation,
                tuple((e.position, tuple(e.color)) for e in ramp.elements))


def draw_colormap(layout, node):
    layout.prop(node, "colormap", text="")
    if node.colormap == "CUSTOM":
        ramp_node = _helper_node(node, "Ramp")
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
                         precision=4, update=_node_update)
    ref_length: FloatProperty(name="L_ref", description="Reference length: alpha_ref is the opacity of a slab "
                              "this thick (independent of the step)", default=1.0, min=1e-6, soft_max=100.0,
                              precision=4, update=_node_update)
    ref_unit: EnumProperty(name="Unit", description="Unit of L_ref", items=REF_UNIT_ITEMS, default="voxel",
                           update=_node_update)

    def draw_buttons(self, context, layout):
        self.draw_error(layout)
        draw_opacity(layout, self)

    @property
    def mapping(self):
        node = _helper_node(self, "Curve")
        return None if node is None else node.mapping

    def params(self):
        points = curve_points(self.mapping) if self.mapping is not None else ()
        return tfe.OpacityParams(points=points, scale=self.scale, ref_length=self.ref_length, ref_unit=self.ref_unit)

    def signature(self):
        return (self.scale, self.ref_length, self.ref_unit, _curve_signature(self.mapping))


def _curve_signature(mapping):
    if mapping is None:
        return None
    return (mapping.extend, tuple((tuple(p.location), p.handle_type) for p in mapping.curves[0].points))


def ref_length_label(node):
    """What the node shows for L_ref, e.g. ``'alpha_ref per 1 voxel'``."""
    unit = "voxel" if node.ref_unit == "voxel" else "world unit"
    plural = "" if node.ref_length == 1.0 else "s"
    return f"alpha_ref per {node.ref_length:.4g} {unit}{plural}"


def draw_opacity(layout, node):
    curve_node = _helper_node(node, "Curve")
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
                                "curve (data units per world unit)", default=1.0, min=1e-9, update=_node_update)

    def draw_buttons(self, context, layout):
        self.draw_error(layout)
        curve_node = _helper_node(self, "Curve")
        if curve_node is not None:
            layout.template_curve_mapping(curve_node, "mapping")
        layout.prop(self, "max_gradient")

    @property
    def mapping(self):
        node = _helper_node(self, "Curve")
        return None if node is None else node.mapping

    def params(self):
        points = curve_points(self.mapping) if self.mapping is not None else ((0.0, 1.0),)
        return tfe.GradientOpacityParams(points=tuple((x * self.max_gradient, y) for x, y in points))

    def signature(self):
        return (self.max_gradient, _curve_signature(self.mapping))


class VolRayTFOutputNode(_TFNode, bpy.types.Node):
    """The transfer function the volume is rendered with"""

    bl_idname = "VolRayTFOutputNode"
    bl_label = "Output"
    bl_icon = "OUTPUT"
    kind = tfe.OUTPUT

    error_message: _error_prop()

    def draw_buttons(self, context, layout):
        self.draw_error(layout)
        tf = _last_valid.get(self.id_data.session_uid)
        if tf is not None:
            layout.label(text=f"Window {tf.domain[0]:.5g} .. {tf.domain[1]:.5g}")
            layout.label(text="Gradient opacity: on" if tf.needs_gradient else "Gradient opacity: off")

    def params(self):
        return None


NODE_CLASSES = (VolRayTFVolumeInputNode, VolRayTFWindowNode, VolRayTFColorMapNode, VolRayTFOpacityNode,
                VolRayTFGradientOpacityNode, VolRayTFOutputNode)
_KIND_BY_IDNAME = {cls.bl_idname: cls.kind for cls in NODE_CLASSES}


# -- reading and evaluating the tree -------------------------------------------------------------------


def _node_kind(node):
    if node.bl_idname in _KIND_BY_IDNAME:
        return _KIND_BY_IDNAME[node.bl_idname]
    if node.bl_idname == "NodeReroute":
        return tfe.REROUTE
    if node.bl_idname == "NodeFrame":
        return tfe.FRAME
    return node.bl_idname


def tree_signature(tree):
    """Every value the evaluation depends on, as a hashable tuple (cheap: no curve sampling)."""
    nodes = tuple((n.name, n.bl_idname, n.mute, n.signature() if n.bl_idname in _KIND_BY_IDNAME else ())
                  for n in tree.nodes)
    links = tuple((link.from_node.name, link.from_socket.identifier, link.to_node.name,
                   link.to_socket.identifier, link.is_muted) for link in tree.links)
    return nodes, links


def tree_spec(tree):
    """The tree as plain ``tf_tree_eval`` dataclasses (widgets sampled into control points)."""
    nodes = []
    for node in tree.nodes:
        kind = _node_kind(node)
        if kind == tfe.FRAME:
            continue
        params = node.params() if node.bl_idname in _KIND_BY_IDNAME else None
        nodes.append(tfe.NodeSpec(name=node.name, kind=kind, params=params, muted=node.mute))
    links = tuple(tfe.LinkSpec(link.from_node.name, link.from_socket.identifier, link.to_node.name,
                               link.to_socket.identifier)
                  for link in tree.links if not link.is_muted and _node_kind(link.from_node) != tfe.FRAME)
    return tfe.TreeSpec(nodes=tuple(nodes), links=links)


def evaluate_tree(tree):
    """``(tf, error)`` of a tree, through the per-tree cache; never raises ``TreeError``."""
    key = tree.session_uid
    signature = tree_signature(tree)
    hit = _cache.get(key)
    if hit is not None and hit[0] == signature:
        stats["cache_hits"] += 1
        return hit[1], hit[2]
    stats["evaluations"] += 1
    tf, error = tfe.diagnose(tree_spec(tree))
    _cache[key] = (signature, tf, error)
    if tf is not None:
        _last_valid[key] = tf
    return tf, error


def tree_tf(tree):
    """The tree's ``TransferFunction``; raises ``tf_tree_eval.TreeError`` if the tree is invalid."""
    tf, error = evaluate_tree(tree)
    if error is not None:
        raise error
    return tf


def tree_tf_or_last_valid(tree):
    """``(tf, error)``: the tree's TF, or, while it is invalid, the last TF it had (None if never valid)."""
    tf, error = evaluate_tree(tree)
    if error is None:
        return tf, None
    return _last_valid.get(tree.session_uid), error


def validate(tree):
    """Evaluate and put the error message (and a red colour) on the node at fault, clearing the others."""
    stats["validations"] += 1
    _tf, error = evaluate_tree(tree)
    for node in tree.nodes:
        if node.bl_idname not in _KIND_BY_IDNAME:
            continue
        if error is None:
            message = ""
        elif error.node is None:
            message = error.message  # a tree-level problem: every node shows it
        else:
            message = error.message if node.name == error.node else ""
        if node.error_message != message:
            if message and not node.error_message:
                node.use_custom_color = True
                node.color = ERROR_COLOR
            elif not message:
                node.use_custom_color = False
            node.error_message = message


def clear_caches():
    _cache.clear()
    _last_valid.clear()


# -- building and writing trees ---------------------------------------------------------------------------


def _add(tree, cls, location, name=None):
    node = tree.nodes.new(cls.bl_idname)
    node.location = location
    if name:
        node.name = name
        node.label = ""
    return node


def new_default_tree(name, volume_object=None, domain=(0.0, 1.0)):
    """A tree Volume Input -> Window -> Colour Map + Opacity -> Output (grayscale, opacity ramp 0 -> 1)."""
    tree = bpy.data.node_groups.new(name, TREE_IDNAME)
    _build_default(tree, volume_object)
    win = path_nodes(tree)[tfe.WINDOW]
    win.lo, win.hi = domain
    on_tree_changed(tree)
    return tree


def _build_default(tree, volume):
    vin = _add(tree, VolRayTFVolumeInputNode, (-700, 0), "Volume Input")
    win = _add(tree, VolRayTFWindowNode, (-450, 0), "Window")
    cmap = _add(tree, VolRayTFColorMapNode, (-150, 200), "Colour Map")
    opac = _add(tree, VolRayTFOpacityNode, (-150, -150), "Opacity")
    out = _add(tree, VolRayTFOutputNode, (200, 0), "Output")
    tree.links.new(vin.outputs["Values"], win.inputs["Values"])
    tree.links.new(win.outputs["Windowed"], cmap.inputs["Windowed"])
    tree.links.new(win.outputs["Windowed"], opac.inputs["Windowed"])
    tree.links.new(cmap.outputs["Colour"], out.inputs["Colour"])
    tree.links.new(opac.outputs["Opacity"], out.inputs["Opacity"])
    if volume is not None:
        vin.volume = volume


def _upstream(socket):
    """Node feeding an input socket, through reroutes (None if unlinked)."""
    while socket.is_linked:
        node = socket.links[0].from_node
        if node.bl_idname != "NodeReroute":
            return node
        socket = node.inputs[0]
    return None


def path_nodes(tree):
    """The nodes of the supported shape, by kind, found from the single Output (missing ones absent)."""
    outputs = [n for n in tree.nodes if n.bl_idname == VolRayTFOutputNode.bl_idname]
    found = {}
    if len(outputs) != 1:
        return found
    out = found[tfe.OUTPUT] = outputs[0]
    for socket, kind in (("Colour", tfe.COLORMAP), ("Opacity", tfe.OPACITY_NODE),
                         ("Gradient Opacity", tfe.GRADIENT_OPACITY)):
        node = _upstream(out.inputs[socket])
        if node is not None and _node_kind(node) == kind:
            found[kind] = node
    if tfe.COLORMAP in found:
        node = _upstream(found[tfe.COLORMAP].inputs["Windowed"])
        if node is not None and _node_kind(node) == tfe.WINDOW:
            found[tfe.WINDOW] = node
            vin = _upstream(node.inputs["Values"])
            if vin is not None and _node_kind(vin) == tfe.VOLUME_INPUT:
                found[tfe.VOLUME_INPUT] = vin
    return found


def apply_tf(tree, tf):
    """Write a ``TransferFunction`` into a tree's nodes (rebuilding the standard shape if it is broken).

    The curve and ramp hold float32, so the tree evaluates back to ``tf`` within float32 rounding.
    """
    window, cmap, opacity, gradient = tfe.params_from_tf(tf)
    nodes = path_nodes(tree)
    needed = (tfe.OUTPUT, tfe.COLORMAP, tfe.OPACITY_NODE, tfe.WINDOW, tfe.VOLUME_INPUT)
    if not all(k in nodes for k in needed):
        volume = nodes.get(tfe.VOLUME_INPUT).volume if tfe.VOLUME_INPUT in nodes else None
        for node in list(tree.nodes):
            tree.nodes.remove(node)
        _build_default(tree, volume)
        nodes = path_nodes(tree)
    win = nodes[tfe.WINDOW]
    win.mode = "MIN_MAX"
    win.lo, win.hi = window.lo, window.hi
    win.level, win.width = window.level, window.width
    win.gamma, win.invert = window.gamma, window.invert
    cm = nodes[tfe.COLORMAP]
    if cmap.colormap is not None:
        cm.colormap = cmap.colormap
    else:
        set_ramp_points(cm.ramp, cmap.color_points)
        cm.colormap = "CUSTOM"
    op = nodes[tfe.OPACITY_NODE]
    set_curve_points(op.mapping, opacity.points)
    op.scale, op.ref_length, op.ref_unit = opacity.scale, opacity.ref_length, opacity.ref_unit
    out = nodes[tfe.OUTPUT]
    grad_node = nodes.get(tfe.GRADIENT_OPACITY)
    if gradient is None:
        for link in list(out.inputs["Gradient Opacity"].links):
            tree.links.remove(link)
    else:
        if grad_node is None:
            grad_node = _add(tree, VolRayTFGradientOpacityNode, (-150, -500))
            tree.links.new(nodes[tfe.VOLUME_INPUT].outputs["Values"], grad_node.inputs["Values"])
            tree.links.new(grad_node.outputs["Gradient Opacity"], out.inputs["Gradient Opacity"])
        grad_node.mute = False
        g_max = max(g for g, _ in gradient.points) or 1.0
        grad_node.max_gradient = g_max
        set_curve_points(grad_node.mapping, [(g / g_max, f) for g, f in gradient.points])
    on_tree_changed(tree)


# -- the bound volume ---------------------------------------------------------------------------------------

_histograms: dict = {}  # (path, options json) -> windowing.Histogram, computed by operators, shown by panels


def volume_data(obj):
    """``(key, VolumeData)`` of a VolRay object through the shared data cache (reads the file once)."""
    import json

    from ..render import resource_cache

    settings = obj.volray
    options = json.loads(settings.read_options or "{}")
    return resource_cache.data_cache().get(bpy.path.abspath(settings.source_path), options)


def _histogram_key(obj):
    return (bpy.path.abspath(obj.volray.source_path), obj.volray.read_options or "{}")


def cached_histogram(obj):
    """The histogram an operator computed for this object's data, or None (draw code never computes it)."""
    return _histograms.get(_histogram_key(obj)) if obj is not None else None


def compute_histogram(obj, bins=256):
    from ..core import windowing

    _key, volume = volume_data(obj)
    hist = windowing.histogram(volume.array, bins=bins)
    _histograms[_histogram_key(obj)] = hist
    return hist, volume


def refresh_volume_info(node):
    """Fill a Volume Input node's range, percentiles and summary from its volume (reads the data once)."""
    from ..core import windowing

    obj = node.volume
    if obj is None or not obj.volray.source_path:
        node.summary = ""
        return
    hist, volume = compute_histogram(obj)
    node.data_min, node.data_max = windowing.data_range(volume.array)
    node.data_p_lo, node.data_p_hi = windowing.data_range(volume.array, percentiles=(0.5, 99.5))
    peak = float(hist.centers[int(np.argmax(hist.counts))])
    node.summary = f"{volume.array.size:,} voxels, peak at {peak:.5g}, {hist.nonfinite} non-finite"


def bound_volume(tree, node=None, context=None):
    """The VolRay object a tree is edited for: the Volume Input's, else the active object if it is one."""
    vin = None
    if node is not None and "Values" in node.inputs:
        vin = _upstream(node.inputs["Values"])
    if vin is None:
        vin = path_nodes(tree).get(tfe.VOLUME_INPUT)
    if vin is not None and _node_kind(vin) == tfe.VOLUME_INPUT and vin.volume is not None:
        return vin.volume
    obj = getattr(context, "object", None) if context is not None else None
    if obj is not None and obj.volray.is_volume:
        return obj
    return None


# -- handlers and registration ---------------------------------------------------------------------------------


def _owner_trees(helper):
    for tree in bpy.data.node_groups:
        if is_tf_tree(tree) and any(getattr(n, "helper", None) == helper for n in tree.nodes):
            yield tree


@bpy.app.handlers.persistent
def _on_depsgraph_update(scene, depsgraph):
    # Edits of a ramp or curve change the helper group, not the TF tree: revalidate its owners.
    for update in depsgraph.updates:
        id_ = getattr(update.id, "original", update.id)
        if isinstance(id_, bpy.types.NodeTree):
            if is_tf_tree(id_):
                on_tree_changed(id_)
            elif id_.name.startswith(HELPER_PREFIX):
                for tree in _owner_trees(id_):
                    on_tree_changed(tree)


@bpy.app.handlers.persistent
def _on_load_pre(*_args):
    clear_caches()
    _histograms.clear()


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

_CLASSES = (VolRayValuesSocket, VolRayWindowedSocket, VolRayColorSocket, VolRayOpacitySocket,
            VolRayGradientSocket, VolRayTFTree, *NODE_CLASSES)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    nodeitems_utils.register_node_categories("VOLRAY_TF_NODES", NODE_CATEGORIES)
    bpy.app.handlers.depsgraph_update_post.append(_on_depsgraph_update)
    bpy.app.handlers.load_pre.append(_on_load_pre)


def unregister():
    for handlers, fn in ((bpy.app.handlers.load_pre, _on_load_pre),
                         (bpy.app.handlers.depsgraph_update_post, _on_depsgraph_update)):
        if fn in handlers:
            handlers.remove(fn)
    nodeitems_utils.unregister_node_categories("VOLRAY_TF_NODES")
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
    clear_caches()
    _histograms.clear()
