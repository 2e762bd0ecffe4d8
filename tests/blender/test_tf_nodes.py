"""The TF node tree in Blender: evaluation, messages, cache, operators, files, animation, undo, drawing."""

import json
import subprocess
import sys
from pathlib import Path

import bpy  # noqa: E402 (the tier conftest fails without it)
import numpy as np
import pytest

from volray.addon.io import tf_json

ROOT = Path(__file__).resolve().parents[2]


def write_nrrd(folder, array, spacing=(0.2, 0.2, 0.2), name="vol"):
    nz, ny, nx = array.shape
    (folder / f"{name}.raw").write_bytes(np.ascontiguousarray(array, dtype="<f4").tobytes())
    header = (f"NRRD0004\ntype: float\ndimension: 3\nsizes: {nx} {ny} {nz}\n"
              f"spacings: {spacing[0]} {spacing[1]} {spacing[2]}\nendian: little\nencoding: raw\n"
              f"data file: {name}.raw\n")
    path = folder / f"{name}.nhdr"
    path.write_text(header)
    return path


RAMP = np.linspace(0.0, 100.0, 6 * 7 * 8, dtype=np.float32).reshape(6, 7, 8)


@pytest.fixture
def vol(volray, tmp_path):
    from volray.addon.blender import objects

    path = write_nrrd(tmp_path, RAMP)
    obj = objects.create_volume_object(bpy.context.scene.collection, "Vol", str(path), {})
    bpy.context.view_layer.objects.active = obj
    return obj


@pytest.fixture
def tree(vol):
    assert bpy.ops.volray.tf_tree_new() == {"FINISHED"}
    return vol.volray.tf_tree


def f32(x):
    return float(np.float32(x))


def test_default_tree_is_the_data_window(vol, tree):
    from volray.addon.blender import tf_tree as tf_nodes
    from volray.addon.core import transfer_function, windowing

    lo, hi = windowing.data_range(RAMP, percentiles=(0.5, 99.5))
    tf = tf_nodes.tree_tf(tree)
    assert tf == transfer_function.preset("grayscale_ramp", domain=(f32(lo), f32(hi)))
    vin = tree.nodes["Volume Input"]
    assert vin.volume == vol and vin.data_min == 0.0 and vin.data_max == 100.0 and "336 voxels" in vin.summary
    assert tree.bl_idname == "VolRayTransferFunctionTree" and type(tree).bl_icon == "COLOR"


def test_widgets_evaluate_to_the_direct_tf(tree):
    from volray.addon.blender import tf_tree as tf_nodes
    from volray.addon.core.transfer_function import TransferFunction

    win, cmap, op = tree.nodes["Window"], tree.nodes["Colour Map"], tree.nodes["Opacity"]
    win.lo, win.hi, win.gamma, win.invert = 10.0, 90.0, 2.0, True
    colours = ((0.0, 1.0, 0.0, 0.0), (0.5, 0.0, 0.5, 0.0), (1.0, 0.0, 0.0, 1.0))
    tf_nodes.set_ramp_points(cmap.ramp, colours)
    cmap.colormap = "CUSTOM"
    tf_nodes.set_curve_points(op.mapping, [(0.0, 0.0), (0.25, 0.5), (1.0, 1.0)])
    op.scale, op.ref_length, op.ref_unit = 0.5, 2.0, "world"
    tf = tf_nodes.tree_tf(tree)
    direct = TransferFunction(domain=(10.0, 90.0), gamma=2.0, invert=True, color_points=colours,
                              opacity_points=((0.0, 0.0), (0.25, 0.25), (1.0, 0.5)), ref_length=2.0, ref_unit="world")
    assert tf == direct
    # A smooth (auto-handle) curve is sampled through Blender's own evaluation.
    for point in op.mapping.curves[0].points:
        point.handle_type = "AUTO"
    op.mapping.update()
    smooth = tf_nodes.tree_tf(tree)
    op.mapping.initialize()
    t = np.linspace(0, 1, 41)
    blender = np.array([op.mapping.evaluate(op.mapping.curves[0], float(x)) for x in t])
    np.testing.assert_allclose(smooth.opacity(t), 0.5 * np.clip(blender, 0, 1), atol=2e-6)
    assert len(smooth.opacity_points) > 3
    # Colour ramp in a non-linear mode is sampled too.
    cmap.ramp.interpolation = "CONSTANT"
    stepped = tf_nodes.tree_tf(tree)
    assert stepped.color(np.array([0.4]))[0] == pytest.approx([1.0, 0.0, 0.0], abs=1e-6)


