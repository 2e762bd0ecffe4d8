"""TIFF stacks through tifffile: multi-page files, OME-TIFF, ImageJ hyperstacks, and numbered 2D TIFFs.

* What is a stack: a file of several pages (the series tifffile finds, its ``Z`` axis, or ``I`` / ``Q`` for plain
  multi-page files); a folder of numbered 2D TIFFs (``slice_0001.tif`` ..., grey or RGB/RGBA), or one such slice
  whose numbered siblings are then its stack (:mod:`addon.io.sequence` finds them).
* Channels: the channel axis ``C`` (ImageJ hyperstacks, OME-TIFF) and the samples axis ``S`` (RGB / RGBA pages,
  contiguous or planar) are the volume's channels, ``array`` the first and ``LoadedVolume.channels`` the others, in
  file order; ``metadata['notes']`` says how many. A file with both (an OME image of several RGB or grey + alpha
  channels) gives ``C x S`` channels, channel-major (``c0 s0, c0 s1, c1 s0, ...``), when that is at most
  ``core.channels.MAX_CHANNELS`` (4); more channels are refused before any page is read.
* Time and other axes: a ``T`` axis is a time series, ``time_index`` picks one (default 0) with all its channels;
  any other axis (``E``, ``R``, ``A``, a second depth axis ...) is read at index 0 and ``metadata['notes']`` says
  so. Only the pages needed are read.
* Voxel sizes: OME-XML ``PhysicalSizeX/Y/Z`` with their units (default µm), else ImageJ's ``spacing`` (z) and
  ``unit`` with the X/YResolution tags (pixels per unit), else 1. Object units are the x axis's unit
  (``metadata['unit']``); the other axes are converted to it. A plain TIFF's resolution (print dots per inch)
  is not a voxel size and is ignored.
* Placement: ``array[z, y, x]`` with ``y`` the image row (row 0, the top of the image, at y = 0), index axes
  along object x, y, z with no flip, like a raw stack (docs/CONVENTIONS.md, "Patient and microscope space").

Refused with a message: pages of different sizes, a folder holding several numbered sets, no TIFF at all, more
than 4 channels.
"""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path
from xml.etree import ElementTree

import numpy as np

from .errors import VolumeReadError
from .libraries import length_in, require, volume_array
from .loaded import TIME_POINT_NOTE, LoadedVolume, channel_notes, split_channels
from .sequence import find_sequence

__all__ = ["TIFF_SUFFIXES", "is_single_image", "read_tiff", "stack_files", "stack_names"]

TIFF_SUFFIXES = (".tif", ".tiff")
_DEPTH_AXES = "ZIQ"
_CHANNEL_AXES = "CS"  # channels, then the samples (colour components) of each: read as LoadedVolume channels
_SLICE_AXES = ("YX", "YXS", "SYX")  # one 2D image, grey or colour: a slice of a numbered stack


def stack_names(folder) -> list[str]:
    """The names of the TIFF files in ``folder``, sorted."""
    return _tiff_names(Path(folder))


def _tiff_names(folder: Path) -> list[str]:
    try:
        return sorted(e.name for e in os.scandir(folder) if e.is_file() and e.name.lower().endswith(TIFF_SUFFIXES))
    except OSError as err:
        raise VolumeReadError(f"{folder}: cannot list the folder ({err.strerror}); check its permissions") from None


def stack_files(path) -> list[Path]:
    """The numbered 2D TIFFs a folder (or one of its numbered files) holds, in frame order.

    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> for n in (10, 9, 11): _ = (folder / f"z{n}.tif").write_bytes(b"")
    >>> [p.name for p in stack_files(folder)]
    ['z9.tif', 'z10.tif', 'z11.tif']
    >>> import shutil; shutil.rmtree(folder)
    """
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    names = _tiff_names(folder)
    if not names:
        raise VolumeReadError(f"{folder}: no .tif or .tiff files there; choose a TIFF file or folder")
    member = path if path.is_file() else folder / names[0]
    try:
        seq = find_sequence(member)
    except VolumeReadError:
        return [member]
    files = seq.paths
    if path.is_dir() and len(files) != len(names):
        others = sorted(set(names) - {p.name for p in files})
        raise VolumeReadError(f"{folder}: holds more than one set of TIFF files ({seq.pattern} and "
                              f"{', '.join(others[:3])}{' ...' if len(others) > 3 else ''}); choose a file of one")
    return files


