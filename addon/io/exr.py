"""OpenEXR 2 files in pure Python (numpy, zlib, struct): single part, scanline, ZIP or no compression.

VolRay writes its batch frames with this module instead of the ``OpenEXR`` package, which Blender does not ship,
and instead of Blender's image writer, which cannot write arbitrary channel names (``samples``) or header
attributes (``volray.*``); see docs/DECISIONS.md. Only what those frames need is written:

* one part, scanline, ``INCREASING_Y`` line order, data window = display window = the whole image;
* channels of type ``HALF`` (numpy ``float16``) or ``FLOAT`` (``float32``), sampling 1, sorted by name (EXR
  requires it: readers look channels up in that order);
* ``NO_COMPRESSION`` or ``ZIP_COMPRESSION`` (blocks of 16 scanlines, byte interleave, delta predictor, zlib);
* the required header attributes and any number of extra ``string`` attributes.

The bytes depend on the inputs only (no time, host or library version), so the same image gives the same file.
Layout reference: "The OpenEXR File Layout" (openexr.com/en/latest/OpenEXRFileLayout.html).

>>> import numpy as np
>>> data = encode_exr({"Y": np.zeros((2, 3), np.float32)}, compression="none")
>>> data[:4] == MAGIC and data[4:8] == bytes([2, 0, 0, 0])
True
"""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

__all__ = ["COMPRESSIONS", "MAGIC", "REQUIRED_ATTRIBUTES", "encode_exr", "write_exr"]

#: The file's first four bytes (20000630, little endian).
MAGIC = struct.pack("<i", 20000630)
_VERSION = 2
#: Version-field flag: attribute, type or channel names longer than 31 bytes (up to 255).
_LONG_NAMES = 0x400
_SHORT_NAME_BYTES, _LONG_NAME_BYTES = 31, 255
#: Pixel type codes by numpy type: HALF = 1, FLOAT = 2 (UINT = 0 is not written).
_PIXEL_TYPES = {np.dtype(np.float16): 1, np.dtype(np.float32): 2}
#: Compression name -> (the header's code, scanlines per block).
COMPRESSIONS = {"none": (0, 1), "zip": (3, 16)}
#: Attributes every EXR file has; extra attributes may not reuse these names.
REQUIRED_ATTRIBUTES = ("channels", "compression", "dataWindow", "displayWindow", "lineOrder", "pixelAspectRatio",
                       "screenWindowCenter", "screenWindowWidth")
#: zlib level: OpenEXR's own default for ZIP (4) is close to level 9's size at a third of its time.
ZIP_LEVEL = 4


