"""Headerless ("raw") volumes: the user, or the file name, supplies the layout.

A raw file is ``header_bytes`` of anything followed by ``nx * ny * nz`` voxels, x fastest, then y, then z
(the order of VolRay's ``array[z, y, x]``). gzip-compressed raw files (``.raw.gz``) are recognised by their
magic bytes or their ``.gz`` suffix; for them ``header_bytes`` counts bytes of the *decompressed* stream,
because such files are a compressed copy of a whole raw file.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.volume import index_to_object_matrix
from .binary import CANONICAL_DTYPES, numpy_dtype, open_for_reading, read_block
from .errors import VolumeReadError
from .loaded import LoadedVolume

__all__ = ["RawFilenameHints", "RawOptions", "canonical_dtype", "is_gzip_file", "parse_raw_filename", "read_raw"]

# Friendly names people type or find in file names; keys are lower case with spaces and dashes removed.
_DTYPE_ALIASES = {
    "u8": "u8", "uint8": "u8", "uchar": "u8", "unsignedchar": "u8", "ubyte": "u8", "byte": "u8", "8bit": "u8",
    "i8": "i8", "int8": "i8", "char": "i8", "signedchar": "i8", "sint8": "i8", "s8": "i8",
    "u16": "u16", "uint16": "u16", "ushort": "u16", "unsignedshort": "u16", "16bit": "u16",
    "i16": "i16", "int16": "i16", "short": "i16", "sint16": "i16", "s16": "i16",
    "u32": "u32", "uint32": "u32", "uint": "u32", "unsignedint": "u32", "32bitint": "u32",
    "i32": "i32", "int32": "i32", "int": "i32", "sint32": "i32", "s32": "i32",
    "f32": "f32", "float32": "f32", "float": "f32", "single": "f32", "real": "f32", "32bitfloat": "f32",
    "f64": "f64", "float64": "f64", "double": "f64", "64bitfloat": "f64",
    # numpy's own codes
    "u1": "u8", "i1": "i8", "u2": "u16", "i2": "i16", "u4": "u32", "i4": "i32", "f4": "f32", "f8": "f64",
}  # fmt: skip

_GZIP_MAGIC = b"\x1f\x8b"


def canonical_dtype(name: str) -> str:
    """VolRay's short code for a voxel type name, accepting common aliases.

    Parameters
    ----------
    name : str
        ``'u8'``, ``'uint16'``, ``'short'``, ``'float'``, ``'double'``, ``'16bit'`` ... (case-insensitive).

    >>> canonical_dtype("UInt16"), canonical_dtype("float"), canonical_dtype("unsigned char"), canonical_dtype(np.int16)
    ('u16', 'f32', 'u8', 'i16')
    >>> canonical_dtype("complex64")
    Traceback (most recent call last):
    ...
    volray.addon.io.errors.VolumeReadError: unsupported voxel type 'complex64'; use one of u8, i8, u16, ...
    """
    if not isinstance(name, str):
        try:
            name = np.dtype(name).name  # numpy dtypes and scalar types: np.uint16, np.dtype("<f4")
        except TypeError:
            name = str(name)
    key = re.sub(r"[\s_-]+", "", name.strip().lower())
    if key not in _DTYPE_ALIASES:
        raise VolumeReadError(
            f"unsupported voxel type {name!r}; use one of {', '.join(CANONICAL_DTYPES)} "
            "(or uint8, int16, float, double ...)"
        )
    return _DTYPE_ALIASES[key]


def _whole_number(value) -> int:
    """An exact integer (no trip through float, which rounds sizes past 2^53): 64, '64', 64.0."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return int(value)
    number = float(value)
    if not number.is_integer():
        raise ValueError(f"{value!r} is not a whole number")
    return int(str(value)) if isinstance(value, str) and str(value).strip().lstrip("+-").isdigit() else int(number)


def _three(value, name: str, kind=float) -> tuple:
    try:
        items = tuple(kind(v) for v in value)
    except (TypeError, ValueError):
        raise VolumeReadError(f"{name} must be three numbers (x, y, z), got {value!r}") from None
    if len(items) != 3:
        raise VolumeReadError(f"{name} must be three numbers (x, y, z), got {len(items)}: {value!r}")
    return items


