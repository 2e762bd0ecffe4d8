"""How a volume's values are stored on the GPU is said where the user looks: the import messages and the render
stats (warnings, and ``storage``), with the error in data units where the format cannot hold the data."""

import bpy  # noqa: E402 (the tier conftest fails without it)
import numpy as np
import pytest
import reader_samples as rs

from volray.addon.io import tf_json


def _render_stats(obj):
    from mathutils import Vector

    from volray.addon.blender import session

    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.location = (30.0, -32.0, 24.0)
    cam.rotation_euler = (Vector((4.0, 4.0, 4.0)) - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.collection.objects.link(cam)
    scene.camera = cam
    scene.render.engine = "VOLRAY"
    scene.render.resolution_x = scene.render.resolution_y = 16
    scene.render.resolution_percentage = 100
    state = session.current()
    bpy.ops.render.render()
    assert not state.last_render.errors, state.last_render.errors
    return dict(state.last_render.stats)


def _tf(lo, hi):
    from volray.addon.core.transfer_function import TransferFunction

    return tf_json.to_json(TransferFunction(domain=(float(lo), float(hi)), opacity_points=((0.0, 0.0), (1.0, 0.5))))


def test_wide_integers_are_reported_with_their_error(volray, tmp_path):
    from volray.addon.blender.importer import import_volume_report

    values = np.random.default_rng(4).integers(0, 2**32 - 1, size=(8, 8, 8), dtype=np.uint64).astype(np.uint32)
    values[0, 0, 0], values[-1, -1, -1] = 0, 2**32 - 1
    path = rs.write_raw(tmp_path, values, name="wide_8x8x8_uint32.raw")
    result = import_volume_report(path, tf_json=_tf(0, 2**32 - 1))
    notes = [text for level, text in result.messages if "data units off" in text]
    assert len(notes) == 1 and "R32F" in notes[0] and "up to 64 data units off" in notes[0], result.messages
    stats = _render_stats(result.object)
    assert any("up to 64 data units off" in w for w in stats["warnings"]), stats["warnings"]
    assert any(s.startswith("R32F") and "up to 64 off" in s for s in stats["storage"]), stats["storage"]


def test_a_mask_is_stored_exactly_and_says_nothing(volray, tmp_path):
    from volray.addon.blender.importer import import_volume_report

    mask = np.zeros((8, 8, 8), np.uint8)
    mask[2:6, 3:7, 1:5] = 1
    path = rs.write_raw(tmp_path, mask, name="mask_8x8x8_uint8.raw")
    result = import_volume_report(path, tf_json=_tf(0, 1))
    assert not [m for m in result.messages if "off" in m[1]], result.messages
    stats = _render_stats(result.object)
    assert stats["storage"] == ["R8 (values - 0 times 255: exact)"]
    assert not [w for w in stats["warnings"] if "off" in w]


def test_evaluation_setting_picks_the_shader_variant(volray, tmp_path):
    from volray.addon.blender import scene_volumes
    from volray.addon.blender.importer import import_volume_report

    values = np.random.default_rng(5).random((8, 8, 8)).astype(np.float32)
    path = rs.write_raw(tmp_path, values, name="noise_8x8x8_float32.raw")
    obj = import_volume_report(path, tf_json=_tf(0, 1)).object
    render = bpy.context.scene.volray
    for mode in ("mip", "minip", "average", "iso"):
        obj.volray.mode = mode
        assert obj.volray.evaluation == "exact"
        assert scene_volumes.object_features(obj.volray, render) == ()
        obj.volray.evaluation = "sampled"
        assert scene_volumes.object_features(obj.volray, render) == ("sampled",)
        _render_stats(obj)
        obj.volray.evaluation = "exact"


def test_isovalue_keeps_full_precision_beside_the_float32_property(volray, tmp_path):
    """Blender's FloatProperty is float32: an isovalue of 2^30 + 30.5 (int32 data near 2^30) would become 2^30.
    The precise value is kept beside it and drawn while the property still shows its rounding."""
    from volray.addon.blender import objects
    from volray.addon.blender.importer import import_volume_report

    values = (2**30 + np.arange(512) % 61).astype(np.int32).reshape(8, 8, 8)
    path = rs.write_raw(tmp_path, values, name="offset_8x8x8_int32.raw")
    obj = import_volume_report(path, tf_json=_tf(2**30, 2**30 + 60)).object
    objects.set_isovalue(obj, 2**30 + 30.5)
    assert obj.volray.isovalue != 2**30 + 30.5  # float32
    assert objects.isovalue_of(obj) == 2**30 + 30.5
    obj.volray.mode = "iso"
    _render_stats(obj)
    obj.volray.isovalue = 2**30 + 512  # edited in the UI: the property wins
    assert objects.isovalue_of(obj) == float(np.float32(2**30 + 512))


@pytest.mark.parametrize("value", [5e299, -5e299])
def test_an_isovalue_beyond_float32s_range_is_kept_though_the_property_clamps_it(volray, value):
    """Blender clamps the float32 property to +-3.4e38; float64 data beyond that range still draws its isovalue.
    The property's own clamp counts as unchanged, as its rounding does; an edit in the UI still wins."""
    from volray.addon.blender import objects

    obj = bpy.data.objects.new("iso_f64", None)
    try:
        objects.set_isovalue(obj, value)
        assert abs(obj.volray.isovalue) < 3.5e38
        assert objects.isovalue_of(obj) == value
        obj.volray.isovalue = 2.0
        assert objects.isovalue_of(obj) == 2.0
    finally:
        bpy.data.objects.remove(obj)
