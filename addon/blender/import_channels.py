"""The channels of an import (bpy glue): a multi-component file's components, more grids of one VDB file, more
files of the same shape. Every channel is read (through the data cache) and their shapes and placements
(index-to-world transforms) checked before the importer makes anything, so channels of different shapes or places
are an error that creates nothing. Grids of one VDB file that share a transform are read onto the union of their
active boxes (``io.vdb.shared_box``), so they always fit."""

from __future__ import annotations

from pathlib import Path

import bpy

from ..core.channels import check_channels
from ..io import formats, sequence_frames
from ..io.errors import VolumeReadError
from . import session
from .mixture_setup import ChannelSpec, checked_specs

__all__ = ["object_grid", "channel_specs", "channel_messages"]


def object_grid(grid, channel_grids):
    """The grid the object itself reads: the first channel grid, which ``grid`` (if given) must name."""
    grids = [g for g in channel_grids if g]
    if not grids:
        return grid
    if grid and grid != grids[0]:
        raise VolumeReadError(f"grid {grid!r} and channel grids {', '.join(grids)} disagree: the first channel grid "
                              "is the object's grid; give one or the other")
    return grids[0]


def _component_specs(name: str, volume, **spec) -> list:
    parts = volume.all_channels
    if len(parts) == 1:
        return [ChannelSpec(name, **spec)]
    return [ChannelSpec(f"{name} {k + 1}", component=k, **spec) for k in range(len(parts))]


def _grid_specs(read_path, grids, read) -> tuple:
    specs, arrays, placements = [], [], []
    for grid in grids:
        options, _settings = read["options_for"](read_path, grid=grid, nonfinite=read["nonfinite"],
                                              memory_budget_bytes=read["memory_budget_bytes"],
                                              downsample=read["downsample"])
        _key, volume = session.current().resources.data_cache.get(read_path, options)
        specs.append(ChannelSpec(grid, read_options=options))
        arrays.append(volume.array)
        placements.append(volume.index_to_object)
    return specs, arrays, placements


def _file_specs(files, read) -> tuple:
    specs, arrays, placements = [], [], []
    for given in files:
        abs_path = bpy.path.abspath(str(given))
        read_path = abs_path if read["frame"] is None else sequence_frames.frame_file(abs_path, *read["frame"])
        raw_options = read["raw_options"] if formats.volume_format(read_path) == "raw" else None
        options, _settings = read["options_for"](read_path, raw_options=raw_options, nonfinite=read["nonfinite"],
                                              memory_budget_bytes=read["memory_budget_bytes"],
                                              downsample=read["downsample"])
        _key, volume = session.current().resources.data_cache.get(read_path, options)
        stored = read["stored"](abs_path, read["relative_path"])
        specs += _component_specs(Path(abs_path).name, volume, source_path=stored, read_options=options)
        arrays += list(volume.all_channels)
        placements += [volume.index_to_object] * len(volume.all_channels)
    return specs, arrays, placements


def channel_specs(read_path, volume, channel_files=(), channel_grids=(), read=None) -> list:
    """The channels of an object whose own file (``read_path``, already read as ``volume``) comes first: its
    components, then ``channel_grids[1:]`` of the same VDB file, then each of ``channel_files`` (all components).
    ``read``: the importer's read settings with its ``options_for`` (``read_options_for``) and ``stored`` (the
    path an object keeps), passed in since the importer calls this module. One spec: a scalar object. Raises
    ``core.channels.ChannelError`` or the readers' errors (``ValueError``, ``OSError``)."""
    grids = [g for g in channel_grids if g]
    first_name = grids[0] if grids else Path(read_path).name
    specs, arrays = _component_specs(first_name, volume), list(volume.all_channels)
    placements = [volume.index_to_object] * len(arrays)
    if grids[1:] or channel_files:
        for more in (_grid_specs(read_path, grids[1:], read), _file_specs(channel_files, read)):
            specs += more[0]
            arrays += more[1]
            placements += more[2]
    check_channels(arrays, [s.name for s in specs], placements)  # shapes and placements (one rule for all)
    return checked_specs(specs, arrays)


def channel_messages(name: str, specs) -> list:
    if len(specs) < 2:
        return []
    return [("INFO", f"VolRay: {name}: {len(specs)} channels ({', '.join(s.name for s in specs)}); set each one's "
                     "TF, window and visibility under Channels on the object panel")]
