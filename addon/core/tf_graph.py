"""Evaluate a VolRay transfer-function node tree to a ``TransferFunction`` (pure: numpy, no bpy).

The Blender glue (``tf_nodes.py``) reads its nodes and links into the plain, frozen
dataclasses below (``TreeSpec``), sampling Blender's Colour Ramp and Float Curve widgets into
control points, and calls ``evaluate``. Everything that decides what a tree *means* lives
here, so it is tested without Blender.

The graph
---------
Sockets carry one of five kinds, and a link must join sockets of the same kind:

=============== =========================================================
``values``      data values, in data units (the bound volume)
``windowed``    the windowed value ``t`` in [0, 1]
``color``       colour over ``t`` (a built-in map or control points)
``opacity``     ``alpha_ref`` over ``t`` with its reference length
``gradient``    opacity factor over the gradient magnitude
=============== =========================================================

The one supported shape (``NODE_SOCKETS`` lists every node's sockets)::

    Volume Input --values--> Window --windowed--> Colour Map --color------> Output
                      |                  '------> Opacity ----opacity----> Output
                      '--values--> Gradient Opacity --gradient (optional)--> Output

Colour Map and Opacity must hang off the same Window (the TF model has one window), and
Gradient Opacity off the same Volume Input. Reroutes pass links through; frames are ignored.
Anything else (a cycle, a link between different kinds, a missing or second Output, a muted
node in the path, a node of another type) raises ``TreeError`` naming the node, with a message
for the user.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import choices
from .transfer_function import REF_UNITS, TransferFunction, TransferFunctionError
from .windowing import level_width, window_from_level_width

__all__ = [
    "NODE_SOCKETS",
    "ColormapParams",
    "GradientOpacityParams",
    "LinkSpec",
    "NodeSpec",
    "OpacityParams",
    "TreeError",
    "TreeSpec",
    "VolumeInputParams",
    "WindowParams",
    "diagnose",
    "evaluate",
    "params_from_tf",
    "simplify_points",
]

# Socket kinds
VALUES, WINDOWED, COLOR, OPACITY, GRADIENT = "values", "windowed", "color", "opacity", "gradient"

# Node kinds
VOLUME_INPUT, WINDOW, COLORMAP, OPACITY_NODE, GRADIENT_OPACITY, OUTPUT = (
    "volume_input", "window", "colormap", "opacity", "gradient_opacity", "output")
REROUTE, FRAME = "reroute", "frame"

NODE_SOCKETS = {
    VOLUME_INPUT: ((), (("Values", VALUES),)),
    WINDOW: ((("Values", VALUES),), (("Windowed", WINDOWED),)),
    COLORMAP: ((("Windowed", WINDOWED),), (("Colour", COLOR),)),
    OPACITY_NODE: ((("Windowed", WINDOWED),), (("Opacity", OPACITY),)),
    GRADIENT_OPACITY: ((("Values", VALUES),), (("Gradient Opacity", GRADIENT),)),
    OUTPUT: ((("Colour", COLOR), ("Opacity", OPACITY), ("Gradient Opacity", GRADIENT)), ()),
}
"""``kind -> (inputs, outputs)``, each a tuple of ``(identifier, socket kind)``; the glue creates these sockets."""

NODE_LABELS = {VOLUME_INPUT: "Volume Input", WINDOW: "Window", COLORMAP: "Colour Map", OPACITY_NODE: "Opacity",
               GRADIENT_OPACITY: "Gradient Opacity", OUTPUT: "Output"}

WINDOW_MODES = choices.ids(choices.WINDOW_MODES)


class TreeError(TransferFunctionError):
    """A TF node tree cannot be evaluated; ``node`` names the node to show the message on (or None)."""

    def __init__(self, node, message):
        self.node = node
        self.message = message
        super().__init__(f"{node}: {message}" if node else message)


# -- node parameters ---------------------------------------------------------------------------


@dataclass(frozen=True)
class VolumeInputParams:
    """Volume Input: informational only (the bound volume's name and data range, if known)."""

    volume_name: str = ""
    data_range: tuple | None = None


@dataclass(frozen=True)
class WindowParams:
    """Window in data units: ``(lo, hi)`` in mode ``'min_max'``, ``(level, width)`` in ``'level_width'``."""

    lo: float = 0.0
    hi: float = 1.0
    level: float = 0.5
    width: float = 1.0
    mode: str = "min_max"
    gamma: float = 1.0
    invert: bool = False

    def domain(self):
        """``(lo, hi)`` of the active mode.

        >>> WindowParams(level=40.0, width=400.0, mode="level_width").domain()
        (-160.0, 240.0)
        """
        if self.mode == "min_max":
            return float(self.lo), float(self.hi)
        if self.mode == "level_width":
            return window_from_level_width(self.level, self.width)
        raise TransferFunctionError(f"window mode must be one of {', '.join(WINDOW_MODES)}, got {self.mode!r}")


@dataclass(frozen=True)
class ColormapParams:
    """Colour Map: a built-in map name, or (``colormap=None``) custom ``(t, r, g, b)`` linear-RGB points."""

    colormap: str | None = "grayscale"
    color_points: tuple | None = None


@dataclass(frozen=True)
class OpacityParams:
    """Opacity: curve points ``(t, y)`` with ``y`` in [0, 1]; ``alpha_ref = scale * y`` per ``ref_length``."""

    points: tuple = ((0.0, 0.0), (1.0, 1.0))
    scale: float = 1.0
    ref_length: float = 1.0
    ref_unit: str = "voxel"


@dataclass(frozen=True)
class GradientOpacityParams:
    """Gradient Opacity: ``(g, factor)`` points, ``g`` in data units per world unit, ``factor`` in [0, 1]."""

    points: tuple = ((0.0, 0.0), (1.0, 1.0))


# -- graph -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NodeSpec:
    """One node: unique ``name``, ``kind`` (a key of ``NODE_SOCKETS``, ``'reroute'``, ``'frame'``,
    or anything else for an unsupported node, e.g. its Blender idname), parameters, mute state."""

    name: str
    kind: str
    params: object = None
    muted: bool = False


@dataclass(frozen=True)
class LinkSpec:
    """A link from output socket ``from_socket`` of ``from_node`` to input ``to_socket`` of ``to_node``."""

    from_node: str
    from_socket: str
    to_node: str
    to_socket: str


@dataclass(frozen=True)
class TreeSpec:
    """A whole tree: its nodes and links (plain values, so it compares and hashes by content)."""

    nodes: tuple = ()
    links: tuple = ()


def _socket_kind(kind, identifier, is_input):
    sockets = NODE_SOCKETS.get(kind)
    if sockets is None:
        return None
    for ident, socket_kind in sockets[0 if is_input else 1]:
        if ident == identifier:
            return socket_kind
    return None


class _Graph:
    def __init__(self, tree):
        self.nodes = {}
        for node in tree.nodes:
            if node.name in self.nodes:
                raise TreeError(node.name, "two nodes have this name")
            self.nodes[node.name] = node
        self.incoming = {}
        for link in tree.links:
            for name in (link.from_node, link.to_node):
                if name not in self.nodes:
                    raise TreeError(None, f"a link refers to a node {name!r} that is not in the tree")
            key = (link.to_node, link.to_socket)
            if key in self.incoming:
                raise TreeError(link.to_node, f"input {link.to_socket!r} has more than one link: keep one")
            self.incoming[key] = link
        self._check_cycles(tree.links)

    def _check_cycles(self, links):
        successors = {name: [] for name in self.nodes}
        for link in links:
            successors[link.from_node].append(link.to_node)
        state = dict.fromkeys(self.nodes, 0)  # 0 unseen, 1 on the stack, 2 done

        def visit(name, path):
            state[name] = 1
            path.append(name)
            for nxt in successors[name]:
                if state[nxt] == 1:
                    cycle = path[path.index(nxt):] + [nxt]
                    raise TreeError(nxt, f"is part of a cycle ({' -> '.join(cycle)}): remove one of these links")
                if state[nxt] == 0:
                    visit(nxt, path)
            path.pop()
            state[name] = 2

        for name in self.nodes:
            if state[name] == 0:
                visit(name, [])

    def source(self, node_name, socket, want_kind):
        """The node feeding input ``socket`` of ``node_name`` (through reroutes), or None if unlinked."""
        link = self.incoming.get((node_name, socket))
        while link is not None:
            src = self.nodes[link.from_node]
            if src.kind == REROUTE:
                link = self.incoming.get((src.name, "Input"))
                if link is None:
                    raise TreeError(src.name, "this reroute has no input: connect it or delete it")
                continue
            if src.kind not in NODE_SOCKETS:
                raise TreeError(src.name, f"unsupported node type ({src.kind}): a VolRay TF tree takes only "
                                          f"{', '.join(NODE_LABELS.values())}, reroutes and frames")
            got = _socket_kind(src.kind, link.from_socket, is_input=False)
            if got != want_kind:
                raise TreeError(node_name, f"input {socket!r} needs a {want_kind!r} link, but "
                                           f"{src.name!r} gives {got!r} from {link.from_socket!r}: "
                                           "link sockets of the same colour")
            return src
        return None

    def required(self, node_name, socket, want_kind, want_node_kind):
        src = self.source(node_name, socket, want_kind)
        if src is None:
            raise TreeError(node_name, f"connect a {NODE_LABELS[want_node_kind]} node to {socket!r}")
        if src.kind != want_node_kind:
            raise TreeError(node_name, f"{socket!r} must come from a {NODE_LABELS[want_node_kind]} node, "
                                       f"not {src.name!r} ({NODE_LABELS.get(src.kind, src.kind)})")
        if src.muted:
            raise TreeError(src.name, "is muted; VolRay TF nodes cannot be bypassed: unmute it")
        return src


def _check_params(node, cls):
    if not isinstance(node.params, cls):
        raise TreeError(node.name, f"has no {cls.__name__} parameters (got {type(node.params).__name__})")
    return node.params


def _find_output(graph):
    outputs = [n for n in graph.nodes.values() if n.kind == OUTPUT]
    if not outputs:
        raise TreeError(None, "the tree has no Output node: add one (Add > Output) and connect Colour and Opacity")
    if len(outputs) > 1:
        names = ", ".join(repr(n.name) for n in outputs)
        raise TreeError(outputs[1].name, f"the tree has {len(outputs)} Output nodes ({names}): keep one")
    if outputs[0].muted:
        raise TreeError(outputs[0].name, "the Output is muted: unmute it")
    return outputs[0]


def evaluate(tree):
    """The ``TransferFunction`` a TF node tree describes.

    Parameters
    ----------
    tree : TreeSpec

    Returns
    -------
    TransferFunction
        Window from the Window node, colour from the Colour Map, ``alpha_ref = scale * curve``
        and ``L_ref`` from the Opacity node, and ``gradient_opacity_points`` only when a
        (non-muted) Gradient Opacity node is connected to the Output.

    Raises
    ------
    TreeError
        If the tree is not of the supported shape or a parameter is invalid; ``node`` names the
        node to show the message on.

    Examples
    --------
    >>> nodes = (NodeSpec("In", VOLUME_INPUT, VolumeInputParams()),
    ...          NodeSpec("Win", WINDOW, WindowParams(lo=0.0, hi=100.0)),
    ...          NodeSpec("Map", COLORMAP, ColormapParams("viridis")),
    ...          NodeSpec("Op", OPACITY_NODE, OpacityParams(points=((0.0, 0.0), (1.0, 1.0)), scale=0.5)),
    ...          NodeSpec("Out", OUTPUT))
    >>> links = (LinkSpec("In", "Values", "Win", "Values"), LinkSpec("Win", "Windowed", "Map", "Windowed"),
    ...          LinkSpec("Win", "Windowed", "Op", "Windowed"), LinkSpec("Map", "Colour", "Out", "Colour"),
    ...          LinkSpec("Op", "Opacity", "Out", "Opacity"))
    >>> tf = evaluate(TreeSpec(nodes, links))
    >>> tf.domain, tf.colormap, tf.opacity_points
    ((0.0, 100.0), 'viridis', ((0.0, 0.0), (1.0, 0.5)))
    >>> evaluate(TreeSpec(nodes[:-1], links[:3]))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    volray.addon.core.tf_graph.TreeError: the tree has no Output node: add one (Add > Output) and connect ...
    """
    graph = _Graph(tree)
    out = _find_output(graph)
    cmap_node = graph.required(out.name, "Colour", COLOR, COLORMAP)
    opacity_node = graph.required(out.name, "Opacity", OPACITY, OPACITY_NODE)
    window_node = graph.required(cmap_node.name, "Windowed", WINDOWED, WINDOW)
    opacity_window = graph.required(opacity_node.name, "Windowed", WINDOWED, WINDOW)
    if opacity_window.name != window_node.name:
        raise TreeError(opacity_node.name, f"Colour Map and Opacity must share one Window node (they use "
                                           f"{window_node.name!r} and {opacity_window.name!r}): VolRay's TF has "
                                           "one window")
    volume_node = graph.required(window_node.name, "Values", VALUES, VOLUME_INPUT)

    gradient_points = None
    gradient_node = graph.source(out.name, "Gradient Opacity", GRADIENT)
    if gradient_node is not None and gradient_node.kind != GRADIENT_OPACITY:
        raise TreeError(out.name, f"'Gradient Opacity' must come from a Gradient Opacity node, not "
                                  f"{gradient_node.name!r}")
    if gradient_node is not None and not gradient_node.muted:  # a muted one costs nothing, like none
        gradient_volume = graph.required(gradient_node.name, "Values", VALUES, VOLUME_INPUT)
        if gradient_volume.name != volume_node.name:
            raise TreeError(gradient_node.name, f"must use the same Volume Input as the Window "
                                                f"({volume_node.name!r}, not {gradient_volume.name!r})")
        gradient_points = _check_params(gradient_node, GradientOpacityParams).points

    window = _check_params(window_node, WindowParams)
    cmap = _check_params(cmap_node, ColormapParams)
    opacity = _check_params(opacity_node, OpacityParams)
    _check_params(volume_node, VolumeInputParams)

    def build(node, **kwargs):
        try:
            return TransferFunction(**kwargs)
        except TransferFunctionError as exc:
            raise TreeError(node.name, str(exc)) from exc

    # Validate each node's part on its own first, so the message lands on the node at fault.
    try:
        domain = window.domain()
    except (TransferFunctionError, ValueError) as exc:
        raise TreeError(window_node.name, str(exc)) from exc
    build(window_node, domain=domain, gamma=window.gamma, invert=window.invert)
    build(cmap_node, colormap=cmap.colormap, color_points=cmap.color_points)
    if opacity.ref_unit not in REF_UNITS:
        raise TreeError(opacity_node.name,
                        f"L_ref unit must be one of {', '.join(REF_UNITS)}, got {opacity.ref_unit!r}")
    scale = float(opacity.scale)
    if not 0.0 <= scale <= 1.0:
        raise TreeError(opacity_node.name, f"opacity scale must be in [0, 1], got {scale!r}")
    opacity_points = tuple((float(t), float(y) * scale) for t, y in opacity.points)
    build(opacity_node, opacity_points=opacity_points, ref_length=opacity.ref_length, ref_unit=opacity.ref_unit)
    if gradient_points is not None:
        build(gradient_node, gradient_opacity_points=gradient_points)
    return build(out, domain=domain, gamma=window.gamma, invert=window.invert, colormap=cmap.colormap,
                 color_points=cmap.color_points, opacity_points=opacity_points, ref_length=opacity.ref_length,
                 ref_unit=opacity.ref_unit, gradient_opacity_points=gradient_points)


def diagnose(tree):
    """``(tf, None)`` for a valid tree, ``(None, TreeError)`` otherwise (never raises ``TreeError``).

    >>> diagnose(TreeSpec())[1].message.startswith("the tree has no Output node")
    True
    """
    try:
        return evaluate(tree), None
    except TreeError as exc:
        return None, exc


# -- helpers for the glue ------------------------------------------------------------------------


def simplify_points(points, tolerance=1e-6):
    """Drop control points that a straight line through their neighbours reproduces within ``tolerance``.

    Used on widget samples (256 curve values): a piecewise-linear curve comes back as its corners,
    a smooth one keeps the points it needs. End points are always kept.

    Parameters
    ----------
    points : array_like, shape (M, 1 + K)
        ``(position, value...)`` rows, positions strictly increasing.
    tolerance : float
        Largest allowed change of any value at any dropped point.

    Returns
    -------
    tuple of tuple of float

    Examples
    --------
    >>> simplify_points([(0.0, 0.0), (0.25, 0.25), (0.5, 0.5), (1.0, 0.5)])
    ((0.0, 0.0), (0.5, 0.5), (1.0, 0.5))
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or len(p) <= 2:
        return tuple(tuple(float(x) for x in row) for row in p)
    keep = [0]
    start = 0
    end = 2
    while end < len(p):
        # Can the segment start..end replace every point strictly between them?
        x0, x1 = p[start, 0], p[end, 0]
        mid = p[start + 1:end]
        w = ((mid[:, 0] - x0) / (x1 - x0))[:, None]
        line = p[start, 1:] * (1.0 - w) + p[end, 1:] * w
        if np.abs(line - mid[:, 1:]).max() > tolerance:
            keep.append(end - 1)
            start = end - 1
        end += 1
    keep.append(len(p) - 1)
    return tuple(tuple(float(x) for x in p[i]) for i in keep)


def params_from_tf(tf):
    """Node parameters that evaluate back to ``tf``: ``(WindowParams, ColormapParams, OpacityParams,
    GradientOpacityParams or None)``.

    The opacity curve holds ``alpha_ref / max(alpha_ref)`` and the Opacity node's scale is
    ``max(alpha_ref)`` (1 when all are 0), so faint TFs use the curve's whole height.

    >>> w, c, o, g = params_from_tf(TransferFunction(domain=(0, 10), opacity_points=((0.0, 0.0), (1.0, 0.2))))
    >>> (w.lo, w.hi, w.level, w.width), o.scale, o.points, g
    ((0.0, 10.0, 5.0, 10.0), 0.2, ((0.0, 0.0), (1.0, 1.0)), None)
    """
    lo, hi = tf.domain
    level, width = level_width(lo, hi)
    window = WindowParams(lo=lo, hi=hi, level=level, width=width, mode="min_max", gamma=tf.gamma, invert=tf.invert)
    cmap = ColormapParams(colormap=tf.colormap, color_points=tf.color_points)
    peak = max(a for _, a in tf.opacity_points)
    scale = peak if peak > 0 else 1.0
    points = tuple((t, min(a / scale, 1.0)) for t, a in tf.opacity_points)
    opacity = OpacityParams(points=points, scale=scale, ref_length=tf.ref_length, ref_unit=tf.ref_unit)
    gradient = None if tf.gradient_opacity_points is None else GradientOpacityParams(tf.gradient_opacity_points)
    return window, cmap, opacity, gradient
