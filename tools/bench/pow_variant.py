"""Benchmark-only GPU variant: classical ``1 - (1 - alpha)^(dt / L_ref)`` post-classification.

VolRay's shaders never use this form (NUMERICS.md: it loses faint media in float32). To measure it
on the GPU without a test switch in product code, this module links one benchmark mode,
``tools/bench/glsl/march_composite_pow.glsl`` (its march phases only), exactly as ``gpu_shaders``
links a product mode (``link_fragment``: ray setup, trilinear sampling, LUT lookup, compositing, the
march loop and ``main``), with the resources and defines of the featureless composite variant
(``create_info``), and draws it with the same uniform block and render targets as the renderer
(``draw_item`` with ``shader=``). Only the segment opacity differs; the LUT's alpha holds
``alpha_ref``. Needs a GPU context.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

_GLSL = Path(__file__).resolve().parent / "glsl" / "march_composite_pow.glsl"
_KEY = ("composite", ())  # the product variant whose resources and defines it shares
_cache: dict = {}


def pow_lut_table(lut, ref_length_world: float) -> np.ndarray:
    """The classical LUT: ``rgb = Chat``, ``a = alpha_ref = 1 - exp(-kappa L_ref)`` (float64 -> float32)."""
    table = np.array(lut.table, dtype=np.float64)
    table[:, 3] = -np.expm1(-table[:, 3] * ref_length_world)
    return table.astype(np.float32)


def fragment_source() -> str:
    from volray.gpu_shaders import link_fragment

    return link_fragment(_KEY[1], f"{_GLSL.name} (benchmark)", _GLSL.read_text(encoding="utf-8"))


def get_pow_shader(ref_length_world: float):
    """Compiled program for one ``L_ref`` (a define); returns ``(shader, compile_seconds)``."""
    import gpu

    from volray.gpu_shaders import create_info

    key = float(ref_length_world)
    if key in _cache:
        return _cache[key], 0.0
    start = time.perf_counter()
    info = create_info(_KEY, fragment=fragment_source(), extra_defines={"BENCH_INV_REF_LENGTH": repr(1.0 / key)})
    shader = gpu.shader.create_from_info(info)
    _cache[key] = shader
    return shader, time.perf_counter() - start


def draw_pow_frame(item, ref_length_world, view, projection, width, height, march, cache):
    """The pow variant's draw alone, nothing read back (the ray-casting scope): returns the colour target."""
    from volray.addon.render.raycast import draw_item_on_gpu

    shader, _compile_seconds = get_pow_shader(ref_length_world)
    draw_item_on_gpu(item, view, projection, width, height, march, shader=shader, cache=cache)
    return cache.targets(width, height).color


def render_pow_frame(item, ref_length_world, view, projection, width, height, march, cache=None):
    """``raycast.render_frame`` for one item with the pow variant: a ``FrameResult`` (``cache``: a
    ``raycast.FrameCache`` kept across frames, as the renderer's own frames keep one)."""
    from volray.addon.render.raycast import FrameResult, draw_item

    shader, compile_seconds = get_pow_shader(ref_length_world)
    start = time.perf_counter()
    rgba, aux_px = draw_item(item, view, projection, width, height, march, shader=shader, cache=cache)
    seconds = time.perf_counter() - start
    return FrameResult(rgba, aux_px[..., 0], aux_px[..., 1], int(np.count_nonzero(aux_px[..., 2] > 0.5)), seconds,
                       {"compile_seconds": compile_seconds})
