"""Importing volumes into Blender: operators, the script function, drag-and-drop handlers, Volume objects,
persistence across save / reopen in a new process, sequences that follow the frame, and bad input that leaves
nothing behind.

VDB files come from three writers: OpenVDB's Python module (reader_samples), Blender's own C++ VDB writer
(``Volume.grids.save`` of a geometry-nodes volume) and, where the bpy module can bake it, Mantaflow's fluid cache.
"""

import json
import math
import os
import subprocess
import sys
import warnings
from pathlib import Path
from types import SimpleNamespace

import bpy  # noqa: E402 (the tier conftest fails without it)
import numpy as np
import pytest
import reader_samples as rs  # tests/support, on the path once tests/conftest.py ran

from volray.addon.io import tf_json

ROOT = Path(__file__).resolve().parents[2]
W, H = 40, 32
DATABLOCKS = ("objects", "meshes", "volumes", "images", "materials", "node_groups", "textures", "collections",
              "cameras")


def counts():
    return {name: len(getattr(bpy.data, name)) for name in DATABLOCKS}


def ramp_tf_json(hi=4.0):
    from volray.addon.core import transfer_function as tfm

    tf = tfm.TransferFunction(domain=(0.0, hi), opacity_points=((0.0, 0.0), (1.0, 0.9)),
                              color_points=((0.0, 0.9, 0.6, 0.3),), ref_length=1.0, ref_unit="world")
    return tf_json.to_json(tf)


def add_camera(target, distance=6.0):
    from mathutils import Vector

    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.clip_start = 0.05
    location = Vector(target) + Vector((0.6, -0.8, 0.45)).normalized() * distance
    cam.location = location
    cam.rotation_euler = (Vector(target) - location).to_track_quat("-Z", "Y").to_euler()
    scene.collection.objects.link(cam)
    scene.camera = cam
    scene.render.engine = "VOLRAY"
    scene.render.resolution_x, scene.render.resolution_y = W, H
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True
    settings = scene.render.image_settings
    settings.file_format, settings.color_mode, settings.color_depth = "OPEN_EXR", "RGBA", "32"
    scene.volray.jitter = False
    return cam


def render(path):
    from test_engine_render import read_exr_rgba

    from volray.addon.blender import session

    bpy.context.scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    assert not session.current().last_render.errors, session.current().last_render.errors
    return read_exr_rgba(path)


def box_world(obj):
    """World corners (min, max) of the texture box VolRay draws for an object."""
    from volray.addon.blender import scene_volumes

    loaded = scene_volumes.load_object(obj, np.array(obj.matrix_world))
    t2w = np.array(obj.matrix_world) @ loaded.volume.texture_to_object
    corners = np.array([t2w @ [x, y, z, 1.0] for x in (0, 1) for y in (0, 1) for z in (0, 1)])[:, :3]
    return corners.min(axis=0), corners.max(axis=0), loaded


def write_vdb_ones(path, shape_xyz=(6, 5, 4), voxel=0.25, value=1.0, offset=(0.0, 0.0, 0.0)):
    vdb = rs.openvdb_or_skip()
    grid = vdb.FloatGrid()
    grid.name = "density"
    grid.copyFromArray(np.full(shape_xyz, value, np.float32))
    transform = vdb.createLinearTransform(voxel)
    transform.postTranslate(offset)
    grid.transform = transform
    vdb.write(str(path), grid)
    return path


# --- operators, function, handlers -------------------------------------------------------------------------------


def test_raw_operator_makes_box_at_physical_extent(volray, tmp_path):
    array = rs.asymmetric(np.uint16)
    path = rs.write_raw(tmp_path, array, name="ct_5x3x2_uint16.raw")
    result = bpy.ops.volray.import_raw(filepath=str(path), spacing=rs.SPACING, origin=rs.ORIGIN)
    assert result == {"FINISHED"}
    obj = bpy.context.active_object
    assert obj.type == "MESH" and obj.volray.is_volume and obj.select_get()
    options = json.loads(obj.volray.read_options)
    assert options["raw_options"]["shape"] == [5, 3, 2] and options["raw_options"]["dtype"] == "u16"
    verts = np.array([v.co for v in obj.data.vertices])
    lo = np.array(rs.ORIGIN) - 0.5 * np.array(rs.SPACING)
    np.testing.assert_allclose(verts.min(axis=0), lo, atol=1e-5)
    np.testing.assert_allclose(verts.max(axis=0), lo + np.array(rs.SHAPE_XYZ) * rs.SPACING, atol=1e-5)
    lo_w, hi_w, loaded = box_world(obj)
    np.testing.assert_allclose(lo_w, lo, atol=1e-9)
    np.testing.assert_array_equal(loaded.volume.array, array)


