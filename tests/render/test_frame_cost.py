"""A frame costs its samples and little besides (issue 19): what an unchanged frame re-uses, and that
re-using it changes no pixel.

* ``FrameCache`` counts what it builds: an unchanged frame builds, uploads and clears nothing; a moved
  camera re-packs only the uniform block (and clears the targets for its new coverage); a new size makes new
  targets.
* Frames drawn through one cache, in any order of sizes, variants and item counts, equal frames drawn
  with nothing cached, bit for bit (targets are not cleared where the full-screen triangle covers them).
* The coverage polygon (rays are cast only where the projected box lies) gives the same pixels as a
  full-screen draw, bit for bit, and covers every pixel whose ray hits the box (checked on the CPU
  against the float64 ray/box test, for many cameras).

No timings are asserted (they belong to ``./volray bench``).
"""

from dataclasses import replace

import numpy as np
import pytest
from gpu_harness import run_on_gpu
from scenes import box_transform, camera, sharp_tf, smooth_random_volume, smooth_tf, world_voxel

W, H = 40, 32


@pytest.fixture(scope="module")
def scene():
    array = smooth_random_volume(shape=(20, 24, 28), seed=3)
    t2w = box_transform(angle=0.4)
    return array, t2w, world_voxel(t2w, array.shape)


def _item(array, t2w, voxel, mode="composite", features=(), tf=None):
    from volray.addon.render import draw_items

    return draw_items.make_draw_item(array, t2w, tf or smooth_tf(), step_world=0.5 * voxel, voxel_size=voxel,
                                     mode=mode, features=features, isovalue=0.55)


def _passes(frame):
    return frame.color, frame.depth, frame.samples


def assert_identical(a, b):
    for x, y in zip(_passes(a), _passes(b), strict=True):
        assert x.dtype == y.dtype and x.shape == y.shape
        assert x.tobytes() == y.tobytes(), float(np.abs(x - y).max())
    assert a.truncated_rays == b.truncated_rays


def test_unchanged_frame_rebuilds_and_uploads_nothing(scene):
    from volray.addon.render import raycast
    from volray.addon.render.params import MarchSettings

    array, t2w, voxel = scene
    view, proj = camera("outside")

    def job():
        cache = raycast.FrameCache()
        item = _item(array, t2w, voxel)
        march = MarchSettings(0.5 * voxel)
        raycast.render_frame([item], view, proj, W, H, march, cache=cache)
        first = dict(cache.created)
        raycast.render_frame([item], view, proj, W, H, march, cache=cache)
        second = dict(cache.created)
        moved = view.copy()
        moved[:3, 3] += (0.01, 0.0, 0.0)
        raycast.render_frame([item], moved, proj, W, H, march, cache=cache)
        third = dict(cache.created)
        raycast.render_frame([item], moved, proj, 2 * W, H, march, cache=cache)
        return first, second, third, dict(cache.created)

    first, second, third, resized = run_on_gpu(job)
    assert first["targets"] == 1 and first["uniform_buffers"] == 1 and first["params_packed"] == 1
    assert first["read_buffers"] == 1 and first["coverage_batches"] == 1 and first["clears"] == 1
    assert second == first, "an unchanged frame must re-use its targets, uniform block and geometry, uncleared"
    assert third["params_packed"] == 2 and third["uniform_updates"] == 1 and third["uniform_buffers"] == 1
    assert third["targets"] == 1 and third["read_buffers"] == 1 and third["clears"] == 2  # a new polygon
    assert resized["targets"] == 2 and resized["read_buffers"] == 2 and resized["uniform_buffers"] == 1


def test_cached_frames_equal_uncached_frames_bit_for_bit(scene):
    """One cache through a sequence that changes variant, size, camera and item count; each frame is
    compared with the same frame drawn with nothing cached."""
    from volray.addon.render import draw_items, raycast
    from volray.addon.render.params import MarchSettings

    array, t2w, voxel = scene
    tf = smooth_tf()
    gradient_tf = replace(tf, gradient_opacity_points=((0.0, 0.0), (8.0, 1.0)))

    def job():
        cache = raycast.FrameCache()
        other = t2w.copy()
        other[:3, 3] += (1.6, 0.3, 0.2)
        items = {
            "plain": [_item(array, t2w, voxel)],
            "preint+shading": [_item(array, t2w, voxel, features=("preintegrated", "shading"))],
            "proxy": [_item(array, t2w, voxel, features=("skipping", "proxy_start"), tf=sharp_tf())],
            "gradient": [_item(array, t2w, voxel, features=("gradient_opacity",), tf=gradient_tf)],
            "mip": [_item(array, t2w, voxel, mode="mip")],
            "iso": [_item(array, t2w, voxel, mode="iso")],
            "two": [_item(array, t2w, voxel), _item(array, other, voxel, tf=sharp_tf())],
        }
        sequence = []
        for cam in ("outside", "inside", "ortho"):
            view, proj = camera(cam)
            items["bricked"] = draw_items.make_bricked_items(array, t2w, tf, view, proj, step_world=0.5 * voxel,
                                                             voxel_size=voxel, max_texture_size=14)
            for name, size in (("plain", (W, H)), ("bricked", (W, H)), ("two", (W, H)), ("plain", (24, 56)),
                               ("proxy", (W, H)), ("preint+shading", (24, 56)), ("gradient", (W, H)),
                               ("mip", (W, H)), ("bricked", (24, 56)), ("iso", (W, H)), ("plain", (W, H))):
                for jitter in (False, True):
                    march = MarchSettings(0.5 * voxel, jitter=jitter, jitter_seed=5)
                    cached = raycast.render_frame(items[name], view, proj, *size, march, cache=cache)
                    fresh = raycast.render_frame(items[name], view, proj, *size, march)
                    sequence.append((f"{cam} {name} {size} jitter={jitter}", cached, fresh))
        return sequence

    for label, cached, fresh in run_on_gpu(job):
        assert cached.color[..., 3].max() > 0.0 or "inside" in label or "iso" in label, label
        try:
            assert_identical(cached, fresh)
        except AssertionError as exc:
            raise AssertionError(f"{label}: {exc}") from None


