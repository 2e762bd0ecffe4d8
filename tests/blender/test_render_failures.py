"""A render that fails says why and leaves the scene and earlier frames intact (issue 9, item 6).

Failures simulated: a shader that does not compile (``gpu_shaders.glsl_source`` returns broken GLSL for one
file), out of memory (the volume upload raises ``MemoryError``), a missing or corrupt data file, an invalid TF.
Each must put the reason in the session's ``last_render.errors`` and make ``bpy.ops.render.render`` raise
``RuntimeError`` with it (background mode turns the engine's error report into one); the objects and their
settings, and an output file written before, stay as they were; after the cause is removed the next render works.
"""

import hashlib

import bpy  # noqa: E402 (the tier conftest fails without it)
import numpy as np
import pytest

from volray.addon.io import tf_json

SIZE = 32


@pytest.fixture
def scene(volray, tmp_path):
    from mathutils import Vector

    from volray.addon.blender import objects
    from volray.addon.core import transfer_function as tfm

    n = 10
    data = np.linspace(0.0, 1.0, n**3, dtype="<f4").reshape(n, n, n)
    (tmp_path / "vol.raw").write_bytes(data.tobytes())
    header = tmp_path / "vol.nhdr"
    header.write_text(f"NRRD0004\ntype: float\ndimension: 3\nsizes: {n} {n} {n}\nspacings: 0.1 0.1 0.1\n"
                      "endian: little\nencoding: raw\ndata file: vol.raw\n")
    tf = tfm.TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.1), (1.0, 0.9)), colormap="viridis",
                              ref_length=0.2, ref_unit="world")
    scn = bpy.context.scene
    objects.create_volume_object(scn.collection, "Vol", str(header), {}, tf_json=tf_json.to_json(tf))
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scn.collection.objects.link(cam)
    scn.camera = cam
    cam.location = (2.2, -2.2, 2.0)
    cam.rotation_euler = (Vector((0.45, 0.45, 0.45)) - cam.location).to_track_quat("-Z", "Y").to_euler()
    scn.render.engine = "VOLRAY"
    scn.render.resolution_x = scn.render.resolution_y = SIZE
    scn.render.resolution_percentage = 100
    # Blender writes date, time and render time into EXR metadata: off, so equal pixels give equal files.
    scn.render.use_stamp_date = scn.render.use_stamp_time = scn.render.use_stamp_render_time = False
    scn.render.image_settings.file_format = "OPEN_EXR"
    scn.render.image_settings.color_depth = "32"
    scn.render.film_transparent = True
    scn.render.filepath = str(tmp_path / "frame_")
    return scn


def snapshot(scene):
    """Everything a failed render must leave alone: objects, their VolRay settings and transforms."""
    out = {}
    for obj in scene.objects:
        vr = getattr(obj, "volray", None)
        out[obj.name] = {"matrix": [list(r) for r in obj.matrix_world], "type": obj.type,
                         "volray": {k: getattr(vr, k) for k in ("source_path", "read_options", "tf_json", "mode",
                                                                "isovalue", "is_volume")} if vr else None}
    out["scene"] = {"camera": scene.camera.name, "engine": scene.render.engine, "frame": scene.frame_current,
                    "step": scene.volray.step_voxels}
    return out


def file_digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest(), path.stat().st_mtime_ns


def render_still(scene, path):
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)


def assert_fails_cleanly(scene, tmp_path, expected):
    """Render a good frame, then the failing one to the same file: error reported, nothing changed."""
    from volray.addon.blender import session

    good = tmp_path / "still.exr"
    before = snapshot(scene)
    with pytest.raises(RuntimeError, match=expected):
        render_still(scene, good)
    errors = session.current().last_render.errors
    assert errors and expected.lower() in errors[0].lower(), errors
    assert snapshot(scene) == before
    return before


@pytest.fixture
def earlier_frame(scene, tmp_path):
    """A frame rendered and written before the failure; its bytes and mtime must survive."""
    from volray.addon.blender import session

    path = tmp_path / "still.exr"
    render_still(scene, path)
    assert not session.current().last_render.errors and path.is_file()
    return path, file_digest(path)


def render_works_again(scene, tmp_path):
    from volray.addon.blender import session

    render_still(scene, tmp_path / "after.exr")
    assert not session.current().last_render.errors and (tmp_path / "after.exr").is_file()


