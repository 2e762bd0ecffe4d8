"""Assembles VolRay's GLSL sources into ``GPUShaderCreateInfo`` variants, one program each.

Variants are keyed by ``(mode, features)``; only the features a scene uses are compiled in
(as defines), so a feature that is off costs nothing. ``gpu`` is imported lazily: creating
shaders needs a GPU context, which exists only while drawing or inside ``render()``.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["MODES", "FEATURES", "ShaderKey", "shader_key", "glsl_source", "get_shader", "free_shaders"]

_DIR = Path(__file__).resolve().parent

#: Render modes and the fragment sources that implement them (libraries first, main last).
MODES = {
    "composite": ("ray_lib.glsl", "classify_lib.glsl", "composite_lib.glsl", "raycast_frag.glsl"),
}
#: Optional features, each a define in the program.
FEATURES = frozenset()

_cache: dict = {}


def shader_key(mode: str, features=()) -> tuple:
    """Validated, hashable key of a program variant.

    >>> shader_key("composite")
    ('composite', ())
    """
    if mode not in MODES:
        raise ValueError(f"unknown render mode {mode!r}; known modes: {', '.join(sorted(MODES))}")
    unknown = set(features) - FEATURES
    if unknown:
        raise ValueError(f"unknown shader features {sorted(unknown)}; known: {sorted(FEATURES) or 'none'}")
    return (mode, tuple(sorted(features)))


ShaderKey = tuple


def glsl_source(name: str) -> str:
    return (_DIR / name).read_text(encoding="utf-8")


def fragment_source(key: ShaderKey) -> str:
    return "\n".join(glsl_source(name) for name in MODES[key[0]])


def _create_info(key: ShaderKey):
    import gpu

    mode, features = key
    info = gpu.types.GPUShaderCreateInfo()
    info.typedef_source(glsl_source("volray_params.glsl"))
    info.uniform_buf(0, "VolrayParams", "params")
    info.sampler(0, "FLOAT_3D", "volume_tx")
    info.sampler(1, "FLOAT_1D", "lut_tx")
    info.vertex_in(0, "VEC2", "pos")
    info.fragment_out(0, "VEC4", "out_color")
    info.fragment_out(1, "VEC4", "out_aux")
    info.define("VOLRAY_MODE_" + mode.upper(), "1")
    for feature in features:
        info.define("VOLRAY_" + feature.upper(), "1")
    info.vertex_source(glsl_source("fullscreen_vert.glsl"))
    info.fragment_source(fragment_source(key))
    return info


def get_shader(mode: str, features=()):
    """Compiled program for a variant, compiled once per GPU context lifetime and cached."""
    import gpu

    key = shader_key(mode, features)
    shader = _cache.get(key)
    if shader is None:
        shader = gpu.shader.create_from_info(_create_info(key))
        _cache[key] = shader
    return shader


def compiled_variants() -> list:
    return list(_cache)


def free_shaders() -> None:
    """Drop cached programs (on unregister and file load); Blender frees them with the last reference."""
    _cache.clear()
