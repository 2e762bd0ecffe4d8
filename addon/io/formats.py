"""One entry point for every format: pick the reader by file name, then count and replace NaN/Inf.

* ``.raw``, ``.raw.gz``, ``.gz``: :func:`addon.readers.raw.read_raw` (layout from ``raw_options`` or the name)
* ``.nhdr``, ``.nrrd``: :func:`addon.readers.nrrd.read_nhdr`
* ``.mhd``, ``.mha``: :func:`addon.readers.metaimage.read_mhd`
* ``.vdb``: :func:`addon.readers.vdb.read_vdb`
* ``.nii``, ``.nii.gz``, ``.hdr``: :func:`addon.io.nifti.read_nifti` (nibabel)
* ``.dcm``, a file with the DICOM marker, or a folder of DICOM files: :func:`addon.io.dicom.read_dicom` (pydicom)
* ``.tif``, ``.tiff`` (OME, ImageJ), or a folder of numbered 2D TIFFs: :func:`addon.io.tiff.read_tiff` (tifffile)

Non-finite voxels would poison the renderer (a NaN in a trilinear fetch spreads to the whole ray), so
:func:`read_volume` counts them and replaces them according to ``nonfinite``; the count is returned in
``metadata['nonfinite_count']`` for the UI to report.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core import choices
from ..core.choices import ids
from . import dicom, metaimage, nifti, nrrd, raw, tiff, vdb
from .errors import VolumeReadError
from .loaded import LoadedVolume

__all__ = ["NONFINITE_FILLS", "SUPPORTED_SUFFIXES", "TIME_FORMATS", "member_is_slice", "OPTION_FORMATS",
           "option_fits", "read_volume", "sanitize",
           "volume_format"]

SUPPORTED_SUFFIXES = (".raw", ".raw.gz", ".gz", ".nhdr", ".nrrd", ".mhd", ".mha", ".vdb", ".nii", ".nii.gz", ".hdr",
                      ".dcm", ".tif", ".tiff")
NONFINITE_FILLS = ids(choices.NONFINITE_FILLS)  # ("zero", "min", "none")
_FORMATS = {".raw": "raw", ".gz": "raw", ".nhdr": "nrrd", ".nrrd": "nrrd", ".mhd": "metaimage",
            ".mha": "metaimage", ".vdb": "vdb", ".nii": "nifti", ".hdr": "nifti", ".dcm": "dicom", ".tif": "tiff",
            ".tiff": "tiff"}  # fmt: skip
# Names whose last suffix alone would pick another reader (".gz" is raw).
_COMPOUND = {".nii.gz": "nifti"}
#: Formats whose files may hold time points (read option ``time_index``).
TIME_FORMATS = ("nifti", "tiff")
#: The formats each format-specific read option is for.
OPTION_FORMATS = {"series": ("dicom",), "time_index": TIME_FORMATS}
# Non-finite values are looked for one z-slab at a time, so the masks stay small for any volume.
_SLAB_VOXELS = 4 * 1024 * 1024


def volume_format(path) -> str:
    """The reader a file name (or folder) selects: ``'raw'``, ``'nrrd'``, ``'metaimage'``, ``'vdb'``, ``'nifti'``,
    ``'dicom'`` or ``'tiff'``. A folder is TIFF when it holds TIFF files, else DICOM; a file without a known
    suffix is DICOM when it has the DICOM marker.

    >>> volume_format("head.raw.gz"), volume_format("ct.NHDR"), volume_format("smoke_0001.vdb")
    ('raw', 'nrrd', 'vdb')
    >>> volume_format("scan.nii.gz"), volume_format("CT001.dcm"), volume_format("cells.ome.tif")
    ('nifti', 'dicom', 'tiff')
    """
    name = Path(str(path)).name.lower()
    compound = next((kind for ending, kind in _COMPOUND.items() if name.endswith(ending)), None)
    if compound:
        return compound
    if Path(str(path)).is_dir():
        return "tiff" if tiff.stack_names(path) else "dicom"
    suffix = Path(name).suffix
    if suffix not in _FORMATS and dicom.is_dicom_file(path):
        return "dicom"
    if suffix not in _FORMATS:
        raise VolumeReadError(
            f"{Path(str(path)).name}: unknown volume file type {suffix or '(no extension)'!r}; supported: "
            + ", ".join(SUPPORTED_SUFFIXES)
        )
    return _FORMATS[suffix]


def member_is_slice(path) -> bool:
    """Whether a numbered file is a slice of the volume its reader assembles (a DICOM file, a single 2D TIFF), not
    one frame of a numbered sequence of volumes."""
    try:
        kind = volume_format(path)
    except VolumeReadError:
        return False
    return kind == "dicom" or (kind == "tiff" and Path(str(path)).is_file() and tiff.is_single_image(path))


def sanitize(array: np.ndarray, fill: str = "zero") -> tuple[np.ndarray, int]:
    """Count NaN/Inf voxels and replace them.

    Parameters
    ----------
    array : ndarray
        Any volume; integer arrays are returned as they are (they cannot hold NaN).
    fill : {'zero', 'min', 'none'}
        Replace with 0, with the smallest finite value, or keep them (count only).

    Returns
    -------
    array : ndarray
        ``array`` itself when nothing changed or it was writable (fixed in place); a copy when it was read-only
        (a memory map) and had values to replace.
    count : int
        Number of non-finite voxels found.

    >>> a = np.array([[[1.0, np.nan, -np.inf, 4.0]]], dtype=np.float32)
    >>> fixed, count = sanitize(a.copy(), "min")
    >>> fixed.tolist(), count
    ([[[1.0, 1.0, 1.0, 4.0]]], 2)
    >>> sanitize(a.copy(), "zero")[0].tolist()
    [[[1.0, 0.0, 0.0, 4.0]]]
    """
    fill = str(fill).lower()
    if fill not in NONFINITE_FILLS:
        raise ValueError(f"unknown fill {fill!r}; known: {', '.join(NONFINITE_FILLS)}")
    if array.dtype.kind not in "fc":
        return array, 0
    slabs = _slabs(array)
    count = 0
    lowest = np.inf
    for slab in slabs:
        finite = np.isfinite(slab)
        bad = finite.size - int(np.count_nonzero(finite))
        count += bad
        if fill == "min" and bad < finite.size:
            lowest = min(lowest, float(slab[finite].min()) if bad else float(slab.min()))
    if count == 0 or fill == "none":
        return array, count
    value = 0.0 if fill == "zero" or not np.isfinite(lowest) else lowest  # all non-finite: 0 is the only choice
    if not array.flags.writeable:
        array = np.array(array)  # a read-only memmap: one copy, only because there is something to fix
    for slab in _slabs(array):
        slab[~np.isfinite(slab)] = value
    return array, count


def _slabs(array: np.ndarray):
    if array.ndim == 0 or array.size == 0:
        return [array]
    per_row = max(1, array.size // array.shape[0])
    step = max(1, _SLAB_VOXELS // per_row)
    return [array[start : start + step] for start in range(0, array.shape[0], step)]


def option_fits(path, name: str) -> bool:
    """Whether the read option ``name`` (``'series'``, ``'time_index'``) means something for the format of ``path``:
    a series UID is DICOM's, time points are NIfTI's and TIFF's (``OPTION_FORMATS``).

    >>> option_fits("ct.nhdr", "series"), option_fits("cells.ome.tif", "time_index")
    (False, True)
    """
    return volume_format(Path(path)) in OPTION_FORMATS[name]


def read_volume(
    path,
    *,
    raw_options: raw.RawOptions | dict | None = None,
    grid: str | None = None,
    memory_budget_bytes: int = vdb.DEFAULT_MEMORY_BUDGET,
    downsample: bool = False,
    nonfinite: str = "zero",
    mmap: bool = True,
    negate: bool = False,
    series: str | None = None,
    time_index: int = 0,
) -> LoadedVolume:
    """Read any supported volume file.

    Parameters
    ----------
    path : path-like
    raw_options : RawOptions or dict, optional
        Raw files only; default: what :func:`~addon.readers.raw.parse_raw_filename` finds in the name
        (little endian, no header), which must include the dimensions and the voxel type.
    grid, memory_budget_bytes, downsample
        VDB files only; see :func:`~addon.readers.vdb.read_vdb`.
    nonfinite : {'zero', 'min', 'none'}
        What replaces NaN/Inf voxels (see :func:`sanitize`).
    mmap : bool
        Memory-map uncompressed native-endian data (raw, NRRD, MetaImage).
    negate : bool
        Flip the sign of every value (``metadata['negated']``). VolRay's isosurface mode draws the first point
        whose value reaches the isovalue, so a level set (negative inside) is read negated to draw its zero
        crossing from outside. Refused for unsigned voxel types.
    series : str, optional
        DICOM only: the SeriesInstanceUID to read (default: the file's series, or the folder's largest).
    time_index : int
        NIfTI and TIFF only: the time point of a file with a time axis.

    Returns
    -------
    LoadedVolume
        With ``metadata['nonfinite_count']``, ``metadata['nonfinite_fill']`` and ``metadata['negated']``.

    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> values = np.array([0, 1, np.nan, 3, np.inf, 5], dtype=np.float32)
    >>> _ = (folder / "tiny_3x2x1_float32.raw").write_bytes(values.tobytes())
    >>> vol = read_volume(folder / "tiny_3x2x1_float32.raw")
    >>> vol.array.tolist(), vol.metadata["nonfinite_count"]
    ([[[0.0, 1.0, 0.0], [3.0, 0.0, 5.0]]], 2)
    >>> import shutil; shutil.rmtree(folder)
    """
    path = Path(path)
    kind = volume_format(path)
    if series and not option_fits(path, "series"):
        raise VolumeReadError(f"{path.name}: only DICOM series have a series UID; leave 'series' out")
    if time_index and not option_fits(path, "time_index"):
        raise VolumeReadError(f"{path.name}: only NIfTI and TIFF files have time points; leave 'time_index' out")
    if kind == "raw":
        if raw_options is None:
            raw_options = _options_from_name(path)
        elif isinstance(raw_options, dict):
            raw_options = raw.RawOptions(**raw_options)
        volume = raw.read_raw(path, raw_options, mmap=mmap)
    elif kind == "nrrd":
        volume = nrrd.read_nhdr(path, mmap=mmap)
    elif kind == "metaimage":
        volume = metaimage.read_mhd(path, mmap=mmap)
    elif kind == "nifti":
        volume = nifti.read_nifti(path, time_index=time_index, mmap=mmap)
    elif kind == "dicom":
        volume = dicom.read_dicom(path, series=series)
    elif kind == "tiff":
        volume = tiff.read_tiff(path, time_index=time_index)
    else:
        volume = vdb.read_vdb(path, grid=grid, memory_budget_bytes=memory_budget_bytes, downsample=downsample)
    volume.array, count = sanitize(volume.array, nonfinite)
    if volume.channels:  # every channel reaches the GPU: each is filled (its own smallest value for 'min')
        filled = [sanitize(c, nonfinite) for c in volume.channels]
        volume.channels = tuple(c for c, _n in filled)
        count += sum(n for _c, n in filled)
    volume.metadata["nonfinite_count"] = count
    volume.metadata["nonfinite_fill"] = str(nonfinite).lower()
    if negate:
        if volume.array.dtype.kind == "u":
            raise VolumeReadError(
                f"{path.name}: cannot negate unsigned {volume.array.dtype.name} voxels; turn 'negate' off"
            )
        if volume.array.flags.writeable:
            np.negative(volume.array, out=volume.array)
        else:
            volume.array = np.negative(volume.array)  # a read-only memory map: one copy, asked for
    volume.metadata["negated"] = bool(negate)
    return volume


def _options_from_name(path: Path) -> raw.RawOptions:
    hints = raw.parse_raw_filename(path.name)
    if hints.ambiguity:
        raise VolumeReadError(hints.ambiguity)
    missing = [label for label, value in (("dimensions", hints.shape), ("voxel type", hints.dtype)) if value is None]
    if missing:
        raise VolumeReadError(
            f"{path.name}: a raw file has no header, and its name does not give the {' and '.join(missing)} "
            "(names like head_256x256x113_uint16.raw do); enter them in the import options"
        )
    return hints.options()