@dataclass(frozen=True)
class RawOptions:
    """How to interpret a headerless volume file.

    Attributes
    ----------
    shape : (int, int, int)
        Voxel counts ``(x, y, z)``, x fastest in the file.
    dtype : str
        Voxel type; aliases are normalised to ``u8 i8 u16 i16 u32 i32 f32 f64``.
    byte_order : {'little', 'big'}
        Byte order of multi-byte voxels.
    header_bytes : int
        Bytes to skip before the voxels (of the decompressed stream for gzip files).
    spacing : (float, float, float)
        Voxel size ``(x, y, z)`` in object units.
    origin : (float, float, float)
        Object-space position of voxel ``(0, 0, 0)``'s centre.
    gzip : bool or None
        ``None`` detects gzip from the magic bytes or a ``.gz`` suffix.

    >>> RawOptions(shape=(256, 256, 113), dtype="uint16").dtype
    'u16'
    >>> RawOptions(shape=(256, 0, 113))
    Traceback (most recent call last):
    ...
    volray.addon.io.errors.VolumeReadError: every dimension must be a whole number >= 1, got (x, y, z) = (256, 0, 113)
    """

    shape: tuple = (1, 1, 1)
    dtype: str = "u8"
    byte_order: str = "little"
    header_bytes: int = 0
    spacing: tuple = (1.0, 1.0, 1.0)
    origin: tuple = (0.0, 0.0, 0.0)
    gzip: bool | None = None

    def __post_init__(self):
        # Normalise here so every consumer sees canonical values, and bad ones fail where they were given.
        shape = _three(self.shape, "shape", _whole_number)
        if any(n < 1 for n in shape):
            raise VolumeReadError(f"every dimension must be a whole number >= 1, got (x, y, z) = {shape}")
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "dtype", canonical_dtype(self.dtype))
        byte_order = str(self.byte_order).lower()
        byte_order = {"le": "little", "be": "big", "<": "little", ">": "big"}.get(byte_order, byte_order)
        if byte_order not in ("little", "big"):
            raise VolumeReadError(f"byte order must be 'little' or 'big', got {self.byte_order!r}")
        object.__setattr__(self, "byte_order", byte_order)
        if int(self.header_bytes) != self.header_bytes or self.header_bytes < 0:
            raise VolumeReadError(f"header size must be a whole number of bytes >= 0, got {self.header_bytes!r}")
        object.__setattr__(self, "header_bytes", int(self.header_bytes))
        spacing = _three(self.spacing, "spacing")
        if not all(np.isfinite(s) and s > 0 for s in spacing):
            raise VolumeReadError(f"spacing must be three positive numbers, got {spacing}")
        object.__setattr__(self, "spacing", spacing)
        origin = _three(self.origin, "origin")
        if not all(np.isfinite(o) for o in origin):
            raise VolumeReadError(f"origin must be three finite numbers, got {origin}")
        object.__setattr__(self, "origin", origin)

    @property
    def numpy_dtype(self) -> np.dtype:
        """The voxel dtype with the file's byte order."""
        return numpy_dtype(self.dtype, self.byte_order)


def is_gzip_file(path) -> bool:
    """Whether ``path`` starts with the gzip magic bytes.

    >>> import gzip, tempfile, os
    >>> fd, name = tempfile.mkstemp(); os.close(fd)
    >>> with gzip.open(name, "wb") as f: _ = f.write(b"abc")
    >>> is_gzip_file(name)
    True
    >>> os.remove(name)
    """
    with open_for_reading(Path(path)) as f:
        return f.read(2) == _GZIP_MAGIC


