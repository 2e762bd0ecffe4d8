"""The VolRay transfer-function node tree (bpy glue): sockets, nodes, widgets, evaluation, the standard shape.

Modules, bottom to top: ``widgets`` (helper data-blocks for Blender's curve and ramp widgets),
``sockets``, ``evaluation`` (reading, the per-tree cache, messages, live updates), ``volume_info``
(the bound volume's data and histogram), ``nodes`` (the tree type and its nodes), ``defaults``
(building, finding and writing the standard tree). The pure graph evaluation is ``addon/core/tf_graph.py``.
This package's names below are what callers use.
"""

from __future__ import annotations

import bpy
import nodeitems_utils

from .. import session
from .defaults import apply_tf, bound_volume, new_default_tree, path_nodes, upstream
from .evaluation import (
    TREE_IDNAME,
    clear_caches,
    evaluate_tree,
    is_tf_tree,
    node_kind,
    on_depsgraph_update,
    on_tree_changed,
    tag_redraw,
    tree_signature,
    tree_spec,
    tree_tf,
    tree_tf_or_last_valid,
    validate,
)
from .nodes import (
    NODE_CATEGORIES,
    NODE_CLASSES,
    VolRayTFColorMapNode,
    VolRayTFGradientOpacityNode,
    VolRayTFOpacityNode,
    VolRayTFOutputNode,
    VolRayTFTree,
    VolRayTFVolumeInputNode,
    VolRayTFWindowNode,
    draw_colormap,
    draw_opacity,
    draw_window,
    ref_length_label,
)
from .sockets import SOCKET_CLASSES
from .volume_info import cached_histogram, compute_histogram, refresh_volume_info, volume_data
from .widgets import CURVE_SAMPLES, HELPER_PREFIX, curve_points, ramp_points, set_curve_points, set_ramp_points

__all__ = ["TREE_IDNAME", "HELPER_PREFIX", "CURVE_SAMPLES", "NODE_CLASSES", "is_tf_tree", "node_kind",
           "tree_signature", "tree_spec", "evaluate_tree", "tree_tf", "tree_tf_or_last_valid", "validate",
           "clear_caches", "tag_redraw", "on_tree_changed", "new_default_tree", "apply_tf", "path_nodes", "upstream",
           "bound_volume", "volume_data", "cached_histogram", "compute_histogram", "refresh_volume_info",
           "set_curve_points", "curve_points", "set_ramp_points", "ramp_points", "draw_window", "draw_colormap",
           "draw_opacity", "ref_length_label", "VolRayTFTree", "VolRayTFVolumeInputNode", "VolRayTFWindowNode",
           "VolRayTFColorMapNode", "VolRayTFOpacityNode", "VolRayTFGradientOpacityNode", "VolRayTFOutputNode",
           "register", "unregister"]

_CLASSES = (*SOCKET_CLASSES, VolRayTFTree, *NODE_CLASSES)
_CATEGORIES = "VOLRAY_TF_NODES"


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    nodeitems_utils.register_node_categories(_CATEGORIES, NODE_CATEGORIES)
    session.current().handlers.add("depsgraph_update_post", on_depsgraph_update)


def unregister():
    session.current().handlers.remove("depsgraph_update_post", on_depsgraph_update)
    nodeitems_utils.unregister_node_categories(_CATEGORIES)
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
    clear_caches()
    session.current().histograms.clear()
