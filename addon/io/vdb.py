"""OpenVDB volumes through the OpenVDB Python module that Blender bundles.

Only the active voxels' bounding box is made dense, so a sparse smoke grid costs its box, not its index range: the
union of the active boxes of the file's readable grids that share the grid's index-to-world transform
(:func:`shared_box`), so that a simulation's grids (density, temperature ...) come out on one voxel grid and can
be channels of one object. Values outside a grid's active voxels are its *background* (``metadata['background']``).
Boxes past index +-2^30 are copied layer by layer (OpenVDB's threaded copy overflows there); boxes within 8192 of
OpenVDB's int32 index limits are refused.

Grid choice: ``grid=None`` takes the grid named ``density``; otherwise the first float or double grid in the
order ``openvdb.readAllGridMetadata`` lists them (alphabetical by name in OpenVDB 13); otherwise the first other
supported grid. Supported value types: float, double
(kept at their precision), int32, int64 (kept), bool (as uint8), and vec3s / vec3d / vec3i (as the vector's
length, float32 or float64). Point data grids and non-linear (frustum) transforms are refused.

Level sets: read, not refused. The array holds the signed distance (world units, negative inside, the narrow
band's background ``+-background`` elsewhere) and ``metadata['level_set']`` is ``True`` with
``metadata['iso_value'] = 0.0``, so the renderer draws the zero crossing as an isosurface; integrating a signed
distance as a density would be meaningless, so a renderer without isosurface mode should say so.

Memory: the dense array must fit ``memory_budget_bytes``. If it does not, ``downsample=False`` refuses with the
sizes; ``downsample=True`` averages ``f x f x f`` blocks with the smallest integer ``f`` that fits, reports
``f`` in ``metadata['downsample']`` and scales ``index_to_object`` so the volume keeps its place and size.
Extraction goes through slabs along x, so the peak is the output array plus one slab, never a second full copy
(OpenVDB's ``copyToArray`` fills ``[i, j, k]`` arrays; each slab is turned to ``[k, j, i]`` as it is copied).
"""

from __future__ import annotations

import math
import os
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .binary import open_for_reading
from .errors import VolumeReadError
from .loaded import LoadedVolume

__all__ = [
    "DEFAULT_MEMORY_BUDGET",
    "GridInfo",
    "check_vdb_structure",
    "choose_grid",
    "import_openvdb",
    "list_grids",
    "read_vdb",
]

DEFAULT_MEMORY_BUDGET = 2 * 1024**3

# value type -> (numpy dtype copyToArray needs, components, dtype of the result)
_VALUE_TYPES = {
    "float": (np.float32, 1, np.float32),
    "double": (np.float64, 1, np.float64),
    "int32": (np.int32, 1, np.int32),
    "int64": (np.int64, 1, np.int64),
    "bool": (np.bool_, 1, np.uint8),
    "vec3s": (np.float32, 3, np.float32),
    "vec3d": (np.float64, 3, np.float64),
    "vec3i": (np.int32, 3, np.float32),
}
_FLOAT_TYPES = ("float", "double")
# Bytes of one extraction slab: small against the volume and cache-friendly for the transposing copy, yet large
# enough that per-call overhead does not matter (measured on 256^3 float: 4 MiB slabs 2x faster than 64 MiB).
_SLAB_BYTES = 4 * 1024 * 1024
# Index boxes copyToArray copies safely. OpenVDB splits a box that is more than one voxel thick on every axis for
# its threads at the int32 midpoint (min + max) / 2, which overflows (and segfaults) once a coordinate reaches
# 2^30 or falls below -2^30 (measured on OpenVDB 13: a 3^3 box at x = 2^30 crashes, one at 2^30 - 1 does not). A
# box one voxel thick is never split, so such grids are copied layer by layer (serially) instead; that stays safe
# until the node loops' own "node end + 1" overflows next to the int32 limits, so boxes within _SERIAL_LIMIT of
# them are refused.
_THREADED_MIN, _THREADED_MAX = -(2**30), 2**30 - 1
_SERIAL_LIMIT = 2**31 - 2 * 4096


