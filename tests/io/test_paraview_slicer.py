"""ParaView colour-map JSON and 3D Slicer .vp imports, from small files in those formats' documented fields."""

import doctest
import json

import numpy as np
import pytest

from volray.addon.core.colormaps import srgb_to_linear
from volray.addon.core.transfer_function import TransferFunctionError
from volray.addon.io import paraview_slicer
from volray.addon.io.paraview_slicer import parse_paraview_json, parse_slicer_vp


def test_doctests():
    assert doctest.testmod(paraview_slicer).failed == 0


def paraview(**entry):
    base = {"Name": "test", "ColorSpace": "RGB", "RGBPoints": [-100, 0, 0, 0, 300, 1, 0.5, 0]}
    base.update(entry)
    return json.dumps([base])


def test_paraview_data_units_and_srgb_decoding(tmp_path):
    path = tmp_path / "map.json"
    path.write_text(paraview(Points=[-100, 0, 0.5, 0, 100, 0.2, 0.5, 0, 300, 0.6, 0.5, 0]))
    imp = parse_paraview_json(path.read_text(), source=str(path))
    tf = imp.tf
    assert tf.domain == (-100.0, 300.0)
    assert tf.opacity_points == ((0.0, 0.0), (0.5, 0.2), (1.0, 0.6))  # exact: linear VTK points
    assert tf.ref_length == 1.0 and tf.ref_unit == "world"
    rgb, _ = tf.classify([-100.0, 100.0, 300.0])
    # End points decoded from sRGB; between, VTK's lerp of the sRGB values, decoded.
    np.testing.assert_allclose(rgb[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(rgb[2], srgb_to_linear(np.array([1.0, 0.5, 0.0])), atol=1e-12)
    np.testing.assert_allclose(rgb[1], srgb_to_linear(np.array([0.5, 0.25, 0.0])), atol=2e-5)


def test_paraview_unit_distance_is_l_ref():
    assert parse_paraview_json(paraview(), unit_distance=2.5).tf.ref_length == 2.5
    with pytest.raises(TransferFunctionError, match="unit distance must be a finite number > 0"):
        parse_paraview_json(paraview(), unit_distance=0.0)


def test_paraview_without_points_ramps_opacity():
    imp = parse_paraview_json(paraview())
    assert imp.tf.opacity_points == ((0.0, 0.0), (1.0, 1.0))
    assert any("no opacity Points" in n for n in imp.notes)


def test_paraview_midpoint_and_sharpness():
    step = parse_paraview_json(paraview(Points=[-100, 0, 0.5, 1.0, 300, 1, 0.5, 0])).tf
    alpha = step.opacity(step.windowed([0.0, 99.0, 101.0, 200.0]))
    np.testing.assert_allclose(alpha, [0.0, 0.0, 1.0, 1.0])
    skew = parse_paraview_json(paraview(Points=[-100, 0, 0.25, 0, 300, 1, 0.5, 0])).tf
    # Midpoint 0.25: the curve is at 0.5 a quarter of the way (x = 0).
    assert skew.opacity(skew.windowed(0.0)) == pytest.approx(0.5, abs=1e-6)


def test_paraview_diverging_midpoint_is_grey():
    doc = paraview(ColorSpace="Diverging", RGBPoints=[0, 0.230, 0.299, 0.754, 1, 0.706, 0.016, 0.150])
    tf = parse_paraview_json(doc).tf
    rgb = tf.classify([0.5])[0][0]
    assert np.ptp(rgb) < 0.02 and 0.65 < rgb.mean() < 0.78  # Moreland's white-ish midpoint (sRGB ~0.87)


def test_paraview_choose_by_name_and_errors():
    doc = json.dumps([{"Name": "a", "RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1]},
                      {"Name": "b", "RGBPoints": [0, 1, 0, 0, 2, 0, 0, 1]}])
    assert parse_paraview_json(doc, name="b").tf.domain == (0.0, 2.0)
    with pytest.raises(TransferFunctionError, match="no colour map named 'c'; the file has 'a', 'b'"):
        parse_paraview_json(doc, name="c")
    with pytest.raises(TransferFunctionError, match="IndexedColors maps are not supported"):
        parse_paraview_json(json.dumps([{"Name": "cat", "IndexedColors": [1, 0, 0]}]))
    with pytest.raises(TransferFunctionError, match="ColorSpace 'Lab/CIEDE2000' is not supported"):
        parse_paraview_json(paraview(ColorSpace="Lab/CIEDE2000"))
    with pytest.raises(TransferFunctionError, match="multiple of 4 numbers"):
        parse_paraview_json(paraview(RGBPoints=[0, 1, 1]))
    with pytest.raises(TransferFunctionError, match="x values must not decrease"):
        parse_paraview_json(paraview(RGBPoints=[1, 0, 0, 0, 0, 1, 1, 1]))
    with pytest.raises(TransferFunctionError, match="map.json: not valid JSON"):
        parse_paraview_json("[{", source="map.json")


def test_paraview_repeated_x_is_a_jump():
    tf = parse_paraview_json(paraview(RGBPoints=[0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 0, 1, 2, 0, 0, 1])).tf
    rgb = tf.classify([0.999, 1.001])[0]
    np.testing.assert_allclose(rgb[0], [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(rgb[1], [0, 0, 1], atol=1e-6)


# The example in Slicer's developer guide (Docs/developer_guide/modules/volumerendering.md).
SLICER_CT = """1
1
0.9
0.1
0.2
10
14 -3024 0 -86.9767 0 45.3791 0.169643 139.919 0.589286 347.907 0.607143 1224.16 0.607143 3071 0.616071
4 0 1 255 1
28 -3024 0 0 0 -86.9767 0 0.25098 1 45.3791 1 0 0 139.919 1 0.894893 0.894893 \
347.907 1 1 0.25098 1224.16 1 1 1 3071 0.827451 0.658824 1
"""


def test_slicer_vp_example(tmp_path):
    path = tmp_path / "ct.vp"
    path.write_text(SLICER_CT)
    imp = parse_slicer_vp(path.read_text(), source=str(path), name="ct")
    tf = imp.tf
    assert tf.domain == (-3024.0, 3071.0)
    x = np.array([-3024, -86.9767, 45.3791, 139.919, 347.907, 1224.16, 3071])
    o = np.array([0, 0, 0.169643, 0.589286, 0.607143, 0.607143, 0.616071])
    np.testing.assert_allclose(tf.opacity(tf.windowed(x)), o, atol=1e-12)
    mid = (45.3791 + 139.919) / 2
    assert tf.opacity(tf.windowed(mid)) == pytest.approx((0.169643 + 0.589286) / 2, abs=1e-9)
    np.testing.assert_allclose(tf.classify([45.3791])[0][0], srgb_to_linear(np.array([1.0, 0.0, 0.0])), atol=1e-9)
    assert tf.gradient_opacity_points is None and not tf.needs_gradient  # constant 1: no modulation
    assert tf.ref_length == 1.0 and tf.ref_unit == "world"
    assert any("shade 1" in n and "diffuse 0.9" in n and "ambient 0.1" in n for n in imp.notes)


def test_slicer_gradient_opacity_kept_when_not_constant():
    text = SLICER_CT.replace("4 0 1 255 1", "6 0 0 50 0.5 200 1")
    tf = parse_slicer_vp(text, unit_distance=0.5).tf
    assert tf.gradient_opacity_points == ((0.0, 0.0), (50.0, 0.5), (200.0, 1.0))
    assert tf.needs_gradient and tf.ref_length == 0.5


@pytest.mark.parametrize("mutate, message", [
    (lambda lines: lines[:8], "a .vp file has 9 lines"),
    (lambda lines: lines[:6] + ["4 0 0 1"] + lines[7:], r"line 7 \(scalar opacity\): starts with the count 4 but 3"),
    (lambda lines: lines[:8] + ["6 0 0 0 1 1 1"], r"line 9 \(colour transfer\): 6 values is not a multiple of 4"),
    (lambda lines: ["linear"] + lines[1:], r"line 1 \(interpolation type\): expected a number"),
    (lambda lines: lines[:6] + ["4 0 0 100 1.5"] + lines[7:], "opacities must be in"),
    (lambda lines: lines[:6] + ["4 10 0 0 1"] + lines[7:], "must not decrease"),
])
def test_slicer_errors(mutate, message):
    lines = SLICER_CT.splitlines()
    with pytest.raises(TransferFunctionError, match="p.vp: .*" + message):
        parse_slicer_vp("\n".join(mutate(lines)), source="p.vp")


def test_vtk_piecewise_hermite_stays_in_range_and_is_monotone():
    s = np.linspace(0, 1, 101)
    v = paraview_slicer.vtk_piecewise(s, 0.2, 0.8, midpoint=0.5, sharpness=0.5)
    assert v.min() >= 0.2 and v.max() <= 0.8 and np.all(np.diff(v) >= -1e-12)
    assert v[50] == pytest.approx(0.5)
