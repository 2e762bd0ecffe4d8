"""Shared low-level reading of a block of voxels from a file (raw, gzip, zlib, bzip2).

Every reader ends here, so the size check, the error wording and the memory behaviour are the same for a
``.raw``, a NRRD data file and a MetaImage data file:

* uncompressed, native byte order: a read-only ``np.memmap`` (no copy at all);
* uncompressed, foreign byte order (or ``mmap=False``): one ``readinto`` into a preallocated array and an
  in-place byte swap, so the peak is one copy of the data;
* compressed: the decompressor writes straight into a preallocated array through a small bounded buffer, never
  into a full-size intermediate ``bytes``.
"""

from __future__ import annotations

import bz2
import gzip
import os
import zlib
from pathlib import Path

import numpy as np

from ..core.choices import DTYPES
from .errors import VolumeReadError

__all__ = [
    "CANONICAL_DTYPES",
    "COMPRESSIONS",
    "block_description",
    "numpy_dtype",
    "offset_after_lines",
    "open_for_reading",
    "read_block",
]

# VolRay's canonical voxel types and their numpy codes; readers map their format's names onto these keys.
CANONICAL_DTYPES = {dtype.id: dtype.numpy for dtype in DTYPES}
COMPRESSIONS = (None, "gzip", "zlib", "bz2")

# Decompressed bytes per step: large enough to amortise Python overhead, small enough to be noise in peak memory
# (GzipFile.readinto allocates a temporary of the slice's size; 8 MiB slices showed as +16 MiB of heap).
_CHUNK = 1024 * 1024


def numpy_dtype(code: str, byte_order: str = "little") -> np.dtype:
    """The numpy dtype of a canonical voxel type in a given byte order.

    Parameters
    ----------
    code : str
        One of ``CANONICAL_DTYPES`` (``'u8'``, ``'i16'``, ``'f32'``, ...).
    byte_order : {'little', 'big'}
        Byte order of the data in the file (ignored for one-byte types).

    >>> numpy_dtype("u16", "big").str, numpy_dtype("u8", "big").str
    ('>u2', '|u1')
    """
    if code not in CANONICAL_DTYPES:
        raise VolumeReadError(f"unsupported voxel type {code!r}; supported: {', '.join(CANONICAL_DTYPES)}")
    if byte_order not in ("little", "big"):
        raise VolumeReadError(f"byte order must be 'little' or 'big', got {byte_order!r}")
    return np.dtype(CANONICAL_DTYPES[code]).newbyteorder("<" if byte_order == "little" else ">")


def block_description(shape_xyz, itemsize: int) -> str:
    """``'nx*ny*nz*itemsize = total'``, the arithmetic every size message shows.

    >>> block_description((256, 256, 128), 2)
    '256*256*128*2 = 16777216'
    """
    total = int(np.prod(shape_xyz, dtype=np.int64)) * int(itemsize)
    return "*".join(str(int(n)) for n in shape_xyz) + f"*{int(itemsize)} = {total}"


def open_for_reading(path: Path, what: str = "file"):
    """Open ``path`` for binary reading, turning OS errors into a ``VolumeReadError`` that says what to do.

    >>> open_for_reading(Path("/nonexistent/volray.raw"))
    Traceback (most recent call last):
    ...
    volray.addon.io.errors.VolumeReadError: /nonexistent/volray.raw: file not found; check the path ...
    """
    path = Path(path)
    try:
        return open(path, "rb")
    except FileNotFoundError:
        raise VolumeReadError(f"{path}: {what} not found; check the path (and, for a header, its data file "
                              "name)") from None
    except IsADirectoryError:
        raise VolumeReadError(f"{path}: is a folder, not a {what}; choose the volume file itself") from None
    except PermissionError:
        raise VolumeReadError(f"{path}: permission denied reading the {what}; check the file's permissions") from None
    except OSError as err:
        raise VolumeReadError(f"{path}: cannot read the {what} ({err.strerror or err}); check the path and "
                              "disk") from err


def offset_after_lines(path: Path, start: int, lines: int) -> int:
    """Byte offset just after ``lines`` newline-terminated lines that begin at byte ``start``.

    NRRD's ``line skip`` counts lines of an ASCII preamble in the data file (for example a PGM or VTK header).

    >>> import tempfile, os
    >>> fd, name = tempfile.mkstemp(); _ = os.write(fd, b"P5\\n2 2\\n255\\n\\x01\\x02\\x03\\x04"); os.close(fd)
    >>> offset_after_lines(Path(name), 0, 3)
    11
    >>> os.remove(name)
    """
    if lines <= 0:
        return start
    with open_for_reading(path, "data file") as f:
        f.seek(start)
        for n in range(lines):
            if not f.readline().endswith(b"\n"):
                raise VolumeReadError(f"{path}: 'line skip: {lines}' but the file ends after {n} lines")
        return f.tell()


