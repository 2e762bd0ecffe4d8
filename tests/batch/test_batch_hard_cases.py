"""The hard cases of issue 18 end to end at the batch command's default settings (an error bound of 1/255,
``args.BATCH_MAX_ERROR``): the smallest volumes and a binary mask against ``--engine reference``, with the
real-data tolerance (max <= 8/255, RMSE <= 1/255 of linear premultiplied RGBA). At a fixed step of half a voxel
these volumes are step error's worst case (a whole field change within one or two steps); the error bound
refines the step where, and only where, the image needs it. Volumes here are random with fixed seeds, not the
issue's own."""

import zlib

import bpy  # noqa: F401 (the tier conftest fails without it)
import numpy as np
import pytest
from exr_files import read_exr
from render_command import render_command

MAX_TOL, RMSE_TOL = 8 / 255, 1 / 255


def _render(volume, engine, out, extra=()):
    render_command(volume, "--size", "32x32", "--camera", "iso", "--engine", engine, "--out", out, *extra, check=0)
    channels, header = read_exr(out)
    return np.stack([channels[c] for c in "RGBA"], axis=-1).astype(np.float64), header


def _mask(rng):
    a = np.zeros((14, 12, 10), np.uint8)
    z, y, x = (rng.integers(2, 5, size=3))
    a[z:z + 6, y:y + 7, x:x + 5] = 1
    return a


CASES = {
    "random_2x2x2_float32": lambda rng: rng.random((2, 2, 2)).astype(np.float32),
    "ramp_2x2x2_float32": lambda rng: (np.arange(8, dtype=np.float32) * rng.uniform(1, 5)).reshape(2, 2, 2),
    "slab_1x5x7_float32": lambda rng: rng.random((1, 5, 7)).astype(np.float32),
    "mask_uint8_0_1": _mask,
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_default_batch_render_meets_the_real_data_tolerance(name, tmp_path):
    array = CASES[name](np.random.default_rng(zlib.crc32(name.encode())))  # a fixed seed per case
    nz, ny, nx = array.shape
    volume = tmp_path / f"case_{nx}x{ny}x{nz}_{array.dtype.name}.raw"
    volume.write_bytes(array.astype(array.dtype.newbyteorder("<")).tobytes())
    gpu, header = _render(volume, "gpu", tmp_path / "gpu.exr")
    ref, _ = _render(volume, "reference", tmp_path / "ref.exr")
    assert ref[..., 3].max() > 0.05, "the volume must be visible"
    diff = np.abs(gpu - ref)
    assert diff.max() <= MAX_TOL and np.sqrt(np.mean(diff**2)) <= RMSE_TOL, (name, diff.max() * 255)
    assert header["volray.max_error_certified"] == "True"
    # The bound is what the default bought: at a fixed half-voxel step the same volume is further off.
    fixed, _ = _render(volume, "gpu", tmp_path / "fixed.exr", ["--step", "0.5"])
    assert np.abs(fixed - ref).max() > diff.max()
