"""The viewport path end to end in bpy (no viewport exists headless: its drawing function is called with the
camera's matrices): progressive refinement settles on the F12 pixels with every read-back refused, redraws
rebuild only what changed, depsgraph updates are classified, and F12 draws meshes that end the rays."""

import bpy  # noqa: F401 (the tier conftest fails without it)
import numpy as np
import pytest
from gpu_harness import run_on_gpu
from test_engine_render import H, W, render_to_exr, setup_scene
from viewport_checks import refuse_readbacks, texture_pixels


class Clock:
    """Each call is one redraw later; every level takes the same time, so refinement learns a full-frame cost."""

    def __init__(self, seconds=0.01):
        self.now, self.seconds = 0.0, seconds

    def __call__(self):
        self.now += self.seconds
        return self.now


def _settle(scene, camera, key, clock, with_meshes=False):
    """Redraw one view until refinement stops; returns the levels drawn and each frame's pixels."""
    from volray.addon.blender import viewport
    from volray.addon.blender.engine import camera_matrices

    depsgraph = bpy.context.evaluated_depsgraph_get()
    view, projection = camera_matrices(depsgraph, camera, W, H)
    levels, images = [], []
    for _ in range(10):
        frame, level, more = viewport.render_view(depsgraph, view, projection, W, H, key, with_meshes, clock)
        levels.append(level)
        images.append(texture_pixels(frame.color, frame.width, frame.height))
        if not more:
            return levels, images
    raise AssertionError("refinement did not settle in 10 redraws")


def test_refinement_settles_on_the_f12_pixels_without_reading_back(volray, tmp_path, monkeypatch):
    scene, _obj = setup_scene(tmp_path, (4.0, -5.0, 3.0), (1.4, 0.7, 1.0))
    scene.volray.jitter = scene.volray.jitter_viewport = False
    image, _ = render_to_exr(scene, tmp_path / "f12.exr")
    refuse_readbacks(monkeypatch)
    levels, images = run_on_gpu(lambda: _settle(scene, scene.camera, "settle", Clock()))
    assert levels[0].stride > 1 and levels[0].step_scale > 1  # the first redraw after a change is coarse
    assert levels[-1].final and [lv.work for lv in levels] == sorted(lv.work for lv in levels)
    np.testing.assert_allclose(images[-1], image, atol=1e-6)
    # A coarse level's longer step does not change the exposure: the opacity correction is exact, so on this
    # uniform box four times the step gives the same pixels (its fewer pixels only sample the frustum coarser).
    from volray.addon.blender.engine import camera_matrices
    from volray.addon.blender.scene_draw import draw_scene_gpu

    def coarse_step():
        depsgraph = bpy.context.evaluated_depsgraph_get()
        view, projection = camera_matrices(depsgraph, scene.camera, W, H)
        return texture_pixels(draw_scene_gpu(depsgraph, view, projection, W, H, step_scale=4.0).color, W, H)

    np.testing.assert_allclose(run_on_gpu(coarse_step), image, atol=2e-5)


def test_a_learnt_frame_time_picks_the_level_that_fits_the_budget(volray, tmp_path):
    from mathutils import Vector

    scene, _obj = setup_scene(tmp_path, (4.0, -5.0, 3.0), (1.4, 0.7, 1.0))
    scene.volray.frame_budget = 0.05
    clock = Clock(seconds=0.03)  # every redraw takes 30 ms, whatever its level: full frames look cheap
    run_on_gpu(lambda: _settle(scene, scene.camera, "budget", clock))
    scene.camera.location += Vector((0.3, 0.0, 0.0))
    bpy.context.view_layer.update()
    from volray.addon.blender import session

    refinement = session.current().refinement("budget")
    full = refinement.full_seconds  # learnt from the first chain: every level took 30 ms
    levels, _images = run_on_gpu(lambda: _settle(scene, scene.camera, "budget", clock))
    # the first redraw after the move: the finest level whose predicted time fits the 50 ms budget
    fitting = [level for level in refinement.levels if full * level.work <= 0.05]
    assert levels[0] == fitting[-1] and not levels[0].final and levels[-1].final


