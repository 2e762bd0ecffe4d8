"""The float64 reference (addon/core/reference.py) on data with a large offset: it must keep the digits the data
have. A ball ``a`` in [0, 1] stored as ``a + offset`` in float64 (offset 1e12, 1e14, -1e14) with the TF window
moved by the same offset is the same scene as the ball itself, up to the data's own float64 rounding.

Two tolerances, both stated where they are used:

* against ``b = (a + offset) - offset`` (exact in float64: the differences of nearby doubles are exact), the values
  the offset file really holds, seen through the shifted window: the scene is the same function of the window
  coordinate ``w = (v - lo) / (hi - lo)`` with every ``w`` exactly equal, so only the renderer's own float64 arithmetic
  on values of size 1 may differ: ``TIGHT``.
* against the un-offset ball ``a``: ``|b - a|`` is at most half a unit in the last place of the offset
  (``DELTA``: 6.1e-5 of the window at 1e12, 7.8e-3 at 1e14), and the image may move by what that moves it: a bound
  from the monotone TF (kappa nondecreasing in ``w``) or the TF's slopes, derived in each test.
"""

import numpy as np
import pytest

from volray.addon.core.camera import look_at, perspective_matrix
from volray.addon.core.clipping import Clipping, plane_from_point_normal
from volray.addon.core.preintegration import build_preintegration_table
from volray.addon.core.reference import render_reference, render_stepped, sample_trilinear
from volray.addon.core.transfer_function import Lut, TransferFunction

N = 24
OFFSETS = (1e12, 1e14, -1e14)
MODES = ("composite", "mip", "minip", "average", "iso")
#: The renderer's own float64 arithmetic on values of size 1 (its cubic fits amplify rounding some hundredfold):
#: far below the data's rounding at these offsets (>= 6e-5) and far below what losing the offset's digits costs.
TIGHT = 1e-9
#: Composite images of different data are each within the reference's default tolerance (1e-7) of their integral.
INTEGRATION = 2e-7


def _ball(n=N):
    c = np.arange(n) + 0.5 - n / 2
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    return np.clip(1.0 - np.sqrt(x * x + y * y + z * z) / (n / 2), 0.0, 1.0)


BALL = _ball()
T2W = np.eye(4)
VIEW = look_at((2.2, -1.6, 1.9), (0.5, 0.5, 0.5), (0.0, 0.0, 1.0)), perspective_matrix(0.7, 1.0, 0.1, 20.0)
SIZE = 16
#: Longest chord through the unit box (the world is texture space): sqrt(3).
CHORD = np.sqrt(3.0)
TF = TransferFunction(domain=(0.0, 1.0), colormap="viridis", ref_length=0.2, ref_unit="world",
                      opacity_points=((0.0, 0.0), (1.0, 0.6)))
LUT = TF.bake()


def delta(offset):
    """The data's own rounding: half a unit in the last place of values near ``offset`` (in window units: width 1)."""
    return float(np.spacing(abs(offset))) / 2.0


def stored(offset):
    """The ball as the offset file holds it, and those values minus the offset (exact: ``b``)."""
    data = BALL + offset
    b = data - offset
    assert np.abs(b - BALL).max() <= delta(offset)
    return data, b


def lut_at(offset):
    """The same table over the window moved by ``offset`` (``offset + 1`` is exact: the window stays width 1)."""
    return Lut(table=LUT.table, domain=(offset, offset + 1.0))


def render(data, classify, mode, iso=0.5, **kw):
    return render_reference(data, T2W, classify, *VIEW, SIZE, SIZE, mode=mode, isovalue=iso, **kw)


def _clipping():
    box = np.diag([0.3, 0.4, 2.0, 1.0])
    box[:3, 3] = (0.35, 0.3, -0.5)
    return Clipping(planes=(plane_from_point_normal((0.0, 0.0, 0.8), (0.0, 0.0, -1.0)),),
                    box=tuple(map(tuple, box)), box_outside=True)


