"""NIfTI-1 and NIfTI-2 volumes (``.nii``, ``.nii.gz``, ``.hdr`` + ``.img`` pairs) through nibabel.

Placement: the file's affine, chosen as the NIfTI standard says (the sform when ``sform_code > 0``, else the
qform when ``qform_code > 0``; nibabel's choice), maps index ``(i, j, k)`` to RAS+ millimetres (x = right,
y = anterior, z = superior). Object coordinates are those RAS+ coordinates unchanged (RAS x, y, z = Blender X, Y,
Z), as NRRD files keep their own space (docs/CONVENTIONS.md, "Patient and microscope space"). A file with neither
code has only voxel sizes: ``diag(pixdim)`` at the origin (the standard's method 1), not nibabel's centred,
x-flipped Analyze guess.

Values: ``scl_slope`` / ``scl_inter`` are applied (a slope of 0 or NaN means unscaled); integer data with a slope
of 1 and a whole intercept stays integer (``libraries.rescaled``), other scaled data is float32, or nibabel's type
for a time point of a 4D file. A 4D file is a time series: ``time_index`` picks one volume (default 0) and only that
volume is read from an uncompressed file; ``metadata['time_points']`` says how many there are. Higher dimensions
(vector or tensor data) are refused.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import VolumeReadError
from .libraries import require, rescaled
from .loaded import LoadedVolume

__all__ = ["read_nifti"]


def _load(path: Path, mmap: bool):
    nib = require("nibabel", path.name)
    if not path.is_file():
        raise VolumeReadError(f"{path}: file not found; check the path")
    try:
        image = nib.load(str(path), mmap=mmap)
    except Exception as err:  # nibabel's own errors, struct and gzip errors: all mean "not a readable NIfTI"
        raise VolumeReadError(f"{path.name}: not a readable NIfTI file ({type(err).__name__}: {err})") from None
    if not isinstance(image, (nib.Nifti1Image, nib.Nifti1Pair, nib.Nifti2Image, nib.Nifti2Pair, nib.AnalyzeImage)):
        raise VolumeReadError(f"{path.name}: nibabel reads it as {type(image).__name__}, not as NIfTI")
    return image


def _affine(image) -> tuple[np.ndarray, str]:
    header = image.header
    codes = header.get("sform_code"), header.get("qform_code")
    if codes[0] is not None and int(codes[0]) > 0:
        return np.asarray(image.affine, dtype=np.float64), "sform"
    if codes[1] is not None and int(codes[1]) > 0:
        return np.asarray(image.affine, dtype=np.float64), "qform"
    matrix = np.eye(4)
    zooms = [abs(float(z)) or 1.0 for z in header.get_zooms()[:3]]
    matrix[:3, :3] = np.diag(zooms + [1.0] * (3 - len(zooms)))
    return matrix, "pixdim"


def _volume_key(shape: tuple, time_index: int, name: str):
    """The index of the one 3D volume to read, and the number of time points."""
    if len(shape) > 4 and any(n > 1 for n in shape[4:]):
        raise VolumeReadError(f"{name}: {len(shape)}D data of shape {shape} (vectors or tensors) is not supported; "
                              "extract one component first")
    times = shape[3] if len(shape) > 3 else 1
    if not 0 <= time_index < times:
        raise VolumeReadError(f"{name}: time point {time_index} does not exist; the file has {times} (0-{times - 1})")
    spatial = (slice(None),) * min(len(shape), 3)
    return spatial + ((time_index,) if len(shape) > 3 else ()) + (0,) * max(len(shape) - 4, 0), times


def _voxels(image, key: tuple, name: str) -> np.ndarray:
    """The scaled voxels as ``[k, j, i]``. Integer data is scaled here rather than by nibabel, which returns
    float64 for any scaling: CT's ``slope 1, inter -1024`` stays int16 (a quarter of the memory, exact)."""
    proxy = image.dataobj
    if getattr(proxy, "is_proxy", False) and len(image.shape) <= 3 and np.dtype(proxy.dtype).kind in "iu":
        stored, slope, inter = np.asanyarray(proxy.get_unscaled()), proxy.slope, proxy.inter
    else:
        stored, slope, inter = np.asanyarray(proxy[key]), 1.0, 0.0
    while stored.ndim < 3:
        stored = stored[..., np.newaxis]
    return rescaled(stored.T, slope, inter, name)  # [i, j, k] in Fortran order -> [k, j, i] in C order, a view


def read_nifti(path, *, time_index: int = 0, mmap: bool = True) -> LoadedVolume:
    """Read one 3D volume of a NIfTI-1 or NIfTI-2 file.

    Parameters
    ----------
    path : path-like
        ``.nii``, ``.nii.gz`` or the ``.hdr`` of a pair.
    time_index : int
        Which volume of a 4D file (0 for 3D files).
    mmap : bool
        Memory-map uncompressed, unscaled data (nibabel's ``mmap``).

    Returns
    -------
    LoadedVolume
        ``array[z, y, x]`` (the file's ``[i, j, k]`` transposed, no copy); ``index_to_object`` the affine in
        RAS+ (``metadata['space']``); ``metadata['affine_source']`` ``'sform'``, ``'qform'`` or ``'pixdim'``.

    Raises
    ------
    VolumeReadError
        Not NIfTI, truncated, unsupported dimensions, or a time point that does not exist.

    >>> import tempfile, pathlib, nibabel
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> affine = np.array([[2.0, 0, 0, 10], [0, 3, 0, 20], [0, 0, 4, 30], [0, 0, 0, 1]])
    >>> nibabel.save(nibabel.Nifti1Image(np.arange(24, dtype=np.int16).reshape(4, 3, 2, order="F"), affine),
    ...              folder / "v.nii.gz")
    >>> vol = read_nifti(folder / "v.nii.gz")
    >>> vol.array.shape, int(vol.array[1, 2, 3]), (vol.index_to_object @ [3, 2, 1, 1]).tolist()
    ((2, 3, 4), 23, [16.0, 26.0, 34.0, 1.0])
    >>> import shutil; shutil.rmtree(folder)
    """
    path = Path(path)
    image = _load(path, mmap)
    key, times = _volume_key(tuple(int(n) for n in image.shape), int(time_index), path.name)
    affine, source = _affine(image)
    try:
        array = _voxels(image, key, path.name)
    except VolumeReadError:
        raise
    except Exception as err:  # a short or corrupt data block
        raise VolumeReadError(f"{path.name}: the voxel data cannot be read ({type(err).__name__}: {err}); "
                              "the file may be truncated") from None
    if not np.all(np.isfinite(affine)) or abs(np.linalg.det(affine[:3, :3])) < 1e-300:
        raise VolumeReadError(f"{path.name}: its {source} affine is not invertible: {affine[:3].tolist()}")
    units = image.header.get_xyzt_units()[0] if hasattr(image.header, "get_xyzt_units") else "unknown"
    metadata = {"format": "nifti", "space": "right-anterior-superior", "affine_source": source,
                "units": units, "time_points": times, "time_index": int(time_index),
                "nifti_version": 2 if "Nifti2" in type(image).__name__ else 1}
    files = getattr(image, "file_map", {})
    if "image" in files and files["image"].filename and Path(files["image"].filename) != path:
        metadata["data_file"] = str(files["image"].filename)  # a pair's .img: the data cache watches it too
    if times > 1:
        metadata["notes"] = (f"4D file: time point {time_index} of {times} (read option time_index)",)
    return LoadedVolume(array=array, index_to_object=affine, source=str(path), metadata=metadata)
