"""Batch rendering end to end: ``python -m tools.render_cli`` (``./volray render``) in subprocesses, the registered
``blender -c volray`` command in this process, the ``blender -b scene.blend -a`` equivalent, Dask on a loopback
cluster. Small images (48x40), few frames.

EXR files are read back with the OpenEXR package (``exr_files.read_exr``; Blender's multilayer files directly),
and loaded by Blender itself.
"""

import json
import logging
import os
import signal
import subprocess
import sys
import time
from functools import partial
from pathlib import Path

import bpy  # the tier conftest fails without it
import numpy as np
import OpenEXR
import pytest
from exr_files import read_exr
from render_command import render_command
from scenes import smooth_random_volume

from volray.addon.batch import args as batch_args
from volray.addon.batch import cameras
from volray.addon.batch.frame_exr import EXR_CHANNELS
from volray.addon.core import transfer_function as tfm
from volray.addon.core.version import volray_version
from volray.addon.io import tf_json

ROOT = Path(__file__).resolve().parents[2]
SHAPE = (24, 20, 16)  # x, y, z
RAW = ["--shape", "24,20,16", "--dtype", "f32", "--spacing", "1,1,1.5"]
SMALL = ["--size", "48x40"]


cli = partial(render_command, timeout=120)


def exr_files(folder):
    """Frames with their final names (pathlib's glob also matches hidden temporaries, which are not frames)."""
    return sorted(p.name for p in Path(folder).glob("*.exr") if not p.name.startswith("."))


def hidden_files(folder):
    return sorted(p.name for p in Path(folder).iterdir() if p.name.startswith("."))


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    folder = tmp_path_factory.mktemp("batch_data")
    nz_ny_nx = SHAPE[::-1]
    volume = smooth_random_volume(nz_ny_nx, seed=5)
    import gzip

    with gzip.open(folder / "smooth.raw.gz", "wb") as f:
        f.write(volume.astype("<f4").tobytes())
    for frame in (1, 2, 3):
        (folder / f"seq_{frame:04d}.raw").write_bytes((volume ** frame).astype("<f4").tobytes())
        body = (volume * 0.9).astype("<f4").tobytes()
        (folder / f"bad_{frame:04d}.raw").write_bytes(body[:1000] if frame == 2 else body)
    tf = tfm.TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (0.35, 0.0), (0.7, 0.15), (1.0, 0.4)),
                              colormap="viridis", ref_length=1.0, ref_unit="voxel")
    tf_json.save_json(tf, folder / "tf.json")
    return {"folder": folder, "volume": folder / "smooth.raw.gz", "tf": folder / "tf.json", "tf_obj": tf}


@pytest.fixture(scope="module")
def baseline(data, tmp_path_factory):
    """Frames 1-4 of a 4-frame orbit, one process: the files every other route must reproduce byte for byte."""
    out = tmp_path_factory.mktemp("baseline")
    result = cli(data["volume"], *RAW, *SMALL, "--tf", data["tf"], "--camera", "orbit:4",
                 "--out", out / "f_####.exr", check=0)
    return {"out": out, "result": result}


# -- output files -----------------------------------------------------------------------------------------------------