def read_raw(path, options: RawOptions, mmap: bool = True) -> LoadedVolume:
    """Read a headerless volume.

    Parameters
    ----------
    path : path-like
        The ``.raw`` (or ``.raw.gz``) file.
    options : RawOptions
        Layout of the file.
    mmap : bool
        Memory-map uncompressed native-endian files read-only (no copy). Foreign-endian or gzip files are read
        into one native-endian array either way.

    Returns
    -------
    LoadedVolume
        ``array`` of shape ``(z, y, x)``; ``index_to_object`` from spacing and origin.

    Raises
    ------
    VolumeReadError
        Missing or unreadable file, or a size that does not match the options (the message names both counts).

    >>> import tempfile, os
    >>> fd, name = tempfile.mkstemp(suffix=".raw")
    >>> _ = os.write(fd, np.arange(24, dtype="<u2").tobytes()); os.close(fd)
    >>> vol = read_raw(name, RawOptions(shape=(4, 3, 2), dtype="uint16", spacing=(1, 1, 2.5)))
    >>> vol.array.shape, int(vol.array[1, 2, 3]), vol.spacing.tolist()
    ((2, 3, 4), 23, [1.0, 1.0, 2.5])
    >>> read_raw(name, RawOptions(shape=(4, 3, 2), dtype="float64"))
    Traceback (most recent call last):
    ...
    volray.addon.io.errors.VolumeReadError: ...: expected 4*3*2*8 = 192 bytes after a 0-byte header, file has ...
    >>> os.remove(name)
    """
    path = Path(path)
    if not isinstance(options, RawOptions):
        raise TypeError(f"options must be a RawOptions, got {type(options).__name__}")
    compressed = options.gzip
    if compressed is None:
        compressed = is_gzip_file(path) or path.suffix.lower() == ".gz"
    nx, ny, nz = options.shape
    if compressed:
        array = read_block(
            path, options.numpy_dtype, (nz, ny, nx), compression="gzip", skip_decompressed=options.header_bytes
        )
    else:
        array = read_block(path, options.numpy_dtype, (nz, ny, nx), offset=options.header_bytes, mmap=mmap)
    return LoadedVolume(
        array=array,
        index_to_object=index_to_object_matrix(options.spacing, options.origin),
        source=str(path),
        metadata={"format": "raw", "data_file": str(path), "gzip": bool(compressed)},
    )


@dataclass(frozen=True)
class RawFilenameHints:
    """What a raw file's name says about its layout; ``None`` where it says nothing.

    Attributes
    ----------
    shape : (int, int, int) or None
    dtype : str or None
        Canonical code (``'u16'`` ...); None also when the name holds words of two different types.
    spacing : (float, float, float) or None
    byte_order : {'little', 'big'} or None
    type_words : tuple of str
        The voxel-type words of a name that holds two different types (``('short', 'uint8')``), else empty:
        the name is ambiguous and the type must be given (``ambiguity`` says so).
    """

    shape: tuple | None = None
    dtype: str | None = None
    spacing: tuple | None = None
    byte_order: str | None = None
    type_words: tuple = field(default=(), repr=False)

    @property
    def ambiguity(self) -> str:
        """Why the name's voxel type cannot be taken from it ('' when it can, or when it gives none).

        >>> print(parse_raw_filename("short_64x64x64_uint8.raw").ambiguity)  # doctest: +NORMALIZE_WHITESPACE
        short_64x64x64_uint8.raw: the name holds two voxel types, 'short' (i16) and 'uint8' (u8);
        give the type explicitly (the import option, or --dtype)
        """
        if len(self.type_words) < 2:
            return ""
        words = ", ".join(f"{w!r} ({_DTYPE_ALIASES[w]})" for w in self.type_words[:-1])
        last = self.type_words[-1]
        return (f"{self._name}: the name holds {len(self.type_words) if len(self.type_words) > 2 else 'two'} voxel "
                f"types, {words} and {last!r} ({_DTYPE_ALIASES[last]}); give the type explicitly (the import "
                "option, or --dtype)")

    _name: str = field(default="the file name", repr=False, compare=False)

    def options(self, **overrides) -> RawOptions:
        """``RawOptions`` from the hints, with ``overrides`` taking precedence.

        >>> parse_raw_filename("bonsai_256x256x256_uint8.raw").options(spacing=(1, 1, 2)).spacing
        (1.0, 1.0, 2.0)
        >>> parse_raw_filename("short_64x64x64_uint8.raw").options()
        Traceback (most recent call last):
        ...
        volray.addon.io.errors.VolumeReadError: short_64x64x64_uint8.raw: the name holds two voxel types, ...
        >>> parse_raw_filename("short_64x64x64_uint8.raw").options(dtype="u8").dtype
        'u8'
        """
        if self.ambiguity and overrides.get("dtype") is None:
            raise VolumeReadError(self.ambiguity)
        values = {k: v for k, v in vars(self).items() if v is not None and k in _OPTION_FIELDS}
        values.update(overrides)
        if "shape" not in values:
            raise VolumeReadError("the file name does not give the dimensions; enter x, y and z sizes")
        return RawOptions(**values)


