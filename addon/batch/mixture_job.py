"""The channels and the label map of a batch job (``--channels``, one ``--tf`` per channel, ``--labels``,
``--label-smooth``): planned from the files before any frame, applied to the job's object, recorded in the EXR.

Channels, in order: VOLUME's own (its components for a multi-component NRRD / MetaImage), then the ``--channels``
items (more grids of a .vdb VOLUME, else files of VOLUME's shape, each with its components). Channels must also
share VOLUME's placement (index-to-world transform, ``core.channels.check_channels``); the grids of one VDB file that
share a transform are read onto the union of their active boxes (``io.vdb.shared_box``), so they always fit. With
``--labels`` the last channel is the label map and the others its scalar channels; each scalar channel takes one
``--tf`` in order, or none takes any (each gets the default ramp over its own data). Counts, shapes and placements
that do not fit are usage errors (exit status 2), unreadable files and tables input errors (exit status 1).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from ..io import tf_json
from .args import BatchUsageError
from .errors import InputError

__all__ = ["plan_channels", "mixture_hash", "mixture_metadata", "apply_mixture"]


def _read(path, options):
    from ..io.errors import VolumeReadError
    from ..io.formats import read_volume

    try:
        return read_volume(path, **options)
    except (VolumeReadError, OSError) as exc:
        raise InputError(f"cannot read {path}: {exc}") from None


def _components(name, path, options, volume) -> list:
    parts = getattr(volume, "all_channels", (volume.array,))
    names = [name] if len(parts) == 1 else [f"{name} {k + 1}" for k in range(len(parts))]
    return [{"name": n, "path": path, "options": options, "component": k, "array": a,
             "placement": volume.index_to_object} for k, (n, a) in enumerate(zip(names, parts))]


def _listed_channels(args, first: Path, options: dict, read_options) -> list:
    """The ``--channels`` items as channel entries (each read once: errors before any frame)."""
    out = []
    is_vdb = first.name.lower().endswith(".vdb")
    for item in args.channels:
        if is_vdb:
            grid_options = {**options, "grid": item}
            out += _components(item, "", grid_options, _read(first, grid_options))
        else:
            path = Path(item).expanduser().absolute()
            if not path.is_file():
                raise InputError(f"cannot read the channel {item}: the file does not exist")
            more = read_options(args, path)
            out += _components(path.name, str(path), more, _read(path, more))
    return out


def _label_table(spec):
    from ..io.color_tables import ColorTableError, read_color_table

    try:
        table = read_color_table(spec)
    except ColorTableError as exc:
        raise InputError(f"cannot use the colour table: {exc}") from None
    return {"table": str(Path(spec).absolute()), "entries": [[e.value, e.name, *e.colour, e.opacity, e.visible]
                                                             for e in table.entries]}


def _channel_tfs(args, channels, load_tf) -> list:
    tfs = list(getattr(args, "tfs", [args.tf] if args.tf else []))
    if tfs and len(tfs) != len(channels):
        raise BatchUsageError(f"--tf given {len(tfs)} time(s) for {len(channels)} channel(s) "
                              f"({', '.join(c['name'] for c in channels)}): give one per channel, in channel order, "
                              "or none for the default ramps")
    out = []
    for k, channel in enumerate(channels):
        one = _OneTf(tfs[k] if tfs else None, args.window)
        out.append(load_tf(one, _Array(channel["array"])))
    return out


class _OneTf:
    """The two attributes ``job._load_tf`` reads, for one channel's ``--tf``."""

    def __init__(self, tf, window):
        self.tf, self.window = tf, window


class _Array:
    def __init__(self, array):
        self.array = array


def plan_channels(args, first: Path, options: dict, volume, sequence, read_options, load_tf) -> tuple:
    """``(channels, labels)`` of a job: per channel a dict (``name``, ``path`` ('' = VOLUME's file), ``options``,
    ``component``, ``tf_json``), empty for a scalar job; ``labels`` the table's entries and ``smooth``, or None."""
    from ..core.channels import ChannelError, check_channels

    listed = list(getattr(args, "channels", []) or [])
    own = _components(first.name, "", options, volume)
    if listed and sequence is not None and not first.name.lower().endswith(".vdb"):
        raise BatchUsageError("--channels files do not follow a numbered sequence; render a single VOLUME file "
                              "with them (VDB grids of a sequence do follow it)")
    channels = own + _listed_channels(args, first, options, read_options)
    labels_spec = getattr(args, "labels", None)
    if len(channels) == 1 and not labels_spec:
        if len(getattr(args, "tfs", [])) > 1:
            raise BatchUsageError(f"--tf given {len(args.tfs)} times for 1 channel ({first.name})")
        return [], None
    try:
        check_channels([c["array"] for c in channels], [c["name"] for c in channels],
                       [c["placement"] for c in channels])
    except ChannelError as exc:
        raise BatchUsageError(str(exc)) from None
    scalars = channels[:-1] if labels_spec else channels
    for channel, tf in zip(scalars, _channel_tfs(args, scalars, load_tf)):
        channel["tf_json"] = tf_json.to_json(tf)
    labels = None
    if labels_spec:
        labels = {**_label_table(labels_spec), "smooth": bool(getattr(args, "label_smooth", False))}
        channels[-1]["tf_json"] = ""
    return [{k: v for k, v in c.items() if k not in ("array", "placement")} for c in channels], labels


def mixture_hash(channels, labels) -> str:
    """One hash of every channel's TF and the label table (the EXR's ``tf_hash`` of a mixture job)."""
    text = json.dumps([[c["tf_json"] for c in channels], labels], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def mixture_metadata(job) -> dict:
    """The EXR header entries of a mixture job: the channels (name and source), their TFs, the label map."""
    if not job.channels and job.labels is None:
        return {}
    meta = {"channels": "; ".join(f"{c['name']} ({Path(c['path']).name if c['path'] else 'VOLUME'}"
                                  f"{', grid ' + c['options']['grid'] if c['options'].get('grid') else ''}"
                                  f"{', component ' + str(c['component'] + 1) if c['component'] else ''})"
                                  for c in job.channels) or "VOLUME",
            "channel_tfs": json.dumps([c["tf_json"] for c in job.channels if c["tf_json"]])}
    if job.labels is not None:
        meta.update(labels=Path(job.labels["table"]).name, label_boundary="smooth" if job.labels["smooth"]
                    else "nearest", label_channel=str(max(len(job.channels), 1)))
    return meta


def apply_mixture(obj, job) -> None:
    """Fill the job object's channel list and label table (bpy: the blender layer's setters)."""
    from ..blender.mixture_setup import ChannelSpec, fill_channels, fill_label_table
    from ..core.labels import LabelEntry, LabelTable

    m = obj.volray.mixture
    fill_channels(m, [ChannelSpec(c["name"], c["path"], c["options"] if (c["path"] or c["options"] != job.read_options)
                                  else {}, c["component"], c["tf_json"]) for c in job.channels])
    if job.labels is None:
        return
    entries = tuple(LabelEntry(int(v), name, (r, g, b), float(op), bool(vis))
                    for v, name, r, g, b, op, vis in job.labels["entries"])
    fill_label_table(m, LabelTable(entries), job.labels["table"])
    m.label_map = True
    m.label_channel = max(len(job.channels), 1)
    m.label_boundary = "smooth" if job.labels["smooth"] else "nearest"
