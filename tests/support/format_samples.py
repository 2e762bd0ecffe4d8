"""Files written by each library's own writer (nibabel, pydicom, tifffile), and the NRRD that means the same.

``write_equivalent_nrrd`` writes an attached NRRD with the project's reader's conventions (space directions =
the columns of ``index_to_object``, space origin = its translation), so a library's file and its NRRD twin can be
compared array for array and voxel for voxel in the world.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

NRRD_TYPES = {"u1": "uchar", "i1": "signed char", "u2": "ushort", "i2": "short", "u4": "uint", "i4": "int",
              "f4": "float", "f8": "double"}


def volume(shape_zyx=(4, 5, 6), dtype=np.int16, seed=0) -> np.ndarray:
    """An asymmetric volume with values ``100 k + 10 j + i`` plus noise (so no two voxels agree)."""
    k, j, i = np.indices(shape_zyx)
    noise = np.random.default_rng(seed).integers(0, 5, shape_zyx)
    return (100 * k + 10 * j + i + noise).astype(dtype)


def rotation(axis, degrees: float) -> np.ndarray:
    """Rotation matrix about ``axis`` (Rodrigues)."""
    a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    t = np.radians(degrees)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * k @ k


def write_equivalent_nrrd(path: Path, array: np.ndarray, index_to_object: np.ndarray, space: str) -> Path:
    """An attached little-endian raw NRRD of ``array[z, y, x]`` placed by ``index_to_object`` in ``space``."""
    nz, ny, nx = array.shape
    vectors = " ".join("(" + ",".join(repr(float(v)) for v in index_to_object[:3, a]) + ")" for a in range(3))
    origin = "(" + ",".join(repr(float(v)) for v in index_to_object[:3, 3]) + ")"
    header = (f"NRRD0004\ntype: {NRRD_TYPES[array.dtype.str[1:]]}\ndimension: 3\nsizes: {nx} {ny} {nz}\n"
              f"endian: little\nencoding: raw\nspace: {space}\nspace directions: {vectors}\n"
              f"space origin: {origin}\n\n")
    data = np.ascontiguousarray(array).astype(array.dtype.newbyteorder("<")).tobytes()
    Path(path).write_bytes(header.encode() + data)
    return Path(path)


def write_nifti(path: Path, array_zyx: np.ndarray, affine: np.ndarray, *, version=1, slope=None, inter=None,
                code="sform") -> Path:
    """``nibabel.save`` of ``array[z, y, x]`` (stored as the file's ``[i, j, k]``) with the affine as sform or qform."""
    import nibabel

    cls = nibabel.Nifti1Image if version == 1 else nibabel.Nifti2Image
    data = np.asarray(array_zyx).T  # [i, j, k] (and t last for 4D input given as [t, z, y, x].T)
    image = cls(data, None)
    if code in ("sform", "both"):
        image.set_sform(affine, code=2)
    if code in ("qform", "both"):
        image.set_qform(affine, code=1)
    if code == "qform":
        image.set_sform(None, code=0)
    if slope is not None:
        image.header.set_slope_inter(slope, inter or 0.0)
    nibabel.save(image, str(path))
    return Path(path)


def write_dicom_series(folder: Path, raw: np.ndarray, *, row=(1, 0, 0), col=(0, 1, 0), origin=(0, 0, 0),
                       pixel_spacing=(0.7, 0.6), step=None, slope=1.0, intercept=0.0, series_uid=None,
                       description="CT", names=None, positions=None, signed=False) -> list[Path]:
    """One single-frame CT file per slice of ``raw[k, row, column]`` (written by pydicom, names in ``names``).

    ``step`` is the vector between slice positions (default the normal times 1.25); ``positions`` overrides them.
    """
    import pydicom
    from pydicom.dataset import FileMetaDataset
    from pydicom.uid import CTImageStorage, ExplicitVRLittleEndian, generate_uid

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    row, col = np.asarray(row, float), np.asarray(col, float)
    step = np.cross(row, col) * 1.25 if step is None else np.asarray(step, float)
    series_uid = series_uid or generate_uid()
    names = names or [f"slice_{k:03d}.dcm" for k in range(len(raw))]
    paths = []
    for k, plane in enumerate(raw):
        meta = FileMetaDataset()
        meta.MediaStorageSOPClassUID = CTImageStorage
        meta.MediaStorageSOPInstanceUID = generate_uid()
        meta.TransferSyntaxUID = ExplicitVRLittleEndian
        ds = pydicom.Dataset()
        ds.file_meta = meta
        ds.SOPClassUID, ds.SOPInstanceUID = CTImageStorage, meta.MediaStorageSOPInstanceUID
        ds.Modality, ds.SeriesInstanceUID, ds.SeriesDescription = "CT", series_uid, description
        ds.StudyInstanceUID = "1.2.3"
        ds.ImageOrientationPatient = [float(v) for v in (*row, *col)]
        position = (np.asarray(origin, float) + k * step) if positions is None else np.asarray(positions[k], float)
        ds.ImagePositionPatient = [round(float(v), 6) for v in position]
        ds.PixelSpacing = [float(v) for v in pixel_spacing]
        ds.SliceThickness = 99.0  # deliberately wrong: spacing must come from the positions
        ds.Rows, ds.Columns = plane.shape
        ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, "MONOCHROME2"
        ds.BitsAllocated, ds.BitsStored, ds.HighBit = 16, 16, 15
        ds.PixelRepresentation = 1 if signed else 0
        ds.RescaleSlope, ds.RescaleIntercept = slope, intercept
        ds.InstanceNumber = k + 1
        ds.PixelData = np.ascontiguousarray(plane.astype("<i2" if signed else "<u2")).tobytes()
        path = folder / names[k]
        ds.save_as(path, enforce_file_format=True)
        paths.append(path)
    return paths


def dicom_index_to_lps(shape_zyx, row, col, origin, pixel_spacing, step) -> np.ndarray:
    """What the DICOM standard says index (column, row, slice) maps to, as a 4x4 matrix."""
    m = np.eye(4)
    m[:3, 0] = np.asarray(row, float) * pixel_spacing[1]
    m[:3, 1] = np.asarray(col, float) * pixel_spacing[0]
    m[:3, 2] = step
    m[:3, 3] = origin
    return m