def test_parameters_change_the_tf_as_documented(tree):
    from volray.addon.blender import tf_tree as tf_nodes

    base = tf_nodes.tree_tf(tree)
    win = tree.nodes["Window"]
    win.mode = "LEVEL_WIDTH"
    assert tf_nodes.tree_tf(tree).domain == pytest.approx(base.domain, abs=1e-5)  # same window (float32 props)
    win.level, win.width = 40.0, 20.0
    assert tf_nodes.tree_tf(tree).domain == (30.0, 50.0)
    tree.nodes["Colour Map"].colormap = "magma"
    assert tf_nodes.tree_tf(tree).colormap == "magma"
    op = tree.nodes["Opacity"]
    op.ref_unit = "world"
    assert tf_nodes.tree_tf(tree).ref_unit == "world"
    op.scale = 0.25
    assert tf_nodes.tree_tf(tree).opacity_points == ((0.0, 0.0), (1.0, 0.25))
    assert tf_nodes.ref_length_label(op) == "alpha_ref per 1 world unit"


def test_gradient_node_sets_the_flag_only_when_connected(tree):
    from volray.addon.blender import tf_tree as tf_nodes

    grad = tree.nodes.new("VolRayTFGradientOpacityNode")
    grad.max_gradient = 50.0
    assert not tf_nodes.tree_tf(tree).needs_gradient
    tree.links.new(tree.nodes["Volume Input"].outputs["Values"], grad.inputs["Values"])
    tree.links.new(grad.outputs["Gradient Opacity"], tree.nodes["Output"].inputs["Gradient Opacity"])
    tf = tf_nodes.tree_tf(tree)
    assert tf.needs_gradient and tf.gradient_opacity_points == ((0.0, 0.0), (50.0, 1.0))


def test_errors_show_on_the_node_and_rendering_keeps_the_last_valid_tf(vol, tree):
    from volray.addon.blender import scene_volumes
    from volray.addon.blender import tf_tree as tf_nodes

    good = tf_nodes.tree_tf(tree)
    cmap = tree.nodes["Colour Map"]
    tree.links.new(tree.nodes["Volume Input"].outputs["Values"], cmap.inputs["Windowed"])  # wrong kind
    assert "needs a 'windowed' link" in cmap.error_message and cmap.use_custom_color
    assert tree.nodes["Window"].error_message == ""
    tf, error = tf_nodes.tree_tf_or_last_valid(tree)
    assert tf == good and error.node == "Colour Map"
    assert scene_volumes.object_tf(vol, None) == good
    tree.links.new(tree.nodes["Window"].outputs["Windowed"], cmap.inputs["Windowed"])
    assert cmap.error_message == "" and not cmap.use_custom_color
    tree.nodes.new("VolRayTFOutputNode")
    messages = {n.name: n.error_message for n in tree.nodes}
    assert "2 Output nodes" in messages["Output.001"] and messages["Output"] == ""


def test_never_valid_tree_is_a_clear_render_error(vol):
    from volray.addon.blender import scene_volumes
    from volray.addon.blender import tf_tree as tf_nodes

    empty = bpy.data.node_groups.new("Empty", tf_nodes.TREE_IDNAME)
    vol.volray.tf_tree = empty
    with pytest.raises(scene_volumes.SceneVolumeError, match="'Empty' is invalid.*no Output node"):
        scene_volumes.object_tf(vol, None)


def test_tf_tree_pointer_offers_only_tf_trees(vol):
    from volray.addon.blender import properties
    from volray.addon.blender import tf_tree as tf_nodes

    # The poll filters what the UI offers (Python assignment is not checked by Blender).
    shader = bpy.data.node_groups.new("Shader", "ShaderNodeTree")
    tf_tree = bpy.data.node_groups.new("TF", tf_nodes.TREE_IDNAME)
    assert not properties._is_tf_tree(vol.volray, shader) and properties._is_tf_tree(vol.volray, tf_tree)


def test_cache_no_reevaluation_without_change(tree):
    from volray.addon.blender import session
    from volray.addon.blender import tf_tree as tf_nodes

    stats = session.current().tf_evaluations.stats
    tf_nodes.tree_tf(tree)
    before = dict(stats)
    for _ in range(5):
        tf_nodes.tree_tf(tree)
    assert stats["evaluations"] == before["evaluations"]
    assert stats["cache_hits"] == before["cache_hits"] + 5
    tf_nodes.set_curve_points(tree.nodes["Opacity"].mapping, [(0.0, 0.0), (1.0, 0.5)])  # helper edit, no callback
    tf_nodes.tree_tf(tree)
    assert stats["evaluations"] == before["evaluations"] + 1