def _ome_sizes(tif) -> tuple[list, list] | None:
    """OME-XML ``PhysicalSize{X,Y,Z}`` and units of the first image, or None."""
    text = getattr(tif, "ome_metadata", None)
    if not text:
        return None
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError:
        return None
    pixels = next((e for e in root.iter() if e.tag.rsplit("}", 1)[-1] == "Pixels"), None)
    if pixels is None:
        return None
    sizes, units = [], []
    for axis in "XYZ":
        value = pixels.get(f"PhysicalSize{axis}")
        sizes.append(float(value) if value else None)
        units.append(pixels.get(f"PhysicalSize{axis}Unit", "µm"))
    return sizes, units


def _resolution(page, tag: str) -> float | None:
    value = page.tags.get(tag)
    if value is None:
        return None
    number = value.value
    per_unit = number[0] / number[1] if isinstance(number, tuple) and number[1] else float(number)
    return 1.0 / per_unit if per_unit > 0 else None


def _imagej_sizes(tif) -> tuple[list, list] | None:
    meta = getattr(tif, "imagej_metadata", None)
    if not meta:
        return None
    page = tif.pages[0]
    unit = str(meta.get("unit", "") or "").replace("\\u00B5", "µ")
    unit = "" if unit.lower() in ("pixel", "pixels") else unit
    sizes = [_resolution(page, "XResolution"), _resolution(page, "YResolution"), meta.get("spacing")]
    return [float(s) if s else None for s in sizes], [unit] * 3


def _spacing(tif) -> tuple[tuple, str, str]:
    """Voxel sizes x, y, z in the x axis's unit, the unit, and where they came from."""
    found, source = _ome_sizes(tif), "ome"
    if found is None:
        found, source = _imagej_sizes(tif), "imagej"
    if found is None:
        return (1.0, 1.0, 1.0), "", "none"
    sizes, units = found
    unit = units[0] or ""
    spacing = []
    for size, axis_unit in zip(sizes, units):
        good = size is not None and math.isfinite(size) and size > 0
        spacing.append(length_in(size, axis_unit, unit) if good else 1.0)
    return tuple(spacing), unit, source


def _check_components(axes: str, shape: tuple, source: str) -> None:
    """Refuse more channels (``C`` times ``S``) than one volume holds, before anything is read."""
    from ..core.channels import MAX_CHANNELS

    sizes = dict(zip(axes, shape))
    channels, samples = sizes.get("C", 1), sizes.get("S", 1)
    if channels * samples <= MAX_CHANNELS:
        return
    both = f"{channels} channels of {samples} samples (colour components) each: " if min(channels, samples) > 1 else ""
    raise VolumeReadError(f"{source}: {both}{channels * samples} components per voxel; VolRay shows at most "
                          f"{MAX_CHANNELS} channels of one volume (extract the ones you need)")


def _selection(axes: str, shape: tuple, time_index: int, name: str) -> tuple[tuple, int, list]:
    """Index into the non-image axes: the depth axis, channels and samples whole, time at ``time_index``, every
    other axis at 0."""
    depth = next((a for a in _DEPTH_AXES if a in axes and shape[axes.index(a)] > 1), None)
    index, notes, times = [], [], 1
    for axis, size in zip(axes, shape):
        if axis == depth or axis in "YX" or axis in _CHANNEL_AXES:
            index.append(slice(None))
        elif axis == "T":
            times = size
            if not 0 <= time_index < size:
                raise VolumeReadError(f"{name}: time point {time_index} does not exist; the file has {size} "
                                      f"(0-{size - 1})")
            index.append(time_index)
            if size > 1:
                notes.append(f"{size} time points: showing time point {time_index} {TIME_POINT_NOTE}")
        else:
            index.append(0)
            if size > 1:
                notes.append(f"{size} values of axis {axis!r}: showing the first")
    return tuple(index), times, notes


