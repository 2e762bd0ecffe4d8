"""Assembles VolRay's GLSL sources into ``GPUShaderCreateInfo`` variants, one program each.

A variant is ``(mode, features)``. Every program has the same march loop (``march()`` in
``main_frag.glsl``, over the segment cursor of ``march_common.glsl``); a mode's ``.glsl`` file holds
only its phases (``march_begin``, ``march_segment``, ``march_end``) with a written contract.
Features are defines plus the resources they need, so a feature that is off is not in the program
at all (no sampler, no branch). ``gpu`` is imported lazily: programs need a GPU context, which
exists only while drawing or inside ``render()``.
"""

from __future__ import annotations

from pathlib import Path

from ..addon.core.choices import EVALUATED_MODES, RENDER_MODES

__all__ = ["MODES", "MODE_FEATURES", "CELL_MODES", "shader_key", "fragment_source", "link_fragment", "create_info",
           "get_shader", "free_shaders", "compiled_variants"]

_DIR = Path(__file__).resolve().parent
_LIBS = ("ray_lib.glsl", "classify_lib.glsl", "composite_lib.glsl", "shading_lib.glsl", "march_common.glsl")
_LOOP = "main_frag.glsl"  # the march loop over the mode's phases, and main()

#: Render modes: the march() source of each.
MODES = {mode.id: mode.march for mode in RENDER_MODES}
MODES["fetch_only"] = "march_fetch.glsl"  # benchmark: the practical fetch limit, not a user mode
#: Optional features per mode.
#: scene_depth: rays end at opaque geometry (viewport overlay); clipping: clip planes and crop box (clip_lib.glsl).
_ALL_MODES = frozenset({"scene_depth", "clipping"})
MODE_FEATURES = {mode: _ALL_MODES for mode in MODES}
#: Modes that walk the cells of the trilinear field (cell_lib.glsl): exact by default, or "sampled"
#: (the values at the samples only: core/choices.py EVALUATIONS).
CELL_MODES = EVALUATED_MODES
for _mode in CELL_MODES:
    MODE_FEATURES[_mode] = _ALL_MODES | {"sampled"}
_MODE_LIBS = {mode: ("cell_lib.glsl",) for mode in CELL_MODES}
MODE_FEATURES["composite"] = _ALL_MODES | {"preintegrated", "skipping", "shading", "gradient_opacity", "bricked",
                                          "proxy_start"}
_FEATURE_LIBS = {"preintegrated": "preint_lib.glsl", "skipping": "skipping_lib.glsl",
                 "scene_depth": "scene_depth_lib.glsl", "gradient_opacity": "gradient_opacity_lib.glsl",
                 "proxy_start": "proxy_lib.glsl", "clipping": "clip_lib.glsl"}

_cache: dict = {}


def shader_key(mode: str, features=()) -> tuple:
    """Validated, hashable key of a program variant.

    >>> shader_key("composite", ["skipping", "preintegrated"])
    ('composite', ('preintegrated', 'skipping'))
    >>> shader_key("volume")
    Traceback (most recent call last):
    ...
    ValueError: unknown render mode 'volume'; known modes: average, composite, fetch_only, iso, minip, mip
    """
    if mode not in MODES:
        raise ValueError(f"unknown render mode {mode!r}; known modes: {', '.join(sorted(MODES))}")
    allowed = MODE_FEATURES.get(mode, frozenset())
    unknown = set(features) - allowed
    if "proxy_start" in features and "skipping" not in features:
        raise ValueError("the 'proxy_start' feature needs 'skipping' (it reads the occupancy grid)")
    if unknown:
        raise ValueError(f"features {sorted(unknown)} are not available in mode {mode!r}; "
                         f"available: {', '.join(sorted(allowed)) or 'none'}")
    return (mode, tuple(sorted(set(features))))


def glsl_source(name: str) -> str:
    return (_DIR / name).read_text(encoding="utf-8")


def link_fragment(features, march_name: str, march_text: str, mode_libs=()) -> str:
    """A fragment stage: libraries, the mode's own libraries, feature libraries, one mode's phases, the march
    loop and main.

    Also links the benchmark-only modes of tools/bench, which are not in this folder.
    """
    names = list(_LIBS) + list(mode_libs) + [_FEATURE_LIBS[f] for f in features if f in _FEATURE_LIBS]
    parts = [(name, glsl_source(name)) for name in names] + [(march_name, march_text), (_LOOP, glsl_source(_LOOP))]
    return "\n".join(f"/* ---- {name} ---- */\n{text}" for name, text in parts)


def fragment_source(key: tuple) -> str:
    """The fragment stage of a variant."""
    mode, features = key
    return link_fragment(features, MODES[mode], glsl_source(MODES[mode]), _MODE_LIBS.get(mode, ()))


def hardware_filtering() -> bool:
    """Whether textures can be switched to linear filtering from Python (Blender 5.3 yes, 5.0 no)."""
    import gpu

    return hasattr(gpu.types.GPUTexture, "filter_mode")


