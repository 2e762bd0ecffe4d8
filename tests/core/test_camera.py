"""Camera matrices, pixel rays and the robust slab test (addon/camera.py)."""

import doctest

import numpy as np
import pytest

from volray.addon.core import camera
from volray.addon.core.camera import (
    look_at,
    orthographic_matrix,
    perspective_matrix,
    pixel_rays,
    ray_box_intersect,
    world_rays_to_texture,
)


def test_doctests():
    assert doctest.testmod(camera).failed == 0


def _ndc(m, p):
    v = m @ np.r_[p, 1.0]
    return v[:3] / v[3]


def test_perspective_maps_near_and_far_planes():
    p = perspective_matrix(np.radians(60), 1.5, 0.5, 20.0)
    assert _ndc(p, [0, 0, -0.5])[2] == pytest.approx(-1.0)
    assert _ndc(p, [0, 0, -20.0])[2] == pytest.approx(1.0)
    top = np.tan(np.radians(30)) * 2.0
    np.testing.assert_allclose(_ndc(p, [1.5 * top, top, -2.0])[:2], [1.0, 1.0])


def test_orthographic_maps_box_to_cube():
    o = orthographic_matrix(4.0, 0.5, 1.0, 3.0)
    np.testing.assert_allclose(_ndc(o, [1.0, 2.0, -1.0]), [1, 1, -1])
    np.testing.assert_allclose(_ndc(o, [-1.0, -2.0, -3.0]), [-1, -1, 1])


def test_look_at_puts_target_on_minus_z():
    v = look_at([3.0, -2.0, 1.0], [0.0, 0.0, 0.0], [0, 0, 1])
    eye_target = v @ [0.0, 0.0, 0.0, 1.0]
    np.testing.assert_allclose(eye_target[:2], 0.0, atol=1e-14)
    assert eye_target[2] == pytest.approx(-np.sqrt(14.0))
    np.testing.assert_allclose(v[:3, :3] @ v[:3, :3].T, np.eye(3), atol=1e-14)
    with pytest.raises(ValueError, match="parallel"):
        look_at([0, 0, 5], [0, 0, 0], [0, 0, 1])


def test_pixel_rays_row_zero_is_bottom_and_start_on_near_plane():
    view = look_at([0.0, 0.0, 5.0], [0.0, 0.0, 0.0], [0, 1, 0])
    proj = perspective_matrix(np.radians(50), 2.0, 0.25, 50.0)
    origins, dirs = pixel_rays(view, proj, 8, 4)
    assert origins.shape == dirs.shape == (4, 8, 3)
    assert origins[0, 0, 1] < 0 < origins[-1, 0, 1]  # bottom row has the lowest y
    assert origins[0, 0, 0] < 0 < origins[0, -1, 0]
    np.testing.assert_allclose(origins[..., 2], 5.0 - 0.25, atol=1e-12)  # near plane, eye space z = -near
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=-1), 1.0, atol=1e-14)
    # Perspective rays pass through the eye.
    to_eye = np.array([0.0, 0.0, 5.0]) - origins
    np.testing.assert_allclose(np.cross(to_eye, dirs), 0.0, atol=1e-12)
    # Pixel (col, row) centre at NDC ((col + 0.5) / W * 2 - 1, ...).
    ndc = _ndc(proj @ view, origins[1, 6] + dirs[1, 6])
    np.testing.assert_allclose(ndc[:2], [(6.5 / 8) * 2 - 1, (1.5 / 4) * 2 - 1], atol=1e-12)


def test_orthographic_rays_are_parallel():
    origins, dirs = pixel_rays(look_at([0, 0, 3], [0, 0, 0], [0, 1, 0]), orthographic_matrix(2, 1, 0.5, 9), 4, 4)
    np.testing.assert_allclose(dirs, np.broadcast_to([0, 0, -1.0], dirs.shape), atol=1e-15)
    np.testing.assert_allclose(origins[0, :, 0], [-0.75, -0.25, 0.25, 0.75])


