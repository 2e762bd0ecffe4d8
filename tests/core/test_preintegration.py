"""Pre-integration over the full LUT (addon/core/preintegration.py) against brute-force quadrature."""

import doctest
import time

import numpy as np
import pytest

from volray.addon.core import preintegration
from volray.addon.core.preintegration import (
    KAPPA_CAP,
    build_preintegration_table,
    preintegrated_lookup,
    quarter_values,
    segment_integral,
)
from volray.addon.core.segment_optics import segment_opacity

N = 64


def _sharp_tf(n=N, peak=50.0):
    v = np.linspace(0.0, 1.0, n)
    kappa = peak * np.exp(-0.5 * ((v - 0.5) / 0.03) ** 2) + 2.0 * v
    rgb = np.stack([v, 1.0 - v, 0.5 + 0.5 * np.sin(20.0 * v)], axis=-1)
    return rgb, kappa


def _tf_at(rgb, kappa, lo, hi, s):
    """The LUT as plain classification reads it: linear between entries, clamped to [lo, hi]."""
    nodes = np.linspace(lo, hi, len(kappa))
    s = np.clip(s, lo, hi)
    return np.stack([np.interp(s, nodes, rgb[:, c]) for c in range(3)], axis=-1), np.interp(s, nodes, kappa)


def _ramp_brute_force(rgb, kappa, lo, hi, s_a, s_b):
    """Means of kappa and Chat kappa over the values from s_a to s_b, summed interval by interval on a grid
    that includes every entry crossed: kappa is linear on each interval (trapezoid: exact) and Chat kappa
    quadratic (Simpson: exact). Independent of the prefix sums."""
    if s_a == s_b:
        c, k = _tf_at(rgb, kappa, lo, hi, np.array([s_a]))
        return c[0], k[0]
    a, b = min(s_a, s_b), max(s_a, s_b)
    nodes = np.linspace(lo, hi, len(kappa))
    s = np.unique(np.concatenate([np.linspace(a, b, 257), nodes[(nodes > a) & (nodes < b)], [lo, hi]]))
    s = s[(s >= a) & (s <= b)]
    c, k = _tf_at(rgb, kappa, lo, hi, s)
    cm, km = _tf_at(rgb, kappa, lo, hi, 0.5 * (s[1:] + s[:-1]))
    h = np.diff(s)
    k_int = (h * 0.5 * (k[1:] + k[:-1])).sum()
    q_int = (h[:, None] / 6.0 * (c[1:] * k[1:, None] + 4.0 * cm * km[:, None] + c[:-1] * k[:-1, None])).sum(axis=0)
    return q_int / k_int, k_int / (b - a)


def test_doctests():
    assert doctest.testmod(preintegration).failed == 0


def test_constant_tf_is_exact_for_every_ramp_and_segment():
    table = build_preintegration_table(np.tile([0.1, 0.2, 0.3], (9, 1)), np.full(9, 7.0), lo=-1.0, hi=3.0)
    s_a = np.array([-5.0, 0.0, 0.01, 0.49, 0.49, 2.0, 3.0, 1.3])
    s_b = np.array([9.0, 0.0, 0.02, 0.51, 0.61, -1.0, 2.999, 1.3])  # far, equal, same cell, adjacent, reversed
    rgb, kappa = preintegrated_lookup(table, s_a, s_b)
    np.testing.assert_allclose(kappa, 7.0, rtol=1e-14)
    np.testing.assert_allclose(rgb, np.broadcast_to([0.1, 0.2, 0.3], rgb.shape), rtol=1e-13)
    rgb, tau = segment_integral(table, s_a, 0.5 * (s_a + s_b) + 0.3, s_b, np.full(s_a.shape, 0.3))
    np.testing.assert_allclose(tau, 2.1, rtol=1e-14)
    np.testing.assert_allclose(rgb, np.broadcast_to([0.1, 0.2, 0.3], rgb.shape), rtol=1e-12)