def test_exr_channels_types_and_metadata(data, baseline):
    assert exr_files(baseline["out"]) == [f"f_{i:04d}.exr" for i in range(1, 5)]
    assert hidden_files(baseline["out"]) == []
    channels, header = read_exr(baseline["out"] / "f_0002.exr")
    assert set(channels) == {"R", "G", "B", "A", "Z", "samples"}
    assert all(c.dtype == np.float32 and c.shape == (40, 48) for c in channels.values())
    a = channels["A"]
    assert 0.05 < a.max() <= 1.0 and a.min() == 0.0  # the volume is visible and the corners are empty
    for c in "RGB":
        assert np.all(channels[c] <= a + 1e-6)  # premultiplied (viridis <= 1)
    hit = a > 0.01
    assert np.all(channels["samples"][hit] > 0) and np.all(channels["samples"][~(channels["Z"] < 1e9) & ~hit] >= 0)
    assert np.all(channels["Z"][channels["A"] == 0] == 1e10)
    assert np.all(channels["Z"][channels["Z"] < 1e9] > 0)
    assert header["volray.version"] == volray_version()
    assert header["volray.tf_hash"] == data["tf_obj"].content_hash()
    assert tf_json.from_json(header["volray.tf"]) == data["tf_obj"]
    assert header["volray.blender"] == bpy.app.version_string
    assert (header["volray.engine"], header["volray.mode"], header["volray.step_voxels"], header["volray.frame"]) == \
           ("gpu", "composite", "chosen for max_error (step_voxels_used)", "2")  # the default: an error bound
    assert float(header["volray.max_error_target"]) == pytest.approx(1 / 255)
    assert header["volray.max_error_certified"] == "True" and float(header["volray.max_error_estimate"]) <= 1 / 255
    assert header["volray.jitter"] == "seed 2" and header["volray.source"] == "smooth.raw.gz"
    assert int(header["volray.samples_total"]) == int(channels["samples"].sum())
    summary = baseline["result"].stdout
    assert "4 frames written" in summary and "start-up" in summary and "M samples/s" in summary
    assert baseline["result"].stderr.count("frame ") >= 4  # a progress line per frame (not a terminal)


def test_half_exr_and_png_preview(data, baseline, tmp_path):
    cli(data["volume"], *RAW, *SMALL, "--tf", data["tf"], "--camera", "orbit:4", "--frames", "2",
        "--half", "--png", "--out", tmp_path / "f_####.exr", check=0)
    channels, _ = read_exr(tmp_path / "f_0002.exr")
    assert all(channels[c].dtype == np.float16 for c in "RGBA")
    assert channels["Z"].dtype == np.float32 and channels["samples"].dtype == np.float32
    full, _ = read_exr(baseline["out"] / "f_0002.exr")
    np.testing.assert_allclose(channels["R"].astype(np.float32), full["R"], rtol=1e-3, atol=1e-4)
    png = bpy.data.images.load(str(tmp_path / "f_0002.png"))
    assert tuple(png.size) == (48, 40)
    pixels = np.array(png.pixels[:]).reshape(40, 48, 4)
    assert pixels[..., 3].max() > 0.05 and pixels[0, 0, 3] == 0.0


def test_reference_engine_agrees_with_gpu(data, tmp_path):
    """Same scene, camera and TF table; the reference is the converged float64 integral.

    Stated tolerance at step 0.25 voxel: composite max |diff| < 0.025 and RMSE < 0.0025 (measured 0.0003 /
    0.00002 since plain sampling takes each segment's midpoint, second order: max 0.0015 / 0.0003 / 0.0001 at
    steps 0.5 / 0.25 / 0.125; it was 0.017 / 0.0018 when first order), MIP max < 0.01 and RMSE < 0.001
    (measured 0.0048 / 0.0002: the sampled maximum lies below the true one).
    """
    errors = {}
    for mode in ("composite", "mip"):
        for engine in ("gpu", "reference"):
            cli(data["volume"], *RAW, *SMALL, "--tf", data["tf"], "--camera", "iso", "--mode", mode,
                "--step", "0.25", "--no-jitter", "--engine", engine, "--out", tmp_path / f"{mode}_{engine}.exr",
                check=0)
        gpu, _ = read_exr(tmp_path / f"{mode}_gpu.exr")
        ref, header = read_exr(tmp_path / f"{mode}_reference.exr")
        assert header["volray.engine"] == "reference" and header["volray.tf_hash"] == data["tf_obj"].content_hash()
        diff = np.stack([gpu[c] - ref[c] for c in "RGBA"])
        errors[mode] = (float(np.abs(diff).max()), float(np.sqrt(np.mean(diff ** 2))))
        assert ref["A"].max() > 0.05
    assert errors["composite"][0] < 0.025 and errors["composite"][1] < 0.0025, errors
    assert errors["mip"][0] < 0.01 and errors["mip"][1] < 0.001, errors


# -- determinism, resume, shards, Dask -------------------------------------------------------------------------------


