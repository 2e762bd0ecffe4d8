"""--clip and --crop of the batch command (issue 16): checked before any work, applied by the GPU engine and the
reference alike, moved over the frames, and recorded in the EXR metadata."""

import gzip

import bpy  # noqa: F401 (the tier conftest fails without it)
import numpy as np
import pytest
from exr_files import read_exr
from render_command import render_command
from scenes import smooth_random_volume

from volray.addon.batch import args as batch_args
from volray.addon.batch.args import BatchUsageError
from volray.addon.core.transfer_function import TransferFunction
from volray.addon.io import tf_json

SHAPE = (20, 20, 20)


cli = render_command


@pytest.mark.parametrize("argv, message", [
    (["--clip", "0,0,0,1,0"], "--clip must be 6 finite numbers X,Y,Z,NX,NY,NZ"),
    (["--clip", "0,0,0,0,0,0"], "the normal (0, 0, 0) is zero"),
    (["--clip", "0,0,0,1,0,0:0,0,0,-2,0,0"], "the two normals are opposite"),
    (["--clip", "0,0,0,1,0,nan"], "--clip must be 6 finite numbers"),
    (["--crop", "0,0,0,5,5"], "--crop must be 6 finite numbers I0,J0,K0,I1,J1,K1"),
    (["--crop", "0,0,3,5,5,3"], "--crop 0,0,3,5,5,3 is an empty box"),
    (["--clip", "0,0,0,1,0,0"] * 9, "--clip given 9 times; at most 8 clip planes per volume"),
])
def test_bad_clip_and_crop_values_are_usage_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        batch_args.parse_args(["v.nhdr", *argv])
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_values_parse_into_the_job():
    args = batch_args.parse_args(["v.nhdr", "--clip", "1,2,3,0,0,1", "--clip", "0,0,0,1,0,0:0,0,1,0,1,0",
                                  "--crop=-0.5,0,0,4,5,6.5"])  # '=' for a value starting with '-'

    assert args.clip == [((1.0, 2.0, 3.0, 0.0, 0.0, 1.0),),
                         ((0.0, 0.0, 0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0, 1.0, 0.0))]
    assert args.crop == ((-0.5, 0.0, 0.0), (4.0, 5.0, 6.5))


@pytest.fixture(scope="module")
def volume(tmp_path_factory):
    folder = tmp_path_factory.mktemp("clipping")
    path = folder / "cube.raw.gz"
    with gzip.open(path, "wb") as f:
        f.write(smooth_random_volume(SHAPE, seed=5).astype("<f4").tobytes())
    tf = folder / "tf.json"
    tf_json.save_json(TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.05), (1.0, 0.3)),
                                       colormap="viridis", ref_length=1.0, ref_unit="voxel"), tf)
    from volray.addon.batch.job import plan_job

    raw = ["--shape", ",".join(map(str, SHAPE[::-1])), "--dtype", "f32", "--size", "24x20", "--no-jitter",
           "--tf", str(tf), "--camera", "front", "--early-termination", "1"]
    centre = np.mean(plan_job(batch_args.parse_args([str(path), *raw])).box_corners, axis=0)  # world = object space
    return path, raw, centre


def test_crop_outside_the_volume_is_refused_before_any_frame(volume, tmp_path):
    path, raw, _centre = volume
    result = cli(path, *raw, "--crop", "30,0,0,40,5,5", "--out", tmp_path / "f.exr")
    assert result.returncode == 2 and "lies outside the volume (20 x 20 x 20 voxels" in result.stderr
    assert not list(tmp_path.iterdir())
    from volray.addon.batch.job import plan_job

    with pytest.raises(BatchUsageError):
        plan_job(batch_args.parse_args([str(path), *map(str, raw), "--crop=-5,-5,-5,-1,-1,-1"]))


def test_moving_clip_plane_gives_different_frames_recorded_in_the_metadata(volume, tmp_path):
    path, raw, c = volume
    start = f"{c[0]:.6g},{c[1]:.6g},{c[2] - 5:.6g},0.2,0,1"
    end = f"{c[0]:.6g},{c[1]:.6g},{c[2] + 5:.6g},0,0.2,1"
    result = cli(path, *raw, "--clip", f"{start}:{end}", "--frames", "1-3", "--out", tmp_path / "f_####.exr")
    assert result.returncode == 0, result.stderr[-3000:]
    frames = [read_exr(tmp_path / f"f_{n:04d}.exr") for n in (1, 2, 3)]
    alphas = [channels["A"].sum() for channels, _ in frames]
    assert alphas[0] > alphas[1] > alphas[2] > 0, alphas
    samples = [channels["samples"].sum() for channels, _ in frames]
    assert samples[0] > samples[1] > samples[2], samples  # the clipped part takes no samples
    header = frames[1][1]
    point_normal = [float(v) for v in header["volray.clip_planes"].split(",")]
    np.testing.assert_allclose(point_normal[:3], c, atol=1e-5)  # halfway
    assert header["volray.crop_box_index"] == "none"