def test_raw_nhdr_mhd_and_vdb_give_same_world_box(volray, tmp_path):
    array = rs.asymmetric(np.float32) + 1  # VDB: no voxel equal to the background, so every voxel is active
    paths = {"raw": rs.write_raw(tmp_path, array, name="a_5x3x2_float32.raw"),
             "nhdr": rs.write_nhdr(tmp_path, array), "mhd": rs.write_mhd(tmp_path, array),
             "vdb": rs.write_vdb(tmp_path, array)}
    boxes = {}
    for kind, path in paths.items():
        op = bpy.ops.volray.import_vdb if kind == "vdb" else bpy.ops.volray.import_raw
        extra = {"spacing": rs.SPACING, "origin": rs.ORIGIN} if kind == "raw" else {}
        assert op(filepath=str(path), **extra) == {"FINISHED"}
        obj = bpy.context.active_object
        assert obj.type == ("VOLUME" if kind == "vdb" else "MESH")
        lo, hi, loaded = box_world(obj)
        np.testing.assert_array_equal(loaded.volume.array, array)
        boxes[kind] = (lo, hi)
    for kind, (lo, hi) in boxes.items():
        np.testing.assert_allclose(lo, boxes["raw"][0], atol=1e-9, err_msg=kind)
        np.testing.assert_allclose(hi, boxes["raw"][1], atol=1e-9, err_msg=kind)


def test_side_panel_defaults_come_from_the_file_name(volray):
    from volray.operators.import_volume import VOLRAY_OT_import_raw

    op = SimpleNamespace(filepath="/d/head_256x128x64_int16_be_0.5x0.5x2.0.raw", hinted_path="", shape=(0, 0, 0),
                         dtype="AUTO", byte_order="AUTO", spacing=(0.0, 0.0, 0.0))
    assert VOLRAY_OT_import_raw.check(op, None) is True
    assert (op.shape, op.dtype, op.byte_order, op.spacing) == ((256, 128, 64), "i16", "big", (0.5, 0.5, 2.0))
    op.dtype = "u16"  # the user's edit survives choosing another file
    op.filepath = "/d/other_32x32x32_uint8.raw"
    VOLRAY_OT_import_raw.check(op, None)
    assert (op.shape, op.dtype, op.byte_order, op.spacing) == ((32, 32, 32), "u16", "AUTO", (0.0, 0.0, 0.0))
    assert VOLRAY_OT_import_raw.check(op, None) is False  # same file: nothing to redraw


def test_file_handlers_and_menus_registered(volray):
    handlers = {cls.bl_idname: cls for cls in bpy.types.FileHandler.__subclasses__()
                if cls.bl_idname.startswith("VOLRAY")}
    assert handlers["VOLRAY_FH_raw"].bl_import_operator == "volray.import_raw"
    assert handlers["VOLRAY_FH_vdb"].bl_import_operator == "volray.import_vdb"
    assert ".nhdr" in handlers["VOLRAY_FH_raw"].bl_file_extensions.split(";")
    assert handlers["VOLRAY_FH_vdb"].bl_file_extensions == ".vdb"
    view3d = SimpleNamespace(area=SimpleNamespace(type="VIEW_3D"))
    assert handlers["VOLRAY_FH_vdb"].poll_drop(view3d)
    assert not handlers["VOLRAY_FH_raw"].poll_drop(SimpleNamespace(area=SimpleNamespace(type="IMAGE_EDITOR")))
    for op in ("import_raw", "import_vdb", "volume_use_volray"):
        assert "UNDO" in getattr(bpy.types, f"VOLRAY_OT_{op}").bl_options
    drawn = [getattr(f, "__name__", "") for f in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()]
    assert "_menu_import" in drawn


