"""Label maps (segmentations): a colour, opacity and visibility per integer label (pure numpy, no bpy).

A label volume is never interpolated as values (label 2 halfway between 1 and 3 would be wrong):

* ``nearest``: the label of the nearest voxel centre, ``i = clamp(floor(u n), 0, n - 1)`` per axis;
* ``smooth``: the label whose indicator, interpolated trilinearly from the 8 neighbours, is largest (the boundary
  is the indicators' 0.5 crossing, a smooth surface, and every point still shows one label of its neighbours).
  Ties go to the first of the 8 corners in the order ``(z, y, x)`` bits ``000, 001, ..., 111``, as in the shader.

Each label's opacity is per reference length, converted to an extinction like the TF's (``-log1p(-alpha) /
L_ref``); a hidden label has extinction 0. A label in the volume with no table entry is drawn in
``FALLBACK_COLOUR`` at ``FALLBACK_OPACITY`` and named in the warnings (``LabelRows.missing``).

>>> table = LabelTable((LabelEntry(1, "liver", (1.0, 0.0, 0.0), 1.0), LabelEntry(2, "vessel", (0.0, 0.0, 1.0))))
>>> rows = label_rows(table, np.array([0, 1, 2, 7]), ref_length=1.0)
>>> rows.lo, rows.table.shape, rows.missing
(0, (8, 4), (0, 7))
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .transfer_function import extinction_from_opacity

__all__ = ["FALLBACK_COLOUR", "FALLBACK_OPACITY", "MAX_LABEL_SPAN", "LABEL_TABLE_WIDTH", "LabelEntry", "LabelTable",
           "LabelRows", "LabelError", "label_rows", "label_values", "nearest_labels", "smooth_labels",
           "srgb_to_linear", "classify_labels"]

#: Linear magenta: no colour table uses it for anatomy, so an unlisted label stands out.
FALLBACK_COLOUR = (1.0, 0.0, 1.0)
FALLBACK_OPACITY = 0.5
#: Labels one volume may span (max - min + 1): the table is a 256-wide 2D texture of at most 256 rows.
LABEL_TABLE_WIDTH = 256
MAX_LABEL_SPAN = LABEL_TABLE_WIDTH * 256


class LabelError(ValueError):
    """A volume that cannot be a label map (non-integer values, too wide a range)."""


@dataclass(frozen=True)
class LabelEntry:
    """One label: its value, name, linear RGB colour, opacity per reference length and visibility."""

    value: int
    name: str = ""
    colour: tuple = (1.0, 1.0, 1.0)
    opacity: float = 1.0
    visible: bool = True


@dataclass(frozen=True)
class LabelTable:
    entries: tuple = ()

    def by_value(self) -> dict:
        return {int(e.value): e for e in self.entries}


@dataclass(frozen=True)
class LabelRows:
    """The GPU's label table: row ``i`` is label ``lo + i`` (``rgb`` linear colour, ``a`` extinction per world unit);
    ``missing``: labels of the volume without a table entry (drawn in the fallback colour)."""

    lo: int
    table: np.ndarray
    missing: tuple

    def warning(self, name="label map") -> str:
        if not self.missing:
            return ""
        shown = ", ".join(map(str, self.missing[:20])) + (" ..." if len(self.missing) > 20 else "")
        return (f"{name}: {len(self.missing)} label value(s) with no colour table entry, drawn in the fallback colour "
                f"(magenta): {shown}")


def srgb_to_linear(c):
    """sRGB-encoded colour components in [0, 1] (colour tables store display colours) to linear Rec.709."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def label_values(array) -> np.ndarray:
    """The distinct labels of a volume (sorted int64), or a ``LabelError`` for values that are not whole numbers."""
    a = np.asarray(array)
    values = np.unique(a)
    if a.dtype.kind == "f":
        if not np.all(np.isfinite(values)) or np.any(values != np.round(values)):
            bad = values[~np.isfinite(values) | (values != np.round(values))][:5]
            raise LabelError(f"a label map holds whole numbers only; found {', '.join(map(repr, bad.tolist()))}")
    elif a.dtype.kind not in "iub":
        raise LabelError(f"a label map needs integer voxels, got {a.dtype}")
    values = values.astype(np.int64)
    if values.size and values[-1] - values[0] + 1 > MAX_LABEL_SPAN:
        raise LabelError(f"labels span {values[0]} .. {values[-1]}; at most {MAX_LABEL_SPAN} consecutive values")
    return values