@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize("mode", MODES)
def test_offset_data_render_as_the_values_they_hold(mode, offset):
    """Every mode, on the offset data through the moved window, gives the image of ``b`` through ``[0, 1]`` (TIGHT)."""
    data, b = stored(offset)
    image, info = render(data, lut_at(offset).lookup, mode, iso=offset + 0.5)
    expected, expected_info = render(b, LUT.lookup, mode)
    assert np.abs(image - expected).max() <= (INTEGRATION if mode == "composite" else TIGHT)
    if mode in ("mip", "minip", "average"):  # the value itself, in data units: rounded once at the offset's size
        hit = np.isfinite(expected_info.scalar)
        error = np.abs((info.scalar[hit] - offset) - expected_info.scalar[hit])
        assert error.max() <= delta(offset) + TIGHT
    elif mode == "iso":  # the surface's depth
        np.testing.assert_array_equal(np.isfinite(info.scalar), np.isfinite(expected_info.scalar))
        hit = np.isfinite(expected_info.scalar)
        assert np.abs(info.scalar[hit] - expected_info.scalar[hit]).max() <= TIGHT


@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize("mode", ("composite", "mip", "iso"))
def test_offset_data_with_clip_plane_and_crop_hole(mode, offset):
    data, b = stored(offset)
    image, _ = render(data, lut_at(offset).lookup, mode, iso=offset + 0.5, clipping=_clipping())
    expected, _ = render(b, LUT.lookup, mode, clipping=_clipping())
    assert np.abs(expected[..., 3]).max() > 0.0
    assert np.abs(image - expected).max() <= (INTEGRATION if mode == "composite" else TIGHT)


@pytest.mark.parametrize("offset", OFFSETS)
def test_offset_composite_alpha_within_the_data_rounding_of_the_unoffset_ball(offset):
    """Against the un-offset ball: the stored values lie within DELTA of the ball's where the ball is inside (where
    it is 0 they are the offset exactly), trilinear weights are positive and kappa does not decrease with ``w``, so
    the offset image's alpha lies between the alphas of the ball lowered and raised by DELTA there (plus the
    integration tolerance, INTEGRATION)."""
    data, _ = stored(offset)
    d = delta(offset)
    inside = BALL > 0.0
    image, _ = render(data, lut_at(offset).lookup, "composite")
    low, _ = render(np.where(inside, BALL - d, 0.0), LUT.lookup, "composite")
    high, _ = render(np.where(inside, BALL + d, 0.0), LUT.lookup, "composite")
    alpha = image[..., 3]
    assert np.all(alpha >= low[..., 3] - INTEGRATION) and np.all(alpha <= high[..., 3] + INTEGRATION)
    # And the RGB, ``integral C kappa exp(-tau) dt`` with C and kappa linear in w between LUT entries (C <= 1 for
    # viridis): |d rgb| <= CHORD * DELTA * (max|C'| kappa_max + max|kappa'| + CHORD * kappa_max * max|kappa'|),
    # first order in DELTA.
    table = LUT.table.astype(np.float64)
    steps = LUT.size - 1
    kappa = table[:, 3]
    slope_colour = np.abs(np.diff(table[:, :3], axis=0)).max() * steps
    slope_kappa = np.abs(np.diff(kappa)).max() * steps
    bound = CHORD * d * (slope_colour * kappa.max() + slope_kappa + CHORD * kappa.max() * slope_kappa)
    unoffset, _ = render(BALL, LUT.lookup, "composite")
    assert np.abs(image[..., :3] - unoffset[..., :3]).max() <= bound + INTEGRATION


@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize("mode", ("mip", "minip", "average"))
def test_offset_extremes_and_mean_within_the_data_rounding(mode, offset):
    """MIP, MinIP and mean of values within DELTA of the ball's are within DELTA of the ball's (and one more
    rounding at the offset's size for the result in data units)."""
    data, _ = stored(offset)
    _, info = render(data, lut_at(offset).lookup, mode)
    _, unoffset = render(BALL, LUT.lookup, mode)
    hit = np.isfinite(unoffset.scalar)
    assert np.abs((info.scalar[hit] - offset) - unoffset.scalar[hit]).max() <= 2.0 * delta(offset) + TIGHT