def test_python_function_with_options_and_nan_warning(volray, tmp_path):
    from volray.addon.blender.importer import VolumeImportWarning, import_volume

    array = rs.asymmetric(np.float32)
    array[0, 1, 2] = np.nan
    array[1, 2, 4] = np.inf
    path = rs.write_raw(tmp_path, array, name="scan.dat.raw", endian="big")
    collection = bpy.data.collections.new("Volumes")
    bpy.context.scene.collection.children.link(collection)
    with pytest.warns(VolumeImportWarning, match="2 NaN/Inf voxels replaced with the smallest"):
        obj = import_volume(path, collection, raw_options={"shape": (5, 3, 2), "dtype": "float32",
                                                           "byte_order": "big", "spacing": rs.SPACING},
                            nonfinite="min", name="Scan")
    assert obj.name == "Scan" and obj.users_collection[0] is collection
    _lo, _hi, loaded = box_world(obj)
    expected = rs.asymmetric(np.float32)
    expected[0, 1, 2] = expected[1, 2, 4] = 0.0  # the smallest finite value
    np.testing.assert_array_equal(loaded.volume.array, expected)


def test_operator_reports_nan_count_as_warning(volray, tmp_path, capfd):
    array = np.ones((3, 4, 5), np.float32)
    array[1, 1, 1] = array[2, 3, 4] = np.nan
    array[0, 0, 0] = -np.inf
    path = rs.write_raw(tmp_path, array, name="nan_5x4x3_float32.raw")
    assert bpy.ops.volray.import_raw(filepath=str(path)) == {"FINISHED"}
    out = capfd.readouterr()
    assert "Warning" in out.out + out.err and "3 NaN/Inf voxels replaced with 0" in out.out + out.err


def test_vdb_import_renders_with_object_transform(volray, tmp_path):
    """Volume object data is in the grid's world space: matrix_world @ index_to_object places the voxels."""
    from test_engine_render import assert_close

    from volray.addon.blender.engine import camera_matrices
    from volray.addon.core.camera import pixel_rays, ray_box_intersect, world_rays_to_texture

    path = write_vdb_ones(tmp_path / "cube.vdb", offset=(0.3, -0.2, 0.1))
    assert bpy.ops.volray.import_vdb(filepath=str(path)) == {"FINISHED"}
    obj = bpy.context.active_object
    assert obj.type == "VOLUME" and obj.data.filepath == str(path) and not obj.volray.use_sequence
    obj.volray.tf_json = ramp_tf_json(hi=1.0)
    obj.location, obj.rotation_euler, obj.scale = (0.5, 0.2, -0.3), (0.3, -0.2, 0.6), (1.4, 0.9, 1.2)
    add_camera((1.0, 0.6, 0.2), distance=4.0)
    bpy.context.scene.volray.early_termination = 1.0
    bpy.context.view_layer.update()
    image = render(tmp_path / "vdb.exr")
    lo, hi, loaded = box_world(obj)
    t2w = np.array(obj.matrix_world) @ loaded.volume.texture_to_object
    view, projection = camera_matrices(bpy.context.evaluated_depsgraph_get(), bpy.context.scene.camera, W, H)
    t0, t1, hit = ray_box_intersect(*world_rays_to_texture(*pixel_rays(view, projection, W, H), t2w))
    alpha = np.where(hit, -np.expm1(math.log1p(-0.9) * (t1 - t0)), 0.0)
    expected = np.concatenate([alpha[..., None] * np.array((0.9, 0.6, 0.3)), alpha[..., None]], axis=-1)
    assert (expected[..., 3] > 0.1).sum() > 50
    assert_close(image, expected)


