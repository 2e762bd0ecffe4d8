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