def _read_file(path: Path, tif, time_index: int):
    if not (tif.is_ome or tif.is_imagej) and len(tif.series) > 1:
        return _separate_pages(path, tif)
    series = tif.series[0]
    notes = [f"{len(tif.series)} images in the file: showing the first"] if len(tif.series) > 1 else []
    axes, shape = series.axes, tuple(series.shape)
    _check_components(axes, shape, str(path))
    page_axes = len(series.keyframe.shape)
    index, times, more = _selection(axes, shape, time_index, path.name)
    kept = "".join(a for a, i in zip(axes, index) if isinstance(i, slice))
    lead = shape[: len(shape) - page_axes]
    if all(i == slice(None) for i in index[: len(lead)]) or math.prod(lead) != len(series.pages):
        data = series.asarray()[index]  # every page (tifffile's fast contiguous read), or an unusual layout
    else:  # a time point or channel: only its pages
        pages = np.arange(len(series.pages)).reshape(lead)[index[: len(lead)]]
        data = tif.asarray(key=[int(p) for p in np.ravel(pages)], series=0)
        data = data.reshape(np.shape(pages) + tuple(shape[len(lead):]))[(Ellipsis, *index[len(lead):])]
    return (data, kept, *_spacing(tif), times, notes + more)


def _separate_pages(path: Path, tif):
    """A file written page by page (one series each, as tifffile writes them): its pages, which must match."""
    shapes = {(s.shape, s.dtype, s.axes) for s in tif.series}
    if len(shapes) > 1 or tif.series[0].axes not in _SLICE_AXES:
        sizes = ", ".join("x".join(map(str, s.shape[::-1])) for s in tif.series[:4])
        raise VolumeReadError(f"{path.name}: pages of different sizes ({sizes}{' ...' if len(tif.series) > 4 else ''})"
                              "; a volume's pages must all have one size")
    stack = np.empty((len(tif.series), *tif.series[0].shape), dtype=tif.series[0].dtype)
    for k, series in enumerate(tif.series):
        stack[k] = series.asarray()
    return (stack, "I" + tif.series[0].axes, *_spacing(tif), 1, [])


def _read_stack(files: list[Path], tifffile) -> np.ndarray:
    """The numbered files' images stacked along a new first axis (their own axes, ``YX`` or with ``S``, follow)."""
    first = tifffile.imread(files[0])
    stack = np.empty((len(files), *first.shape), dtype=first.dtype)
    stack[0] = first
    for k, file in enumerate(files[1:], start=1):
        page = tifffile.imread(file)
        if page.shape != first.shape:
            raise VolumeReadError(f"{file.name}: {'x'.join(map(str, page.shape[::-1]))} pixels, but "
                                  f"{files[0].name} has {'x'.join(map(str, first.shape[::-1]))}; the slices of a "
                                  "stack must all have one size")
        stack[k] = page
    return stack


def _is_slice(tif) -> bool:
    return len(tif.pages) == 1 and tif.pages[0].axes in _SLICE_AXES


def _is_single_image(path: Path, tifffile) -> bool:
    with tifffile.TiffFile(path) as tif:
        return _is_slice(tif)


def is_single_image(path) -> bool:
    """Whether ``path`` is a TIFF of one 2D page, grey or colour (a slice of a numbered stack); False for anything
    unreadable."""
    try:
        return _is_single_image(Path(path), require("tifffile", Path(path).name))
    except Exception:  # not a TIFF tifffile can open: not a slice either
        return False


def _read_any(path: Path, tifffile, time_index: int):
    """A folder or a 2D file with numbered siblings: their stack; any other file: its own pages."""
    files = stack_files(path) if path.is_dir() else [path]
    with tifffile.TiffFile(files[0]) as tif:
        if not path.is_dir() and _is_slice(tif):
            files = stack_files(path)
        if len(files) > 1:
            return files, _read_stack(files, tifffile), "Z" + tif.series[0].axes, *_spacing(tif), 1, []
        return (files, *_read_file(files[0], tif, time_index))