def import_openvdb():
    """The ``openvdb`` module: a plain import, else Blender's bundled copy through ``bpy``.

    ``bpy`` is touched only here, lazily, so this module imports without Blender.

    Raises
    ------
    VolumeReadError
        When neither is available.

    >>> try:
    ...     hasattr(import_openvdb(), "FloatGrid")
    ... except VolumeReadError:
    ...     True
    True
    """
    try:
        import openvdb

        return openvdb
    except ImportError:
        pass
    try:
        import bpy
    except ImportError:
        raise VolumeReadError(
            "reading .vdb files needs OpenVDB's Python module: run inside Blender (it bundles one) or install "
            "the 'openvdb' Python package"
        ) from None
    expose = getattr(bpy.utils, "expose_bundled_modules", None)
    if expose is not None:
        expose()
    try:
        import openvdb
    except ImportError:
        raise VolumeReadError(
            "this Blender does not expose its bundled OpenVDB Python module; install the 'openvdb' package"
        ) from None
    return openvdb


@dataclass(frozen=True)
class GridInfo:
    """What a VDB file says about one grid, without reading its voxels.

    Attributes
    ----------
    name : str
    value_type : str
        OpenVDB's name: ``'float'``, ``'double'``, ``'int32'``, ``'vec3s'`` ...
    grid_class : str
        ``'fog volume'``, ``'level set'``, ``'staggered'`` or ``'unknown'``.
    active_voxel_count : int
    bbox_min, bbox_max : (int, int, int) or None
        Inclusive index-space bounds of the active voxels; ``None`` for an empty grid.
    voxel_size : (float, float, float)
    supported : bool
        Whether :func:`read_vdb` can read it.
    """

    name: str
    value_type: str
    grid_class: str
    active_voxel_count: int
    bbox_min: tuple | None
    bbox_max: tuple | None
    voxel_size: tuple
    supported: bool
    index_to_world: tuple | None = None  # 4x4 rows of a linear transform's index-to-world matrix, else None

    @property
    def dense_shape_xyz(self) -> tuple | None:
        """Voxel counts ``(x, y, z)`` of the active bounding box."""
        if self.bbox_min is None:
            return None
        return tuple(int(b - a + 1) for a, b in zip(self.bbox_min, self.bbox_max, strict=True))

    @property
    def is_level_set(self) -> bool:
        return self.grid_class == "level set"


def _value_type(grid) -> str:
    name = getattr(grid, "valueTypeName", None)
    if isinstance(name, str):
        return name
    # Older bindings lack valueTypeName: FloatGrid -> float, Vec3SGrid -> vec3s.
    return type(grid).__name__.removesuffix("Grid").lower()


def _bounds(grid):
    meta = grid.metadata
    lo, hi = meta.get("file_bbox_min"), meta.get("file_bbox_max")
    if lo is None or hi is None:
        # Files written without stats metadata: a metadata-only grid has no tree, so this is an empty box and
        # the bounds stay unknown until the grid is read.
        lo, hi = grid.evalActiveVoxelBoundingBox()
    lo, hi = tuple(int(v) for v in lo), tuple(int(v) for v in hi)
    if any(a > b for a, b in zip(lo, hi, strict=True)):
        return None, None  # OpenVDB's empty box is (max, max, max)-(min, min, min)
    return lo, hi


_VDB_MAGIC = 0x56444220
# Longest grid name, type name or metadata value the structure check believes; real ones are tiny.
_MAX_FIELD_BYTES = 64 * 1024 * 1024


