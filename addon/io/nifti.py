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
volume is read from an uncompressed file; ``metadata['time_points']`` says how many there are.

Channels: a 5th dimension (``dim[5]``, NIfTI's place for the values of one voxel: ``vector``, ``rgb vector``, ...
intents; the intent code itself is not needed) of 2 to 4 components gives that many channels, ``array`` the first
and ``LoadedVolume.channels`` the others, of the time point ``time_index`` when ``dim[4]`` > 1; the scaling applies
to every component, which share one voxel type. ``RGB24`` / ``RGBA32`` voxels (nibabel's structured arrays) give
their 3 / 4 uint8 components as channels, unscaled (the standard ignores ``scl_slope`` for RGB data).
``metadata['notes']`` says how many channels. More than 4 components, or a 6th or 7th dimension above 1 (matrices,
tensors), are refused.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import VolumeReadError
from .libraries import require, rescaled
from .loaded import TIME_POINT_NOTE, LoadedVolume, channel_notes, split_channels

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


def _volume_key(shape: tuple, dtype: np.dtype, time_index: int, path: Path):
    """The index of the 3D volume to read (with its components axis when there are several), the number of time
    points and of components per voxel; refuses more than ``core.channels.MAX_CHANNELS`` components."""
    from ..core.channels import MAX_CHANNELS

    name = path.name
    if len(shape) > 5 and any(n > 1 for n in shape[5:]):
        raise VolumeReadError(f"{name}: {len(shape)}D data of shape {shape} (a matrix or tensor per voxel) is not "
                              "supported; VolRay reads up to 4 components per voxel (a 5th dimension); extract "
                              "them first")
    count = shape[4] if len(shape) > 4 else 1
    fields = len(dtype.names) if dtype.names else 1  # RGB24, RGBA32
    if count * fields > MAX_CHANNELS:
        raise VolumeReadError(f"{path}: {count * fields} components per voxel; VolRay shows at most {MAX_CHANNELS} "
                              "channels of one volume (extract the ones you need)")
    times = shape[3] if len(shape) > 3 else 1
    if not 0 <= time_index < times:
        raise VolumeReadError(f"{name}: time point {time_index} does not exist; the file has {times} (0-{times - 1})")
    key = (slice(None),) * min(len(shape), 3) + ((time_index,) if len(shape) > 3 else ())
    if len(shape) > 4:
        key += (slice(None) if count > 1 else 0,) + (0,) * (len(shape) - 5)
    return key, times, count


def _voxels(image, key: tuple, times: int, count: int, path: Path) -> tuple:
    """The scaled voxels as ``[k, j, i]``, one array per component. Integer data is scaled here rather than by
    nibabel, which returns float64 for any scaling: CT's ``slope 1, inter -1024`` stays int16 (a quarter of the
    memory, exact); so are RGB voxels, which nibabel cannot scale."""
    name = path.name
    proxy = image.dataobj
    dtype = np.dtype(proxy.dtype)
    structured = dtype.names is not None
    if getattr(proxy, "is_proxy", False) and (structured or (times == 1 and dtype.kind in "iu")):
        stored = np.asanyarray(proxy.get_unscaled())[key]  # a memory map (uncompressed): reads only the key's voxels
        slope, inter = (1.0, 0.0) if structured else (proxy.slope, proxy.inter)
    else:
        stored, slope, inter = np.asanyarray(proxy[key]), 1.0, 0.0
    while stored.ndim < 3:
        stored = stored[..., np.newaxis]
    if structured:  # components last, as a 5th dimension would be
        stored = np.stack([stored[field] for field in dtype.names], axis=-1)
    if not structured and count == 1:
        return (rescaled(stored.T, slope, inter, name),)  # [i, j, k] in Fortran order -> [k, j, i] in C order, a view
    block = stored.T  # [c, k, j, i]
    flat = rescaled(block.reshape(-1, *block.shape[2:]), slope, inter, name)  # one voxel type for every component
    return split_channels(flat.reshape(block.shape), 0, str(path))


def read_nifti(path, *, time_index: int = 0, mmap: bool = True) -> LoadedVolume:
    """Read one 3D volume of a NIfTI-1 or NIfTI-2 file.

    Parameters
    ----------
    path : path-like
        ``.nii``, ``.nii.gz`` or the ``.hdr`` of a pair.
    time_index : int
        Which time point of a 4D or 5D file (0 for 3D files).
    mmap : bool
        Memory-map uncompressed, unscaled data (nibabel's ``mmap``).

    Returns
    -------
    LoadedVolume
        ``array[z, y, x]`` (the file's ``[i, j, k]`` transposed, no copy); ``index_to_object`` the affine in
        RAS+ (``metadata['space']``); ``metadata['affine_source']`` ``'sform'``, ``'qform'`` or ``'pixdim'``;
        ``channels`` the 2nd .. 4th components of a 5D or RGB file (each its own copy, ``[z, y, x]``).

    Raises
    ------
    VolumeReadError
        Not NIfTI, truncated, unsupported dimensions, more than 4 components, or a time point that does not exist.

    >>> import tempfile, pathlib, nibabel
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> affine = np.array([[2.0, 0, 0, 10], [0, 3, 0, 20], [0, 0, 4, 30], [0, 0, 0, 1]])
    >>> nibabel.save(nibabel.Nifti1Image(np.arange(24, dtype=np.int16).reshape(4, 3, 2, order="F"), affine),
    ...              folder / "v.nii.gz")
    >>> vol = read_nifti(folder / "v.nii.gz")
    >>> vol.array.shape, int(vol.array[1, 2, 3]), (vol.index_to_object @ [3, 2, 1, 1]).tolist()
    ((2, 3, 4), 23, [16.0, 26.0, 34.0, 1.0])
    >>> vectors = np.arange(48, dtype=np.int16).reshape(4, 3, 2, 1, 2, order="F")  # [i, j, k, t, component]
    >>> nibabel.save(nibabel.Nifti1Image(vectors, affine), folder / "vec.nii")
    >>> vol = read_nifti(folder / "vec.nii")  # component 1 at i 3, j 2, k 1 is 24 + 3 + 4 * 2 + 12 * 1
    >>> len(vol.all_channels), vol.channels[0].shape, int(vol.channels[0][1, 2, 3])
    (2, (2, 3, 4), 47)
    >>> import shutil; shutil.rmtree(folder)
    """
    path = Path(path)
    image = _load(path, mmap)
    key, times, count = _volume_key(tuple(int(n) for n in image.shape), np.dtype(image.get_data_dtype()),
                                    int(time_index), path)
    affine, source = _affine(image)
    try:
        parts = _voxels(image, key, times, count, path)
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
    notes = (f"4D file: time point {time_index} of {times} {TIME_POINT_NOTE}",) if times > 1 else ()
    notes += channel_notes(parts).get("notes", ())
    if notes:
        metadata["notes"] = notes
    return LoadedVolume(array=parts[0], channels=parts[1:], index_to_object=affine, source=str(path),
                        metadata=metadata)
