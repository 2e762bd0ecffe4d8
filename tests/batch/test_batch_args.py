"""Pure parts of batch rendering (addon/batch/): arguments, frames, shards, names, cameras, EXR files, progress."""

import doctest
import io
import os

import numpy as np
import pytest
from exr_files import read_exr

from volray.addon.batch import args as batch_args
from volray.addon.batch import cameras, frame_exr, job
from volray.addon.batch import frames as batch_frames
from volray.addon.batch import progress as batch_progress
from volray.addon.core.camera import pixel_rays

PURE_MODULES = (batch_args, cameras, frame_exr, batch_frames, job, batch_progress)


def test_doctests():
    results = [doctest.testmod(module, optionflags=doctest.ELLIPSIS) for module in PURE_MODULES]
    result = doctest.TestResults(sum(r.failed for r in results), sum(r.attempted for r in results))
    assert result.failed == 0 and result.attempted > 20


# -- argument values -----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("text", ["48", "0x10", "10x0", "axb", "-4x4", "20000x10"])
def test_size_rejects(text):
    with pytest.raises(batch_args.BatchUsageError, match="--size"):
        batch_args.parse_size(text)


@pytest.mark.parametrize("text", ["7x3", "1x1", "3x50"])
def test_a_size_below_blenders_smallest_render_is_a_usage_error_not_a_larger_image(text):
    """Blender renders at least 4 pixels on a side: 7x3 would come out 7x4 from the GPU engine."""
    with pytest.raises(batch_args.BatchUsageError, match="at least 4 pixels"):
        batch_args.parse_size(text)
    assert batch_args.parse_size("4x4") == (4, 4)


@pytest.mark.parametrize("text", ["", "a-b", "3-1", "1-2-3", "1:4"])
def test_frames_reject(text):
    with pytest.raises(batch_args.BatchUsageError, match="--frames"):
        batch_args.parse_frames(text)


@pytest.mark.parametrize("text", ["1", "2/2", "1/0", "-1/3", "a/b"])
def test_shard_rejects(text):
    with pytest.raises(batch_args.BatchUsageError, match="--shard"):
        batch_args.parse_shard(text)


@pytest.mark.parametrize("text", ["1", "2:1", "a:b", "nan:1", "0:inf"])
def test_window_rejects(text):
    with pytest.raises(batch_args.BatchUsageError, match="--window"):
        batch_args.parse_window(text)


@pytest.mark.parametrize("text", ["orbit:0", "orbit", "orbit:x", "diagonal"])
def test_camera_rejects(text):
    with pytest.raises(batch_args.BatchUsageError, match="--camera"):
        batch_args.parse_camera(text)


def test_triple_rejects_two_numbers_and_zero():
    with pytest.raises(batch_args.BatchUsageError, match="--shape"):
        batch_args.parse_triple("4,4", "--shape", int)
    with pytest.raises(batch_args.BatchUsageError, match="--spacing"):
        batch_args.parse_triple("1,0,1", "--spacing")


