"""Filling an object's channel list and label table (``obj.volray.mixture``) from plain values: the importer, the
batch command and the panel's colour-table operator share these (bpy glue)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

from ..core.channels import check_channels

__all__ = ["ChannelSpec", "fill_channels", "fill_label_table", "checked_specs"]


@dataclass(frozen=True)
class ChannelSpec:
    """One channel: a component of a file (``source_path`` empty: the object's own file, ``read_options`` empty:
    the object's options), its TF JSON (empty: the default ramp) and the name the panel shows."""

    name: str
    source_path: str = ""
    read_options: dict = field(default_factory=dict)
    component: int = 0
    tf_json: str = ""


def checked_specs(specs, arrays) -> list:
    """The specs, or a ``core.channels.ChannelError`` (a ``ValueError``) when there are more than
    ``MAX_CHANNELS`` or their arrays differ in shape (the message names the files)."""
    check_channels(arrays, [s.name for s in specs])
    return list(specs)


def fill_channels(mixture, specs) -> None:
    """Replace the object's channel list by ``specs`` (one spec: a scalar object, the list stays empty)."""
    mixture.channels.clear()
    if len(specs) < 2:
        return
    for spec in specs:
        channel = mixture.channels.add()
        channel.name = spec.name
        channel.source_path = spec.source_path
        channel.read_options = json.dumps(spec.read_options, sort_keys=True) if spec.read_options else ""
        channel.component = int(spec.component)
        channel.tf_json = spec.tf_json


def fill_label_table(mixture, table, source: str = "") -> None:
    """Replace the label rows by a ``core.labels.LabelTable`` (colours already linear) and remember its file."""
    mixture.labels.clear()
    for entry in table.entries:
        row = mixture.labels.add()
        row.value, row.name = int(entry.value), entry.name
        row.colour = tuple(float(c) for c in entry.colour)
        row.opacity, row.visible = float(entry.opacity), bool(entry.visible)
    mixture.label_table_path = source
