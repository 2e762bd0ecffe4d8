"""The render settings of the march through the VOLRAY engine: steps down to 0.001 voxel are kept (the property's
minimum was 0.01, which Blender clamped to silently), and the render stats carry the values actually used."""

import bpy  # noqa: F401 (the tier conftest fails without it)
import numpy as np
import pytest

from volray.addon.io import tf_json
from volray.addon.render.params import STEP_VOXELS_MIN


def _scene(tmp_path):
    from mathutils import Vector

    from volray.addon.blender import objects
    from volray.addon.core import transfer_function as tfm

    scene = bpy.context.scene
    (tmp_path / "box.raw").write_bytes(np.ones((5, 6, 7), "<f4").tobytes())
    (tmp_path / "box.nhdr").write_text("NRRD0004\ntype: float\ndimension: 3\nsizes: 7 6 5\nspacings: 1 1 1\n"
                                       "endian: little\nencoding: raw\ndata file: box.raw\n")
    tf = tfm.TransferFunction(domain=(0.0, 2.0), opacity_points=((0.0, 0.05),), color_points=((0.0, 1, 1, 1),),
                              ref_length=1.0, ref_unit="world")
    objects.create_volume_object(scene.collection, "Box", str(tmp_path / "box.nhdr"), {},
                                 tf_json=tf_json.to_json(tf))
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.location = (12.0, -10.0, 9.0)
    cam.rotation_euler = (Vector((3.0, 2.5, 2.0)) - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.collection.objects.link(cam)
    scene.camera = cam
    scene.render.engine = "VOLRAY"
    scene.render.resolution_x, scene.render.resolution_y = 12, 10
    scene.render.resolution_percentage = 100
    return scene


def test_tiny_step_early_termination_and_the_cap_reach_the_stats(volray, tmp_path):
    from volray.addon.blender import session

    scene = _scene(tmp_path)
    scene.volray.step_voxels = STEP_VOXELS_MIN
    scene.volray.early_termination = 0.9
    scene.volray.max_steps = 500
    assert scene.volray.step_voxels == pytest.approx(0.001, rel=1e-6)  # not clamped to 0.01
    bpy.ops.render.render()
    last = session.current().last_render
    assert not last.errors, last.errors
    stats = last.stats
    assert stats["step_voxels"] == pytest.approx(0.001, rel=1e-6) and stats["max_steps"] == 500
    assert stats["early_termination"] == pytest.approx(0.9, abs=1e-7)
    assert stats["early_termination_bias"] == pytest.approx(1.0 - stats["early_termination"])
    assert stats["truncated_rays"] > 0  # chords of several voxels are longer than 500 steps of 0.001 voxel