def test_same_inputs_give_bit_identical_files(data, baseline, tmp_path):
    cli(data["volume"], *RAW, *SMALL, "--tf", data["tf"], "--camera", "orbit:4", "--out", tmp_path / "f_####.exr",
        check=0)
    for name in exr_files(baseline["out"]):
        assert (tmp_path / name).read_bytes() == (baseline["out"] / name).read_bytes(), name
    # A different seed changes the jitter, so the bytes (and the metadata) differ.
    cli(data["volume"], *RAW, *SMALL, "--tf", data["tf"], "--camera", "orbit:4", "--frames", "1", "--seed", "7",
        "--out", tmp_path / "s_####.exr", check=0)
    seeded, header = read_exr(tmp_path / "s_0001.exr")
    base, _ = read_exr(baseline["out"] / "f_0001.exr")
    assert header["volray.jitter"] == "seed 8" and not np.array_equal(seeded["R"], base["R"])


def test_resume_skips_existing_frames(data, baseline, tmp_path):
    for name in exr_files(baseline["out"]):
        if name != "f_0003.exr":
            (tmp_path / name).write_bytes((baseline["out"] / name).read_bytes())
    before = {name: (tmp_path / name).stat().st_mtime_ns for name in exr_files(tmp_path)}
    result = cli(data["volume"], *RAW, *SMALL, "--tf", data["tf"], "--camera", "orbit:4", "--resume",
                 "--out", tmp_path / "f_####.exr", check=0)
    assert "1 of 4 frames to render (3 exist)" in result.stderr
    assert {name: (tmp_path / name).stat().st_mtime_ns for name in before} == before
    assert (tmp_path / "f_0003.exr").read_bytes() == (baseline["out"] / "f_0003.exr").read_bytes()
    again = cli(data["volume"], *RAW, *SMALL, "--tf", data["tf"], "--camera", "orbit:4", "--resume",
                "--out", tmp_path / "f_####.exr", check=0)
    assert "nothing to do" in again.stderr


def test_shards_cover_all_frames_exactly_once(data, baseline, tmp_path):
    rendered = []
    for index in range(3):
        result = cli(data["volume"], *RAW, *SMALL, "--tf", data["tf"], "--camera", "orbit:4", "--shard",
                     f"{index}/3", "--out", tmp_path / "f_####.exr", check=0)
        rendered += [int(line.split()[1]) for line in result.stderr.splitlines() if line.startswith("frame ")]
    assert sorted(rendered) == [1, 2, 3, 4]
    for name in exr_files(baseline["out"]):
        assert (tmp_path / name).read_bytes() == (baseline["out"] / name).read_bytes(), name


def test_dask_cluster_gives_the_same_files(data, baseline, tmp_path):
    import distributed
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, silence_logs=logging.ERROR) as cluster:
        result = cli(data["volume"], *RAW, *SMALL, "--tf", data["tf"], "--camera", "orbit:4",
                     "--scheduler", cluster.scheduler_address, "--out", tmp_path / "f_####.exr", "--stats",
                     tmp_path / "stats.json", timeout=180, check=0)
    assert "2 Dask worker(s)" in result.stderr
    assert exr_files(tmp_path) == exr_files(baseline["out"])
    for name in exr_files(baseline["out"]):
        assert (tmp_path / name).read_bytes() == (baseline["out"] / name).read_bytes(), name
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["summary"]["workers"] == 2 and stats["summary"]["frames"] == 4
    assert len({frame["worker"] for frame in stats["frames"]}) >= 1


# -- interruption -------------------------------------------------------------------------------------------------


