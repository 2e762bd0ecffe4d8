"""MetaImage volumes (ITK's ``.mhd`` header + data file, or ``.mha`` with the data in the same file).

Supported tags (case-insensitive): ``ObjectType`` (Image), ``NDims`` 3 (or 4 with a size-1 last axis),
``DimSize``, ``ElementType`` (``MET_UCHAR MET_CHAR MET_USHORT MET_SHORT MET_UINT MET_INT MET_FLOAT
MET_DOUBLE``), ``ElementNumberOfChannels`` 1 to 4 (interleaved components:
``LoadedVolume.channels``), ``ElementSpacing`` (else ``ElementSize``), ``Offset`` /
``Origin`` / ``Position``, ``TransformMatrix`` / ``Orientation`` / ``Rotation``, ``ElementByteOrderMSB`` /
``BinaryDataByteOrderMSB``, ``BinaryData``, ``CompressedData`` (zlib, streamed; ``CompressedDataSize`` is
checked when given), ``HeaderSize`` (``-1``: the data are the last bytes of the file) and ``ElementDataFile``
(a file name relative to the header's folder, or ``LOCAL`` for data following the header). ``ElementDataFile``
must be the last tag, as the format requires.

Geometry follows ITK: ``TransformMatrix`` lists the direction of index axis 0, then axis 1, then axis 2, three
numbers each (so the numbers are the direction matrix's columns); ``Offset`` is the position of voxel
``(0, 0, 0)``. Object coordinates are the file's physical coordinates (LPS for ITK-written files), not flipped;
``metadata['space']`` holds ``AnatomicalOrientation`` when the file gives it.

Data file policy: see :mod:`addon.readers._paths`.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..core.channels import MAX_CHANNELS
from ..core.volume import index_to_object_matrix
from .binary import decode_header_line as _decode_line
from .binary import numpy_dtype, open_for_reading, read_block
from .data_paths import check_data_file, resolve_data_file
from .errors import VolumeReadError
from .loaded import LoadedVolume, channel_notes, split_channels

__all__ = ["parse_mhd_header", "read_mha", "read_mhd"]

_ELEMENT_TYPES = {
    "MET_UCHAR": "u8",
    "MET_CHAR": "i8",
    "MET_USHORT": "u16",
    "MET_SHORT": "i16",
    "MET_UINT": "u32",
    "MET_INT": "i32",
    "MET_FLOAT": "f32",
    "MET_DOUBLE": "f64",
}
# Tag spellings MetaIO treats as synonyms, mapped to the first one.
_SYNONYMS = {
    "origin": "offset",
    "position": "offset",
    "orientation": "transformmatrix",
    "rotation": "transformmatrix",
    "binarydatabyteordermsb": "elementbyteordermsb",
}
_MAX_HEADER_BYTES = 1 << 20
# No file VolRay reads holds more voxel bytes than this (1 PiB): a larger DimSize is a corrupt header, and refusing it
# keeps the size arithmetic inside int64 and never asks for an impossible allocation.
_MAX_DATA_BYTES = 1 << 50
# Whole numbers past this are not sizes or offsets of any real file (and would overflow a file seek).
_MAX_INT = 1 << 62


def parse_mhd_header(path) -> tuple[dict[str, tuple[int, str, str]], int]:
    """Parse a MetaImage header into ``{lowercase tag: (line number, line, value)}`` and the data offset.

    The offset is the byte just after the ``ElementDataFile`` line (where ``LOCAL`` data start).

    >>> import tempfile, os
    >>> fd, name = tempfile.mkstemp(suffix=".mhd")
    >>> _ = os.write(fd, b"NDims = 3\\nDimSize = 4 3 2\\nElementDataFile = v.raw\\n"); os.close(fd)
    >>> tags, offset = parse_mhd_header(name)
    >>> tags["dimsize"][2], tags["elementdatafile"][2], offset
    ('4 3 2', 'v.raw', 50)
    >>> os.remove(name)
    """
    path = Path(path)
    tags: dict[str, tuple[int, str, str]] = {}
    with open_for_reading(path, "MetaImage header") as f:
        number = 0
        while True:
            raw_line = f.readline(_MAX_HEADER_BYTES)
            if not raw_line:
                break
            number += 1
            if f.tell() > _MAX_HEADER_BYTES:
                raise VolumeReadError(
                    f"{path}: no 'ElementDataFile' within {_MAX_HEADER_BYTES} bytes; is this a MetaImage?"
                )
            line = _decode_line(raw_line).rstrip("\r\n")
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            if "=" not in line:
                raise VolumeReadError(f"{path}, line {number} {line!r}: expected 'Tag = value'; fix or remove it")
            tag, value = (part.strip() for part in line.split("=", 1))
            key = _SYNONYMS.get(tag.lower(), tag.lower())
            if key in tags:
                raise VolumeReadError(
                    f"{path}, line {number} {line!r}: {tag} given twice (first on line {tags[key][0]}); remove one"
                )
            tags[key] = (number, line, value)
            if key == "elementdatafile":
                return tags, f.tell()
    raise VolumeReadError(f"{path}: no 'ElementDataFile' tag; a MetaImage header must end with one")


def _error(path, tags, key: str, problem: str) -> VolumeReadError:
    number, line, _ = tags[key]
    return VolumeReadError(f"{path}, line {number} {line!r}: {problem}")


def _numbers(path, tags, key: str, count: int | None, kind=float) -> list | None:
    if key not in tags:
        return None
    try:
        values = [kind(v) for v in tags[key][2].split()]
    except ValueError:
        raise _error(path, tags, key, "expected numbers") from None
    if count is not None and len(values) != count:
        raise _error(path, tags, key, f"expected {count} numbers, found {len(values)}")
    if kind is int:  # Python ints are exact and finite, but may be too large for numpy or a file offset
        if any(abs(v) > _MAX_INT for v in values):
            raise _error(path, tags, key, "a number is too large for any file")
    elif not all(math.isfinite(v) for v in values):
        raise _error(path, tags, key, "numbers must be finite")
    return values


def _flag(path, tags, key: str, default: bool) -> bool:
    if key not in tags:
        return default
    value = tags[key][2].lower()
    if value in ("true", "1", "yes"):
        return True
    if value in ("false", "0", "no"):
        return False
    raise _error(path, tags, key, "expected True or False")


def read_mhd(path, mmap: bool = True) -> LoadedVolume:
    """Read a MetaImage volume (``.mhd`` with a data file, or ``.mha`` with ``ElementDataFile = LOCAL``).

    Parameters
    ----------
    path : path-like
        The header file.
    mmap : bool
        Memory-map uncompressed native-endian data read-only.

    Returns
    -------
    LoadedVolume
        ``array[z, y, x]``, ``index_to_object = [D @ diag(spacing) | offset]``.

    Raises
    ------
    VolumeReadError
        Malformed header (the message quotes the line), unsupported type or layout, or a size mismatch.

    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> (folder / "v.raw").write_bytes(np.arange(24, dtype="<f4").tobytes())
    96
    >>> _ = (folder / "v.mhd").write_text(
    ...     "ObjectType = Image\\nNDims = 3\\nDimSize = 4 3 2\\nElementType = MET_FLOAT\\n"
    ...     "ElementSpacing = 0.5 0.5 2\\nOffset = 10 20 30\\nElementByteOrderMSB = False\\n"
    ...     "ElementDataFile = v.raw\\n")
    >>> vol = read_mhd(folder / "v.mhd")
    >>> float(vol.array[1, 2, 3]), vol.index_to_object @ [3, 2, 1, 1]
    (23.0, array([11.5, 21. , 32. ,  1. ]))
    >>> import shutil; shutil.rmtree(folder)
    """
    path = Path(path)
    tags, header_end = parse_mhd_header(path)
    for required in ("ndims", "dimsize", "elementtype"):
        if required not in tags:
            raise VolumeReadError(f"{path}: the header has no {required!r} tag (case-insensitive); add it")
    if "objecttype" in tags and tags["objecttype"][2].lower() != "image":
        raise _error(path, tags, "objecttype", "only 'ObjectType = Image' holds a volume")

    ndims = _numbers(path, tags, "ndims", 1, int)[0]
    if ndims not in (3, 4):
        raise _error(path, tags, "ndims", "only 3D volumes (or 4D with a last axis of size 1) are supported")
    sizes = _numbers(path, tags, "dimsize", ndims, int)
    if any(n < 1 for n in sizes):
        raise _error(path, tags, "dimsize", f"every size must be >= 1, got {sizes}")
    if math.prod(sizes) * 8 > _MAX_DATA_BYTES:  # checked with the widest type, before the type is known
        raise _error(path, tags, "dimsize", f"{sizes} voxels are more than any file holds; is the header corrupt?")
    if ndims == 4:
        if sizes[3] != 1:
            raise _error(path, tags, "dimsize", "a 4D image needs a last axis of size 1 (time series unsupported)")
        sizes = sizes[:3]
    channels = _numbers(path, tags, "elementnumberofchannels", 1, int)
    channels = channels[0] if channels is not None else 1
    if not 1 <= channels <= MAX_CHANNELS:
        raise _error(path, tags, "elementnumberofchannels",
                     f"{channels} channels; VolRay shows 1 to {MAX_CHANNELS} channels of one volume")

    element = tags["elementtype"][2].upper()
    if element not in _ELEMENT_TYPES:
        raise _error(path, tags, "elementtype", f"{element} is not supported; use one of {', '.join(_ELEMENT_TYPES)}")
    big = _flag(path, tags, "elementbyteordermsb", False)
    dtype = numpy_dtype(_ELEMENT_TYPES[element], "big" if big else "little")

    spacing_key = "elementspacing" if "elementspacing" in tags else "elementsize"
    spacing = _numbers(path, tags, spacing_key, ndims) or [1.0] * ndims
    spacing = spacing[:3]
    if any(s <= 0 for s in spacing):
        raise _error(path, tags, spacing_key, f"spacing must be positive, got {spacing}")
    offset = (_numbers(path, tags, "offset", ndims) or [0.0] * ndims)[:3]
    direction = None
    values = _numbers(path, tags, "transformmatrix", ndims * ndims)
    if values is not None:
        # ITK: numbers [3a : 3a + 3] are the direction of index axis a, i.e. column a of the matrix.
        columns = np.array(values).reshape(ndims, ndims)[:3, :3]
        direction = columns.T
        with np.errstate(over="ignore", invalid="ignore"):  # huge entries: refused below, without a warning
            singular = not abs(np.linalg.det(direction)) >= 1e-9
        if singular:
            raise _error(path, tags, "transformmatrix", "the direction matrix is singular")
    with np.errstate(over="ignore", invalid="ignore"):  # refused just below, without a warning
        index_to_object = index_to_object_matrix(spacing, offset, direction)
    if not np.all(np.isfinite(index_to_object)):
        raise _error(path, tags, spacing_key, "spacing times the direction matrix overflows; is the header corrupt?")

    if not _flag(path, tags, "binarydata", True):
        raise _error(path, tags, "elementdatafile", "ASCII MetaImage data ('BinaryData = False') is not supported")
    name = tags["elementdatafile"][2]
    if name.upper() == "LOCAL":
        data_path, start = path, header_end
    elif (name.split() or [""])[0].upper() == "LIST" or "%" in name:  # MetaIO's test; a name may have spaces
        raise _error(path, tags, "elementdatafile", "multi-file data (LIST or a numbered pattern) is not supported")
    else:
        data_path, note = resolve_data_file(path, name)
        check_data_file(path, data_path, note)
        start = 0
    header_size = _numbers(path, tags, "headersize", 1, int)
    header_size = header_size[0] if header_size else 0
    if header_size < -1:
        raise _error(path, tags, "headersize", "HeaderSize must be >= 0, or -1 for data at the end of the file")
    compressed = _flag(path, tags, "compresseddata", False)
    shape_zyx = (sizes[2], sizes[1], sizes[0] * channels)  # components interleaved per voxel: x runs C times longer
    if compressed:
        if header_size == -1:
            raise _error(path, tags, "headersize", "'HeaderSize = -1' is not possible with compressed data")
        compressed_size = _numbers(path, tags, "compresseddatasize", 1, int)
        if compressed_size is not None:
            available = os.path.getsize(data_path) - start - header_size
            if compressed_size[0] > available:
                raise _error(
                    path, tags, "compresseddatasize",
                    f"says {compressed_size[0]} bytes but {data_path} has {available} after the header; "
                    "the file is truncated",
                )  # fmt: skip
        array = read_block(data_path, dtype, shape_zyx, offset=start + header_size, compression="zlib")
    else:
        array = read_block(
            data_path, dtype, shape_zyx, offset=start + max(header_size, 0), mmap=mmap, data_at_end=header_size == -1
        )
    space = tags.get("anatomicalorientation", (0, "", None))[2]
    parts = (split_channels(array.reshape(*sizes[::-1], channels), 3, str(path)) if channels > 1 else (array,))
    return LoadedVolume(
        array=parts[0],
        channels=parts[1:],
        index_to_object=index_to_object,
        source=str(path),
        metadata={"format": "metaimage", "data_file": str(data_path), "space": space, "compressed": compressed,
                  **channel_notes(parts)},
    )


read_mha = read_mhd  # ``.mha`` is the same format with ElementDataFile = LOCAL
