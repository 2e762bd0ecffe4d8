"""Empty-space skipping tables: the macro grid bounds every reconstructed value, occupancy is exact."""

import doctest

import numpy as np
import pytest

from volray.addon.core import skipping
from volray.addon.core.reference import sample_trilinear
from volray.addon.core.skipping import build_macro_grid, occupancy, occupied_bounds


def test_doctests():
    assert doctest.testmod(skipping).failed == 0


@pytest.mark.parametrize("cell", [1, 3, 4, 8])
def test_macro_grid_bounds_every_trilinear_value_in_the_cell(cell):
    rng = np.random.default_rng(1)
    array = rng.random((9, 7, 11)).astype(np.float32)
    grid = build_macro_grid(array, cell)
    nz, ny, nx = array.shape
    n = np.array([nx, ny, nz], dtype=np.float64)
    points = rng.random((20000, 3))  # texture coordinates anywhere in the box
    values = sample_trilinear(array.astype(np.float64), points)
    idx = np.minimum(np.floor(points * n / cell).astype(int), np.array(grid.shape_xyz) - 1)
    lo = grid.minimum[idx[:, 2], idx[:, 1], idx[:, 0]]
    hi = grid.maximum[idx[:, 2], idx[:, 1], idx[:, 0]]
    assert np.all(values >= lo - 1e-6) and np.all(values <= hi + 1e-6)


def test_macro_grid_without_widening_would_miss_values():
    """The one-voxel footprint matters: a spike next to a cell boundary leaks into the cell."""
    array = np.zeros((1, 1, 16), np.float32)
    array[0, 0, 8] = 1.0  # first voxel of cell 1 (cell = 8)
    grid = build_macro_grid(array, 8)
    assert grid.maximum[0, 0, 0] == 1.0  # cell 0 reaches voxel 8 through interpolation


def test_occupancy_matches_brute_force_lut_scan():
    rng = np.random.default_rng(2)
    kappa = np.where(rng.random(64) < 0.3, rng.random(64), 0.0)
    domain = (-3.0, 5.0)
    mins = rng.uniform(-5, 6, size=(4, 5, 6)).astype(np.float32)
    maxs = (mins + rng.uniform(0, 3, size=mins.shape)).astype(np.float32)
    grid = skipping.MacroGrid(mins, maxs, 8)
    got = occupancy(grid, kappa, domain)
    positions = np.linspace(domain[0], domain[1], kappa.size)
    for index in np.ndindex(mins.shape):
        v = np.linspace(mins[index], maxs[index], 4001)
        visible = np.interp(v, positions, kappa).max() > 0
        # the query is conservative only at exact entry boundaries; the brute-force scan is dense
        assert got[index] >= visible, index
        if not got[index]:
            assert not visible


def test_empty_occupancy_gives_empty_bounds():
    lo, hi = occupied_bounds(np.zeros((2, 2, 2), np.uint8), 8, (16, 16, 16))
    assert all(a > b for a, b in zip(lo, hi))


@pytest.mark.parametrize("cap", [1, 3, 16])
def test_empty_distance_is_the_capped_chebyshev_distance_to_a_visible_cell(cap):
    """Brute force: the shader passes the cube of 2k - 1 cells around a cell at distance k, so k must never exceed
    the true distance (capped is safe, larger would skip visible cells)."""
    rng = np.random.default_rng(cap)
    for _ in range(12):
        shape = tuple(int(s) for s in rng.integers(1, 10, size=3))
        occ = (rng.random(shape) < rng.random() * 0.08).astype(np.uint8)
        got = skipping.empty_distance(occ, cap)
        visible = np.argwhere(occ)
        cells = np.argwhere(np.ones(shape, bool))
        if len(visible) == 0:
            expected = np.full(len(cells), cap)
        else:
            expected = np.minimum(np.abs(cells[:, None, :] - visible[None]).max(axis=2).min(axis=1), cap)
        assert got.dtype == np.uint8 and got.shape == occ.shape
        assert got.ravel().tolist() == expected.tolist(), (shape, cap)
