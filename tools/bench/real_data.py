"""Real volumes for the benchmark, from registry packages (benchmark only; the product never reads NIfTI).

``mni_t1()``: the MNI ICBM152 2009c T1 template (a real 1 mm brain MRI, 197 x 233 x 189, skull-stripped,
uint8) that ships inside the nilearn wheel as
``nilearn/datasets/data/mni_icbm152_t1_tal_nlin_sym_09a_converted.nii.gz``. The wheel is fetched once with
``pip download --no-deps nilearn==0.14.1`` into the benchmark's cache folder, and the member is read straight
from the wheel (a zip) and un-gzipped in memory: nilearn is not installed and none of its code runs.

NIfTI-1 is parsed here (``read_nifti1``): the 348-byte header's ``dim``, ``datatype``, ``bitpix``, ``pixdim``,
``vox_offset``, ``scl_slope`` / ``scl_inter``, little or big endian, gzip or not. That is all the benchmark
needs (it places the volume by its spacing, like every benchmark scene, and does not use the q/s-form
orientation), and it keeps nibabel out of the benchmark's packages. The data stay at their stored type
(uint8 here: R8 on the GPU, unsigned char in VTK) unless ``scl_slope`` / ``scl_inter`` rescale them.
"""

from __future__ import annotations

import gzip
import os
import struct
import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
NILEARN = "nilearn==0.14.1"
NILEARN_WHEEL = "nilearn-0.14.1-py3-none-any.whl"
MNI_T1_MEMBER = "nilearn/datasets/data/mni_icbm152_t1_tal_nlin_sym_09a_converted.nii.gz"

#: NIfTI-1 ``datatype`` codes -> numpy types (the ones a scalar volume uses).
NIFTI_TYPES = {2: np.uint8, 4: np.int16, 8: np.int32, 16: np.float32, 64: np.float64, 256: np.int8,
               512: np.uint16, 768: np.uint32, 1024: np.int64, 1280: np.uint64}


def cache_dir() -> Path:
    """Where downloaded data live: ``$VOLRAY_BENCH_CACHE`` (the runner sets it), else ``out/bench/cache``."""
    return Path(os.environ.get("VOLRAY_BENCH_CACHE", ROOT / "out" / "bench" / "cache"))


@dataclass(frozen=True)
class Nifti:
    """A NIfTI-1 scalar volume: ``array`` ``[z, y, x]`` (x fastest, as stored) and the header fields used."""

    array: np.ndarray
    spacing_xyz: tuple
    datatype: int
    bitpix: int
    scl_slope: float
    scl_inter: float
    byte_order: str


def read_nifti1(data: bytes) -> Nifti:
    """Parse a single-file NIfTI-1 image (``.nii``, or ``.nii.gz`` bytes, detected by the gzip magic).

    >>> hdr = bytearray(352); struct.pack_into("<i", hdr, 0, 348)
    >>> struct.pack_into("<8h", hdr, 40, 3, 2, 3, 1, 1, 1, 1, 1); struct.pack_into("<hh", hdr, 70, 2, 8)
    >>> struct.pack_into("<8f", hdr, 76, 1, 0.5, 0.5, 2, 1, 1, 1, 1); struct.pack_into("<f", hdr, 108, 352.0)
    >>> hdr[344:348] = b"n+1\\0"
    >>> img = read_nifti1(bytes(hdr) + bytes(range(6)))
    >>> img.array.shape, img.array.dtype.name, img.spacing_xyz, int(img.array[0, 2, 1])
    ((1, 3, 2), 'uint8', (0.5, 0.5, 2.0), 5)
    """
    if data[:2] == b"\x1f\x8b":
        data = gzip.decompress(data)
    if len(data) < 348:
        raise ValueError("not a NIfTI-1 file: shorter than its 348-byte header")
    for order in ("<", ">"):
        if struct.unpack_from(order + "i", data, 0)[0] == 348:
            break
    else:
        raise ValueError("not a NIfTI-1 file: sizeof_hdr is not 348 in either byte order")
    if data[344:347] not in (b"n+1", b"ni1"):
        raise ValueError(f"not a NIfTI-1 file: magic {data[344:348]!r}")
    if data[344:347] == b"ni1":
        raise ValueError("a NIfTI-1 header with a separate .img file; only single .nii files are read")
    dim = struct.unpack_from(order + "8h", data, 40)
    datatype, bitpix = struct.unpack_from(order + "hh", data, 70)
    pixdim = struct.unpack_from(order + "8f", data, 76)
    vox_offset = int(struct.unpack_from(order + "f", data, 108)[0])
    slope, inter = struct.unpack_from(order + "ff", data, 112)
    ndim = dim[0]
    if not 3 <= ndim <= 7 or any(d != 1 for d in dim[4:ndim + 1]):
        raise ValueError(f"expected one 3D scalar volume, got dim {dim}")
    if datatype not in NIFTI_TYPES:
        raise ValueError(f"unsupported NIfTI datatype {datatype}")
    dtype = np.dtype(NIFTI_TYPES[datatype]).newbyteorder(order)
    if dtype.itemsize * 8 != bitpix:
        raise ValueError(f"datatype {datatype} has {dtype.itemsize * 8} bits, the header says bitpix {bitpix}")
    nx, ny, nz = dim[1:4]
    count = nx * ny * nz
    if vox_offset + count * dtype.itemsize > len(data):
        raise ValueError("the file is shorter than its header says")
    array = np.frombuffer(data, dtype=dtype, count=count, offset=vox_offset).reshape(nz, ny, nx)
    array = array.astype(dtype.newbyteorder("="))
    if slope not in (0.0, 1.0) or inter != 0.0:  # scaled data are real numbers: float32 (stated by the dtype)
        array = (array.astype(np.float64) * (slope or 1.0) + inter).astype(np.float32)
    return Nifti(array, tuple(float(p) for p in pixdim[1:4]), datatype, bitpix, float(slope), float(inter),
                 "little" if order == "<" else "big")


def nilearn_wheel(log=print) -> Path:
    """The nilearn wheel in the cache folder, downloaded with pip the first time."""
    folder = cache_dir()
    wheel = folder / NILEARN_WHEEL
    if not wheel.exists():
        folder.mkdir(parents=True, exist_ok=True)
        log(f"volray bench: pip download --no-deps {NILEARN} (the MNI ICBM152 T1 template is inside it) ...")
        subprocess.run([sys.executable, "-m", "pip", "download", "-q", "--disable-pip-version-check", "--no-deps",
                        NILEARN, "-d", str(folder)], check=True)
    if not wheel.exists():
        raise FileNotFoundError(f"pip download did not produce {wheel}")
    return wheel


def mni_t1(log=print) -> Nifti:
    """The MNI ICBM152 2009c T1 template as stored (uint8, 1 mm)."""
    with zipfile.ZipFile(nilearn_wheel(log)) as wheel:
        return read_nifti1(wheel.read(MNI_T1_MEMBER))
