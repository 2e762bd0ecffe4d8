"""Reproducible cameras (issue 19): every EXR of the batch command records the matrices it was rendered with
(``volray.view_matrix``, ``volray.projection_matrix``, ``volray.texture_to_world``: row-major, 16 numbers written
with repr), so an image can be rendered again from its file alone; the Blender engine's stamp fields carry the
camera's matrices for ``blender -b`` renders too.

The re-render goes through the float64 reference (``core.reference.render_reference``) with the file's
matrices, the file's TF (``volray.tf``) and the volume: a reference-engine file is reproduced to float32
rounding (max 1e-6), a GPU file within the GPU-against-reference tolerance of
``test_batch_cli.test_reference_engine_agrees_with_gpu`` at step 0.25 voxel (max 0.025, RMSE 0.0025; measured
there 0.0003 / 0.00002).
"""

import gzip

import bpy  # the tier conftest fails without it
import numpy as np
import OpenEXR
import pytest
from exr_files import read_exr
from scenes import smooth_random_volume
from test_batch_cli import RAW, SHAPE, SMALL, cli

from volray.addon.core.camera import matrix_text, parse_matrix


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """A smooth raw volume (``test_batch_cli``'s layout) and a semi-opaque TF file."""
    from volray.addon.core import transfer_function as tfm
    from volray.addon.io import tf_json

    folder = tmp_path_factory.mktemp("camera_data")
    with gzip.open(folder / "smooth.raw.gz", "wb") as f:
        f.write(smooth_random_volume(SHAPE[::-1], seed=5).astype("<f4").tobytes())
    tf = tfm.TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (0.35, 0.0), (0.7, 0.15), (1.0, 0.4)),
                              colormap="viridis", ref_length=1.0, ref_unit="voxel")
    tf_json.save_json(tf, folder / "tf.json")
    return {"volume": folder / "smooth.raw.gz", "tf": folder / "tf.json"}


def _world_voxel(texture_to_world, shape_xyz):
    axes = np.asarray(texture_to_world)[:3, :3] / np.asarray(shape_xyz, np.float64)
    return float(np.linalg.norm(axes, axis=0).min())


def _rerender(header, volume):
    """The file's image again, from its header and the volume: float64 reference, row 0 at the top (file order)."""
    from volray.addon.core.reference import render_reference
    from volray.addon.io import tf_json

    view, projection = parse_matrix(header["volray.view_matrix"]), parse_matrix(header["volray.projection_matrix"])
    t2w = parse_matrix(header["volray.texture_to_world"])
    lut = tf_json.from_json(header["volray.tf"]).bake(voxel_size=_world_voxel(t2w, SHAPE))
    height, width = 40, 48
    rgba, _info = render_reference(volume, t2w, lut.lookup, view, projection, width, height)
    return rgba[::-1]


def test_matrix_text_round_trips_exactly():
    rng = np.random.default_rng(4)
    for _ in range(20):
        m = rng.normal(size=(4, 4)) * 10.0 ** rng.integers(-12, 12, size=(4, 4))
        assert parse_matrix(matrix_text(m)).tobytes() == m.tobytes()
    with pytest.raises(ValueError):
        parse_matrix("1 2 3")


def test_files_record_their_camera_and_re_render_from_it(data, tmp_path):
    with gzip.open(data["volume"], "rb") as f:
        volume = np.frombuffer(f.read(), dtype="<f4").reshape(SHAPE[::-1]).astype(np.float64)
    images = {}
    for engine in ("reference", "gpu"):
        cli(data["volume"], *RAW, *SMALL, "--tf", data["tf"], "--camera", "orbit:8", "--frames", "3",
            "--step", "0.25", "--no-jitter", "--engine", engine, "--out", tmp_path / f"{engine}_####.exr", check=0)
        channels, header = read_exr(tmp_path / f"{engine}_0003.exr")
        for key in ("volray.view_matrix", "volray.projection_matrix", "volray.texture_to_world"):
            assert len(header[key].split()) == 16, key
        images[engine] = (np.stack([channels[c] for c in "RGBA"], axis=-1), header)
    # Both engines rendered the same camera: their files carry the same matrices, digit for digit.
    for key in ("volray.view_matrix", "volray.projection_matrix", "volray.texture_to_world"):
        assert images["gpu"][1][key] == images["reference"][1][key], key
    image, header = images["reference"]
    again = _rerender(header, volume)
    assert image[..., 3].max() > 0.05
    assert np.abs(again - image).max() < 1e-6
    gpu, _ = images["gpu"]
    diff = gpu - again
    assert np.abs(diff).max() < 0.025 and np.sqrt(np.mean(diff ** 2)) < 0.0025
    # A camera off by a little is seen: the next orbit frame's matrices do not reproduce the file.
    cli(data["volume"], *RAW, *SMALL, "--tf", data["tf"], "--camera", "orbit:8", "--frames", "4", "--step", "0.25",
        "--no-jitter", "--engine", "reference", "--out", tmp_path / "next_####.exr", check=0)
    _, next_header = read_exr(tmp_path / "next_0004.exr")
    assert np.abs(_rerender(next_header, volume) - image).max() > 0.01


def test_blender_stamp_fields_carry_the_camera_matrices(volray, data, tmp_path):
    """``blender -b`` renders: Blender writes the engine's stamp fields into its EXR header."""
    from mathutils import Matrix

    from volray.addon.blender import engine, objects

    scene = bpy.context.scene
    nz, ny, nx = SHAPE[::-1]
    with gzip.open(data["volume"], "rb") as f:
        (tmp_path / "v.raw").write_bytes(f.read())
    (tmp_path / "v.nhdr").write_text(f"NRRD0004\ntype: float\ndimension: 3\nsizes: {nx} {ny} {nz}\n"
                                     "spacings: 1 1 1.5\nendian: little\nencoding: raw\ndata file: v.raw\n")
    obj = objects.create_volume_object(scene.collection, "Volume", str(tmp_path / "v.nhdr"), {},
                                       tf_json=data["tf"].read_text())
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.matrix_world = Matrix.LocRotScale((60.0, -40.0, 30.0), Matrix.Rotation(1.0, 3, "X").to_quaternion(), None)
    scene.collection.objects.link(cam)
    scene.camera = cam
    scene.render.engine = "VOLRAY"
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 48, 40, 100
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.use_stamp_date = scene.render.use_stamp_time = scene.render.use_stamp_render_time = False
    scene.render.use_stamp_frame = True  # any metadata field on: Blender then writes the stamp data
    scene.render.filepath = str(tmp_path / "stamped.exr")
    bpy.ops.render.render(write_still=True)
    with OpenEXR.File(str(tmp_path / "stamped.exr")) as exr:
        header = dict(exr.header())
    depsgraph = bpy.context.evaluated_depsgraph_get()
    view, projection = engine.camera_matrices(depsgraph, scene.camera, 48, 40)
    assert parse_matrix(header["VolRay View Matrix"]).tobytes() == view.tobytes()
    assert parse_matrix(header["VolRay Projection Matrix"]).tobytes() == projection.tobytes()
    assert obj.name == "Volume"
