"""--channels, one --tf per channel, --labels and --label-smooth of the batch command (issue 16): counts, shapes and
tables checked before any frame (nothing written), the GPU engine against the float64 mixture reference, the
channels, TFs and label table recorded in the EXR metadata."""

import json

import bpy  # noqa: F401 (the tier conftest fails without it)
import numpy as np
import pytest
from exr_files import read_exr
from render_command import render_command
from scenes import smooth_random_volume

from volray.addon.batch import args as batch_args
from volray.addon.batch.args import BatchUsageError
from volray.addon.batch.job import InputError, plan_job
from volray.addon.core.labels import FALLBACK_COLOUR, srgb_to_linear
from volray.addon.core.transfer_function import TransferFunction
from volray.addon.io import tf_json

SHAPE = (12, 14, 16)  # z, y, x
VIEW = ["--size", "24x20", "--no-jitter", "--camera", "front", "--early-termination", "1"]


cli = render_command


def write_nrrd(folder, array, name):
    nz, ny, nx = array.shape
    kind = {np.dtype("f4"): "float", np.dtype("u1"): "uint8"}[array.dtype]
    (folder / f"{name}.raw").write_bytes(np.ascontiguousarray(array).tobytes())
    (folder / f"{name}.nhdr").write_text(f"NRRD0004\ntype: {kind}\ndimension: 3\nsizes: {nx} {ny} {nz}\n"
                                         f"endian: little\nencoding: raw\ndata file: {name}.raw\n")
    return folder / f"{name}.nhdr"


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("channels")
    a = write_nrrd(folder, smooth_random_volume(SHAPE, seed=3).astype(np.float32), "a")
    b = write_nrrd(folder, (smooth_random_volume(SHAPE, seed=8) * 50.0 + 100.0).astype(np.float32), "b")
    small = write_nrrd(folder, np.zeros((12, 14, 15), np.float32), "small")
    labels = np.ones(SHAPE, np.uint8)
    labels[4:8, 5:9, 6:10] = 7  # a block of a value the table does not list
    seg = write_nrrd(folder, labels, "seg")
    tfs = []
    for name, tf in (("tf_a", TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (1.0, 0.5)),
                                               colormap="viridis", ref_length=1.0, ref_unit="voxel")),
                     ("tf_b", TransferFunction(domain=(110.0, 150.0), opacity_points=((0.0, 0.0), (1.0, 0.4)),
                                               colormap="magma", ref_length=1.0, ref_unit="voxel"))):
        tf_json.save_json(tf, folder / f"{name}.json")
        tfs.append(folder / f"{name}.json")
    table = folder / "seg.ctbl"
    table.write_text("# 3D Slicer colour table\n0 Background 0 0 0 0\n1 tissue 255 160 0 30\n")
    bad = folder / "bad.ctbl"
    bad.write_text("1 tissue 255 160\n")
    return {"a": a, "b": b, "small": small, "seg": seg, "tfs": tfs, "table": table, "bad": bad}


@pytest.mark.parametrize("argv, message", [
    (["--label-smooth"], "--label-smooth is for --labels"),
    (["--labels", "t.ctbl", "--mode", "mip"], "--labels renders a label map in composite mode"),
    (["--channels", "b.nhdr", "--mode", "iso"], "several channels render in composite, mip, minip mode"),
    (["--channels", "b.nhdr", "--window", "0:1"], "--window is for one channel"),
    (["--channels", "b.nhdr,,c.nhdr"], "--channels must be comma-separated files or grid names"),
    (["--channels", "b,c,d,e"], "one object holds at most 4"),
])
def test_channel_options_are_usage_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        batch_args.parse_args(["v.nhdr", *argv])
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_counts_shapes_and_tables_are_refused_before_any_frame(files, tmp_path):
    a, b = str(files["a"]), str(files["b"])
    tf_a, tf_b = map(str, files["tfs"])

    def plan(*argv):
        return plan_job(batch_args.parse_args([a, *argv, "--out", str(tmp_path / "f.exr")]))

    with pytest.raises(BatchUsageError, match=r"--tf given 3 time\(s\) for 2 channel\(s\) \(a.nhdr, b.nhdr\)"):
        plan("--channels", b, "--tf", tf_a, "--tf", tf_b, "--tf", tf_a)
    with pytest.raises(BatchUsageError, match="a.nhdr is 16 x 14 x 12 voxels .* small.nhdr is 15 x 14 x 12"):
        plan("--channels", str(files["small"]))
    with pytest.raises(BatchUsageError, match=r"--tf given 2 times for 1 channel"):
        plan("--tf", tf_a, "--tf", tf_b)
    with pytest.raises(InputError, match="bad.ctbl, line 1"):
        plan("--channels", str(files["seg"]), "--labels", str(files["bad"]))
    result = cli(a, "--channels", b, "--tf", tf_a, *VIEW, "--out", tmp_path / "g.exr")
    assert result.returncode == 2 and "--tf given 1 time(s) for 2 channel(s)" in result.stderr
    assert not list(tmp_path.iterdir())


