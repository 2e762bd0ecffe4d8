"""Pre-integration table against closed forms and brute-force quadrature (addon/preintegration.py)."""

import doctest

import numpy as np
import pytest

from volray.addon.core import preintegration
from volray.addon.core.preintegration import build_preintegration_table, preintegrated_lookup

N = 64
NODES = np.linspace(0.0, 1.0, N)


def _sharp_tf(n=N, peak=50.0):
    v = np.linspace(0.0, 1.0, n)
    kappa = peak * np.exp(-0.5 * ((v - 0.5) / 0.03) ** 2) + 2.0 * v
    rgb = np.stack([v, 1.0 - v, 0.5 + 0.5 * np.sin(20.0 * v)], axis=-1)
    return rgb, kappa


def _brute_force(rgb, kappa, f, b, dt):
    """Segment integral by trapezoid on a grid aligned with the TF kinks, Richardson-extrapolated,
    refined until the extrapolated result changes by < 1e-13: an independent method."""
    n = len(kappa)
    v = np.linspace(0.0, 1.0, n)
    d = max(abs(b - f), 1)

    def trapezoid(per_cell):
        s = v[f] + (v[b] - v[f]) * np.linspace(0.0, 1.0, d * per_cell + 1)
        k = np.interp(s, v, kappa)
        c = np.stack([np.interp(s, v, rgb[:, i]) for i in range(3)], axis=-1)
        h = dt / (d * per_cell)
        depth = np.concatenate([[0.0], np.cumsum(0.5 * h * (k[1:] + k[:-1]))])
        g = c * (k * np.exp(-depth))[:, None]
        return (0.5 * h * (g[1:] + g[:-1])).sum(axis=0), depth[-1]

    per_cell, previous = 64, None
    while True:
        (c1, t1), (c2, t2) = trapezoid(per_cell), trapezoid(2 * per_cell)
        result = (c2 + (c2 - c1) / 3.0, t2 + (t2 - t1) / 3.0)
        if previous is not None and np.abs(result[0] - previous[0]).max() < 1e-13:
            return result
        previous, per_cell = result, 2 * per_cell


def test_doctests():
    assert doctest.testmod(preintegration).failed == 0


def test_diagonal_is_the_exact_closed_form():
    rgb, kappa = _sharp_tf()
    table = build_preintegration_table(rgb, kappa, dt=0.05)
    i = np.arange(N)
    assert np.array_equal(table.tau[i, i], kappa * 0.05)
    np.testing.assert_allclose(table.rgb[i, i], rgb, rtol=1e-14, atol=1e-15)


def test_constant_tf_is_uniform_medium_everywhere():
    table = build_preintegration_table(np.tile([0.1, 0.2, 0.3], (8, 1)), np.full(8, 7.0), dt=0.3)
    np.testing.assert_allclose(table.tau, 2.1, rtol=1e-14)
    np.testing.assert_allclose(table.rgb, np.broadcast_to([0.1, 0.2, 0.3], (8, 8, 3)), rtol=1e-12)


@pytest.mark.parametrize("dt", [0.02, 0.5])
def test_table_matches_brute_force_quadrature(dt):
    rgb, kappa = _sharp_tf()
    table = build_preintegration_table(rgb, kappa, dt=dt)
    rng = np.random.default_rng(5)
    pairs = [(0, N - 1), (N - 1, 0), (31, 32), (32, 31), (28, 36), (36, 28), (3, 4)]
    pairs += [tuple(int(x) for x in rng.integers(0, N, 2)) for _ in range(6)]
    for f, b in pairs:
        colour, tau = _brute_force(rgb, kappa, f, b, dt)
        assert table.tau[b, f] == pytest.approx(tau, rel=1e-12)
        c_table = table.rgb[b, f] * -np.expm1(-table.tau[b, f])
        np.testing.assert_allclose(c_table, colour, rtol=1e-9, atol=1e-14 * np.abs(colour).max())


def test_self_attenuation_is_included():
    # Red emitter in front, strongly absorbing blue emitter behind: without the attenuation inside the
    # segment the blue share would be larger than the front-weighted exact result.
    rgb = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    table = build_preintegration_table(rgb, np.array([1.0, 30.0]), dt=1.0)
    colour, tau = _brute_force(rgb, np.array([1.0, 30.0]), 0, 1, 1.0)
    np.testing.assert_allclose(table.rgb[1, 0] * -np.expm1(-tau), colour, rtol=1e-9)
    assert table.rgb[1, 0, 0] > table.rgb[0, 1, 0]  # red in front (column 0) shows more: row = back
    # Ignoring the attenuation, red's share would be integral (1 - s) kappa(s) ds / integral kappa ds.
    unattenuated_red = (1.0 + 14.0 - 29.0 / 3.0) / 15.5
    assert abs(table.rgb[1, 0, 0] - unattenuated_red) > 0.05