def setup_camera(scene, size=(24, 20)):
    from mathutils import Vector

    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.8, -3.0, 0.6)
    cam.rotation_euler = (Vector((0.8, 0.7, 0.6)) - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    scene.render.engine = "VOLRAY"
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True
    scene.view_settings.view_transform = "Standard"


def render_exr(scene, path):
    import OpenEXR

    from volray.addon.blender import session

    settings = scene.render.image_settings
    settings.file_format, settings.color_mode, settings.color_depth = "OPEN_EXR", "RGBA", "32"
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    assert not session.current().last_render.errors, session.current().last_render.errors
    with OpenEXR.File(str(path)) as f:
        return np.asarray(f.channels()["RGBA"].pixels, dtype=np.float32)


def test_bake_runs_once_per_change_not_per_draw(tree, tmp_path, monkeypatch):
    from volray.addon.blender import session
    from volray.addon.core import transfer_function

    bakes = []
    original = transfer_function.TransferFunction.bake
    monkeypatch.setattr(transfer_function.TransferFunction, "bake",
                        lambda self, *a, **k: bakes.append(self.domain) or original(self, *a, **k))
    scene = bpy.context.scene
    setup_camera(scene, (8, 6))
    for _ in range(3):
        bpy.ops.render.render()
        assert not session.current().last_render.errors, session.current().last_render.errors
    assert len(bakes) == 1
    tree.nodes["Window"].hi = 50.0
    for _ in range(2):
        bpy.ops.render.render()
    assert len(bakes) == 2 and bakes[-1][1] == 50.0


def test_keyframed_window_gives_two_different_frames(tree, tmp_path):
    from volray.addon.blender import tf_tree as tf_nodes

    scene = bpy.context.scene
    setup_camera(scene)
    win = tree.nodes["Window"]
    win.lo, win.hi = 0.0, 100.0
    win.keyframe_insert("hi", frame=1)
    win.hi = 20.0
    win.keyframe_insert("hi", frame=5)
    images, domains = [], []
    for frame in (1, 5):
        scene.frame_set(frame)
        domains.append(tf_nodes.tree_tf(tree).domain)
        images.append(render_exr(scene, tmp_path / f"f{frame}.exr"))
    assert domains == [(0.0, 100.0), (0.0, 20.0)]
    assert images[0][..., 3].max() > 0.1 and images[1][..., 3].max() > 0.1
    assert np.abs(images[0] - images[1]).max() > 0.05


def test_undo_restores_the_previous_tf(tree):
    from volray.addon.blender import tf_tree as tf_nodes

    window = bpy.context.window_manager.windows[0]
    before = tf_nodes.tree_tf(tree)
    name = tree.name
    bpy.ops.ed.undo_push(message="before")
    tree.nodes["Window"].hi = 42.0
    bpy.ops.ed.undo_push(message="after")
    assert tf_nodes.tree_tf(bpy.data.node_groups[name]).domain[1] == 42.0
    with bpy.context.temp_override(window=window):
        assert bpy.ops.ed.undo() == {"FINISHED"}
    assert tf_nodes.tree_tf(bpy.data.node_groups[name]) == before


def test_saved_blend_reopens_with_the_same_tf_in_a_new_process(tree, tmp_path):
    from volray.addon.blender import tf_tree as tf_nodes

    tf_nodes.set_curve_points(tree.nodes["Opacity"].mapping, [(0.0, 0.0), (0.3, 0.7), (1.0, 0.2)])
    tree.nodes["Colour Map"].colormap = "CUSTOM"
    tf_nodes.set_ramp_points(tree.nodes["Colour Map"].ramp, ((0.1, 0.2, 0.3, 0.4), (0.9, 0.9, 0.8, 0.1)))
    expected = tf_json.to_json(tf_nodes.tree_tf(tree))
    blend = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    code = (f"import sys; sys.path.insert(0, {str(ROOT)!r})\n"
            "import bpy\n"
            "from tools.volray_dev import registered_extension\n"
            "registered_extension()\n"
            f"bpy.ops.wm.open_mainfile(filepath={str(blend)!r})\n"
            "from volray.addon.blender import tf_tree as tf_nodes\nfrom volray.addon.io import tf_json\n"
            "print('TF=' + tf_json.to_json(tf_nodes.tree_tf(bpy.data.objects['Vol'].volray.tf_tree), "
            "compact=True))\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    line = [x for x in result.stdout.splitlines() if x.startswith("TF=")]
    assert line, result.stderr[-2000:]
    assert json.loads(line[0][3:]) == json.loads(expected)


def test_json_round_trip_through_the_operators(tree, tmp_path):
    from volray.addon.blender import tf_tree as tf_nodes
    from volray.addon.core import transfer_function

    assert bpy.ops.volray.tf_apply_preset(preset="ct_bone") == {"FINISHED"}
    tf = tf_nodes.tree_tf(tree)
    path = tmp_path / "bone.json"
    assert bpy.ops.volray.tf_save_json(filepath=str(path)) == {"FINISHED"}
    assert tf_json.load_json(path) == tf
    other = tf_nodes.new_default_tree("Other")
    assert bpy.ops.volray.tf_load_json(filepath=str(path), tree_name=other.name) == {"FINISHED"}
    assert tf_nodes.tree_tf(other) == tf
    bone = transfer_function.preset("ct_bone")
    t = np.linspace(0, 1, 201)
    assert tf.domain == bone.domain
    np.testing.assert_allclose(tf.opacity(t), bone.opacity(t), atol=1e-6)
    np.testing.assert_allclose(tf.color(t), bone.color(t), atol=1e-6)


def test_presets_on_data_windows(tree):
    from volray.addon.blender import tf_tree as tf_nodes
    from volray.addon.core import windowing

    assert bpy.ops.volray.tf_apply_preset(preset="mri") == {"FINISHED"}
    lo, hi = windowing.data_range(RAMP, percentiles=(1.0, 99.0))
    assert tf_nodes.tree_tf(tree).domain == pytest.approx((lo, hi), rel=1e-6)
    assert bpy.ops.volray.tf_auto_window(range="FULL") == {"FINISHED"}
    assert tf_nodes.tree_tf(tree).domain == (0.0, 100.0)


def test_paraview_and_slicer_imports_through_the_operators(tree, tmp_path):
    from volray.addon.blender import tf_tree as tf_nodes

    pv = tmp_path / "map.json"
    pv.write_text(json.dumps([{"Name": "m", "ColorSpace": "RGB", "RGBPoints": [10, 0, 0, 0, 60, 1, 1, 1],
                               "Points": [10, 0, 0.5, 0, 60, 0.4, 0.5, 0]}]))
    assert bpy.ops.volray.tf_import_paraview(filepath=str(pv), unit_distance=2.0) == {"FINISHED"}
    tf = tf_nodes.tree_tf(tree)
    assert tf.domain == (10.0, 60.0) and tf.ref_length == 2.0 and tf.ref_unit == "world"
    assert tf.opacity(1.0) == pytest.approx(0.4, abs=1e-7)
    vp = tmp_path / "p.vp"
    vp.write_text("1\n0\n0.7\n0.1\n0.2\n10\n4 0 0 100 0.5\n6 0 0 5 0.5 10 1\n8 0 0 0 0 100 1 1 1\n")
    assert bpy.ops.volray.tf_import_slicer_vp(filepath=str(vp)) == {"FINISHED"}
    tf = tf_nodes.tree_tf(tree)
    assert tf.domain == (0.0, 100.0) and tf.needs_gradient
    np.testing.assert_allclose(np.array(tf.gradient_opacity_points), [[0, 0], [5, 0.5], [10, 1]], atol=1e-7)
    bad = tmp_path / "bad.vp"
    bad.write_text("1\n0\n")
    with pytest.raises(RuntimeError, match="a .vp file has 9 lines"):
        bpy.ops.volray.tf_import_slicer_vp(filepath=str(bad))


def test_helpers_follow_their_nodes(tree):
    helpers = lambda: sorted(g.name for g in bpy.data.node_groups if g.name.startswith(".VolRayTF"))  # noqa: E731
    assert len(helpers()) == 2
    op = tree.nodes["Opacity"]
    kept = tree.nodes["Colour Map"].helper.name
    tree.nodes.remove(op)  # its free() removes its curve holder
    assert helpers() == [kept]
    node = tree.nodes.new("VolRayTFOpacityNode")
    assert len(helpers()) == 2 and node.helper is not None and node.helper.users == 1


# -- drawing -------------------------------------------------------------------------------------------
# A real UILayout exists only while Blender draws a region; in background mode there is none
# (WindowManager.popup_menu segfaults headless), so draw() runs against a recorder that checks
# every property and operator it is given exists, as UILayout would.


class Recorder:
    def __init__(self, log):
        object.__setattr__(self, "log", log)

    def __setattr__(self, name, value):
        self.log.append(("set", name, value))

    def __getattr__(self, name):
        def call(*args, **kwargs):
            self.log.append((name, args, kwargs))
            if name in ("prop", "template_ID", "template_color_ramp", "template_curve_mapping"):
                data, prop = args[:2]
                assert prop in data.bl_rna.properties, f"{type(data).__name__} has no property {prop!r}"
            if name in ("operator", "operator_menu_enum"):
                module, op = args[0].split(".")
                rna = getattr(getattr(bpy.ops, module), op).get_rna_type()
                if name == "operator_menu_enum":
                    assert args[1] in rna.properties
                return OperatorProps(rna, self.log)
            if name == "template_icon":
                assert kwargs["icon_value"] >= 0  # 0 in background mode: previews get icons from the UI
            return Recorder(self.log)

        return call


class OperatorProps:
    def __init__(self, rna, log):
        object.__setattr__(self, "rna", rna)
        object.__setattr__(self, "log", log)

    def __setattr__(self, name, value):
        assert name in self.rna.properties, f"operator has no property {name!r}"
        self.log.append(("op_set", name, value))


def test_node_draw_buttons(tree):
    for node in tree.nodes:
        log = []
        node.draw_buttons(bpy.context, Recorder(log))
        assert log, node.name
    log = []
    tree.nodes["Colour Map"].colormap = "CUSTOM"
    tree.nodes["Colour Map"].draw_buttons(bpy.context, Recorder(log))
    assert any(entry[0] == "template_color_ramp" for entry in log)
    log = []
    tree.nodes["Opacity"].draw_buttons(bpy.context, Recorder(log))
    assert any(entry[0] == "template_curve_mapping" for entry in log)
    assert ("label", (), {"text": "alpha_ref per 1 voxel"}) in log
    log = []
    tree.nodes["Window"].draw_buttons(bpy.context, Recorder(log))
    assert [e[2] for e in log if e[0] == "op_set" and e[1] == "range"] == ["FULL", "P1", "P05"]
    tree.nodes.remove(tree.nodes["Output"])
    log = []
    tree.nodes["Window"].draw_buttons(bpy.context, Recorder(log))
    assert any("no Output node" in e[2].get("text", "") for e in log if e[0] == "label")


def test_panel_draw_and_histogram_picture_rebuilds_only_on_change(vol, tree):
    from volray.addon.blender import session, sidebar

    pictures, tf_stats = session.current().pictures.stats, session.current().tf_evaluations.stats
    log = []
    sidebar.draw_tf_panel(Recorder(log), bpy.context)
    assert any(e[0] == "template_icon" for e in log)
    built = pictures["histogram_images"]
    evaluations = tf_stats["evaluations"]
    for _ in range(3):
        sidebar.draw_tf_panel(Recorder([]), bpy.context)
    assert pictures["histogram_images"] == built and tf_stats["evaluations"] == evaluations
    tree.nodes["Window"].hi = 30.0
    sidebar.draw_tf_panel(Recorder([]), bpy.context)
    assert pictures["histogram_images"] == built + 1
    log = []
    sidebar.draw_render_panel(Recorder(log), bpy.context)
    assert {e[1][1] for e in log if e[0] == "prop"} >= {"step_voxels", "early_termination", "max_steps", "mode"}
    vol.volray.tf_tree = None
    log = []
    sidebar.draw_tf_panel(Recorder(log), bpy.context)
    assert log[0][0] == "template_ID"


def test_register_cycle_removes_and_restores_the_tree_type(volray):
    from tools.volray_dev import registered_extension, unregister_extension

    def registered():
        return {
            "tree": bpy.types.NodeTree.bl_rna_get_subclass_py("VolRayTransferFunctionTree") is not None,
            "node": bpy.types.Node.bl_rna_get_subclass_py("VolRayTFWindowNode") is not None,
            "socket": bpy.types.NodeSocket.bl_rna_get_subclass_py("VolRayNodeSocketValues") is not None,
            "panel": hasattr(bpy.types, "VOLRAY_PT_view3d_tf"),
            "operator": hasattr(bpy.types, "VOLRAY_OT_tf_tree_new"),
            "object_prop": hasattr(bpy.types.Object, "volray"),
        }

    assert all(registered().values())
    unregister_extension()
    try:
        assert not any(registered().values()), registered()
    finally:
        registered_extension()
    assert all(registered().values())
    tree = bpy.data.node_groups.new("T", "VolRayTransferFunctionTree")
    assert tree.bl_idname == "VolRayTransferFunctionTree"