def label_rows(table: LabelTable, present, ref_length: float) -> LabelRows:
    """The table for labels ``present`` (the volume's ``label_values``): one row per value from their minimum to
    their maximum, listed entries as given, the others in the fallback colour."""
    present = np.asarray(present, dtype=np.int64)
    lo = int(present[0]) if present.size else 0
    hi = int(present[-1]) if present.size else 0
    rows = np.zeros((hi - lo + 1, 4), dtype=np.float64)
    rows[:, :3] = FALLBACK_COLOUR
    rows[:, 3] = extinction_from_opacity(FALLBACK_OPACITY, ref_length)
    entries = table.by_value()
    for value, e in entries.items():
        if lo <= value <= hi:
            rows[value - lo, :3] = e.colour
            rows[value - lo, 3] = extinction_from_opacity(e.opacity, ref_length) if e.visible else 0.0
    missing = tuple(int(v) for v in present if int(v) not in entries)
    return LabelRows(lo, rows.astype(np.float32), missing)


def _index_setup(shape_zyx, tex):
    n = np.array(shape_zyx[::-1])
    return n, np.asarray(tex, dtype=np.float64) * n


def nearest_labels(array, tex) -> np.ndarray:
    """Label of the nearest voxel centre at texture coordinates ``tex`` (``[..., 3]``, x y z), clamped to the box."""
    array = np.asarray(array)
    n, p = _index_setup(array.shape, tex)
    i = np.clip(np.floor(p).astype(np.intp), 0, n - 1)
    return array[i[..., 2], i[..., 1], i[..., 0]]


def smooth_labels(array, tex) -> np.ndarray:
    """The label of largest trilinearly interpolated indicator at ``tex`` (ties: the first corner, see above)."""
    array = np.asarray(array)
    n, p = _index_setup(array.shape, tex)
    p = np.clip(p - 0.5, 0.0, n - 1)
    i0 = np.minimum(np.floor(p).astype(np.intp), np.maximum(n - 2, 0))
    i1 = np.minimum(i0 + 1, n - 1)
    f = p - i0
    labels, weights = [], []
    for cz in (0, 1):
        for cy in (0, 1):
            for cx in (0, 1):
                ix, iy, iz = (i1 if c else i0 for c in (cx, cy, cz))
                labels.append(array[iz[..., 2], iy[..., 1], ix[..., 0]])
                weights.append((f[..., 0] if cx else 1 - f[..., 0]) * (f[..., 1] if cy else 1 - f[..., 1])
                               * (f[..., 2] if cz else 1 - f[..., 2]))
    labels, weights = np.stack(labels), np.stack(weights)
    score = np.stack([np.sum(weights * (labels == labels[c]), axis=0) for c in range(8)])
    best = np.argmax(score, axis=0)  # the first maximum: the shader replaces only on a strictly larger score
    return np.take_along_axis(labels, best[None], axis=0)[0]


def classify_labels(rows: LabelRows):
    """``labels -> (rgb, kappa)`` through the rows (float64 of their float32 entries)."""
    table = rows.table.astype(np.float64)

    def classify(labels):
        idx = np.clip(np.asarray(labels).astype(np.int64) - rows.lo, 0, len(table) - 1)
        entry = table[idx]
        return entry[..., :3], entry[..., 3]

    return classify
