"""NRRD volumes: detached headers (``.nhdr`` + data file) and attached ``.nrrd`` files.

Supported: ``type`` (the 8 numeric types VolRay keeps), ``dimension`` 3 (or 4 with a size-1 axis, which is
dropped), ``sizes``, ``endian``, ``encoding`` raw / gzip (``gz``) / bzip2 (``bz2``) / ascii (``text``,
``txt``), ``data file`` (one file; relative to the header's folder), ``line skip``, ``byte skip`` (``-1`` for
raw data at the end of the file), ``spacings``, ``space``, ``space dimension``, ``space directions`` (with
``none`` for a non-spatial axis), ``space origin``. Other fields and ``key:=value`` pairs are parsed and kept
in ``metadata['nrrd_fields']`` / ``metadata['nrrd_keys']`` but do not affect the volume.

Space: object coordinates are the file's *space* coordinates, unchanged. An LPS file stays LPS (x = left,
y = posterior, z = superior) and a RAS file stays RAS; nothing is flipped, so a volume and a mesh exported
from the same tool in the same space line up. ``metadata['space']`` records the file's space name.

Byte and line skip follow the NRRD definition: ``line skip`` is applied to the data file as stored, then
``byte skip`` to the raw bytes or, for gzip/bzip2, to the decompressed stream.

Data file policy: see :mod:`addon.readers._paths` (absolute and ``..`` paths allowed, reported when missing).
The header is parsed as text only; no value is ever evaluated.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from ..core.volume import index_to_object_matrix
from .binary import decode_header_line as _decode_line
from .binary import numpy_dtype, offset_after_lines, open_for_reading, read_block
from .data_paths import check_data_file, resolve_data_file
from .errors import VolumeReadError
from .loaded import LoadedVolume, channel_notes, split_channels

__all__ = ["NrrdHeader", "parse_nrrd_header", "read_nhdr", "read_nrrd"]

_TYPES = {
    "u8": ("uchar", "unsigned char", "uint8", "uint8_t"),
    "i8": ("signed char", "int8", "int8_t"),
    "u16": ("ushort", "unsigned short", "unsigned short int", "uint16", "uint16_t"),
    "i16": ("short", "short int", "signed short", "signed short int", "int16", "int16_t"),
    "u32": ("uint", "unsigned int", "uint32", "uint32_t"),
    "i32": ("int", "signed int", "int32", "int32_t"),
    "f32": ("float",),
    "f64": ("double",),
}
_TYPE_CODES = {name: code for code, names in _TYPES.items() for name in names}
_UNSUPPORTED_TYPES = (
    "longlong", "long long", "long long int", "signed long long", "signed long long int", "int64", "int64_t",
    "ulonglong", "unsigned long long", "unsigned long long int", "uint64", "uint64_t", "block",
)  # fmt: skip
_ENCODINGS = {"raw": None, "gzip": "gzip", "gz": "gzip", "bzip2": "bz2", "bz2": "bz2",
              "ascii": "ascii", "text": "ascii", "txt": "ascii"}  # fmt: skip
# Spelling variants teem accepts for the same field.
_FIELD_ALIASES = {"datafile": "data file", "lineskip": "line skip", "byteskip": "byte skip",
                  "spacedirections": "space directions", "spaceorigin": "space origin",
                  "spacedimension": "space dimension", "spaceunits": "space units", "oldmin": "old min",
                  "oldmax": "old max", "blocksize": "block size", "axismins": "axis mins", "axismaxs": "axis maxs",
                  "centerings": "centers"}  # fmt: skip
# A header longer than this is not a header (an attached file without the blank separator line, or junk).
_MAX_HEADER_BYTES = 1 << 20
# No file VolRay reads holds more voxel bytes than this (1 PiB); a larger 'sizes' is a corrupt header, and refusing it
# here keeps the size arithmetic inside int64 and never asks for an impossible allocation.
_MAX_DATA_BYTES = 1 << 50
# Skips and sizes past this are not offsets into any real file (and would overflow a file seek).
_MAX_INT = 1 << 62


class NrrdHeader:
    """A parsed NRRD header: fields, key/value pairs, where each field was written, and where data starts.

    Attributes
    ----------
    path : Path
    fields : dict[str, str]
        Canonical field name (``'space directions'``) to its text.
    keys : dict[str, str]
        ``key:=value`` pairs.
    lines : dict[str, tuple[int, str]]
        Field name to ``(line number, line text)``, for error messages.
    data_offset : int or None
        Attached headers: byte offset just after the blank line that ends the header; ``None`` when the
        header ends with the file (a detached header).
    """

    def __init__(self, path: Path):
        self.path = path
        self.fields: dict[str, str] = {}
        self.keys: dict[str, str] = {}
        self.lines: dict[str, tuple[int, str]] = {}
        self.data_offset: int | None = None

    def error(self, field: str, problem: str) -> VolumeReadError:
        """A ``VolumeReadError`` quoting the line that holds ``field``."""
        if field in self.lines:
            number, text = self.lines[field]
            return VolumeReadError(f"{self.path}, line {number} {text!r}: {problem}")
        return VolumeReadError(f"{self.path}: {problem}")

    def get(self, field: str, default=None):
        return self.fields.get(field, default)


def parse_nrrd_header(path) -> NrrdHeader:
    """Parse the text header of a ``.nhdr`` or ``.nrrd`` file, without reading the data.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    NrrdHeader

    >>> import tempfile, os
    >>> fd, name = tempfile.mkstemp(suffix=".nhdr")
    >>> _ = os.write(fd, b"NRRD0004\\n# a comment\\ntype: short\\nSizes: 4 3 2\\nmodality:=CT\\n"); os.close(fd)
    >>> header = parse_nrrd_header(name)
    >>> header.fields["type"], header.fields["sizes"], header.keys, header.data_offset
    ('short', '4 3 2', {'modality': 'CT'}, None)
    >>> os.remove(name)
    """
    path = Path(path)
    header = NrrdHeader(path)
    with open_for_reading(path, "NRRD file") as f:
        magic = f.readline(64)
        if not re.fullmatch(rb"NRRD\d{4}\r?\n?", magic):
            raise VolumeReadError(
                f"{path}: not a NRRD file (the first line must be a magic like 'NRRD0004', found {magic[:20]!r})"
            )
        number = 1
        consumed = len(magic)
        while True:
            raw_line = f.readline(_MAX_HEADER_BYTES)
            if not raw_line:
                break  # end of file: a detached header
            number += 1
            consumed += len(raw_line)
            if consumed > _MAX_HEADER_BYTES:
                raise VolumeReadError(
                    f"{path}: header longer than {_MAX_HEADER_BYTES} bytes without the blank line that ends it; "
                    "is this a NRRD file?"
                )
            line = _decode_line(raw_line).rstrip("\r\n")
            if not line.strip():
                header.data_offset = f.tell()
                break
            if line.startswith("#"):
                continue
            _parse_line(header, number, line)
            if (header.fields.get("data file", "").split() or [""])[0].upper() == "LIST":
                break  # file names follow, one a line: refused with its own message, not as malformed fields
    return header


def _parse_line(header: NrrdHeader, number: int, line: str) -> None:
    key_value = line.find(":=")
    colon = line.find(": ")
    if key_value >= 0 and (colon < 0 or key_value < colon):
        header.keys[line[:key_value]] = line[key_value + 2 :]
        return
    if colon < 0:
        if line.rstrip().endswith(":"):
            colon = len(line.rstrip()) - 1  # a field with an empty value
        else:
            raise VolumeReadError(
                f"{header.path}, line {number} {line!r}: expected 'field: value' or 'key:=value'; fix or remove it"
            )
    name = re.sub(r"\s+", " ", line[:colon].strip().lower())
    name = _FIELD_ALIASES.get(name.replace(" ", ""), name)
    if name in header.fields:
        raise VolumeReadError(
            f"{header.path}, line {number} {line!r}: field {name!r} given twice (first on line "
            f"{header.lines[name][0]}); remove one"
        )
    header.fields[name] = line[colon + 1 :].strip()
    header.lines[name] = (number, line)


def _ints(header: NrrdHeader, field: str) -> list[int]:
    try:
        values = [int(token) for token in header.fields[field].split()]
    except ValueError:
        raise header.error(field, f"{field!r} must be whole numbers") from None
    if any(abs(v) > _MAX_INT for v in values):
        raise header.error(field, f"{field!r} has a number too large for any file")
    return values


def _one_int(header: NrrdHeader, field: str, default: int) -> int:
    """A field holding one whole number (``line skip``, ``byte skip``), or ``default`` when absent."""
    if field not in header.fields:
        return default
    values = _ints(header, field)
    if len(values) != 1:
        raise header.error(field, f"{field!r} must be one whole number, found {len(values)}")
    return values[0]


def _vector(header: NrrdHeader, field: str, text: str) -> list[float] | None:
    """``'(1, 0, 0.5)'`` to floats; ``'none'`` to None."""
    if text.lower() == "none":
        return None
    try:
        values = [float(v) for v in text.strip()[1:-1].split(",")]
    except ValueError:
        raise header.error(field, f"vector {text!r} must be numbers like (1, 0, 0.5)") from None
    if not all(np.isfinite(values)):
        raise header.error(field, f"vector {text!r} must be finite")
    return values


def _vectors(header: NrrdHeader, field: str) -> list[list[float] | None]:
    text = header.fields[field]
    tokens = re.findall(r"\([^()]*\)|none", text, re.IGNORECASE)
    if re.sub(r"\([^()]*\)|none|\s", "", text, flags=re.IGNORECASE):
        raise header.error(field, f"{field!r} must be vectors like (1,0,0) or 'none', separated by spaces")
    return [_vector(header, field, token) for token in tokens]


def read_nhdr(path, mmap: bool = True) -> LoadedVolume:
    """Read a NRRD volume, detached (``.nhdr``) or attached (``.nrrd``).

    Parameters
    ----------
    path : path-like
        The header file.
    mmap : bool
        Memory-map raw native-endian data read-only.

    Returns
    -------
    LoadedVolume
        ``array[z, y, x]``; ``index_to_object`` columns are the space directions (or ``diag(spacings)``), its
        translation the space origin, in the file's space (see the module notes).

    Raises
    ------
    VolumeReadError
        The header is malformed (the message quotes the line), unsupported, or disagrees with the data.

    >>> import tempfile, os, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> (folder / "v.raw").write_bytes(np.arange(24, dtype=">i2").tobytes())
    48
    >>> _ = (folder / "v.nhdr").write_text(
    ...     "NRRD0004\\ntype: short\\ndimension: 3\\nsizes: 4 3 2\\nendian: big\\nencoding: raw\\n"
    ...     "space: left-posterior-superior\\nspace directions: (0.5,0,0) (0,0.5,0) (0,0,2)\\n"
    ...     "space origin: (10,20,30)\\ndata file: v.raw\\n")
    >>> vol = read_nhdr(folder / "v.nhdr")
    >>> int(vol.array[1, 2, 3]), vol.index_to_object @ [3, 2, 1, 1], vol.metadata["space"]
    (23, array([11.5, 21. , 32. ,  1. ]), 'left-posterior-superior')
    >>> import shutil; shutil.rmtree(folder)
    """
    path = Path(path)
    header = parse_nrrd_header(path)
    for required in ("type", "dimension", "sizes", "encoding"):
        if required not in header.fields:
            raise VolumeReadError(f"{path}: the header has no {required!r} field; a NRRD header needs one")

    type_name = re.sub(r"\s+", " ", header.fields["type"].lower())
    if type_name in _UNSUPPORTED_TYPES:
        raise header.error("type", f"type {type_name!r} is not supported; convert to 32-bit integers or float")
    if type_name not in _TYPE_CODES:
        raise header.error("type", f"unknown type {type_name!r}; use e.g. uchar, short, ushort, int, float, double")
    code = _TYPE_CODES[type_name]

    dims = _ints(header, "dimension")
    sizes = _ints(header, "sizes")
    if len(dims) != 1 or dims[0] not in (3, 4):
        raise header.error("dimension", "only 3D volumes (or 4D with one axis of size 1) are supported")
    if len(sizes) != dims[0]:
        raise header.error("sizes", f"'dimension: {dims[0]}' needs {dims[0]} sizes, found {len(sizes)}")
    if any(n < 1 for n in sizes):
        raise header.error("sizes", f"every size must be >= 1, got {sizes}")
    if math.prod(sizes) * numpy_dtype(code).itemsize > _MAX_DATA_BYTES:
        raise header.error("sizes", f"sizes {sizes} give more than {_MAX_DATA_BYTES} bytes of voxels; is the header "
                                    "corrupt?")

    directions = _vectors(header, "space directions") if "space directions" in header.fields else None
    if directions is not None and len(directions) != len(sizes):
        raise header.error("space directions", f"needs {len(sizes)} entries (one per axis), found {len(directions)}")
    spacings = None
    if "spacings" in header.fields:
        try:
            spacings = [float(v) for v in header.fields["spacings"].split()]
        except ValueError:
            raise header.error("spacings", "spacings must be numbers (or nan)") from None
        if len(spacings) != len(sizes):
            raise header.error("spacings", f"needs {len(sizes)} entries (one per axis), found {len(spacings)}")

    axes = list(range(len(sizes)))
    all_sizes, channel_axis = list(sizes), None
    if len(sizes) == 4:
        singles = [a for a in axes if sizes[a] == 1]
        if singles:
            # Prefer the size-1 axis that has no space direction: that is the non-spatial one.
            dropped = next((a for a in singles if directions is not None and directions[a] is None), singles[0])
        else:
            dropped = channel_axis = _component_axis(header, sizes, directions)
        axes.remove(dropped)
    sizes = [sizes[a] for a in axes]

    if directions is not None:
        directions = [directions[a] for a in axes]
        for position, vector in enumerate(directions):
            if vector is None:
                raise header.error(
                    "space directions", f"spatial axis {position} has direction 'none'; VolRay needs three spatial axes"
                )
            if len(vector) != 3:
                raise header.error("space directions", f"vectors must have 3 components, got {len(vector)}")
        matrix = np.array(directions, dtype=np.float64).T  # columns are the index axes
        with np.errstate(over="ignore", invalid="ignore"):  # huge vectors: refused just below, no warning
            spacing = np.linalg.norm(matrix, axis=0)
            independent = abs(np.linalg.det(matrix)) >= 1e-12 * np.prod(spacing)
        if not np.all(np.isfinite(spacing)):
            raise header.error("space directions", "the direction vectors are too long to be voxel sizes")
        if np.any(spacing == 0) or not independent:
            raise header.error("space directions", "the directions are zero or not independent")
        direction = matrix / spacing
    else:
        direction = None
        spacing = np.ones(3)
        if spacings is not None:
            chosen = np.array([spacings[a] for a in axes])
            # nan marks "no spacing known" in NRRD: a unit voxel is the honest default.
            spacing = np.where(np.isfinite(chosen) & (chosen != 0), np.abs(chosen), 1.0)
    origin = np.zeros(3)
    if "space origin" in header.fields:
        vector = _vector(header, "space origin", header.fields["space origin"])
        if vector is None or len(vector) != 3:
            raise header.error("space origin", "needs one vector of 3 numbers like (0,0,0)")
        origin = np.array(vector)
    index_to_object = index_to_object_matrix(spacing, origin, direction)

    encoding_name = header.fields["encoding"].lower()
    if encoding_name not in _ENCODINGS:
        raise header.error("encoding", f"encoding {encoding_name!r} is not supported; use raw, gzip, bzip2 or ascii")
    encoding = _ENCODINGS[encoding_name]
    itemsize = numpy_dtype(code).itemsize
    endian = header.get("endian", "").lower()
    if itemsize > 1 and encoding != "ascii" and endian not in ("little", "big"):
        raise header.error(
            "endian", f"multi-byte data needs 'endian: little' or 'endian: big', found {endian or 'none'!r}"
        )
    dtype = numpy_dtype(code, endian if endian in ("little", "big") else "little")

    if "data file" in header.fields:
        name = header.fields["data file"]
        if (name.split() or [""])[0].upper() == "LIST" or "%" in name:  # an empty name: resolve_data_file says so
            raise header.error("data file", "multi-file data (LIST or a numbered pattern) is not supported")
        data_path, note = resolve_data_file(path, name)
        check_data_file(path, data_path, note)
        start = 0
    elif header.data_offset is not None:
        data_path, note, start = path, "", header.data_offset
    else:
        raise VolumeReadError(f"{path}: a detached header needs a 'data file:' field naming the voxel file")

    line_skip = _one_int(header, "line skip", 0)
    byte_skip = _one_int(header, "byte skip", 0)
    if line_skip < 0:
        raise header.error("line skip", "line skip must be >= 0")
    if byte_skip < -1:
        raise header.error("byte skip", "byte skip must be >= 0, or -1 for data at the end of the file")
    if byte_skip == -1 and encoding is not None:
        raise header.error("byte skip", "'byte skip: -1' works only with 'encoding: raw'")
    start = offset_after_lines(data_path, start, line_skip)
    shape_zyx = tuple(sizes[::-1])
    if channel_axis is not None:  # the component axis is the fastest (interleaved) or the slowest (planar)
        count = all_sizes[channel_axis]
        shape_zyx = (shape_zyx[0], shape_zyx[1], shape_zyx[2] * count) if channel_axis == 0 else (
            shape_zyx[0] * count, shape_zyx[1], shape_zyx[2])

    if encoding == "ascii":
        array = _read_ascii(header, data_path, start, byte_skip, dtype, shape_zyx)
    elif encoding is None:
        array = read_block(
            data_path, dtype, shape_zyx, offset=start + max(byte_skip, 0), mmap=mmap, data_at_end=byte_skip == -1
        )
    else:
        array = read_block(data_path, dtype, shape_zyx, offset=start, compression=encoding, skip_decompressed=byte_skip)
    parts = (array,)
    if channel_axis is not None:
        block = array.reshape(all_sizes[::-1])  # numpy axis 3 - a is NRRD axis a
        parts = split_channels(block, 3 - channel_axis, str(path))
    return LoadedVolume(
        array=parts[0],
        channels=parts[1:],
        index_to_object=index_to_object,
        source=str(path),
        metadata={
            "format": "nrrd",
            "data_file": str(data_path),
            "space": header.get("space"),
            "encoding": encoding_name,
            "nrrd_fields": dict(header.fields),
            "nrrd_keys": dict(header.keys),
            **channel_notes(parts),
        },
    )


read_nrrd = read_nhdr  # attached and detached headers go through the same parse

#: NRRD kinds of an axis that runs over the components of one voxel, not over space.
_COMPONENT_KINDS = ("vector", "covariant-vector", "normal", "list", "point", "stub", "scalar", "complex", "2-vector",
                    "3-color", "rgb-color", "hsv-color", "xyz-color", "4-color", "rgba-color", "3-vector",
                    "3-gradient", "3-normal", "4-vector", "quaternion")


def _component_axis(header: NrrdHeader, sizes, directions) -> int:
    """The axis of a 4D volume that holds each voxel's components (channels): the one whose ``kinds`` entry is not
    spatial or whose space direction is ``none``; it must be the first or the last axis."""
    kinds = header.get("kinds", "").lower().split()
    candidates = [a for a, k in enumerate(kinds) if k in _COMPONENT_KINDS] if len(kinds) == 4 else []
    if not candidates and directions is not None:
        candidates = [a for a in range(4) if directions[a] is None]
    if len(candidates) != 1:
        raise header.error("sizes", f"a 4D volume ({sizes}) needs one component axis (its 'kinds' entry 'vector', "
                                    "'list', 'RGB-color', ..., or its space direction 'none') or one axis of size 1; "
                                    "time series are not supported (extract one frame first)")
    axis = candidates[0]
    from ..core.channels import MAX_CHANNELS

    if sizes[axis] > MAX_CHANNELS:
        raise header.error("sizes", f"{sizes[axis]} components per voxel; VolRay shows at most {MAX_CHANNELS} "
                                    "channels of one volume (extract the ones you need)")
    if axis not in (0, 3):
        raise header.error("sizes", f"the component axis must be the first or the last axis, found axis {axis}")
    return axis


def _read_ascii(header, data_path: Path, start: int, byte_skip: int, dtype, shape_zyx) -> np.ndarray:
    with open_for_reading(data_path, "data file") as f:
        f.seek(start + byte_skip)
        text = f.read().decode("latin-1")
    try:
        values = np.array(text.replace(",", " ").split(), dtype=np.float64)
    except ValueError:
        raise VolumeReadError(f"{data_path}: ascii data contains something that is not a number") from None
    expected = int(np.prod(shape_zyx))
    if values.size != expected:
        raise VolumeReadError(
            f"{data_path}: expected {'*'.join(map(str, shape_zyx[::-1]))} = {expected} ascii values, found "
            f"{values.size}; check 'sizes' in {header.path}"
        )
    return values.astype(dtype.newbyteorder("=")).reshape(shape_zyx)
