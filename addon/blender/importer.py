"""Importing volumes as VolRay objects, as plain Python functions for scripts and batch jobs (bpy glue).

The File > Import operators (``operators/import_volume.py``) call these; so can any script::

    import bpy
    from bl_ext.user_default.volray.addon.blender.importer import import_volume   # in Blender
    # (in a bpy-module process loaded by tools/volray_dev.py: from volray.addon.blender.importer import ...)

    ct = import_volume("/data/head_256x256x113_uint16.raw")                  # layout from the name
    mri = import_volume("/data/knee.raw", raw_options={"shape": (320, 320, 40), "dtype": "int16",
                                                        "byte_order": "big", "spacing": (0.5, 0.5, 3.0)})
    seg = import_volume("/data/seg.nhdr", nonfinite="min")
    smoke = import_volume("/sim/cache/data/fluid_data_0001.vdb", sequence=True)   # follows the scene frame
    surf = import_volume("/data/bunny_ls.vdb", grid="ls_bunny")   # a level set: drawn as its zero isosurface
    brain = import_volume("/data/t1.nii.gz")                                # placed by its sform / qform (RAS+)
    ct2 = import_volume("/data/dicom/", series="1.2.840.113619.2.55.3")      # one series of a DICOM folder
    cells = import_volume("/data/cells.ome.tif", time_index=3)              # a time point of a TIFF hyperstack

Everything that can fail (missing file, bad layout, unknown grid, empty grid, corrupt VDB, over the memory
budget) fails while reading, before any data-block exists, with a :class:`~addon.readers.errors.VolumeReadError`
(a ``ValueError``) or an ``OSError`` whose message says what to fix. Nothing half-made is left behind.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import bpy

from ..io import dicom, formats, raw, sequence_frames, vdb
from ..io import tf_json as tf_json_format
from ..io.errors import VolumeReadError
from ..io.loaded import reading_notes
from ..render import preparation
from . import import_channels, mixture_setup, objects, session

__all__ = ["ImportResult", "VolumeImportWarning", "import_volume", "import_volume_report", "import_volume_steps",
           "read_options_for",
           "use_volray_for_volume_object"]

#: Raw layout keys a caller may give (``raw_options``); anything not given comes from the file name.
RAW_KEYS = ("shape", "dtype", "byte_order", "header_bytes", "spacing", "origin", "gzip")


class VolumeImportWarning(UserWarning):
    """Something the import changed or guessed that the user should know (NaN/Inf replaced, downsampled)."""


@dataclass
class ImportResult:
    """The object made and the messages an operator shows (``level`` is a ``self.report`` type)."""

    object: object
    volume: object
    messages: list = field(default_factory=list)  # [(level, text)]


def _scene_frame(frame):
    if frame is not None:
        return int(frame)
    scene = getattr(bpy.context, "scene", None)
    return int(scene.frame_current) if scene is not None else 1


def _raw_layout(path: Path, raw_options) -> dict:
    """Full raw layout: the caller's values over what the file name says; the voxel type must come from one."""
    given = {} if raw_options is None else dict(vars(raw_options) if isinstance(raw_options, raw.RawOptions)
                                                else raw_options)
    unknown = sorted(set(given) - set(RAW_KEYS))
    if unknown:
        raise VolumeReadError(f"unknown raw option(s) {', '.join(unknown)}; known: {', '.join(RAW_KEYS)}")
    hints = raw.parse_raw_filename(path.name)
    if given.get("dtype") is None and hints.ambiguity:
        raise VolumeReadError(hints.ambiguity)
    missing = [label for key, label in (("shape", "dimensions"), ("dtype", "voxel type"))
               if given.get(key) is None and getattr(hints, key) is None]
    if missing:
        raise VolumeReadError(
            f"{path.name}: a raw file has no header, and neither the options nor the file name give the "
            f"{' and '.join(missing)} (names like head_256x256x113_uint16.raw do); enter them in the import options"
        )
    layout = hints.options(**{k: v for k, v in given.items() if v is not None})  # validates every value
    options = {"shape": list(layout.shape), "dtype": layout.dtype, "byte_order": layout.byte_order,
               "header_bytes": layout.header_bytes, "spacing": list(layout.spacing), "origin": list(layout.origin)}
    if layout.gzip is not None:
        options["gzip"] = layout.gzip
    return options


