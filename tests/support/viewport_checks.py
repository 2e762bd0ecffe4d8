"""What the viewport tests share: every VolRay read-back made to raise, and the test's own read of a texture."""

import numpy as np


def refuse_readbacks(monkeypatch):
    """Every read-back VolRay has raises (they all go through addon/render/readback.py)."""
    from volray.addon.render import mesh_pass, raycast, readback

    def refuse(*_args, **_kwargs):
        raise AssertionError("a viewport path read pixels back from the GPU")

    for module in (readback, raycast, mesh_pass):
        for name in ("read_color", "read_depth", "wait_for"):
            if hasattr(module, name):
                monkeypatch.setattr(module, name, refuse)


def texture_pixels(texture, width, height) -> np.ndarray:
    """The test's own read of a GPU texture (GPUTexture.read, not a VolRay read-back), ``[height, width, 4]``."""
    from volray.addon.render.textures import buffer_to_array

    return buffer_to_array(texture.read(), (height, width, 4))  # np.array of a 3-D Buffer permutes it on bpy 5.0