def test_unchanged_redraws_build_nothing_and_a_camera_move_uploads_nothing(volray, tmp_path):
    from volray.addon.blender import session, viewport
    from volray.addon.blender.engine import camera_matrices
    from volray.addon.core import transfer_function as tfm
    from volray.addon.core.camera import look_at
    from volray.addon.io import tf_json

    scene, obj = setup_scene(tmp_path, (4.0, -5.0, 3.0), (1.4, 0.7, 1.0))
    state = session.current()
    tf = tfm.TransferFunction(domain=(0.0, 2.0), opacity_points=((0.0, 0.5),), color_points=((0.0, 0.2, 0.4, 0.9),),
                              ref_length=1.0, ref_unit="world")

    def counts():
        return dict(state.resources.build_counts), dict(state.frame_cache().created)

    def settle(view, projection):
        depsgraph = bpy.context.evaluated_depsgraph_get()
        clock = Clock()
        while viewport.render_view(depsgraph, view, projection, W, H, "count", False, clock)[2]:
            pass

    def job():  # one GPU job, so no depsgraph update comes between the redraws
        depsgraph = bpy.context.evaluated_depsgraph_get()
        view, projection = camera_matrices(depsgraph, scene.camera, W, H)
        settle(view, projection)
        first = counts()
        settle(view, projection)  # nothing changed
        unchanged = counts()
        settle(look_at((4.2, -4.9, 3.0), (1.4, 0.7, 1.0)), projection)  # the view moved
        return first, unchanged, counts()

    def after_tf_change():
        depsgraph = bpy.context.evaluated_depsgraph_get()
        view, projection = camera_matrices(depsgraph, scene.camera, W, H)
        settle(view, projection)
        return counts()

    first, unchanged, moved = run_on_gpu(job)
    obj.volray.tf_json = tf_json.to_json(tf)  # the TF changed
    obj.update_tag()  # as an edit in the UI does (a script's assignment alone does not reach the evaluated copy)
    bpy.context.view_layer.update()
    new_tf = run_on_gpu(after_tf_change)
    assert unchanged == first
    (builds, frames), (moved_builds, moved_frames) = first, moved
    assert moved_builds == builds  # no volume, LUT or table built again for a camera move
    assert moved_frames["targets"] == frames["targets"]  # the same sizes' targets
    assert moved_frames["uniform_updates"] > frames["uniform_updates"]  # only the parameters went up
    tf_builds = new_tf[0]
    assert tf_builds.get("lut", 0) > builds.get("lut", 0)  # the new TF's tables
    assert tf_builds.get("volume", 0) == builds.get("volume", 0)  # the voxels were not uploaded again


def test_depsgraph_updates_are_classified_and_restart_refinement(volray):
    from types import SimpleNamespace

    from volray.addon.blender import scene_changes, session

    camera = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    mesh = bpy.data.objects.new("M", bpy.data.meshes.new("M"))
    updates = [SimpleNamespace(id=camera, is_updated_geometry=False, is_updated_transform=True),
               SimpleNamespace(id=mesh, is_updated_geometry=True, is_updated_transform=False),
               SimpleNamespace(id=mesh, is_updated_geometry=False, is_updated_transform=True),
               SimpleNamespace(id=bpy.context.scene, is_updated_geometry=False, is_updated_transform=False)]
    before = session.current().changes.revision
    kinds = scene_changes.record_updates(SimpleNamespace(updates=updates))
    assert kinds == {"camera": 1, "data": 1, "transform": 1, "settings": 1}
    assert session.current().changes.revision == before + 4


def _cube(name, location, size, color):
    import bmesh

    mesh = bpy.data.meshes.new(name)
    bm = bmesh.new()
    bmesh.ops.create_cube(bm, size=size)
    bm.to_mesh(mesh)
    bm.free()
    material = bpy.data.materials.new(name)
    material.diffuse_color = (*color, 1.0)
    mesh.materials.append(material)
    obj = bpy.data.objects.new(name, mesh)
    obj.location = location
    bpy.context.scene.collection.objects.link(obj)
    return obj


