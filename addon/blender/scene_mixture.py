"""An object's channels and label map (``obj.volray.mixture``) as arrays, TFs and label rows, and the mixture draw
items of ``render.mixture`` made from them (bpy glue, below ``scene_volumes``, whose ``_draw_items`` calls it).

Channel 1 is the object's own file when the channel list is empty; every channel is drawn on the object's grid (its
own file's geometry), and channels of another shape are an error naming both. Hidden channels are not read. A label
value without a table row is drawn in the fallback colour and named in the session's scene warnings.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..core.channels import MAX_CHANNELS, ChannelError, check_channels
from ..core.choices import MIXTURE_MODES
from ..core.labels import LabelEntry, LabelError, LabelTable, label_rows, label_values
from ..render import mixture
from . import scene_sources, session
from .scene_sources import SceneVolumeError

__all__ = ["ResolvedChannel", "ObjectMixture", "uses_mixture", "label_table", "resolve_mixture",
           "mixture_draw_items"]


@dataclass
class ResolvedChannel:
    name: str
    array: np.ndarray
    key: tuple
    tf: object


@dataclass
class ObjectMixture:
    """What one object draws: its visible scalar channels and its label map ``(array, LabelRows, smooth)``."""

    channels: list
    labels: tuple | None = None
    label_key: tuple | None = None

    def single_channel(self):
        """``(array, data key, tf)`` when exactly one scalar channel and no labels are drawn, else None."""
        if self.labels is None and len(self.channels) == 1:
            (c,) = self.channels
            return c.array, c.key, c.tf
        return None

    def classifies(self, voxel_size: float) -> list:
        """``(array, classify)`` per channel through the GPU's own table (the float64 reference's input)."""
        return [(c.array, c.tf.bake(voxel_size=voxel_size).lookup) for c in self.channels]


def uses_mixture(settings) -> bool:
    """Whether an object draws through the mixture path (a channel list or a label map)."""
    m = settings.mixture
    return len(m.channels) > 0 or m.label_map


def label_table(m) -> LabelTable:
    """The panel's label rows as a ``core.labels.LabelTable``."""
    return LabelTable(tuple(LabelEntry(int(row.value), row.name, tuple(float(c) for c in row.colour),
                                       float(row.opacity), bool(row.visible)) for row in m.labels))


def _owner(obj, index: int) -> str:
    return f"{obj.name} channel {index + 1}"


def _channel_array(sv, index: int, channel):
    """``(array, data key, index_to_object)`` of a channel entry (``None``: the object's own volume)."""
    if channel is None or not (channel.source_path or channel.read_options):
        key, volume = sv.key, sv.volume  # the object's own file, read already
    else:
        settings = sv.obj.volray
        key, volume = scene_sources.read_source(sv.obj, channel.source_path or settings.source_path,
                                                channel.read_options or settings.read_options, sv.frame,
                                                _owner(sv.obj, index))
    component = 0 if channel is None else int(channel.component)
    parts = getattr(volume, "all_channels", (volume.array,))
    if component >= len(parts):
        raise SceneVolumeError(f"{_owner(sv.obj, index)}: component {component + 1} asked for, but its file has "
                               f"{len(parts)}; set the channel's Component to 0 .. {len(parts) - 1}")
    return parts[component], (key if component == 0 else (key, "component", component)), volume.index_to_object


def _channel_tf(sv, index: int, channel, array, key):
    """The channel's TF (tree, JSON or the default ramp over its data), its window replaced when asked."""
    default = lambda: scene_sources.default_tf(array, key)
    if channel is None:
        return scene_sources.settings_tf(sv.obj.volray, sv.obj.name, default)
    tf = scene_sources.settings_tf(channel, _owner(sv.obj, index), default)
    if channel.use_window:
        if not channel.window_max >= channel.window_min:
            raise SceneVolumeError(f"{_owner(sv.obj, index)}: its window {channel.window_min:g} .. "
                                   f"{channel.window_max:g} is reversed; set Min <= Max")
        tf = replace(tf, domain=(float(channel.window_min), float(channel.window_max)))
    return tf


