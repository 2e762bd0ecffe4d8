"""The composite reference's piecewise integral (addon/core/reference.py) on its own terms: its quadrature
rules, agreement with an independent brute-force integral of the same LUT, honest error estimates, and
working memory that does not grow with the number of rays."""

import tracemalloc

import numpy as np
import pytest

from volray.addon.core import reference
from volray.addon.core.camera import look_at, perspective_matrix, pixel_rays, ray_box_intersect, world_rays_to_texture
from volray.addon.core.reference import render_rays_reference, render_reference, sample_trilinear
from volray.addon.core.transfer_function import Lut, TransferFunction


def _smooth(shape, seed=4, scale=2.0):
    rng = np.random.default_rng(seed)
    freqs = np.meshgrid(*[np.fft.fftfreq(n) for n in shape], indexing="ij")
    k2 = sum(f * f for f in freqs)
    field = np.real(np.fft.ifftn(np.fft.fftn(rng.normal(size=shape)) * np.exp(-k2 * (2 * np.pi * scale) ** 2 / 2)))
    return ((field - field.min()) / (field.max() - field.min())).astype(np.float32)


def _sharp_lut(size=512):
    """A narrow opacity peak and a ramp, many bends: the case the knot cuts are for."""
    tf = TransferFunction(domain=(0.0, 1.0), colormap="magma", ref_length=0.1, ref_unit="world",
                          opacity_points=((0.0, 0.0), (0.45, 0.0), (0.5, 0.9), (0.55, 0.0), (0.7, 0.05), (1.0, 0.4)))
    return tf.bake(size=size)


SCENE = {"array": _smooth((14, 12, 16)), "t2w": np.diag([1.6, 1.2, 1.4, 1.0])}
VIEW = look_at((3.0, -2.2, 2.4), (0.8, 0.6, 0.7), (0.0, 0.0, 1.0)), perspective_matrix(0.8, 1.0, 0.1, 20.0)


def _brute(array, t2w, lut, origin, direction, n):
    """Trapezoid rule on n intervals of the chord for tau and for the emission (second order in 1/n)."""
    o_tex, d_tex = world_rays_to_texture(origin[None], direction[None], t2w)
    t0, t1, hit = ray_box_intersect(o_tex, d_tex)
    if not hit[0]:
        return np.zeros(4)
    h = (t1[0] - t0[0]) / n  # not t[1] - t[0]: that difference of large t loses digits
    t = t0[0] + h * np.arange(n + 1)
    rgb, kappa = lut.lookup(sample_trilinear(array, o_tex[0] + t[:, None] * d_tex[0]))
    tau = np.concatenate([[0.0], np.cumsum(0.5 * h * (kappa[1:] + kappa[:-1]))])
    f = rgb * (kappa * np.exp(-tau))[:, None]
    return np.concatenate([0.5 * h * (f[1:] + f[:-1]).sum(axis=0), [-np.expm1(-tau[-1])]])


def test_gauss_kronrod_rules_and_cumulative_matrix_are_exact_for_their_degrees():
    x, wk, wg = reference._K7_NODES, reference._K7_WEIGHTS, reference._G3_WEIGHTS
    for k in range(11):
        assert x**k @ wk == pytest.approx(1.0 / (k + 1), rel=1e-14), k
    for k in range(6):
        assert x[reference._G3_OF_K7] ** k @ wg == pytest.approx(1.0 / (k + 1), rel=1e-14), k
    for k in range(7):
        np.testing.assert_allclose(reference._K7_CUMULATIVE @ x**k, x ** (k + 1) / (k + 1), rtol=0, atol=1e-15)


def test_table_knots_skip_linear_runs_and_dark_segments():
    table = np.zeros((9, 4), np.float32)
    table[:, 3] = [0, 0, 0, 1, 2, 3, 3, 3, 3]  # dark, then a ramp, then flat
    table[:, 0] = np.linspace(0, 1, 9)  # colour changes everywhere, but is invisible where kappa is 0
    model = reference._Table.of(Lut(table=table, domain=(0.0, 8.0)).lookup)
    # kappa bends at 2 and 5 (dark below 2, exactly linear 2-5 and 5-8), the colour at 8 (constant beyond)
    assert model.knots.tolist() == [2.0, 5.0, 8.0]
    assert reference._Table.of(lambda v: Lut(table=table, domain=(0.0, 8.0)).lookup(v)) is None  # not a lookup


