"""The transfer function: validation, extinction, classification, the baked LUT, JSON, presets."""

import dataclasses
import doctest
import json
import math
import re

import numpy as np
import pytest

from volray.addon.core import transfer_function
from volray.addon.core.transfer_function import (
    ALPHA_MAX,
    DEFAULT_LUT_SIZE,
    LUT_KINK_ERROR,
    MAX_LUT_SIZE,
    PRESETS,
    Lut,
    TransferFunction,
    TransferFunctionError,
    extinction_from_opacity,
    opacity_from_extinction,
    preset,
)
from volray.addon.io.tf_json import from_json, load_json, save_json, to_json


def lut_errors(tf, lut, voxel_size=1.0, n=200_001):
    """Max |colour| and |alpha_ref| differences between the LUT lookup and exact classification."""
    lo, hi = tf.domain
    margin = 0.1 * (hi - lo)
    rng = np.random.default_rng(7)
    v = np.concatenate([np.linspace(lo - margin, hi + margin, n), rng.uniform(lo, hi, n)])
    rgb, kappa = tf.classify(v, voxel_size)
    rgb_lut, kappa_lut = lut.lookup(v)
    length = tf.ref_length_world(voxel_size)
    alpha_err = np.abs(opacity_from_extinction(kappa, length) - opacity_from_extinction(kappa_lut, length)).max()
    return float(np.abs(rgb - rgb_lut).max()), float(alpha_err)


def random_smooth_tfs(count, seed=5):
    """TFs with 2-7 opacity points at least 0.05 apart, any colour map, gamma 1-2."""
    from volray.addon.core.colormaps import COLORMAPS

    rng = np.random.default_rng(seed)
    for _ in range(count):
        m = int(rng.integers(2, 8))
        while True:
            pos = np.sort(rng.uniform(0, 1, m))
            if np.diff(pos).min() >= 0.05:
                break
        alpha = rng.uniform(0, 1, m) * rng.choice([0.1, 1.0])
        yield TransferFunction(
            domain=(-1000.0, 3000.0),
            colormap=str(rng.choice(COLORMAPS)),
            opacity_points=tuple(zip(pos.tolist(), alpha.tolist(), strict=True)),
            gamma=float(rng.choice([1.0, 1.5, 2.0])),
            invert=bool(rng.integers(2)),
        )


def test_doctests():
    result = doctest.testmod(transfer_function)
    assert result.attempted > 0
    assert result.failed == 0


# -- extinction ------------------------------------------------------------------------------


def test_extinction_values():
    kappa = extinction_from_opacity([0.0, 0.5, 0.99], 0.25)
    np.testing.assert_allclose(kappa, [0.0, 4 * math.log(2), 4 * math.log(100)], rtol=1e-14)
    assert kappa.dtype == np.float64


def test_extinction_alpha_one_finite():
    kappa = extinction_from_opacity(1.0, 2.0)
    assert np.isfinite(kappa)
    assert float(kappa) == pytest.approx(-math.log1p(-ALPHA_MAX) / 2.0, rel=1e-15)
    assert float(kappa) * 2.0 == pytest.approx(27.631, abs=1e-3)
    assert float(opacity_from_extinction(kappa, 2.0)) == pytest.approx(1.0, abs=2e-12)


def test_extinction_roundtrip():
    alpha = np.array([0.0, 1e-15, 1e-9, 1e-4, 0.3, 0.9, 0.999999])
    for length in (1e-3, 1.0, 250.0):
        back = opacity_from_extinction(extinction_from_opacity(alpha, length), length)
        np.testing.assert_allclose(back, alpha, rtol=1e-12, atol=0)
    kappa = np.array([0.0, 1e-12, 0.1, 3.0, 20.0])
    np.testing.assert_allclose(extinction_from_opacity(opacity_from_extinction(kappa, 0.5), 0.5), kappa, rtol=1e-9)


def test_extinction_faint_medium_accurate():
    # -log1p keeps relative accuracy where -log(1 - alpha) loses it all.
    assert float(extinction_from_opacity(1e-17, 1.0)) == pytest.approx(1e-17, rel=1e-15)


