"""Draw items of multi-channel volumes and label maps (the shader's mixture features, mixture_lib.glsl). No bpy.

One object's visible channels (up to ``core.channels.MAX_CHANNELS``) and its label map become one draw item: the
first visible channel is the item's volume and LUT as for a scalar volume, channels 1 .. 3 ride along in
``item.channels``, each a texture of its own stored by its own plan (``core.texture_formats``: an 8-bit channel in
R8 beside a float channel in R32F) with its own LUT; the labels are a texture read with texelFetch and a 256-wide
table of rows. A hidden channel is not uploaded or sampled at all, and an object with one channel and no labels
gets a plain scalar item (no mixture code in its program).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.channels import check_channels
from ..core.labels import LABEL_TABLE_WIDTH
from . import textures
from .draw_items import Limits, prepare_items
from .resource_cache import Uncached

__all__ = ["GpuLabels", "upload_label_table", "prepare_mixture_items", "mixture_features", "bind_mixture_samplers",
           "mixture_params"]


@dataclass
class GpuLabels:
    """A label volume on the GPU (exact texels) and its table of rows (``core.labels.LabelRows``)."""

    volume: textures.GpuVolume
    table: object
    lo: int
    rows: int
    smooth: bool = False


def upload_label_table(rows: np.ndarray):
    """RGBA32F 2D texture, ``LABEL_TABLE_WIDTH`` wide: row ``i`` of the table at texel ``(i % 256, i // 256)``."""
    import gpu

    n = len(rows)
    height = -(-n // LABEL_TABLE_WIDTH)
    data = np.zeros((height * LABEL_TABLE_WIDTH, 4), np.float32)
    data[:n] = rows
    return gpu.types.GPUTexture((LABEL_TABLE_WIDTH, height), format="RGBA32F",
                                data=gpu.types.Buffer("FLOAT", data.size, data.ravel()))


def mixture_features(channel_count: int, labels: bool = False, smooth: bool = False, labels_only: bool = False):
    """The shader features of an object with ``channel_count`` visible channels and maybe a label map."""
    features = [f"channels{channel_count}"] if channel_count > 1 else []
    if labels:
        features += ["labels"] + (["label_smooth"] if smooth else []) + (["labels_only"] if labels_only else [])
    return tuple(features)


def prepare_mixture_items(channels, texture_to_world, *, step_world: float, voxel_size: float, mode="composite",
                          labels=None, clipping=None, data_keys=None, limits: Limits = Limits(), resources=None,
                          warnings=None, name="volume", evaluation="exact") -> list:
    """Draw items for one object's visible channels ``[(array, tf), ...]`` and label map ``(array,
    core.labels.LabelRows, smooth)`` or None. Channels of different shapes (labels included) are a
    ``core.channels.ChannelError``; a mixture must fit one texture per channel (no bricks, no downsampling)."""
    resources = Uncached() if resources is None else resources
    arrays = [a for a, _ in channels] + ([labels[0]] if labels is not None else [])
    check_channels(arrays)
    if not channels and labels is None:
        return []
    if labels is not None and mode != "composite":
        raise ValueError(f"a label map renders in composite mode, not {mode!r}")
    keys = list(data_keys) if data_keys is not None else [None] * len(arrays)
    if labels is not None and warnings is not None and labels[1].missing:
        warnings.append(labels[1].warning(f"{name}: labels"))
    _check_fits(arrays, limits, name)
    features = list(mixture_features(len(channels), labels is not None, labels is not None and labels[2],
                                     not channels))
    if mode in ("mip", "minip") and (len(channels) > 1 or evaluation == "sampled"):
        features.append("sampled")  # the exact cell walk follows one field
    primary, tf = (channels[0] if channels else (labels[0], None))
    tf = tf if tf is not None else _label_only_tf()
    (item,) = prepare_items(primary, texture_to_world, tf, step_world=step_world, voxel_size=voxel_size, mode=mode,
                            features=tuple(features), data_key=keys[0], limits=limits, resources=resources,
                            warnings=warnings, name=name, clipping=clipping)
    item.channels = tuple(_channel(array, tf, key, voxel_size, resources, warnings, f"{name} channel {k + 2}")
                          for k, ((array, tf), key) in enumerate(zip(channels[1:], keys[1:len(channels)],
                                                                      strict=True)))
    if labels is not None:
        item.labels = _labels(labels, keys[-1], resources, warnings, name)
    return [item]


def _label_only_tf():
    """A label map shown alone still binds a LUT (the program declares it); nothing reads it."""
    from ..core.transfer_function import TransferFunction

    return TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (1.0, 0.0)))


def _check_fits(arrays, limits: Limits, name):
    limit = limits.max_texture_size
    if max(arrays[0].shape) > limit:
        raise ValueError(f"{name}: {arrays[0].shape[::-1]} voxels exceed the texture limit ({limit}); multi-channel "
                         f"volumes and label maps are drawn from one texture per channel (no bricks)")


def _channel(array, tf, data_key, voxel_size, resources, warnings, name):
    from .draw_items import _storage_plan

    tf_key = (tf.content_hash() if hasattr(tf, "content_hash") else id(tf), voxel_size)
    lut = resources.cached("lut", tf_key, lambda: tf.bake(voxel_size=voxel_size))
    plan = _storage_plan(array, data_key, resources, warnings, name)
    return resources.gpu_volume(data_key, array, plan), resources.gpu_lut(tf_key, lambda: lut)


def _labels(labels, data_key, resources, warnings, name):
    from ..core.texture_formats import plan_for_array

    array, rows, smooth = labels
    plan = plan_for_array(array)
    if plan.texture_format == "R32F" and plan.max_error:
        raise ValueError(f"{name}: labels beyond 2^24 cannot be stored exactly")
    volume = resources.gpu_volume(data_key, array, plan)
    table = resources.cached("label_table", (data_key, rows.lo, rows.table.tobytes()),
                             lambda: upload_label_table(rows.table))
    return GpuLabels(volume, table, rows.lo, len(rows.table), bool(smooth))


def bind_mixture_samplers(shader, item) -> None:
    for k, (volume, lut) in enumerate(item.channels, start=1):
        shader.uniform_sampler(f"channel{k}_tx", volume.texture)
        shader.uniform_sampler(f"channel_lut{k}_tx", lut.texture)
    if item.labels is not None and "labels" in item.features:
        shader.uniform_sampler("label_tx", item.labels.volume.texture)
        shader.uniform_sampler("label_table_tx", item.labels.table)


def mixture_params(item) -> dict:
    """``pack_params`` keyword arguments of an item's channels and labels (none for a scalar item)."""
    out = {}
    if item.channels:
        out["channel_maps"] = tuple(((v.scale, v.offset), lut.domain, lut.size) for v, lut in item.channels)
    if item.labels is not None:
        lab = item.labels
        out["label_map"] = (lab.volume.scale, lab.volume.offset - lab.lo, float(lab.rows))
    return out
