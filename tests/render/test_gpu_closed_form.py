"""The GLSL ray caster against the closed form of a uniform box, per pixel.

For constant colour ``Chat`` and extinction ``kappa`` the exact pixel is
``Chat * (1 - exp(-kappa * chord))`` (premultiplied) with alpha ``1 - exp(-kappa * chord)``;
the segments tile the chord exactly at any step, so only float32 rounding remains.
Tolerance: 2e-5 absolute inside, 2e-3 within a pixel of the silhouette (float32 box
intersection near grazing rays); stated per test.
"""

import numpy as np
import pytest
from gpu_harness import run_on_gpu

CHAT = np.array([0.8, 0.4, 0.2])


def closed_form_box(view, projection, width, height, texture_to_world, kappa):
    from volray.addon.core.camera import pixel_rays, ray_box_intersect, world_rays_to_texture

    origins, dirs = pixel_rays(view, projection, width, height)
    o_tex, d_tex = world_rays_to_texture(origins, dirs, texture_to_world)
    t0, t1, hit = ray_box_intersect(o_tex, d_tex)
    alpha = np.where(hit, -np.expm1(-kappa * (t1 - t0)), 0.0)
    return np.concatenate([alpha[..., None] * CHAT, alpha[..., None]], axis=-1)


def gpu_box(view, projection, width, height, texture_to_world, kappa, step, shape=(6, 7, 5), **march):
    from volray.addon.render import draw_items, raycast, textures
    from volray.addon.render.params import MarchSettings

    def job():
        volume = textures.upload_volume(np.full(shape, 3.0, np.float32))
        table = np.tile([[*CHAT, kappa]], (8, 1)).astype(np.float32)
        lut = textures.upload_lut(table, (0.0, 10.0))
        item = draw_items.DrawItem(volume, lut, texture_to_world)
        settings = MarchSettings(step, early_termination=march.pop("early_termination", 1.0), **march)
        return raycast.render_frame([item], view, projection, width, height, settings)

    return run_on_gpu(job)


def edge_mask(expected):
    """Pixels within one pixel of the silhouette, where float32 grazing intersections differ."""
    hit = expected[..., 3] > 0
    near_edge = np.zeros_like(hit)
    for axis in (0, 1):
        for shift in (-1, 1):
            near_edge |= np.roll(hit, shift, axis=axis) != hit
    return near_edge


def assert_matches(frame, expected):
    assert not np.isnan(frame.color).any()
    edge = edge_mask(expected)
    err = np.abs(frame.color - expected).max(axis=-1)
    assert err[~edge].max() < 2e-5, err[~edge].max()
    if edge.any():
        assert err[edge].max() < 2e-3, err[edge].max()
    assert (expected[..., 3] > 0.2).sum() > 50, "the test scene must actually show the box"


def scaled_rotated(scale=(2.0, 0.5, 1.5), angle=0.6, offset=(0.3, -0.2, 0.1)):
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    m = rot @ np.diag([*scale, 1.0])
    m[:3, 3] = offset
    return m


@pytest.fixture
def cameras(volray):
    from volray.addon.core.camera import look_at, orthographic_matrix, perspective_matrix

    return {
        "outside": (look_at((2.5, -3.0, 1.8), (0.5, 0.5, 0.5)), perspective_matrix(0.7, 1.25, 0.1, 20.0)),
        "inside": (look_at((0.45, 0.4, 0.55), (0.9, 0.8, 0.6)), perspective_matrix(1.2, 1.25, 0.05, 20.0)),
        "ortho": (look_at((0.5, -4.0, 0.5), (0.5, 0.5, 0.5)), orthographic_matrix(1.6, 1.25, 0.1, 20.0)),
    }


@pytest.mark.parametrize("camera", ["outside", "inside", "ortho"])
def test_uniform_box_matches_closed_form(cameras, camera):
    view, projection = cameras[camera]
    expected = closed_form_box(view, projection, 40, 32, np.eye(4), kappa=1.7)
    frame = gpu_box(view, projection, 40, 32, np.eye(4), kappa=1.7, step=0.05)
    assert_matches(frame, expected)
    if camera == "inside":
        assert expected[..., 3].min() > 0.05, "inside the box every pixel sees the medium"


