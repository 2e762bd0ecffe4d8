"""Multi-channel volumes and label maps made through the object panel's properties (issue 16), rendered through the
VOLRAY engine to EXR files and read back.

* Two uniform channels (two files) with constant TFs: ``alpha = 1 - exp(-(k1 + k2) chord)``, ``rgb = alpha (k1 C1 +
  k2 C2) / (k1 + k2)`` per pixel (the tolerances of ``test_engine_render``: 2e-5, 2e-3 on the silhouette).
* A label map coloured by a 3D Slicer table, seen by an orthographic camera along z through labels that vary in x
  only: every ray crosses one label, so a pixel is ``colour * (1 - (1 - opacity)^depth)`` (depth in voxels), and
  the value missing from the table is magenta at opacity 0.5 and listed in the render warnings.
* Channels of different shapes and a malformed table are errors that change nothing; a saved .blend reloads and
  renders the same image.
"""

import math
from types import SimpleNamespace

import bpy  # noqa: E402 (the tier conftest fails without it)
import numpy as np
import pytest
from test_engine_render import (
    H,
    W,
    assert_close,
    camera_rays_in_box,
    configure_exr_render,
    read_exr_rgba,
    render_to_exr,
    setup_scene,
)

from volray.addon.core import transfer_function as tfm
from volray.addon.io import tf_json

A1, A2 = 0.3, 0.55  # opacities per world unit
C1, C2 = (1.0, 0.2, 0.1), (0.1, 0.3, 1.0)
SLICER_TABLE = "# Slicer colour table\n0 Background 0 0 0 0\n1 liver 255 128 0 204\n2 vessel 0 64 255 128\n"


def write_nrrd(folder, array, name, spacing=(1.0, 1.0, 1.0)):
    nz, ny, nx = array.shape
    kind = {np.dtype("f4"): "float", np.dtype("u1"): "uint8"}[array.dtype]
    (folder / f"{name}.raw").write_bytes(np.ascontiguousarray(array).tobytes())
    (folder / f"{name}.nhdr").write_text(
        f"NRRD0004\ntype: {kind}\ndimension: 3\nsizes: {nx} {ny} {nz}\nspacings: {spacing[0]} {spacing[1]} "
        f"{spacing[2]}\nendian: little\nencoding: raw\ndata file: {name}.raw\n")
    return folder / f"{name}.nhdr"


def constant_tf(colour, alpha):
    tf = tfm.TransferFunction(domain=(0.0, 2.0), opacity_points=((0.0, alpha),), color_points=((0.0, *colour),),
                              ref_length=1.0, ref_unit="world")
    return tf_json.to_json(tf)


def two_channel_object(tmp_path):
    """The engine test's box (5 x 6 x 7 ones) with a second file of the same shape as channel 2, via properties."""
    scene, obj = setup_scene(tmp_path, (4.0, -5.0, 3.0), (1.4, 0.7, 1.0))
    other = write_nrrd(tmp_path, np.full((5, 6, 7), 0.5, np.float32), "second", spacing=(0.3, 0.25, 0.4))
    channels = obj.volray.mixture.channels
    first, second = channels.add(), channels.add()
    first.name, first.tf_json = "first", constant_tf(C1, A1)
    second.name, second.source_path, second.tf_json = "second", str(other), constant_tf(C2, A2)
    obj.volray.tf_json = ""  # the object's own TF is not used once it has channels
    return scene, obj


def mixture_closed_form(scene, obj):
    rays = camera_rays_in_box(scene, obj)
    k1, k2 = -math.log1p(-A1), -math.log1p(-A2)
    alpha = np.where(rays.hit, -np.expm1(-(k1 + k2) * (rays.t1 - rays.t0)), 0.0)[..., None]
    return np.concatenate([alpha * (k1 * np.array(C1) + k2 * np.array(C2)) / (k1 + k2), alpha], axis=-1)


