"""GPU storage of voxel data at the precision the values have (pure, no bpy).

The format is chosen from the values themselves (their range, whether they are whole numbers, whether they
fit float32), not only from the dtype (docs/CONVENTIONS.md, "Storage"; docs/DECISIONS.md says why):

* whole numbers whose range fits 8 bits -> R8, 16 bits -> R16 (unsigned normalised), offset by the
  minimum and multiplied by the largest whole ``k`` that keeps the range inside the format, so every value
  is an exact texel and the range spans the format (a 0/1 mask is stored as 0 and 255, not 0 and 1);
* anything else -> R32F, offset (whole numbers: by the middle of their range; other values: by the end
  of the range nearest zero, when that end is farther from zero than the range is wide) and scaled by a
  power of two so the stored values lie in [-1, 1]: subnormal, huge and offset data keep their relative
  precision; float32 data and whole numbers within 2^25 of the offset are stored exactly.

The shader reads ``stored`` and the CPU maps it back with ``data = stored * scale + offset`` (float64); the
uniforms in data units (window, isovalue, gradient scales) are converted to stored units on the CPU
(``render/params.pack_params``), so the float32 shader never sees a subnormal, huge or offset value.
Windowing stays in the shader and changing the window never re-uploads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["StoragePlan", "ValueStats", "plan_for_array", "plan_storage", "staging_float32", "value_stats"]

#: Voxels per chunk of the streaming passes (min/max, staging): bounded temporaries for any volume.
CHUNK_VOXELS = 1 << 22
_UNORM_MAX = {"R8": 255, "R16": 65535}
_FLOAT32_SIGNIFICAND = 24  # bits, with the implicit one


@dataclass(frozen=True)
class ValueStats:
    """What the storage plan needs to know about the values, from one streaming pass (``value_stats``).

    ``lo``/``hi`` are the finite minimum and maximum (NaN when there is no finite value); ``integral``: every
    finite value is a whole number; ``float32_exact``: every finite value is a float32 (true for float32 and
    for small integers); ``nonfinite``: NaN/Inf values present (kept by the 'none' fill).
    """

    dtype: str
    lo: float
    hi: float
    integral: bool
    float32_exact: bool
    nonfinite: int = 0
    #: Integer dtypes: the exact minimum and maximum (int64 values beyond 2^53 are not floats).
    int_range: tuple | None = field(default=None, repr=False)

    @property
    def finite(self) -> bool:
        return bool(np.isfinite(self.lo) and np.isfinite(self.hi))


@dataclass(frozen=True)
class StoragePlan:
    """How one volume is stored on the GPU: ``data = stored * scale + offset`` (``stored`` as the shader reads it).

    ``multiplier``: the whole ``k`` of the integer formats (texel = (value - offset) * k); ``max_error``: the
    largest difference between a stored value mapped back and the data, in data units (0: exact); ``note``:
    why it is not exact, for messages.

    >>> plan_storage(np.dtype(np.int16))
    StoragePlan(texture_format='R16', scale=65535.0, offset=-32768.0, bytes_per_voxel=2, multiplier=1, max_error=0.0)
    """

    texture_format: str
    scale: float
    offset: float
    bytes_per_voxel: int
    multiplier: int = 1
    max_error: float = 0.0
    note: str = ""
    #: Integer data: the offset as an exact integer, subtracted before any float conversion (staging).
    int_offset: int | None = None

    def __repr__(self) -> str:
        return (f"StoragePlan(texture_format={self.texture_format!r}, scale={self.scale!r}, offset={self.offset!r}, "
                f"bytes_per_voxel={self.bytes_per_voxel!r}, multiplier={self.multiplier!r}, "
                f"max_error={self.max_error!r})")

    @property
    def exact(self) -> bool:
        return self.max_error == 0.0

    def to_stored(self, values: np.ndarray) -> np.ndarray:
        """Inverse of the map, in float64 (tests, and the staging copy)."""
        return (np.asarray(values, dtype=np.float64) - self.offset) / self.scale

    def describe(self) -> str:
        """One line for messages and render stats.

        >>> plan_for_array(np.array([[[0, 1]]], np.uint8)).describe()
        'R8 (values - 0 times 255: exact)'
        """
        if self.texture_format in _UNORM_MAX:
            how = f"values - {self.offset:.10g} times {self.multiplier}"
        else:
            how = f"(values - {self.offset:.10g}) / {self.scale:.6g}"
        return f"{self.texture_format} ({how}: {'exact' if self.exact else f'up to {self.max_error:.3g} off'})"


_INTEGER_PLANS = {
    np.dtype(np.bool_): StoragePlan("R8", 255.0, 0.0, 1),
    np.dtype(np.uint8): StoragePlan("R8", 255.0, 0.0, 1),
    np.dtype(np.int8): StoragePlan("R8", 255.0, -128.0, 1),
    np.dtype(np.uint16): StoragePlan("R16", 65535.0, 0.0, 2),
    np.dtype(np.int16): StoragePlan("R16", 65535.0, -32768.0, 2),
}


def _slabs(array: np.ndarray, chunk_voxels: int):
    """Views of at most about ``chunk_voxels`` voxels along the first axis (no copy of the volume)."""
    if array.ndim == 0 or array.size == 0:
        yield array.reshape(-1)
        return
    per_row = max(1, array.size // array.shape[0])
    step = max(1, chunk_voxels // per_row)
    for start in range(0, array.shape[0], step):
        yield array[start : start + step]


def value_stats(array, chunk_voxels: int = CHUNK_VOXELS) -> ValueStats:
    """Finite range and precision of a volume in one streaming pass (temporaries of one chunk at most).

    >>> value_stats(np.array([[[0.0, 2.0, np.nan]]], np.float32))
    ValueStats(dtype='float32', lo=0.0, hi=2.0, integral=True, float32_exact=True, nonfinite=1)
    >>> s = value_stats(np.array([2**30, 2**30 + 60], np.int32).reshape(1, 1, 2))
    >>> (s.lo, s.hi, s.integral)
    (1073741824.0, 1073741884.0, True)
    """
    array = np.asarray(array)
    dtype = array.dtype
    if dtype.kind not in "biuf":
        raise ValueError(f"voxel values must be real numbers, got dtype {dtype}")
    lo = hi = None
    integral = True  # proven false by the first chunk with a fraction (then no longer checked)
    exact32 = True  # float64: checked per chunk until a value is not a float32
    nonfinite = 0
    with np.errstate(over="ignore", invalid="ignore"):
        for slab in _slabs(array, chunk_voxels):
            if slab.size == 0:
                continue
            values = slab
            if dtype.kind == "f":
                finite = np.isfinite(slab)
                bad = slab.size - int(np.count_nonzero(finite))
                if bad:
                    nonfinite += bad
                    values = slab[finite]
                if values.size == 0:
                    continue
                if integral:
                    integral = bool(np.all(np.floor(values) == values))
                if exact32 and dtype.itemsize > 4:
                    exact32 = bool(np.all(values.astype(np.float32) == values))
            s_lo, s_hi = values.min(), values.max()
            lo = s_lo if lo is None else min(lo, s_lo)
            hi = s_hi if hi is None else max(hi, s_hi)
    if lo is None:
        return ValueStats(dtype.name, math.nan, math.nan, False, False, nonfinite)
    lo_f, hi_f = float(lo), float(hi)
    int_range = None
    if dtype.kind in "biu":  # whole numbers are float32 values up to 2^24
        exact32 = max(abs(lo_f), abs(hi_f)) <= 2.0**24
        int_range = (int(lo), int(hi))
    return ValueStats(dtype.name, lo_f, hi_f, bool(integral), bool(exact32), nonfinite, int_range)


def _power_of_two_at_least(x: float) -> float:
    """Smallest power of two >= x (x > 0 finite); 1 for x == 0."""
    if x <= 0.0:
        return 1.0
    mantissa, exponent = math.frexp(x)  # x = mantissa * 2**exponent, mantissa in [0.5, 1)
    return math.ldexp(1.0, exponent - 1) if mantissa == 0.5 else math.ldexp(1.0, exponent)


def _plan_from_stats(stats: ValueStats) -> StoragePlan:
    if not stats.finite:  # nothing finite: any map will do
        return StoragePlan("R32F", 1.0, 0.0, 4)
    lo, hi = stats.lo, stats.hi
    width = hi - lo
    int_offset = None
    if stats.int_range is not None:  # exact, also for int64 beyond 2^53
        lo_i, hi_i = stats.int_range
        width = float(hi_i - lo_i)
    if stats.integral:
        for fmt in ("R8", "R16"):
            top = _UNORM_MAX[fmt]
            if width <= top:
                k = max(1, int(top // width)) if width > 0 else 1
                int_offset = None if stats.int_range is None else stats.int_range[0]
                return StoragePlan(fmt, top / k, lo, 1 if fmt == "R8" else 2, multiplier=k, int_offset=int_offset)
    whole_dtype = stats.int_range is not None
    if whole_dtype:
        int_offset = (lo_i + hi_i) // 2  # the middle: one more exact bit than either end
        offset = float(int_offset)
    elif lo <= 0.0 <= hi or min(abs(lo), abs(hi)) <= width:
        offset = 0.0  # the offset would gain less than one bit: keep float's relative precision near zero
    else:
        offset = lo if lo > 0.0 else hi  # the end nearest zero: v - offset is exact for float32 data
    reach = (float(max(abs(lo_i - int_offset), abs(hi_i - int_offset))) if whole_dtype  # exactly, in integers
             else max(abs(lo - offset), abs(hi - offset)))
    scale = _power_of_two_at_least(reach)
    if not math.isfinite(scale) or scale == 0.0:
        scale = 1.0
    exact = (stats.integral and reach <= 2.0**_FLOAT32_SIGNIFICAND) or (not whole_dtype and stats.float32_exact)
    max_error = 0.0 if exact else scale * 2.0 ** -(_FLOAT32_SIGNIFICAND + 1)
    if exact:
        note = ""
    elif whole_dtype:
        note = (f"{stats.dtype} values span {width:.6g} (more than 2^25) and are stored as 32-bit float (R32F): "
                f"up to {max_error:.3g} data units off")
    else:
        note = (f"{stats.dtype} values have more than float32's 24 significant bits and are stored as 32-bit float "
                f"(R32F): up to {max_error:.3g} data units off")
    return StoragePlan("R32F", scale, offset, 4, max_error=max_error, note=note, int_offset=int_offset)


def plan_storage(dtype, stats: ValueStats | None = None) -> StoragePlan:
    """Texture format and value map for a volume: from its values' ``stats`` when given, else from the dtype
    alone (an upper bound of the bytes per voxel; byte order does not matter).

    >>> plan_storage(np.dtype('>u2')).texture_format
    'R16'
    >>> plan_storage(np.dtype(np.float64)).texture_format
    'R32F'
    >>> plan_storage(np.uint8, ValueStats('uint8', 0.0, 1.0, True, True))
    StoragePlan(texture_format='R8', scale=1.0, offset=0.0, bytes_per_voxel=1, multiplier=255, max_error=0.0)
    >>> p = plan_storage(np.int32, ValueStats('int32', 2.0**30, 2.0**30 + 60, True, False))
    >>> p.texture_format, p.offset, p.multiplier
    ('R8', 1073741824.0, 4)
    >>> plan_storage(np.float32, ValueStats('float32', 0.0, 1e-39, False, True)).scale == 2.0**-129
    True
    """
    if stats is not None:
        return _plan_from_stats(stats)
    dtype = np.dtype(dtype).newbyteorder("=")
    plan = _INTEGER_PLANS.get(dtype)
    return plan if plan is not None else StoragePlan("R32F", 1.0, 0.0, 4)


def plan_for_array(array, chunk_voxels: int = CHUNK_VOXELS) -> StoragePlan:
    """``plan_storage`` from the values of ``array`` (one streaming pass: ``value_stats``)."""
    array = np.asarray(array)
    return plan_storage(array.dtype, value_stats(array, chunk_voxels))


def _minus_offset(block: np.ndarray, offset: int) -> np.ndarray:
    """``block - offset`` for integers, exact before the conversion to float64 (also for 64-bit values)."""
    if block.dtype.kind == "u" and block.dtype.itemsize == 8:
        o = np.uint64(offset)
        return np.where(block >= o, (block - o).astype(np.float64), -(o - block).astype(np.float64))
    return (block.astype(np.int64) - np.int64(offset)).astype(np.float64)


def _staging_table(dtype: np.dtype, plan: StoragePlan) -> np.ndarray:
    """The staged value of every 8- or 16-bit integer, indexed by its bits read as unsigned (the same formula
    as the chunked path, so a look-up gives identical floats, in one pass instead of four)."""
    bits = np.arange(1 << (8 * dtype.itemsize), dtype=f"u{dtype.itemsize}").view(dtype)
    if plan.int_offset is not None:
        return (_minus_offset(bits, plan.int_offset) * (1.0 / plan.scale)).astype(np.float32)
    return ((bits.astype(np.float64) - plan.offset) * (1.0 / plan.scale)).astype(np.float32)


def _stage_small_integers(flat: np.ndarray, plan: StoragePlan, out: np.ndarray, chunk_voxels: int) -> None:
    """8- and 16-bit integers: ``(v - offset) / scale`` in float32 where both are float32 values (``v - offset``
    is then exact and the quotient correctly rounded, so it never exceeds 1), else a look-up table."""
    scale32, offset32 = np.float32(plan.scale), np.float32(plan.offset)
    if float(scale32) == plan.scale and float(offset32) == plan.offset:
        for start in range(0, flat.size, chunk_voxels):
            part = out[start : start + chunk_voxels]
            np.subtract(flat[start : start + chunk_voxels], offset32, out=part, dtype=np.float32)
            np.divide(part, scale32, out=part)
        return
    table, bits = _staging_table(flat.dtype, plan), flat.view(f"u{flat.dtype.itemsize}")
    for start in range(0, flat.size, chunk_voxels):  # take() makes intp indices: one chunk's worth at a time
        np.take(table, bits[start : start + chunk_voxels], out=out[start : start + chunk_voxels], mode="clip")


def staging_float32(array: np.ndarray, plan: StoragePlan, chunk_voxels: int = CHUNK_VOXELS,
                    out: np.ndarray | None = None) -> np.ndarray:
    """Float32 copy in the stored units, filled in chunks so no float64 copy of the volume exists.

    ``gpu.types.GPUTexture`` accepts only FLOAT buffers, whatever the texture format, so this
    transient copy is unavoidable; the caller frees it right after the upload. For R8/R16 the
    GPU rounds ``stored * 255`` (``* 65535``) to the texel, which is then the exact integer
    ``(value - offset) * multiplier``.

    >>> staging_float32(np.array([[[0, 255]]], np.uint8), plan_storage(np.uint8)).tolist()
    [0.0, 1.0]
    >>> staging_float32(np.array([[[0, 1]]], np.uint8), plan_for_array(np.array([0, 1], np.uint8))).tolist()
    [0.0, 1.0]
    """
    flat = np.ascontiguousarray(array).reshape(-1)
    out = np.empty(flat.size, dtype=np.float32) if out is None else out.reshape(-1)
    if flat.dtype.kind in "biu" and flat.dtype.itemsize <= 2:  # ``out`` may be a GPU buffer's memory
        _stage_small_integers(flat, plan, out, chunk_voxels)
        return out
    inv_scale = 1.0 / plan.scale
    whole = plan.int_offset is not None and flat.dtype.kind in "biu"
    with np.errstate(over="ignore", invalid="ignore"):
        for start in range(0, flat.size, chunk_voxels):
            block = flat[start : start + chunk_voxels]
            if whole:  # integers: the offset is subtracted as integers, exactly, before any float conversion
                out[start : start + chunk_voxels] = _minus_offset(block, plan.int_offset) * inv_scale
            else:
                out[start : start + chunk_voxels] = (block.astype(np.float64) - plan.offset) * inv_scale
    return out
