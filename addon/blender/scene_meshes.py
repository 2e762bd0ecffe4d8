"""The scene's visible mesh objects as world-space triangles for the mesh pass (``render.mesh_pass``).

The final render draws them (studio-lit base colour, depth tested) and ends each volume's rays at their depth;
the viewport overlay uses their depth only. Not drawn: VolRay's own volume boxes, the objects volumes clip with,
objects displayed as bounds or wire (helpers), objects hidden from render, and non-mesh types (curves, text,
grease pencil: convert them to meshes to see them).
"""

from __future__ import annotations

import numpy as np

from ..core.camera import as_matrix
from ..render.mesh_pass import MeshDraw
from . import session

__all__ = ["collect_meshes", "base_color"]


def base_color(obj) -> tuple:
    """Linear RGB of the object's first material's viewport colour (``diffuse_color``), else its object colour."""
    for slot in getattr(obj, "material_slots", ()):
        material = slot.material
        if material is not None:
            return tuple(material.diffuse_color[:3])
    return tuple(obj.color[:3])


def _triangles(obj, matrix_world: np.ndarray):
    """World-space corners and flat normals of an evaluated mesh object's loop triangles, float32 ``(3 T, 3)``."""
    mesh = obj.data
    mesh.calc_loop_triangles()
    count = len(mesh.loop_triangles)
    if count == 0:
        empty = np.zeros((0, 3), np.float32)
        return empty, empty
    co = np.empty(len(mesh.vertices) * 3, np.float64)
    mesh.vertices.foreach_get("co", co)
    corners = np.empty(count * 3, np.int64)
    mesh.loop_triangles.foreach_get("vertices", corners)
    local = co.reshape(-1, 3)[corners]
    world = local @ matrix_world[:3, :3].T + matrix_world[:3, 3]
    a, b, c = world[0::3], world[1::3], world[2::3]
    normals = np.cross(b - a, c - a)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)
    return world.astype(np.float32), np.repeat(normals, 3, axis=0).astype(np.float32)


#: Display types of helper objects (bounds, wire cages): not opaque surfaces in the final render.
HELPER_DISPLAY = {"BOUNDS", "WIRE"}


def _clip_object_names(depsgraph) -> set:
    """Objects a VolRay volume uses as clip planes or crop boxes: tools, not scene content."""
    names = set()
    for instance in depsgraph.object_instances:
        settings = getattr(instance.object, "volray", None)
        if settings is not None and settings.is_volume:
            names |= {entry.object.name_full for entry in getattr(settings, "clip_objects", ()) if entry.object}
    return names


def collect_meshes(depsgraph) -> list:
    """``MeshDraw`` for every visible mesh instance that is scene content (not a VolRay volume, a clip object or
    a helper shown as bounds or wire); triangles are re-read only when the object's key (name, data, transform,
    the session's change revision) changed."""
    state = session.current()
    revision = state.changes.revision
    clip_objects = _clip_object_names(depsgraph)
    out, seen = [], set()
    for instance in depsgraph.object_instances:
        obj = instance.object
        if obj.type != "MESH" or getattr(getattr(obj, "volray", None), "is_volume", False) \
                or obj.name_full in clip_objects or obj.display_type in HELPER_DISPLAY:
            continue
        matrix = as_matrix(instance.matrix_world)
        key = (obj.name_full, obj.data.name_full, matrix.tobytes(), revision, instance.is_instance,
               instance.random_id if instance.is_instance else 0)
        cached = state.mesh_frames.get(key)
        if cached is None:
            positions, normals = _triangles(obj, matrix)
            cached = state.mesh_frames[key] = MeshDraw(key, positions, normals, base_color(obj))
        seen.add(key)
        out.append(cached)
    for stale in [k for k in state.mesh_frames if k not in seen]:
        del state.mesh_frames[stale]
    return out