def _start_long_run(data, out, frames=30):
    return subprocess.Popen([sys.executable, "-m", "tools.render_cli", str(data["volume"]), *RAW, *SMALL,
                             "--tf", str(data["tf"]), "--camera", f"orbit:{frames}", "--out", str(out / "f_####.exr")],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_files(out, count, proc, timeout=60.0):
    deadline = time.monotonic() + timeout
    while len(exr_files(out)) < count:
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        assert time.monotonic() < deadline, "the run wrote no frames"
        time.sleep(0.02)


def _assert_complete(out):
    for name in exr_files(out):
        channels, _ = read_exr(out / name)  # a partial EXR would not read
        assert set(channels) == set(EXR_CHANNELS) and channels["A"].shape == (40, 48), name


def test_killed_run_leaves_no_partial_frame_and_resume_completes(data, tmp_path):
    proc = _start_long_run(data, tmp_path)
    _wait_for_files(tmp_path, 2, proc)
    proc.kill()  # SIGKILL mid-run: no handler, no cleanup
    proc.communicate(timeout=30)
    written = exr_files(tmp_path)
    assert 2 <= len(written) < 30
    _assert_complete(tmp_path)  # only whole frames carry a final name; a temporary may be left (hidden)
    result = cli(data["volume"], *RAW, *SMALL, "--tf", data["tf"], "--camera", "orbit:30", "--resume",
                 "--out", tmp_path / "f_####.exr", check=0)
    assert f"{30 - len(written)} of 30 frames to render" in result.stderr
    assert len(exr_files(tmp_path)) == 30 and hidden_files(tmp_path) == []


def test_sigterm_stops_at_a_frame_boundary(data, tmp_path):
    proc = _start_long_run(data, tmp_path)
    _wait_for_files(tmp_path, 1, proc)
    proc.send_signal(signal.SIGTERM)
    _stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, stderr[-2000:]
    assert "stopped by signal" in stderr
    assert 1 <= len(exr_files(tmp_path)) < 30 and hidden_files(tmp_path) == []
    _assert_complete(tmp_path)


# -- the blender -b route ----------------------------------------------------------------------------------------------


def _blend_scene(volray, data, folder: Path) -> Path:
    from volray.addon.blender import objects

    scene = bpy.context.scene
    objects.create_volume_object(scene.collection, "Smooth", str(data["volume"]),
                                 {"raw_options": {"shape": list(SHAPE), "dtype": "f32", "spacing": [1, 1, 1.5]}},
                                 tf_json=tf_json.to_json(data["tf_obj"]))
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(camera)
    scene.camera = camera
    camera.location = (70.0, -60.0, 50.0)
    from mathutils import Vector

    camera.rotation_euler = (Vector((12.0, 10.0, 12.0)) - camera.location).to_track_quat("-Z", "Y").to_euler()
    camera.keyframe_insert("location", frame=1)
    camera.location.x += 10.0
    camera.keyframe_insert("location", frame=2)  # an animated camera: the route must follow it
    scene.render.engine = "VOLRAY"
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 48, 40, 100
    scene.render.film_transparent = True
    scene.frame_start, scene.frame_end = 1, 2
    scene.volray.jitter = True
    scene.view_layers[0].use_pass_z = True
    settings = scene.render.image_settings
    settings.media_type = "MULTI_LAYER_IMAGE"
    settings.file_format, settings.color_depth = "OPEN_EXR_MULTILAYER", "32"
    for stamp in ("use_stamp_date", "use_stamp_time", "use_stamp_render_time"):
        setattr(scene.render, stamp, False)  # time stamps would make every file different
    scene.render.filepath = "//frames/f_####"
    path = folder / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def test_blend_renders_through_the_blender_b_route(volray, data, tmp_path):
    blend = _blend_scene(volray, data, tmp_path)
    script = (f"import sys, bpy; sys.path.insert(0, {str(ROOT)!r})\n"
              "from tools.volray_dev import registered_extension; registered_extension()\n"
              f"bpy.ops.wm.open_mainfile(filepath={str(blend)!r})\n"
              "bpy.ops.render.render(animation=True)\n")
    result = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=120,
                            check=False)
    assert result.returncode == 0, result.stderr[-3000:]
    frames = sorted((tmp_path / "frames").glob("f_*.exr"))
    assert [p.name for p in frames] == ["f_0001.exr", "f_0002.exr"]
    with OpenEXR.File(str(frames[0]), separate_channels=True) as exr:
        channels = {name: np.array(ch.pixels) for part in exr.parts for name, ch in part.channels.items()}
        header = dict(exr.parts[0].header)
    assert {"ViewLayer.Combined.R", "ViewLayer.Combined.A", "ViewLayer.Depth.Z",
            "ViewLayer.VolRay Samples.X"} <= set(channels)
    assert header["VolRay Version"] == volray_version() and header["VolRay Engine"] == "gpu"
    assert header["VolRay TF Hash"] == data["tf_obj"].content_hash() and header["VolRay Jitter"] == "seed 1"
    assert channels["ViewLayer.Combined.A"].max() > 0.05

    # The CLI with --camera-from renders the same scene (camera animation, size, frame range): same pixels.
    cli(data["volume"], *RAW, "--tf", data["tf"], "--camera-from", blend, "--max-error", "0",
        "--out", tmp_path / "cli_####.exr", check=0)  # the scene's fixed step 0.5, not the batch's error bound
    for frame in (1, 2):
        mine, _ = read_exr(tmp_path / f"cli_{frame:04d}.exr")
        with OpenEXR.File(str(tmp_path / "frames" / f"f_{frame:04d}.exr"), separate_channels=True) as exr:
            theirs = {n: np.array(c.pixels) for part in exr.parts for n, c in part.channels.items()}
        for c in "RGBA":
            np.testing.assert_array_equal(mine[c], theirs[f"ViewLayer.Combined.{c}"])
        np.testing.assert_allclose(mine["Z"], theirs["ViewLayer.Depth.Z"], rtol=1e-6)
        np.testing.assert_array_equal(mine["samples"], theirs["ViewLayer.VolRay Samples.X"])