def test_extinction_rejects_bad_input():
    with pytest.raises(TransferFunctionError, match=r"\[0, 1\]"):
        extinction_from_opacity(1.5, 1.0)
    with pytest.raises(TransferFunctionError, match="ref_length"):
        extinction_from_opacity(0.5, 0.0)
    with pytest.raises(TransferFunctionError, match="kappa"):
        opacity_from_extinction(-1.0, 1.0)
    assert np.isnan(extinction_from_opacity(np.nan, 1.0))


# -- validation ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"domain": (1.0, 0.0)}, "hi >= lo"),
        ({"domain": (0.0, np.inf)}, r"domain\[1\] must be finite"),
        ({"domain": (0.0,)}, "two numbers"),
        ({"opacity_points": ((0.5, 0.1), (0.4, 0.2))}, r"opacity_points\[1\].*strictly increasing"),
        ({"opacity_points": ((0.5, 0.1), (0.5, 0.2))}, r"opacity_points\[1\].*strictly increasing"),
        ({"opacity_points": ((1.5, 0.1),)}, r"opacity_points\[0\].*\[0, 1\]"),
        ({"opacity_points": ((0.5, 1.1),)}, r"opacity_points\[0\]: values \(1.1,\) must be in \[0.0, 1.0\]"),
        ({"opacity_points": ((0.5, np.nan),)}, r"opacity_points\[0\]\[1\] must be finite"),
        ({"opacity_points": ()}, "non-empty"),
        ({"opacity_points": ((0.5,),)}, "list of 2 numbers"),
        ({"color_points": ((0.0, 1.0, -0.1, 0.0),)}, r"color_points\[0\]: values .* must be in \[0.0, inf\]"),
        ({"colormap": "viridis", "color_points": ((0.0, 1.0, 1.0, 1.0),)}, "not both"),
        ({"colormap": "jet"}, "unknown colormap 'jet'.*viridis"),
        ({"gamma": 0.0}, "gamma must be > 0"),
        ({"gamma": "1"}, "gamma must be a number"),
        ({"invert": 1}, "invert must be true or false"),
        ({"ref_length": 0.0}, "ref_length must be a finite number > 0"),
        ({"ref_length": -1.0}, "ref_length"),
        ({"ref_unit": "mm"}, "ref_unit must be one of world, voxel"),
    ],
)
def test_validation_errors(kwargs, message):
    with pytest.raises(TransferFunctionError, match=message):
        TransferFunction(**kwargs)
    assert issubclass(TransferFunctionError, ValueError)


def test_normalised_to_tuples_and_hashable():
    tf = TransferFunction(domain=np.array([0, 10]), opacity_points=[[0, 0], [1, 0.5]], color_points=[[0, 1, 0, 0]])
    assert tf.domain == (0.0, 10.0)
    assert tf.opacity_points == ((0.0, 0.0), (1.0, 0.5))
    assert tf.color_points == ((0.0, 1.0, 0.0, 0.0),)
    assert tf.colormap is None
    assert hash(tf) == hash(dataclasses.replace(tf))
    assert TransferFunction().colormap == "grayscale"
    with pytest.raises(dataclasses.FrozenInstanceError):
        tf.gamma = 2.0


# -- classification --------------------------------------------------------------------------


def test_classify_piecewise_linear():
    tf = TransferFunction(
        domain=(100.0, 200.0),
        opacity_points=((0.2, 0.0), (0.6, 0.8)),
        color_points=((0.0, 1.0, 0.0, 0.0), (1.0, 0.0, 0.0, 1.0)),
        ref_length=0.5,
        ref_unit="world",
    )
    rgb, kappa = tf.classify(np.array([0.0, 140.0, 150.0, 300.0]))
    np.testing.assert_allclose(rgb, [[1, 0, 0], [0.6, 0, 0.4], [0.5, 0, 0.5], [0, 0, 1]], atol=1e-15)
    alpha = np.array([0.0, 0.4, 0.6, 0.8])
    np.testing.assert_allclose(kappa, -np.log1p(-alpha) / 0.5, rtol=1e-14)


def test_classify_voxel_units():
    tf = TransferFunction(opacity_points=((0.0, 0.5),), ref_length=2.0, ref_unit="voxel")
    _, kappa = tf.classify([0.5], voxel_size=0.25)  # L_ref = 2 voxels of 0.25 = 0.5 world units
    assert float(kappa[0]) == pytest.approx(math.log(2) / 0.5, rel=1e-14)
    tf_world = dataclasses.replace(tf, ref_unit="world")
    assert float(tf_world.classify([0.5], voxel_size=0.25)[1][0]) == pytest.approx(math.log(2) / 2.0, rel=1e-14)


