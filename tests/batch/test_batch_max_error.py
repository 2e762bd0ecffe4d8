"""``--max-error E`` through the batch command: the chosen march meets E against the float64 reference engine,
and the choice and the estimate are in the log and the EXR metadata (no timings: files stay bit-identical)."""

import gzip
from functools import partial

import bpy  # noqa: F401 (the tier conftest fails without it)
import numpy as np
import pytest
from exr_files import read_exr
from render_command import render_command
from scenes import smooth_random_volume

from volray.addon.batch import args as batch_args
from volray.addon.core.quality import EARLY_TERMINATION_SHARE
from volray.addon.core.transfer_function import TransferFunction
from volray.addon.io import tf_json

cli = partial(render_command, timeout=300, check=0)


@pytest.mark.parametrize("argv, message", [
    (["--max-error", "-0.001"], "--max-error must be an error of linear RGBA in (0, 0.5]"),
    (["--max-error", "0.004", "--early-termination", "0.99"], "give either --early-termination or --max-error"),
    (["--max-error", "0.7"], "--max-error must be"),
    (["--max-error", "nan"], "--max-error must be"),
    (["--max-error", "0.004", "--step", "0.25"], "give either --step or --max-error"),
])
def test_bad_max_errors_are_usage_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        batch_args.parse_args(["v.nhdr", *argv])
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_the_default_is_an_error_bound_and_fixed_settings_turn_it_off():
    default = batch_args.parse_args(["v.nhdr"])
    assert default.max_error == batch_args.BATCH_MAX_ERROR == 1 / 255
    assert batch_args.parse_args(["v.nhdr", "--max-error", "0.001"]).max_error == 0.001
    for fixed in (["--step", "0.25"], ["--early-termination", "0.99"], ["--max-error", "0"]):
        args = batch_args.parse_args(["v.nhdr", *fixed])
        assert args.max_error == 0.0, fixed
        assert args.step == (0.25 if "--step" in fixed else 0.5)
        expected = 0.99 if "--early-termination" in fixed else batch_args.BATCH_EARLY_TERMINATION
        assert args.early_termination == expected


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A smooth 20^3 field with a semi-opaque TF whose error at the default step is well above 1e-3."""
    folder = tmp_path_factory.mktemp("max_error")
    path = folder / "field.raw.gz"
    with gzip.open(path, "wb") as f:
        f.write(smooth_random_volume((20, 20, 20), seed=11).astype("<f4").tobytes())
    tf = folder / "tf.json"
    tf_json.save_json(TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (0.4, 0.05), (1.0, 0.6)),
                                       colormap="viridis", ref_length=1.0, ref_unit="voxel"), tf)
    common = ["--shape", "20,20,20", "--dtype", "f32", "--size", "40x32", "--tf", tf, "--camera", "iso"]
    reference = folder / "ref.exr"
    cli(path, *common, "--engine", "reference", "--out", reference)
    return path, common, read_exr(reference)[0]


def _rgba(channels):
    return np.stack([channels[c] for c in "RGBA"], axis=-1).astype(np.float64)


@pytest.mark.parametrize("target", [1 / 255, 1e-3])
def test_the_chosen_march_meets_the_target_against_the_reference(scene, target, tmp_path):
    path, common, reference = scene
    out = tmp_path / "f.exr"
    result = cli(path, *common, "--max-error", repr(target), "--no-jitter", "--out", out)
    channels, header = read_exr(out)
    error = np.abs(_rgba(channels) - _rgba(reference)).max()
    assert error <= target
    assert header["volray.max_error_certified"] == "True"
    assert float(header["volray.max_error_target"]) == pytest.approx(target, rel=1e-6)  # a float32 property
    assert float(header["volray.max_error_estimate"]) <= target
    assert float(header["volray.step_voxels_used"]) == pytest.approx(float(header["volray.max_error_step_voxels"]),
                                                                      rel=1e-6)
    assert float(header["volray.early_termination"]) == pytest.approx(1 - EARLY_TERMINATION_SHARE * target, abs=1e-7)
    assert not any(key.endswith("_seconds") for key in header)
    assert "certified" in result.stderr and f"max error {target:g}" in result.stderr


def test_a_fixed_half_voxel_step_does_not_meet_1e_3_here(scene, tmp_path):
    """The scene is not trivial: at a fixed step of half a voxel the error is over the target the test above
    meets."""
    path, common, reference = scene
    cli(path, *common, "--step", "0.5", "--no-jitter", "--out", tmp_path / "d.exr")
    assert np.abs(_rgba(read_exr(tmp_path / "d.exr")[0]) - _rgba(reference)).max() > 1e-3


def test_plain_method_choices_give_bit_identical_files(scene, tmp_path):
    """With the batch default ``--max-error-method plain`` the choice depends on image differences alone
    (deterministic), so two runs write the same bytes; ``fastest`` also probes pre-integration (its choice
    compares measured times) and says so in the file."""
    path, common, _reference = scene
    for name in ("a.exr", "b.exr"):
        cli(path, *common, "--max-error", "0.004", "--out", tmp_path / name)
    _, a = read_exr(tmp_path / "a.exr")
    assert a["volray.max_error_methods"] == "plain" and a["volray.max_error_method"] == "plain"
    assert (tmp_path / "a.exr").read_bytes() == (tmp_path / "b.exr").read_bytes()
    cli(path, *common, "--max-error", "0.004", "--max-error-method", "fastest", "--out", tmp_path / "c.exr")
    _, c = read_exr(tmp_path / "c.exr")
    assert c["volray.max_error_methods"] == "fastest"
    assert int(c["volray.max_error_probes"]) > int(a["volray.max_error_probes"])  # both methods probed
