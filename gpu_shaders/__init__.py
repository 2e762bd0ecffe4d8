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
from ..addon.core.clipping import CROP_FACE_TOLERANCE

__all__ = ["MODES", "MODE_FEATURES", "CELL_MODES", "CHANNEL_FEATURES", "LABEL_FEATURES", "MIXTURE_FEATURES",
           "shader_key", "fragment_source", "link_fragment", "create_info", "get_shader", "free_shaders",
           "compiled_variants"]

_DIR = Path(__file__).resolve().parent
_LIBS = ("ray_lib.glsl", "classify_lib.glsl", "composite_lib.glsl", "shading_lib.glsl", "march_common.glsl")
_LOOP = "main_frag.glsl"  # the march loop over the mode's phases, and main()

#: Render modes: the march() source of each.
MODES = {mode.id: mode.march for mode in RENDER_MODES}
MODES["fetch_only"] = "march_fetch.glsl"  # benchmark: the practical fetch limit, not a user mode
#: Optional features per mode.
#: scene_depth: rays end at opaque geometry (viewport overlay); clipping: clip planes and crop box (clip_lib.glsl);
#: crop_outside (with clipping): the crop box keeps its outside, so a ray has up to two pieces, marched one after
#: the other into one result (main_frag.glsl); exact_filter: trilinear and LUT filtering written out in float32
#: (classify_lib.glsl), as on Blender 5.0, instead of the hardware filter, whose sub-texel weights have 8 bits
#: (llvmpipe and most GPUs): about 2x the fetch cost.
_ALL_MODES = frozenset({"scene_depth", "clipping", "crop_outside", "exact_filter"})
MODE_FEATURES = {mode: _ALL_MODES for mode in MODES}
#: Modes that walk the cells of the trilinear field (cell_lib.glsl): exact by default, or "sampled"
#: (the values at the samples only: core/choices.py EVALUATIONS).
CELL_MODES = EVALUATED_MODES
for _mode in CELL_MODES:
    MODE_FEATURES[_mode] = _ALL_MODES | {"sampled"}
_MODE_LIBS = {mode: ("cell_lib.glsl",) for mode in CELL_MODES}
MODE_FEATURES["composite"] = _ALL_MODES | {"preintegrated", "skipping", "shading", "gradient_opacity", "bricked",
                                          "proxy_start"}
#: Multi-channel volumes (channels2 .. channels4: that many channels) and label maps (labels, label_smooth: the
#: indicator boundary, labels_only: no scalar channel), all in mixture_lib.glsl and compiled in only for an object
#: that has them. Composite mixes them per sample; MIP / MinIP take each channel's extremum (sampled evaluation).
CHANNEL_FEATURES = ("channels2", "channels3", "channels4")
LABEL_FEATURES = ("labels", "label_smooth", "labels_only")
MIXTURE_FEATURES = frozenset(CHANNEL_FEATURES + LABEL_FEATURES)
#: What a mixture cannot be combined with: one value per sample (pre-integration, skipping's occupancy, the
#: gradient of shading and gradient opacity) or one texture split in bricks.
_SCALAR_ONLY = frozenset({"preintegrated", "skipping", "shading", "gradient_opacity", "bricked", "proxy_start"})
MODE_FEATURES["composite"] = MODE_FEATURES["composite"] | MIXTURE_FEATURES
for _mode in ("mip", "minip"):
    MODE_FEATURES[_mode] = MODE_FEATURES[_mode] | frozenset(CHANNEL_FEATURES)
_FEATURE_LIBS = {"preintegrated": "preint_lib.glsl", "skipping": "skipping_lib.glsl",
                 "scene_depth": "scene_depth_lib.glsl", "gradient_opacity": "gradient_opacity_lib.glsl",
                 "proxy_start": "proxy_lib.glsl", "clipping": "clip_lib.glsl",
                 **{f: "mixture_lib.glsl" for f in MIXTURE_FEATURES}}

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
    if "crop_outside" in features and "clipping" not in features:
        raise ValueError("the 'crop_outside' feature needs 'clipping' (it reads the crop box)")
    if unknown:
        raise ValueError(f"features {sorted(unknown)} are not available in mode {mode!r}; "
                         f"available: {', '.join(sorted(allowed)) or 'none'}")
    _check_mixture(mode, set(features))
    return (mode, tuple(sorted(set(features))))


def _check_mixture(mode: str, features: set) -> None:
    """Channel and label features: one channel count, label options with labels, nothing scalar-only, and MIP /
    MinIP of channels sampled (the exact cell walk follows one field)."""
    mixture = features & MIXTURE_FEATURES
    if not mixture:
        return
    if len(features & set(CHANNEL_FEATURES)) > 1:
        raise ValueError(f"one channel count per program, got {sorted(features & set(CHANNEL_FEATURES))}")
    if features & {"label_smooth", "labels_only"} and "labels" not in features:
        raise ValueError("'label_smooth' and 'labels_only' need the 'labels' feature")
    if features & _SCALAR_ONLY:
        raise ValueError(f"features {sorted(features & _SCALAR_ONLY)} follow one scalar field and cannot be combined "
                         f"with {sorted(mixture)}")
    if mode in ("mip", "minip") and "sampled" not in features:
        raise ValueError(f"{mode} of several channels needs the 'sampled' evaluation")