@pytest.mark.parametrize("lo, hi", [(0.0, 1.0), (-100.0, 1100.0)])
def test_ramp_means_match_brute_force_quadrature(lo, hi):
    rgb, kappa = _sharp_tf()
    table = build_preintegration_table(rgb, kappa, lo=lo, hi=hi)
    h = (hi - lo) / (N - 1)
    rng = np.random.default_rng(5)
    pairs = [(lo, hi), (hi, lo), (lo + 31.2 * h, lo + 31.7 * h), (lo + 31.9 * h, lo + 32.1 * h),
             (lo + 32.1 * h, lo + 31.9 * h), (lo + 28.5 * h, lo + 36.25 * h), (lo - h, lo + 3.5 * h),
             (hi + 5 * h, lo + 40.5 * h), (lo + 10 * h, lo + 12 * h)]
    pairs += [tuple(lo + (hi - lo) * rng.uniform(-0.05, 1.05, 2)) for _ in range(8)]
    for s_a, s_b in pairs:
        want_rgb, want_kappa = _ramp_brute_force(rgb, kappa, lo, hi, s_a, s_b)
        got_rgb, got_kappa = preintegrated_lookup(table, s_a, s_b)
        assert got_kappa == pytest.approx(want_kappa, rel=1e-10), (s_a, s_b)
        np.testing.assert_allclose(got_rgb, want_rgb, rtol=1e-8, atol=1e-12)


def test_ramp_parts_outside_the_lut_weigh_in_with_the_end_entries():
    # The lookup clamps, so a ramp from air far below the window into it spends most of its length at entry 0.
    rgb, kappa = _sharp_tf()
    table = build_preintegration_table(rgb, kappa, lo=-100.0, hi=1100.0)
    for s_a, s_b in ((-1000.0, 40.0), (5000.0, 200.0), (-1e6, 1e6)):
        want_rgb, want_kappa = _ramp_brute_force(rgb, kappa, -100.0, 1100.0, s_a, s_b)
        got_rgb, got_kappa = preintegrated_lookup(table, s_a, s_b)
        assert got_kappa == pytest.approx(want_kappa, rel=1e-10), (s_a, s_b)
        np.testing.assert_allclose(got_rgb, want_rgb, rtol=1e-8, atol=1e-12)
    # A zero-width window is a step between the end entries: the ramp's shares on either side.
    step = build_preintegration_table(np.eye(3)[[0, 1, 2]], np.array([1.0, 5.0, 3.0]), lo=0.5, hi=0.5 + 1e-12)
    rgb, got = preintegrated_lookup(step, 0.0, 2.0)
    assert got == pytest.approx(0.25 * 1.0 + 0.75 * 3.0, rel=1e-9)
    np.testing.assert_allclose(rgb, [0.25 / 2.5, 0.0, 2.25 / 2.5], atol=1e-9)


def test_the_table_integrates_the_luts_float32_values_at_full_resolution():
    # 16384 entries, the largest LUT: the table holds every one of them (no resampling, no floor).
    n = 16384
    v = np.linspace(0.0, 1.0, n)
    kappa = (5.0 + 4.0 * np.sin(np.pi * v * 3000.0)).astype(np.float32)  # a period every ~5 entries
    rgb = np.stack([v, v, v], axis=-1).astype(np.float32)
    table = build_preintegration_table(rgb, kappa)
    assert table.size == n
    np.testing.assert_array_equal(table.kappa, kappa.astype(np.float64))
    i = 1234
    s_a, s_b = v[i] + 0.25 / (n - 1), v[i + 1] + 0.5 / (n - 1)
    _, got = preintegrated_lookup(table, s_a, s_b)
    k0, k1, k2 = kappa[i:i + 3].astype(np.float64)
    exact = (0.75 * (k0 + 0.625 * (k1 - k0)) + 0.5 * (k1 + 0.25 * (k2 - k1))) / 1.25
    assert got == pytest.approx(exact, rel=1e-12)