def test_two_channels_gpu_match_the_mixture_reference_and_are_recorded(files, tmp_path):
    argv = [files["a"], "--channels", files["b"], "--tf", files["tfs"][0], "--tf", files["tfs"][1], *VIEW]
    for engine in ("gpu", "reference"):
        result = cli(*argv, "--engine", engine, "--step", "0.25", "--out", tmp_path / f"{engine}.exr")
        assert result.returncode == 0, result.stderr[-3000:]
    (gpu, header), (ref, ref_header) = read_exr(tmp_path / "gpu.exr"), read_exr(tmp_path / "reference.exr")
    assert ref["A"].max() > 0.3, "the scene must show the channels"
    for ch in "RGBA":
        assert np.abs(gpu[ch] - ref[ch]).max() < 0.01, ch  # the quarter-voxel step's error (test_batch_clipping)
    assert ref_header["volray.reference_converged"] == "True"
    assert header["volray.channels"] == ref_header["volray.channels"] == "a.nhdr (VOLUME); b.nhdr (b.nhdr)"
    tfs = [tf_json.from_json(text) for text in json.loads(header["volray.channel_tfs"])]
    assert [tf.colormap for tf in tfs] == ["viridis", "magma"]
    assert header["volray.tf_hash"] == ref_header["volray.tf_hash"]


def _chroma(channels):
    a = channels["A"]
    hit = a > 0.05
    return np.stack([channels[c][hit] / a[hit] for c in "RGB"], axis=-1)


@pytest.mark.parametrize("smooth", [False, True])
def test_labels_render_the_table_colour_and_list_the_missing_value(files, tmp_path, smooth):
    argv = [files["seg"], "--labels", files["table"], *VIEW, "--step", "0.25", *(["--label-smooth"] if smooth else [])]
    result = cli(*argv, "--out", tmp_path / "gpu.exr")
    assert result.returncode == 0, result.stderr[-3000:]
    assert "no colour table entry" in result.stdout + result.stderr and ": 7" in result.stdout + result.stderr
    channels, header = read_exr(tmp_path / "gpu.exr")
    tissue = srgb_to_linear([1.0, 160 / 255, 0.0])
    chroma = _chroma(channels)
    assert np.abs(chroma - tissue).max(axis=-1).min() < 1e-4  # rays through label 1 only: the table's colour
    # Rays through the block mix it with magenta; nothing else appears (no interpolated third label).
    mix = (chroma - tissue) @ (np.array(FALLBACK_COLOUR) - tissue) / np.sum((np.array(FALLBACK_COLOUR) - tissue) ** 2)
    assert mix.max() > 0.2
    along = tissue + mix[:, None] * (np.array(FALLBACK_COLOUR) - tissue)
    assert np.abs(chroma - along).max() < 1e-3
    assert header["volray.labels"] == "seg.ctbl"
    assert header["volray.label_boundary"] == ("smooth" if smooth else "nearest")
    assert "7" in header["volray.warnings"]


def test_labels_over_a_scalar_channel_gpu_and_reference_agree(files, tmp_path):
    """The label map is the last channel, over channel 1 with its --tf; nearest labels converge at first order in
    the step (docs/DECISIONS.md), so the images agree to the label boundaries' share, far closer elsewhere."""
    argv = [files["a"], "--channels", files["seg"], "--tf", files["tfs"][0], "--labels", files["table"], *VIEW,
            "--step", "0.125"]
    for engine in ("gpu", "reference"):
        result = cli(*argv, "--engine", engine, "--out", tmp_path / f"{engine}.exr")
        assert result.returncode == 0, result.stderr[-3000:]
    (gpu, header), (ref, ref_header) = read_exr(tmp_path / "gpu.exr"), read_exr(tmp_path / "reference.exr")
    assert header["volray.label_channel"] == "2" and "7" in ref_header["volray.warnings"]
    for ch in "RGBA":
        err = np.abs(gpu[ch] - ref[ch])
        assert err.max() < 0.1 and err.mean() < 0.005, (ch, err.max(), err.mean())