@pytest.mark.parametrize("meshes_on", [True, False])
def test_f12_draws_a_cube_that_occludes_the_volume_and_matches_the_reference(volray, tmp_path, meshes_on):
    """A cube half inside the box volume: the F12 image is the float64 reference of the volume with each ray ending
    at the cube's depth, composited over the cube's colour; with Meshes in Final Render off, the volume alone."""
    from volray.addon.blender import scene_volumes, session
    from volray.addon.blender.engine import camera_matrices
    from volray.addon.core import reference
    from volray.addon.core.camera import pixel_rays
    from volray.addon.render import mesh_pass

    scene, obj = setup_scene(tmp_path, (4.0, -5.0, 3.0), (1.4, 0.7, 1.0))
    scene.volray.jitter = False
    scene.volray.render_meshes = meshes_on
    cube = _cube("Cube", (1.3, -0.2, 1.0), 1.3, (0.1, 0.7, 0.2))  # its far half inside the volume
    bpy.context.view_layer.update()
    image, _ = render_to_exr(scene, tmp_path / "f12.exr")

    def meshes_job():
        depsgraph = bpy.context.evaluated_depsgraph_get()
        view, projection = camera_matrices(depsgraph, scene.camera, W, H)
        from volray.addon.blender import scene_meshes

        drawn = scene_meshes.collect_meshes(depsgraph)
        targets = mesh_pass.draw_meshes(drawn, view, projection, W, H, mesh_pass.MeshCache())
        return view, projection, mesh_pass.read_meshes(targets)

    view, projection, (mesh_rgba, mesh_depth) = run_on_gpu(meshes_job)
    assert {m.key[0] for m in session.current().mesh_frames.values()} == {cube.name}  # not the volume's own box
    covered = mesh_depth < 1.0
    assert covered.mean() > 0.05
    # the cube's depth as each ray's end, in world distance along the ray
    origins, dirs = pixel_rays(view, projection, W, H)
    ndc = np.stack(np.meshgrid((np.arange(W) + 0.5) / W * 2 - 1, (np.arange(H) + 0.5) / H * 2 - 1), -1)
    clip = np.concatenate([ndc, 2.0 * mesh_depth[..., None] - 1.0, np.ones((H, W, 1))], -1)
    world = clip @ np.linalg.inv(projection @ view).T
    t_mesh = np.where(covered, np.einsum("hwc,hwc->hw", world[..., :3] / world[..., 3:] - origins, dirs), np.inf)
    loaded = scene_volumes.load_object(obj, np.array(obj.matrix_world))
    texture_to_world = np.array(obj.matrix_world) @ loaded.volume.texture_to_object
    tf = scene_volumes.object_tf(obj, loaded.volume, loaded.key).bake(voxel_size=loaded.world_voxel)
    ends = t_mesh if meshes_on else None
    ref, _info = reference.render_reference(loaded.volume.array, texture_to_world, tf.lookup, view, projection, W, H,
                                            ray_end=ends)
    expected = ref + (1.0 - ref[..., 3:4]) * mesh_rgba if meshes_on else ref
    edges = np.zeros((H, W), bool)
    for axis in (0, 1):
        for shift in (-1, 1):
            edges |= np.roll(covered, shift, axis) != covered
            edges |= np.roll(ref[..., 3] > 0, shift, axis) != (ref[..., 3] > 0)
    err = np.abs(image - expected).max(axis=-1)
    assert err[~edges].max() < 2e-3, err[~edges].max()
    if meshes_on:
        # where the cube is in front of the volume, the volume behind it is hidden: the pixel is the cube's
        # colour over only the volume between the camera and the cube
        hidden = covered & ~edges
        unoccluded, _ = reference.render_reference(loaded.volume.array, texture_to_world, tf.lookup, view,
                                                   projection, W, H)
        assert (np.abs(unoccluded - ref).max(axis=-1)[hidden] > 0.02).any(), "the cube must hide some volume"


def test_rendered_viewport_with_meshes_settles_on_the_f12_pixels(volray, tmp_path, monkeypatch):
    """Rendered mode draws what F12 draws: the volumes over the meshes, rays ending at them, on the GPU."""
    from volray.addon.blender import viewport
    from volray.addon.blender.engine import camera_matrices

    scene, _obj = setup_scene(tmp_path, (4.0, -5.0, 3.0), (1.4, 0.7, 1.0))
    scene.volray.jitter = scene.volray.jitter_viewport = False
    _cube("Cube", (1.3, -0.2, 1.0), 1.3, (0.1, 0.7, 0.2))
    bpy.context.view_layer.update()
    image, _ = render_to_exr(scene, tmp_path / "f12.exr")
    refuse_readbacks(monkeypatch)

    def job():
        depsgraph = bpy.context.evaluated_depsgraph_get()
        view, projection = camera_matrices(depsgraph, scene.camera, W, H)
        clock = Clock()
        while True:
            frame, _level, more = viewport.render_view(depsgraph, view, projection, W, H, "meshes", False, clock,
                                                       draw_meshes=True)
            if not more:
                return texture_pixels(frame.color, W, H)

    pixels = run_on_gpu(job)
    assert (np.abs(image[..., 1] - image[..., 0]) > 0.2).sum() > 20  # the green cube is in the picture
    np.testing.assert_allclose(pixels, image, atol=1e-5)


def test_coarse_levels_draw_a_cached_pyramid_level_and_the_settled_one_the_data(volray, tmp_path, monkeypatch):
    """Issue 20's preview: while refining, a volume larger than the preview budget is drawn from its cached
    pyramid level (the same box, fewer voxels); the full level draws the data and equals F12."""
    from volray.addon.blender import scene_volumes, session, viewport
    from volray.addon.render import preparation

    monkeypatch.setenv("VOLRAY_CACHE_DIR", str(tmp_path / "pyramids"))
    scene, obj = setup_scene(tmp_path, (4.0, -5.0, 3.0), (1.4, 0.7, 1.0))
    scene.volray.jitter = scene.volray.jitter_viewport = False
    image, _ = render_to_exr(scene, tmp_path / "f12.exr")
    state = session.current()
    loaded = scene_volumes.load_object(obj, np.array(obj.matrix_world))
    factors = preparation.ensure_pyramid(loaded.key, loaded.volume.array, state.resources, obj.name)
    assert factors, "the pyramid must be stored for this test"
    monkeypatch.setattr(viewport, "PREVIEW_TEXELS", loaded.volume.array.size // 4)  # the data is over the budget
    before = state.resources.build_counts.get("pyramid_level", 0)
    levels, images = run_on_gpu(lambda: _settle(scene, scene.camera, "pyramid", Clock()))
    assert state.resources.build_counts.get("pyramid_level", 0) > before  # the coarse levels read a level
    assert levels[-1].final
    np.testing.assert_allclose(images[-1], image, atol=1e-6)
    assert images[0][..., 3].max() > 0.1  # the preview shows the volume