def test_rotated_non_uniformly_scaled_box(cameras):
    view, projection = cameras["outside"]
    m = scaled_rotated()
    expected = closed_form_box(view, projection, 40, 32, m, kappa=0.9)
    assert_matches(gpu_box(view, projection, 40, 32, m, kappa=0.9, step=0.07), expected)


def test_axis_parallel_rays_have_no_nan(volray):
    """An orthographic camera looking down +y sends rays exactly along box faces and edges."""
    from volray.addon.core.camera import look_at, orthographic_matrix

    view = look_at((0.5, -3.0, 0.5), (0.5, 0.5, 0.5), up=(0.0, 0.0, 1.0))
    projection = orthographic_matrix(1.0, 1.0, 0.1, 10.0)  # the box fills the view exactly: edges on pixels
    expected = closed_form_box(view, projection, 16, 16, np.eye(4), kappa=2.0)
    frame = gpu_box(view, projection, 16, 16, np.eye(4), kappa=2.0, step=0.1)
    assert np.isfinite(frame.color).all() and np.isfinite(frame.depth).all()
    assert_matches_loose = np.abs(frame.color - expected).max()
    assert assert_matches_loose < 2e-3


def test_early_termination_error_bounded_by_threshold(cameras):
    view, projection = cameras["outside"]
    expected = closed_form_box(view, projection, 40, 32, np.eye(4), kappa=40.0)
    full = gpu_box(view, projection, 40, 32, np.eye(4), kappa=40.0, step=0.01)
    cut = gpu_box(view, projection, 40, 32, np.eye(4), kappa=40.0, step=0.01, early_termination=0.99)
    assert cut.total_samples < 0.5 * full.total_samples, "early termination must save work on an opaque box"
    err = np.abs(cut.color - expected).max()
    assert err <= (1.0 - 0.99) + 2e-3, err


def test_truncated_rays_are_counted(cameras):
    view, projection = cameras["outside"]
    kappa, step, max_steps = 0.1, 0.01, 10
    frame = gpu_box(view, projection, 20, 16, np.eye(4), kappa=kappa, step=step, max_steps=max_steps)
    alpha = closed_form_box(view, projection, 20, 16, np.eye(4), kappa)[..., 3]
    chord = -np.log1p(-alpha) / kappa
    long_rays = chord > (max_steps + 1) * step
    short_rays = (chord > 0) & (chord < (max_steps - 1) * step)
    assert long_rays.sum() > 20 and short_rays.sum() > 0
    assert frame.truncated_rays >= long_rays.sum()
    assert frame.truncated_rays <= (chord > (max_steps - 1) * step).sum()
    assert frame.samples.max() == max_steps


def test_samples_counted_per_pixel(cameras):
    """Samples per pixel equal the number of segments the chord is cut into (no jitter)."""
    from volray.addon.core.camera import pixel_rays, ray_box_intersect, world_rays_to_texture

    view, projection = cameras["outside"]
    step = 0.05
    frame = gpu_box(view, projection, 40, 32, np.eye(4), kappa=0.5, step=step)
    origins, dirs = pixel_rays(view, projection, 40, 32)
    t0, t1, hit = ray_box_intersect(*world_rays_to_texture(origins, dirs, np.eye(4)))
    expected = np.where(hit, np.ceil((t1 - t0) / step), 0)
    interior = ~edge_mask(closed_form_box(view, projection, 40, 32, np.eye(4), 0.5))
    assert np.abs(frame.samples - expected)[interior].max() <= 1


