"""Undo and redo restore both the scene and the rendered image (issue 9, item 3).

Headless undo: ``bpy.ops.ed.undo_push`` records a step, ``bpy.ops.ed.undo`` / ``redo`` run under a window
context override (background mode has a window manager with one window). After an undo Blender rebuilds its
data from the undo memory, so Python references are fetched again by name. Renders are compared pixel for
pixel: jitter is seeded by the frame, so the same scene gives the same image exactly.
"""

import json

import bpy  # noqa: E402 (the tier conftest fails without it)
import numpy as np
import pytest

from volray.addon.io import tf_json

SIZE = 40


def _window_override():
    return bpy.context.temp_override(window=bpy.context.window_manager.windows[0])


def undo():
    with _window_override():
        assert bpy.ops.ed.undo() == {"FINISHED"}


def redo():
    with _window_override():
        assert bpy.ops.ed.redo() == {"FINISHED"}


def push(message):
    with _window_override():
        assert bpy.ops.ed.undo_push(message=message) == {"FINISHED"}


def write_volume(folder, name="blob"):
    n = 12
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n),) * 3, indexing="ij")
    data = np.clip(1.0 - np.sqrt(x**2 + y**2 + z**2), 0, 1).astype("<f4")
    data[:, :, : n // 3] *= 0.5  # asymmetric, so a wrong TF or transform shows
    (folder / f"{name}.raw").write_bytes(data.tobytes())
    path = folder / f"{name}.nhdr"
    path.write_text(f"NRRD0004\ntype: float\ndimension: 3\nsizes: {n} {n} {n}\nspacings: 0.1 0.1 0.1\n"
                    f"endian: little\nencoding: raw\ndata file: {name}.raw\n")
    return path


def tf_text(peak, colormap="viridis"):
    from volray.addon.core import transfer_function as tfm

    return tf_json.to_json(tfm.TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (1.0, peak)),
                                            colormap=colormap, ref_length=0.2, ref_unit="world"))


def setup_camera():
    from mathutils import Vector

    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    cam.location = (2.5, -2.5, 2.2)
    cam.rotation_euler = (Vector((0.55, 0.55, 0.55)) - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.render.engine = "VOLRAY"
    scene.render.resolution_x = scene.render.resolution_y = SIZE
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True


def render_array():
    """The engine's colour pass of one render ([H, W, 4], row 0 at the bottom)."""
    from volray.addon.blender import session

    state = session.current()
    state.capture_passes = True
    try:
        bpy.ops.render.render()
        assert not state.last_render.errors, state.last_render.errors
        return np.array(state.last_render.passes["color"], copy=True)
    finally:
        state.capture_passes = False
        state.last_render.passes.clear()


def render_exr(path):
    """Render to an EXR file and read it back with the independent OpenEXR package."""
    import OpenEXR

    scene = bpy.context.scene
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_mode = "RGBA"
    scene.render.image_settings.color_depth = "32"
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    with OpenEXR.File(str(path)) as f:
        return np.asarray(f.channels()["RGBA"].pixels, dtype=np.float32)[::-1].copy()


def _settings(obj):
    vr = obj.volray
    return {"source_path": vr.source_path, "tf_json": vr.tf_json, "mode": vr.mode, "read_options": vr.read_options,
            "matrix": [list(r) for r in obj.matrix_world]}


def test_undo_redo_an_import_restores_scene_and_image(volray, tmp_path):
    setup_camera()
    empty = render_exr(tmp_path / "empty.exr")
    assert empty[..., 3].max() == 0.0
    push("before import")
    path = write_volume(tmp_path)
    assert bpy.ops.volray.import_raw(filepath=str(path), use_relative_path=False) == {"FINISHED"}
    obj = bpy.data.objects["blob"]
    obj.volray.tf_json = tf_text(0.8)
    push("imported")
    imported = render_exr(tmp_path / "imported.exr")
    assert imported[..., 3].max() > 0.2
    saved = _settings(obj)

    undo()
    assert "blob" not in bpy.data.objects
    np.testing.assert_array_equal(render_exr(tmp_path / "undone.exr"), empty)

    redo()
    assert _settings(bpy.data.objects["blob"]) == saved
    np.testing.assert_array_equal(render_exr(tmp_path / "redone.exr"), imported)


def test_undo_redo_tf_edits_restore_tf_and_image(volray, tmp_path):
    from volray.addon.blender import objects

    setup_camera()
    obj = objects.create_volume_object(bpy.context.scene.collection, "Vol", str(write_volume(tmp_path)), {},
                                       tf_json=tf_text(0.3))
    push("tf A")
    image_a = render_array()
    obj.volray.tf_json = tf_text(0.9, "magma")
    push("tf B")
    image_b = render_array()
    obj.volray.mode = "mip"
    push("mode mip")
    image_c = render_array()
    assert np.abs(image_a - image_b).max() > 0.05 and np.abs(image_b - image_c).max() > 0.05

    undo()
    vr = bpy.data.objects["Vol"].volray
    assert vr.mode == "composite" and json.loads(vr.tf_json)["colormap"] == "magma"
    np.testing.assert_array_equal(render_array(), image_b)
    undo()
    assert json.loads(bpy.data.objects["Vol"].volray.tf_json)["opacity_points"][-1] == [1.0, 0.3]
    np.testing.assert_array_equal(render_array(), image_a)
    redo()
    redo()
    assert bpy.data.objects["Vol"].volray.mode == "mip"
    np.testing.assert_array_equal(render_array(), image_c)


def test_undo_redo_a_tf_node_edit_restores_the_image(volray, tmp_path):
    from volray.addon.blender import objects
    from volray.addon.blender import tf_tree as tf_nodes

    setup_camera()
    obj = objects.create_volume_object(bpy.context.scene.collection, "Vol", str(write_volume(tmp_path)), {})
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.volray.tf_tree_new() == {"FINISHED"}
    tree_name = obj.volray.tf_tree.name
    push("tree made")
    before = render_array()
    tf_before = tf_nodes.tree_tf(bpy.data.node_groups[tree_name])
    bpy.data.node_groups[tree_name].nodes["Window"].hi = 0.4
    push("window narrowed")
    narrowed = render_array()
    assert np.abs(narrowed - before).max() > 0.05

    undo()
    assert tf_nodes.tree_tf(bpy.data.node_groups[tree_name]) == tf_before
    np.testing.assert_array_equal(render_array(), before)
    redo()
    assert bpy.data.node_groups[tree_name].nodes["Window"].hi == pytest.approx(0.4)
    np.testing.assert_array_equal(render_array(), narrowed)


def test_undo_of_a_delete_brings_the_volume_back(volray, tmp_path):
    from volray.addon.blender import objects

    setup_camera()
    obj = objects.create_volume_object(bpy.context.scene.collection, "Vol", str(write_volume(tmp_path)), {},
                                       tf_json=tf_text(0.6))
    push("made")
    image = render_array()
    bpy.data.objects.remove(obj)
    push("deleted")
    assert render_array()[..., 3].max() == 0.0
    undo()
    np.testing.assert_array_equal(render_array(), image)
