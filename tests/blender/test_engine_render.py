"""The VOLRAY engine end to end: object + file on disk -> bpy.ops.render.render -> EXR on disk.

The EXR is read back with the independent OpenEXR package and compared with the closed form of
a uniform box, ``Chat * (1 - exp(-kappa * chord))``, per pixel, for a camera outside and one
inside the box. Tolerance 2e-5 away from the silhouette, 2e-3 on it (float32 grazing rays).
"""

import math
from types import SimpleNamespace

import bpy  # noqa: E402 (the tier conftest fails without it)
import numpy as np
import pytest

from volray.addon.io import tf_json

CHAT = (0.9, 0.5, 0.25)
ALPHA_REF = 0.3  # per L_ref = 1 world unit
W, H = 48, 40


def write_nrrd(folder, array, spacing):
    nz, ny, nx = array.shape
    (folder / "box.raw").write_bytes(np.ascontiguousarray(array, dtype="<f4").tobytes())
    header = (f"NRRD0004\ntype: float\ndimension: 3\nsizes: {nx} {ny} {nz}\n"
              f"spacings: {spacing[0]} {spacing[1]} {spacing[2]}\nendian: little\nencoding: raw\ndata file: box.raw\n")
    path = folder / "box.nhdr"
    path.write_text(header)
    return path


def uniform_tf_json():
    from volray.addon.core import transfer_function as tfm

    tf = tfm.TransferFunction(domain=(0.0, 2.0), opacity_points=((0.0, ALPHA_REF),),
                              color_points=((0.0, *CHAT),), ref_length=1.0, ref_unit="world")
    return tf_json.to_json(tf)


def read_exr_rgba(path):
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        rgba = np.asarray(f.channels()["RGBA"].pixels, dtype=np.float32)
    return rgba[::-1]  # EXR stores the top row first; VolRay images have row 0 at the bottom


def setup_scene(tmp_path, camera_location, camera_target, lens=35.0, ortho_scale=None):
    from mathutils import Vector

    from volray.addon.blender import objects

    scene = bpy.context.scene
    path = write_nrrd(tmp_path, np.ones((5, 6, 7), np.float32), spacing=(0.3, 0.25, 0.4))
    obj = objects.create_volume_object(scene.collection, "Box", str(path), {}, tf_json=uniform_tf_json())
    obj.location = (0.2, -0.1, 0.05)
    obj.rotation_euler = (0.2, 0.1, 0.5)
    obj.scale = (1.3, 0.8, 1.1)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.lens = lens
    cam.data.clip_start = 0.05
    if ortho_scale is not None:
        cam.data.type = "ORTHO"
        cam.data.ortho_scale = ortho_scale
    cam.location = camera_location
    cam.rotation_euler = (Vector(camera_target) - Vector(camera_location)).to_track_quat("-Z", "Y").to_euler()
    scene.collection.objects.link(cam)
    scene.camera = cam
    configure_exr_render(scene)
    return scene, obj


def configure_exr_render(scene):
    """The VOLRAY engine at W x H to a 32-bit RGBA EXR, transparent film, no early termination."""
    scene.render.engine = "VOLRAY"
    scene.render.resolution_x, scene.render.resolution_y = W, H
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_mode = "RGBA"
    scene.render.image_settings.color_depth = "32"
    scene.volray.early_termination = 1.0
    bpy.context.view_layer.update()


def render_to_exr(scene, path):
    from volray.addon.blender import session

    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    assert not session.current().last_render.errors, session.current().last_render.errors
    return read_exr_rgba(path), dict(session.current().last_render.stats)


def camera_rays_in_box(scene, obj):
    """The scene camera's pixel rays in float64: world ``origins`` and ``dirs``, texture-space ``o_tex`` and
    ``d_tex``, and their interval in the object's box (``t0``, ``t1``, ``hit``)."""
    from volray.addon.blender import session
    from volray.addon.blender.engine import camera_matrices
    from volray.addon.core.camera import pixel_rays, ray_box_intersect, world_rays_to_texture

    depsgraph = bpy.context.evaluated_depsgraph_get()
    view, projection = camera_matrices(depsgraph, scene.camera, W, H)
    _key, volume = session.current().resources.data_cache.get(bpy.path.abspath(obj.volray.source_path), {})
    t2w = np.array(obj.matrix_world) @ volume.texture_to_object
    origins, dirs = pixel_rays(view, projection, W, H)
    o_tex, d_tex = world_rays_to_texture(origins, dirs, t2w)
    t0, t1, hit = ray_box_intersect(o_tex, d_tex)
    return SimpleNamespace(origins=origins, dirs=dirs, o_tex=o_tex, d_tex=d_tex, t0=t0, t1=t1, hit=hit)


def uniform_image(chord):
    """The uniform box's premultiplied RGBA over chords of world length ``chord``."""
    kappa = -math.log1p(-ALPHA_REF)
    alpha = -np.expm1(-kappa * chord)
    return np.concatenate([alpha[..., None] * np.array(CHAT), alpha[..., None]], axis=-1)


def closed_form(scene, obj):
    rays = camera_rays_in_box(scene, obj)
    return uniform_image(np.where(rays.hit, rays.t1 - rays.t0, 0.0))