def test_scene_depth_ends_rays_at_opaque_geometry(cameras):
    """A depth buffer of an opaque plane through the box: the closed form with the chord cut there."""
    from volray.addon.core.camera import pixel_rays, ray_box_intersect, world_rays_to_texture
    from volray.addon.render import draw_items, raycast, textures
    from volray.addon.render.params import MarchSettings

    view, projection = cameras["outside"]
    width, height, kappa = 40, 32, 3.0
    origins, dirs = pixel_rays(view, projection, width, height)
    # Plane y = 0.45 (world), facing the camera: t where each ray meets it.
    t_plane = (0.45 - origins[..., 1]) / dirs[..., 1]
    points = origins + t_plane[..., None] * dirs
    clip = np.concatenate([points, np.ones(points.shape[:-1] + (1,))], axis=-1) @ (projection @ view).T
    window_depth = np.where(t_plane > 0, (clip[..., 2] / clip[..., 3] + 1.0) / 2.0, 1.0)
    t0, t1, hit = ray_box_intersect(*world_rays_to_texture(origins, dirs, np.eye(4)))
    chord = np.where(hit, np.clip(np.minimum(t1, t_plane) - t0, 0.0, None), 0.0)
    alpha = -np.expm1(-kappa * chord)
    expected = np.concatenate([alpha[..., None] * CHAT, alpha[..., None]], axis=-1)

    def job():
        volume = textures.upload_volume(np.full((6, 7, 5), 3.0, np.float32))
        lut = textures.upload_lut(np.tile([[*CHAT, kappa]], (8, 1)).astype(np.float32), (0.0, 10.0))
        items = draw_items.with_scene_depth([draw_items.DrawItem(volume, lut, np.eye(4))],
                                              textures.upload_scene_depth(window_depth))
        return raycast.render_frame(items, view, projection, width, height, MarchSettings(0.05, early_termination=1.0))

    frame = run_on_gpu(job)
    unclipped = closed_form_box(view, projection, width, height, np.eye(4), kappa)
    assert np.abs(unclipped - expected).max() > 0.2, "the plane must actually hide part of the volume"
    err = np.abs(frame.color - expected).max(axis=-1)
    edge = edge_mask(expected) | edge_mask(unclipped)
    assert err[~edge].max() < 1e-3, err[~edge].max()  # float32 unprojection of the depth buffer


def test_two_volumes_composite_front_to_back(cameras):
    """Two boxes, one partly behind the other on screen: exact 'over' of their closed forms."""
    from volray.addon.render import draw_items, raycast, textures
    from volray.addon.render.params import MarchSettings

    view, projection = cameras["outside"]
    near_box = np.diag([0.6, 0.6, 0.6, 1.0])
    near_box[:3, 3] = (0.5, -0.4, 0.2)
    far_box = np.diag([0.8, 0.8, 0.8, 1.0])
    far_box[:3, 3] = (-0.3, 0.9, 0.3)
    k_near, k_far = 2.5, 1.2
    a = closed_form_box(view, projection, 40, 32, near_box, k_near)
    b = closed_form_box(view, projection, 40, 32, far_box, k_far)
    expected = a + (1.0 - a[..., 3:4]) * b

    def job():
        volume = textures.upload_volume(np.full((4, 4, 4), 1.0, np.float32))
        items = []
        for t2w, kappa in ((far_box, k_far), (near_box, k_near)):  # given in the wrong order on purpose
            lut = textures.upload_lut(np.tile([[*CHAT, kappa]], (8, 1)).astype(np.float32), (0.0, 2.0))
            items.append(draw_items.DrawItem(volume, lut, t2w))
        return raycast.render_frame(items, view, projection, 40, 32, MarchSettings(0.02, early_termination=1.0))

    frame = run_on_gpu(job)
    both = (a[..., 3] > 0.05) & (b[..., 3] > 0.05)
    assert both.sum() > 10, "the boxes must overlap on screen"
    edge = edge_mask(a) | edge_mask(b)
    err = np.abs(frame.color - expected).max(axis=-1)
    assert err[~edge].max() < 5e-5, err[~edge].max()
    # Depth pass: where the accumulated opacity first reaches 0.5 (MarchSettings.depth_threshold).
    opaque = expected[..., 3] > 0.55
    assert opaque.sum() > 10 and np.all(frame.depth[opaque & ~edge] > 0)
    assert np.all(frame.depth[expected[..., 3] < 0.45] == -1.0)