def test_two_channels_from_the_panel_give_the_closed_form_of_their_sum(volray, tmp_path):
    scene, obj = two_channel_object(tmp_path)
    image, stats = render_to_exr(scene, tmp_path / "mix.exr")
    expected = mixture_closed_form(scene, obj)
    assert (expected[..., 3] > 0.1).sum() > 100
    assert_close(image, expected)
    assert not stats.get("warnings")
    obj.volray.mixture.channels[1].visible = False  # one channel left: the plain scalar path, channel 1's TF
    alone, _ = render_to_exr(scene, tmp_path / "alone.exr")
    assert alone[..., 3].max() < image[..., 3].max() - 0.05


def test_channel_window_replaces_the_tf_window(volray, tmp_path):
    scene, obj = two_channel_object(tmp_path)
    second = obj.volray.mixture.channels[1]
    second.tf_json = tf_json.to_json(tfm.TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (1.0, A2)),
                                                          color_points=((0.0, *C2),), ref_length=1.0,
                                                          ref_unit="world"))
    second.use_window, second.window_min, second.window_max = True, -1.0, 0.5  # 0.5 is its window's top: A2
    image, _ = render_to_exr(scene, tmp_path / "window.exr")
    assert_close(image, mixture_closed_form(scene, obj))
    # Animatable: the window's top keyframed from 0.5 (value 0.5 at the top: A2) to 4 (value 0.5 near the bottom).
    path = "volray.mixture.channels[1].window_max"
    obj.keyframe_insert(path, frame=1)
    second.window_max = 4.0
    obj.keyframe_insert(path, frame=3)
    scene.frame_set(1)
    first, _ = render_to_exr(scene, tmp_path / "f1.exr")
    scene.frame_set(3)
    last, _ = render_to_exr(scene, tmp_path / "f3.exr")
    np.testing.assert_array_equal(first, image)
    assert last[..., 3].max() < first[..., 3].max() - 0.05


def label_scene(tmp_path, table_text=SLICER_TABLE):
    """Labels 1 | 2 | 9 in x thirds of an 9 x 6 x 4 volume (spacing 1), an orthographic camera looking down z."""
    from mathutils import Vector

    from volray.addon.blender import objects
    from volray.addon.blender.mixture_setup import fill_label_table
    from volray.addon.io.color_tables import parse_color_table

    labels = np.empty((4, 6, 9), np.uint8)
    labels[..., :3], labels[..., 3:6], labels[..., 6:] = 1, 2, 9
    path = write_nrrd(tmp_path, labels, "labels")
    scene = bpy.context.scene
    obj = objects.create_volume_object(scene.collection, "Labels", str(path), {})
    m = obj.volray.mixture
    m.label_map = True
    fill_label_table(m, parse_color_table(table_text, "seg.ctbl"), "seg.ctbl")
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.type, cam.data.ortho_scale, cam.data.clip_start = "ORTHO", 12.0, 0.05
    cam.location = (4.0, 2.5, 12.0)
    cam.rotation_euler = Vector((0.0, 0.0, -1.0)).to_track_quat("-Z", "Y").to_euler()
    scene.collection.objects.link(cam)
    scene.camera = cam
    configure_exr_render(scene)
    return scene, obj


def label_closed_form(scene, obj, rows):
    """Per pixel ``(rgba, index x)``: the label of the ray's column, ``alpha = 1 - (1 - opacity)^4`` (4 voxels)."""
    rays = camera_rays_in_box(scene, obj)
    hit = rays.hit
    x = rays.o_tex[..., 0] * 9.0  # index coordinate + 0.5 of the ray (it runs along z)
    label = np.where(x < 3, 1, np.where(x < 6, 2, 9))
    expected = np.zeros((H, W, 4))
    for value, (colour, opacity) in rows.items():
        alpha = 1.0 - (1.0 - opacity) ** 4
        where = hit & (label == value)
        expected[where] = [*(alpha * np.array(colour)), alpha]
    inner = np.min(np.abs(x[..., None] - np.array([3.0, 6.0])), axis=-1) > 0.05  # not on a label boundary
    return expected, inner & hit