def _size_hint(voxels: int, header: int, actual: int, itemsize: int) -> str:
    """Say which setting most likely explains a size mismatch."""
    hints = []
    data = actual - header
    if data > 0:
        fits = [size for size in (1, 2, 4, 8) if size != itemsize and voxels * size == data]
        if fits:
            hints.append(f"a {fits[0]}-byte voxel type would fit exactly")
    if actual > header + voxels * itemsize:
        extra = actual - voxels * itemsize
        hints.append(f"if the extra bytes are a header, set the header size to {extra}")
    hints.append("otherwise check the dimensions, the voxel type and the header size")
    return "; ".join(hints)


def _allocate(path, shape_zyx, dtype, description) -> np.ndarray:
    """The destination array; a size this machine cannot hold is the header's problem, said so."""
    try:
        return np.empty(shape_zyx, dtype=dtype)
    except (MemoryError, ValueError) as exc:
        raise VolumeReadError(f"{path}: cannot allocate {description} bytes for the volume ({exc}); "
                              "check the header's sizes, or downsample the data first") from None


def read_block(
    path,
    dtype: np.dtype,
    shape_zyx,
    *,
    offset: int = 0,
    compression: str | None = None,
    skip_decompressed: int = 0,
    mmap: bool = True,
    data_at_end: bool = False,
) -> np.ndarray:
    """Read ``prod(shape)`` voxels of ``dtype`` from ``path`` into an array of shape ``shape_zyx``.

    Parameters
    ----------
    path : path-like
        The data file.
    dtype : numpy dtype
        With the file's byte order; the result is always native-endian.
    shape_zyx : tuple of int
        ``(nz, ny, nx)``.
    offset : int
        Bytes of the file to skip before the data (uncompressed) or before the compressed stream.
    compression : {None, 'gzip', 'zlib', 'bz2'}
        ``'zlib'`` also accepts a gzip header (both are deflate); ``'gzip'`` accepts multi-member files.
    skip_decompressed : int
        Bytes to discard at the start of the decompressed stream (a header that was compressed with the data).
    mmap : bool
        Memory-map uncompressed native-endian data read-only instead of reading it.
    data_at_end : bool
        The data are the last bytes of the file and ``offset`` is ignored (NRRD ``byte skip: -1``,
        MetaImage ``HeaderSize = -1``); uncompressed only.

    Returns
    -------
    ndarray
        Native byte order, C order; a read-only memmap or a writable array.

    >>> import tempfile, os
    >>> fd, name = tempfile.mkstemp(); _ = os.write(fd, b"HDR" + np.arange(6, dtype=">u2").tobytes()); os.close(fd)
    >>> read_block(name, np.dtype(">u2"), (1, 2, 3), offset=3)
    array([[[0, 1, 2],
            [3, 4, 5]]], dtype=uint16)
    >>> read_block(name, np.dtype(">u2"), (1, 2, 2), offset=3)
    Traceback (most recent call last):
    ...
    volray.addon.io.errors.VolumeReadError: ...: expected 2*2*1*2 = 8 bytes after a 3-byte header, file has 15 ...
    >>> os.remove(name)
    """
    path = Path(path)
    dtype = np.dtype(dtype)
    shape_zyx = tuple(int(n) for n in shape_zyx)
    if compression not in COMPRESSIONS:
        raise VolumeReadError(f"{path}: unsupported compression {compression!r}; supported: gzip, zlib, bz2")
    if len(shape_zyx) != 3 or min(shape_zyx) < 1:
        raise VolumeReadError(f"{path}: every dimension must be >= 1, got (x, y, z) = {shape_zyx[::-1]}")
    voxels = int(np.prod(shape_zyx, dtype=np.int64))
    nbytes = voxels * dtype.itemsize
    description = block_description(shape_zyx[::-1], dtype.itemsize)
    with open_for_reading(path) as f:
        actual = os.fstat(f.fileno()).st_size
        if compression is None:
            if data_at_end:
                offset = actual - nbytes
                if offset < 0:
                    raise VolumeReadError(
                        f"{path}: expected {description} bytes at the end of the file, file has {actual} bytes; "
                        "check the dimensions and the voxel type"
                    )
            if offset < 0:
                raise VolumeReadError(f"{path}: header size must be >= 0, got {offset}")
            if actual != offset + nbytes:
                raise VolumeReadError(
                    f"{path}: expected {description} bytes after a {offset}-byte header, file has {actual} bytes; "
                    + _size_hint(voxels, offset, actual, dtype.itemsize)
                )
            if mmap and (dtype.isnative or dtype.itemsize == 1):
                # The memmap keeps its own file handle; closing ``f`` afterwards is fine.
                return np.memmap(path, dtype=dtype.newbyteorder("="), mode="r", offset=offset, shape=shape_zyx)
            f.seek(offset)
            array = _allocate(path, shape_zyx, dtype, description)
            got = _fill(f.readinto, array)
            if got != nbytes:  # the file shrank between the size check and the read
                raise VolumeReadError(f"{path}: file has {offset + got} bytes, expected {offset + nbytes}; re-read it")
        else:
            if data_at_end:
                raise VolumeReadError(f"{path}: data at the end of the file (-1 skip) is not possible with compression")
            f.seek(offset)
            array = _allocate(path, shape_zyx, dtype, description)
            _read_compressed(path, f, compression, array, skip_decompressed, description)
    if not dtype.isnative and dtype.itemsize > 1:
        array.byteswap(inplace=True)  # in place: no second copy of the volume
        array = array.view(dtype.newbyteorder("="))
    return array


