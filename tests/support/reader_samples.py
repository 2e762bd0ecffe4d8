"""Writers for the small test volumes the reader tests share (imported by the test modules, not collected).

The volume is deliberately asymmetric, ``x = 5, y = 3, z = 2`` with ``array[k, j, i] = 100 k + 10 j + i``, so a
swapped axis or a transposed copy changes both the shape and the values.
"""

from __future__ import annotations

import gzip
import importlib
import zlib
from pathlib import Path

import numpy as np
import pytest

SHAPE_XYZ = (5, 3, 2)
SPACING = (0.5, 0.25, 2.0)
ORIGIN = (10.0, -20.0, 30.0)

NRRD_TYPES = {"u1": "uchar", "i1": "signed char", "u2": "ushort", "i2": "short", "u4": "uint", "i4": "int",
              "f4": "float", "f8": "double"}  # fmt: skip
MET_TYPES = {"u1": "MET_UCHAR", "i1": "MET_CHAR", "u2": "MET_USHORT", "i2": "MET_SHORT", "u4": "MET_UINT",
             "i4": "MET_INT", "f4": "MET_FLOAT", "f8": "MET_DOUBLE"}  # fmt: skip


def asymmetric(dtype=np.float32) -> np.ndarray:
    """``array[k, j, i] = 100 k + 10 j + i`` with shape ``(2, 3, 5)``."""
    nx, ny, nz = SHAPE_XYZ
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    return (100 * k + 10 * j + i).astype(dtype)


def rotation_z(degrees: float) -> np.ndarray:
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def expected_index_to_object(direction=None) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = (np.eye(3) if direction is None else direction) @ np.diag(SPACING)
    m[:3, 3] = ORIGIN
    return m


def _code(array: np.ndarray) -> str:
    return array.dtype.str[1:]


def _bytes(array: np.ndarray, endian: str) -> bytes:
    return array.astype(array.dtype.newbyteorder("<" if endian == "little" else ">")).tobytes()


def write_raw(folder: Path, array: np.ndarray, name="vol.raw", endian="little", header=b"", compress=False) -> Path:
    data = header + _bytes(array, endian)
    path = Path(folder) / name
    path.write_bytes(gzip.compress(data) if compress else data)
    return path


def write_nhdr(folder: Path, array, encoding="raw", endian="little", direction=None, name="vol") -> Path:
    """Detached header + data file, with space directions (columns of ``direction @ diag(SPACING)``)."""
    folder = Path(folder)
    matrix = expected_index_to_object(direction)
    data = _bytes(array, endian)
    data_name = f"{name}.raw" + (".gz" if encoding == "gzip" else "")
    (folder / data_name).write_bytes(gzip.compress(data) if encoding == "gzip" else data)
    vectors = " ".join("(" + ",".join(repr(float(v)) for v in matrix[:3, a]) + ")" for a in range(3))
    origin = "(" + ",".join(repr(float(v)) for v in ORIGIN) + ")"
    nz, ny, nx = array.shape
    header = (
        f"NRRD0004\n# written by the VolRay tests\ntype: {NRRD_TYPES[_code(array)]}\ndimension: 3\n"
        f"sizes: {nx} {ny} {nz}\nendian: {endian}\nencoding: {encoding}\nspace: left-posterior-superior\n"
        f"space directions: {vectors}\nspace origin: {origin}\ndata file: {data_name}\n"
    )
    path = folder / f"{name}.nhdr"
    path.write_text(header)
    return path


def write_mhd(folder: Path, array, compressed=False, msb=False, direction=None, name="vol") -> Path:
    folder = Path(folder)
    data = _bytes(array, "big" if msb else "little")
    data_name = f"{name}.zraw" if compressed else f"{name}.raw"
    payload = zlib.compress(data) if compressed else data
    (folder / data_name).write_bytes(payload)
    d = np.eye(3) if direction is None else direction
    matrix = " ".join(repr(float(v)) for v in d.T.reshape(-1))  # ITK: direction of axis 0, then 1, then 2
    nz, ny, nx = array.shape
    lines = [
        "ObjectType = Image",
        "NDims = 3",
        f"BinaryData = True\nBinaryDataByteOrderMSB = {msb}",
        f"CompressedData = {compressed}",
    ]
    if compressed:
        lines.append(f"CompressedDataSize = {len(payload)}")
    lines += [
        f"TransformMatrix = {matrix}",
        "Offset = " + " ".join(repr(v) for v in ORIGIN),
        "ElementSpacing = " + " ".join(repr(v) for v in SPACING),
        f"DimSize = {nx} {ny} {nz}",
        f"ElementType = {MET_TYPES[_code(array)]}",
        f"ElementDataFile = {data_name}",
    ]
    path = folder / f"{name}.mhd"
    path.write_text("\n".join(lines) + "\n")
    return path


def openvdb_or_skip():
    """The OpenVDB module (plain or Blender's bundled copy), or skip the test when neither exists."""
    try:
        return importlib.import_module("openvdb")
    except ImportError:
        pass
    try:
        bpy = importlib.import_module("bpy")
    except ImportError:
        pytest.skip("neither the 'openvdb' module nor 'bpy' (which bundles it) is importable")
    bpy.utils.expose_bundled_modules()
    return importlib.import_module("openvdb")


def vdb_matrix(direction=None, lo=(0, 0, 0)) -> list[list[float]]:
    """OpenVDB's row-vector 4x4 so that grid voxel ``lo + (i, j, k)`` lands where the other formats put (i, j, k)."""
    linear = (np.eye(3) if direction is None else direction) @ np.diag(SPACING)
    translation = np.array(ORIGIN) - linear @ np.array(lo, dtype=np.float64)
    m = np.eye(4)
    m[:3, :3] = linear.T  # OpenVDB multiplies row vectors: world = [i j k 1] @ M
    m[3, :3] = translation
    return m.tolist()


def write_vdb(folder: Path, array, direction=None, lo=(3, -2, 7), name="vol.vdb", grid_name="density") -> Path:
    vdb = openvdb_or_skip()
    grid = {np.dtype("f4"): vdb.FloatGrid, np.dtype("f8"): vdb.DoubleGrid, np.dtype("i4"): vdb.Int32Grid}[array.dtype]()
    grid.name = grid_name
    grid.copyFromArray(np.ascontiguousarray(array.transpose(2, 1, 0)), ijk=lo)  # [i, j, k] for OpenVDB
    grid.transform = vdb.createLinearTransform(vdb_matrix(direction, lo))
    path = Path(folder) / name
    vdb.write(str(path), grid)
    return path


def world(volume, ijk) -> np.ndarray:
    return (volume.index_to_object @ np.array([*ijk, 1.0]))[:3]
