"""The standard shape of a TF tree (Volume Input -> Window -> Colour Map + Opacity -> Output): building it,
finding its nodes, writing a ``TransferFunction`` into it, and the volume it is edited for.
"""

from __future__ import annotations

import bpy

from ...core import tf_graph as tfe
from .evaluation import TREE_IDNAME, node_kind, on_tree_changed
from .nodes import (
    VolRayTFColorMapNode,
    VolRayTFGradientOpacityNode,
    VolRayTFOpacityNode,
    VolRayTFOutputNode,
    VolRayTFVolumeInputNode,
    VolRayTFWindowNode,
)
from .widgets import set_curve_points, set_ramp_points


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


def upstream(socket):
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
        node = upstream(out.inputs[socket])
        if node is not None and node_kind(node) == kind:
            found[kind] = node
    if tfe.COLORMAP in found:
        node = upstream(found[tfe.COLORMAP].inputs["Windowed"])
        if node is not None and node_kind(node) == tfe.WINDOW:
            found[tfe.WINDOW] = node
            vin = upstream(node.inputs["Values"])
            if vin is not None and node_kind(vin) == tfe.VOLUME_INPUT:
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



def bound_volume(tree, node=None, context=None):
    """The VolRay object a tree is edited for: the Volume Input's, else the active object if it is one."""
    vin = None
    if node is not None and "Values" in node.inputs:
        vin = upstream(node.inputs["Values"])
    if vin is None:
        vin = path_nodes(tree).get(tfe.VOLUME_INPUT)
    if vin is not None and node_kind(vin) == tfe.VOLUME_INPUT and vin.volume is not None:
        return vin.volume
    obj = getattr(context, "object", None) if context is not None else None
    if obj is not None and obj.volray.is_volume:
        return obj
    return None