def test_classify_nan_is_transparent():
    tf = preset("ct_bone")
    rgb, kappa = tf.classify(np.array([np.nan, 1000.0]))
    assert rgb[0].tolist() == [0.0, 0.0, 0.0] and kappa[0] == 0.0
    assert kappa[1] > 0 and np.all(rgb[1] > 0)
    rgb0, kappa0 = tf.classify(np.nan)  # 0-d input
    assert rgb0.shape == (3,) and kappa0.shape == () and float(kappa0) == 0.0


def test_classify_gamma_and_invert():
    tf = TransferFunction(opacity_points=((0.0, 0.0), (1.0, 0.5)), gamma=2.0, invert=True)
    np.testing.assert_allclose(tf.windowed([0.0, 0.5, 1.0]), [1.0, 0.75, 0.0])
    _, kappa = tf.classify([0.5])
    assert float(kappa[0]) == pytest.approx(-math.log1p(-0.375), rel=1e-14)


# -- LUT ---------------------------------------------------------------------------------------


def test_lut_layout_per_conventions():
    tf = TransferFunction(domain=(-10.0, 30.0), colormap="viridis", opacity_points=((0.0, 0.0), (1.0, 0.9)))
    lut = tf.bake(size=5, voxel_size=0.5)
    assert isinstance(lut, Lut)
    assert lut.table.dtype == np.float32 and lut.table.shape == (5, 4) and lut.size == 5
    assert lut.domain == (-10.0, 30.0)
    values = -10.0 + np.arange(5) / 4 * 40.0  # entries at lo + i / (N - 1) * (hi - lo)
    rgb, kappa = tf.classify(values, voxel_size=0.5)
    np.testing.assert_array_equal(lut.table[:, :3], rgb.astype(np.float32))
    np.testing.assert_array_equal(lut.table[:, 3], kappa.astype(np.float32))
    assert not lut.table.flags.writeable


def test_lut_lookup_exact_at_entries_and_linear_between():
    table = np.array([[0, 0, 0, 0], [1, 2, 3, 4], [1, 1, 1, 1]], dtype=np.float32)
    lut = Lut(table=table, domain=(10.0, 20.0))
    rgb, kappa = lut.lookup([10.0, 15.0, 20.0, 12.5, 17.5])
    np.testing.assert_array_equal(kappa, [0.0, 4.0, 1.0, 2.0, 2.5])
    np.testing.assert_array_equal(rgb[3], [0.5, 1.0, 1.5])
    assert rgb.dtype == np.float64


def test_lut_lookup_clamps():
    lut = preset("ct_soft_tissue").bake(size=64)
    rgb, kappa = lut.lookup(np.array([-1e30, -5000.0, -np.inf, 1e30, 9000.0, np.inf]))
    np.testing.assert_array_equal(kappa[:3], np.full(3, lut.table[0, 3], dtype=np.float64))
    np.testing.assert_array_equal(kappa[3:], np.full(3, lut.table[-1, 3], dtype=np.float64))
    np.testing.assert_array_equal(rgb[4], lut.table[-1, :3].astype(np.float64))
    rgb_nan, kappa_nan = lut.lookup([np.nan])
    assert kappa_nan[0] == 0.0 and rgb_nan[0].tolist() == [0.0, 0.0, 0.0]


def test_lut_matches_classify():
    # The default size keeps the table's error below these bounds (see TransferFunction.lut_size).
    for name in PRESETS:
        tf = preset(name)
        lut = tf.bake()
        assert lut.size == tf.lut_size()
        rgb_err, alpha_err = lut_errors(tf, lut)
        assert rgb_err <= 1.5e-4, name
        assert alpha_err <= 2.5e-4, name
    for tf in random_smooth_tfs(40):
        rgb_err, alpha_err = lut_errors(tf, tf.bake(), n=50_001)
        assert rgb_err <= 1.5e-4, tf
        assert alpha_err <= 5e-4, tf