def test_label_map_renders_the_table_colours_and_the_fallback(volray, tmp_path):
    from volray.addon.core.labels import FALLBACK_COLOUR, FALLBACK_OPACITY, srgb_to_linear

    scene, obj = label_scene(tmp_path)
    image, stats = render_to_exr(scene, tmp_path / "labels.exr")
    rows = {1: (srgb_to_linear([1.0, 128 / 255, 0.0]), 204 / 255), 2: (srgb_to_linear([0.0, 64 / 255, 1.0]),
                                                                       128 / 255),
            9: (FALLBACK_COLOUR, FALLBACK_OPACITY)}
    expected, inner = label_closed_form(scene, obj, rows)
    assert inner.sum() > 200
    np.testing.assert_allclose(image[inner], expected[inner], atol=2e-5)
    assert any("no colour table entry" in w and "9" in w.split(":")[-1] for w in stats["warnings"]), stats
    obj.volray.mixture.labels[2].visible = False  # vessel hidden: transparent
    hidden, _ = render_to_exr(scene, tmp_path / "hidden.exr")
    vessel = inner & (expected[..., 2] > 0.5) & (expected[..., 0] < 0.01)
    assert vessel.sum() > 20 and np.abs(hidden[vessel]).max() == 0.0


def test_label_map_over_a_scalar_channel_and_mode_errors(volray, tmp_path):
    from volray.addon.blender import session

    scene, obj = label_scene(tmp_path)
    scalar = write_nrrd(tmp_path, np.ones((4, 6, 9), np.float32), "scalar")
    m = obj.volray.mixture
    for name, path in (("labels", ""), ("scalar", str(scalar))):
        channel = m.channels.add()
        channel.name, channel.source_path = name, path
    m.channels[1].tf_json = constant_tf(C2, A2)
    m.label_channel = 1
    with_scalar, _ = render_to_exr(scene, tmp_path / "a.exr")
    m.label_over_scalar = False
    alone, _ = render_to_exr(scene, tmp_path / "b.exr")
    assert with_scalar[..., 3].sum() > alone[..., 3].sum() + 1.0  # the scalar channel adds its extinction
    obj.volray.mode = "mip"
    with pytest.raises(RuntimeError, match="label map renders in Composite mode"):
        bpy.ops.render.render(write_still=False)
    assert session.current().last_render.errors


def test_channels_of_different_shapes_are_an_error_naming_both(volray, tmp_path):
    from volray.addon.blender import session

    scene, obj = two_channel_object(tmp_path)
    wrong = write_nrrd(tmp_path, np.ones((5, 6, 8), np.float32), "wrong")
    obj.volray.mixture.channels[1].source_path = str(wrong)
    with pytest.raises(RuntimeError, match="channels must have one shape"):
        bpy.ops.render.render(write_still=False)
    errors = session.current().last_render.errors
    assert any("first is 7 x 6 x 5 voxels (x y z), second is 8 x 6 x 5" in e for e in errors), errors


def test_import_makes_channels_and_refuses_shapes_that_differ(volray, tmp_path):
    from volray.addon.blender.importer import import_volume
    from volray.addon.core.channels import ChannelError

    a = write_nrrd(tmp_path, np.ones((3, 4, 5), np.float32), "a")
    b = write_nrrd(tmp_path, np.zeros((3, 4, 5), np.float32), "b")
    c = write_nrrd(tmp_path, np.zeros((3, 4, 6), np.float32), "c")
    obj = import_volume(str(a), channel_files=[str(b)])
    assert [(ch.name, bool(ch.source_path)) for ch in obj.volray.mixture.channels] == [("a.nhdr", False),
                                                                                       ("b.nhdr", True)]
    before = len(bpy.data.objects), len(bpy.data.meshes)
    with pytest.raises(ChannelError, match="a.nhdr is 5 x 4 x 3 voxels .* c.nhdr is 6 x 4 x 3"):
        import_volume(str(a), channel_files=[str(c)])
    assert (len(bpy.data.objects), len(bpy.data.meshes)) == before


