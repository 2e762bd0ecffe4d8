"""CPU mirror of the shader's ``VolrayParams`` uniform block (std140), without bpy.

Every member is a vec4 or mat4, so std140 adds no padding and the ctypes layout below is
the GLSL layout; ``tests/core/test_gpu_params.py`` checks the size against the GLSL source.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np

from ..core.camera import ndc_ray_basis, origin_fraction
from ..core.clipping import MAX_CLIP_PLANES, texture_cuts

__all__ = ["EARLY_TERMINATION_RANGE", "STEP_VOXELS_MIN", "VolrayParams", "MarchSettings", "pack_params"]

Vec4 = ctypes.c_float * 4
Mat4 = ctypes.c_float * 16


class VolrayParams(ctypes.Structure):
    _fields_ = [
        ("origin_ws", Vec4),
        ("origin_ws_dx", Vec4),
        ("origin_ws_dy", Vec4),
        ("dir_origin", Vec4),
        ("dir_dx", Vec4),
        ("dir_dy", Vec4),
        ("origin_tx", Vec4),
        ("origin_tx_dx", Vec4),
        ("origin_tx_dy", Vec4),
        ("dir_tx", Vec4),
        ("dir_tx_dx", Vec4),
        ("dir_tx_dy", Vec4),
        ("world_to_texture", Mat4),
        ("value_map", Vec4),
        ("lut_map", Vec4),
        ("march", Vec4),
        ("frame", Vec4),
        ("mode_params", Vec4),
        ("macro", Vec4),
        ("ndc_to_world", Mat4),
        ("occupied_lo", Vec4),
        ("occupied_hi", Vec4),
        ("volume_size", Vec4),
        ("brick_scale", Vec4),
        ("brick_offset", Vec4),
        ("brick_lo", Vec4),
        ("brick_hi", Vec4),
        ("clip_planes", Vec4 * MAX_CLIP_PLANES),
        ("clip_box", Mat4),
        ("channel_maps", Vec4 * 4),
        ("label_map", Vec4),
    ]


#: Smallest step the renderer takes, in voxels of the smallest spacing (the render property's minimum and the
#: batch command's --step check). Rays still take at most ``max_steps`` segments: a tiny step may cut them short.
STEP_VOXELS_MIN = 0.001
#: Early-termination opacities accepted; 1 is off (exact). The colour lost behind a ray is at most 1 - value.
EARLY_TERMINATION_RANGE = (0.5, 1.0)


@dataclass(frozen=True)
class MarchSettings:
    """How rays are marched; step in world units (the caller converts voxels to world)."""

    step_world: float
    jitter: bool = False
    jitter_seed: int = 0
    early_termination: float = 1.0 - 0.5 / 255.0
    max_steps: int = 60000
    depth_threshold: float = 0.5
    isovalue: float = 0.0
    ambient: float = 0.3


def _vec4(values) -> Vec4:
    v = list(float(x) for x in values) + [0.0] * (4 - len(values))
    return Vec4(*v)


def _mat4(matrix: np.ndarray) -> Mat4:
    # GLSL matrices are column-major: flatten the transpose of the row-major numpy matrix.
    return Mat4(*np.asarray(matrix, dtype=np.float64).T.ravel().tolist())


def pack_params(view, projection, width, height, texture_to_world, value_map, lut_domain, lut_size,
                march: MarchSettings, macro_cell=(8, 8, 8), gradient_floor=0.0, preint_size=0,
                occupied_bounds=((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)), gradient_max=1.0, volume_size=(1, 1, 1),
                brick_map=((1.0, 1.0, 1.0), (0.0, 0.0, 0.0)),
                brick_box=((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)), clipping=None, channel_maps=(),
                label_map=(1.0, 0.0, 1.0)) -> VolrayParams:
    """Fill the uniform block for one volume and one camera (all inputs float64).

    ``value_map`` is ``(scale, offset)`` from stored texel to data units; ``lut_domain`` is
    ``(lo, hi)`` in data units. The shader works in stored units (``data = stored * scale + offset``): every
    uniform given in data units (window, isovalue, gradient scales) is converted here, in float64, so the float32
    shader never sees subnormal, huge or offset values (docs/CONVENTIONS.md, "Storage"). The LUT width is floored
    so a zero-width window is a step. ``clipping`` (``core.clipping.Clipping``, world space) is mapped to texture
    space here, as the reference maps it (``core.clipping.texture_cuts``); the shader reads it with the 'clipping'
    feature only. ``channel_maps``: ``(value_map, lut_domain, lut_size)`` of channels 1 .. 3 (each converted to its own
    stored units like channel 0's); ``label_map``: ``(scale, offset, rows)``, table row = stored * scale + offset.
    """
    if march.step_world <= 0 or not np.isfinite(march.step_world):
        raise ValueError(f"step must be a positive finite world length, got {march.step_world}")
    if not 1 <= march.max_steps <= 65000:
        raise ValueError(f"max_steps must be in [1, 65000] (llvmpipe stops loops at 65535), got {march.max_steps}")
    basis = ndc_ray_basis(view, projection)
    scale, offset = float(value_map[0]), float(value_map[1])

    def stored(value):  # data units -> the shader's (stored) units
        return (float(value) - offset) / scale

    lo, hi = stored(lut_domain[0]), stored(lut_domain[1])
    width_floor = max(hi - lo, 1e-30 * max(1.0, abs(lo), abs(hi)))
    p = VolrayParams()
    _pack_rays(p, basis, np.asarray(texture_to_world, dtype=np.float64))
    p.value_map = _vec4((1.0, 0.0, lut_size))  # the shader's value = stored texel (its unit and origin above)
    p.lut_map = _vec4((lo, 1.0 / width_floor, preint_size))
    p.march = _vec4((march.step_world, 1.0 if march.jitter else 0.0, march.early_termination, march.max_steps))
    p.frame = _vec4((width, height, march.jitter_seed, march.depth_threshold))
    p.mode_params = _vec4((stored(march.isovalue), march.ambient, gradient_floor / scale, gradient_max / scale))
    p.macro = _vec4(tuple(float(c) for c in macro_cell))
    p.ndc_to_world = _mat4(np.linalg.inv(np.asarray(projection, dtype=np.float64) @ np.asarray(view, dtype=np.float64)))
    p.occupied_lo = _vec4(occupied_bounds[0])
    p.occupied_hi = _vec4(occupied_bounds[1])
    p.volume_size = _vec4(tuple(float(n) for n in volume_size))
    p.brick_scale, p.brick_offset = _vec4(brick_map[0]), _vec4(brick_map[1])
    p.brick_lo, p.brick_hi = _vec4(brick_box[0]), _vec4(brick_box[1])
    planes, box = texture_cuts(clipping, texture_to_world)
    p.clip_planes = (Vec4 * MAX_CLIP_PLANES)(*(_vec4(plane) for plane in planes))
    p.clip_box = _mat4(box)
    maps = [_vec4(())] + [_vec4(_channel_map(*m)) for m in channel_maps]
    p.channel_maps = (Vec4 * 4)(*(maps + [_vec4(())] * (4 - len(maps))))
    p.label_map = _vec4(label_map)
    return p


def _pack_rays(p, basis, texture_to_world) -> None:
    """The rays, affine in NDC, in float64: their origin (t = 0) where the central ray passes the volume's centre
    (``camera.origin_fraction`` mu; ``origin_ws.w`` = mu, so the near plane is at ``t = -mu |far - near|``), in
    world and texture space, and the direction far - near in both. The shader then never multiplies a point by
    a matrix in float32, and t stays small across the volume."""
    world_to_texture = np.linalg.inv(texture_to_world)
    mu = origin_fraction(basis, (texture_to_world @ np.array([0.5, 0.5, 0.5, 1.0]))[:3])
    origin = [n + mu * d for n, d in zip(basis.near, basis.direction, strict=True)]
    linear = world_to_texture[:3, :3]
    origin_tx = [linear @ origin[0] + world_to_texture[:3, 3], linear @ origin[1], linear @ origin[2]]
    dir_tx = [linear @ d for d in basis.direction]
    p.origin_ws, p.origin_ws_dx, p.origin_ws_dy = _vec4((*origin[0], mu)), _vec4(origin[1]), _vec4(origin[2])
    p.dir_origin, p.dir_dx, p.dir_dy = (_vec4(b) for b in basis.direction)
    p.origin_tx, p.origin_tx_dx, p.origin_tx_dy = (_vec4(b) for b in origin_tx)
    p.dir_tx, p.dir_tx_dx, p.dir_tx_dy = (_vec4(b) for b in dir_tx)
    p.world_to_texture = _mat4(world_to_texture)


def _channel_map(value_map, lut_domain, lut_size):
    """A channel's window in its own stored units (as channel 0's ``lut_map``): lo, 1 / width (floored), size."""
    scale, offset = float(value_map[0]), float(value_map[1])
    lo, hi = ((float(v) - offset) / scale for v in lut_domain)
    return lo, 1.0 / max(hi - lo, 1e-30 * max(1.0, abs(lo), abs(hi))), float(lut_size)
