"""One 4D file (NIfTI, TIFF) as a time series: its time points follow the scene frame like a numbered sequence's
files (frame k + 1 shows time point k, the frame modes hold, repeat or bounce past the ends), in Blender and
through the batch command, where they are the default frames."""

from functools import partial

import bpy  # noqa: F401 (the tier conftest fails without it)
import nibabel
import numpy as np
import pytest
import tifffile
from exr_files import read_exr
from render_command import render_command


def _series(times=3):
    """``[t, z, y, x]``: time point t holds 10 t + a small ramp, so every time point is told apart."""
    ramp = np.arange(5 * 6 * 7, dtype=np.float32).reshape(5, 6, 7) / 210.0
    return np.stack([10.0 * t + ramp for t in range(times)])


def _write_nifti(path, data):
    # nibabel's array is [i, j, k, t] = [x, y, z, t]
    nibabel.save(nibabel.Nifti1Image(np.ascontiguousarray(data.transpose(3, 2, 1, 0)), np.eye(4)), str(path))
    return path


def _write_tiff(path, data):
    tifffile.imwrite(path, data.astype(np.float32), imagej=True, metadata={"axes": "TZYX"})
    return path


@pytest.mark.parametrize("writer, name", [(_write_nifti, "run.nii.gz"), (_write_tiff, "cells.tif")])
def test_the_time_points_of_one_file_follow_the_scene_frame(volray, tmp_path, writer, name):
    from volray.addon.blender import scene_volumes
    from volray.addon.blender.importer import import_volume

    data = _series()
    path = writer(tmp_path / name, data)
    obj = import_volume(str(path), sequence=True)
    assert obj.volray.use_sequence and '"time_series": true' in obj.volray.read_options
    for frame, expected_time in ((1, 0), (2, 1), (3, 2), (0, 0), (9, 2)):  # extend holds the ends
        loaded = scene_volumes.load_object(obj, np.eye(4), frame)
        np.testing.assert_allclose(loaded.volume.array, data[expected_time], atol=1e-5)
    obj.volray.frame_mode = "ping_pong"
    np.testing.assert_allclose(scene_volumes.load_object(obj, np.eye(4), 4).volume.array, data[1], atol=1e-5)
    obj.volray.frame_offset = 1  # frame f shows time point f + 1 - 1
    np.testing.assert_allclose(scene_volumes.load_object(obj, np.eye(4), 1).volume.array, data[1], atol=1e-5)


def test_without_sequence_a_4d_file_imports_one_time_point(volray, tmp_path):
    from volray.addon.blender import scene_volumes
    from volray.addon.blender.importer import import_volume

    data = _series()
    obj = import_volume(str(_write_nifti(tmp_path / "run.nii", data)), time_index=2)
    assert not obj.volray.use_sequence
    np.testing.assert_allclose(scene_volumes.load_object(obj, np.eye(4), 1).volume.array, data[2], atol=1e-5)


_cli = partial(render_command, timeout=300, check=0)


def test_the_batch_command_renders_a_4d_file_frame_by_frame(volray, tmp_path):
    data = _series()
    path = _write_nifti(tmp_path / "run.nii.gz", data)
    common = ["--size", "16x12", "--no-jitter", "--window", "0:25"]
    _cli(path, *common, "--out", tmp_path / "t_####.exr")
    frames = [read_exr(tmp_path / f"t_{k:04d}.exr")[0] for k in (1, 2, 3)]
    alphas = [float(np.mean(f["A"])) for f in frames]
    assert alphas[0] < alphas[1] < alphas[2]  # denser time points: more opacity
    _cli(path, *common, "--time-index", "1", "--out", tmp_path / "one.exr")
    np.testing.assert_allclose(read_exr(tmp_path / "one.exr")[0]["A"], frames[1]["A"], atol=1e-6)
    _cli(path, *common, "--engine", "reference", "--frames", "3", "--out", tmp_path / "r_####.exr")
    assert np.abs(read_exr(tmp_path / "r_0003.exr")[0]["A"] - frames[2]["A"]).max() < 0.02


