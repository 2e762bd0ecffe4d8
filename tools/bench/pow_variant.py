"""Benchmark-only GPU variant: classical ``1 - (1 - alpha)^(dt / L_ref)`` post-classification.

VolRay's shaders never use this form (NUMERICS.md: it loses faint media in float32). To measure it
on the GPU without a test switch in product code, this module links the product's own GLSL
libraries (``gpu_shaders``: ray setup, trilinear sampling, LUT lookup, compositing, ``main``) with
one benchmark march file, ``tools/bench/glsl/march_composite_pow.glsl``, and draws it with the same
uniform block (``addon.gpu_params.pack_params``) and the same render targets as
``addon.gpu_renderer``. Only the segment opacity differs; the LUT's alpha holds ``alpha_ref``.
Needs a GPU context.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

_GLSL = Path(__file__).resolve().parent / "glsl" / "march_composite_pow.glsl"
_LIBS = ("ray_lib.glsl", "classify_lib.glsl", "composite_lib.glsl", "shading_lib.glsl", "march_common.glsl")
_cache: dict = {}


def pow_lut_table(lut, ref_length_world: float) -> np.ndarray:
    """The classical LUT: ``rgb = Chat``, ``a = alpha_ref = 1 - exp(-kappa L_ref)`` (float64 -> float32)."""
    table = np.array(lut.table, dtype=np.float64)
    table[:, 3] = -np.expm1(-table[:, 3] * ref_length_world)
    return table.astype(np.float32)


def fragment_source() -> str:
    from volray.gpu_shaders import glsl_source

    parts = [f"/* ---- {name} ---- */\n{glsl_source(name)}" for name in _LIBS]
    parts.append(f"/* ---- {_GLSL.name} (benchmark) ---- */\n{_GLSL.read_text(encoding='utf-8')}")
    parts.append(f"/* ---- main_frag.glsl ---- */\n{glsl_source('main_frag.glsl')}")
    return "\n".join(parts)


def get_pow_shader(ref_length_world: float):
    """Compiled program for one ``L_ref`` (a define); returns ``(shader, compile_seconds)``."""
    import gpu
    from volray.gpu_shaders import glsl_source

    key = float(ref_length_world)
    if key in _cache:
        return _cache[key], 0.0
    start = time.perf_counter()
    info = gpu.types.GPUShaderCreateInfo()
    info.typedef_source(glsl_source("volray_params.glsl"))
    info.uniform_buf(0, "VolrayParams", "params")
    info.sampler(0, "FLOAT_3D", "volume_tx")
    info.sampler(1, "FLOAT_1D", "lut_tx")
    info.vertex_in(0, "VEC2", "pos")
    info.fragment_out(0, "VEC4", "out_color")
    info.fragment_out(1, "VEC4", "out_aux")
    info.define("VOLRAY_MODE_COMPOSITE", "1")
    info.define("BENCH_INV_REF_LENGTH", repr(1.0 / key))
    info.vertex_source(glsl_source("fullscreen_vert.glsl"))
    info.fragment_source(fragment_source())
    shader = gpu.shader.create_from_info(info)
    _cache[key] = shader
    return shader, time.perf_counter() - start


def render_pow_frame(item, ref_length_world, view, projection, width, height, march):
    """``gpu_renderer.render_frame`` for one item with the pow variant: a ``FrameResult``."""
    from volray.addon.render.renderer import FrameResult, draw_item

    shader, compile_seconds = get_pow_shader(ref_length_world)
    start = time.perf_counter()
    rgba, aux_px = draw_item(item, view, projection, width, height, march, shader=shader)
    seconds = time.perf_counter() - start
    return FrameResult(rgba, aux_px[..., 0], aux_px[..., 1], int(np.count_nonzero(aux_px[..., 2] > 0.5)), seconds,
                       {"compile_seconds": compile_seconds})