def test_ray_box_random_rays_enter_and_exit_at_the_surface():
    rng = np.random.default_rng(7)
    o = rng.uniform(-2, 3, size=(500, 3))
    d = rng.normal(size=(500, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t0, t1, hit = ray_box_intersect(o, d, [0, 0, 0], [1, 2, 1])
    assert hit.sum() > 20
    for t, inside in ((t0 + 1e-9, True), (t1 - 1e-9, True), (t1 + 1e-9, False)):
        p = o[hit] + t[hit, None] * d[hit]
        assert np.all(np.all((p >= 0) & (p <= [1, 2, 1]), axis=1) == inside)
    # Missed rays: no point of the line for t >= 0 inside the box (checked on a dense sample).
    ts = np.linspace(0, 10, 4001)
    p = o[~hit, None, :] + ts[None, :, None] * d[~hit, None, :]
    assert not np.any(np.all((p > 0) & (p < [1, 2, 1]), axis=-1))


def test_ray_box_rays_along_faces_and_edges_have_no_nan():
    o = np.array(
        [
            [-1.0, 0.0, 0.5],  # in the min face y = 0
            [-1.0, 1.0, 0.5],  # in the max face y = 1
            [-1.0, 0.0, 0.0],  # along the min edge
            [-1.0, 1.0, 1.0],  # along the max edge
            [0.5, -1.0, 0.5],  # axis-parallel, through the middle
            [2.0, 0.5, 0.5],  # axis-parallel, outside the other slabs
            [-1.0, -0.0, 0.5],  # negative zero origin component
        ]
    )
    d = np.array([[1.0, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, -0.0, 0]])
    t0, t1, hit = ray_box_intersect(o, d)
    assert np.all(np.isfinite(t0)) and np.all(np.isfinite(t1))
    assert hit.tolist() == [True, False, True, False, True, False, True]
    np.testing.assert_allclose(t0[hit], [1.0, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(t1[hit], [2.0, 2.0, 2.0, 2.0])
    # A ray just inside the max face hits with the full chord: the face rule is a measure-zero choice.
    t0, t1, hit = ray_box_intersect([[-1.0, 1.0 - 1e-12, 0.5]], [[1.0, 0.0, 0.0]])
    assert hit[0] and t1[0] - t0[0] == pytest.approx(1.0)


def test_plain_reciprocal_gives_nan_on_face_rays():
    # The guard's reason: (box_min - o) / d = 0 * inf = NaN for a ray in a face plane.
    o, d = np.array([-1.0, 0.0, 0.5]), np.array([1.0, 0.0, 0.0])
    with np.errstate(divide="ignore", invalid="ignore"):
        t_a = (0.0 - o) * (1.0 / d)
    assert np.isnan(t_a).any()
    t0, t1, _ = ray_box_intersect(o, d)
    assert np.isfinite(t0) and np.isfinite(t1)


def test_grazing_rays_touching_an_edge_hit_nothing_and_stay_finite():
    o = np.array([[0.5, -1.0, 1.0], [0.3, -0.5, 0.5]])
    d = np.array([[0.0, 1.0, -1.0], [0.0, 1.0, -1.0]]) / np.sqrt(2)
    t0, t1, hit = ray_box_intersect(o, d)
    assert np.all(np.isfinite(t0)) and np.all(np.isfinite(t1))
    assert np.all(t1 - t0 <= 1e-12) and not np.any(hit & (t1 - t0 > 1e-12))


def test_camera_inside_box_enters_at_zero():
    t0, t1, hit = ray_box_intersect([[0.25, 0.5, 0.5]], [[-1.0, 0.0, 0.0]])
    assert hit[0] and t0[0] == 0.0 and t1[0] == pytest.approx(0.25)


def test_world_rays_to_texture_keeps_world_distance():
    c, s = np.cos(0.7), np.sin(0.7)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = rot @ np.diag([2.0, 0.5, 5.0])
    m[:3, 3] = [1.0, -2.0, 0.3]
    o = np.array([[0.3, 0.1, -4.0]])
    d = np.array([[0.2, 0.3, 0.9]])
    d /= np.linalg.norm(d)
    o_tex, d_tex = world_rays_to_texture(o, d, m)
    for t in (0.0, 1.3, 7.0):
        world = m @ np.r_[o_tex[0] + t * d_tex[0], 1.0]
        np.testing.assert_allclose(world[:3], o[0] + t * d[0], atol=1e-13)
    with pytest.raises(ValueError, match="affine"):
        world_rays_to_texture(o, d, np.diag([1.0, 1, 1, 2]))
