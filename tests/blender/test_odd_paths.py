"""Odd paths through Blender (issue 9, item 5): spaces and non-ASCII in the volume, data-file, .blend and output
paths give the same image as plain ASCII paths, for the import operator, relative paths and the engine render."""

import shutil

import bpy  # noqa: E402 (the tier conftest fails without it)
import numpy as np
import pytest

SIZE = 32
N = 10


def volume():
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, N),) * 3, indexing="ij")
    return np.clip(1.0 - np.sqrt((x - 0.2) ** 2 + y**2 + z**2), 0, 1).astype("<f4")


def write(folder, fmt, stem):
    """The same volume as .nhdr, .mhd or a name-hinted .raw in ``folder`` (created), named ``stem``."""
    folder.mkdir(parents=True, exist_ok=True)
    data_name = f"{stem}.raw" if fmt != "raw" else f"{stem}_{N}x{N}x{N}_float32.raw"
    (folder / data_name).write_bytes(volume().tobytes())
    if fmt == "raw":
        return folder / data_name
    if fmt == "nhdr":
        path = folder / f"{stem}.nhdr"
        path.write_text(f"NRRD0004\ntype: float\ndimension: 3\nsizes: {N} {N} {N}\nendian: little\n"
                        f"encoding: raw\ndata file: {data_name}\n", encoding="utf-8")
    else:
        path = folder / f"{stem}.mhd"
        path.write_text(f"NDims = 3\nDimSize = {N} {N} {N}\nElementType = MET_FLOAT\n"
                        f"ElementDataFile = {data_name}\n", encoding="utf-8")
    return path


def setup_camera():
    from mathutils import Vector

    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    cam.location = (22.0, -22.0, 20.0)  # the box spans 0..10 units: unit spacing
    cam.rotation_euler = (Vector((4.5, 4.5, 4.5)) - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.render.engine = "VOLRAY"
    scene.render.resolution_x = scene.render.resolution_y = SIZE
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"


def render_exr(path):
    import OpenEXR

    from volray.addon.blender import session

    bpy.context.scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    assert not session.current().last_render.errors, session.current().last_render.errors
    with OpenEXR.File(str(path)) as f:
        return np.asarray(f.channels()["RGBA"].pixels, dtype=np.float32)


def import_and_render(path, out, **options):
    for obj in [o for o in bpy.data.objects if o.type == "MESH"]:
        bpy.data.objects.remove(obj)
    assert bpy.ops.volray.import_raw(filepath=str(path), **options) == {"FINISHED"}
    return render_exr(out)


@pytest.mark.parametrize("fmt", ["nhdr", "mhd", "raw"])
def test_odd_paths_render_like_ascii_paths(volray, tmp_path, fmt):
    setup_camera()
    plain = import_and_render(write(tmp_path / "plain", fmt, "vol"), tmp_path / "plain.exr",
                              use_relative_path=False)
    assert plain[..., 3].max() > 0.2
    odd_path = write(tmp_path / "données" / "série 2", fmt, "crâne 1 é")
    odd = import_and_render(odd_path, tmp_path / "sortie é" / "image 1.exr", use_relative_path=False)
    obj = next(o for o in bpy.data.objects if o.type == "MESH")
    assert obj.volray.source_path == str(odd_path)
    np.testing.assert_array_equal(odd, plain)


def test_relative_odd_path_survives_save_move_and_reopen(volray, tmp_path):
    setup_camera()
    project = tmp_path / "projet à voir"
    header = write(project / "données", "nhdr", "crâne 1")
    blend = project / "scène 1.blend"
    project.mkdir(exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    assert bpy.ops.volray.import_raw(filepath=str(header), use_relative_path=True) == {"FINISHED"}
    obj = next(o for o in bpy.data.objects if o.type == "MESH")
    assert obj.volray.source_path == "//données/crâne 1.nhdr"
    before = render_exr(tmp_path / "before.exr")
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    moved = tmp_path / "déplacé ici"
    shutil.move(str(project), str(moved))  # the whole project folder moves: relative paths follow
    bpy.ops.wm.open_mainfile(filepath=str(moved / "scène 1.blend"))
    after = render_exr(tmp_path / "after.exr")
    np.testing.assert_array_equal(after, before)
