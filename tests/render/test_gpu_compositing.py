"""The shader's two-level compositing sums on the GPU: a faint uniform box against its closed form.

Rays along y through the unit box see a chord of exactly 1 (an orthographic camera), cut into
n = 6,400 .. 64,000 segments. The exact pixel is ``Chat (1 - exp(-kappa))`` with alpha
``1 - exp(-kappa)``; every channel must be within 1e-5 relative (one plain float32 sum was 8e-4
off at 64,000 segments, kappa = 1e-3). Needs the step cap of 65,000 segments per ray.
"""

import numpy as np
import pytest
from gpu_harness import run_on_gpu

CHAT = np.array([0.8, 0.4, 0.2])
W = H = 8


def faint_box(kappa, segments):
    from volray.addon.core.camera import look_at, orthographic_matrix
    from volray.addon.render import draw_items, raycast, textures
    from volray.addon.render.params import MarchSettings

    view = look_at((0.5, -0.3, 0.5), (0.5, 0.5, 0.5), up=(0.0, 0.0, 1.0))
    projection = orthographic_matrix(1.5, 1.0, 0.1, 5.0)  # the box covers the middle of the view

    def job():
        volume = textures.upload_volume(np.full((4, 4, 4), 3.0, np.float32))
        lut = textures.upload_lut(np.tile([[*CHAT, kappa]], (8, 1)).astype(np.float32), (0.0, 10.0))
        settings = MarchSettings(1.0 / segments, early_termination=1.0, max_steps=65000)
        return raycast.render_frame([draw_items.DrawItem(volume, lut, np.eye(4))], view, projection, W, H, settings)

    return run_on_gpu(job)


@pytest.mark.parametrize("segments", [6400, 64000])
@pytest.mark.parametrize("kappa", [1e-3, 1e-2, 1.0])
def test_faint_box_within_1e_5_of_the_closed_form_over_many_segments(volray, kappa, segments):
    frame = faint_box(kappa, segments)
    inside = frame.samples >= segments - 2  # pixels whose ray crosses the whole chord (float32 ends)
    assert inside.sum() >= 16 and frame.truncated_rays == 0
    alpha = -np.expm1(-kappa)
    expected = np.r_[CHAT * alpha, alpha]
    error = np.abs(frame.color[inside] / expected - 1.0).max()
    assert error < 1e-5, error
