"""Creates VolRay objects (bpy glue). Either the whole object is made or nothing is.

Two kinds, both carrying the VolRay settings (``obj.volray``) and never the voxels:

* a **box proxy** (raw, NRRD, MetaImage): a mesh object whose six faces are the volume's box in object space,
  so its bounds, selection and snapping show the physical extent (spacing, origin and direction from the file);
  the object itself starts at the identity transform, so object space is the file's physical space;
* a **Volume object** (OpenVDB): Blender's own Volume data-block pointing at the same file, so Blender shows its
  bounds and preview. Volume object data lives in the grid's world space, which is what the VDB reader's
  ``index_to_object`` maps to, so ``matrix_world @ index_to_object`` places the voxels for either kind.
"""

from __future__ import annotations

import json

import bpy
import numpy as np

from . import session


def _box_mesh(name: str, texture_to_object: np.ndarray):
    """Mesh of the volume's box, in object space, so selection and bounds match the data."""
    corners = [(x, y, z) for z in (0.0, 1.0) for y in (0.0, 1.0) for x in (0.0, 1.0)]
    verts = [tuple((texture_to_object @ np.array([*c, 1.0]))[:3]) for c in corners]
    faces = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    if np.linalg.det(texture_to_object[:3, :3]) < 0:  # a mirroring direction matrix (LPS ...): keep normals out
        faces = [tuple(reversed(f)) for f in faces]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], faces)
    mesh.update()
    return mesh


#: ID property with the isovalue at full precision: Blender's FloatProperty is float32, which cannot hold a value
#: such as 2^30 + 30 (int32 data near 2^30). Used while ``volray.isovalue`` still shows its float32 rounding.
PRECISE_ISOVALUE = "volray_isovalue_f64"


def set_isovalue(obj, value: float) -> None:
    """Set an object's isovalue (data units) keeping its full precision beside the float32 property."""
    obj.volray.isovalue = float(value)
    obj[PRECISE_ISOVALUE] = float(value)


def isovalue_of(obj) -> float:
    """The isovalue to draw: the precise one, unless the float32 property was changed since (in the UI).

    The property is compared with what it holds for the precise value (``_as_property``), so its own rounding, and
    its clamp to float32's range (float64 data beyond it), count as unchanged.
    """
    shown = float(obj.volray.isovalue)
    precise = obj.get(PRECISE_ISOVALUE)
    if precise is not None and _as_property(precise) == np.float32(shown):
        return float(precise)
    return shown


def _as_property(value: float) -> np.float32:
    """The float32 a FloatProperty holds after ``= value``: rounded, and clamped into float32's finite range."""
    limit = float(np.finfo(np.float32).max)
    return np.float32(min(max(float(value), -limit), limit))


def apply_settings(obj, source_path: str, options: dict, tf_json: str = "", **settings) -> None:
    """Fill ``obj.volray``: source path, read options (JSON), TF and any other VolRay object setting by name."""
    vr = obj.volray
    vr.source_path = source_path
    vr.read_options = json.dumps(options, sort_keys=True)
    vr.tf_json = tf_json
    for name, value in settings.items():
        if name == "isovalue":
            set_isovalue(obj, value)
        else:
            setattr(vr, name, value)
    vr.is_volume = True


def _link(collection, obj, cleanup):
    try:
        collection.objects.link(obj)
    except Exception:
        bpy.data.objects.remove(obj)
        cleanup()
        raise
    return obj


def create_volume_object(collection, name: str, path: str, options: dict, tf_json: str = "", *, volume=None,
                         read_path: str | None = None, **settings):
    """Add a box-proxy object that renders a raw / NRRD / MetaImage volume.

    Parameters
    ----------
    collection : bpy.types.Collection
    name : str
    path : str
        Stored as the object's source path (absolute, ``//``-relative, or a sequence member / pattern).
    options : dict
        Keyword arguments of ``readers.read_volume`` (stored as JSON).
    tf_json : str
        Transfer function JSON; empty for the default ramp over the data's range.
    volume : LoadedVolume, optional
        The already-read data; otherwise ``read_path`` (default: ``path`` made absolute) is read through the
        data cache first, so a bad file raises before any data-block exists.
    **settings
        Other ``VolRayObjectSettings`` values (``mode``, ``isovalue``, ``use_sequence``, ``frame_offset`` ...).
    """
    if volume is None:
        _key, volume = session.current().resources.data_cache.get(read_path or bpy.path.abspath(path), options)
    mesh = _box_mesh(name, volume.texture_to_object)
    try:
        obj = bpy.data.objects.new(name, mesh)
    except Exception:
        bpy.data.meshes.remove(mesh)
        raise

    def cleanup():
        bpy.data.meshes.remove(mesh)

    try:
        obj.display_type = "BOUNDS"
        apply_settings(obj, path, options, tf_json, **settings)
    except Exception:
        bpy.data.objects.remove(obj)
        cleanup()
        raise
    return _link(collection, obj, cleanup)


def create_vdb_object(collection, name: str, path: str, options: dict, tf_json: str = "", *,
                      volume_filepath: str | None = None, blender_sequence: dict | None = None, **settings):
    """Add Blender's own Volume object for a ``.vdb`` file, carrying the VolRay settings.

    The caller has read the file already (errors come before any data-block). ``volume_filepath`` is what the
    Volume data-block points at (default ``path``; for a sequence, a member file, since Blender replaces its
    digits); ``blender_sequence`` holds ``frame_start``, ``frame_duration``, ``frame_offset`` and
    ``sequence_mode`` for a sequence (see ``sequences.blender_volume_sequence``).
    """
    data = bpy.data.volumes.new(name)

    def cleanup():
        bpy.data.volumes.remove(data)

    try:
        data.filepath = volume_filepath or path
        if blender_sequence:
            data.is_sequence = True
            for key, value in blender_sequence.items():
                setattr(data, key, value)
        obj = bpy.data.objects.new(name, data)
    except Exception:
        cleanup()
        raise
    try:
        apply_settings(obj, path, options, tf_json, **settings)
    except Exception:
        bpy.data.objects.remove(obj)
        cleanup()
        raise
    return _link(collection, obj, cleanup)