def test_vdb_grids_become_channels(volray, tmp_path):
    import reader_samples as rs

    vdb = rs.openvdb_or_skip()
    from volray.addon.blender.importer import import_volume

    grids = []
    for name, value in (("density", 1.0), ("temperature", 2.0)):
        grid = vdb.FloatGrid()
        grid.name = name
        grid.copyFromArray(np.full((4, 3, 2), value, np.float32))
        grids.append(grid)
    path = tmp_path / "two.vdb"
    vdb.write(str(path), grids)
    obj = import_volume(str(path), channel_grids=["density", "temperature"])
    channels = obj.volray.mixture.channels
    assert [ch.name for ch in channels] == ["density", "temperature"]
    assert '"grid": "temperature"' in channels[1].read_options and not channels[0].read_options


def test_malformed_table_changes_nothing(volray, tmp_path):
    scene, obj = label_scene(tmp_path)
    bad = tmp_path / "bad.ctbl"
    bad.write_text("1 liver 255 0 0 255\n2 vessel 0 0\n")
    before = [(row.value, row.name) for row in obj.volray.mixture.labels]
    bpy.context.view_layer.objects.active = obj
    with bpy.context.temp_override(object=obj):
        with pytest.raises(RuntimeError, match="bad.ctbl, line 2"):
            bpy.ops.volray.label_table_import(filepath=str(bad))
        assert [(row.value, row.name) for row in obj.volray.mixture.labels] == before
        good = tmp_path / "good.txt"
        good.write_text('  3   0 255   0  0.5  1  1    "left kidney"\n')
        assert bpy.ops.volray.label_table_import(filepath=str(good)) == {"FINISHED"}
    assert before == [(0, "Background"), (1, "liver"), (2, "vessel")]
    assert [(row.value, row.name, row.opacity) for row in obj.volray.mixture.labels] == [(3, "left kidney", 0.5)]


def test_saved_blend_reloads_and_renders_the_same(volray, tmp_path):
    scene, obj = label_scene(tmp_path)
    scalar = write_nrrd(tmp_path, np.full((4, 6, 9), 0.7, np.float32), "scalar")
    m = obj.volray.mixture
    for name, path in (("labels", ""), ("scalar", str(scalar))):
        channel = m.channels.add()
        channel.name, channel.source_path = name, path
    m.channels[1].tf_json = constant_tf(C1, A1)
    m.label_boundary = "smooth"
    before, _ = render_to_exr(scene, tmp_path / "before.exr")
    blend = tmp_path / "saved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    scene = bpy.context.scene
    m = bpy.data.objects["Labels"].volray.mixture
    assert [ch.name for ch in m.channels] == ["labels", "scalar"] and m.label_boundary == "smooth"
    assert [row.name for row in m.labels] == ["Background", "liver", "vessel"]
    scene.render.filepath = str(tmp_path / "after.exr")
    bpy.ops.render.render(write_still=True)
    np.testing.assert_array_equal(read_exr_rgba(tmp_path / "after.exr"), before)


def test_multi_component_file_imports_as_channels_and_renders_each(volray, tmp_path):
    """A 2-component NRRD (components fastest): two channels of one file, told apart by their component."""
    from volray.addon.blender.importer import import_volume

    data = np.stack([np.full((5, 6, 7), 1.0, np.float32), np.full((5, 6, 7), 0.5, np.float32)], axis=-1)
    (tmp_path / "two.raw").write_bytes(data.tobytes())
    (tmp_path / "two.nhdr").write_text("NRRD0004\ntype: float\ndimension: 4\nsizes: 2 7 6 5\nkinds: vector domain "
                                       "domain domain\nspacings: nan 0.3 0.25 0.4\nendian: little\nencoding: raw\n"
                                       "data file: two.raw\n")
    scene, box = two_channel_object(tmp_path)
    obj = import_volume(str(tmp_path / "two.nhdr"))
    for setting in ("location", "rotation_euler", "scale"):
        setattr(obj, setting, getattr(box, setting))
    channels = obj.volray.mixture.channels
    assert [(ch.name, ch.component, ch.source_path) for ch in channels] == [("two.nhdr 1", 0, ""),
                                                                            ("two.nhdr 2", 1, "")]
    channels[0].tf_json = constant_tf(C1, A1)
    # A2 at component 2's value 0.5, nothing at component 1's 1.0: the image shows which component it read.
    channels[1].tf_json = tf_json.to_json(tfm.TransferFunction(
        domain=(0.0, 1.0), opacity_points=((0.0, A2), (0.6, A2), (0.7, 0.0)), color_points=((0.0, *C2),),
        ref_length=1.0, ref_unit="world"))
    bpy.data.objects.remove(box)
    bpy.context.view_layer.update()
    image, _ = render_to_exr(scene, tmp_path / "two.exr")
    assert_close(image, mixture_closed_form(scene, obj))