def read_options_for(read_path, *, raw_options=None, grid=None, nonfinite="zero",
                     memory_budget_bytes=vdb.DEFAULT_MEMORY_BUDGET, downsample=False, series=None,
                     time_index=0) -> tuple[dict, dict]:
    """The ``read_volume`` keyword arguments an object stores for a file, and the settings its data implies.

    Raw files get their full layout (so a sequence's other frames do not depend on their names); VDB files get
    the chosen grid's name, and a level set is read negated and drawn as the isosurface at 0 (``settings``
    ``{'mode': 'iso', 'isovalue': 0.0}``). A DICOM read keeps the series' UID (the folder's largest when none is
    given), so the object reloads the same series whatever is added to the folder; NIfTI and TIFF keep a
    ``time_index`` other than 0.
    """
    read_path = Path(read_path)
    kind = formats.volume_format(read_path)
    fill = str(nonfinite).lower()
    if fill not in formats.NONFINITE_FILLS:
        raise VolumeReadError(f"unknown NaN/Inf fill {nonfinite!r}; use one of {', '.join(formats.NONFINITE_FILLS)}")
    options = {"nonfinite": fill}
    settings = {}
    if kind == "raw":
        options["raw_options"] = _raw_layout(read_path, raw_options)
    elif raw_options:
        raise VolumeReadError(f"{read_path.name}: raw options are for headerless .raw files; this file has a "
                              "header (or is a VDB), so leave them out")
    if kind == "vdb":
        info, extra, implied = vdb.grid_reading(read_path, grid)
        options.update(grid=info.name, memory_budget_bytes=int(memory_budget_bytes), downsample=bool(downsample),
                       **extra)
        settings.update(implied)
    elif grid:
        raise VolumeReadError(f"{read_path.name}: only .vdb files have grids; leave the grid name empty")
    if kind == "dicom":
        # A folder's default series is chosen now (the largest), so a reload reads it whatever is added later.
        options["series"] = series or (dicom.list_series(read_path)[0].uid if read_path.is_dir() else "")
    elif series:
        options["series"] = series  # read_volume refuses it for anything but DICOM
    if int(time_index):
        options["time_index"] = int(time_index)  # read_volume refuses it for formats without time points
    return options, settings


def _object_name(path: Path, seq) -> str:
    if seq is not None:
        base = seq.prefix.rstrip("_-. ") or Path(seq.suffix).stem
    else:
        base = path.name
        while Path(base).suffix.lower() in {*formats.SUPPORTED_SUFFIXES, ".ome"}:
            base = base[: -len(Path(base).suffix)]
    return base or "Volume"


def _stored(path: str, relative: bool) -> str:
    """The path an object keeps: ``//``-relative to the saved .blend when asked (and possible), else absolute."""
    if relative and bpy.data.filepath:
        try:
            return bpy.path.relpath(path)
        except ValueError:  # another drive on Windows
            return path
    return path


def storage_plan(key, volume):
    """How the volume's values will be stored on the GPU (``core.texture_formats``): from the one streaming pass
    over the data (``render.preparation``), cached under its data key where the renderer looks for it."""
    return preparation.prepared(volume.array, key, session.current().resources).plan


def _messages(name: str, volume, plan=None) -> list:
    meta = volume.metadata
    out = []
    if plan is not None and plan.note:
        out.append(("WARNING", f"VolRay: {name}: {plan.note}"))
    out += [(level, f"VolRay: {name}: {text}") for level, text in reading_notes(meta, "'NaN/Inf Values'")]
    if meta.get("level_set"):
        out.append(("INFO", f"VolRay: {name}: grid {meta.get('grid')!r} is a level set; drawn as its zero "
                            "isosurface (Isosurface mode, values negated so inside is positive)"))
    return out


def import_volume_report(path, collection=None, *, progress=None, **read_options) -> ImportResult:
    """:func:`import_volume`, returning the object with the messages the import produced (for operators).

    ``progress(done, total, text)`` is called while the volume is prepared (``core.streaming``); raising
    ``core.streaming.PreparationCancelled`` there stops the import before anything is made.
    """
    steps = import_volume_steps(path, collection, **read_options)
    while True:
        try:
            done, total, text = next(steps)
        except StopIteration as finished:
            return finished.value
        if progress is not None:
            try:
                progress(done, total, text)
            except BaseException:
                steps.close()
                raise


def _time_points(path: str) -> int:
    """How many time points a NIfTI or TIFF file holds (1 for other formats and 3D files; read errors surface
    at the import's own read)."""
    if formats.volume_format(path) not in formats.TIME_FORMATS:
        return 1
    try:
        _key, first = session.current().resources.data_cache.get(path, read_options_for(path)[0])
    except (OSError, ValueError):
        return 1
    return int(first.metadata.get("time_points", 1) or 1)


