"""The TF node tree's pure evaluator: tree -> TransferFunction, and its error messages."""

import doctest
import json

import numpy as np
import pytest

from volray.addon.core import tf_graph as tfe
from volray.addon.core import transfer_function as tfm
from volray.addon.core.tf_graph import (
    ColormapParams,
    GradientOpacityParams,
    LinkSpec,
    NodeSpec,
    OpacityParams,
    TreeError,
    TreeSpec,
    VolumeInputParams,
    WindowParams,
)
from volray.addon.core.transfer_function import TransferFunction
from volray.addon.io import tf_json

VALUES = np.linspace(-50.0, 150.0, 401)


def test_doctests():
    assert doctest.testmod(tfe).failed == 0


def standard(window=None, cmap=None, opacity=None, gradient=None, extra_nodes=(), extra_links=(), drop=()):
    nodes = [NodeSpec("In", tfe.VOLUME_INPUT, VolumeInputParams()),
             NodeSpec("Win", tfe.WINDOW, window or WindowParams(lo=0.0, hi=100.0)),
             NodeSpec("Map", tfe.COLORMAP, cmap or ColormapParams("viridis")),
             NodeSpec("Op", tfe.OPACITY_NODE, opacity or OpacityParams(points=((0.2, 0.0), (0.8, 1.0)), scale=0.5)),
             NodeSpec("Out", tfe.OUTPUT)]
    links = [LinkSpec("In", "Values", "Win", "Values"), LinkSpec("Win", "Windowed", "Map", "Windowed"),
             LinkSpec("Win", "Windowed", "Op", "Windowed"), LinkSpec("Map", "Colour", "Out", "Colour"),
             LinkSpec("Op", "Opacity", "Out", "Opacity")]
    if gradient is not None:
        nodes.append(NodeSpec("Grad", tfe.GRADIENT_OPACITY, gradient))
        links += [LinkSpec("In", "Values", "Grad", "Values"), LinkSpec("Grad", "Gradient Opacity", "Out",
                                                                         "Gradient Opacity")]
    nodes = [n for n in nodes if n.name not in drop] + list(extra_nodes)
    links = [k for k in links if k.from_node not in drop and k.to_node not in drop] + list(extra_links)
    return TreeSpec(tuple(nodes), tuple(links))


def classify_equal(a, b, voxel_size=0.7):
    for x, y in zip(a.classify(VALUES, voxel_size), b.classify(VALUES, voxel_size)):
        np.testing.assert_array_equal(x, y)


def test_standard_tree_equals_direct_tf():
    tf = tfe.evaluate(standard())
    direct = TransferFunction(domain=(0.0, 100.0), colormap="viridis", opacity_points=((0.2, 0.0), (0.8, 0.5)))
    assert tf == direct
    assert tf.content_hash() == direct.content_hash()
    classify_equal(tf, direct)


def test_custom_colour_points_gamma_invert_ref_length():
    points = ((0.0, 1.0, 0.0, 0.0), (0.5, 0.2, 0.3, 0.4), (1.0, 0.0, 0.0, 1.0))
    tree = standard(window=WindowParams(lo=-10.0, hi=90.0, gamma=2.0, invert=True),
                    cmap=ColormapParams(colormap=None, color_points=points),
                    opacity=OpacityParams(points=((0.0, 0.1), (1.0, 0.9)), scale=1.0, ref_length=2.5,
                                          ref_unit="world"))
    direct = TransferFunction(domain=(-10.0, 90.0), gamma=2.0, invert=True, color_points=points,
                              opacity_points=((0.0, 0.1), (1.0, 0.9)), ref_length=2.5, ref_unit="world")
    assert tfe.evaluate(tree) == direct


def test_level_width_window():
    tf = tfe.evaluate(standard(window=WindowParams(lo=7.0, hi=8.0, level=40.0, width=400.0, mode="level_width")))
    assert tf.domain == (-160.0, 240.0)


@pytest.mark.parametrize("change, check", [
    (dict(window=WindowParams(lo=10.0, hi=100.0)), lambda a, b: a.domain != b.domain),
    (dict(window=WindowParams(lo=0.0, hi=100.0, gamma=0.5)), lambda a, b: not np.allclose(a.windowed(VALUES),
                                                                                        b.windowed(VALUES))),
    (dict(window=WindowParams(lo=0.0, hi=100.0, invert=True)), lambda a, b: np.allclose(a.windowed(VALUES),
                                                                                      1 - b.windowed(VALUES))),
    (dict(cmap=ColormapParams("magma")), lambda a, b: not np.allclose(a.classify(VALUES)[0], b.classify(VALUES)[0])),
])
def test_each_parameter_changes_the_result(change, check):
    base, changed = tfe.evaluate(standard()), tfe.evaluate(standard(**change))
    assert changed != base and check(changed, base)