@pytest.mark.parametrize("argv, message", [
    (["v.nhdr", "--size", "12"], "--size"),
    (["v.nhdr", "--mode", "volume"], "invalid choice"),
    (["v.nhdr", "--step", "0"], "--step"),
    (["v.nhdr", "--camera", "top", "--camera-from", "s.blend"], "either --camera or --camera-from"),
    (["v.nhdr", "--isovalue", "3"], "--isovalue is for --mode iso"),
    (["v.nhdr", "--shape", "4,4,4"], "--shape is for raw files"),
    (["v.raw", "--grid", "density"], "--grid is for .vdb"),
    (["v.nhdr", "--scheduler", "localhost:8786"], "Dask scheduler address"),
    (["v.nhdr", "--out", "out/f_####.png"], "--out must name .exr"),
    (["v.nhdr", "--shard", "2/2"], "numbered from 0"),
])
def test_parse_args_usage_errors_exit_2(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        batch_args.parse_args(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_parse_args_defaults():
    args = batch_args.parse_args(["head_16x16x16_u8.raw"])
    assert (args.mode, args.step, args.engine, args.jitter, args.seed, str(args.camera)) == \
           ("composite", 0.5, "gpu", True, 0, "iso")
    assert args.size is None and args.frames is None and args.out == "out/frame_####.exr"


def test_help_documents_every_option():
    text = batch_args.build_parser().format_help()
    for option in ("--grid", "--shape", "--dtype", "--spacing", "--header-bytes", "--byte-order", "--tf", "--window",
                   "--mode", "--isovalue", "--step", "--size", "--camera", "--camera-from", "--frames", "--out",
                   "--png", "--engine", "--half", "--resume", "--shard", "--keep-going", "--scheduler", "--seed",
                   "--no-jitter"):
        assert option in text, option


# -- frames, shards, names --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("count", [1, 2, 3, 7, 40])
def test_shards_cover_every_frame_exactly_once(count):
    frames = list(range(-3, 30))
    shards = [batch_frames.shard_frames(frames, i, count) for i in range(count)]
    merged = sorted(f for shard in shards for f in shard)
    assert merged == frames
    assert max(map(len, shards)) - min(map(len, shards)) <= 1


def test_output_path_padding_and_negative_frames():
    assert str(batch_frames.output_path("o/f_####.exr", 12345)) == "o/f_12345.exr"
    assert str(batch_frames.output_path("o/f_####.exr", -3)) == "o/f_-003.exr"
    assert str(batch_frames.output_path("o/run#2/f_##.exr", 5)) == "o/run#2/f_05.exr"  # only the file name is numbered
    assert batch_frames.has_frame_number("o/f_#.exr") and not batch_frames.has_frame_number("o#/f.exr")


def test_temporary_path_is_hidden_in_the_same_folder(tmp_path):
    tmp = batch_frames.temporary_path(tmp_path / "f_0001.exr")
    assert tmp.parent == tmp_path and tmp.name.startswith(".") and tmp.suffix == ".exr"
    assert str(os.getpid()) in tmp.name


def test_atomic_write_exception_mid_write_leaves_nothing(tmp_path):
    target = tmp_path / "f_0001.exr"
    color = np.ones((4, 5, 4), np.float32)

    def crashing_writer(tmp):
        frame_exr.write_frame_exr(tmp, color, np.zeros((4, 5)), np.zeros((4, 5)))
        assert tmp.stat().st_size > 0  # a complete file existed under the temporary name
        raise KeyboardInterrupt  # interrupted between writing and renaming

    with pytest.raises(KeyboardInterrupt):
        batch_frames.atomic_write(target, crashing_writer)
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_keeps_the_old_file_on_failure_and_cleans_stale_temporaries(tmp_path):
    target = tmp_path / "f.txt"
    target.write_text("old")
    stale = tmp_path / ".f.99999.tmp.txt"  # left by a killed run
    stale.write_text("partial")
    with pytest.raises(OSError):
        batch_frames.atomic_write(target, lambda tmp: (tmp.write_text("new, half"),
                                                       (_ for _ in ()).throw(OSError("full"))))
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]


# -- cameras ---------------------------------------------------------------------------------------------------------


def _corners():
    t2w = np.diag([96.0, 80.0, 80.0, 1.0])
    t2w[:3, 3] = (-0.5, -0.5, -0.625)
    return cameras.box_corners(t2w)


def _ndc(pose, points):
    clip = (np.c_[points, np.ones(len(points))] @ (pose.projection @ pose.view).T)
    return clip[:, :3] / clip[:, 3:]


@pytest.mark.parametrize("spec", ["front", "back", "left", "right", "top", "bottom", "iso", "orbit:7"])
@pytest.mark.parametrize("size", [(48, 40), (40, 64)])
def test_every_view_frames_the_whole_box(spec, size):
    corners = _corners()
    for frame in (1, 3, 6):
        pose = cameras.camera_for_frame(batch_args.parse_camera(spec), frame, 1, corners, *size)
        ndc = _ndc(pose, corners)
        assert np.all(np.abs(ndc[:, :2]) < 1.0), (spec, frame)
        assert np.all(np.abs(ndc[:, 2]) < 1.0)  # inside the near and far planes
        centre = _ndc(pose, corners.mean(axis=0, keepdims=True))[0]
        assert np.allclose(centre[:2], 0.0, atol=1e-9)


def test_named_views_look_along_their_axes():
    corners = _corners()
    centre = corners.mean(axis=0)
    for name, (direction, up) in cameras.CAMERA_VIEWS.items():
        pose = cameras.camera_for_frame(cameras.CameraSpec(name), 1, 1, corners, 32, 32)
        seen_from = (pose.eye - centre) / np.linalg.norm(pose.eye - centre)
        assert np.allclose(seen_from, np.asarray(direction) / np.linalg.norm(direction))
        camera_up = pose.camera_to_world[:3, 1]
        assert np.dot(camera_up, up) > 0.8  # the iso view is tilted: 0.816


def test_orbit_depends_on_the_frame_only_and_closes_after_n_frames():
    corners = _corners()
    spec = cameras.CameraSpec("orbit", 36)
    a = cameras.camera_for_frame(spec, 5, 1, corners, 48, 40)
    b = cameras.camera_for_frame(spec, 5 + 36, 1, corners, 48, 40)
    assert np.allclose(a.view, b.view, atol=1e-9)
    eyes = np.array([cameras.camera_for_frame(spec, f, 1, corners, 48, 40).eye for f in range(1, 37)])
    radius = np.linalg.norm(eyes[:, :2] - corners.mean(axis=0)[:2], axis=1)
    assert np.ptp(radius) < 1e-9 and np.ptp(eyes[:, 2]) < 1e-9  # a circle at one height
    angles = np.unwrap(np.arctan2(eyes[:, 1] - corners.mean(axis=0)[1], eyes[:, 0] - corners.mean(axis=0)[0]))
    assert np.allclose(np.diff(angles), 2 * np.pi / 36)  # counter-clockwise seen from above, equal steps


def test_camera_rays_hit_the_volume_centre():
    pose = cameras.camera_for_frame(cameras.CameraSpec("iso"), 1, 1, _corners(), 33, 31)
    origins, dirs = pixel_rays(pose.view, pose.projection, 33, 31)
    centre_ray = dirs[15, 16]
    to_centre = _corners().mean(axis=0) - origins[15, 16]
    assert np.allclose(centre_ray, to_centre / np.linalg.norm(to_centre), atol=1e-9)


# -- EXR -----------------------------------------------------------------------------------------------------------


def _image(h=6, w=7):
    rng = np.random.default_rng(1)
    alpha = rng.random((h, w, 1)).astype(np.float32)
    color = np.concatenate([rng.random((h, w, 3)).astype(np.float32) * alpha, alpha], axis=2)
    depth = np.where(alpha[..., 0] > 0.3, rng.random((h, w)) * 100, 1e10).astype(np.float32)
    samples = rng.integers(0, 5000, (h, w)).astype(np.float32)
    return color, depth, samples


@pytest.mark.parametrize("half", [False, True])
def test_exr_round_trip_types_orientation_and_metadata(tmp_path, half):
    color, depth, samples = _image()
    path = tmp_path / "f.exr"
    frame_exr.write_frame_exr(path, color, depth, samples, half=half,
                              metadata=frame_exr.exr_metadata({"mode": "mip", "frame": 3}))
    channels, header = read_exr(path)
    assert set(channels) == set(frame_exr.EXR_CHANNELS)
    rgba_type = np.float16 if half else np.float32
    for i, name in enumerate("RGBA"):
        assert channels[name].dtype == rgba_type
        # File row 0 is the top: the array's last row.
        np.testing.assert_allclose(channels[name][::-1], color[..., i], rtol=1e-3 if half else 0, atol=0)
    assert channels["Z"].dtype == np.float32 and channels["samples"].dtype == np.float32
    assert np.array_equal(channels["Z"][::-1], depth)  # 1e10 survives: Z is always float
    assert np.array_equal(channels["samples"][::-1], samples)  # counts above 2048 stay exact
    assert header["volray.mode"] == "mip" and header["volray.frame"] == "3"


def test_exr_bytes_are_deterministic_and_carry_no_time(tmp_path):
    color, depth, samples = _image(40, 48)
    meta = frame_exr.exr_metadata({"version": "0.1.0", "tf_hash": "ab" * 32})
    for name in ("a.exr", "b.exr"):
        frame_exr.write_frame_exr(tmp_path / name, color, depth, samples, metadata=meta)
    assert (tmp_path / "a.exr").read_bytes() == (tmp_path / "b.exr").read_bytes()
    _channels, header = read_exr(tmp_path / "a.exr")
    assert not {k for k in header if k.lower() in ("capdate", "utcoffset", "date", "time", "rendertime")}


# -- progress and cost ----------------------------------------------------------------------------------------------


def test_progress_lines_for_pipes_and_bar_for_terminals():
    out = io.StringIO()
    clock = iter([0.0, 1.0, 2.0, 3.0, 4.0]).__next__
    progress = batch_progress.Progress(3, out, is_tty=False, clock=clock)
    progress.frame_done(batch_progress.FrameRecord(1, "f1.exr", wall_seconds=1.0, raycast_seconds=0.5, samples=10**6))
    progress.frame_failed(2, "cannot read f2.raw")
    progress.frame_done(batch_progress.FrameRecord(3, "f3.exr", wall_seconds=1.0, raycast_seconds=0.5, samples=10**6))
    lines = out.getvalue().splitlines()
    assert lines[0] == "frame 1 (1/3) 1.00 s, 2.0 M samples/s ray casting -> f1.exr; ETA 2.00 s"
    assert lines[1] == "frame 2 FAILED (2/3): cannot read f2.raw"
    assert lines[2].startswith("frame 3 (3/3)") and lines[2].endswith("ETA 0.00 s")

    tty = io.StringIO()
    bar = batch_progress.Progress(2, tty, is_tty=True, clock=iter([0.0, 5.0, 10.0]).__next__)
    bar.frame_done(batch_progress.FrameRecord(1, wall_seconds=5.0))
    assert tty.getvalue().startswith("\r[###############...............] 1/2") and "ETA 5.00 s" in tty.getvalue()
    bar.frame_done(batch_progress.FrameRecord(2, wall_seconds=5.0))
    assert tty.getvalue().endswith("\n")


def test_cost_summary_separates_startup_and_first_frame_from_per_frame_cost():
    summary = batch_progress.CostSummary(startup_seconds=2.0, wall_seconds=8.0)
    for frame, seconds in enumerate([2.5, 1.0, 1.0, 1.5], start=1):
        summary.add(batch_progress.FrameRecord(frame, wall_seconds=seconds, render_seconds=seconds, raycast_seconds=0.5,
                                      samples=2_000_000))
    summary.add(batch_progress.FrameRecord(5, error="boom"))
    d = summary.as_dict()
    assert d["frames"] == 4 and d["failed"] == 1
    assert d["median_render_seconds"] == 1.0 and d["first_frame_extra_seconds"] == 1.5
    assert d["samples_per_second_raycast"] == 4e6 and d["frames_per_second"] == 0.5
    text = "\n".join(summary.lines())
    assert "start-up" in text and "0.50 frames/s" in text and "one-time upload/compile" in text


# -- Dask: the task reaches a worker by path ---------------------------------------------------------------------


def test_dask_task_unpickles_without_the_package_on_the_path():
    """A worker cannot import ``volray`` by name: the submitted task must unpickle from the entry file's path."""
    import pickle
    import subprocess
    import sys

    from volray.addon.batch import dask_worker

    data = pickle.dumps(dask_worker.submittable_task())
    code = ("import pickle, sys\n"
            "task = pickle.loads(sys.stdin.buffer.read())\n"
            "print(task.__name__, sorted(n for n in sys.modules if n.startswith(('volray', 'tools'))))\n")
    result = subprocess.run([sys.executable, "-P", "-c", code], input=data, capture_output=True, cwd="/",
                            timeout=60, check=False)
    assert result.returncode == 0, result.stderr.decode()[-2000:]
    assert result.stdout.decode().split() == ["task_entry", "[]"]  # nothing of the package imported yet


def test_dask_worker_without_the_files_says_where_they_must_be(tmp_path):
    from volray.addon.batch import dask_entry

    with pytest.raises(FileNotFoundError, match="at the same path as the client"):
        dask_entry.load_package(str(tmp_path))