def test_lut_reference_agrees_with_a_brute_force_integral():
    lut = _sharp_lut()
    array, t2w = SCENE["array"].astype(np.float64), SCENE["t2w"]
    origins, dirs = pixel_rays(*VIEW, 6, 6)
    rgba, info = render_rays_reference(array, t2w, lut.lookup, origins, dirs)
    assert info.converged and info.error_estimate <= 1e-7 and info.pieces > 50 * info.rays_hit
    rays = [(2, 2), (3, 1), (1, 4), (4, 3)]
    for row, col in rays:
        coarse = _brute(array, t2w, lut, origins[row, col], dirs[row, col], 1 << 17)
        fine = _brute(array, t2w, lut, origins[row, col], dirs[row, col], 1 << 18)
        extrapolated = (4.0 * fine - coarse) / 3.0
        assert np.abs(fine - coarse).max() < 1e-6, "the brute force must itself be converged"
        np.testing.assert_allclose(rgba[row, col], extrapolated, rtol=0, atol=1e-9)
    assert rgba[..., 3].max() > 0.3


def test_error_estimate_bounds_the_change_under_refinement():
    lut = _sharp_lut()
    origins, dirs = pixel_rays(*VIEW, 5, 5)
    args = (SCENE["array"], SCENE["t2w"], lut.lookup, origins, dirs)
    rgba, info = render_rays_reference(*args, tolerance=1e-7)
    finer, _ = render_rays_reference(*args, initial_substeps=8, max_substeps=8)
    assert info.converged and 0.0 < info.max_change <= info.error_estimate <= 1e-7
    assert np.abs(finer - rgba).max() <= max(info.error_estimate, 1e-13)


def test_a_tight_tolerance_is_met_or_reported():
    lut = _sharp_lut(size=64)  # wide LUT segments: long pieces with a large optical depth
    origins, dirs = pixel_rays(*VIEW, 4, 4)
    args = (SCENE["array"], SCENE["t2w"], lut.lookup, origins, dirs)
    _, loose = render_rays_reference(*args, tolerance=1e-3, max_substeps=1)
    _, tight = render_rays_reference(*args, tolerance=1e-13, max_substeps=1)
    refined, info = render_rays_reference(*args, tolerance=1e-13, max_substeps=64)
    assert loose.converged and not tight.converged and tight.error_estimate > 1e-13
    assert info.substeps > 1 and info.error_estimate < tight.error_estimate


def test_nan_voxels_are_transparent():
    array = SCENE["array"].astype(np.float64).copy()
    array[5:8, 4:7, 6:9] = np.nan
    origins, dirs = pixel_rays(*VIEW, 6, 6)
    rgba, info = render_rays_reference(array, SCENE["t2w"], _sharp_lut().lookup, origins, dirs)
    assert np.isfinite(rgba).all() and info.converged and rgba[..., 3].max() > 0.1


def test_bands_batches_and_budgets_do_not_change_the_image():
    lut = _sharp_lut()
    image, info = render_reference(SCENE["array"], SCENE["t2w"], lut.lookup, *VIEW, 9, 7)
    origins, dirs = pixel_rays(*VIEW, 9, 7)
    small, small_info = render_rays_reference(SCENE["array"], SCENE["t2w"], lut.lookup, origins, dirs,
                                              memory_mb=0.05, chunk_rays=3)
    np.testing.assert_allclose(small, image, rtol=0, atol=1e-14)
    assert (small_info.rays_hit, small_info.pieces) == (info.rays_hit, info.pieces)


def test_working_memory_does_not_grow_with_the_number_of_rays():
    lut = _sharp_lut(size=128)
    array = _smooth((24, 20, 22))
    view = look_at((4.0, -3.0, 3.0), (0.5, 0.5, 0.5), (0.0, 0.0, 1.0)), perspective_matrix(0.5, 1.0, 0.1, 20.0)

    def peak(size):
        origins, dirs = pixel_rays(*view, size, size)
        tracemalloc.start()
        render_rays_reference(array, np.eye(4), lut.lookup, origins, dirs, memory_mb=8)
        _, top = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        return top - size * size * 4 * 8  # less the returned image

    small, large = peak(24), peak(96)  # 16 times the rays
    assert large < 2.0 * small + (4 << 20), (small, large)
