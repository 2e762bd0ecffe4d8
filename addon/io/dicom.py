"""DICOM series through pydicom: a folder, or any one file of a series (its folder's files of the same series).

* Which series: the one ``series`` names (a SeriesInstanceUID), else the series of the file given, else (a
  folder) the largest, with a note listing the others (:func:`list_series` lists them for a choice).
* Order and spacing: slices are sorted by ImagePositionPatient projected on the slice normal (the cross product
  of ImageOrientationPatient's row and column directions); the slice step is the vector from the first to the
  last position over ``n - 1``, so SliceThickness is never used and a gantry tilt (positions sheared off the
  normal) is kept exactly. Steps that differ by more than 1 % (a missing slice), two slices at one position,
  differing orientations, sizes or pixel spacings are refused with what differs.
* Placement: index ``(i, j, k)`` = (column, row, slice) maps to ``IPP_0 + i dc_row PixelSpacing[1] + j dc_col
  PixelSpacing[0] + k step``: LPS millimetres, the DICOM patient space, kept unchanged as object coordinates
  like an LPS NRRD (``metadata['space']``).
* Values: RescaleSlope and RescaleIntercept of each slice give Hounsfield (modality) units: integers when every
  slope is 1 and every intercept whole (int16 when the range fits), float32 otherwise.

The folder is read once; pixel data is read for the chosen series only (and :func:`list_series` reads headers).
Compressed transfer syntaxes need decoders that are not bundled; they are refused with what to do.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import VolumeReadError
from .libraries import require, rescaled
from .loaded import LoadedVolume

__all__ = ["SeriesInfo", "is_dicom_file", "list_series", "read_dicom"]

#: Relative difference of slice steps above which a series counts as having gaps.
GAP_TOLERANCE = 0.01
#: Largest difference of direction cosines that still counts as one orientation.
ORIENTATION_TOLERANCE = 1e-4
_HEADER_TAGS = ("SeriesInstanceUID", "SeriesDescription", "Modality", "ImageOrientationPatient",
                "ImagePositionPatient", "Rows", "Columns")


@dataclass(frozen=True)
class SeriesInfo:
    """One series of a folder: its UID, description, modality, number of files and the files themselves."""

    uid: str
    description: str
    modality: str
    files: tuple

    @property
    def size(self) -> int:
        return len(self.files)

    @property
    def label(self) -> str:
        return f"{self.description or '(no description)'} ({self.modality or '?'}, {self.size} files)"


def is_dicom_file(path) -> bool:
    """Whether ``path`` starts like a DICOM file (the ``DICM`` magic after the 128-byte preamble)."""
    try:
        with open(path, "rb") as f:
            return f.read(132)[128:] == b"DICM"
    except OSError:
        return False


def _folder_files(path: Path) -> tuple[Path, list[Path], Path | None]:
    """The folder to scan, its candidate files, and the file given (None for a folder)."""
    if path.is_dir():
        folder, given = path, None
    elif path.is_file():
        folder, given = path.parent, path
    else:
        raise VolumeReadError(f"{path}: no such file or folder; check the path")
    try:
        names = sorted(entry.name for entry in os.scandir(folder) if entry.is_file())
    except OSError as err:
        raise VolumeReadError(f"{folder}: cannot list the folder ({err.strerror}); check its permissions") from None
    return folder, [folder / name for name in names if name.upper() != "DICOMDIR"], given


def _headers(files: list[Path], pydicom, whole: bool = False) -> list:
    """The DICOM files' headers (the few tags a choice needs), or whole datasets whose pixel data is read only
    when used (``defer_size``): one pass over the folder reads a series."""
    found = []
    for file in files:
        try:  # without force, pydicom refuses files without the DICM marker
            if whole:
                found.append(pydicom.dcmread(file, defer_size="64 KB"))
            else:
                found.append(pydicom.dcmread(file, stop_before_pixels=True, specific_tags=list(_HEADER_TAGS)))
        except Exception:  # a damaged or foreign file among the series: it is not part of any series
            continue
        found[-1].filename = str(file)
    return found


def _group(headers: list) -> list[SeriesInfo]:
    groups: dict = {}
    for ds in headers:
        groups.setdefault(str(ds.get("SeriesInstanceUID", "")), []).append(ds)
    series = [SeriesInfo(uid, str(members[0].get("SeriesDescription", "")), str(members[0].get("Modality", "")),
                         tuple(sorted(str(ds.filename) for ds in members))) for uid, members in groups.items()]
    return sorted(series, key=lambda s: (-s.size, s.uid))


def list_series(path) -> list[SeriesInfo]:
    """The series in a folder (or in the folder of a file), largest first; headers only.

    Raises ``VolumeReadError`` when there is no DICOM file there.
    """
    path = Path(path)
    pydicom = require("pydicom", path.name)
    folder, files, _given = _folder_files(path)
    series = _group(_headers(files, pydicom))
    if not series:
        raise VolumeReadError(f"{folder}: no DICOM files there (files with the DICM marker); choose a DICOM folder")
    return series


def _choose(series: list[SeriesInfo], uid: str | None, given: Path | None, where: Path) -> tuple[SeriesInfo, list]:
    notes = []
    if uid:
        chosen = next((s for s in series if s.uid == uid), None)
        if chosen is None:
            raise VolumeReadError(f"{where}: no series with SeriesInstanceUID {uid}; found: "
                                  + "; ".join(f"{s.uid} {s.label}" for s in series))
    elif given is not None and str(given) in {f for s in series for f in s.files}:
        chosen = next(s for s in series if str(given) in s.files)
    elif given is not None:
        raise VolumeReadError(f"{given.name}: not a readable DICOM file")
    else:
        chosen = series[0]
    if len(series) > 1:
        others = [s for s in series if s is not chosen]
        notes.append(f"{len(series)} series in the folder; showing {'the largest, ' * (chosen is series[0])}"
                     f"{chosen.label}; others: " + "; ".join(f"{s.label} {s.uid}" for s in others)
                     + " (read option series)")
    return chosen, notes


def _floats(ds, name: str, count: int, default=None) -> np.ndarray:
    value = ds.get(name)
    if value is None:
        if default is None:
            raise VolumeReadError(f"{Path(ds.filename).name}: no {name}; VolRay needs it to place the slice")
        return np.asarray(default, dtype=np.float64)
    try:
        values = np.array([float(v) for v in (value if count > 1 else [value])], dtype=np.float64)
    except (TypeError, ValueError):
        raise VolumeReadError(f"{Path(ds.filename).name}: {name} {value!r} is not numbers") from None
    if values.shape != (count,) or not np.all(np.isfinite(values)):
        raise VolumeReadError(f"{Path(ds.filename).name}: {name} must be {count} finite numbers, got {value!r}")
    return values


def _same(slices: list, what: str, values: list, tolerance: float, name: str):
    for ds, value in zip(slices[1:], values[1:]):
        if np.max(np.abs(np.asarray(value) - np.asarray(values[0]))) > tolerance:
            first = Path(slices[0].filename).name
            raise VolumeReadError(
                f"{name}: mixed {what} in one series: {first} has {np.round(values[0], 6).tolist()}, "
                f"{Path(ds.filename).name} has {np.round(value, 6).tolist()}; the folder holds more than one stack: "
                "separate them or choose another series")


def _geometry(slices: list, name: str) -> tuple[list, np.ndarray]:
    """Sort the slices along their normal; return them and the 4x4 index-to-LPS matrix."""
    orientations = [_floats(ds, "ImageOrientationPatient", 6) for ds in slices]
    _same(slices, "orientations (ImageOrientationPatient)", orientations, ORIENTATION_TOLERANCE, name)
    sizes = [(int(ds.get("Rows", 0)), int(ds.get("Columns", 0))) for ds in slices]
    _same(slices, "image sizes (Rows, Columns)", sizes, 0, name)
    spacings = [_floats(ds, "PixelSpacing", 2, ds.get("ImagerPixelSpacing", (1.0, 1.0))) for ds in slices]
    _same(slices, "pixel spacings", spacings, 1e-6, name)
    row, col = orientations[0][:3], orientations[0][3:]
    normal = np.cross(row, col)
    if abs(np.linalg.norm(normal) - 1.0) > 1e-3:
        raise VolumeReadError(f"{name}: ImageOrientationPatient {orientations[0].tolist()} is not two unit, "
                              "perpendicular directions")
    positions = np.array([_floats(ds, "ImagePositionPatient", 3) for ds in slices])
    order = np.argsort(positions @ normal, kind="stable")
    slices, positions = [slices[i] for i in order], positions[order]
    step = _slice_step(slices, positions, normal, name)
    if step is None:  # one slice: its thickness is the only size there is
        thickness = float(slices[0].get("SpacingBetweenSlices", 0) or slices[0].get("SliceThickness", 0) or 1.0)
        step = normal * abs(thickness)
    matrix = np.eye(4)
    matrix[:3, 0] = row / np.linalg.norm(row) * spacings[0][1]
    matrix[:3, 1] = col / np.linalg.norm(col) * spacings[0][0]
    matrix[:3, 2] = step
    matrix[:3, 3] = positions[0]
    return slices, matrix


def _slice_step(slices: list, positions: np.ndarray, normal: np.ndarray, name: str) -> np.ndarray | None:
    if len(slices) < 2:
        return None
    distances = positions @ normal
    gaps = np.diff(distances)
    if np.any(gaps <= 1e-6):
        k = int(np.argmin(gaps))
        raise VolumeReadError(f"{name}: {Path(slices[k].filename).name} and {Path(slices[k + 1].filename).name} "
                              f"lie at the same position {positions[k].tolist()}; the series holds more than one "
                              "stack (echoes, phases): separate them")
    step = (positions[-1] - positions[0]) / (len(slices) - 1)
    mean = float(step @ normal)
    off = np.abs(gaps - mean) > GAP_TOLERANCE * mean
    drift = np.linalg.norm(positions - positions[0] - np.outer(np.arange(len(slices)), step), axis=1)
    if np.any(off) or np.any(drift > GAP_TOLERANCE * mean):
        k = int(np.argmax(np.abs(gaps - mean)))
        raise VolumeReadError(
            f"{name}: slices are not evenly spaced: {gaps[k]:.6g} mm between {Path(slices[k].filename).name} and "
            f"{Path(slices[k + 1].filename).name}, {mean:.6g} mm on average (steps {np.round(gaps, 4).tolist()[:8]}"
            f"{' ...' if len(gaps) > 8 else ''}); slices are missing or two stacks are mixed")
    return step


def _pixels(ds, name: str) -> np.ndarray:
    if int(ds.get("NumberOfFrames", 1) or 1) > 1:
        raise VolumeReadError(f"{name}: {Path(ds.filename).name} is a multi-frame (enhanced) DICOM file; VolRay "
                              "reads series of single-frame files")
    try:
        return ds.pixel_array
    except Exception as err:  # compressed without a decoder, short pixel data
        raise VolumeReadError(f"{name}: cannot decode the pixels of {Path(ds.filename).name} ({err}); compressed "
                              "series need decompressing first (gdcmconv --raw, dcmdjpeg)") from None


def _rescaled(stack: np.ndarray, slices: list, name: str) -> np.ndarray:
    slopes = [float(ds.get("RescaleSlope", 1) or 1) for ds in slices]
    return rescaled(stack, slopes, [float(ds.get("RescaleIntercept", 0) or 0) for ds in slices], name)


def read_dicom(path, *, series: str | None = None) -> LoadedVolume:
    """Read one DICOM series as a volume.

    Parameters
    ----------
    path : path-like
        A folder, or one file of the series.
    series : str, optional
        The SeriesInstanceUID to read (default: the file's series, or the folder's largest).

    Returns
    -------
    LoadedVolume
        ``array[slice, row, column]`` in modality units, ``index_to_object`` in LPS millimetres;
        ``metadata['series_uid']``, ``['series_description']``, ``['series_count']``, ``['notes']``.

    Raises
    ------
    VolumeReadError
        No DICOM files, an unknown UID, mixed orientations, uneven spacing, undecodable pixels.
    """
    path = Path(path)
    pydicom = require("pydicom", path.name)
    folder, files, given = _folder_files(path)
    datasets = {ds.filename: ds for ds in _headers(files, pydicom, whole=True)}
    found = _group(list(datasets.values()))
    if not found:
        raise VolumeReadError(f"{path}: no DICOM files there (files with the DICM marker); choose a DICOM folder")
    chosen, notes = _choose(found, series, given, folder)
    name = f"{folder.name}/{chosen.description or chosen.uid}"
    slices, matrix = _geometry([datasets[file] for file in chosen.files], name)
    first = _pixels(slices[0], name)
    if first.ndim != 2:
        raise VolumeReadError(f"{name}: {Path(slices[0].filename).name} has pixels of shape {first.shape}; VolRay "
                              "reads one grey value per pixel (no colour images)")
    stack = np.empty((len(slices), *first.shape), dtype=first.dtype)
    stack[0] = first
    for k, ds in enumerate(slices[1:], start=1):
        stack[k] = _pixels(ds, name)
    array = _rescaled(stack, slices, name)
    metadata = {"format": "dicom", "space": "left-posterior-superior", "data_file": str(folder),
                "series_uid": chosen.uid, "series_description": chosen.description, "modality": chosen.modality,
                "series_count": len(found), "slices": len(slices)}
    if notes:
        metadata["notes"] = tuple(notes)
    return LoadedVolume(array=array, index_to_object=matrix, source=str(path), metadata=metadata)