def _smooth(v):
    return np.stack([0.2 + 0.5 * v, 0.9 - 0.6 * v, 0.5 + 0.4 * np.sin(3.0 * v)], axis=-1), 3.0 * np.clip(v, 0.0, 1.0)


def _classify_at(offset):
    """``_smooth`` of ``w = v - offset``, its kinks (w = 0 and 1) given in data units as the reference reads them."""
    def classify(v):
        return _smooth(np.asarray(v) - offset)

    classify.knots = (offset, offset + 1.0)
    return classify


@pytest.mark.parametrize("offset", OFFSETS)
def test_offset_data_with_a_callable_classify_keep_their_digits(offset):
    """A plain callable sees data values, so the values it is handed are rounded to doubles near the offset: each
    within DELTA of the exact one. kappa = 3 w (slope 3, at most 3) and rgb (slopes <= 1.2, <= 1) then bound the image
    change by CHORD * DELTA * (3 (alpha); 1.2 * 3 + 3 + CHORD * 3 * 3 (rgb)), first order in DELTA. (The callable
    sees a staircase of values DELTA apart, so the reference's error estimate need not reach its tolerance.)"""
    data, b = stored(offset)
    image, _ = render(data, _classify_at(offset), "composite")
    expected, _ = render(b, _classify_at(0.0), "composite")
    d = delta(offset)
    assert np.abs(image[..., 3] - expected[..., 3]).max() <= CHORD * d * 3.0 + INTEGRATION
    assert np.abs(image[..., :3] - expected[..., :3]).max() <= CHORD * d * (1.2 * 3.0 + 3.0 + CHORD * 9.0) + INTEGRATION


@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize("mode", ("composite", "mip", "iso"))
def test_offset_data_with_transfer_function_classify(mode, offset):
    """``TransferFunction.classify`` windows in float64 itself: the moved window gives the image of ``b`` (TIGHT)."""
    data, b = stored(offset)
    moved = TransferFunction(domain=(offset, offset + 1.0), colormap="viridis", ref_length=0.2, ref_unit="world",
                             opacity_points=TF.opacity_points)
    image, _ = render(data, moved.classify, mode, iso=offset + 0.5, tolerance=1e-6)
    expected, _ = render(b, TF.classify, mode, tolerance=1e-6)
    assert np.abs(image - expected).max() <= (2e-6 if mode == "composite" else TIGHT)  # each within its tolerance


@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize("preintegrated", (False, True))
def test_offset_stepped_render(preintegrated, offset):
    """``render_stepped`` (the GPU's segments in float64), midpoint-sampled and pre-integrated: TIGHT as well."""
    data, b = stored(offset)
    table = LUT.table.astype(np.float64)

    def step(values, lut):
        pre = build_preintegration_table(table[:, :3], table[:, 3], *lut.domain) if preintegrated else None
        return render_stepped(values, T2W, lut.lookup, *VIEW, SIZE, SIZE, dt=0.02, table=pre)[0]

    assert np.abs(step(data, lut_at(offset)) - step(b, LUT)).max() <= TIGHT


@pytest.mark.parametrize("offset", OFFSETS)
def test_sample_trilinear_keeps_the_digits(offset):
    """Relative to a shift near the data the interpolation is that of ``b`` (TIGHT); in data units it is rounded
    once, to within DELTA (the last rounding to a double near the offset) of the exact value."""
    data, b = stored(offset)
    tex = np.random.default_rng(7).uniform(-0.05, 1.05, size=(4000, 3))
    exact = sample_trilinear(b, tex)
    np.testing.assert_allclose(sample_trilinear(data, tex, shift=offset), exact, rtol=0, atol=TIGHT)
    assert np.abs((sample_trilinear(data, tex) - offset) - exact).max() <= delta(offset) + TIGHT
