"""Helper data-blocks for Blender's own curve and ramp widgets, and reading / writing them as control points.

The Colour Map's custom ramp and the Opacity / Gradient Opacity curves use Blender's widgets, which
only exist on data-blocks: each such node owns a hidden helper shader node group (name starting
with ``HELPER_PREFIX``) holding one Colour Ramp or Float Curve node, created in the node's
``init``/``copy`` and removed in its ``free``.
"""

from __future__ import annotations

import bpy
import numpy as np

from ...core import tf_graph as tfe

HELPER_PREFIX = ".VolRayTF"
CURVE_SAMPLES = 257  # CurveMapping's own table has 256 segments


def new_helper(kind):
    """A hidden node group holding a 'Ramp' (``kind == 'ramp'``) or a piecewise-linear 'Curve' node."""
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


def copy_helper(group, kind):
    return group.copy() if group is not None else new_helper(kind)


def remove_helper(group):
    """Remove a node's helper unless something else still uses it (a duplicated node shares it until copied)."""
    if group is not None and group.name in bpy.data.node_groups and group.users <= 1:
        bpy.data.node_groups.remove(group)


def helper_node(node, name):
    """The widget node ('Ramp' or 'Curve') in a VolRay node's helper group, or None if the helper is gone."""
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
    for point, (x, y) in zip(curve.points, points, strict=False):  # 2 points stay for an empty list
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
    increasing = all(b > a for a, b in zip(xs, xs[1:], strict=False))
    covers = mapping.extend == "HORIZONTAL" or (xs[0] <= 0.0 and xs[-1] >= 1.0)
    if linear and increasing and covers and all(0.0 <= x <= 1.0 for x in xs):
        return tuple((x, min(max(y, 0.0), 1.0)) for x, y in pts)
    mapping.initialize()
    t = np.linspace(0.0, 1.0, CURVE_SAMPLES)
    y = np.clip([mapping.evaluate(curve, float(x)) for x in t], 0.0, 1.0)
    return tfe.simplify_points(np.column_stack([t, y]), tolerance=1e-6)


def curve_signature(mapping):
    """Everything ``curve_points`` reads, cheap to compare (no sampling)."""
    if mapping is None:
        return None
    return (mapping.extend, tuple((tuple(p.location), p.handle_type) for p in mapping.curves[0].points))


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
    increasing = all(b > a for a, b in zip(positions, positions[1:], strict=False))
    if ramp.interpolation == "LINEAR" and ramp.color_mode == "RGB" and increasing:
        return tuple((p, *(max(float(c), 0.0) for c in e.color[:3])) for p, e in zip(positions, elements, strict=True))
    t = np.linspace(0.0, 1.0, CURVE_SAMPLES)
    rgb = np.array([ramp.evaluate(float(x))[:3] for x in t], dtype=np.float64).clip(0.0, None)
    return tfe.simplify_points(np.column_stack([t, rgb]), tolerance=1e-5)


def ramp_signature(ramp):
    """Everything ``ramp_points`` reads, cheap to compare (no sampling)."""
    return (ramp.interpolation, ramp.color_mode, ramp.hue_interpolation,
            tuple((e.position, tuple(e.color)) for e in ramp.elements))
