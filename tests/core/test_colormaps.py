"""Built-in colour maps: published values, linear-light conversion, lookups."""

import doctest

import numpy as np
import pytest

from volray.addon.core import colormaps
from volray.addon.core.colormaps import COLORMAPS, colormap, linear_to_srgb, sample_colormap, srgb_to_linear

# Published 256-entry sRGB tables (matplotlib _cm_listed.py / _cm.py, CC0), entries k at k / 255.
# Most of these indices are not control points, so they test the interpolation too.
PUBLISHED = {
    "viridis": {
        0: (0.267004, 0.004874, 0.329415),
        37: (0.274128, 0.199721, 0.498911),
        100: (0.166617, 0.463708, 0.558119),
        128: (0.127568, 0.566949, 0.550556),
        201: (0.449368, 0.813768, 0.335384),
        255: (0.993248, 0.906157, 0.143936),
    },
    "magma": {
        0: (0.001462, 0.000466, 0.013866),
        37: (0.140858, 0.068654, 0.324538),
        100: (0.537755, 0.156894, 0.506551),
        128: (0.716387, 0.214982, 0.47529),
        201: (0.993326, 0.602275, 0.41439),
        255: (0.987053, 0.991438, 0.749504),
    },
    "cividis": {
        0: (0.0, 0.135112, 0.304751),
        128: (0.488697, 0.485318, 0.471008),
        255: (0.995737, 0.909344, 0.217772),
    },
    "coolwarm": {
        0: (0.229806, 0.298718, 0.753683),
        128: (0.867428, 0.864377, 0.862602),
        255: (0.705673, 0.015556, 0.150233),
    },
}


def test_doctests():
    result = doctest.testmod(colormaps)
    assert result.attempted > 0
    assert result.failed == 0


def test_required_maps_present():
    for name in ("grayscale", "viridis", "magma", "inferno", "plasma", "cividis", "coolwarm", "fire", "bone"):
        assert name in COLORMAPS


def test_colormap_endpoints():
    _, rgb = colormap("viridis")
    np.testing.assert_allclose(rgb[0], srgb_to_linear([0.267004, 0.004874, 0.329415]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(rgb[-1], srgb_to_linear([0.993248, 0.906157, 0.143936]), rtol=0, atol=1e-12)
    # Linear values, not the sRGB ones: viridis' first red is 0.267 in sRGB, 0.058 in linear light.
    assert rgb[0, 0] == pytest.approx(0.05795, abs=1e-5)
    _, rgb = colormap("magma")
    np.testing.assert_allclose(rgb[0], srgb_to_linear([0.001462, 0.000466, 0.013866]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(rgb[-1], srgb_to_linear([0.987053, 0.991438, 0.749504]), rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_colormap_matches_published_entries(name):
    # The control points are chosen so every published entry is reproduced within 0.25/255 in sRGB.
    for k, srgb in PUBLISHED[name].items():
        got = linear_to_srgb(sample_colormap(name, k / 255))
        np.testing.assert_allclose(got, srgb, rtol=0, atol=0.25 / 255 + 1e-6, err_msg=f"{name}[{k}]")


def test_grayscale_is_the_srgb_ramp():
    k = np.arange(256)
    got = linear_to_srgb(sample_colormap("grayscale", k / 255))
    np.testing.assert_allclose(got, np.repeat((k / 255)[:, None], 3, axis=1), rtol=0, atol=0.25 / 255)


@pytest.mark.parametrize("name", COLORMAPS)
def test_colormap_tables_well_formed(name):
    positions, rgb = colormap(name)
    assert positions[0] == 0.0 and positions[-1] == 1.0
    assert np.all(np.diff(positions) > 0)
    assert rgb.shape == (positions.size, 3) and rgb.dtype == np.float64
    assert np.all((rgb >= 0) & (rgb <= 1))
    assert not rgb.flags.writeable and not positions.flags.writeable


def test_fire_and_bone_shapes():
    _, fire = colormap("fire")
    assert fire[-1].tolist() == [1.0, 1.0, 1.0]
    assert fire[0, 1] == 0.0 and fire[0, 2] == 0.0  # starts dark red-black
    mid = sample_colormap("bone", 0.5)
    assert mid[2] > mid[0]  # bone has a blue tint in the middle
    _, cw = colormap("coolwarm")
    assert cw[0, 2] > cw[0, 0] and cw[-1, 0] > cw[-1, 2]  # blue to red


def test_sample_colormap_shapes_and_clamp():
    out = sample_colormap("viridis", np.zeros((2, 5)))
    assert out.shape == (2, 5, 3)
    np.testing.assert_array_equal(sample_colormap("viridis", [-1.0, 2.0]), colormap("viridis")[1][[0, -1]])
    assert np.all(np.isnan(sample_colormap("viridis", [np.nan])))


def test_unknown_colormap_lists_names():
    with pytest.raises(ValueError, match="unknown colour map 'jet'") as info:
        colormap("jet")
    for name in COLORMAPS:
        assert name in str(info.value)
    with pytest.raises(ValueError, match="viridis"):
        sample_colormap("Viridis", 0.5)


def test_srgb_roundtrip():
    x = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(linear_to_srgb(srgb_to_linear(x)), x, rtol=0, atol=1e-12)
    assert srgb_to_linear(0.5) == pytest.approx(0.21404114, abs=1e-8)