def defines(key: tuple, manual_filter: bool = False) -> dict:
    mode, features = key
    out = {"VOLRAY_MODE_" + mode.upper(): "1"}
    if manual_filter:
        out["VOLRAY_MANUAL_FILTER"] = "1"
    out.update({"VOLRAY_" + f.upper(): "1" for f in features})
    return out


def create_info(key: tuple, fragment: str = None, extra_defines=None):
    """The ``GPUShaderCreateInfo`` of a variant: its resources, defines and sources. A benchmark
    may pass a fragment stage of its own (``link_fragment``) and defines for it."""
    import gpu

    _mode, features = key
    info = gpu.types.GPUShaderCreateInfo()
    info.typedef_source(glsl_source("volray_params.glsl"))
    info.uniform_buf(0, "VolrayParams", "params")
    info.sampler(0, "FLOAT_3D", "volume_tx")
    info.sampler(1, "FLOAT_1D", "lut_tx")
    if "preintegrated" in features:
        info.sampler(2, "FLOAT_2D", "preint_tx")
    if "skipping" in features:
        info.sampler(3, "FLOAT_3D", "occupancy_tx")
    if "scene_depth" in features:
        info.sampler(4, "FLOAT_2D", "scene_depth_tx")
    if "gradient_opacity" in features:
        info.sampler(5, "FLOAT_1D", "gradient_tx")
    if "proxy_start" in features:
        info.sampler(6, "FLOAT_2D", "proxy_tx")
    info.vertex_in(0, "VEC2", "pos")
    info.fragment_out(0, "VEC4", "out_color")
    info.fragment_out(1, "VEC4", "out_aux")
    for name, value in {**defines(key, manual_filter=not hardware_filtering()), **(extra_defines or {})}.items():
        info.define(name, value)
    info.vertex_source(glsl_source("fullscreen_vert.glsl"))
    info.fragment_source(fragment_source(key) if fragment is None else fragment)
    return info


def get_proxy_shader():
    """The object-order skipping pass: proxy faces in, nearest face's world position out."""
    import gpu

    shader = _cache.get("proxy")
    if shader is None:
        iface = gpu.types.GPUStageInterfaceInfo("volray_proxy_iface")
        iface.smooth("VEC3", "world_pos")
        info = gpu.types.GPUShaderCreateInfo()
        info.push_constant("MAT4", "view_projection")
        info.vertex_in(0, "VEC3", "pos")
        info.vertex_out(iface)
        info.fragment_out(0, "VEC4", "out_hit")
        info.vertex_source(glsl_source("proxy_vert.glsl"))
        info.fragment_source(glsl_source("proxy_frag.glsl"))
        shader = gpu.shader.create_from_info(info)
        _cache["proxy"] = shader
    return shader


def get_mesh_shader():
    """Opaque meshes: world-space triangles and normals in, studio-lit base colour out (mesh_*.glsl)."""
    import gpu

    shader = _cache.get("mesh")
    if shader is None:
        iface = gpu.types.GPUStageInterfaceInfo("volray_mesh_iface")
        iface.smooth("VEC3", "world_normal")
        info = gpu.types.GPUShaderCreateInfo()
        info.push_constant("MAT4", "view_projection")
        info.push_constant("VEC4", "base_color")
        info.push_constant("VEC4", "view_dir")  # world direction towards the camera (headlight)
        info.push_constant("VEC4", "shading")  # y: ambient share
        info.vertex_in(0, "VEC3", "pos")
        info.vertex_in(1, "VEC3", "normal")
        info.vertex_out(iface)
        info.fragment_out(0, "VEC4", "out_color")
        info.vertex_source(glsl_source("mesh_vert.glsl"))
        info.fragment_source(glsl_source("mesh_frag.glsl"))
        shader = gpu.shader.create_from_info(info)
        _cache["mesh"] = shader
    return shader


def get_blit_shader():
    """A full-screen copy of a colour texture (GPU compositing of several volumes)."""
    import gpu

    shader = _cache.get("blit")
    if shader is None:
        info = gpu.types.GPUShaderCreateInfo()
        info.sampler(0, "FLOAT_2D", "frame_tx")
        info.vertex_in(0, "VEC2", "pos")
        info.fragment_out(0, "VEC4", "out_color")
        info.vertex_source(glsl_source("fullscreen_vert.glsl"))
        info.fragment_source(glsl_source("blit_frag.glsl"))
        shader = gpu.shader.create_from_info(info)
        _cache["blit"] = shader
    return shader


def get_shader(mode: str, features=()):
    """Compiled program for a variant, compiled once and cached until ``free_shaders()``."""
    import gpu

    key = shader_key(mode, features)
    shader = _cache.get(key)
    if shader is None:
        try:
            shader = gpu.shader.create_from_info(create_info(key))
        except Exception as exc:  # Blender says only "Shader Compile Error, see console"
            raise RuntimeError(f"the GLSL program for mode {mode!r} with features {list(key[1]) or 'none'} did not "
                               f"compile ({exc}); the GPU driver's log is on the console") from exc
        _cache[key] = shader
    return shader


def compiled_variants() -> list:
    return list(_cache)


def free_shaders() -> None:
    """Drop cached programs (on unregister and file load); Blender frees them with the last reference."""
    _cache.clear()