def glsl_source(name: str) -> str:
    return (_DIR / name).read_text(encoding="utf-8")


def link_fragment(features, march_name: str, march_text: str, mode_libs=()) -> str:
    """A fragment stage: libraries, the mode's own libraries, feature libraries, one mode's phases, the march
    loop and main.

    Also links the benchmark-only modes of tools/bench, which are not in this folder.
    """
    names = list(_LIBS) + list(mode_libs) + list(dict.fromkeys(_FEATURE_LIBS[f] for f in features
                                                             if f in _FEATURE_LIBS))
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
    if manual_filter or "exact_filter" in features:
        out["VOLRAY_MANUAL_FILTER"] = "1"
    out.update({"VOLRAY_" + f.upper(): "1" for f in features})
    if "crop_outside" in features:
        out["VOLRAY_CROP_FACE_TOLERANCE"] = repr(CROP_FACE_TOLERANCE)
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
    _mixture_samplers(info, features)
    info.vertex_in(0, "VEC2", "pos")
    info.fragment_out(0, "VEC4", "out_color")
    info.fragment_out(1, "VEC4", "out_aux")
    for name, value in {**defines(key, manual_filter=not hardware_filtering()), **(extra_defines or {})}.items():
        info.define(name, value)
    info.vertex_source(glsl_source("fullscreen_vert.glsl"))
    info.fragment_source(fragment_source(key) if fragment is None else fragment)
    return info


def _mixture_samplers(info, features) -> None:
    """Channels 1 .. 3 and their LUTs (slots 7 .. 12), the label volume and its table (13, 14)."""
    extra = next((int(f[-1]) - 1 for f in features if f in CHANNEL_FEATURES), 0)
    for k in range(1, extra + 1):
        info.sampler(6 + k, "FLOAT_3D", f"channel{k}_tx")
        info.sampler(9 + k, "FLOAT_1D", f"channel_lut{k}_tx")
    if "labels" in features:
        info.sampler(13, "FLOAT_3D", "label_tx")
        info.sampler(14, "FLOAT_2D", "label_table_tx")


def _helper_program(name: str, build_info):
    """A program of the passes around the ray caster, compiled once and cached until ``free_shaders()``."""
    import gpu

    shader = _cache.get(name)
    if shader is None:
        shader = gpu.shader.create_from_info(build_info(gpu))
        _cache[name] = shader
    return shader


def _world_pass_info(gpu, name: str, varying: str, inputs, push_constants, output: str, vertex: str, fragment: str):
    """Create-info of a rasterised world-space pass: vertex inputs, one smooth varying, one colour output."""
    iface = gpu.types.GPUStageInterfaceInfo(name)
    iface.smooth("VEC3", varying)
    info = gpu.types.GPUShaderCreateInfo()
    for kind, constant in push_constants:
        info.push_constant(kind, constant)
    for slot, (kind, attribute) in enumerate(inputs):
        info.vertex_in(slot, kind, attribute)
    info.vertex_out(iface)
    info.fragment_out(0, "VEC4", output)
    info.vertex_source(glsl_source(vertex))
    info.fragment_source(glsl_source(fragment))
    return info


def get_proxy_shader():
    """The object-order skipping pass: proxy faces in, nearest face's world position out."""
    return _helper_program("proxy", lambda gpu: _world_pass_info(
        gpu, "volray_proxy_iface", "world_pos", [("VEC3", "pos")], [("MAT4", "view_projection")], "out_hit",
        "proxy_vert.glsl", "proxy_frag.glsl"))


def get_mesh_shader():
    """Opaque meshes: world-space triangles and normals in, studio-lit base colour out (mesh_*.glsl). Push
    constants: ``view_dir`` the world direction towards the camera (the headlight), ``shading.y`` the ambient."""
    return _helper_program("mesh", lambda gpu: _world_pass_info(
        gpu, "volray_mesh_iface", "world_normal", [("VEC3", "pos"), ("VEC3", "normal")],
        [("MAT4", "view_projection"), ("VEC4", "base_color"), ("VEC4", "view_dir"), ("VEC4", "shading")],
        "out_color", "mesh_vert.glsl", "mesh_frag.glsl"))


def get_blit_shader():
    """A full-screen copy of a colour texture (GPU compositing of several volumes, volumes over meshes)."""

    def build(gpu):
        info = gpu.types.GPUShaderCreateInfo()
        info.sampler(0, "FLOAT_2D", "frame_tx")
        info.vertex_in(0, "VEC2", "pos")
        info.fragment_out(0, "VEC4", "out_color")
        info.vertex_source(glsl_source("fullscreen_vert.glsl"))
        info.fragment_source(glsl_source("blit_frag.glsl"))
        return info

    return _helper_program("blit", build)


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