def test_gpu_and_reference_apply_the_same_clip_and_crop(volume, tmp_path):
    path, raw, c = volume
    cuts = ["--clip", f"{c[0]:.6g},{c[1]:.6g},{c[2]:.6g},0.3,-0.5,0.8", "--crop=2,-0.5,1,15,19.5,17"]
    for engine in ("gpu", "reference"):
        result = cli(path, *raw, *cuts, "--engine", engine, "--step", "0.25", "--out", tmp_path / f"{engine}.exr")
        assert result.returncode == 0, result.stderr[-3000:]
    (gpu, header), (ref, ref_header) = read_exr(tmp_path / "gpu.exr"), read_exr(tmp_path / "reference.exr")
    full = cli(path, *raw, "--out", tmp_path / "full.exr")
    assert full.returncode == 0
    uncut, _ = read_exr(tmp_path / "full.exr")
    assert np.abs(uncut["A"] - ref["A"]).max() > 0.1, "the cuts must change the image"
    for ch in "RGBA":
        assert np.abs(gpu[ch] - ref[ch]).max() < 0.01, ch  # the quarter-voxel step's error
    assert header["volray.crop_box_index"] == ref_header["volray.crop_box_index"] == "2.0,-0.5,1.0,15.0,19.5,17.0"
    assert header["volray.clip_planes"] == ref_header["volray.clip_planes"] != "none"


def test_crop_outside_cuts_the_box_out_on_the_gpu_and_in_the_reference(volume, tmp_path):
    path, raw, _c = volume
    box = "--crop=4,3,2,15,14,16"
    renders = {}
    for engine in ("gpu", "reference"):
        for keep in ("inside", "outside"):
            flag = ["--crop-outside"] if keep == "outside" else []
            out = tmp_path / f"{engine}_{keep}.exr"
            result = cli(path, *raw, box, *flag, "--engine", engine, "--step", "0.25", "--out", out)
            assert result.returncode == 0, result.stderr[-3000:]
            renders[engine, keep] = read_exr(out)
    full = cli(path, *raw, "--engine", "reference", "--out", tmp_path / "full.exr")
    assert full.returncode == 0, full.stderr[-3000:]
    whole, _ = read_exr(tmp_path / "full.exr")
    (inside, _), (outside, header) = renders["reference", "inside"], renders["reference", "outside"]
    assert inside["A"].max() > 0.1 and np.abs(whole["A"] - outside["A"]).max() > 0.1, "the box must cut"
    # Optical depths add along every ray: the box's part and the rest make the whole.
    np.testing.assert_allclose((1 - inside["A"]) * (1 - outside["A"]), 1 - whole["A"], atol=1e-5)
    gpu, gpu_header = renders["gpu", "outside"]
    for ch in "RGBA":
        assert np.abs(gpu[ch] - outside[ch]).max() < 0.01, ch  # the quarter-voxel step's error
    uncut = cli(path, *raw, "--step", "0.25", "--out", tmp_path / "gpu_full.exr")
    assert uncut.returncode == 0, uncut.stderr[-3000:]
    # The cut-out part takes no samples: the two renders' segments are the whole's, up to the pieces' partial ones.
    pieces = gpu["samples"] + renders["gpu", "inside"][0]["samples"]
    assert np.all(np.abs(pieces - read_exr(tmp_path / "gpu_full.exr")[0]["samples"]) <= 3)
    assert header["volray.crop_keeps"] == gpu_header["volray.crop_keeps"] == "outside"


def test_crop_outside_needs_a_box_that_leaves_something(volume, tmp_path, capsys):
    path, raw, _c = volume
    with pytest.raises(SystemExit) as exc:
        batch_args.parse_args([str(path), "--crop-outside"])
    assert exc.value.code == 2 and "--crop-outside needs --crop" in capsys.readouterr().err
    result = cli(path, *raw, "--crop=-1,-1,-1,20,20,20", "--crop-outside", "--out", tmp_path / "f.exr")
    assert result.returncode == 2 and "cuts the whole volume away" in result.stderr
    assert not list(tmp_path.iterdir())