def test_texture_rows_keep_prefix_differences_of_faint_ramps_beside_dense_ones():
    # Dense entries below, faint ones above: the prefix sums are large where the faint ramp lies. Rounded to
    # float32 alone, their difference would be noise; the remainder row restores it (the shader's far case).
    n = 4096
    kappa = np.where(np.arange(n) < n // 2, 1e4, 1e-3)
    rgb = np.tile([0.2, 0.5, 0.9], (n, 1))
    table = build_preintegration_table(rgb, kappa)
    rows = table.as_rgba32()
    assert rows.shape == (3, n, 4) and rows.dtype == np.float32
    np.testing.assert_allclose(rows[2], np.concatenate([rgb, kappa[:, None]], axis=1).astype(np.float32))
    i_a, i_b = 3000, 3007  # a ramp over 7 faint cells
    hi, lo = rows[0].astype(np.float32), rows[1].astype(np.float32)
    with np.errstate(over="ignore"):
        diff = (hi[i_b] - hi[i_a]) + (lo[i_b] - lo[i_a])  # float32, as the GPU computes it
    np.testing.assert_allclose(diff[3] / 7.0, 1e-3, rtol=1e-5)
    np.testing.assert_allclose(diff[:3] / diff[3], [0.2, 0.5, 0.9], rtol=1e-5)
    assert abs((hi[i_b, 3] - hi[i_a, 3]) / 7.0 - 1e-3) > 1e-4  # without the remainder row: off by > 10 %


def test_quarter_values_follow_the_quadratic_and_stay_in_the_samples_range():
    f, m, b = np.array([0.0, 1.0, 0.2, 0.3]), np.array([0.5, 0.25, 0.9, 0.3]), np.array([1.0, 0.0, 1.0, 0.3])
    q = np.stack(quarter_values(f, m, b))
    np.testing.assert_allclose(q[:, 0], [0.0, 0.25, 0.5, 0.75, 1.0])  # linear data: exact
    np.testing.assert_allclose(q[:, 1], [1.0, 0.5625, 0.25, 0.0625, 0.0])  # (1 - u)^2: exact
    assert np.all(q >= np.minimum(np.minimum(f, m), b)) and np.all(q <= np.maximum(np.maximum(f, m), b))
    assert q[3, 2] == 1.0  # overshoot of 0.2 -> 0.9 -> 1.0 clamped
    np.testing.assert_array_equal(q[:, 3], 0.3)


def _path_brute_force(rgb, kappa, values, length, m=4096):
    """Emission-absorption along the piecewise-linear value path through ``values`` (equal pieces), with the
    attenuation inside each piece: fine midpoint quadrature."""
    pieces = len(values) - 1
    u = (np.arange(m * pieces) + 0.5) / m
    s = np.interp(u, np.arange(pieces + 1), values)
    c, k = _tf_at(rgb, kappa, 0.0, 1.0, s)
    dt = length / (m * pieces)
    tau = np.cumsum(k * dt)
    colour = (c * (k * dt * np.exp(-(tau - 0.5 * k * dt)))[:, None]).sum(axis=0)
    return colour, tau[-1]


def test_segment_optical_depth_is_exact_and_emission_error_third_order():
    rgb, kappa = _sharp_tf()
    table = build_preintegration_table(rgb, kappa)
    errors = []
    for length in (0.02, 0.01, 0.005):  # the field s(t) = 0.49 + t + 3 t^2 in the peak: the quadratic is exact
        f, m, b = (0.49 + t + 3.0 * t * t for t in (0.0, 0.5 * length, length))
        got_rgb, got_tau = segment_integral(table, f, m, b, length)
        path = np.stack(quarter_values(f, m, b))
        want_tau = length / 4 * sum(preintegrated_lookup(table, path[j], path[j + 1])[1] for j in range(4))
        assert got_tau == pytest.approx(want_tau, rel=1e-14)
        colour, tau = _path_brute_force(rgb, kappa, path, length)
        assert got_tau == pytest.approx(tau, rel=1e-6)
        errors.append(np.abs(got_rgb * segment_opacity(got_tau) - colour).max())
    # Leaving out the attenuation inside a quarter: error ~ length^3 per segment.
    assert errors[0] / errors[1] > 5.5 and errors[1] / errors[2] > 5.5, errors


def test_segment_composites_its_quarters_front_to_back():
    # Red in front, dense blue behind: the front colour dominates, as in the exact integral.
    rgb = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    kappa = np.array([1.0, 30.0])
    table = build_preintegration_table(rgb, kappa)
    forward, tau_f = segment_integral(table, 0.0, 0.5, 1.0, 1.0)
    backward, tau_b = segment_integral(table, 1.0, 0.5, 0.0, 1.0)
    assert tau_f == pytest.approx(tau_b, rel=1e-14) == pytest.approx(15.5, rel=1e-14)
    colour, _ = _path_brute_force(rgb, kappa, np.linspace(0.0, 1.0, 5), 1.0, m=1 << 16)
    np.testing.assert_allclose(forward * segment_opacity(tau_f), colour, atol=0.05)  # tau 3.9 per quarter
    assert forward[0] > backward[0] and backward[2] > forward[2]


def test_empty_faint_and_opaque_media_stay_finite():
    v = np.linspace(0.0, 1.0, N)
    rgb = np.stack([v, v, v], axis=-1)
    empty = build_preintegration_table(rgb, np.zeros(N))
    c, tau = segment_integral(empty, np.array([0.1, 0.7]), np.array([0.2, 0.6]), np.array([0.3, 0.2]), 0.5)
    assert np.all(tau == 0.0) and np.all(np.isfinite(c))
    faint = build_preintegration_table(rgb, np.full(N, 1e-30))
    c, tau = segment_integral(faint, 0.0, 0.5, 1.0, 2.0)
    assert tau == pytest.approx(2e-30, rel=1e-12)
    np.testing.assert_allclose(c, 0.5, rtol=1e-6)  # C / A of a faint linear ramp: the mean colour
    huge = np.full(N, 3e38)  # the largest float32 extinction a LUT may hold
    opaque = build_preintegration_table(rgb, huge)
    assert np.all(opaque.kappa == KAPPA_CAP) and np.all(np.isfinite(opaque.as_rgba32()))
    c, tau = segment_integral(opaque, 0.2, 0.4, 0.9, 1e-6)
    assert np.isfinite(tau) and segment_opacity(tau) == 1.0 and np.all(np.isfinite(c))


def test_builds_in_well_under_20_ms_at_the_largest_lut():
    rgb, kappa = _sharp_tf(n=16384)
    times = []
    for _ in range(7):
        start = time.perf_counter()
        build_preintegration_table(rgb.astype(np.float32), kappa.astype(np.float32), lo=-1.0, hi=1.0).as_rgba32()
        times.append(time.perf_counter() - start)
    assert np.median(times) < 0.02, times


def test_validation():
    rgb, kappa = _sharp_tf(n=16)
    with pytest.raises(ValueError, match="non-negative"):
        build_preintegration_table(rgb, -kappa)
    with pytest.raises(ValueError, match="N >= 2"):
        build_preintegration_table(rgb[:1], kappa[:1])
    with pytest.raises(ValueError, match="lo < hi"):
        build_preintegration_table(rgb, kappa, lo=1.0, hi=1.0)
    with pytest.raises(ValueError, match="finite"):
        build_preintegration_table(rgb, np.where(kappa > 1, np.inf, kappa))


def test_sampled_quarters_follow_a_kinked_field_that_the_quadratic_misses():
    """A field with a kink inside the segment (trilinear reconstruction kinks at every plane of voxel centres):
    sampled at its quarter points, the optical depth is exact where the kink sits on one, and over kinks anywhere
    less than 0.6x the quadratic's error on average; fed the quadratic's own values, the sampled rule is
    ``segment_integral``."""
    from volray.addon.core.preintegration import quarter_positions, segment_integral_sampled

    table = build_preintegration_table(np.tile([[0.2, 0.5, 0.9]], (257, 1)), np.linspace(0.0, 3.0, 257))
    errors = {"sampled": [], "quadratic": []}
    for kink in np.linspace(0.05, 0.95, 19):
        def field(x, kink=kink):
            return np.where(x < kink, x / kink, 1.0 - 0.8 * (x - kink) / (1.0 - kink))

        exact = 3.0 * (0.5 * kink + 0.6 * (1.0 - kink)) * 0.5  # kappa = 3 v (its mean: two trapezoids), length 0.5
        sampled = segment_integral_sampled(table, [field(t) for t in quarter_positions(0.0, 1.0)], 0.5)[1]
        quadratic = segment_integral(table, field(0.0), field(0.5), field(1.0), 0.5)[1]
        errors["sampled"].append(abs(sampled - exact))
        errors["quadratic"].append(abs(quadratic - exact))
        if min(abs(kink - q) for q in (0.25, 0.5, 0.75)) < 1e-9:  # a kink on a quarter point: exact
            assert abs(sampled - exact) < 1e-8 < abs(quadratic - exact)
    assert np.mean(errors["sampled"]) < 0.6 * np.mean(errors["quadratic"])
    rng = np.random.default_rng(5)
    front, middle, back = rng.uniform(0, 1, (3, 50))
    rgb_a, tau_a = segment_integral(table, front, middle, back, 0.3)
    rgb_b, tau_b = segment_integral_sampled(table, quarter_values(front, middle, back), 0.3)
    assert np.array_equal(tau_a, tau_b) and np.array_equal(rgb_a, rgb_b)
    with pytest.raises(ValueError, match="5 values"):
        segment_integral_sampled(table, [front, back], 0.3)
