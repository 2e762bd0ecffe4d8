"""Image error metrics (addon/metrics.py)."""

import doctest

import numpy as np
import pytest

from volray.addon.core import metrics
from volray.addon.core.metrics import DISPLAY_QUANTUM, image_error


def test_doctests():
    assert doctest.testmod(metrics).failed == 0


def test_known_values():
    ref = np.zeros((2, 2, 4))
    test = ref.copy()
    test[0, 0, 1] = 0.2
    test[1, 1, 3] = -0.1
    e = image_error(test, ref)
    assert e["max_abs"] == pytest.approx(0.2)
    assert e["rmse"] == pytest.approx(np.sqrt((0.04 + 0.01) / 16))
    assert e["psnr"] == pytest.approx(-20 * np.log10(np.sqrt(0.05 / 16)))
    assert e["share_over"] == 0.5
    assert e["nonfinite"] == 0


def test_identical_images():
    img = np.random.default_rng(0).uniform(size=(3, 4, 4))
    e = image_error(img.astype(np.float32), img.astype(np.float32))
    assert e["max_abs"] == 0.0 and e["rmse"] == 0.0 and e["psnr"] == np.inf and e["share_over"] == 0.0


def test_share_over_uses_half_display_step():
    ref = np.zeros((1, 2, 4))
    test = ref.copy()
    test[0, 0, 0] = 0.9 * DISPLAY_QUANTUM
    test[0, 1, 2] = 1.1 * DISPLAY_QUANTUM
    assert image_error(test, ref)["share_over"] == 0.5


def test_nan_is_reported_and_never_passes():
    ref = np.zeros((2, 2, 4))
    test = ref.copy()
    test[0, 1, 2] = np.nan
    test[1, 0, 0] = np.inf
    e = image_error(test, ref)
    assert e["nonfinite"] == 2
    assert e["max_abs"] == np.inf and e["rmse"] == np.inf and e["psnr"] == -np.inf
    assert e["share_over"] == 0.5
    assert not e["max_abs"] < 1.0  # any threshold test fails


def test_shape_mismatch_and_bad_reference_raise():
    with pytest.raises(ValueError, match="shape"):
        image_error(np.zeros((2, 2, 4)), np.zeros((2, 3, 4)))
    with pytest.raises(ValueError, match="reference"):
        image_error(np.zeros((1, 1, 4)), np.full((1, 1, 4), np.nan))