def test_generated_camera_matches_blender_projection(volray, data):
    from volray.addon.batch.frame_renderer import FrameRenderer
    from volray.addon.batch.job import plan_job
    from volray.addon.blender import engine

    job = plan_job(batch_args.parse_args([str(data["volume"]), *RAW, "--size", "64x40", "--camera", "orbit:8"]))
    renderer = FrameRenderer(job)
    renderer.setup()
    for frame in (1, 4):
        renderer._place_camera(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        view, projection = engine.camera_matrices(depsgraph, renderer.camera, 64, 40)
        pose = cameras.camera_for_frame(cameras.CameraSpec("orbit", 8), frame, 1, np.array(job.box_corners), 64, 40)
        np.testing.assert_allclose(view, pose.view, rtol=1e-6, atol=1e-4)  # Blender stores float32
        np.testing.assert_allclose(projection, pose.projection, rtol=1e-5, atol=1e-6)


# -- errors ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("extra, message", [
    (["--size", "12"], "--size"),
    (["--frames", "5-1"], "--frames"),
    (["--shard", "3/2"], "--shard"),
    (["--mode", "volume"], "invalid choice"),
    (["--tf", "no_such_preset"], "neither a file nor a preset"),
    (["--camera", "orbit:4", "--out", "one.exr"], "has no ####"),
    (["--series", "1.2.3"], "--series is for DICOM"),
    (["--time-index", "2"], "--time-index is for"),
    (["--out", "{volume}/f.exr"], "is a file, not a folder"),
])
def test_bad_arguments_exit_2(data, extra, message):
    result = cli(data["volume"], *RAW, *[a.format(volume=data["volume"]) for a in extra])
    assert result.returncode == 2 and message in result.stderr and "usage:" in result.stderr


def test_raw_without_layout_is_a_usage_error(data):
    result = cli(data["volume"])
    assert result.returncode == 2 and "give --shape X,Y,Z and --dtype T" in result.stderr


@pytest.mark.parametrize("args, message", [
    (["{folder}/missing.nhdr"], "does not exist"),
    (["{folder}/nothing_####.raw", *RAW], "no files match"),
    (["{folder}/smooth.raw.gz", "--shape", "64,64,64", "--dtype", "f32"], "cannot read"),
    (["{folder}/smooth.raw.gz", *RAW, "--tf", "{folder}/missing_tf.json"], "transfer function file"),
    (["{folder}/smooth.raw.gz", *RAW, "--camera-from", "{folder}/missing.blend"], "--camera-from"),
])
def test_unreadable_inputs_exit_1(data, args, message):
    result = cli(*[a.format(folder=data["folder"]) for a in args])
    assert result.returncode == 1, result.stderr[-2000:]
    assert "error:" in result.stderr and message in result.stderr and "Traceback" not in result.stderr


