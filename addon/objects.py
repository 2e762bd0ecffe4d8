"""Creates VolRay box-proxy objects (bpy glue). Either the whole object is made or nothing is."""

from __future__ import annotations

import json

import bpy
import numpy as np

from . import gpu_cache


def _box_mesh(name: str, texture_to_object: np.ndarray):
    """Mesh of the volume's box, in object space, so selection and bounds match the data."""
    corners = [(x, y, z) for z in (0.0, 1.0) for y in (0.0, 1.0) for x in (0.0, 1.0)]
    verts = [tuple((texture_to_object @ np.array([*c, 1.0]))[:3]) for c in corners]
    faces = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], faces)
    mesh.update()
    return mesh


def create_volume_object(collection, name: str, path: str, options: dict, tf_json: str = ""):
    """Read the volume (through the cache) and add a box-proxy object that renders it.

    Reading happens first, so a bad file raises before any data-block exists.
    """
    _key, volume = gpu_cache.data_cache().get(path, options)
    mesh = _box_mesh(name, volume.texture_to_object)
    try:
        obj = bpy.data.objects.new(name, mesh)
        obj.display_type = "BOUNDS"
        settings = obj.volray
        settings.is_volume = True
        settings.source_path = path
        settings.read_options = json.dumps(options, sort_keys=True)
        settings.tf_json = tf_json
        collection.objects.link(obj)
    except Exception:
        bpy.data.meshes.remove(mesh)
        raise
    return obj