def test_lut_error_shrinks_with_size():
    tf = TransferFunction(domain=(0.0, 1.0), colormap="magma", opacity_points=((0.1, 0.0), (0.45, 0.7), (0.8, 0.1)))
    small = lut_errors(tf, tf.bake(size=256))
    large = lut_errors(tf, tf.bake(size=4096))
    assert small[1] > 4 * large[1]
    assert small[1] > 1e-3  # a 256-entry table is visibly off: the size choice matters


def test_lut_size_grows_for_steep_tfs():
    assert TransferFunction().lut_size() == DEFAULT_LUT_SIZE
    steep = TransferFunction(opacity_points=((0.5, 0.0), (0.501, 1.0)))
    assert steep.lut_size() == MAX_LUT_SIZE
    medium = TransferFunction(opacity_points=((0.25, 0.0), (0.375, 1.0)))  # kink 8 per window
    assert medium.lut_size() == math.ceil(8 / (4 * LUT_KINK_ERROR)) + 1
    # gamma moves the points in the LUT's linear coordinate: with gamma 2, t = 0.0625 sits at s = 0.25.
    white = ((0.0, 1.0, 1.0, 1.0),)
    assert TransferFunction(opacity_points=((0.0, 0.0), (0.0625, 1.0)), color_points=white).lut_size() == 16001
    assert (
        TransferFunction(opacity_points=((0.0, 0.0), (0.0625, 1.0)), color_points=white, gamma=2.0).lut_size() == 4096
    )


def test_lut_zero_width_domain_is_a_step():
    tf = TransferFunction(domain=(100.0, 100.0), opacity_points=((0.0, 0.0), (1.0, 0.5)))
    lut = tf.bake(size=16)
    lo, hi = lut.domain
    assert hi == 100.0 and lo < 100.0 and np.float32(lo) < np.float32(100.0)
    _, kappa = lut.lookup([99.0, 100.0, 101.0])
    _, kappa_exact = tf.classify([99.0, 100.0, 101.0])
    np.testing.assert_allclose(kappa, kappa_exact, rtol=1e-7)
    assert kappa[0] == 0.0 and kappa[1] > 0


def test_bake_rejects_bad_size_and_overflow():
    with pytest.raises(TransferFunctionError, match="LUT size"):
        TransferFunction().bake(size=1)
    with pytest.raises(TransferFunctionError, match="LUT size"):
        TransferFunction().bake(size=MAX_LUT_SIZE + 1)
    with pytest.raises(TransferFunctionError, match="overflows float32"):
        TransferFunction(ref_length=1e-40, ref_unit="world").bake(size=8)


def test_content_hash_stable():
    a = preset("ct_bone")
    b = from_json(to_json(a))
    assert a.content_hash() == b.content_hash()
    assert len(a.content_hash()) == 64
    assert a.content_hash() != dataclasses.replace(a, gamma=1.1).content_hash()
    assert a.content_hash() != dataclasses.replace(a, ref_unit="world").content_hash()
    # Stable across runs and machines: a fixed TF has a fixed hash (it changes only with the schema).
    assert TransferFunction().content_hash() == "08d7811cd1bf7e1ba2fd84231ebf1e4d797470f521f4df408f334820f2027520"
    assert TransferFunction().content_hash() == TransferFunction(colormap="grayscale").content_hash()
    assert TransferFunction(domain=(-0.0, 1.0)).content_hash() == TransferFunction().content_hash()


# -- JSON --------------------------------------------------------------------------------------


def test_json_roundtrip_exact():
    tricky = TransferFunction(
        domain=(-1024.1234567890123, 3071.000000000001),
        opacity_points=((0.0, 1e-17), (1 / 3, 0.1 + 0.2), (1.0, 1.0)),
        color_points=((0.0, 0.1, 0.2, 0.3), (0.7000000000000001, 5e-324, 1.0, 12.5)),
        gamma=0.7,
        invert=True,
        ref_length=1.0 / 7.0,
        ref_unit="world",
    )
    for tf in (tricky, *(preset(name) for name in PRESETS)):
        back = from_json(to_json(tf))
        assert back == tf
        assert back.opacity_points == tf.opacity_points  # bit-exact floats
        assert from_json(to_json(tf, compact=True)) == tf