def test_orientation_rows_are_back_values():
    rgb = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    table = build_preintegration_table(rgb, np.array([5.0, 5.0]), dt=1.0)
    # front = red (column 0), back = blue (row 1): the nearer colour dominates.
    assert table.rgb[1, 0, 0] > table.rgb[1, 0, 2]
    assert table.rgb[0, 1, 2] > table.rgb[0, 1, 0]
    rgba = table.as_rgba32()
    assert rgba.shape == (2, 2, 4) and rgba.dtype == np.float32
    assert rgba[1, 0, 3] == np.float32(table.tau[1, 0])


def test_faint_and_empty_media():
    rgb = np.stack([NODES, NODES, NODES], axis=-1)
    faint = build_preintegration_table(rgb, np.full(N, 1e-12), dt=0.1)
    np.testing.assert_allclose(faint.tau, 1e-13, rtol=1e-12)
    assert np.all(np.isfinite(faint.rgb))
    # C / A for a faint linear ramp is the mean colour along the segment.
    np.testing.assert_allclose(faint.rgb[N - 1, 0], 0.5, rtol=1e-6)
    empty = build_preintegration_table(rgb, np.zeros(N), dt=0.1)
    assert np.all(empty.tau == 0.0)
    np.testing.assert_array_equal(empty.rgb, np.broadcast_to(rgb[None, :, :], (N, N, 3)))  # Chat(s_f)


def test_opaque_segments_stay_finite_and_accurate():
    rgb, kappa = _sharp_tf(n=16, peak=400.0)
    table = build_preintegration_table(rgb, kappa, dt=0.5)
    assert np.all(np.isfinite(table.rgb)) and np.all(np.isfinite(table.tau))
    colour, tau = _brute_force(rgb, kappa, 4, 11, 0.5)
    np.testing.assert_allclose(table.rgb[11, 4] * -np.expm1(-tau), colour, rtol=1e-8)


def test_lookup_at_nodes_and_between():
    rgb, kappa = _sharp_tf(n=8)
    table = build_preintegration_table(rgb, kappa, dt=0.1, lo=-1.0, hi=3.0)
    values = np.linspace(-1.0, 3.0, 8)
    got_rgb, got_tau = preintegrated_lookup(table, values[[2, 5]], values[[6, 1]])
    np.testing.assert_allclose(got_tau, table.tau[[6, 1], [2, 5]], rtol=1e-14)
    np.testing.assert_allclose(got_rgb, table.rgb[[6, 1], [2, 5]], rtol=1e-14)
    # Bilinear between texel centres, clamped outside [lo, hi].
    s_f, s_b = values[2] + 0.25 * (values[3] - values[2]), values[6] + 0.5 * (values[7] - values[6])
    _, tau = preintegrated_lookup(table, s_f, s_b)
    top = 0.75 * table.tau[6, 2] + 0.25 * table.tau[6, 3]
    bottom = 0.75 * table.tau[7, 2] + 0.25 * table.tau[7, 3]
    assert tau == pytest.approx(0.5 * top + 0.5 * bottom, rel=1e-14)
    _, tau = preintegrated_lookup(table, [-5.0, 9.0], [7.0, -2.0])
    np.testing.assert_array_equal(tau, [table.tau[7, 0], table.tau[0, 7]])


def test_resampled_size_and_validation():
    rgb, kappa = _sharp_tf(n=16)
    table = build_preintegration_table(rgb, kappa, dt=0.1, size=31)
    assert table.size == 31 and table.rgb.shape == (31, 31, 3)
    np.testing.assert_allclose(table.tau[np.arange(0, 31, 2), np.arange(0, 31, 2)], kappa * 0.1, rtol=1e-14)
    with pytest.raises(ValueError, match="dt"):
        build_preintegration_table(rgb, kappa, dt=0.0)
    with pytest.raises(ValueError, match="non-negative"):
        build_preintegration_table(rgb, -kappa, dt=0.1)
    with pytest.raises(ValueError, match="N >= 2"):
        build_preintegration_table(rgb[:1], kappa[:1], dt=0.1)
