"""Multi-channel mixing (issue 16): the mixture's closed form, the float64 mixture reference, bad input."""

import numpy as np
import pytest

from volray.addon.core.camera import look_at, orthographic_matrix
from volray.addon.core.channels import MAX_CHANNELS, ChannelError, check_channels, mix, mixture_classify
from volray.addon.core.mixture_reference import render_mixture_reference


def _constant(colour, kappa):
    return lambda v: (np.broadcast_to(colour, np.shape(v) + (3,)), np.full(np.shape(v), kappa))


def test_mixture_is_extinction_weighted():
    rgb, kappa = mix([np.array([[1.0, 0, 0]]), np.array([[0, 0, 1.0]])], [np.array([0.5]), np.array([1.5])])
    np.testing.assert_allclose(rgb, [[0.25, 0, 0.75]])
    np.testing.assert_allclose(kappa, [2.0])
    rgb, kappa = mix([np.ones((1, 3)), np.ones((1, 3))], [np.zeros(1), np.zeros(1)])
    assert rgb.tolist() == [[0.0, 0.0, 0.0]] and kappa.tolist() == [0.0]


def test_mixture_classify_takes_channel_last():
    classify = mixture_classify([_constant((1, 0, 0), 1.0), lambda v: (np.ones(v.shape + (3,)), v)])
    rgb, kappa = classify(np.array([[0.0, 3.0]]))
    np.testing.assert_allclose(kappa, [4.0])
    np.testing.assert_allclose(rgb, [[1.0, 0.75, 0.75]])


def test_two_uniform_channels_render_the_closed_form_of_their_sum():
    """An orthographic view straight down a unit cube: every ray's chord is 1, alpha = 1 - exp(-(k1 + k2))."""
    view = look_at([0.5, 0.5, 3.0], [0.5, 0.5, 0.0], [0, 1, 0])
    projection = orthographic_matrix(0.5, 1.0, 0.1, 10.0)
    a = np.full((4, 4, 4), 2.0)
    k1, k2 = 0.7, 1.9
    image, info = render_mixture_reference([(a, _constant((1, 0, 0), k1)), (a * 3, _constant((0, 0, 1), k2))],
                                           np.eye(4), view, projection, 4, 4)
    alpha = -np.expm1(-(k1 + k2))
    np.testing.assert_allclose(image[..., 3], alpha, rtol=0, atol=1e-14)
    np.testing.assert_allclose(image[..., 0], alpha * k1 / (k1 + k2), atol=1e-14)
    np.testing.assert_allclose(image[..., 2], alpha * k2 / (k1 + k2), atol=1e-14)
    assert info["converged"]


def test_one_channel_mixture_reference_matches_the_exact_reference():
    """With a single smooth channel the mixture reference converges to core.reference's exact integral."""
    from volray.addon.core.reference import render_reference
    from volray.addon.core.transfer_function import TransferFunction

    rng = np.random.default_rng(1)
    a = rng.random((5, 6, 7))
    lut = TransferFunction(domain=(0.0, 1.0), opacity_points=((0, 0), (1, 0.7)), ref_length=0.5).bake(256)
    view = look_at([2.0, -2.5, 1.8], [0.5, 0.5, 0.5], [0, 0, 1])
    projection = orthographic_matrix(0.9, 1.0, 0.1, 10.0)
    mine, info = render_mixture_reference([(a, lut.lookup)], np.eye(4), view, projection, 12, 12, tolerance=1e-6,
                                          max_parts=64)
    exact, _ = render_reference(a, np.eye(4), lut.lookup, view, projection, 12, 12)
    assert np.abs(mine - exact).max() < 1e-5, info


def test_bad_channel_sets_are_refused():
    with pytest.raises(ChannelError, match="one shape: a is 4 x 3 x 2 voxels .x y z., b is 5 x 3 x 2"):
        check_channels([np.zeros((2, 3, 4)), np.zeros((2, 3, 5))], ["a", "b"])
    with pytest.raises(ChannelError, match=f"one object holds at most {MAX_CHANNELS}"):
        check_channels([np.zeros((2, 2, 2))] * (MAX_CHANNELS + 1))
    with pytest.raises(ChannelError, match="not a 3D volume"):
        check_channels([np.zeros((2, 2))])
    with pytest.raises(ChannelError, match="at least one"):
        check_channels([])