def _check_call(given: str, raw_options, tf_json: str) -> None:
    """Refuse, before anything is read, arguments no file could make right: no path, raw options that are not a
    mapping, a TF that does not parse (it would only fail at the first render)."""
    if not given.strip():
        raise VolumeReadError("no file given: pass the path of a volume file, or of a DICOM or TIFF folder")
    if raw_options is not None and not isinstance(raw_options, (dict, raw.RawOptions)):
        raise VolumeReadError(f"raw_options must be a mapping such as {{'shape': (256, 256, 113), 'dtype': 'uint16'}}"
                              f" (keys: {', '.join(RAW_KEYS)}), got {raw_options!r}")
    if tf_json:
        try:
            tf_json_format.from_json(tf_json, "tf_json")
        except ValueError as exc:
            raise VolumeReadError(f"tf_json: {exc}") from None


def import_volume_steps(path, collection=None, *, name=None, raw_options=None, grid=None, nonfinite="zero",
                        memory_budget_bytes=vdb.DEFAULT_MEMORY_BUDGET, downsample=False, sequence=False,
                        frame_offset=0, frame_mode="extend", relative_path=False, tf_json="",
                        frame=None, series=None, time_index=0, channel_files=(), channel_grids=()):
    """The import as a generator: reads the file, yields ``(done, total, text)`` while its data is prepared (one
    streaming pass: storage plan, macro grid, pyramid), then makes the object and returns the ``ImportResult``.
    Closing it before the end (Esc in the import operator) makes nothing: every data-block is created after the
    last yield."""
    given = str(path)
    _check_call(given, raw_options, tf_json)
    abs_path = bpy.path.abspath(given)
    seq = None
    read_path = abs_path
    time_points = _time_points(abs_path) if sequence else 1
    if sequence and time_points <= 1:
        seq = sequence_frames.sequence_of(abs_path)
        read_path = sequence_frames.frame_file(abs_path, _scene_frame(frame), frame_offset, frame_mode)
    if time_points > 1:  # one 4D file (NIfTI, TIFF): its time points are the frames
        time_index = sequence_frames.frame_time_index(time_points, _scene_frame(frame), frame_offset, frame_mode)
    grid = import_channels.object_grid(grid, channel_grids)
    options, settings = read_options_for(read_path, raw_options=raw_options, grid=grid, nonfinite=nonfinite,
                                         memory_budget_bytes=memory_budget_bytes, downsample=downsample,
                                         series=series, time_index=time_index)
    key, volume = session.current().resources.data_cache.get(read_path, options)  # every read error is here
    if time_points > 1:  # the object keeps the flag, not this frame's time point
        options = {**{k: v for k, v in options.items() if k != "time_index"},
                   sequence_frames.TIME_SERIES_OPTION: True, sequence_frames.TIME_POINTS_OPTION: time_points}
    specs = import_channels.channel_specs(read_path, volume, channel_files, channel_grids, dict(
        raw_options=raw_options, nonfinite=nonfinite, memory_budget_bytes=memory_budget_bytes,
        downsample=downsample, relative_path=relative_path, options_for=read_options_for, stored=_stored,
        frame=(_scene_frame(frame), frame_offset, frame_mode) if sequence else None))
    if sequence:
        settings.update(use_sequence=True, frame_offset=int(frame_offset), frame_mode=str(frame_mode).lower())
    name = name or volume.metadata.get("series_description") or _object_name(Path(abs_path), seq)
    prepared = yield from preparation.prepare_steps_for(volume.array, key, session.current().resources, name)
    collection = collection or bpy.context.collection or bpy.context.scene.collection
    stored = _stored(abs_path, relative_path)
    if formats.volume_format(read_path) == "vdb":
        blender_sequence = None
        volume_file = stored
        if seq is not None:
            blender_sequence = sequence_frames.blender_volume_sequence(seq, frame_offset, frame_mode)
            volume_file = _stored(str(seq.path(seq.first)), relative_path)  # Blender swaps a member's digits
        obj = objects.create_vdb_object(collection, name, stored, options, tf_json, volume_filepath=volume_file,
                                        blender_sequence=blender_sequence, **settings)
    else:
        obj = objects.create_volume_object(collection, name, stored, options, tf_json, volume=volume, **settings)
    mixture_setup.fill_channels(obj.volray.mixture, specs)
    messages = _messages(obj.name, volume, prepared.plan) + import_channels.channel_messages(obj.name, specs)
    if relative_path and not bpy.data.filepath:
        messages.append(("WARNING", f"VolRay: {obj.name}: a relative path needs a saved .blend; the absolute path "
                                    "is kept (import again after saving to store it relative)"))
    return ImportResult(obj, volume, messages)


