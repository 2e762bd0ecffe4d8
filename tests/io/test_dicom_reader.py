"""DICOM series through pydicom: slices written one file each by pydicom, in shuffled file names, with rescale
slope and intercept and a tilted orientation, import to the array and LPS placement of the equivalent NRRD."""

import numpy as np
import pytest
from format_samples import dicom_index_to_lps, rotation, volume, write_dicom_series, write_equivalent_nrrd

from volray.addon.io import dicom, formats, read_volume
from volray.addon.io.errors import VolumeReadError
from volray.addon.io.nrrd import read_nhdr

TILT = rotation((1, -2, 0.5), 30)
ROW, COL = TILT[:, 0], TILT[:, 1]
ORIGIN = (-120.5, 80.25, 33.0)
SPACING = (0.7, 0.6)  # PixelSpacing: row spacing (between rows), column spacing


def _shuffled(n, seed=3):
    order = np.random.default_rng(seed).permutation(n)
    return [f"IM{int(order[k]) * 7 + 1:04d}" for k in range(n)]  # no suffix, not in slice order


def _series(tmp_path, raw, **kwargs):
    kwargs.setdefault("names", _shuffled(len(raw)))
    step = np.cross(ROW, COL) * 1.25
    write_dicom_series(tmp_path / "ct", raw, row=ROW, col=COL, origin=ORIGIN, pixel_spacing=SPACING, step=step,
                       **kwargs)
    return tmp_path / "ct", dicom_index_to_lps(raw.shape, ROW, COL, ORIGIN, SPACING, step)


def test_tilted_ct_series_with_rescale_matches_the_equivalent_nrrd(tmp_path):
    raw = volume((7, 5, 6), np.uint16)
    folder, expected_matrix = _series(tmp_path, raw, slope=0.5, intercept=-1024.0)
    vol = read_volume(folder)
    hu = raw.astype(np.float32) * 0.5 - 1024.0
    assert vol.metadata["format"] == "dicom" and vol.metadata["slices"] == 7
    assert vol.array.dtype == np.float32
    np.testing.assert_array_equal(vol.array, hu)
    twin = read_nhdr(write_equivalent_nrrd(tmp_path / "twin.nrrd", hu, expected_matrix, "left-posterior-superior"))
    np.testing.assert_array_equal(vol.array, twin.array)
    np.testing.assert_allclose(vol.index_to_object, twin.index_to_object, atol=1e-5)
    assert vol.metadata["space"] == twin.metadata["space"]
    np.testing.assert_allclose(vol.spacing, (0.6, 0.7, 1.25), atol=1e-6)  # not SliceThickness (99)


def test_one_file_reads_its_whole_series_and_integers_stay_integers(tmp_path):
    raw = volume((5, 4, 3), np.uint16)
    folder, matrix = _series(tmp_path, raw, intercept=-1024.0)
    vol = read_volume(sorted(folder.iterdir())[2])
    assert vol.array.dtype == np.int16
    np.testing.assert_array_equal(vol.array, raw.astype(np.int32) - 1024)
    np.testing.assert_allclose(vol.index_to_object, matrix, atol=1e-5)
    assert formats.volume_format(sorted(folder.iterdir())[0]) == "dicom"  # no suffix: the DICM marker says it


def test_gantry_tilt_keeps_the_sheared_slice_step(tmp_path):
    raw = volume((4, 3, 3), np.uint16)
    step = np.array([0.0, 0.3, 1.25])  # positions move along y too: a tilted gantry
    write_dicom_series(tmp_path / "tilt", raw, step=step, names=_shuffled(4))
    vol = read_volume(tmp_path / "tilt")
    np.testing.assert_allclose(vol.index_to_object[:3, 2], step, atol=1e-6)
    np.testing.assert_array_equal(vol.array, raw)


def test_several_series_default_to_the_largest_and_series_picks_one(tmp_path):
    big, small = volume((6, 4, 4), np.uint16), volume((3, 4, 4), np.uint16, seed=5)
    write_dicom_series(tmp_path / "mix", big, series_uid="1.2.826.0.1.1", description="big")
    write_dicom_series(tmp_path / "mix", small, series_uid="1.2.826.0.1.2", description="small",
                       names=[f"s{k}.dcm" for k in range(3)])
    listed = dicom.list_series(tmp_path / "mix")
    assert [(s.uid, s.description, s.size) for s in listed] == [("1.2.826.0.1.1", "big", 6),
                                                                 ("1.2.826.0.1.2", "small", 3)]
    vol = read_volume(tmp_path / "mix")
    assert vol.metadata["series_uid"] == "1.2.826.0.1.1" and vol.metadata["series_count"] == 2
    assert "2 series in the folder; showing the largest" in vol.metadata["notes"][0]
    np.testing.assert_array_equal(vol.array, big)
    np.testing.assert_array_equal(read_volume(tmp_path / "mix", series="1.2.826.0.1.2").array, small)
    np.testing.assert_array_equal(read_volume(tmp_path / "mix" / "s1.dcm").array, small)
    with pytest.raises(VolumeReadError, match="no series with SeriesInstanceUID 9.9; found: 1.2.826.0.1.1 big"):
        read_volume(tmp_path / "mix", series="9.9")


def test_two_orientations_in_one_series_are_refused(tmp_path):
    raw = volume((3, 4, 4), np.uint16)
    write_dicom_series(tmp_path / "two", raw, series_uid="1.2.3.4", names=["a1.dcm", "a2.dcm", "a3.dcm"])
    write_dicom_series(tmp_path / "two", raw, series_uid="1.2.3.4", row=ROW, col=COL, origin=(0, 0, 50),
                       names=["b1.dcm", "b2.dcm", "b3.dcm"])
    with pytest.raises(VolumeReadError, match="mixed orientations .*more than one stack"):
        read_volume(tmp_path / "two")


def test_a_missing_slice_is_refused_with_the_gap(tmp_path):
    raw = volume((5, 3, 3), np.uint16)
    positions = [(0, 0, 1.25 * k) for k in (0, 1, 2, 4, 5)]
    write_dicom_series(tmp_path / "gap", raw, positions=positions)
    with pytest.raises(VolumeReadError, match="not evenly spaced: 2.5 mm between slice_002.dcm and slice_003.dcm"):
        read_volume(tmp_path / "gap")


def test_two_slices_at_one_position_are_refused(tmp_path):
    write_dicom_series(tmp_path / "dup", volume((3, 3, 3), np.uint16), positions=[(0, 0, 0), (0, 0, 1), (0, 0, 1)])
    with pytest.raises(VolumeReadError, match="same position"):
        read_volume(tmp_path / "dup")


def test_folder_without_dicom_files_says_so(tmp_path):
    (tmp_path / "notes.txt").write_text("not an image")
    with pytest.raises(VolumeReadError, match="no DICOM files there"):
        read_volume(tmp_path)