def test_opacity_scale_multiplies_alpha_and_ref_length_divides_kappa():
    base = tfe.evaluate(standard(opacity=OpacityParams(points=((0.0, 0.2), (1.0, 0.8)), scale=1.0, ref_length=1.0)))
    half = tfe.evaluate(standard(opacity=OpacityParams(points=((0.0, 0.2), (1.0, 0.8)), scale=0.5, ref_length=1.0)))
    t = base.windowed(VALUES)
    np.testing.assert_allclose(half.opacity(t), 0.5 * base.opacity(t))
    longer = tfe.evaluate(standard(opacity=OpacityParams(points=((0.0, 0.2), (1.0, 0.8)), ref_length=4.0)))
    np.testing.assert_allclose(longer.classify(VALUES)[1], base.classify(VALUES)[1] / 4.0)
    world = tfe.evaluate(standard(opacity=OpacityParams(points=((0.0, 0.2), (1.0, 0.8)), ref_unit="world")))
    np.testing.assert_allclose(world.classify(VALUES, voxel_size=0.5)[1], base.classify(VALUES, voxel_size=1.0)[1])


def test_gradient_opacity_only_when_connected():
    assert not tfe.evaluate(standard()).needs_gradient
    grad = GradientOpacityParams(points=((0.0, 0.0), (50.0, 1.0)))
    tf = tfe.evaluate(standard(gradient=grad))
    assert tf.needs_gradient and tf.gradient_opacity_points == ((0.0, 0.0), (50.0, 1.0))
    rgb, kappa = tf.classify([60.0, 60.0], gradient_magnitude=[25.0, 100.0])
    plain = tfe.evaluate(standard())
    expected = tfm.extinction_from_opacity(plain.opacity(plain.windowed(60.0)), 1.0) * np.array([0.5, 1.0])
    np.testing.assert_allclose(kappa, expected)
    # Unconnected (node present, no link to the Output) or muted: no gradient, no cost.
    tree = standard(gradient=grad)
    unlinked = TreeSpec(tree.nodes, tuple(k for k in tree.links if k.to_socket != "Gradient Opacity"))
    assert not tfe.evaluate(unlinked).needs_gradient
    muted = TreeSpec(tuple(NodeSpec(n.name, n.kind, n.params, muted=n.name == "Grad") for n in tree.nodes), tree.links)
    assert not tfe.evaluate(muted).needs_gradient


def test_reroutes_pass_through_and_frames_are_ignored():
    tree = standard()
    links = [k for k in tree.links if not (k.from_node == "Map" and k.to_node == "Out")]
    links += [LinkSpec("Map", "Colour", "R", "Input"), LinkSpec("R", "Output", "Out", "Colour")]
    nodes = (*tree.nodes, NodeSpec("R", tfe.REROUTE))
    assert tfe.evaluate(TreeSpec(nodes, tuple(links))) == tfe.evaluate(tree)


def error_of(tree):
    tf, error = tfe.diagnose(tree)
    assert tf is None and isinstance(error, TreeError) and isinstance(error, tfm.TransferFunctionError)
    return error


def test_missing_output():
    error = error_of(standard(drop=("Out",)))
    assert error.node is None and "no Output node" in error.message


def test_two_outputs():
    error = error_of(standard(extra_nodes=(NodeSpec("Out2", tfe.OUTPUT),)))
    assert error.node == "Out2" and "2 Output nodes" in error.message and "keep one" in error.message


def test_cycle():
    tree = standard(extra_nodes=(NodeSpec("Win2", tfe.WINDOW, WindowParams()),),
                    extra_links=(LinkSpec("Win2", "Windowed", "Win2", "Values"),))
    error = error_of(tree)
    assert error.node == "Win2" and "cycle" in error.message


def test_wrong_socket_type():
    tree = standard()
    links = [k for k in tree.links if k.to_node != "Map"] + [LinkSpec("In", "Values", "Map", "Windowed")]
    error = error_of(TreeSpec(tree.nodes, tuple(links)))
    assert error.node == "Map" and "'windowed'" in error.message and "'values'" in error.message