def import_volume(path, collection=None, **read_options):
    """Import a raw, NRRD (``.nhdr``/``.nrrd``), MetaImage (``.mhd``/``.mha``), OpenVDB, NIfTI (``.nii``,
    ``.nii.gz``), DICOM (a series' folder or one of its files) or TIFF (``.tif``, OME, ImageJ, a folder of numbered
    2D TIFFs) file as a VolRay object.

    Parameters
    ----------
    path : str or path-like
        The file; ``//``-relative paths are relative to the open .blend. With ``sequence=True``, any member of a
        numbered sequence (``smoke_0001.vdb``) or a pattern (``smoke_####.vdb``).
    collection : bpy.types.Collection, optional
        Where the object is linked (default: the context collection).
    **read_options
        ``raw_options`` (dict: ``shape`` (x, y, z), ``dtype``, ``byte_order``, ``header_bytes``, ``spacing``,
        ``origin``, ``gzip``; what is left out comes from the file name), ``grid`` (VDB grid name; default
        ``density``, else the first float grid), ``nonfinite`` (``'zero'``, ``'min'`` or ``'none'``),
        ``memory_budget_bytes`` and ``downsample`` (VDB), ``sequence``, ``frame_offset`` (file frame = scene
        frame + offset), ``frame_mode`` (``'extend'``, ``'repeat'``, ``'ping_pong'``, ``'error'``),
        ``relative_path`` (store a ``//`` path; the .blend must be saved), ``tf_json``, ``name``, ``frame``
        (the frame read now; default the scene's), ``series`` (DICOM SeriesInstanceUID; default the file's
        series, or the folder's largest), ``time_index`` (NIfTI / TIFF time point; default 0), ``channel_files``
        (more files of the same shape, each a channel after the file's own), ``channel_grids`` (VDB: the grids
        shown as channels, the first being the object's grid). A multi-component NRRD / MetaImage file's components
        are channels by themselves; at most 4 channels in all, of one shape, else nothing is made.

    Returns
    -------
    bpy.types.Object
        A box-proxy mesh object (raw, NRRD, MetaImage) or Blender's Volume object (VDB), with ``obj.volray``
        filled. NaN/Inf replacements and downsampling are announced with :class:`VolumeImportWarning`.

    Raises
    ------
    VolumeReadError, OSError
        Nothing was created.
    """
    result = import_volume_report(path, collection, **read_options)
    for level, text in result.messages:
        if level == "WARNING":
            warnings.warn(text, VolumeImportWarning, stacklevel=2)
    return result.object


def use_volray_for_volume_object(obj, *, grid=None, nonfinite="zero", memory_budget_bytes=vdb.DEFAULT_MEMORY_BUDGET,
                                 downsample=False, frame=None) -> list:
    """Render an existing Volume object (an imported VDB, a fluid cache) with VolRay; return the messages.

    The VolRay settings come from the Volume data-block: its file path (kept as written, ``//`` paths stay
    relative), its sequence settings (translated by ``sequence_frames.from_blender_volume``). The current frame's file
    is read first, so an unreadable file changes nothing.
    """
    if obj is None or obj.type != "VOLUME":
        raise VolumeReadError(f"{getattr(obj, 'name', obj)}: not a Volume object; select one")
    data = obj.data
    if data.packed_file is not None:
        raise VolumeReadError(f"{obj.name}: its VDB file is packed into the .blend; unpack it (File > External "
                              "Data) so VolRay can read it")
    if not data.filepath:
        raise VolumeReadError(f"{obj.name}: its Volume has no file (made in memory by nodes or a simulation); "
                              "bake or save it to a .vdb first")
    abs_path = bpy.path.abspath(data.filepath, library=data.library)
    settings = {"use_sequence": bool(data.is_sequence)}
    notes = []
    read_path = abs_path
    if data.is_sequence:
        offset, mode, note = sequence_frames.from_blender_volume(data.frame_start, data.frame_offset,
                                                                 data.sequence_mode)
        settings.update(frame_offset=offset, frame_mode=mode)
        if note:
            notes.append(("INFO", f"VolRay: {obj.name}: {note}"))
        read_path = sequence_frames.frame_file(abs_path, _scene_frame(frame), offset, mode)
    options, implied = read_options_for(read_path, grid=grid, nonfinite=nonfinite,
                                        memory_budget_bytes=memory_budget_bytes, downsample=downsample)
    key, volume = session.current().resources.data_cache.get(read_path, options)
    settings.update(implied)
    objects.apply_settings(obj, data.filepath, options, obj.volray.tf_json, **settings)
    return _messages(obj.name, volume, storage_plan(key, volume)) + notes

