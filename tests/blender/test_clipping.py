"""Clip objects on the VolRay object panel (issue 16): an Empty is a plane, an object with bounds a crop box.

Rendered through the VOLRAY engine as ``blender -b scene.blend -a`` renders (``bpy.ops.render.render(animation=
True)``), read back from the EXR files. The uniform box of ``test_engine_render`` gives the closed form
``1 - exp(-kappa * clipped chord)``, the chord computed here from the empty's world plane.
"""


import bpy  # noqa: E402 (the tier conftest fails without it)
import numpy as np
from test_engine_render import (
    assert_close,
    camera_rays_in_box,
    read_exr_rgba,
    render_to_exr,
    setup_scene,
    uniform_image,
)


def add_empty(location, rotation=(0.0, 0.0, 0.0), name="Cut"):
    empty = bpy.data.objects.new(name, None)
    empty.location, empty.rotation_euler = location, rotation
    bpy.context.scene.collection.objects.link(empty)
    return empty


def add_clip(obj, clip_object, keep="inside"):
    entry = obj.volray.clip_objects.add()
    entry.object, entry.keep = clip_object, keep
    return entry


def closed_form_cut(scene, obj, empty):
    """Pixels of the box cut by the empty's XY plane, keeping the side its Z axis points to (float64)."""
    rays = camera_rays_in_box(scene, obj)
    m = np.array(empty.matrix_world)
    point, normal = m[:3, 3], m[:3, 2] / np.linalg.norm(m[:3, 2])  # rotation only: the Z axis is the normal
    den = rays.dirs @ normal
    t_hit = ((point - rays.origins) @ normal) / den
    t0 = np.where(den > 0, np.maximum(rays.t0, t_hit), rays.t0)
    t1 = np.where(den < 0, np.minimum(rays.t1, t_hit), rays.t1)
    return uniform_image(np.where(rays.hit, np.clip(t1 - t0, 0.0, None), 0.0))


def box_centre(obj) -> np.ndarray:
    from mathutils import Vector

    return np.array(obj.matrix_world @ (sum((Vector(c) for c in obj.bound_box), Vector()) / 8.0))


def outside_scene(tmp_path):
    return setup_scene(tmp_path, (1.8, -2.2, 1.4), (0.9, 0.7, 1.0))


def test_empty_plane_gives_the_closed_form(volray, empty_scene, tmp_path):
    scene, obj = outside_scene(tmp_path)
    empty = add_empty(tuple(box_centre(obj)), rotation=(0.6, -0.4, 0.3))
    add_clip(obj, empty)
    bpy.context.view_layer.update()
    image, stats = render_to_exr(scene, tmp_path / "cut.exr")
    expected = closed_form_cut(scene, obj, empty)
    assert (expected[..., 3] > 0.05).sum() > 50
    assert_close(image, expected)
    assert not stats.get("warnings")
    entry = obj.volray.clip_objects[0]
    entry.keep = "outside"
    other, _ = render_to_exr(scene, tmp_path / "other.exr")
    assert np.abs(other - image).max() > 0.05  # the other half


def test_animated_empty_gives_different_frames(volray, empty_scene, tmp_path):
    """Keyframed clip plane, rendered like ``blender -b scene.blend -E VOLRAY -a``: each frame cuts where the
    empty is at that frame."""
    scene, obj = outside_scene(tmp_path)
    centre = box_centre(obj)
    empty = add_empty(tuple(centre - (0, 0, 0.4)))
    add_clip(obj, empty)
    empty.keyframe_insert("location", frame=1)
    empty.location = tuple(centre + (0, 0, 0.4))
    empty.keyframe_insert("location", frame=3)
    scene.frame_start, scene.frame_end = 1, 3
    scene.render.filepath = str(tmp_path / "frame_####")
    bpy.ops.render.render(animation=True)
    frames = [read_exr_rgba(tmp_path / f"frame_{n:04d}.exr") for n in (1, 2, 3)]
    assert frames[0][..., 3].sum() > frames[1][..., 3].sum() > frames[2][..., 3].sum() > 0
    scene.frame_set(3)
    assert_close(frames[2], closed_form_cut(scene, obj, empty))


def test_mesh_cube_is_a_rotated_crop_box(volray, empty_scene, tmp_path):
    scene, obj = outside_scene(tmp_path)
    full, _ = render_to_exr(scene, tmp_path / "full.exr")
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=tuple(obj.location), rotation=(0.3, 0.2, 0.7))
    cube = bpy.context.active_object
    add_clip(obj, cube)
    bpy.context.view_layer.update()
    cropped, stats = render_to_exr(scene, tmp_path / "crop.exr")
    assert not stats.get("warnings")
    assert 0.05 * full[..., 3].sum() < cropped[..., 3].sum() < 0.9 * full[..., 3].sum()
    assert np.all(cropped[..., 3] <= full[..., 3] + 1e-6)
    obj.volray.clip_objects[0].keep = "outside"
    outside, stats = render_to_exr(scene, tmp_path / "outside.exr")
    assert not stats.get("warnings")
    # Optical depths add along a ray in any medium: the transmittance through the cube's part times the rest's is
    # the whole ray's (up to the step's error: the pieces are marched on grids of their own).
    assert outside[..., 3].sum() < 0.97 * full[..., 3].sum()
    np.testing.assert_allclose((1.0 - cropped[..., 3]) * (1.0 - outside[..., 3]), 1.0 - full[..., 3], atol=2e-3)
    misses = cropped[..., 3] == 0.0
    assert misses.sum() > 20 and np.abs(outside - full)[misses].max() < 1e-6


def test_deleted_clip_object_warns_and_changes_nothing_else(volray, empty_scene, tmp_path):
    scene, obj = outside_scene(tmp_path)
    full, _ = render_to_exr(scene, tmp_path / "full.exr")
    kept = add_empty((0.0, 0.0, 0.0), name="Removed Later")
    unlinked = add_empty((0.0, 0.0, 0.0), name="Unlinked")
    add_clip(obj, kept)
    add_clip(obj, unlinked)
    bpy.data.objects.remove(kept)  # gone from bpy.data: the pointer is cleared
    scene.collection.objects.unlink(unlinked)  # deleted from the scene, still held by the entry
    image, stats = render_to_exr(scene, tmp_path / "after.exr")
    warnings = stats["warnings"]
    assert any("clip entry 1 has no object" in w for w in warnings), warnings
    assert any("'Unlinked', which is not in the scene" in w for w in warnings), warnings
    np.testing.assert_array_equal(image, full)
    assert len(obj.volray.clip_objects) == 2  # the entries stay for the user to fix


def test_more_than_eight_planes_warns(volray, empty_scene, tmp_path):
    scene, obj = outside_scene(tmp_path)
    for n in range(9):
        add_clip(obj, add_empty((0.0, 0.0, -5.0 - n), name=f"Far {n}"))  # all keep everything (the box is above)
    image, stats = render_to_exr(scene, tmp_path / "nine.exr")
    assert any("clip entry 9 is a plane beyond the first 8" in w for w in stats["warnings"]), stats["warnings"]
    assert image[..., 3].max() > 0.1


def test_panel_operators_add_and_remove_entries(volray, empty_scene, tmp_path):
    scene, obj = outside_scene(tmp_path)
    bpy.context.view_layer.objects.active = obj
    with bpy.context.temp_override(object=obj):
        assert bpy.ops.volray.clip_add() == {"FINISHED"}
        assert bpy.ops.volray.clip_add() == {"FINISHED"}
        assert bpy.ops.volray.clip_remove(index=0) == {"FINISHED"}
    assert len(obj.volray.clip_objects) == 1