def test_failing_frame_stops_the_run_or_is_skipped_with_keep_going(data, tmp_path):
    pattern = data["folder"] / "bad_####.raw"
    stop = cli(pattern, *RAW, *SMALL, "--out", tmp_path / "stop" / "f_####.exr")
    assert stop.returncode == 1 and "frame 2 FAILED" in stop.stderr and "--keep-going" in stop.stderr
    assert exr_files(tmp_path / "stop") == ["f_0001.exr"]
    going = cli(pattern, *RAW, *SMALL, "--keep-going", "--out", tmp_path / "going" / "f_####.exr")
    assert going.returncode == 1 and "frame 2 FAILED" in going.stderr and "bad_0002.raw" in going.stderr
    assert "1 frame(s) failed: 2" in going.stderr
    assert exr_files(tmp_path / "going") == ["f_0001.exr", "f_0003.exr"]
    assert hidden_files(tmp_path / "going") == []


def test_time_series_frames_follow_the_files(data, tmp_path):
    cli(data["folder"] / "seq_####.raw", *RAW, *SMALL, "--tf", data["tf"], "--out", tmp_path / "f_####.exr", check=0)
    assert exr_files(tmp_path) == ["f_0001.exr", "f_0002.exr", "f_0003.exr"]
    headers = [read_exr(tmp_path / name) for name in exr_files(tmp_path)]
    assert [h["volray.source"] for _c, h in headers] == ["seq_0001.raw", "seq_0002.raw", "seq_0003.raw"]
    alphas = [c["A"].sum() for c, _h in headers]
    assert alphas[0] > alphas[1] > alphas[2]  # volume ** frame: less dense every frame
    assert os.environ.get("VOLRAY_NO_SUCH_SWITCH") is None


# -- Blender reads the files -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("half", [False, True])
def test_blender_loads_the_exr_files(data, baseline, tmp_path, half):
    """Blender's own image reader takes VolRay's EXR: size, float buffer and the premultiplied RGBA, bit for bit."""
    if half:
        cli(data["volume"], *RAW, *SMALL, "--tf", data["tf"], "--camera", "orbit:4", "--frames", "2", "--half",
            "--out", tmp_path / "f_####.exr", check=0)
    path = (tmp_path if half else baseline["out"]) / "f_0002.exr"
    channels, _ = read_exr(path)
    image = bpy.data.images.load(str(path))
    try:
        assert tuple(image.size) == (48, 40) and image.is_float and image.file_format == "OPEN_EXR"
        pixels = np.array(image.pixels[:], dtype=np.float32).reshape(40, 48, 4)
    finally:
        bpy.data.images.remove(image)
    rgba = np.stack([channels[c].astype(np.float32) for c in "RGBA"], axis=-1)[::-1]  # Blender: row 0 at the bottom
    np.testing.assert_array_equal(pixels, rgba)
    assert pixels[..., 3].max() > 0.05


# -- the blender -c volray route (the registered command, in this process) ------------------------------------------


@pytest.fixture
def command(volray, monkeypatch):
    """The function the extension registers as ``blender -c volray`` (captured from register_cli_command).

    There is no ``blender`` binary in the bpy module to run ``-c``, so the command module is registered again with
    ``register_cli_command`` wrapped, and the test calls the function Blender would call.
    """
    from volray.addon.batch import command as command_module

    captured = {}
    real = bpy.utils.register_cli_command

    def capture(name, fn):
        captured[name] = fn
        return real(name, fn)

    command_module.unregister()
    monkeypatch.setattr(bpy.utils, "register_cli_command", capture)
    command_module.register()
    monkeypatch.undo()
    return captured["volray"]


