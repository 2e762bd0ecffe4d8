"""The clip objects of a VolRay object as world-space cuts (``core.clipping.Clipping``), read at draw time.

An Empty is a plane (its location and local XY plane; "inside" keeps the side its local Z axis points to), any
other object a crop box (its bounding box in its local space, so it rotates and scales with the object), keeping
its inside or its outside. The world matrices are the evaluated ones of the frame being drawn, so animated clip
objects follow the animation. A clip entry that cannot be used (no object, an object deleted from the scene, a flat
box, more than ``MAX_CLIP_PLANES`` planes or a second box) is left out with a warning; nothing else changes.
"""

from __future__ import annotations

import numpy as np

from ..core.camera import as_matrix
from ..core.clipping import MAX_CLIP_PLANES, Clipping, box_from_bounds, plane_from_matrix

__all__ = ["object_clipping"]


def _evaluated_matrix(ob, depsgraph) -> np.ndarray:
    original = getattr(ob, "original", ob)
    evaluated = original.evaluated_get(depsgraph) if depsgraph is not None else original
    return as_matrix(evaluated.matrix_world)


def _in_scene(ob, depsgraph) -> bool:
    if depsgraph is None:
        return True
    return getattr(ob, "original", ob).name in depsgraph.scene.objects


def _cut(entry, depsgraph):
    """``("plane", plane)`` or ``("box", (box, keeps_outside))`` of one clip entry; ValueError says why it cannot be
    used."""
    ob = entry.object
    if ob is None:
        raise ValueError("has no object (was it deleted?)")
    if not _in_scene(ob, depsgraph):
        raise ValueError(f"uses {ob.name!r}, which is not in the scene (was it deleted?)")
    matrix = _evaluated_matrix(ob, depsgraph)
    if ob.type == "EMPTY":
        return "plane", plane_from_matrix(matrix, keep_positive=entry.keep == "inside")
    corners = np.asarray([tuple(c) for c in ob.bound_box], dtype=np.float64)
    return "box", (box_from_bounds(matrix, corners.min(axis=0), corners.max(axis=0)), entry.keep != "inside")


def object_clipping(obj, depsgraph=None, warnings=None) -> Clipping | None:
    """The cuts of a VolRay object's clip entries at the frame ``depsgraph`` is evaluated at (None: no clip
    objects). Unusable entries are left out; each adds a line to ``warnings``."""
    entries = getattr(obj.volray, "clip_objects", ())
    planes, box, box_outside = [], None, False
    for n, entry in enumerate(entries, start=1):
        try:
            kind, cut = _cut(entry, depsgraph)
            if kind == "plane" and len(planes) >= MAX_CLIP_PLANES:
                raise ValueError(f"is a plane beyond the first {MAX_CLIP_PLANES}")
            if kind == "box" and box is not None:
                raise ValueError("is a second crop box (one box per volume)")
        except ValueError as exc:
            if warnings is not None:
                warnings.append(f"{obj.name}: clip entry {n} {exc}; it is ignored")
            continue
        if kind == "plane":
            planes.append(cut)
        else:
            box, box_outside = cut
    clipping = Clipping(tuple(planes), box, box_outside)
    return clipping if clipping.active else None