def _sim_vdb(folder, name, temperature_ijk=(0, 0, 0), temperature_voxel=None):
    """A simulation's density (24^3, all active) and temperature (zero where s <= 0.2: a 20^3 active box)."""
    from volray.addon.io.vdb import import_openvdb

    vdb = import_openvdb()
    s = np.zeros((24, 24, 24), np.float32)  # [i, j, k]
    s[2:22, 2:22, 2:22] = np.linspace(0.3, 1.0, 20 ** 3, dtype=np.float32).reshape(20, 20, 20)
    density = vdb.FloatGrid()
    density.name = "density"
    density.copyFromArray(s + 0.5)
    temperature = vdb.FloatGrid()
    temperature.name = "temperature"
    temperature.copyFromArray(np.where(s > 0.2, s * 100.0, 0.0).astype(np.float32), ijk=temperature_ijk)
    if temperature_voxel is not None:
        temperature.transform = vdb.createLinearTransform(temperature_voxel)
    path = folder / name
    vdb.write(str(path), [density, temperature])
    return path, s


def test_vdb_grids_with_different_active_boxes_are_channels_in_place(tmp_path):
    from volray.addon.io.formats import read_volume

    path, s = _sim_vdb(tmp_path, "sim2.vdb")
    job = plan_job(batch_args.parse_args([str(path), "--channels", "temperature", "--out", str(tmp_path / "f.exr")]))
    assert [c["name"] for c in job.channels] == ["sim2.vdb", "temperature"]
    density = read_volume(path, **job.read_options)
    temperature = read_volume(path, **job.channels[1]["options"])
    assert density.array.shape == temperature.array.shape == (24, 24, 24)
    np.testing.assert_array_equal(temperature.index_to_object, density.index_to_object)
    expected = np.where(s > 0.2, s * 100.0, 0.0).astype(np.float32).transpose(2, 1, 0)  # [k, j, i]
    np.testing.assert_array_equal(temperature.array, expected)
    np.testing.assert_array_equal(density.array, (s + 0.5).transpose(2, 1, 0))


def test_vdb_grids_of_one_transform_at_other_indices_keep_their_places(tmp_path):
    from volray.addon.io.formats import read_volume

    path, s = _sim_vdb(tmp_path, "moved.vdb", temperature_ijk=(100, 0, 0))
    job = plan_job(batch_args.parse_args([str(path), "--channels", "temperature", "--out", str(tmp_path / "f.exr")]))
    density = read_volume(path, **job.read_options)
    temperature = read_volume(path, **job.channels[1]["options"])
    assert density.array.shape == temperature.array.shape == (24, 24, 122)  # the union: x 0 .. 121 (100 + 2 + 19)
    np.testing.assert_array_equal(temperature.index_to_object, density.index_to_object)
    np.testing.assert_array_equal(density.array[:, :, :24], (s + 0.5).transpose(2, 1, 0))
    assert not density.array[:, :, 24:].any() and not temperature.array[:, :, :100].any()
    expected = np.where(s > 0.2, s * 100.0, 0.0).astype(np.float32).transpose(2, 1, 0)
    np.testing.assert_array_equal(temperature.array[:, :, 100:], expected[:, :, :22])


def test_vdb_grid_of_another_transform_is_refused_naming_both(tmp_path):
    path, _s = _sim_vdb(tmp_path, "scaled.vdb", temperature_voxel=2.0)
    with pytest.raises(BatchUsageError, match=r"one placement: scaled.vdb has voxels 1 x 1 x 1 with voxel \(0, 0, 0\) "
                                              r"at \(0, 0, 0\), temperature has voxels 2 x 2 x 2"):
        plan_job(batch_args.parse_args([str(path), "--channels", "temperature", "--out", str(tmp_path / "f.exr")]))
    result = cli(path, "--channels", "temperature", "--size", "16x16", "--out", tmp_path / "g.exr")
    assert result.returncode == 2 and "one placement" in result.stderr
    assert not (tmp_path / "g.exr").exists()


@pytest.mark.parametrize("header", ["spacings: 3 3 3\n",
                                    "space dimension: 3\nspace directions: (3,0,0) (0,3,0) (0,0,3)\n"
                                    "space origin: (500,0,0)\n",
                                    "space dimension: 3\nspace directions: (1,0,0) (0,1,0) (0,0,1)\n"
                                    "space origin: (500,0,0)\n"])
def test_channel_files_of_another_spacing_or_origin_are_refused(files, tmp_path, header):
    moved = tmp_path / "ct_moved.nhdr"
    moved.write_text(files["b"].read_text().replace("endian:", header + "endian:").replace(
        "data file: b.raw", f"data file: {files['b'].parent / 'b.raw'}"))
    with pytest.raises(BatchUsageError, match=r"one placement: a.nhdr has voxels 1 x 1 x 1 .*, ct_moved.nhdr has"):
        plan_job(batch_args.parse_args([str(files["a"]), "--channels", str(moved), "--out", str(tmp_path / "f.exr")]))
