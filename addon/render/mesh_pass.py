"""Opaque scene meshes on the GPU: their studio-lit colour for the final render and their depth, where the volumes'
rays end (the final render and the viewport overlay). No bpy: the caller gives world-space triangles.

The depth target is a ``DEPTH_COMPONENT32F`` texture that the ray caster samples as its ``scene_depth`` texture
(window depth in [0, 1], 1 where nothing was drawn), so the overlay needs no read-back of Blender's depth buffer.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .readback import read_color, read_depth

__all__ = ["AMBIENT", "MeshDraw", "MeshCache", "MeshTargets", "draw_meshes", "read_meshes", "window_depth_to_z"]

#: Share of a mesh's base colour lit without the headlight (docs/CONVENTIONS.md, "Meshes in the final render").
AMBIENT = 0.3


@dataclass(frozen=True, eq=False)
class MeshDraw:
    """One opaque mesh: world-space triangle corners and normals (float32, ``(3 T, 3)``) and a linear base colour.

    ``key`` names the geometry and its version (object, data, transform): an unchanged key re-uses the batch.
    """

    key: tuple
    positions: np.ndarray
    normals: np.ndarray
    color: tuple


@dataclass
class MeshTargets:
    """What the mesh pass drew: colour (RGBA32F, alpha 1 on meshes) and window depth textures of one size."""

    color: object
    depth: object
    width: int
    height: int
    seconds: float = 0.0


class MeshCache:
    """Batches by mesh key and targets by size; ``created`` counts what was built (tests prove re-use)."""

    def __init__(self, max_batches: int = 256, max_sizes: int = 4):
        self.max_batches, self.max_sizes = max_batches, max_sizes
        self.created = {"mesh_batches": 0, "mesh_targets": 0}
        self._batches: OrderedDict = OrderedDict()
        self._targets: OrderedDict = OrderedDict()

    def batch(self, shader, mesh: MeshDraw):
        from gpu_extras.batch import batch_for_shader

        entry = self._batches.get(mesh.key)
        if entry is not None and entry[0] is shader:
            self._batches.move_to_end(mesh.key)
            return entry[1]
        batch = batch_for_shader(shader, "TRIS", {"pos": np.ascontiguousarray(mesh.positions, np.float32),
                                                  "normal": np.ascontiguousarray(mesh.normals, np.float32)})
        self._batches[mesh.key] = (shader, batch)
        self.created["mesh_batches"] += 1
        while len(self._batches) > self.max_batches:
            self._batches.popitem(last=False)
        return batch

    def targets(self, width: int, height: int):
        import gpu

        key = (int(width), int(height))
        entry = self._targets.get(key)
        if entry is None:
            entry = (gpu.types.GPUTexture(key, format="RGBA32F"),
                     gpu.types.GPUTexture(key, format="DEPTH_COMPONENT32F"))
            self._targets[key] = entry
            self.created["mesh_targets"] += 1
            while len(self._targets) > self.max_sizes:
                self._targets.popitem(last=False)
        else:
            self._targets.move_to_end(key)
        return entry

    def clear(self) -> None:
        self._batches.clear()
        self._targets.clear()


def _camera_direction(view) -> np.ndarray:
    """World direction from the scene towards the camera (the headlight): the view matrix's z row."""
    z = np.asarray(view, dtype=np.float64)[2, :3]
    return z / max(np.linalg.norm(z), 1e-30)


def draw_meshes(meshes, view, projection, width: int, height: int, cache: MeshCache) -> MeshTargets:
    """Rasterise ``meshes`` (depth tested) into the cache's targets of this size; nothing is read back."""
    import gpu
    from mathutils import Matrix

    from ... import gpu_shaders

    start = time.perf_counter()
    color, depth = cache.targets(width, height)
    framebuffer = gpu.types.GPUFrameBuffer(color_slots=(color,), depth_slot=depth)
    view_projection = Matrix((np.asarray(projection, np.float64) @ np.asarray(view, np.float64)).tolist())
    headlight = (*_camera_direction(view), 0.0)
    with framebuffer.bind():
        framebuffer.clear(color=(0.0, 0.0, 0.0, 0.0), depth=1.0)
        if meshes:
            shader = gpu_shaders.get_mesh_shader()
            gpu.state.viewport_set(0, 0, int(width), int(height))
            gpu.state.blend_set("NONE")
            gpu.state.depth_test_set("LESS")
            gpu.state.depth_mask_set(True)
            gpu.state.face_culling_set("NONE")
            shader.bind()
            shader.uniform_float("view_projection", view_projection)
            shader.uniform_float("view_dir", headlight)
            shader.uniform_float("shading", (0.0, AMBIENT, 0.0, 0.0))
            for mesh in meshes:
                if len(mesh.positions) == 0:
                    continue
                shader.uniform_float("base_color", (*mesh.color[:3], 1.0))
                cache.batch(shader, mesh).draw(shader)
            gpu.state.depth_test_set("NONE")
            gpu.state.depth_mask_set(False)
    return MeshTargets(color, depth, int(width), int(height), time.perf_counter() - start)


def read_meshes(targets: MeshTargets):
    """The final render's copy of the mesh pass: colour ``[H, W, 4]`` and window depth ``[H, W]`` (row 0 bottom)."""
    import gpu

    framebuffer = gpu.types.GPUFrameBuffer(color_slots=(targets.color,), depth_slot=targets.depth)
    with framebuffer.bind():
        rgba = read_color(framebuffer, targets.width, targets.height)
        depth = read_depth(framebuffer, targets.width, targets.height)
    return rgba, depth


def window_depth_to_z(depth: np.ndarray, projection) -> np.ndarray:
    """Blender's Z pass (distance along the camera axis) from window depth, 1e10 where nothing was drawn.

    Blender's camera projections (perspective and orthographic) have ``ndc_z = (P22 z + P23) / (P32 z + P33)`` with
    ``z`` the view-space depth (negative in front), so ``z = (P23 - ndc_z P33) / (ndc_z P32 - P22)``.

    >>> from volray.addon.core.camera import perspective_matrix
    >>> p = perspective_matrix(0.8, 1.0, 0.1, 100.0)
    >>> clip = p @ np.array([0.0, 0.0, -7.5, 1.0])
    >>> float(window_depth_to_z(np.array([(clip[2] / clip[3] + 1) / 2]), p)[0]).__round__(9)
    7.5
    """
    p = np.asarray(projection, dtype=np.float64)
    ndc = 2.0 * np.asarray(depth, dtype=np.float64) - 1.0
    z_view = (p[2, 3] - ndc * p[3, 3]) / (ndc * p[3, 2] - p[2, 2])
    return np.where(np.asarray(depth) < 1.0, -z_view, 1e10).astype(np.float32)