def test_level_set_becomes_isosurface(volray, tmp_path):
    vdb = rs.openvdb_or_skip()
    grid = vdb.createLevelSetSphere(radius=1.0, center=(0.0, 0.0, 0.0), voxelSize=0.1, halfWidth=3.0)
    grid.name = "surface"
    vdb.write(str(tmp_path / "sphere.vdb"), grid)
    assert bpy.ops.volray.import_vdb(filepath=str(tmp_path / "sphere.vdb")) == {"FINISHED"}
    obj = bpy.context.active_object
    assert obj.volray.mode == "iso" and obj.volray.isovalue == 0.0
    assert json.loads(obj.volray.read_options)["negate"] is True
    _lo, _hi, loaded = box_world(obj)
    assert loaded.volume.metadata["level_set"] and loaded.volume.array.max() > 0  # inside is positive now
    add_camera((0.0, 0.0, 0.0), distance=5.0)
    image = render(tmp_path / "iso.exr")
    hit = image[..., 3] > 0.5
    assert hit[H // 2, W // 2] and not hit[0, 0] and not hit[-1, -1]
    # The sphere of radius 1 seen from 5 units away covers about pi * (tan(asin(1/5)) / tan(fov/2))^2 / 4 of
    # the (W x H) image; the box around it (half-width 1.3) would cover far more.
    cam = bpy.context.scene.camera.data
    half = math.tan(cam.angle / 2)
    expected = math.pi * (math.tan(math.asin(1 / 5)) / half) ** 2 / 4 * W * W
    assert abs(hit.sum() - expected) < 0.2 * expected, (hit.sum(), expected)


# --- persistence -------------------------------------------------------------------------------------------------


def _reopen_and_render(blend, exr, frame=None):
    cmd = [sys.executable, str(ROOT / "tests" / "blender" / "open_and_render.py"), str(blend), str(exr)]
    if frame is not None:
        cmd.append(str(frame))
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    lines = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    assert done.returncode == 0 and lines, done.stderr[-3000:]
    return json.loads(lines[-1][len("RESULT "):])


@pytest.mark.parametrize("kind", ["raw_relative", "vdb_absolute"])
def test_save_reopen_in_new_process_renders_same_pixels(volray, tmp_path, kind):
    from scenes import smooth_random_volume
    from test_engine_render import read_exr_rgba

    data = tmp_path / "data"
    data.mkdir()
    values = smooth_random_volume((10, 12, 14))
    blend = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))  # saved first, so the import can store a // path
    if kind == "raw_relative":
        path = rs.write_raw(data, values, name="noise_14x12x10_float32.raw")
        bpy.ops.volray.import_raw(filepath=str(path), spacing=(0.1, 0.12, 0.15), use_relative_path=True)
    else:
        vdb = rs.openvdb_or_skip()
        grid = vdb.FloatGrid()
        grid.name = "density"
        grid.copyFromArray(np.ascontiguousarray(values.transpose(2, 1, 0)) + 0.01)
        grid.transform = vdb.createLinearTransform(0.12)
        path = data / "noise.vdb"
        vdb.write(str(path), grid)
        bpy.ops.volray.import_vdb(filepath=str(path), use_relative_path=False)
    obj = bpy.context.active_object
    stored = obj.volray.source_path
    assert stored.startswith("//") == (kind == "raw_relative")
    obj.volray.tf_json = ramp_tf_json(hi=1.0)
    obj.rotation_euler = (0.1, 0.2, 0.3)
    add_camera((0.8, 0.7, 0.7), distance=4.0)
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    before = render(tmp_path / "before.exr")
    assert before[..., 3].max() > 0.2
    assert os.path.getsize(blend) < 2_000_000  # no voxels in the .blend (the volume is 6.7 KB; this is a bound)

    result = _reopen_and_render(blend, tmp_path / "after.exr")
    assert not result["error"], result
    assert result["objects"][obj.name]["source_path"] == stored
    np.testing.assert_array_equal(read_exr_rgba(tmp_path / "after.exr"), before)

    # The file gone: a clear message naming the path and the fix; the object stays in the .blend.
    path.rename(path.with_suffix(".moved"))
    result = _reopen_and_render(blend, tmp_path / "gone.exr")
    assert str(path) in result["error"] and "source path" in result["error"], result
    assert obj.name in result["objects"] and not (tmp_path / "gone.exr").exists()


# --- sequences ---------------------------------------------------------------------------------------------------


@pytest.fixture
def counting_reader(monkeypatch):
    """Route the data cache through a reader that records every file it reads."""
    from volray.addon.blender import session
    from volray.addon.io.data_cache import DataCache
    from volray.addon.io.formats import read_volume

    reads = []

    def counting(path, **options):
        reads.append(Path(path).name)
        return read_volume(path, **options)

    monkeypatch.setattr(session.current().resources, "data_cache", DataCache(counting))
    return reads