def test_command_renders_the_same_files_as_volray_render(command, data, baseline, tmp_path, capsys):
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    status = command(["render", str(data["volume"]), *RAW, *SMALL, "--tf", str(data["tf"]), "--camera", "orbit:4",
                      "--frames", "2-3", "--out", str(tmp_path / "f_####.exr")])
    assert status == 0, capsys.readouterr().err[-3000:]
    assert exr_files(tmp_path) == ["f_0002.exr", "f_0003.exr"] and hidden_files(tmp_path) == []
    for name in exr_files(tmp_path):
        assert (tmp_path / name).read_bytes() == (baseline["out"] / name).read_bytes(), name
    assert "2 frames written" in capsys.readouterr().out
    assert {s: signal.getsignal(s) for s in handlers} == handlers  # the run put the signal handlers back


@pytest.mark.parametrize("argv, status, stream, message", [
    (["--help"], 0, "out", "usage: blender -c volray COMMAND"),
    ([], 2, "err", "give a command"),
    (["frobnicate"], 2, "err", "unknown command 'frobnicate'; the commands are: render"),
    (["render", "--help"], 0, "out", "usage: blender -c volray render"),
    (["render", "{volume}", *RAW, "--size", "12"], 2, "err", "--size must be WIDTHxHEIGHT"),
    (["render", "{folder}/missing.nhdr"], 1, "err", "does not exist"),
])
def test_command_exit_status_and_messages(command, data, capsys, argv, status, stream, message):
    argv = [a.format(volume=data["volume"], folder=data["folder"]) for a in argv]
    assert command(argv) == status
    output = capsys.readouterr()
    assert message in getattr(output, stream)