def _labels(sv, array, key, warnings):
    m = sv.obj.volray.mixture
    try:
        present = session.current().resources.cached("label_values", key, lambda: label_values(array))
    except LabelError as exc:
        raise SceneVolumeError(f"{sv.obj.name}: its label map cannot be drawn: {exc}; turn Label Map off or pick "
                               "the channel that holds the labels") from exc
    table = label_table(m)
    values = [e.value for e in table.entries]
    twice = sorted({v for v in values if values.count(v) > 1})
    if twice and warnings is not None:
        warnings.append(f"{sv.obj.name}: label value(s) {', '.join(map(str, twice))} are listed more than once in "
                        "the label table; the last row of each is used")
    return array, label_rows(table, present, ref_length=sv.world_voxel), m.label_boundary == "smooth"


def resolve_mixture(sv, warnings=None) -> ObjectMixture:
    """Read the object's visible channels and its label map (``sv``: ``scene_volumes.SceneVolume`` of the object)."""
    m = sv.obj.volray.mixture
    entries = list(m.channels) or [None]
    if len(entries) > MAX_CHANNELS:
        raise SceneVolumeError(f"{sv.obj.name}: {len(entries)} channels; an object holds at most {MAX_CHANNELS}, "
                               "remove some")
    label_index = int(m.label_channel) - 1 if m.label_map else None
    if label_index is not None and label_index >= len(entries):
        raise SceneVolumeError(f"{sv.obj.name}: Label Channel is {label_index + 1}, but the object has "
                               f"{len(entries)} channel(s); choose one of them")
    out, names, arrays, placements = ObjectMixture([]), [], [], []
    for index, entry in enumerate(entries):
        if entry is not None and not entry.visible:
            continue
        if label_index is not None and index != label_index and not m.label_over_scalar:
            continue
        array, key, placement = _channel_array(sv, index, entry)
        names.append(entry.name if entry is not None and entry.name else _owner(sv.obj, index))
        arrays.append(array)
        placements.append(placement)
        if index == label_index:
            out.labels, out.label_key = _labels(sv, array, key, warnings), key
        else:
            out.channels.append(ResolvedChannel(names[-1], array, key, _channel_tf(sv, index, entry, array, key)))
    try:
        if arrays:
            check_channels(arrays, names, placements)  # a file moved or rescaled would be drawn at the wrong place
    except ChannelError as exc:
        raise SceneVolumeError(f"{sv.obj.name}: {exc}; give every channel a file of the same grid") from exc
    return out


def _check_mode(obj, mix: ObjectMixture) -> None:
    mode = obj.volray.mode
    if mix.labels is not None and mode != "composite":
        raise SceneVolumeError(f"{obj.name}: a label map renders in Composite mode, not {mode!r}; set the mode to "
                               "Composite or turn Label Map off")
    if len(mix.channels) > 1 and mode not in MIXTURE_MODES:
        raise SceneVolumeError(f"{obj.name}: several channels render in {', '.join(MIXTURE_MODES)} mode, not "
                               f"{mode!r}; change the mode or hide all channels but one")


def _left_out(obj, render_settings, warnings) -> None:
    """What a mixture does not do (one scalar field's gradient, occupancy, pre-integration table), said once."""
    asked = [name for name, on in (("gradient shading", obj.volray.shading),
                                   ("pre-integration", render_settings.preintegrated)) if on]
    if asked and warnings is not None:
        warnings.append(f"{obj.name}: {' and '.join(asked)} not applied to a multi-channel volume or label map")


def mixture_draw_items(sv, mix: ObjectMixture, render_settings, step_world, clipping, limits) -> list:
    """The one mixture item of an object's channels and label map (``mix``: ``resolve_mixture``); an empty list
    when every channel is hidden."""
    state = session.current()
    settings = sv.obj.volray
    _check_mode(sv.obj, mix)
    if mix.labels is None and not mix.channels:
        return []
    _left_out(sv.obj, render_settings, state.scene_warnings)
    keys = [c.key for c in mix.channels] + ([mix.label_key] if mix.labels is not None else [])
    try:
        return mixture.prepare_mixture_items(
            [(c.array, c.tf) for c in mix.channels], sv.matrix_world @ sv.volume.texture_to_object,
            step_world=step_world, voxel_size=sv.world_voxel, mode=settings.mode, labels=mix.labels,
            clipping=clipping, data_keys=keys, limits=limits, resources=state.resources,
            warnings=state.scene_warnings, name=sv.obj.name, evaluation=settings.evaluation)
    except ChannelError as exc:
        raise SceneVolumeError(f"{sv.obj.name}: {exc}") from exc