# --- the default TF of a sequence: one for all its frames ----------------------------------------------------------


def _write_smoke(folder, scales=((1, 0.25), (2, 0.5), (4, 1.0))):
    """``smoke_0001.vdb``, ``_0002``, ``_0004``: one soft sphere, denser from file to file (frame 3 is a gap)."""
    import reader_samples as rs

    vdb = rs.openvdb_or_skip()
    n = 16
    zyx = np.indices((n, n, n), dtype=np.float32) - (n - 1) / 2
    sphere = np.clip(1.0 - np.sqrt((zyx ** 2).sum(axis=0)) / 7.0, 0.0, None).astype(np.float32)
    for number, scale in scales:
        grid = vdb.FloatGrid()
        grid.name = "density"
        grid.copyFromArray(np.ascontiguousarray(sphere * scale))
        grid.transform = vdb.createLinearTransform(0.125)
        vdb.write(str(folder / f"smoke_{number:04d}.vdb"), grid)
    return folder / "smoke_0001.vdb"


def _ramp_domain(array):
    from volray.addon.core import windowing

    return tuple(float(v) for v in windowing.data_range(array, percentiles=(0.5, 99.5)))


def test_a_sequence_without_a_tf_gets_one_default_tf_for_all_its_frames(volray, tmp_path):
    """Like the batch command: the default ramp over the first file's range, whatever frame is drawn (a
    per-frame ramp would re-window every frame, and a growing smoke would look static)."""
    from test_import import add_camera, render

    from volray.addon.blender import scene_volumes, session
    from volray.addon.blender.importer import import_volume

    _write_smoke(tmp_path)
    scene = bpy.context.scene
    scene.frame_set(2)
    obj = import_volume(str(tmp_path / "smoke_0002.vdb"), sequence=True)
    assert obj.volray.use_sequence and not obj.volray.tf_json
    tfs = {}
    for frame in range(7):
        loaded = scene_volumes.load_object(obj, np.eye(4), frame)
        tfs[frame] = scene_volumes.object_tf(obj, loaded.volume, loaded.key)
    assert len({tf.content_hash() for tf in tfs.values()}) == 1, {f: tf.domain for f, tf in tfs.items()}
    first_domain = _ramp_domain(scene_volumes.load_object(obj, np.eye(4), 1).volume.array)
    np.testing.assert_allclose(tfs[4].domain, first_domain)
    # The same TF in a fresh session (a reopened .blend), whatever frame it starts at.
    session.current().resources.data_cache.clear()
    session.current().resources._tables.clear()
    loaded = scene_volumes.load_object(obj, np.eye(4), 5)
    assert scene_volumes.object_tf(obj, loaded.volume, loaded.key).content_hash() == tfs[0].content_hash()
    add_camera((0.94, 0.94, 0.94), distance=5.0)
    scene.render.resolution_x, scene.render.resolution_y = 20, 16
    alphas = []
    for frame in (1, 2, 4):
        scene.frame_set(frame)
        alphas.append(float(render(tmp_path / f"f{frame}.exr")[..., 3].mean()))
    assert alphas[0] + 0.005 < alphas[1] < alphas[2] - 0.005, alphas  # the smoke grows, as with an explicit TF


@pytest.mark.parametrize("writer, name", [(_write_nifti, "run.nii.gz"), (_write_tiff, "cells.tif")])
def test_a_4d_file_without_a_tf_gets_the_default_tf_of_its_first_time_point(volray, tmp_path, writer, name):
    from volray.addon.blender import scene_volumes
    from volray.addon.blender.importer import import_volume

    data = _series()
    obj = import_volume(str(writer(tmp_path / name, data)), sequence=True, frame=2)
    hashes = set()
    for frame in (1, 2, 3):
        loaded = scene_volumes.load_object(obj, np.eye(4), frame)
        tf = scene_volumes.object_tf(obj, loaded.volume, loaded.key)
        np.testing.assert_allclose(tf.domain, _ramp_domain(data[0]), rtol=1e-5)
        hashes.add(tf.content_hash())
    assert len(hashes) == 1
