"""Segment opacity guards and front-to-back compositing (addon/segment_optics.py)."""

import doctest

import numpy as np
import pytest

from volray.addon.core import segment_optics
from volray.addon.core.segment_optics import (
    composite_front_to_back,
    composite_front_to_back_f32,
    naive_opacity_f32,
    segment_opacity,
    segment_opacity_f32,
)

X = np.logspace(-9, 3, 241)
RATIOS = np.logspace(-3, 3, 37)


def test_doctests():
    assert doctest.testmod(segment_optics).failed == 0


def test_opacity_f32_relative_error_over_all_depths_and_step_ratios():
    x32 = np.float32(X)[:, None] * np.float32(RATIOS)[None, :]  # the shader's kappa * dt product
    exact = segment_opacity(X[:, None] * RATIOS[None, :])
    rel = np.abs(segment_opacity_f32(x32).astype(np.float64) - exact) / exact
    assert rel.max() <= 1e-5


def test_opacity_without_taylor_branch_fails_for_faint_media():
    # The guard's reason: 1 - exp(-x) in float32 cancels; at x = 1e-7 it is off by more than 10%.
    x = np.float32(np.logspace(-9, -4, 11))
    direct = np.float32(1) - np.exp(-x)
    rel = np.abs(direct - segment_opacity(x.astype(np.float64))) / segment_opacity(x.astype(np.float64))
    assert rel.max() > 0.1
    assert np.abs(segment_opacity_f32(x) / segment_opacity(x.astype(np.float64)) - 1).max() < 1e-5


def test_zero_extinction_gives_exactly_zero():
    assert segment_opacity_f32(np.float32(0.0) * np.float32(0.37)) == 0.0
    assert segment_opacity(0.0) == 0.0


def test_infinite_extinction_gives_one_without_nan():
    a32 = segment_opacity_f32(np.float32(np.inf) * np.float32(1e-3))
    a64 = segment_opacity(np.inf)
    assert a32 == 1.0 and a64 == 1.0
    rgba = composite_front_to_back_f32(np.ones((3, 3)) * a32, np.full(3, a32))
    assert np.all(np.isfinite(rgba)) and rgba[3] == 1.0


@pytest.mark.parametrize("alpha_exact", [1e-9, 1e-7, 1e-6])
def test_naive_pow_form_fails_at_small_alpha(alpha_exact):
    # The failure that the extinction form prevents: 1 - alpha rounds in float32.
    x = -np.log1p(-alpha_exact)
    ratio = np.float32(0.5)
    exact = segment_opacity(x * 0.5)
    naive = float(naive_opacity_f32(segment_opacity_f32(x), ratio))
    guarded = float(segment_opacity_f32(np.float32(x) * ratio))
    assert abs(naive - exact) / exact > 1e-2
    assert abs(guarded - exact) / exact < 1e-5


def test_naive_pow_form_is_total_loss_at_1e_9():
    assert naive_opacity_f32(np.float32(1e-9), 2.0) == 0.0


def test_transmittance_accumulate_form_over_4096_tiny_steps():
    tau, n = 1e-4, 4096
    a = np.full(n, segment_opacity_f32(np.float32(tau / n)))
    exact = segment_opacity(tau)
    alpha = composite_front_to_back_f32(np.zeros((n, 3)), a)[3]
    assert abs(alpha - exact) / exact < 1e-3
    # Without the guard (T *= 1 - A in float32) every factor rounds to 1: 100% error.
    t = np.float32(1)
    for a_i in a:
        t = t * (np.float32(1) - a_i)
    assert abs((1 - float(t)) - exact) / exact > 0.5


def test_composite_of_uniform_medium_matches_closed_form():
    n, tau, chat = 200, 3.0, np.array([0.2, 0.5, 0.9])
    a = segment_opacity(np.full(n, tau / n))
    rgba = composite_front_to_back(chat * a[:, None], a)
    expected_a = -np.expm1(-tau)
    np.testing.assert_allclose(rgba, np.r_[chat * expected_a, expected_a], rtol=1e-13)


def test_composite_is_vectorised_over_rays():
    rng = np.random.default_rng(3)
    a = rng.uniform(0, 0.3, size=(2, 5, 7))
    c = rng.uniform(0, 1, size=(2, 5, 7, 3)) * a[..., None]
    rgba = composite_front_to_back(c, a)
    assert rgba.shape == (2, 5, 4)
    np.testing.assert_allclose(rgba[1, 3], composite_front_to_back(c[1, 3], a[1, 3]))
    np.testing.assert_allclose(rgba[..., 3], 1 - np.prod(1 - a, axis=-1), rtol=1e-13)
    f32 = composite_front_to_back_f32(c, a)
    assert f32.dtype == np.float32
    np.testing.assert_allclose(f32, rgba, atol=1e-6)


def test_composite_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match="shape"):
        composite_front_to_back(np.zeros((4, 3)), np.zeros(5))
