"""Reading a TF node tree and evaluating it, with a per-tree cache; validation messages on the nodes.

``tree_tf(tree)`` reads the tree into ``tf_graph`` dataclasses and evaluates it (the pure graph
evaluation is ``addon/core/tf_graph.py``). Results are cached per tree under a signature of every
value the nodes hold (cheap to read), so a draw with nothing changed never re-evaluates; the cache
and its counters are the session's (``session.current().tf_evaluations``).
"""

from __future__ import annotations

import bpy

from ...core import tf_graph as tfe
from .. import session
from .widgets import HELPER_PREFIX

TREE_IDNAME = "VolRayTransferFunctionTree"
ERROR_COLOR = (0.6, 0.12, 0.1)


def is_tf_tree(tree):
    return tree is not None and getattr(tree, "bl_idname", "") == TREE_IDNAME


def is_volray_node(node) -> bool:
    """Whether a node is one of VolRay's TF nodes (they carry their ``tf_graph`` kind; Blender's do not)."""
    return bool(getattr(node, "kind", ""))


def node_kind(node):
    """The ``tf_graph`` kind of a node: a VolRay node's own, reroute, frame, or the idname of anything else."""
    if is_volray_node(node):
        return node.kind
    if node.bl_idname == "NodeReroute":
        return tfe.REROUTE
    if node.bl_idname == "NodeFrame":
        return tfe.FRAME
    return node.bl_idname


# -- reading ---------------------------------------------------------------------------------------------------


def tree_signature(tree):
    """Every value the evaluation depends on, as a hashable tuple (cheap: no curve sampling)."""
    nodes = tuple((n.name, n.bl_idname, n.mute, n.signature() if is_volray_node(n) else ()) for n in tree.nodes)
    links = tuple((link.from_node.name, link.from_socket.identifier, link.to_node.name,
                   link.to_socket.identifier, link.is_muted) for link in tree.links)
    return nodes, links


def tree_spec(tree):
    """The tree as plain ``tf_graph`` dataclasses (widgets sampled into control points)."""
    nodes = []
    for node in tree.nodes:
        kind = node_kind(node)
        if kind == tfe.FRAME:
            continue
        params = node.params() if is_volray_node(node) else None
        nodes.append(tfe.NodeSpec(name=node.name, kind=kind, params=params, muted=node.mute))
    links = tuple(tfe.LinkSpec(link.from_node.name, link.from_socket.identifier, link.to_node.name,
                               link.to_socket.identifier)
                  for link in tree.links if not link.is_muted and node_kind(link.from_node) != tfe.FRAME)
    return tfe.TreeSpec(nodes=tuple(nodes), links=links)


# -- evaluating ------------------------------------------------------------------------------------------------


def evaluate_tree(tree):
    """``(tf, error)`` of a tree, through the per-tree cache; never raises ``TreeError``."""
    cache = session.current().tf_evaluations
    key = tree.session_uid
    signature = tree_signature(tree)
    hit = cache.results.get(key)
    if hit is not None and hit[0] == signature:
        cache.stats["cache_hits"] += 1
        return hit[1], hit[2]
    cache.stats["evaluations"] += 1
    tf, error = tfe.diagnose(tree_spec(tree))
    cache.results[key] = (signature, tf, error)
    if tf is not None:
        cache.last_valid[key] = tf
    return tf, error


def tree_tf(tree):
    """The tree's ``TransferFunction``; raises ``tf_graph.TreeError`` if the tree is invalid."""
    tf, error = evaluate_tree(tree)
    if error is not None:
        raise error
    return tf


def last_valid_tf(tree):
    """The last TF the tree evaluated to in this file, or None."""
    return session.current().tf_evaluations.last_valid.get(tree.session_uid)


def tree_tf_or_last_valid(tree):
    """``(tf, error)``: the tree's TF, or, while it is invalid, the last TF it had (None if never valid)."""
    tf, error = evaluate_tree(tree)
    if error is None:
        return tf, None
    return last_valid_tf(tree), error


def clear_caches():
    session.current().tf_evaluations.clear()


# -- messages on the nodes -------------------------------------------------------------------------------------


def validate(tree):
    """Evaluate and put the error message (and a red colour) on the node at fault, clearing the others."""
    session.current().tf_evaluations.stats["validations"] += 1
    _tf, error = evaluate_tree(tree)
    for node in tree.nodes:
        if not is_volray_node(node):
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


# -- live updates ----------------------------------------------------------------------------------------------


def tag_redraw():
    """Redraw every 3D view and node editor (viewport renders re-collect their TF on draw)."""
    for wm in bpy.data.window_managers:
        for window in wm.windows:
            for area in window.screen.areas:
                if area.type in {"VIEW_3D", "NODE_EDITOR"}:
                    area.tag_redraw()


def on_tree_changed(tree):
    """Validate the tree (messages on nodes) and redraw; called by every update path."""
    validating = session.current().tf_evaluations.validating
    if not is_tf_tree(tree) or tree.session_uid in validating:
        return
    validating.add(tree.session_uid)  # validate() writes node properties, whose updates come back here
    try:
        validate(tree)
    finally:
        validating.discard(tree.session_uid)
    tag_redraw()


def node_update(node, context):
    """The ``update`` callback of every node property the evaluation reads."""
    on_tree_changed(node.id_data)


def _owner_trees(helper):
    for tree in bpy.data.node_groups:
        if is_tf_tree(tree) and any(getattr(n, "helper", None) == helper for n in tree.nodes):
            yield tree


def on_depsgraph_update(scene, depsgraph):
    """``depsgraph_update_post`` handler: edits of a ramp or curve change the helper group, not the TF
    tree, so the trees that own an updated helper are revalidated."""
    for update in depsgraph.updates:
        id_ = getattr(update.id, "original", update.id)
        if isinstance(id_, bpy.types.NodeTree):
            if is_tf_tree(id_):
                on_tree_changed(id_)
            elif id_.name.startswith(HELPER_PREFIX):
                for tree in _owner_trees(id_):
                    on_tree_changed(tree)
