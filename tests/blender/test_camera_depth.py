"""The Z pass (``engine.camera_depth``) from the affine ray basis equals the depth of every pixel's ray point
computed the long way (unprojecting each pixel, ``core.camera.pixel_rays``), to float32 rounding (issue 19: the
long way cost 30-40 ms of every 512 x 512 final render)."""

import numpy as np
import pytest

from volray.addon.core.camera import look_at, orthographic_matrix, perspective_matrix, pixel_rays


def depth_by_unprojecting(ray_t, view, projection):
    height, width = ray_t.shape
    origins, dirs = pixel_rays(view, projection, width, height)
    points = origins + np.maximum(ray_t, 0.0)[..., None] * dirs
    eye_z = points @ np.asarray(view)[2, :3] + np.asarray(view)[2, 3]
    return np.where(ray_t >= 0.0, -eye_z, 1e10).astype(np.float32)


@pytest.mark.parametrize("seed", range(8))
def test_camera_depth_matches_the_depth_of_each_ray_point(volray, seed):
    from volray.addon.blender.engine import camera_depth

    rng = np.random.default_rng(seed)
    view = look_at(rng.normal(size=3) * rng.uniform(0.5, 50.0), rng.normal(size=3), up=(0.0, 0.0, 1.0))
    aspect = rng.uniform(0.5, 2.0)
    projection = (perspective_matrix(rng.uniform(0.2, 2.0), aspect, 0.01, 1e3) if seed % 2
                  else orthographic_matrix(rng.uniform(0.5, 20.0), aspect, 0.01, 1e3))
    ray_t = rng.uniform(-2.0, 60.0, size=(37, 53))  # negative: no hit
    expected = depth_by_unprojecting(ray_t, view, projection)
    got = camera_depth(ray_t, view, projection)
    assert got.dtype == np.float32 and got.shape == ray_t.shape
    assert np.array_equal(got == 1e10, ray_t < 0.0)
    np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-6 * float(np.abs(expected[ray_t >= 0]).max()))