def test_panel_operators_edit_the_channel_list_and_the_label_table(volray, tmp_path):
    from volray.addon.blender import mixture_panel

    scene, obj = label_scene(tmp_path)
    tf_file = tmp_path / "tf.json"
    tf_file.write_text(constant_tf(C1, A1))
    bpy.context.view_layer.objects.active = obj
    m = obj.volray.mixture
    with bpy.context.temp_override(object=obj):
        assert bpy.ops.volray.channel_add() == {"FINISHED"}  # the object's own file, then a new entry
        assert [ch.name for ch in m.channels] == ["Channel 1", "Channel 2"]
        assert bpy.ops.volray.channel_tf_load(index=1, filepath=str(tf_file)) == {"FINISHED"}
        assert tf_json.from_json(m.channels[1].tf_json) == tf_json.from_json(constant_tf(C1, A1))
        assert bpy.ops.volray.channel_remove(index=0) == {"FINISHED"}
        assert bpy.ops.volray.label_add() == {"FINISHED"}
        assert m.labels[-1].value == 3 and m.labels[-1].name == "label 3"
        assert bpy.ops.volray.label_remove(index=0) == {"FINISHED"}
    assert [ch.name for ch in m.channels] == ["Channel 2"] and [r.value for r in m.labels] == [1, 2, 3]

    class Layout:  # records what the panel draws, as Blender's UILayout would take it
        def __init__(self, drawn):
            self.drawn, self.active = drawn, True

        def __getattr__(self, name):
            if name in ("box", "row", "column"):
                return lambda *a, **k: self
            if name in ("prop", "operator", "label"):
                def draw(*a, **k):
                    self.drawn.append((name, a[1] if name == "prop" else a[0] if a else k))
                    return SimpleNamespace()  # an operator's properties

                return draw
            raise AttributeError(name)

    drawn = []
    mixture_panel.draw_channels(Layout(drawn), obj.volray)
    mixture_panel.draw_label_map(Layout(drawn), obj.volray)
    props = [what for kind, what in drawn if kind == "prop"]
    assert {"source_path", "tf_tree", "window_min", "label_map", "label_boundary", "colour", "opacity"} <= set(props)


def test_vdb_grids_of_other_active_boxes_import_in_place_and_other_transforms_are_refused(volray, tmp_path):
    import reader_samples as rs

    vdb = rs.openvdb_or_skip()
    from volray.addon.blender.importer import import_volume
    from volray.addon.core.channels import ChannelError

    s = np.zeros((24, 24, 24), np.float32)
    s[2:22, 2:22, 2:22] = 1.0
    grids = []
    for name, values in (("density", s + 0.5), ("temperature", s * 300.0)):
        grid = vdb.FloatGrid()
        grid.name = name
        grid.copyFromArray(values)
        grids.append(grid)
    vdb.write(str(tmp_path / "sim2.vdb"), grids)
    obj = import_volume(str(tmp_path / "sim2.vdb"), channel_grids=["density", "temperature"])
    assert [ch.name for ch in obj.volray.mixture.channels] == ["density", "temperature"]
    grids[1].transform = vdb.createLinearTransform(2.0)
    vdb.write(str(tmp_path / "scaled.vdb"), grids)
    before = len(bpy.data.objects)
    with pytest.raises(ChannelError, match=r"one placement: density has voxels 1 x 1 x 1 .* temperature has voxels "
                                           r"2 x 2 x 2"):
        import_volume(str(tmp_path / "scaled.vdb"), channel_grids=["density", "temperature"])
    assert len(bpy.data.objects) == before
