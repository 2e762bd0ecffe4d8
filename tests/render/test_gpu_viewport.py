"""The viewport's GPU-resident frames: composited on the GPU with every read-back made to raise, equal to the
read-back frames of F12; and the mesh pass, whose depth texture ends the rays where opaque meshes are."""

import numpy as np
import pytest
from gpu_harness import run_on_gpu
from test_gpu_closed_form import CHAT, closed_form_box, edge_mask
from viewport_checks import refuse_readbacks, texture_pixels

W, H = 40, 32


@pytest.fixture
def camera(volray):
    from volray.addon.core.camera import look_at, perspective_matrix

    return look_at((2.5, -3.0, 1.8), (0.5, 0.5, 0.5)), perspective_matrix(0.7, 1.25, 0.1, 20.0)


@pytest.fixture
def no_readback(monkeypatch):
    """Every read-back VolRay has raises while the test runs."""
    refuse_readbacks(monkeypatch)


def _boxes():
    near_box = np.diag([0.6, 0.6, 0.6, 1.0])
    near_box[:3, 3] = (0.5, -0.4, 0.2)
    far_box = np.diag([0.8, 0.8, 0.8, 1.0])
    far_box[:3, 3] = (-0.3, 0.9, 0.3)
    return [(near_box, 2.5), (far_box, 1.2)]


def _items(boxes):
    from volray.addon.render import draw_items, textures

    volume = textures.upload_volume(np.full((4, 4, 4), 1.0, np.float32))
    items = []
    for matrix, kappa in boxes:
        lut = textures.upload_lut(np.tile([[*CHAT, kappa]], (8, 1)).astype(np.float32), (0.0, 10.0))
        items.append(draw_items.DrawItem(volume, lut, matrix))
    return items


@pytest.mark.parametrize("count", [1, 2])
def test_gpu_frame_equals_the_read_back_frame_without_reading_back(camera, no_readback, count):
    from volray.addon.render import raycast
    from volray.addon.render.params import MarchSettings

    view, projection = camera
    boxes = _boxes()[:count]
    march = MarchSettings(0.05, early_termination=1.0)

    def job():
        items = _items(boxes)
        gpu_frame = raycast.render_frame_gpu(items, view, projection, W, H, march)
        return texture_pixels(gpu_frame.color, W, H)

    pixels = run_on_gpu(job)
    expected = closed_form_box(view, projection, W, H, boxes[0][0], boxes[0][1])
    if count == 2:
        far = closed_form_box(view, projection, W, H, boxes[1][0], boxes[1][1])
        expected = expected + (1.0 - expected[..., 3:4]) * far
    edge = edge_mask(expected)
    assert (expected[..., 3] > 0.2).sum() > 50
    assert np.abs(pixels - expected).max(axis=-1)[~edge].max() < 2e-5


def test_read_back_is_what_the_no_readback_fixture_refuses(camera, no_readback):
    """The fixture is not a test that cannot fail: the F12 path reads back, and raises under it."""
    from volray.addon.render import raycast
    from volray.addon.render.params import MarchSettings

    view, projection = camera
    with pytest.raises(AssertionError, match="read pixels back"):
        run_on_gpu(lambda: raycast.render_frame(_items(_boxes()[:1]), view, projection, W, H, MarchSettings(0.05)))


def _plane_mesh(y=0.45):
    """A square facing -y (towards the camera) at world y, across the box: two triangles."""
    from volray.addon.render.mesh_pass import MeshDraw

    corners = np.array([(-2, y, -2), (3, y, -2), (3, y, 3), (-2, y, -2), (3, y, 3), (-2, y, 3)], np.float32)
    return MeshDraw(("plane", y), corners, np.tile([(0.0, -1.0, 0.0)], (6, 1)).astype(np.float32), (0.2, 0.6, 0.3))


def test_mesh_depth_texture_ends_the_rays_without_reading_back(camera, no_readback):
    from volray.addon.core.camera import pixel_rays, ray_box_intersect, world_rays_to_texture
    from volray.addon.render import draw_items, mesh_pass, raycast
    from volray.addon.render.params import MarchSettings

    view, projection = camera
    kappa = 3.0

    def job():
        cache = mesh_pass.MeshCache()
        targets = mesh_pass.draw_meshes([_plane_mesh()], view, projection, W, H, cache)
        items = draw_items.with_scene_depth(_items([(np.eye(4), kappa)]), targets.depth)
        frame = raycast.render_frame_gpu(items, view, projection, W, H, MarchSettings(0.05, early_termination=1.0))
        again = mesh_pass.draw_meshes([_plane_mesh()], view, projection, W, H, cache)
        return texture_pixels(frame.color, W, H), dict(cache.created), again.color is targets.color

    pixels, created, same_targets = run_on_gpu(job)
    origins, dirs = pixel_rays(view, projection, W, H)
    t_plane = np.where(dirs[..., 1] > 0, (0.45 - origins[..., 1]) / dirs[..., 1], np.inf)
    t0, t1, hit = ray_box_intersect(*world_rays_to_texture(origins, dirs, np.eye(4)))
    chord = np.where(hit, np.clip(np.minimum(t1, t_plane) - t0, 0.0, None), 0.0)
    alpha = -np.expm1(-kappa * chord)
    expected = np.concatenate([alpha[..., None] * CHAT, alpha[..., None]], axis=-1)
    unclipped = closed_form_box(view, projection, W, H, np.eye(4), kappa)
    assert np.abs(unclipped - expected).max() > 0.2, "the plane must hide part of the volume"
    edge = edge_mask(expected) | edge_mask(unclipped)
    assert np.abs(pixels - expected).max(axis=-1)[~edge].max() < 1e-3  # float32 depth unprojection
    assert created == {"mesh_batches": 1, "mesh_targets": 1} and same_targets  # the second pass built nothing


def test_mesh_colour_and_z_for_the_final_render(camera):
    from volray.addon.render import mesh_pass

    view, projection = camera

    def job():
        targets = mesh_pass.draw_meshes([_plane_mesh()], view, projection, W, H, mesh_pass.MeshCache())
        return mesh_pass.read_meshes(targets)

    rgba, depth = run_on_gpu(job)
    covered = depth < 1.0
    assert covered.mean() > 0.3 and (rgba[..., 3][covered] == 1.0).all() and (rgba[~covered] == 0.0).all()
    # headlight shading: ambient + (1 - ambient) |n . v| of the base colour, v the camera's z axis
    v = np.asarray(view)[2, :3] / np.linalg.norm(np.asarray(view)[2, :3])
    lit = mesh_pass.AMBIENT + (1 - mesh_pass.AMBIENT) * abs(v[1])
    assert np.allclose(rgba[covered][:, :3], np.array([0.2, 0.6, 0.3]) * lit, atol=1e-5)
    # Z: the plane's distance along the camera axis at every covered pixel
    from volray.addon.core.camera import pixel_rays

    origins, dirs = pixel_rays(view, projection, W, H)
    t = (0.45 - origins[..., 1]) / dirs[..., 1]
    points = origins + t[..., None] * dirs
    z_expected = -(points @ np.asarray(view)[2, :3] + np.asarray(view)[2, 3])
    z = mesh_pass.window_depth_to_z(depth, projection)
    assert np.allclose(z[covered], z_expected[covered], rtol=1e-4)
    assert (z[~covered] == 1e10).all()