def test_scheduler_without_distributed_is_a_usage_error_naming_the_package(command, data, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # as in a Python without Dask
    status = command(["render", str(data["volume"]), *RAW, "--scheduler", "tcp://127.0.0.1:8786"])
    err = capsys.readouterr().err
    assert status == 2 and "usage:" in err
    assert "--scheduler needs Dask's distributed package" in err and "pip install 'dask[distributed]'" in err


def test_nan_voxels_are_reported_and_their_fill_chosen_with_nonfinite(tmp_path):
    """The batch said nothing when it replaced NaN/Inf voxels (the import warns); now the log says how many and
    what replaced them, and --nonfinite chooses, as the import's 'NaN/Inf Values' does."""
    from volray.addon.batch.job import plan_job

    values = np.arange(24 * 20 * 16, dtype=np.float32).reshape(16, 20, 24) / 100.0
    values[3, 4, 5:9] = np.nan
    values[7, 7, 7] = np.inf
    volume = tmp_path / "nan.raw"
    values.tofile(volume)
    zero = cli(volume, *RAW, "--size", "8x8", "--out", tmp_path / "zero.exr")
    assert "5 NaN/Inf voxels replaced with 0; --nonfinite chooses otherwise" in zero.stderr
    low = cli(volume, *RAW, "--size", "8x8", "--nonfinite", "min", "--out", tmp_path / "min.exr")
    assert "5 NaN/Inf voxels replaced with the smallest finite value" in low.stderr
    jobs = [plan_job(batch_args.parse_args([str(volume), *RAW, *fill])) for fill in ([], ["--nonfinite", "zero"])]
    assert jobs[0].notes and jobs[0].job_hash() == jobs[1].job_hash()  # the default fill is the readers' own
    unchanged = plan_job(batch_args.parse_args([str(volume), *RAW]))
    unchanged.notes = []
    assert unchanged.job_hash() == jobs[0].job_hash()  # the log's notes are not what the frames depend on


@pytest.mark.parametrize("preset, percentiles", [("mri", (1.0, 99.0)), ("grayscale_ramp", (0.5, 99.5)),
                                                 ("smoke_density", None), ("ct_bone", ())])
def test_a_preset_is_fitted_to_the_data_as_the_preset_table_says(data, preset, percentiles):
    """``--tf mri`` kept the builder's 0..1 window on 0..199 data (every voxel above 1 saturated); the table says
    MRI is over the data's 1-99 %, the ramp over 0.5-99.5 %, smoke over the full range, CT over its own HU."""
    from volray.addon.batch.job import plan_job
    from volray.addon.core import windowing
    from volray.addon.io.formats import read_volume

    job = plan_job(batch_args.parse_args([str(data["volume"]), *RAW, "--tf", preset]))
    domain = tuple(tf_json.from_json(job.tf_json).domain)
    if percentiles == ():
        assert domain == tfm.preset(preset).domain
    else:
        array = read_volume(data["volume"], **job.read_options).array
        assert domain == pytest.approx(windowing.data_range(array, percentiles=percentiles))
    windowed = plan_job(batch_args.parse_args([str(data["volume"]), *RAW, "--tf", preset, "--window", "2:3"]))
    assert tuple(tf_json.from_json(windowed.tf_json).domain) == (2.0, 3.0)


def test_a_level_set_vdb_renders_its_surface_in_the_batch_as_on_import(tmp_path):
    """The batch integrated a level set's signed distances (or, with --mode iso, found the box): the import reads
    it negated and draws the zero isosurface; the batch now does the same unless --mode asks otherwise."""
    from reader_samples import openvdb_or_skip

    from volray.addon.batch.job import plan_job

    vdb = openvdb_or_skip()
    sphere = vdb.createLevelSetSphere(radius=5.0, center=(0, 0, 0), voxelSize=0.5, halfWidth=3.0)
    sphere.name = "surface"
    path = tmp_path / "ls.vdb"
    vdb.write(str(path), sphere)
    job = plan_job(batch_args.parse_args([str(path), "--size", "33x33"]))
    assert (job.mode, job.isovalue, job.read_options.get("negate")) == ("iso", 0.0, True)
    assert any("is a level set" in note for note in job.notes)
    asked = plan_job(batch_args.parse_args([str(path), "--mode", "composite"]))
    assert asked.mode == "composite" and asked.read_options.get("negate") is True
    out = tmp_path / "ls.exr"
    cli(path, "--camera", "front", "--size", "33x33", "--no-jitter", "--out", out)
    channels = read_exr(out)[0]
    hit, box = int((channels["A"] > 0.5).sum()), int((channels["samples"] > 0).sum())
    # A sphere of radius 5 in its box of half-size 6.5 covers about pi / 4 (5 / 6.5)^2 = 0.46 of the box's pixels.
    assert 0.3 < hit / box < 0.62, (hit, box)


def test_half_exr_clamps_values_beyond_half_and_says_so(tmp_path):
    """--half cast values above 65504 to +inf silently (only numpy's RuntimeWarning leaked)."""
    from volray.addon.batch.frame_exr import half_overflow, write_frame_exr

    color = np.zeros((2, 3, 4), np.float32)
    color[0, 0] = (1e6, -2e5, 0.5, 1.0)
    assert half_overflow(color).startswith("2 RGBA value(s) beyond 65504")
    path = tmp_path / "h.exr"
    write_frame_exr(path, color, np.full((2, 3), 1e10), np.zeros((2, 3)), half=True)
    channels, _ = read_exr(path)
    assert channels["R"].dtype == np.float16 and float(channels["R"].max()) == 65504.0
    assert float(channels["G"].min()) == -65504.0 and np.all(np.isfinite(channels["R"]))


def test_a_4d_file_rendered_as_frames_is_not_logged_as_one_time_point(tmp_path):
    """The log said '4D file: time point 0 of 3' while every time point was rendered as a frame."""
    import nibabel

    from volray.addon.batch.job import plan_job

    path = tmp_path / "t.nii"
    nibabel.save(nibabel.Nifti1Image(np.arange(4 * 5 * 6 * 3, dtype=np.float32).reshape(4, 5, 6, 3), np.eye(4)), path)
    job = plan_job(batch_args.parse_args([str(path), "--out", str(tmp_path / "f_####.exr")]))
    assert job.frames == [1, 2, 3]
    assert not any("time point 0 of 3" in n for n in job.notes)
    assert any("3 time points, time point k at frame k + 1" in n for n in job.notes)
    one = plan_job(batch_args.parse_args([str(path), "--time-index", "1"]))
    assert any("time point 1 of 3" in n for n in one.notes)
    cli(path, "--size", "8x8", "--frames", "2-3", "--out", tmp_path / "f_####.exr")
    assert [read_exr(tmp_path / f"f_000{k}.exr")[1]["volray.time_index"] for k in (2, 3)] == ["1", "2"]