def check_vdb_structure(path) -> int:
    """Check that a ``.vdb`` file's header and grid table fit inside the file; return the grid count.

    OpenVDB trusts the lengths it reads: on a truncated file it has been seen to allocate gigabytes for a
    "string" and run for half a minute before failing. Walking the header and the grid descriptors here (a few
    hundred bytes of reading) turns every truncation into an immediate, clear error. Files older than format
    212 (no grid offsets) are left to OpenVDB.

    Raises
    ------
    VolumeReadError
        Not a VDB file, or a length or offset points past the end of the file.

    >>> import tempfile, os
    >>> header = struct.pack("<qIIIc36si", _VDB_MAGIC, 225, 13, 0, b"\\1", b"0" * 36, 1 << 30)
    >>> fd, name = tempfile.mkstemp(suffix=".vdb"); _ = os.write(fd, header); os.close(fd)
    >>> check_vdb_structure(name)
    Traceback (most recent call last):
    ...
    volray.addon.io.errors.VolumeReadError: ...: the VDB file is truncated or corrupt (metadata count ...
    >>> os.remove(name)
    """
    path = Path(path)
    with open_for_reading(path, "VDB file") as f:
        size = os.fstat(f.fileno()).st_size

        def fail(what: str) -> VolumeReadError:
            return VolumeReadError(
                f"{path}: the VDB file is truncated or corrupt ({what}, file has {size} bytes); "
                "re-export or re-download it"
            )

        def take(count: int, what: str) -> bytes:
            data = f.read(count)
            if len(data) != count:
                raise fail(f"{what} runs past the end")
            return data

        def number(fmt: str, what: str) -> int:
            return struct.unpack("<" + fmt, take(struct.calcsize(fmt), what))[0]

        def string(what: str) -> bytes:
            length = number("I", what)
            if length > min(_MAX_FIELD_BYTES, size - f.tell()):
                raise fail(f"{what} claims {length} bytes")
            return take(length, what)

        if size < 8 or number("q", "magic") != _VDB_MAGIC:
            raise VolumeReadError(f"{path}: not a VDB file (no OpenVDB magic number); choose a .vdb file")
        version = number("I", "format version")
        if version < 212:
            return -1  # old layout without a grid table: OpenVDB's own checks are all there is
        take(8, "library version")
        has_offsets = take(1, "grid offset flag") != b"\0"
        if version < 222:
            take(1, "compression flag")
        take(36 if version >= 218 else 16, "file UUID")
        count = number("i", "metadata count")
        if not 0 <= count <= size:
            raise fail(f"metadata count {count}")
        for _ in range(count):
            string("metadata name")
            string("metadata type")
            string("metadata value")
        if not has_offsets:
            return -1
        grids = number("i", "grid count")
        if not 0 <= grids <= size:
            raise fail(f"grid count {grids}")
        for index in range(grids):
            string(f"grid {index} name")
            string(f"grid {index} type")
            if version >= 216:
                string(f"grid {index} instance parent")
            grid_pos, block_pos, end_pos = (number("q", f"grid {index} offsets") for _ in range(3))
            if not f.tell() <= grid_pos <= block_pos <= end_pos <= size:
                raise fail(f"grid {index} data ends at byte {end_pos}")
            # The grid's own header (metadata, transform name) sits between grid_pos and block_pos; garbage
            # counts there made OpenVDB loop for minutes, so bound them too.
            f.seek(grid_pos)
            if version >= 222:
                take(4, f"grid {index} compression flags")
            entries = number("i", f"grid {index} metadata count")
            if not 0 <= entries <= block_pos - f.tell():
                raise fail(f"grid {index} metadata count {entries}")
            for _ in range(entries):
                for part in ("name", "type", "value"):
                    string(f"grid {index} metadata {part}")
            if version >= 219 and not string(f"grid {index} transform type").isascii():
                raise fail(f"grid {index} transform type is not text")
            if f.tell() > block_pos:
                raise fail(f"grid {index} header overruns its data")
            f.seek(end_pos)
        return grids