@pytest.mark.parametrize("kind", ["vdb", "raw"])
def test_sequence_follows_frame_and_reads_only_that_frame(volray, tmp_path, counting_reader, kind):
    for frame, value in ((1, 0.5), (2, 1.5), (3, 3.0)):
        if kind == "vdb":
            write_vdb_ones(tmp_path / f"smoke_{frame:04d}.vdb", value=value)
        else:
            rs.write_raw(tmp_path, np.full((4, 5, 6), value, np.float32), name=f"ct_6x5x4_float32_{frame:04d}.raw")
    first = tmp_path / ("smoke_0001.vdb" if kind == "vdb" else "ct_6x5x4_float32_0001.raw")
    scene = bpy.context.scene
    scene.frame_set(1)
    if kind == "vdb":  # the VDB import detects the sequence itself
        assert bpy.ops.volray.import_vdb(filepath=str(first)) == {"FINISHED"}
    else:
        assert bpy.ops.volray.import_raw(filepath=str(first), use_sequence=True, spacing=(0.25, 0.25, 0.25)) \
            == {"FINISHED"}
    obj = bpy.context.active_object
    assert obj.volray.use_sequence and obj.volray.frame_offset == 0
    assert counting_reader == [first.name]  # the import read one frame: the current one
    obj.volray.tf_json = ramp_tf_json(hi=4.0)
    add_camera((0.7, 0.6, 0.5), distance=4.0)
    images = {}
    for frame in (1, 2):
        scene.frame_set(frame)
        images[frame] = render(tmp_path / f"f{frame}.exr")
    assert counting_reader == [first.name, first.name.replace("0001", "0002")]  # frame 3 never read
    assert images[2][..., 3].max() > images[1][..., 3].max() + 0.05  # denser frame, more opaque
    scene.frame_set(9)  # past the end: hold the last file
    render(tmp_path / "f9.exr")
    assert counting_reader[-1] == first.name.replace("0001", "0003") and len(counting_reader) == 3
    if kind == "vdb":  # Blender's own Volume shows the same file at the same frame
        vol = obj.data
        assert vol.is_sequence and vol.frame_duration == 3
        scene.frame_set(2)
        evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
        evaluated.grids.load()
        assert Path(evaluated.grids.frame_filepath).name == "smoke_0002.vdb"


def test_switch_blender_volume_object_to_volray(volray, tmp_path, counting_reader):
    """Blender's own VDB import (a Volume object, a detected sequence) switched to VolRay by the operator."""
    for frame in (1, 2, 3):
        write_vdb_ones(tmp_path / f"fluid_data_{frame:04d}.vdb", value=frame)
    bpy.ops.object.volume_import(filepath=str(tmp_path / "fluid_data_0001.vdb"), directory=str(tmp_path),
                                 files=[{"name": f"fluid_data_{f:04d}.vdb"} for f in (1, 2, 3)])
    obj = bpy.context.active_object
    assert obj.type == "VOLUME" and obj.data.is_sequence and not obj.volray.is_volume
    obj.data.frame_start = 11  # the cache starts at scene frame 11
    obj.data.sequence_mode = "REPEAT"
    before = counts()
    with bpy.context.temp_override(active_object=obj, object=obj, selected_objects=[obj]):
        assert bpy.ops.volray.volume_use_volray() == {"FINISHED"}
    assert counts() == before
    vr = obj.volray
    assert vr.is_volume and vr.use_sequence and vr.source_path == obj.data.filepath
    assert (vr.frame_offset, vr.frame_mode) == (-10, "repeat")
    scene = bpy.context.scene
    for frame in (11, 12, 13, 14, 20):
        scene.frame_set(frame)
        blender_file = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
        blender_file.grids.load()
        _lo, _hi, loaded = box_world(obj)
        assert Path(loaded.volume.source).name == Path(blender_file.grids.frame_filepath).name, frame


def test_switch_refuses_volume_without_file(volray):
    obj = bpy.data.objects.new("Empty Volume", bpy.data.volumes.new("Empty Volume"))
    bpy.context.scene.collection.objects.link(obj)
    with bpy.context.temp_override(active_object=obj, object=obj, selected_objects=[obj]):
        with pytest.raises(RuntimeError, match="has no file"):
            bpy.ops.volray.volume_use_volray()
    assert not obj.volray.is_volume


# --- VDB written by Blender itself (and by Mantaflow where it can bake) ------------------------------------------