def _split(data: np.ndarray, axes: str, source: str, name: str) -> tuple:
    """The channels of ``data`` (whose axes are ``axes``): ``C`` and ``S`` moved first and flattened, channel-major,
    each channel ``[z, y, x]`` and C-contiguous."""
    _check_components(axes, data.shape, source)
    order = [axes.index(a) for a in _CHANNEL_AXES if a in axes]
    block = np.transpose(data, order + [k for k in range(data.ndim) if k not in order])
    block = block.reshape(-1, *block.shape[len(order):])
    if block.ndim > 4:
        raise VolumeReadError(f"{name}: images with axes {axes!r} of shape {data.shape}; VolRay reads a stack of 2D "
                              "images (Z, Y, X) with channels (C) or colour samples (S)")
    while block.ndim < 4:
        block = block[:, np.newaxis]
    block = volume_array(block, name)
    return split_channels(block, 0, source) if len(block) > 1 else (np.ascontiguousarray(block[0]),)


def read_tiff(path, *, time_index: int = 0) -> LoadedVolume:
    """Read a TIFF volume: a multi-page (OME, ImageJ) file, or a numbered stack of 2D TIFFs.

    Parameters
    ----------
    path : path-like
        A ``.tif`` / ``.tiff`` / ``.ome.tif`` file, or a folder of numbered 2D TIFFs.
    time_index : int
        Which time point of a file with a ``T`` axis.

    Returns
    -------
    LoadedVolume
        ``array[z, y, x]``; ``channels`` the 2nd .. 4th channel or colour sample; ``index_to_object``
        ``diag(spacing)``; ``metadata['unit']``, ``['spacing_source']`` (``'ome'``, ``'imagej'`` or ``'none'``),
        ``['time_points']``, ``['files']`` (a stack's slice count).

    >>> import tempfile, pathlib, tifffile
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> tifffile.imwrite(folder / "v.ome.tif", np.arange(24, dtype=np.uint8).reshape(2, 3, 4), photometric="minisblack",
    ...                  metadata={"axes": "ZYX", "PhysicalSizeX": 0.5, "PhysicalSizeY": 0.5, "PhysicalSizeZ": 2.0})
    >>> vol = read_tiff(folder / "v.ome.tif")
    >>> vol.array.shape, vol.spacing.tolist(), vol.metadata["unit"]
    ((2, 3, 4), [0.5, 0.5, 2.0], 'µm')
    >>> tifffile.imwrite(folder / "c.tif", np.arange(48, dtype=np.uint16).reshape(2, 2, 3, 4), imagej=True,
    ...                  metadata={"axes": "ZCYX"})
    >>> vol = read_tiff(folder / "c.tif")  # 2 channels: z 1, channel 1, y 0, x 0 is 24 + 12
    >>> len(vol.all_channels), vol.array.shape, int(vol.channels[0][1, 0, 0])
    (2, (2, 3, 4), 36)
    >>> import shutil; shutil.rmtree(folder)
    """
    path = Path(path)
    tifffile = require("tifffile", path.name)
    if not path.exists():
        raise VolumeReadError(f"{path}: no such file or folder; check the path")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # tifffile sets array.shape; numpy 2.5 warns
            files, data, axes, spacing, unit, source, times, notes = _read_any(path, tifffile, int(time_index))
    except VolumeReadError:
        raise
    except Exception as err:  # tifffile's own errors on damaged files, short strips, unknown compression
        raise VolumeReadError(f"{path.name}: not a readable TIFF volume ({type(err).__name__}: {err})") from None
    parts = _split(np.asarray(data), axes, str(files[0] if len(files) == 1 else path), path.name)
    notes = [*notes, *channel_notes(parts).get("notes", ())]
    matrix = np.diag([*spacing, 1.0])
    metadata = {"format": "tiff", "unit": unit, "spacing_source": source, "time_points": times,
                "time_index": int(time_index), "files": len(files)}
    if notes:
        metadata["notes"] = tuple(notes)
    return LoadedVolume(array=parts[0], channels=parts[1:], index_to_object=matrix, source=str(path),
                        metadata=metadata)