def test_json_schema_fields():
    doc = json.loads(to_json(preset("ct_bone")))
    assert doc["format"] == "volray-tf" and doc["version"] == 1
    assert doc["domain"] == [-500.0, 1500.0]
    assert "colormap" not in doc and len(doc["color_points"][0]) == 4
    doc = json.loads(to_json(preset("mri")))
    assert doc["colormap"] == "grayscale" and "color_points" not in doc
    assert doc["ref_unit"] == "voxel" and doc["ref_length"] == 1.0


def test_json_file_roundtrip(tmp_path):
    path = tmp_path / "bone.json"
    save_json(preset("ct_bone"), path)
    assert path.read_text(encoding="utf-8").endswith("}\n")
    assert load_json(path) == preset("ct_bone")
    assert load_json(str(path)) == preset("ct_bone")


def test_json_future_version_error():
    doc = json.loads(to_json(TransferFunction()))
    doc["version"] = 3  # version 2 (gradient opacity) is read since issue 6
    with pytest.raises(TransferFunctionError, match="version 3.*newer VolRay.*reads versions 1 to 2"):
        from_json(json.dumps(doc))


def _doc(**changes):
    doc = json.loads(to_json(TransferFunction(opacity_points=((0.0, 0.0), (1.0, 0.5)))))
    for key, value in changes.items():
        if value is ...:
            del doc[key]
        else:
            doc[key] = value
    return json.dumps(doc)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{not json", "not valid JSON.*line 1, column 2"),
        ("", "not valid JSON"),
        ("[1, 2]", "top level must be a JSON object, got list"),
        (_doc(format="other"), "format: expected 'volray-tf'"),
        (_doc(version="1"), "version: expected a positive integer"),
        (_doc(version=True), "version: expected a positive integer"),
        (_doc(version=0), "version: expected a positive integer"),
        (_doc(domain=...), "missing key.*domain"),
        (_doc(ref_unit=..., gamma=...), "missing key.*gamma, ref_unit"),
        (_doc(colormap=...), "one of colormap or color_points"),
        (_doc(extra=1), "unknown key.*extra"),
        (_doc(domain=[0, "1"]), r"domain\[1\] must be a number"),
        (_doc(domain=5), "domain must be two numbers"),
        (_doc(gamma=None), "gamma must be a number"),
        (_doc(invert="no"), "invert must be true or false"),
        (_doc(colormap=3), "colormap: expected a string"),
        (_doc(colormap="jet"), "unknown colormap 'jet'"),
        (_doc(ref_unit=1), "ref_unit: expected a string"),
        (_doc(opacity_points={"a": 1}), "opacity_points must be a non-empty list"),
        (_doc(opacity_points=[[0, 0], [0.5]]), r"opacity_points\[1\] must be a list of 2 numbers"),
        (_doc(opacity_points=[[0, 0], [0.5, "x"]]), r"opacity_points\[1\]\[1\] must be a number"),
        (_doc(opacity_points=[[0.5, 0], [0.2, 1]]), r"opacity_points\[1\].*strictly increasing"),
        (_doc(ref_length=-2), "ref_length must be a finite number > 0"),
        (_doc(colormap=None, color_points=[[0, 1, 1]]), r"color_points\[0\] must be a list of 4 numbers"),
        ('{"format": "volray-tf", "version": 1, "gamma": NaN}', "NaN is not allowed"),
        ('{"format": "volray-tf", "version": 1, "gamma": Infinity}', "Infinity is not allowed"),
    ],
)
def test_json_malformed_errors(text, message):
    with pytest.raises(TransferFunctionError, match=message):
        from_json(text)