def test_vdb_written_by_blender_geometry_nodes(volray, tmp_path):
    """Blender's C++ VDB writer (Volume.grids.save of a Volume Cube): density = x + 10 y + 100 z at voxel centres."""
    tree = bpy.data.node_groups.new("VolGen", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    cube, pos = tree.nodes.new("GeometryNodeVolumeCube"), tree.nodes.new("GeometryNodeInputPosition")
    dot, out = tree.nodes.new("ShaderNodeVectorMath"), tree.nodes.new("NodeGroupOutput")
    dot.operation = "DOT_PRODUCT"
    dot.inputs[1].default_value = (1.0, 10.0, 100.0)
    tree.links.new(pos.outputs[0], dot.inputs[0])
    tree.links.new(dot.outputs["Value"], cube.inputs["Density"])
    tree.links.new(cube.outputs[0], out.inputs[0])
    lo, hi, res = (-1.0, 0.5, 0.25), (3.0, 2.0, 1.25), (8, 4, 3)
    cube.inputs["Min"].default_value, cube.inputs["Max"].default_value = lo, hi
    for axis, n in zip("XYZ", res, strict=True):
        cube.inputs[f"Resolution {axis}"].default_value = n
    gen = bpy.data.objects.new("Gen", bpy.data.volumes.new("Gen"))
    bpy.context.scene.collection.objects.link(gen)
    gen.modifiers.new("GN", "NODES").node_group = tree
    path = tmp_path / "blender_written.vdb"
    assert gen.evaluated_get(bpy.context.evaluated_depsgraph_get()).data.grids.save(str(path))

    assert bpy.ops.volray.import_vdb(filepath=str(path)) == {"FINISHED"}
    obj = bpy.context.active_object
    obj.location = (5.0, 0.0, -2.0)
    bpy.context.view_layer.update()
    _blo, _bhi, loaded = box_world(obj)
    volume = loaded.volume
    assert volume.shape_xyz == res
    index = np.stack(np.meshgrid(*[np.arange(n) for n in volume.array.shape], indexing="ij")[::-1], -1)  # i, j, k
    world = np.einsum("ab,...b->...a", (np.array(obj.matrix_world) @ volume.index_to_object)[:3, :3], index)
    world += (np.array(obj.matrix_world) @ volume.index_to_object)[:3, 3]
    local = world - np.array(obj.location)
    np.testing.assert_allclose(volume.array, local @ [1.0, 10.0, 100.0], rtol=0, atol=1e-4)
    np.testing.assert_allclose(local[0, 0, 0], lo, atol=1e-6)  # first voxel centre on Min, last on Max
    np.testing.assert_allclose(local[-1, -1, -1], hi, atol=1e-6)


FLUID_SCRIPT = r"""
import bpy, json, sys
cache = sys.argv[-1]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.mesh.primitive_cube_add(size=2, location=(1.0, 2.0, 0.5))
dom = bpy.context.active_object
dom.scale = (1.5, 1.0, 1.0)
bpy.ops.object.transform_apply(location=False, rotation=False, scale=True)
m = dom.modifiers.new("Fluid", "FLUID"); m.fluid_type = "DOMAIN"
ds = m.domain_settings
ds.domain_type, ds.resolution_max = "GAS", 16
ds.cache_directory, ds.cache_type, ds.cache_data_format = cache, "ALL", "OPENVDB"
ds.cache_frame_start, ds.cache_frame_end = 1, 2
bpy.ops.mesh.primitive_uv_sphere_add(radius=0.4, location=(1.0, 2.0, 0.0))
flow = bpy.context.active_object.modifiers.new("Fluid", "FLUID"); flow.fluid_type = "FLOW"
flow.flow_settings.flow_type, flow.flow_settings.flow_behavior = "SMOKE", "INFLOW"
with bpy.context.temp_override(object=dom, active_object=dom):
    bpy.ops.fluid.bake_all()
corners = [list(dom.matrix_world @ __import__("mathutils").Vector(c)) for c in dom.bound_box]
print("DOMAIN " + json.dumps(corners))
"""


def test_vdb_from_blender_fluid_cache(volray, tmp_path):
    """Mantaflow's cache, baked headless in a subprocess (it aborts the process when it fails)."""
    cache = tmp_path / "cache"
    done = subprocess.run([sys.executable, "-c", FLUID_SCRIPT, str(cache)], capture_output=True, text=True,
                          timeout=120)
    files = sorted((cache / "data").glob("*.vdb")) if (cache / "data").is_dir() else []
    domain = [line for line in done.stdout.splitlines() if line.startswith("DOMAIN ")]
    if not files or not domain:
        reason = next((line for line in (done.stdout + done.stderr).splitlines() if "Error" in line), "no cache")
        pytest.skip(f"Mantaflow cannot bake in this bpy module (known since Blender 4.2: {reason.strip()}); "
                    "Blender-written VDB is covered by test_vdb_written_by_blender_geometry_nodes")
    corners = np.array(json.loads(domain[-1][len("DOMAIN "):]))
    assert bpy.ops.volray.import_vdb(filepath=str(files[-1])) == {"FINISHED"}
    obj = bpy.context.active_object
    lo, hi, loaded = box_world(obj)
    assert loaded.volume.metadata["grid"] == "density" and loaded.volume.array.max() > 0
    voxel = (corners.max(0) - corners.min(0)).max() / 16
    assert np.all(lo >= corners.min(0) - voxel) and np.all(hi <= corners.max(0) + voxel), (lo, hi, corners)


# --- bad input ---------------------------------------------------------------------------------------------------


def _bad_cases(tmp_path):
    vdb = rs.openvdb_or_skip()
    good = write_vdb_ones(tmp_path / "good.vdb")
    data = good.read_bytes()
    (tmp_path / "truncated.vdb").write_bytes(data[: len(data) // 2])
    (tmp_path / "corrupt.vdb").write_bytes(bytes(np.random.default_rng(1).integers(0, 256, 4096, np.uint8)))
    empty = vdb.FloatGrid()
    empty.name = "density"
    vdb.write(str(tmp_path / "empty.vdb"), empty)
    (tmp_path / "small_8x8x8_uint8.raw").write_bytes(b"\0" * 500)
    (tmp_path / "v_4x4x4_uint8.raw").write_bytes(b"\0" * 64)
    (tmp_path / "noname.raw").write_bytes(b"\0" * 64)
    raw_op, vdb_op = "import_raw", "import_vdb"
    return {
        "size mismatch": (raw_op, {"filepath": str(tmp_path / "small_8x8x8_uint8.raw")}, "512 bytes"),
        "zero dims": (raw_op, {"filepath": str(tmp_path / "v_4x4x4_uint8.raw"), "shape": (4, 0, 4)}, ">= 1"),
        "negative dims": (raw_op, {"filepath": str(tmp_path / "v_4x4x4_uint8.raw"), "shape": (-4, 4, 4)}, ">= 1"),
        "no layout": (raw_op, {"filepath": str(tmp_path / "noname.raw")}, "dimensions and voxel type"),
        "missing file": (raw_op, {"filepath": str(tmp_path / "absent_4x4x4_uint8.raw")}, "absent_4x4x4"),
        "directory": (raw_op, {"filepath": str(tmp_path)}, str(tmp_path.name)),
        "truncated vdb": (vdb_op, {"filepath": str(tmp_path / "truncated.vdb")}, "truncated or corrupt"),
        "corrupt vdb": (vdb_op, {"filepath": str(tmp_path / "corrupt.vdb")}, "not a VDB file"),
        "empty grid": (vdb_op, {"filepath": str(tmp_path / "empty.vdb")}, "empty|no grid"),
        "missing grid": (vdb_op, {"filepath": str(good), "grid": "temperature"}, "no grid named 'temperature'"),
        "over budget": (vdb_op, {"filepath": str(good), "memory_budget_mib": 1}, None),
        "missing vdb": (vdb_op, {"filepath": str(tmp_path / "gone.vdb")}, "gone.vdb"),
    }


BAD_NAMES = ["size mismatch", "zero dims", "negative dims", "no layout", "missing file", "directory",
             "truncated vdb", "corrupt vdb", "empty grid", "missing grid", "missing vdb"]


@pytest.mark.parametrize("case", BAD_NAMES)
def test_bad_input_cancels_and_leaves_nothing(volray, tmp_path, case):
    op, kwargs, message = _bad_cases(tmp_path)[case]
    before = counts()
    with pytest.raises(RuntimeError, match=message) as info:
        getattr(bpy.ops.volray, op)(**kwargs)
    assert "VolRay import failed" in str(info.value)
    assert counts() == before


def test_bad_input_operator_returns_cancelled(volray, tmp_path):
    """The operator's own return value (bpy.ops turns the ERROR report into an exception and hides it)."""
    from volray.operators.import_volume import VOLRAY_OT_import_raw

    (tmp_path / "small_8x8x8_uint8.raw").write_bytes(b"\0" * 500)
    reports = []
    op = SimpleNamespace(filepath=str(tmp_path / "small_8x8x8_uint8.raw"), files=[], directory="", nonfinite="zero",
                         use_sequence=False, frame_offset=0, frame_mode="extend", use_relative_path=False,
                         shape=(0, 0, 0), dtype="AUTO", byte_order="AUTO", header_bytes=0, spacing=(0, 0, 0),
                         origin=(0, 0, 0), report=lambda level, text: reports.append((level, text)))
    op._paths = lambda: VOLRAY_OT_import_raw._paths(op)
    op._read_kwargs = lambda path: VOLRAY_OT_import_raw._read_kwargs(op, path)
    op._import_kwargs = lambda path: VOLRAY_OT_import_raw._import_kwargs(op, path)
    op._step = lambda context, job, seconds: VOLRAY_OT_import_raw._step(op, context, job, seconds)
    before = counts()
    assert VOLRAY_OT_import_raw.execute(op, bpy.context) == {"CANCELLED"}
    assert reports and reports[0][0] == {"ERROR"} and "expected 8*8*8*1 = 512 bytes" in reports[0][1]
    assert counts() == before


def test_python_function_options_that_do_not_fit_the_file_are_refused_before_anything_is_made(volray, tmp_path):
    """A TF that is not JSON, a DICOM series for a raw file, raw options that are not a mapping, no path at all:
    each is refused at the call, naming what was wrong, and nothing is made (QA found these accepted or answered
    with a Python error)."""
    from volray.addon.blender.importer import import_volume
    from volray.addon.io.errors import VolumeReadError

    (tmp_path / "v.raw").write_bytes(b"\0" * 64)
    raw = {"shape": (4, 4, 4), "dtype": "u8"}
    before = counts()
    with pytest.raises(VolumeReadError, match="tf_json: .*not valid JSON|tf_json: "):
        import_volume(tmp_path / "v.raw", raw_options=raw, tf_json="{not json")
    with pytest.raises(VolumeReadError, match="only DICOM series have a series UID"):
        import_volume(tmp_path / "v.raw", raw_options=raw, series="1.2.3")
    with pytest.raises(VolumeReadError, match="raw_options must be a mapping"):
        import_volume(tmp_path / "v.raw", raw_options="4,4,4")
    with pytest.raises(VolumeReadError, match="no file given"):
        import_volume("")
    assert counts() == before


def test_a_relative_path_asked_for_an_unsaved_blend_is_said_to_be_absolute(volray, tmp_path):
    from volray.addon.blender.importer import VolumeImportWarning, import_volume

    assert not bpy.data.filepath
    (tmp_path / "v.raw").write_bytes(b"\0" * 64)
    with pytest.warns(VolumeImportWarning, match="a relative path needs a saved .blend; the absolute path is kept"):
        obj = import_volume(tmp_path / "v.raw", raw_options={"shape": (4, 4, 4), "dtype": "u8"}, relative_path=True)
    assert obj.volray.source_path == str(tmp_path / "v.raw")
    bpy.data.objects.remove(obj)


def test_python_function_bad_input_raises_and_leaves_nothing(volray, tmp_path):
    from volray.addon.blender.importer import import_volume
    from volray.addon.io.errors import VolumeReadError

    (tmp_path / "v.raw").write_bytes(b"\0" * 64)
    good = write_vdb_ones(tmp_path / "good.vdb")
    before = counts()
    with pytest.raises(VolumeReadError, match="unsupported voxel type 'complex64'"):
        import_volume(tmp_path / "v.raw", raw_options={"shape": (4, 4, 4), "dtype": "complex64"})
    with pytest.raises(VolumeReadError, match="over the memory budget"):
        import_volume(good, memory_budget_bytes=100)
    with pytest.raises(VolumeReadError, match="unknown raw option"):
        import_volume(tmp_path / "v.raw", raw_options={"shape": (4, 4, 4), "dtype": "u8", "shpae": 1})
    with pytest.raises(VolumeReadError, match="no frame number|no files match"):
        import_volume(tmp_path / "v.raw", raw_options={"shape": (4, 4, 4), "dtype": "u8"}, sequence=True)
    assert counts() == before
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a clean file gives no warning
        obj = import_volume(tmp_path / "v.raw", raw_options={"shape": (4, 4, 4), "dtype": "u8"})
    assert counts()["objects"] == before["objects"] + 1 and obj.volray.is_volume
