"""A crop box kept outside: the reference takes its chord out of every ray, in every mode (numpy oracles on a
ramp), and ``core.clipping.split_interval`` splits intervals as the shader's main() does."""

import numpy as np
import pytest

from volray.addon.core.clipping import Clipping, split_interval
from volray.addon.core.reference import render_rays_reference, render_rays_stepped

N = 10
RAMP = np.broadcast_to(np.arange(N, dtype=np.float64), (4, 4, N)).copy()  # value = voxel index along x


def ramp_value(u):
    """The trilinear (clamp-to-edge) value of RAMP at texture x = u."""
    return np.clip(u * N - 0.5, 0.0, N - 1.0)


def gap_clipping(x0, x1):
    """A box over texture x in [x0, x1] (all of y and z), kept outside; the texture box is the world box here."""
    box = np.diag([x1 - x0, 3.0, 3.0, 1.0])
    box[:3, 3] = (x0, -1.0, -1.0)
    return Clipping(box=tuple(map(tuple, box)), box_outside=True)


def along_x(mode, clipping, **settings):
    """One ray along +x through the middle of the unit box (the world is texture space), from x = -1."""
    classify = lambda v: (np.ones(np.shape(v) + (3,)), np.asarray(v, dtype=np.float64))  # noqa: E731
    rgba, info = render_rays_reference(RAMP, np.eye(4), classify, [[-1.0, 0.5, 0.5]], [[1.0, 0.0, 0.0]],
                                       clipping=clipping, mode=mode, **settings)
    return rgba[0], info


def integral(a, b, n=200001):
    u = np.linspace(a, b, n)
    v = ramp_value(u)
    return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(u)))  # exact but at the two kinks: piecewise linear


def test_split_interval_cases():
    t0, t1 = np.array([0.0, 0.0, 0.0, 2.0, 0.0]), np.array([4.0, 4.0, 4.0, 3.0, 4.0])
    g0, g1 = np.array([1.0, -1.0, 3.0, 0.0, 2.0]), np.array([2.0, 1.0, 9.0, 5.0, 2.0])
    (a0, a1), (b0, b1) = split_interval(t0, t1, g0, g1)
    np.testing.assert_array_equal(a1 - a0, [1.0, -1.0, 3.0, -2.0, 4.0])  # the middle, the start, the end, all, none
    np.testing.assert_array_equal(np.maximum(b1 - b0, 0.0), [2.0, 3.0, 0.0, 0.0, 0.0])


def test_composite_optical_depth_leaves_out_the_box():
    rgba, info = along_x("composite", gap_clipping(0.3, 0.6), tolerance=1e-10)
    tau = integral(0.0, 0.3) + integral(0.6, 1.0)
    assert info.converged and abs(rgba[3] - (1.0 - np.exp(-tau))) < 1e-9


def test_average_is_the_mean_over_both_pieces():
    rgba, info = along_x("average", gap_clipping(0.3, 0.6))
    expected = (integral(0.0, 0.3) + integral(0.6, 1.0)) / 0.7
    assert abs(info.scalar[0] - expected) < 1e-9


@pytest.mark.parametrize("mode, x0, x1, expected", [("mip", 0.7, 2.0, ramp_value(0.7)),
                                                    ("minip", -1.0, 0.4, ramp_value(0.4)),
                                                    ("mip", 0.2, 0.5, N - 1.0)])
def test_extrema_skip_the_box(mode, x0, x1, expected):
    _, info = along_x(mode, gap_clipping(x0, x1))
    assert abs(info.scalar[0] - expected) < 1e-12


def test_iso_surface_inside_the_box_is_found_at_its_exit():
    # The value 5 is reached at x = 0.55, inside the box: behind it the value is above, so the surface is its face.
    _, info = along_x("iso", gap_clipping(0.4, 0.7), isovalue=5.0)
    assert abs(info.scalar[0] - 1.7) < 1e-12  # world t from x = -1


def test_a_ray_wholly_in_the_box_misses():
    rgba, info = along_x("composite", gap_clipping(-0.5, 1.5))
    assert info.rays_hit == 0 and np.all(rgba == 0.0)


def test_stepped_pieces_each_start_their_own_grid():
    """Uniform kappa: exact at any step; the segments are those of each piece from its own start."""
    classify = lambda v: (np.ones(np.shape(v) + (3,)), np.full(np.shape(v), 2.0))  # noqa: E731
    rgba, info = render_rays_stepped(RAMP, np.eye(4), classify, [[-1.0, 0.5, 0.5]], [[1.0, 0.0, 0.0]], dt=0.25,
                                     clipping=gap_clipping(0.3, 0.6))
    assert abs(rgba[0, 3] - (1.0 - np.exp(-2.0 * 0.7))) < 1e-14
    assert info.segments == 2 + 2  # [0, 0.3]: 0.25 + 0.05; [0.6, 1]: 0.25 + 0.15