def write_exr(path, channels: Mapping[str, np.ndarray], *, compression: str = "zip",
              attributes: Mapping[str, str] | None = None) -> Path:
    """Write an OpenEXR file (exactly at ``path``; wrap it in an atomic rename for complete-or-absent files).

    Parameters
    ----------
    path : str or Path
        The file to write (replaced if it exists).
    channels : mapping of str to ndarray
        Channel name -> array of shape (height, width), row 0 at the *top* (the file's order); ``float16``
        arrays become ``HALF`` channels, ``float32`` arrays ``FLOAT`` channels. All have the same shape.
    compression : {'zip', 'none'}
        ``ZIP_COMPRESSION`` (lossless, 16-line blocks) or ``NO_COMPRESSION``.
    attributes : mapping of str to str, optional
        Extra header attributes of type ``string``.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    data = encode_exr(channels, compression=compression, attributes=attributes)
    with open(path, "wb") as f:
        f.write(data)
    return path


def encode_exr(channels: Mapping[str, np.ndarray], *, compression: str = "zip",
               attributes: Mapping[str, str] | None = None) -> bytes:
    """The bytes of the OpenEXR file ``write_exr`` writes (same parameters, no file).

    >>> import numpy as np
    >>> data = encode_exr({"R": np.ones((1, 1), np.float16)}, attributes={"volray.mode": "mip"})
    >>> b"volray.mode\\0string\\0" in data and b"R\\0" in data
    True
    >>> encode_exr({"R": np.ones((1, 1))})
    Traceback (most recent call last):
    ...
    TypeError: EXR channel 'R' is float64; channels are HALF (numpy float16) or FLOAT (float32): ...
    """
    if compression not in COMPRESSIONS:
        raise ValueError(f"EXR compression must be one of {', '.join(COMPRESSIONS)}, got {compression!r}")
    code, lines_per_block = COMPRESSIONS[compression]
    names, arrays = _check_channels(channels)
    height, width = arrays[0].shape
    extra = _check_attributes(attributes or {})
    long_names = any(len(n.encode("utf-8")) > _SHORT_NAME_BYTES for n in (*names, *extra))

    header_attributes = {
        "channels": ("chlist", _channel_list(names, arrays)),
        "compression": ("compression", struct.pack("<B", code)),
        "dataWindow": ("box2i", struct.pack("<4i", 0, 0, width - 1, height - 1)),
        "displayWindow": ("box2i", struct.pack("<4i", 0, 0, width - 1, height - 1)),
        "lineOrder": ("lineOrder", struct.pack("<B", 0)),  # INCREASING_Y
        "pixelAspectRatio": ("float", struct.pack("<f", 1.0)),
        "screenWindowCenter": ("v2f", struct.pack("<2f", 0.0, 0.0)),
        "screenWindowWidth": ("float", struct.pack("<f", 1.0)),
    }
    header_attributes.update({name: ("string", value.encode("utf-8")) for name, value in extra.items()})
    header = bytearray(MAGIC + struct.pack("<i", _VERSION | (_LONG_NAMES if long_names else 0)))
    # OpenEXR keeps attributes in a map ordered by name's bytes; the same order keeps the bytes canonical.
    for name in sorted(header_attributes, key=lambda n: n.encode("utf-8")):
        type_name, value = header_attributes[name]
        header += name.encode("utf-8") + b"\0" + type_name.encode("ascii") + b"\0" + struct.pack("<i", len(value))
        header += value
    header += b"\0"

    # Scanline bytes: per line, each channel's row in channel order, little endian.
    rows = np.concatenate([np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<")).view(np.uint8).reshape(height, -1)
                           for a in arrays], axis=1)
    blocks = math.ceil(height / lines_per_block)
    chunks = []
    for block in range(blocks):
        y = block * lines_per_block
        raw = rows[y:y + lines_per_block].reshape(-1)
        data = _zip_block(raw) if code == COMPRESSIONS["zip"][0] else raw.tobytes()
        chunks.append(struct.pack("<ii", y, len(data)) + data)
    offsets, position = [], len(header) + 8 * blocks
    for chunk in chunks:
        offsets.append(position)
        position += len(chunk)
    return bytes(header) + struct.pack(f"<{blocks}Q", *offsets) + b"".join(chunks)


def _check_channels(channels: Mapping[str, np.ndarray]) -> tuple[list, list]:
    """Names in EXR order (sorted by bytes) and their arrays, checked: 2-D, one shape, HALF or FLOAT."""
    if not channels:
        raise ValueError("an EXR file needs at least one channel")
    names = sorted(channels, key=lambda n: str(n).encode("utf-8"))
    arrays, shape = [], None
    for name in names:
        _check_name(name, "channel")
        array = np.asarray(channels[name])
        if array.dtype not in _PIXEL_TYPES:
            raise TypeError(f"EXR channel {name!r} is {array.dtype}; channels are HALF (numpy float16) or FLOAT "
                            "(float32): convert it with .astype(np.float32)")
        if array.ndim != 2 or min(array.shape) < 1:
            raise ValueError(f"EXR channel {name!r} must be a 2-D array (height, width) of at least one pixel, "
                             f"got shape {array.shape}")
        if shape is not None and array.shape != shape:
            raise ValueError(f"EXR channels must all have one shape: {names[0]!r} is {shape}, "
                             f"{name!r} is {array.shape}")
        shape = array.shape
        arrays.append(array)
    return names, arrays


def _check_attributes(attributes: Mapping[str, str]) -> dict:
    extra = {}
    for name, value in attributes.items():
        _check_name(name, "attribute")
        if name in REQUIRED_ATTRIBUTES:
            raise ValueError(f"EXR attribute {name!r} is written by the EXR writer itself; pick another name")
        if not isinstance(value, str):
            raise TypeError(f"EXR attribute {name!r} must be a string (only string attributes are written), "
                            f"got {type(value).__name__}: convert it with str()")
        extra[name] = value
    return extra


def _check_name(name, what: str):
    if not isinstance(name, str) or not name or "\0" in name:
        raise ValueError(f"an EXR {what} name must be a non-empty string without NUL characters, got {name!r}")
    if len(name.encode("utf-8")) > _LONG_NAME_BYTES:
        raise ValueError(f"EXR {what} name {name[:40]!r}... is longer than {_LONG_NAME_BYTES} bytes")


def _channel_list(names: list, arrays: list) -> bytes:
    """The ``chlist`` value: per channel its name, pixel type, pLinear 0, 3 reserved bytes, x and y sampling 1."""
    out = bytearray()
    for name, array in zip(names, arrays, strict=True):
        out += name.encode("utf-8") + b"\0" + struct.pack("<iB3xii", _PIXEL_TYPES[array.dtype], 0, 1, 1)
    return bytes(out + b"\0")


def _predict(raw: np.ndarray) -> np.ndarray:
    """ZIP's preprocessing: even-indexed bytes then odd-indexed ones, then each byte as a delta + 128 (mod 256).

    Neighbouring bytes of a float's high halves are similar, so the deltas are small and zlib packs them well.

    >>> _predict(np.array([10, 20, 11, 21], np.uint8)).tolist()
    [10, 129, 137, 129]
    """
    reordered = np.concatenate((raw[0::2], raw[1::2]))
    out = np.empty_like(reordered)
    out[:1] = reordered[:1]
    # uint8 arithmetic wraps modulo 256, which is the predictor's definition.
    np.add(reordered[1:] - reordered[:-1], np.uint8(128), out=out[1:])
    return out


def _zip_block(raw: np.ndarray) -> bytes:
    """One ZIP block; stored raw when compression would not make it smaller (what readers expect then)."""
    packed = zlib.compress(_predict(raw).tobytes(), ZIP_LEVEL)
    return packed if len(packed) < raw.size else raw.tobytes()