def test_json_errors_name_the_file(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"format": "volray-tf"', encoding="utf-8")
    with pytest.raises(TransferFunctionError, match="broken.json: not valid JSON"):
        load_json(path)
    with pytest.raises(TransferFunctionError, match="expected JSON text"):
        from_json(b"{}")


# -- presets -----------------------------------------------------------------------------------


def test_presets():
    for name in ("ct_bone", "ct_soft_tissue", "mri", "smoke_density", "grayscale_ramp"):
        assert name in PRESETS
        tf = preset(name)
        assert isinstance(tf, TransferFunction)
    # CT presets use Hounsfield windows: air (-1000 HU) clear, bone (1200 HU) opaque in ct_bone.
    bone = preset("ct_bone")
    assert bone.domain == (-500.0, 1500.0)
    _, kappa = bone.classify(np.array([-1000.0, 0.0, 1200.0]))
    assert kappa[0] == 0.0 and kappa[1] == 0.0
    assert float(opacity_from_extinction(kappa[2], 1.0)) > 0.9
    soft = preset("ct_soft_tissue")
    assert soft.domain == (-160.0, 240.0)
    _, kappa = soft.classify(np.array([-1000.0, 40.0]))
    assert kappa[0] == 0.0 and 0 < opacity_from_extinction(kappa[1], 1.0) < 0.1


def test_preset_domain_stretches_shape():
    mri = preset("mri", domain=(0, 4000))
    assert mri.domain == (0.0, 4000.0)
    assert mri.opacity_points == preset("mri").opacity_points
    np.testing.assert_allclose(mri.classify([2000.0])[1], preset("mri").classify([0.5])[1])


def test_preset_smoke_extinction_linear_in_density():
    tf = preset("smoke_density")
    density = np.linspace(0, 1, 17)
    _, kappa = tf.classify(density)
    np.testing.assert_allclose(kappa, density * -math.log1p(-0.1), rtol=1e-12, atol=1e-15)


def test_preset_unknown_lists_names():
    with pytest.raises(ValueError, match="unknown preset 'bone'.*ct_bone.*grayscale_ramp"):
        preset("bone")


def test_json_doc_example_is_the_bone_preset():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "TF_JSON.md").read_text(encoding="utf-8")
    example = text.split("```json\n", 1)[1].split("```", 1)[0]
    assert from_json(example) == preset("ct_bone")
    assert example.strip() == to_json(preset("ct_bone"))


@pytest.mark.parametrize("offset", [1e12, 1e14, -1e14])
def test_the_table_of_an_offset_window_is_the_table_of_the_window_it_shifts(offset):
    """Entry i is the TF at the window's fraction i / (N - 1); in data units, 1e14 + i / (N - 1) rounds to steps of
    1/64 of a window of width 1, so the table was a staircase (0.041 off at 1e14). The GPU and the reference both
    draw the table, so both were off alike."""
    points = dict(opacity_points=((0.0, 0.0), (0.3, 0.1), (0.6, 0.9), (1.0, 0.2)), colormap="viridis", gamma=0.7)
    plain = TransferFunction(domain=(0.0, 1.0), **points).bake(size=4096)
    shifted = TransferFunction(domain=(offset, offset + 1.0), **points).bake(size=4096)
    np.testing.assert_array_equal(shifted.table, plain.table)
    assert shifted.domain == (offset, offset + 1.0)


@pytest.mark.parametrize("constant, where", [("NaN", "opacity_points[1][1]"), ("Infinity", "domain[0]"),
                                             ("-Infinity", "ref_length")])
def test_a_non_finite_number_in_tf_json_is_refused_naming_the_source_and_the_key(constant, where):
    """docs/TF_JSON.md: an error starts with the source and names the key; NaN was refused with neither."""
    doc = {"format": "volray-tf", "version": 1, "domain": [0, 1], "gamma": 1, "invert": False,
           "opacity_points": [[0, 0], [1, 1]], "ref_length": 1, "ref_unit": "voxel"}
    text = json.dumps(doc)
    if where.startswith("opacity"):
        text = text.replace("[1, 1]]", f"[1, {constant}]]")
    elif where.startswith("domain"):
        text = text.replace('"domain": [0, 1]', f'"domain": [{constant}, 1]')
    else:
        text = text.replace('"ref_length": 1', f'"ref_length": {constant}')
    with pytest.raises(TransferFunctionError, match=rf"^my_tf\.json: {re.escape(where)}: {constant} is not allowed"):
        from_json(text, "my_tf.json")


def test_a_colour_beyond_float32_is_blamed_on_the_colour_not_on_ref_length():
    tf = TransferFunction(color_points=((0.0, 1e39, 0.0, 0.0),), opacity_points=((0.0, 0.5),))
    with pytest.raises(TransferFunctionError, match="a colour overflows float32"):
        tf.bake(size=8)


def test_a_window_wider_than_float64_is_refused_not_rendered_blank():
    with pytest.raises(TransferFunctionError, match="wider than a float64 can hold"):
        TransferFunction(domain=(-1e308, 1e308))
    assert TransferFunction(domain=(-1e307, 1e307)).domain == (-1e307, 1e307)