def test_coverage_polygon_gives_the_full_screen_pixels(scene, monkeypatch):
    """Casting rays only inside the projected box changes nothing: every pixel equals the full-screen draw's."""
    from volray.addon.core.transfer_function import TransferFunction
    from volray.addon.render import draw_items, raycast
    from volray.addon.render.params import MarchSettings

    array, t2w, voxel = scene
    tf = smooth_tf()
    clear = TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (1.0, 0.0)))  # no visible cell

    def frames():
        out = []
        for cam in ("outside", "ortho", "grazing"):
            view, proj = camera(cam)
            bricks = draw_items.make_bricked_items(array, t2w, tf, view, proj, step_world=0.5 * voxel,
                                                   voxel_size=voxel, max_texture_size=14)
            for items in ([_item(array, t2w, voxel)], [_item(array, t2w, voxel, features=("skipping",),
                                                             tf=sharp_tf())], bricks,
                          [_item(array, t2w, voxel, features=("skipping",), tf=clear)]):
                out.append(raycast.render_frame(items, view, proj, W, H, MarchSettings(0.5 * voxel)))
        return out

    partial = run_on_gpu(frames)
    monkeypatch.setattr(raycast, "coverage_triangles", lambda *args: None)  # draw every pixel
    full = run_on_gpu(frames)
    for a, b in zip(partial, full, strict=True):
        assert_identical(a, b)
    assert any(f.color[..., 3].max() > 0.1 for f in partial)


def _inside_polygon(points, triangles):
    """Which points lie in the union of triangles (closed, with a tiny tolerance)."""
    tri = np.asarray(triangles, np.float64).reshape(-1, 3, 2)
    inside = np.zeros(len(points), bool)
    for a, b, c in tri:
        def side(p, q, r):
            return (q[0] - p[0]) * (r[:, 1] - p[1]) - (q[1] - p[1]) * (r[:, 0] - p[0])

        s1, s2, s3 = side(a, b, points), side(b, c, points), side(c, a, points)
        eps = 1e-9
        inside |= ((s1 >= -eps) & (s2 >= -eps) & (s3 >= -eps)) | ((s1 <= eps) & (s2 <= eps) & (s3 <= eps))
    return inside


@pytest.mark.parametrize("seed", range(6))
def test_coverage_polygon_covers_every_hit_pixel(seed):
    """CPU check of the geometry: the NDC polygon contains every pixel centre whose ray hits the march box
    (float64 slab test), for perspective and orthographic cameras, boxes in and out of view, and bricks."""
    from volray.addon.core.camera import (
        look_at,
        orthographic_matrix,
        perspective_matrix,
        pixel_rays,
        ray_box_intersect,
        world_rays_to_texture,
    )
    from volray.addon.render.draw_items import DrawItem
    from volray.addon.render.raycast import coverage_triangles

    rng = np.random.default_rng(seed)
    width, height = 64, 48
    t2w = box_transform(size=tuple(rng.uniform(0.3, 1.5, 3)), offset=tuple(rng.uniform(-0.5, 0.5, 3)),
                        angle=rng.uniform(0, 6.3))
    checked = 0
    for trial in range(12):
        eye = rng.normal(size=3) * rng.uniform(0.6, 4.0)
        target = rng.normal(size=3) * 0.5
        view = look_at(eye, target, up=(0.0, 0.0, 1.0))
        if trial % 3 == 2:
            proj = orthographic_matrix(rng.uniform(0.5, 3.0), width / height, 0.05, 20.0)
        else:
            proj = perspective_matrix(rng.uniform(0.3, 1.4), width / height, 0.05, 20.0)
        features, brick_box = (), ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
        if trial % 4 == 1:
            lo = rng.uniform(0.0, 0.5, 3)
            features, brick_box = ("bricked",), (tuple(lo), tuple(lo + rng.uniform(0.2, 0.5, 3)))
        item = DrawItem(None, None, t2w, features=features, brick_box=brick_box)
        tris = coverage_triangles(item, view, proj, width, height)
        if tris is None:  # the box crosses the eye plane: the whole screen is drawn
            continue
        origins, dirs = pixel_rays(view, proj, width, height)
        o_tex, d_tex = world_rays_to_texture(origins.reshape(-1, 3), dirs.reshape(-1, 3), t2w)
        _t0, _t1, hit = ray_box_intersect(o_tex, d_tex, brick_box[0], brick_box[1])
        cols, rows = np.meshgrid(np.arange(width), np.arange(height))
        centres = np.stack([(cols + 0.5) / width * 2 - 1, (rows + 0.5) / height * 2 - 1], -1).reshape(-1, 2)
        covered = _inside_polygon(centres, tris) if len(tris) else np.zeros(len(centres), bool)
        assert not np.any(hit & ~covered), f"trial {trial}: {np.count_nonzero(hit & ~covered)} hit pixels left out"
        checked += int(hit.sum())
    assert checked > 0