def test_shader_compile_error_is_reported(scene, tmp_path, earlier_frame, monkeypatch):
    from volray import gpu_shaders

    real = gpu_shaders.glsl_source

    def broken(name):
        text = real(name)
        return text + "\nthis is not GLSL;\n" if name == "march_composite.glsl" else text

    gpu_shaders.free_shaders()
    monkeypatch.setattr(gpu_shaders, "glsl_source", broken)
    assert_fails_cleanly(scene, tmp_path, "rendering failed")
    from volray.addon.blender import session

    error = session.current().last_render.errors[0].lower()
    assert "shader" in error or "compile" in error
    assert file_digest(earlier_frame[0]) == earlier_frame[1]
    assert gpu_shaders.compiled_variants() == []  # nothing broken was cached
    monkeypatch.setattr(gpu_shaders, "glsl_source", real)
    render_works_again(scene, tmp_path)


def test_out_of_memory_on_upload_is_reported(scene, tmp_path, earlier_frame, monkeypatch):
    from volray.addon.blender import session
    from volray.addon.render import textures

    def no_memory(array, plan=None):
        raise MemoryError(f"cannot allocate a {array.nbytes}-byte 3D texture")

    session.current().resources.free_all()  # the earlier frame's texture would be reused
    monkeypatch.setattr(textures, "upload_volume", no_memory)
    assert_fails_cleanly(scene, tmp_path, "MemoryError: cannot allocate")
    assert session.current().resources.stats()["volumes"] == 0  # no half-made entry is cached
    assert file_digest(earlier_frame[0]) == earlier_frame[1]
    monkeypatch.undo()
    render_works_again(scene, tmp_path)


def test_missing_data_file_is_reported(scene, tmp_path, earlier_frame):
    from volray.addon.blender import session

    session.current().resources.free_all()
    data = tmp_path / "vol.raw"
    data.rename(tmp_path / "moved.raw")
    assert_fails_cleanly(scene, tmp_path, "vol.raw")
    error = session.current().last_render.errors[0]
    assert "does not exist" in error and "Vol" in error
    assert file_digest(earlier_frame[0]) == earlier_frame[1]
    (tmp_path / "moved.raw").rename(data)
    render_works_again(scene, tmp_path)


def test_corrupt_header_is_reported(scene, tmp_path, earlier_frame):
    header = tmp_path / "vol.nhdr"
    good = header.read_text()
    header.write_text(good.replace("sizes: 10 10 10", "sizes: 10 10"))
    assert_fails_cleanly(scene, tmp_path, "needs 3 sizes")
    assert file_digest(earlier_frame[0]) == earlier_frame[1]
    header.write_text(good)
    render_works_again(scene, tmp_path)


def test_invalid_tf_is_reported(scene, tmp_path, earlier_frame):
    obj = bpy.data.objects["Vol"]
    good = obj.volray.tf_json
    obj.volray.tf_json = good.replace('"gamma": 1.0', '"gamma": -1.0')
    assert_fails_cleanly(scene, tmp_path, "transfer function is invalid")
    assert obj.volray.tf_json != good  # the user's (bad) text is kept for them to fix, not replaced
    assert file_digest(earlier_frame[0]) == earlier_frame[1]
    obj.volray.tf_json = good
    render_works_again(scene, tmp_path)


def test_failed_frame_of_an_animation_keeps_the_earlier_frames(scene, tmp_path, monkeypatch):
    from volray.addon.blender import scene_volumes

    scene.frame_start, scene.frame_end = 1, 3
    scene.render.filepath = str(tmp_path / "anim_")
    bpy.ops.render.render(animation=True)
    frames = [tmp_path / f"anim_{f:04d}.exr" for f in (1, 2, 3)]
    assert all(p.is_file() for p in frames)
    digests = [file_digest(p) for p in frames]
    real = scene_volumes.collect_draw_items

    def fail_on_frame_2(depsgraph, *args, **kwargs):
        if depsgraph.scene.frame_current == 2:
            raise scene_volumes.SceneVolumeError("Vol: simulated failure on frame 2")
        return real(depsgraph, *args, **kwargs)

    monkeypatch.setattr(scene_volumes, "collect_draw_items", fail_on_frame_2)
    scene.render.use_overwrite = True
    before = snapshot(scene)
    with pytest.raises(RuntimeError, match="frame 2"):
        bpy.ops.render.render(animation=True)
    assert file_digest(frames[0])[0] == digests[0][0]  # frame 1 was re-rendered identically
    assert file_digest(frames[1]) == digests[1]  # the failed frame's earlier file is untouched
    assert file_digest(frames[2]) == digests[2]  # rendering stopped at the failure
    snap = snapshot(scene)
    snap["scene"]["frame"] = before["scene"]["frame"]  # an animation render moves the current frame
    assert snap == before
