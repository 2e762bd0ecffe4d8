"""The only place VolRay reads pixels back from the GPU (final renders, benchmarks, tests).

Viewport drawing never comes here: its frames stay in GPU textures and are drawn as they are. The tests make
both functions raise while the viewport paths run (tests/render/test_gpu_viewport.py), and a static check proves
no other module calls ``read_color`` or ``read_depth`` (tests/core/test_layers.py).
"""

from __future__ import annotations

import numpy as np

from .textures import buffer_to_array

__all__ = ["read_color", "read_depth", "wait_for"]


def read_color(framebuffer, width: int, height: int, slot: int = 0, data=None):
    """RGBA float32 ``[height, width, 4]`` of a bound framebuffer's colour slot (into ``data``, a
    ``gpu.types.Buffer``, when given; then the caller copies out of it)."""
    if data is not None:
        framebuffer.read_color(0, 0, width, height, 4, slot, "FLOAT", data=data)
        return data
    buffer = framebuffer.read_color(0, 0, width, height, 4, slot, "FLOAT")
    return buffer_to_array(buffer, (height, width, 4))


def read_depth(framebuffer, width: int, height: int) -> np.ndarray:
    """Window depth ``[height, width]`` in [0, 1] of a bound framebuffer (row 0 at the bottom)."""
    return buffer_to_array(framebuffer.read_depth(0, 0, width, height), (height, width))


def wait_for(texture) -> None:
    """Return once the GPU has finished drawing into ``texture`` (a colour target), as ``glFinish`` would: one
    texel is read back. The benchmark times ray casting with it in the scope of a peer's ``Render()`` plus
    ``glFinish``, with no frame read back on either side."""
    import gpu

    framebuffer = gpu.types.GPUFrameBuffer(color_slots=(texture,))
    with framebuffer.bind():
        framebuffer.read_color(0, 0, 1, 1, 4, 0, "FLOAT")