# The hints that are RawOptions fields.
_OPTION_FIELDS = ("shape", "dtype", "spacing", "byte_order")
# Three numbers joined by 'x', not part of a longer run of numbers and x's (so "256x256x128x2" is no triple).
_NUMBER = r"(\d+(?:\.\d+)?)"
_TRIPLE = re.compile(rf"(?<![\d.])(?<!\dx){_NUMBER}x{_NUMBER}x{_NUMBER}(?!\d|\.\d|x\d)", re.IGNORECASE)
_BYTE_ORDERS = {
    "le": "little", "little": "little", "littleendian": "little", "lsb": "little", "intel": "little",
    "be": "big", "big": "big", "bigendian": "big", "msb": "big", "motorola": "big",
}  # fmt: skip
# Aliases that are ordinary words in names ("single_cell", "real_data"): not taken as a voxel type there.
_AMBIGUOUS_WORDS = {"byte", "real", "single"}
# Suffixes that are not part of the name's tokens (".raw.gz" is two of them).
_SUFFIXES = {".raw", ".gz", ".dat", ".bin", ".img", ".vol"}
# Longer runs of digits are not sizes or spacings (and would not survive float conversion exactly): ignored, like any
# other unrecognised part of a name.
_MAX_DIGITS = 15


def parse_raw_filename(name) -> RawFilenameHints:
    """Guess a raw file's layout from its name.

    Recognises ``NxNxN`` dimensions (the first triple of whole numbers), a triple with a decimal point as
    spacing (``1.0x1.0x2.5``), voxel types as words (``uint16``, ``u16``, ``8bit``, ``float32``, ``double`` ...;
    ``16bit`` is taken as unsigned) and byte-order words (``be``, ``le``, ``bigendian`` ...). Only the file
    name is looked at, never its folders. Anything unrecognised is ignored; this never raises. A name with
    words of two different voxel types (``short_..._uint8.raw``) gives no type: ``hints.ambiguity`` names both
    and ``hints.options()`` refuses unless the type is given.

    Parameters
    ----------
    name : str or path-like

    Returns
    -------
    RawFilenameHints

    >>> parse_raw_filename("head_256x256x113_u16.raw")
    RawFilenameHints(shape=(256, 256, 113), dtype='u16', spacing=None, byte_order=None)
    >>> parse_raw_filename("/data/ct_512x512x100_int16_be_0.5x0.5x1.25.raw.gz")
    RawFilenameHints(shape=(512, 512, 100), dtype='i16', spacing=(0.5, 0.5, 1.25), byte_order='big')
    >>> parse_raw_filename("notes.txt")
    RawFilenameHints(shape=None, dtype=None, spacing=None, byte_order=None)
    """
    try:
        base = Path(str(name)).name
    except (TypeError, ValueError):
        return RawFilenameHints()
    stem = base
    while Path(stem).suffix.lower() in _SUFFIXES:
        stem = stem[: -len(Path(stem).suffix)]
    shape = spacing = dtype = byte_order = None
    for match in _TRIPLE.finditer(stem):
        parts = match.groups()
        if any(len(p) > _MAX_DIGITS for p in parts):
            continue  # no real size or spacing has that many digits (and int() refuses over 4300 of them)
        if any("." in p for p in parts):
            if spacing is None:
                values = tuple(float(p) for p in parts)
                spacing = values if all(0 < v < math.inf for v in values) else None
        elif shape is None:
            values = tuple(int(p) for p in parts)
            shape = values if all(v > 0 for v in values) else None
    type_words = {}  # canonical type -> the first word that named it
    for token in re.split(r"[_\-.\s]+", stem.lower()):
        if token in _DTYPE_ALIASES and token not in _AMBIGUOUS_WORDS:
            type_words.setdefault(_DTYPE_ALIASES[token], token)
        elif byte_order is None and token in _BYTE_ORDERS:
            byte_order = _BYTE_ORDERS[token]
    if len(type_words) == 1:
        dtype = next(iter(type_words))
    conflict = tuple(type_words.values()) if len(type_words) > 1 else ()
    return RawFilenameHints(shape=shape, dtype=dtype, spacing=spacing, byte_order=byte_order, type_words=conflict,
                            _name=base)
