"""NIfTI-1/2 through nibabel: files written by nibabel.save import to the array and world placement of the
equivalent NRRD (same RAS+ space, same affine), with scaling, 4D time points, 5D components and RGB24/RGBA32
voxels as channels, and bad files refused cleanly."""

import doctest
import gzip

import nibabel
import numpy as np
import pytest
from format_samples import rotation, volume, write_equivalent_nrrd, write_nifti

from volray.addon.io import libraries, nifti, read_volume
from volray.addon.io.errors import VolumeReadError
from volray.addon.io.loaded import channel_notes
from volray.addon.io.nrrd import read_nhdr


def _affine(degrees=25.0, flip=True):
    m = np.eye(4)
    m[:3, :3] = rotation((1, 2, 3), degrees) @ np.diag([-0.8 if flip else 0.8, 1.1, 2.5])
    m[:3, 3] = (-90.0, 12.5, 40.0)
    return m


@pytest.mark.parametrize("module", [nifti, libraries], ids=lambda m: m.__name__)
def test_doctests(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


@pytest.mark.parametrize("version, suffix, code", [(1, ".nii", "sform"), (1, ".nii.gz", "qform"),
                                                   (2, ".nii.gz", "sform"), (1, ".hdr", "both")])
def test_nibabel_file_matches_the_equivalent_nrrd(tmp_path, version, suffix, code):
    array = volume((4, 5, 6), np.int16)
    affine = _affine(flip=code != "qform") if code != "qform" else _affine(flip=False)
    path = write_nifti(tmp_path / f"v{suffix}", array, affine, version=version, code=code)
    vol = read_volume(path)
    twin = read_nhdr(write_equivalent_nrrd(tmp_path / "twin.nrrd", array, affine, "right-anterior-superior"))
    assert vol.metadata["format"] == "nifti" and vol.metadata["space"] == twin.metadata["space"]
    assert vol.metadata["affine_source"] == ("qform" if code == "qform" else "sform")
    assert vol.metadata["nifti_version"] == version
    assert vol.array.dtype == np.int16 and vol.array.flags.c_contiguous
    np.testing.assert_array_equal(vol.array, twin.array)
    np.testing.assert_allclose(vol.index_to_object, twin.index_to_object, atol=1e-5)  # qform: float32 quaternion
    np.testing.assert_allclose(vol.index_to_object @ [5, 4, 3, 1], affine @ [5, 4, 3, 1], atol=1e-4)


def test_scale_slope_and_intercept_are_applied(tmp_path):
    array = volume((3, 4, 5), np.int16)
    vol = read_volume(write_nifti(tmp_path / "s.nii", array, _affine(), slope=0.5, inter=-1024.0))
    np.testing.assert_allclose(vol.array, array * 0.5 - 1024.0, rtol=0, atol=1e-6)
    assert vol.array.dtype.kind == "f"


def test_no_codes_means_voxel_sizes_at_the_origin(tmp_path):
    image = nibabel.Nifti1Image(volume((2, 3, 4), np.uint8).T, None)
    image.header.set_zooms((0.5, 0.25, 2.0))
    image.set_sform(None, code=0)
    image.set_qform(None, code=0)
    nibabel.save(image, str(tmp_path / "plain.nii"))
    vol = read_volume(tmp_path / "plain.nii")
    assert vol.metadata["affine_source"] == "pixdim"
    np.testing.assert_allclose(vol.index_to_object, np.diag([0.5, 0.25, 2.0, 1.0]))


def test_4d_file_is_a_time_series_read_one_point_at_a_time(tmp_path):
    frames = np.stack([volume((3, 4, 5), np.float32, seed=t) + 1000 * t for t in range(3)])  # [t, z, y, x]
    path = write_nifti(tmp_path / "bold.nii", frames, _affine())
    first = read_volume(path)
    assert first.metadata["time_points"] == 3 and "time point 0 of 3" in first.metadata["notes"][0]
    np.testing.assert_array_equal(first.array, frames[0])
    np.testing.assert_array_equal(read_volume(path, time_index=2).array, frames[2])
    with pytest.raises(VolumeReadError, match="time point 3 does not exist; the file has 3"):
        read_volume(path, time_index=3)


def test_truncated_files_are_refused_with_a_message(tmp_path):
    path = write_nifti(tmp_path / "full.nii", volume((8, 8, 8), np.int16), _affine())
    data = path.read_bytes()
    (tmp_path / "short.nii").write_bytes(data[: len(data) - 100])
    with pytest.raises(VolumeReadError, match="short.nii: .*truncated"):
        read_volume(tmp_path / "short.nii")
    (tmp_path / "header.nii").write_bytes(data[:200])
    with pytest.raises(VolumeReadError, match="header.nii: not a readable NIfTI file"):
        read_volume(tmp_path / "header.nii")
    (tmp_path / "short.nii.gz").write_bytes(gzip.compress(data)[:-300])
    with pytest.raises(VolumeReadError, match="short.nii.gz"):
        read_volume(tmp_path / "short.nii.gz")
    with pytest.raises(VolumeReadError, match="file not found"):
        read_volume(tmp_path / "missing.nii")


def test_ct_scaling_keeps_integers(tmp_path):
    """slope 1, inter -1024 on int16: int16 Hounsfield units (nibabel itself would give float64)."""
    array = volume((3, 4, 5), np.int16)
    vol = read_volume(write_nifti(tmp_path / "ct.nii.gz", array, _affine(), slope=1.0, inter=-1024.0))
    assert vol.array.dtype == np.int16
    np.testing.assert_array_equal(vol.array, array - 1024)


def _components(count, t=1, dtype=np.int16):
    """``[c, t, z, y, x]``: written by ``write_nifti`` as the file's ``[i, j, k, t, c]`` (dim[5] = count)."""
    return np.stack([np.stack([volume((3, 4, 5), dtype, seed=10 * c + f) + 1000 * c + 100 * f for f in range(t)])
                     for c in range(count)])


def test_5d_components_become_scaled_channels(tmp_path):
    data = _components(3)
    path = write_nifti(tmp_path / "vec.nii.gz", data, _affine(), slope=0.5, inter=3.0)
    assert nibabel.load(path).shape == (5, 4, 3, 1, 3)
    vol = read_volume(path)
    assert len(vol.all_channels) == 3 and vol.metadata["time_points"] == 1
    for c, got in enumerate(vol.all_channels):
        np.testing.assert_allclose(got, data[c, 0] * 0.5 + 3.0, rtol=0, atol=1e-6)
        assert got.dtype == np.float32 and got.shape == (3, 4, 5) and got.flags.c_contiguous
    assert vol.metadata["notes"] == channel_notes(vol.all_channels)["notes"]
    assert vol.metadata["notes"][0].startswith("3 channels per voxel")
    np.testing.assert_allclose(vol.index_to_object, _affine(), atol=1e-5)


def test_5d_integer_components_keep_integers(tmp_path):
    data = _components(4)
    vol = read_volume(write_nifti(tmp_path / "vec_ct.nii", data, _affine(), slope=1.0, inter=-1024.0))
    assert len(vol.all_channels) == 4
    for c, got in enumerate(vol.all_channels):
        assert got.dtype == np.int16  # one type for every component
        np.testing.assert_array_equal(got, data[c, 0] - 1024)


def test_5d_time_index_picks_a_time_point_of_every_component(tmp_path):
    data = _components(2, t=3)
    path = write_nifti(tmp_path / "vec_t.nii", data, _affine(), slope=0.5, inter=-1024.0)
    vol = read_volume(path, time_index=2)
    assert vol.metadata["time_points"] == 3 and len(vol.all_channels) == 2
    notes = " ".join(vol.metadata["notes"])
    assert "time point 2 of 3" in notes and "2 channels per voxel" in notes
    for c, got in enumerate(vol.all_channels):
        np.testing.assert_allclose(got, data[c, 2] * 0.5 - 1024, rtol=0, atol=1e-6)


def test_more_than_four_components_are_refused(tmp_path):
    path = write_nifti(tmp_path / "v5.nii", _components(5), _affine())
    with pytest.raises(VolumeReadError, match=r"v5.nii: 5 components per voxel; VolRay shows at most 4 channels"):
        read_volume(path)
    image = nibabel.Nifti1Image(np.zeros((5, 4, 3, 1, 2, 2), np.int16), _affine())
    nibabel.save(image, str(tmp_path / "six.nii"))
    with pytest.raises(VolumeReadError, match="six.nii: 6D data of shape"):
        read_volume(tmp_path / "six.nii")


@pytest.mark.parametrize("names", ["RGB", "RGBA"])
def test_rgb24_and_rgba32_voxels_become_channels(tmp_path, names):
    parts = [volume((3, 4, 5), np.uint8, seed=c) + 60 * c for c in range(len(names))]
    stored = np.zeros((3, 4, 5), dtype=[(n, "u1") for n in names])
    for name, part in zip(names, parts):
        stored[name] = part
    path = write_nifti(tmp_path / "colour.nii", stored, _affine(), slope=2.0, inter=1.0)  # ignored for RGB
    assert nibabel.load(path).header["datatype"] == (128 if names == "RGB" else 2304)
    vol = read_volume(path)
    assert len(vol.all_channels) == len(names)
    for got, want in zip(vol.all_channels, parts, strict=True):
        assert got.dtype == np.uint8 and got.flags.c_contiguous
        np.testing.assert_array_equal(got, want)
