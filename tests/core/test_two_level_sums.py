"""The shader's two-level compositing sums (gpu_shaders/composite_lib.glsl), emulated in float32.

Faint media over many segments: one plain float32 sum drifts (relative error 1e-4 .. 1e-3 at 65,000
segments); a block of at most COMPOSITE_BLOCK segments folded into the total keeps every channel within
1e-5 of the float64 sum (tests/render/test_gpu_compositing.py checks the shader itself).
"""

import re
from pathlib import Path

import numpy as np
import pytest

from volray.addon.core.segment_optics import (
    COMPOSITE_BLOCK,
    composite_front_to_back,
    composite_front_to_back_f32,
    segment_opacity_f32,
)

CHAT = np.array([0.9, 0.5, 0.2], dtype=np.float32)


def _uniform_slab(n, tau):
    a = np.full(n, segment_opacity_f32(np.float32(tau / n)))
    return np.broadcast_to(CHAT * a[0], (n, 3)), a


def _relative_error(rgba, tau):
    alpha = -np.expm1(-tau)
    return float(np.abs(rgba / np.r_[CHAT.astype(np.float64) * alpha, alpha] - 1.0).max())


@pytest.mark.parametrize("n", [6400, 65000])
@pytest.mark.parametrize("tau", [1e-3, 1e-2, 1.0])
def test_uniform_faint_slab_within_1e_5_of_the_closed_form(n, tau):
    colors, a = _uniform_slab(n, tau)
    assert _relative_error(composite_front_to_back_f32(colors, a), tau) < 1e-5


def test_one_plain_sum_drifts_where_two_levels_do_not():
    colors, a = _uniform_slab(65000, 1e-3)
    plain = _relative_error(composite_front_to_back_f32(colors, a, block=None), 1e-3)
    blocked = _relative_error(composite_front_to_back_f32(colors, a), 1e-3)
    assert plain > 1e-4 and blocked < 1e-6, (plain, blocked)


def test_random_faint_media_within_1e_5_of_float64():
    rng = np.random.default_rng(5)
    rays, n = 24, 65000
    a = (10.0 ** rng.uniform(-9, -4, (rays, n))).astype(np.float32)
    a[: rays // 2] = np.repeat(10.0 ** rng.uniform(-8, -5, (rays // 2, 1)), n, axis=1)  # constant per ray
    c = (rng.uniform(0.05, 1.0, (rays, n, 3)) * a[..., None]).astype(np.float32)
    exact = composite_front_to_back(c.astype(np.float64), a.astype(np.float64))
    assert np.abs(composite_front_to_back_f32(c, a) / exact - 1.0).max() < 1e-5


def test_block_of_two_level_sums_matches_the_shader():
    source = (Path(__file__).resolve().parents[2] / "gpu_shaders" / "composite_lib.glsl").read_text()
    match = re.search(r"#define COMPOSITE_BLOCK (\d+)", source)
    assert match and int(match.group(1)) == COMPOSITE_BLOCK
    assert COMPOSITE_BLOCK & (COMPOSITE_BLOCK - 1) == 0, "the shader folds on (steps & (block - 1)) == 0"


def test_fewer_segments_than_a_block_are_the_plain_sum():
    rng = np.random.default_rng(1)
    a = rng.uniform(0, 0.3, (5, COMPOSITE_BLOCK - 1)).astype(np.float32)
    c = (rng.uniform(0, 1, a.shape + (3,)) * a[..., None]).astype(np.float32)
    np.testing.assert_array_equal(composite_front_to_back_f32(c, a), composite_front_to_back_f32(c, a, block=None))