def _corrupt(path: Path, err: Exception) -> VolumeReadError:
    return VolumeReadError(
        f"{path}: not a readable VDB file, or it is truncated or corrupt ({type(err).__name__}: {err}); "
        "re-export or re-download it"
    )


def list_grids(path) -> list[GridInfo]:
    """The grids in a ``.vdb`` file, read from its metadata only (fast, no voxels).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    list of GridInfo
        In the order OpenVDB lists them.

    >>> import tempfile, os
    >>> vdb = import_openvdb()
    >>> grid = vdb.FloatGrid(); grid.name = "density"; grid.copyFromArray(np.ones((4, 3, 2), np.float32))
    >>> fd, name = tempfile.mkstemp(suffix=".vdb"); os.close(fd); vdb.write(name, grid)
    >>> info = list_grids(name)[0]
    >>> info.name, info.value_type, info.active_voxel_count, info.bbox_min, info.bbox_max, info.dense_shape_xyz
    ('density', 'float', 24, (0, 0, 0), (3, 2, 1), (4, 3, 2))
    >>> os.remove(name)
    """
    path = Path(path)
    check_vdb_structure(path)  # clear messages for missing, foreign and truncated files, before OpenVDB sees them
    openvdb = import_openvdb()
    try:
        grids = openvdb.readAllGridMetadata(str(path))
    except Exception as err:  # the bindings raise OSError, KeyError, RuntimeError ... for bad files
        raise _corrupt(path, err) from err
    infos = []
    for grid in grids:
        value_type = _value_type(grid)
        lo, hi = _bounds(grid)
        count = grid.metadata.get("file_voxel_count")
        if count is None:
            count = grid.activeVoxelCount()
        try:
            matrix = tuple(map(tuple, _affine(grid.transform).tolist())) if grid.transform.isLinear else None
        except VolumeReadError:
            matrix = None
        infos.append(
            GridInfo(
                name=grid.name,
                value_type=value_type,
                grid_class=str(grid.gridClass),
                active_voxel_count=int(count),
                bbox_min=lo,
                bbox_max=hi,
                voxel_size=tuple(float(v) for v in grid.transform.voxelSize()),
                supported=value_type in _VALUE_TYPES,
                index_to_world=matrix,
            )
        )
    return infos


def choose_grid(path, infos: list[GridInfo], name: str | None = None) -> GridInfo:
    """The grid :func:`read_vdb` reads for ``name`` (``None``: ``density``, else the first float grid).

    Raises
    ------
    VolumeReadError
        No grids, no grid of that name (the message lists them), or an unsupported value type.
    """
    return _choose(Path(path), infos, name)


def _choose(path: Path, infos: list[GridInfo], name: str | None) -> GridInfo:
    listing = ", ".join(f"{i.name!r} ({i.value_type})" for i in infos)
    if not infos:
        raise VolumeReadError(f"{path}: the file holds no grids (or is truncated); re-export it")
    if name is not None:
        for info in infos:
            if info.name == name:
                if not info.supported:
                    raise VolumeReadError(
                        f"{path}: grid {name!r} has value type {info.value_type!r}, which VolRay cannot read; "
                        f"supported are {', '.join(_VALUE_TYPES)}"
                    )
                return info
        raise VolumeReadError(f"{path}: no grid named {name!r}; the file has {listing}")
    for test in (
        lambda i: i.name == "density" and i.supported,
        lambda i: i.value_type in _FLOAT_TYPES,
        lambda i: i.supported,
    ):
        for info in infos:
            if test(info):
                return info
    raise VolumeReadError(f"{path}: no grid VolRay can read; the file has {listing}")