def _fill(readinto, array: np.ndarray) -> int:
    """Call ``readinto`` until ``array``'s bytes are full or the stream ends; return the byte count read."""
    view = memoryview(array.reshape(-1).view(np.uint8))
    position = 0
    while position < len(view):
        # Bounded slices: one huge read() is split by the OS anyway, and decompressors allocate per call.
        count = readinto(view[position : position + _CHUNK])
        if not count:
            break
        position += count
    return position


def _discard(readinto, count: int) -> int:
    """Read and drop up to ``count`` bytes (``-1``: to the end); return how many there were."""
    scratch = memoryview(bytearray(min(_CHUNK, count) if count >= 0 else _CHUNK))
    dropped = 0
    while count < 0 or dropped < count:
        want = len(scratch) if count < 0 else min(len(scratch), count - dropped)
        got = readinto(scratch[:want])
        if not got:
            break
        dropped += got
    return dropped


class _ZlibReader:
    """A minimal file-like ``readinto`` over a zlib or gzip-wrapped deflate stream, with bounded buffers."""

    def __init__(self, raw):
        self._raw = raw
        self._decompressor = zlib.decompressobj(zlib.MAX_WBITS | 32)  # 32: accept zlib or gzip headers
        self._pending = b""

    def readinto(self, view) -> int:
        while True:
            if self._decompressor.eof:
                return 0
            if not self._pending:
                self._pending = self._raw.read(_CHUNK)
                if not self._pending:
                    raise EOFError("compressed stream ended before its end marker")
            data = self._decompressor.decompress(self._pending, len(view))
            self._pending = self._decompressor.unconsumed_tail
            if data:
                view[: len(data)] = data
                return len(data)


def _read_compressed(path: Path, f, compression: str, array: np.ndarray, skip: int, description: str) -> None:
    if compression == "gzip":
        stream = gzip.GzipFile(fileobj=f, mode="rb")
    elif compression == "bz2":
        stream = bz2.BZ2File(f, mode="rb")
    else:
        stream = _ZlibReader(f)
    try:
        skipped = _discard(stream.readinto, skip)
        got = _fill(stream.readinto, array) if skipped == skip else 0
        extra = _discard(stream.readinto, -1) if got == array.nbytes else 0
    except (OSError, EOFError, zlib.error, ValueError) as err:
        raise VolumeReadError(
            f"{path}: the {compression} data is corrupt or truncated ({err}); re-export or re-download the file"
        ) from None
    total = skipped + got + extra
    if skipped != skip or got != array.nbytes or extra:
        raise VolumeReadError(
            f"{path}: expected {description} bytes after a {skip}-byte header, decompressed data has {total} bytes; "
            "check the dimensions, the voxel type and the header size"
        )


def decode_header_line(raw_line: bytes) -> str:
    """A header line as text: UTF-8 (how tools write non-ASCII file names, 'crâne 1.raw'), else latin-1, which maps
    every byte to a character, so odd bytes in a comment never stop the parse.

    >>> decode_header_line("data file: crâne 1.raw".encode()), decode_header_line(b"# \\xff")
    ('data file: crâne 1.raw', '# ÿ')
    """
    try:
        return raw_line.decode("utf-8")
    except UnicodeDecodeError:
        return raw_line.decode("latin-1")