def test_colour_and_opacity_need_the_same_window():
    tree = standard(extra_nodes=(NodeSpec("Win2", tfe.WINDOW, WindowParams(lo=5.0, hi=6.0)),),
                    extra_links=(LinkSpec("In", "Values", "Win2", "Values"),))
    links = [k for k in tree.links if k.to_node != "Op"] + [LinkSpec("Win2", "Windowed", "Op", "Windowed")]
    error = error_of(TreeSpec(tree.nodes, tuple(links)))
    assert error.node == "Op" and "share one Window" in error.message


def test_unlinked_input_and_muted_node_and_unsupported_node():
    tree = standard()
    error = error_of(TreeSpec(tree.nodes, tuple(k for k in tree.links if k.to_node != "Win")))
    assert error.node == "Win" and "connect a Volume Input" in error.message
    muted = TreeSpec(tuple(NodeSpec(n.name, n.kind, n.params, muted=n.name == "Win") for n in tree.nodes), tree.links)
    assert error_of(muted).node == "Win" and "muted" in error_of(muted).message
    odd = TreeSpec((*tree.nodes, NodeSpec("Mix", "ShaderNodeMix")),
                   (*(k for k in tree.links if k.to_socket != "Colour"), LinkSpec("Mix", "Result", "Out", "Colour")))
    error = error_of(odd)
    assert error.node == "Mix" and "unsupported node type (ShaderNodeMix)" in error.message


def test_invalid_parameters_land_on_their_node():
    error = error_of(standard(window=WindowParams(lo=5.0, hi=1.0)))
    assert error.node == "Win" and "hi >= lo" in error.message
    error = error_of(standard(opacity=OpacityParams(points=((0.5, 0.0), (0.5, 1.0)))))
    assert error.node == "Op" and "strictly increasing" in error.message
    error = error_of(standard(opacity=OpacityParams(scale=1.5)))
    assert error.node == "Op" and "scale" in error.message
    error = error_of(standard(gradient=GradientOpacityParams(points=((-1.0, 0.0), (1.0, 1.0)))))
    assert error.node == "Grad"


def test_params_from_tf_round_trip_presets():
    for name in tfm.PRESETS:
        tf = tfm.preset(name, domain=(-3.0, 7.0))
        window, cmap, opacity, gradient = tfe.params_from_tf(tf)
        back = tfe.evaluate(standard(window=window, cmap=cmap, opacity=opacity))
        np.testing.assert_allclose(back.opacity(np.linspace(0, 1, 101)), tf.opacity(np.linspace(0, 1, 101)),
                                   rtol=1e-12, atol=1e-15)
        assert back.domain == tf.domain and back.color_points == tf.color_points and back.colormap == tf.colormap
        assert max(y for _, y in opacity.points) == pytest.approx(1.0)


def test_simplify_points_keeps_corners_only():
    t = np.linspace(0, 1, 257)
    y = np.interp(t, [0.0, 0.3, 0.6, 1.0], [0.0, 0.0, 0.9, 0.2])
    points = tfe.simplify_points(np.column_stack([t, y]))
    assert len(points) <= 6
    np.testing.assert_allclose(np.interp(t, *np.array(points).T), y, atol=1e-6)


# -- the TF model's gradient opacity and JSON version 2 ---------------------------------------------


def test_json_version_1_without_gradient_and_2_with():
    plain = TransferFunction()
    assert json.loads(tf_json.to_json(plain))["version"] == 1
    graded = TransferFunction(gradient_opacity_points=((0.0, 0.0), (10.0, 1.0)))
    doc = json.loads(tf_json.to_json(graded))
    assert doc["version"] == 2 and doc["gradient_opacity_points"] == [[0.0, 0.0], [10.0, 1.0]]
    assert tf_json.from_json(tf_json.to_json(graded)) == graded
    assert graded.content_hash() != plain.content_hash()
    doc["version"] = 1
    with pytest.raises(tfm.TransferFunctionError, match="gradient_opacity_points: needs version 2"):
        tf_json.from_json(json.dumps(doc))


def test_gradient_points_validated():
    with pytest.raises(tfm.TransferFunctionError, match=r"gradient_opacity_points\[1\]: values \(1.5,\)"):
        TransferFunction(gradient_opacity_points=((0.0, 0.0), (2.0, 1.5)))
    with pytest.raises(tfm.TransferFunctionError, match=r"position -1.0 must be in \[0, inf\]"):
        TransferFunction(gradient_opacity_points=((-1.0, 0.0),))