def _affine(transform) -> np.ndarray:
    """4x4 index-to-world matrix of a linear OpenVDB transform, sampled at the unit points and checked."""
    origin = np.array(transform.indexToWorld((0.0, 0.0, 0.0)), dtype=np.float64)
    matrix = np.eye(4)
    for axis in range(3):
        unit = [0.0, 0.0, 0.0]
        unit[axis] = 1.0
        matrix[:3, axis] = np.array(transform.indexToWorld(tuple(unit))) - origin
    matrix[:3, 3] = origin
    probe = (3.0, -7.0, 11.0)
    if not np.allclose(matrix @ (*probe, 1.0), (*transform.indexToWorld(probe), 1.0), rtol=1e-9, atol=1e-9):
        raise VolumeReadError("the grid's transform is not affine; resample it to a linear transform first")
    return matrix


def _gib(nbytes: float) -> str:
    return f"{nbytes / 1024**3:.2f} GiB" if nbytes >= 1024**3 else f"{nbytes / 1024**2:.1f} MiB"


def _grid_box(path: Path, info: GridInfo):
    """``(lo, hi)`` of a grid's active voxels (the file's stats, else the grid read), ``None`` when empty."""
    if info.bbox_min is not None:
        return info.bbox_min, info.bbox_max
    if not info.active_voxel_count:
        return None
    try:
        grid = import_openvdb().read(str(path), info.name)
    except Exception as err:
        raise _corrupt(path, err) from err
    if grid.activeVoxelCount() == 0:
        return None
    return tuple(tuple(int(v) for v in corner) for corner in grid.evalActiveVoxelBoundingBox())


def grid_reading(path, grid: str | None = None) -> tuple:
    """``(info, read options, implied settings)`` of the grid :func:`read_vdb` reads for ``grid``: a level set
    (signed distances, negative inside) is read negated (``negate``: inside positive) and drawn as its zero
    isosurface (``mode='iso'``, ``isovalue=0``), by the import and the batch command alike."""
    info = choose_grid(path, list_grids(path), grid or None)
    if not info.is_level_set:
        return info, {}, {}
    return info, {"negate": True}, {"mode": "iso", "isovalue": 0.0}


def _shares_box(info: GridInfo) -> bool:
    """Whether a grid's active box joins its siblings' (``shared_box``): scalar fields of a simulation (density,
    heat, flame, temperature), not its vector fields (velocity, often active over the whole domain) nor level
    sets (a narrow band around other geometry), which would make every scalar grid's dense box, memory and
    downsample factor larger for nothing."""
    return info.supported and "vec" not in info.value_type and info.grid_class != "level set"


def shared_box(path, infos: list[GridInfo], info: GridInfo, own_box):
    """The dense box :func:`read_vdb` reads ``info`` over: the union of ``own_box`` and the active boxes of the
    file's other scalar grids (``_shares_box``) whose index-to-world transform is the same
    (``core.channels.same_placement``), so that the scalar grids of a simulation are read onto one voxel grid and
    can be channels of one object."""
    from ..core.channels import same_placement

    lo, hi = (list(c) for c in own_box)
    if info.index_to_world is None or not _shares_box(info):
        return tuple(lo), tuple(hi)
    for other in infos:
        if other.name == info.name or not _shares_box(other) or other.index_to_world is None:
            continue
        if not same_placement(np.array(other.index_to_world), np.array(info.index_to_world)):
            continue
        box = _grid_box(Path(path), other)
        if box is None:
            continue
        lo = [min(a, b) for a, b in zip(lo, box[0], strict=True)]
        hi = [max(a, b) for a, b in zip(hi, box[1], strict=True)]
    return tuple(lo), tuple(hi)


