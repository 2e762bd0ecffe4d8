"""Early termination and tiny steps through the batch command: parsed, honoured by the GPU engine, and reported
(the log, the render stats and the EXR metadata carry the values actually used and the rays the cap cut short)."""

import gzip
from functools import partial

import bpy  # noqa: F401 (the tier conftest fails without it)
import numpy as np
import pytest
from exr_files import read_exr
from render_command import render_command
from scenes import smooth_random_volume

from volray.addon.batch import args as batch_args
from volray.addon.core.transfer_function import TransferFunction
from volray.addon.io import tf_json
from volray.addon.render.params import STEP_VOXELS_MIN

cli = partial(render_command, check=0)


def test_early_termination_defaults_to_one_minus_1e_6_and_accepts_off():
    assert batch_args.parse_args(["v.nhdr"]).early_termination == batch_args.BATCH_EARLY_TERMINATION == 1.0 - 1e-6
    assert batch_args.parse_args(["v.nhdr", "--early-termination", "1"]).early_termination == 1.0
    assert batch_args.parse_args(["v.nhdr", "--step", str(STEP_VOXELS_MIN)]).step == STEP_VOXELS_MIN
    assert "--early-termination" in batch_args.build_parser().format_help()


@pytest.mark.parametrize("argv, message", [
    (["--early-termination", "0.3"], "--early-termination must be an opacity in [0.5, 1]"),
    (["--early-termination", "1.01"], "--early-termination"),
    (["--early-termination", "nan"], "--early-termination"),
    (["--step", "0.0005"], "--step must be a number of voxels >= 0.001"),
])
def test_out_of_range_values_are_usage_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        batch_args.parse_args(["v.nhdr", *argv])
    assert exc.value.code == 2 and message in capsys.readouterr().err


@pytest.fixture(scope="module")
def volume(tmp_path_factory):
    """48^3 voxels: rays through its middle are longer than 60,000 segments of 0.001 voxel."""
    folder = tmp_path_factory.mktemp("march_options")
    path = folder / "slab.raw.gz"
    with gzip.open(path, "wb") as f:
        f.write(smooth_random_volume((48, 48, 48), seed=7).astype("<f4").tobytes())
    # Faint everywhere (no empty space to jump over, no ray opaque before its end) unless said otherwise.
    faint, dense = folder / "faint.json", folder / "dense.json"
    tf_json.save_json(TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.002), (1.0, 0.004)),
                                       colormap="viridis", ref_length=1.0, ref_unit="voxel"), faint)
    tf_json.save_json(TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.05), (1.0, 0.3)),
                                       colormap="viridis", ref_length=1.0, ref_unit="voxel"), dense)
    raw = ["--shape", "48,48,48", "--dtype", "f32", "--size", "16x12", "--no-jitter"]
    return path, raw + ["--tf", faint], raw + ["--tf", dense]


def test_tiny_step_is_honoured_and_the_rays_it_cuts_short_are_reported(volume, tmp_path):
    path, raw, _ = volume
    result = cli(path, *raw, "--step", "0.001", "--early-termination", "1", "--out", tmp_path / "f.exr")
    channels, header = read_exr(tmp_path / "f.exr")
    assert header["volray.step_voxels"] == "0.001"
    assert float(header["volray.step_voxels_used"]) == pytest.approx(0.001, rel=1e-6)  # not clamped to 0.01
    cap = int(header["volray.max_steps_per_ray"])
    truncated = int(header["volray.truncated_rays"])
    assert cap == 60000 and truncated > 0
    assert channels["samples"].max() == cap
    assert (channels["samples"] == cap).sum() == truncated
    assert f"{truncated} rays cut short at {cap} segments per ray" in header["volray.notes"]
    assert f"{truncated} rays cut short" in result.stderr  # the frame's log line
    assert (header["volray.early_termination"], header["volray.early_termination_bias_bound"]) == ("1.0", "0.0")
    assert "no early termination" in result.stderr


def test_early_termination_is_honoured_and_recorded_with_its_bound(volume, tmp_path):
    path, _, raw = volume
    cli(path, *raw, "--early-termination", "0.6", "--out", tmp_path / "cut.exr")
    cli(path, *raw, "--early-termination", "1", "--out", tmp_path / "full.exr")
    cut, header = read_exr(tmp_path / "cut.exr")
    full, _ = read_exr(tmp_path / "full.exr")
    threshold = float(header["volray.early_termination"])
    assert threshold == pytest.approx(0.6, abs=1e-7)  # the float32 property's value
    assert float(header["volray.early_termination_bias_bound"]) == pytest.approx(1.0 - threshold)
    stopped = cut["A"] >= threshold
    assert stopped.any() and cut["samples"].sum() < full["samples"].sum()
    lost = np.abs(np.stack([full[c] - cut[c] for c in "RGBA"])).max()
    assert lost <= (1.0 - threshold) + 1e-5, lost


def test_cache_folder_holds_the_pyramid(volume, tmp_path):
    """--cache-folder: the resolution pyramid of the rendered volume is written there, not beside the data."""
    path, raw, _ = volume
    cli(path, *raw, "--cache-folder", tmp_path / "pyramids", "--out", tmp_path / "f.exr")
    stored = list((tmp_path / "pyramids").glob(f"{path.name}.*/pyramid.json"))
    assert len(stored) == 1


def test_a_pyramid_level_renders_like_the_reference_of_that_level(tmp_path):
    """--level 2: the composite volume is drawn from its 2x pyramid level (the same box, the TF per data voxel),
    and --engine reference renders that same level; the image is close to the full one, but not it."""
    import gzip

    path = tmp_path / "field.raw.gz"
    with gzip.open(path, "wb") as f:
        f.write((smooth_random_volume((40, 40, 40), seed=3) * 200).astype("<f4").tobytes())
    common = ["--shape", "40,40,40", "--dtype", "f32", "--size", "24x20", "--no-jitter", "--step", "0.25",
              "--cache-folder", tmp_path / "pyramids"]
    cli(path, *common, "--out", tmp_path / "full.exr")
    cli(path, *common, "--level", "2", "--out", tmp_path / "half.exr")
    cli(path, *common, "--level", "2", "--engine", "reference", "--out", tmp_path / "half_ref.exr")
    full, half, half_ref = (read_exr(tmp_path / n)[0]["A"] for n in ("full.exr", "half.exr", "half_ref.exr"))
    assert read_exr(tmp_path / "half.exr")[1]["volray.render_level"] == "2"
    assert np.abs(half - half_ref).max() < 8 / 255  # the same level, GPU and reference
    assert 0 < np.abs(half - full).max() and np.abs(half - full).mean() < 0.05  # coarser, the same look