def assert_close(image, expected):
    hit = expected[..., 3] > 0
    edge = np.zeros_like(hit)
    for axis in (0, 1):
        for shift in (-1, 1):
            edge |= np.roll(hit, shift, axis=axis) != hit
    err = np.abs(image - expected).max(axis=-1)
    assert np.isfinite(image).all()
    assert err[~edge].max() < 2e-5, err[~edge].max()
    if edge.any():
        assert err[edge].max() < 2e-3, err[edge].max()


@pytest.mark.parametrize("where", ["outside", "inside", "ortho"])
def test_engine_renders_closed_form_box(volray, tmp_path, where):
    if where == "outside":
        scene, obj = setup_scene(tmp_path, (4.0, -5.0, 3.0), (1.4, 0.7, 1.0))
    elif where == "inside":
        scene, obj = setup_scene(tmp_path, (1.2, 0.9, 1.0), (3.0, 2.0, 1.5), lens=20.0)
    else:
        scene, obj = setup_scene(tmp_path, (4.0, -5.0, 3.0), (1.4, 0.7, 1.0), ortho_scale=4.0)
    image, stats = render_to_exr(scene, tmp_path / "box.exr")
    expected = closed_form(scene, obj)
    assert (expected[..., 3] > 0.1).sum() > 100
    assert_close(image, expected)
    assert stats["samples"] > 0 and stats["truncated_rays"] == 0


def test_missing_camera_reports_error_and_writes_nothing(volray, tmp_path):
    from volray.addon.blender import session

    scene, _obj = setup_scene(tmp_path, (4.0, -5.0, 3.0), (1.4, 0.7, 1.0))
    scene.camera = None
    with pytest.raises(RuntimeError, match="camera"):
        bpy.ops.render.render(write_still=True)
    assert not (tmp_path / "none.exr").exists()
    assert session.current().last_render.errors == [] or "camera" in session.current().last_render.errors[0]


def test_missing_file_reports_clear_error_and_keeps_object(volray, tmp_path):
    from volray.addon.blender import session

    scene, obj = setup_scene(tmp_path, (4.0, -5.0, 3.0), (1.4, 0.7, 1.0))
    obj.volray.source_path = str(tmp_path / "gone.nhdr")
    scene.render.filepath = str(tmp_path / "x.exr")
    with pytest.raises(RuntimeError, match="gone.nhdr"):  # background mode turns the report into an error
        bpy.ops.render.render(write_still=True)
    assert session.current().last_render.errors and "source path" in session.current().last_render.errors[0]
    assert not (tmp_path / "x.exr").exists()
    assert bpy.data.objects.get("Box") is obj


def test_modes_render_through_engine(volray, tmp_path):
    """Every mode renders through render() without NaN; MIP of a constant volume is Chat(1) opaque."""
    scene, obj = setup_scene(tmp_path, (4.0, -5.0, 3.0), (1.4, 0.7, 1.0))
    for mode in ("composite", "mip", "minip", "average", "iso"):
        obj.volray.mode = mode
        obj.volray.isovalue = 0.5
        image, _ = render_to_exr(scene, tmp_path / f"{mode}.exr")
        assert np.isfinite(image).all()
        if mode in ("mip", "minip", "average"):
            hit = image[..., 3] > 0.5
            assert hit.sum() > 100
            np.testing.assert_allclose(image[hit][:, :3], np.broadcast_to(CHAT, (hit.sum(), 3)), atol=1e-4)


def test_viewport_drawing_function_gives_render_pixels(volray, tmp_path):
    """view_draw() and the overlay call scene_draw.draw_scene with the view's matrices; with the
    camera's matrices it must give exactly the pixels F12 wrote (no viewport exists headless)."""
    from gpu_harness import run_on_gpu

    from volray.addon.blender.engine import camera_matrices
    from volray.addon.blender.scene_draw import draw_scene

    scene, _obj = setup_scene(tmp_path, (4.0, -5.0, 3.0), (1.4, 0.7, 1.0))
    scene.volray.jitter = scene.volray.jitter_viewport = False
    image, _ = render_to_exr(scene, tmp_path / "f12.exr")
    camera = scene.camera

    def job():
        depsgraph = bpy.context.evaluated_depsgraph_get()
        view, projection = camera_matrices(depsgraph, camera, W, H)
        return draw_scene(depsgraph, view, projection, W, H, viewport=True)

    frame = run_on_gpu(job)
    np.testing.assert_array_equal(frame.color, image)


def test_overlay_only_in_solid_and_material_preview(volray):
    from types import SimpleNamespace

    from volray.addon.blender.viewport import overlay_wanted

    def space(kind):
        return SimpleNamespace(type="VIEW_3D", shading=SimpleNamespace(type=kind))

    assert overlay_wanted(space("SOLID")) and overlay_wanted(space("MATERIAL"))
    assert not overlay_wanted(space("RENDERED")) and not overlay_wanted(space("WIREFRAME"))
    assert not overlay_wanted(None) and not overlay_wanted(SimpleNamespace(type="IMAGE_EDITOR"))


def test_unchanged_scene_rebuilds_nothing(volray, tmp_path):
    """A second render of an unchanged scene parses, bakes and uploads nothing again."""
    from volray.addon.blender import session

    scene, _obj = setup_scene(tmp_path, (4.0, -5.0, 3.0), (1.4, 0.7, 1.0))
    render_to_exr(scene, tmp_path / "a.exr")
    before = dict(session.current().resources.build_counts)
    render_to_exr(scene, tmp_path / "b.exr")
    assert session.current().resources.build_counts == before