def read_vdb(
    path,
    grid: str | None = None,
    memory_budget_bytes: int = DEFAULT_MEMORY_BUDGET,
    downsample: bool = False,
) -> LoadedVolume:
    """Read one grid of a ``.vdb`` file as a dense volume over its active bounding box.

    Parameters
    ----------
    path : path-like
    grid : str, optional
        Grid name; default ``'density'``, else the first float grid (see the module notes).
    memory_budget_bytes : int
        Largest dense array allowed.
    downsample : bool
        When the box exceeds the budget, average ``f^3`` blocks (reported as ``metadata['downsample']``)
        instead of refusing.

    Returns
    -------
    LoadedVolume
        ``array[k, j, i]`` over the active box; ``index_to_object`` = grid transform (voxel size, rotation,
        translation) @ the box offset. ``metadata``: ``grid``, ``grid_class``, ``background``, ``level_set``,
        ``iso_value``, ``vector_magnitude``, ``downsample``, ``bbox_min``, ``bbox_max``.

    Raises
    ------
    VolumeReadError
        Missing, truncated or corrupt file; unknown grid name (the message lists the grids); empty grid;
        unsupported type or transform; over the memory budget without ``downsample``.

    >>> import tempfile, os
    >>> vdb = import_openvdb()
    >>> values = np.arange(24, dtype=np.float32).reshape(2, 3, 4) + 1  # [k, j, i]
    >>> g = vdb.FloatGrid(); g.name = "density"; g.copyFromArray(values.transpose(2, 1, 0).copy(), ijk=(5, 0, 0))
    >>> g.transform = vdb.createLinearTransform(0.5)
    >>> fd, name = tempfile.mkstemp(suffix=".vdb"); os.close(fd); vdb.write(name, g)
    >>> vol = read_vdb(name)
    >>> vol.array.shape, float(vol.array[1, 2, 3]), vol.index_to_object @ [0, 0, 0, 1]
    ((2, 3, 4), 24.0, array([2.5, 0. , 0. , 1. ]))
    >>> read_vdb(name, grid="temperature")
    Traceback (most recent call last):
    ...
    volray.addon.io.errors.VolumeReadError: ...: no grid named 'temperature'; the file has 'density' (float)
    >>> os.remove(name)
    """
    path = Path(path)
    infos = list_grids(path)
    info = _choose(path, infos, grid)
    openvdb = import_openvdb()
    try:
        vdb_grid = openvdb.read(str(path), info.name)
    except Exception as err:
        raise _corrupt(path, err) from err
    if vdb_grid.activeVoxelCount() == 0:
        raise VolumeReadError(f"{path}: grid {info.name!r} is empty (no active voxels); choose another grid")
    own_lo, own_hi = (tuple(int(v) for v in corner) for corner in vdb_grid.evalActiveVoxelBoundingBox())
    lo, hi = shared_box(path, infos, info, (own_lo, own_hi))
    transform = vdb_grid.transform
    if not transform.isLinear:
        raise VolumeReadError(
            f"{path}: grid {info.name!r} has a {transform.typeName} transform (not linear); resample it first"
        )
    try:
        grid_to_world = _affine(transform)
    except VolumeReadError as err:
        raise VolumeReadError(f"{path}: grid {info.name!r}: {err}") from None

    copy_dtype, components, out_dtype = _VALUE_TYPES[info.value_type]
    shape_xyz = tuple(b - a + 1 for a, b in zip(lo, hi, strict=True))
    out_itemsize = np.dtype(out_dtype).itemsize
    full_bytes = math.prod(shape_xyz) * out_itemsize
    factor = 1
    if full_bytes > memory_budget_bytes:
        described = f"{'x'.join(map(str, shape_xyz))} {np.dtype(out_dtype).name} array = {_gib(full_bytes)}"
        if not downsample:
            raise VolumeReadError(
                f"{path}: grid {info.name!r} needs a {described}, over the memory budget of "
                f"{_gib(memory_budget_bytes)}; raise the budget or enable downsampling"
            )
        # Averaged blocks are float even for integer grids.
        out_dtype = out_dtype if np.dtype(out_dtype).kind == "f" else np.float32
        out_itemsize = np.dtype(out_dtype).itemsize
        factor = 2
        while math.prod(-(-n // factor) for n in shape_xyz) * out_itemsize > memory_budget_bytes:
            factor += 1
    padded_hi = tuple(a + -(-n // factor) * factor - 1 for a, n in zip(lo, shape_xyz, strict=True))
    if min(lo) < -_SERIAL_LIMIT or max(padded_hi) > _SERIAL_LIMIT:
        raise VolumeReadError(
            f"{path}: grid {info.name!r} has its active voxels at index {lo} .. {hi}, too close to OpenVDB's "
            f"index limit of +-2^31 to be copied safely (VolRay reads boxes within +-{_SERIAL_LIMIT}); re-centre "
            "the grid's index space near 0 (move the voxels and add the offset to the grid's transform) and save "
            "it again"
        )
    array = _extract(vdb_grid, lo, shape_xyz, factor, copy_dtype, components, out_dtype)

    # Index (I, J, K) of the result is grid voxel lo + f * I + (f - 1) / 2: the centre of its block.
    box_to_grid = np.eye(4)
    box_to_grid[:3, :3] *= factor
    box_to_grid[:3, 3] = np.array(lo, dtype=np.float64) + (factor - 1) / 2
    background = vdb_grid.background
    if components == 3:
        background = float(np.linalg.norm(background))
    level_set = info.grid_class == "level set"
    return LoadedVolume(
        array=array,
        index_to_object=grid_to_world @ box_to_grid,
        source=str(path),
        metadata={
            "format": "vdb",
            "data_file": str(path),
            "grid": info.name,
            "value_type": info.value_type,
            "grid_class": info.grid_class,
            "background": float(background),
            "level_set": level_set,
            "iso_value": 0.0 if level_set else None,
            "vector_magnitude": components == 3,
            "downsample": factor,
            "bbox_min": lo,
            "bbox_max": hi,
            "active_bbox_min": own_lo,
            "active_bbox_max": own_hi,
            "dense_bytes_full": int(full_bytes),
        },
    )


def _extract(vdb_grid, lo, shape_xyz, factor, copy_dtype, components, out_dtype) -> np.ndarray:
    """Dense ``[k, j, i]`` copy of the box at ``lo`` (``factor``-averaged), built slab by slab along i."""
    nx, ny, nz = (-(-n // factor) * factor for n in shape_xyz)  # padded to whole blocks; padding = background
    out_shape = (nz // factor, ny // factor, nx // factor)
    out = np.empty(out_shape, dtype=out_dtype)
    per_layer = ny * nz * components * np.dtype(copy_dtype).itemsize
    layers = max(factor, (_SLAB_BYTES // per_layer) // factor * factor)
    component_shape = (3,) if components == 3 else ()
    buffer = np.empty((layers, ny, nz, *component_shape), dtype=copy_dtype)
    # Outside the threaded range (see _THREADED_MIN), copy one i-layer at a time: a 1-voxel-thick box is not split.
    top = max(a + n - 1 for a, n in zip(lo, (nx, ny, nz), strict=True))
    threaded = min(lo) >= _THREADED_MIN and top <= _THREADED_MAX
    for start in range(0, nx, layers):
        count = min(layers, nx - start)
        slab = buffer[:count]  # a leading slice of a C array is still C-contiguous, as copyToArray needs
        if threaded:
            vdb_grid.copyToArray(slab, ijk=(lo[0] + start, lo[1], lo[2]))
        else:
            for layer in range(count):
                vdb_grid.copyToArray(slab[layer : layer + 1], ijk=(lo[0] + start + layer, lo[1], lo[2]))
        if components == 3:
            slab = np.sqrt(np.einsum("ijkc,ijkc->ijk", slab, slab, dtype=np.float64))
        elif copy_dtype is np.bool_:
            slab = slab.view(np.uint8)
        if factor > 1:
            f = factor
            slab = slab.reshape(count // f, f, ny // f, f, nz // f, f).mean(axis=(1, 3, 5), dtype=np.float64)
        out[:, :, start // factor : (start + count) // factor] = slab.transpose(2, 1, 0)
    return out
