"""read_volume: the reader chosen by file name, raw layout from the name, and NaN/Inf counting and replacement."""

import doctest

import numpy as np
import pytest
from reader_samples import asymmetric, write_mhd, write_nhdr, write_raw

from volray.addon import io as volray_io
from volray.addon.io import binary, data_paths, errors, formats, loaded, read_volume, sanitize
from volray.addon.io.errors import VolumeReadError


@pytest.mark.parametrize("module", [formats, errors, loaded, binary, data_paths], ids=lambda m: m.__name__)
def test_doctests(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def test_package_exports_resolve():
    for name in volray_io.__all__:
        assert getattr(volray_io, name) is not None


@pytest.mark.parametrize(
    "name, kind",
    [("a.raw", "raw"), ("a.RAW.GZ", "raw"), ("a.gz", "raw"), ("a.nhdr", "nrrd"), ("a.nrrd", "nrrd"),
     ("a.mhd", "metaimage"), ("a.mha", "metaimage"), ("/x/y.vdb", "vdb"), ("a.nii", "nifti"), ("a.NII.GZ", "nifti"),
     ("a.hdr", "nifti"), ("a.dcm", "dicom"), ("a.tif", "tiff"), ("a.ome.tiff", "tiff")],
)  # fmt: skip
def test_volume_format(name, kind):
    assert formats.volume_format(name) == kind


@pytest.mark.parametrize("name", ["a", "a.png", "a.czi", "a.nii.bz2"])
def test_unknown_formats_are_refused_with_the_list(name):
    with pytest.raises(VolumeReadError, match="not supported|unknown volume file type"):
        formats.volume_format(name)


def test_each_header_format_goes_to_its_reader(tmp_path):
    expected = asymmetric(np.int16)
    assert read_volume(write_nhdr(tmp_path, expected)).metadata["format"] == "nrrd"
    vol = read_volume(write_mhd(tmp_path, expected))
    assert vol.metadata["format"] == "metaimage" and vol.metadata["nonfinite_count"] == 0
    np.testing.assert_array_equal(vol.array, expected)


def test_raw_layout_from_the_name_or_options(tmp_path):
    expected = asymmetric(np.uint16)
    path = write_raw(tmp_path, expected, name="v_5x3x2_uint16_be.raw", endian="big")
    np.testing.assert_array_equal(read_volume(path).array, expected)
    np.testing.assert_array_equal(read_volume(path, raw_options={"shape": (5, 3, 2), "dtype": "u16",
                                                                 "byte_order": "big"}).array, expected)  # fmt: skip
    gz = write_raw(tmp_path, expected, name="v_5x3x2_u16.raw.gz", compress=True)
    np.testing.assert_array_equal(read_volume(gz).array, expected)


def test_raw_without_layout_says_what_is_missing(tmp_path):
    path = write_raw(tmp_path, asymmetric(np.uint8), name="scan.raw")
    with pytest.raises(VolumeReadError, match="does not give the dimensions and voxel type"):
        read_volume(path)
    path = write_raw(tmp_path, asymmetric(np.uint8), name="scan_5x3x2.raw")
    with pytest.raises(VolumeReadError, match="does not give the voxel type"):
        read_volume(path)


def _with_nonfinite():
    a = asymmetric(np.float32) + 1.0
    a[0, 0, 0] = np.nan
    a[1, 2, 4] = np.inf
    a[1, 0, 3] = -np.inf
    return a


@pytest.mark.parametrize("fill, value", [("zero", 0.0), ("min", 2.0), ("none", None)])
def test_nonfinite_counted_and_replaced(tmp_path, fill, value):
    path = write_raw(tmp_path, _with_nonfinite(), name="v_5x3x2_float32.raw")
    vol = read_volume(path, nonfinite=fill)
    assert vol.metadata["nonfinite_count"] == 3 and vol.metadata["nonfinite_fill"] == fill
    finite = asymmetric(np.float32) + 1.0
    for index in [(0, 0, 0), (1, 2, 4), (1, 0, 3)]:
        if value is None:
            assert not np.isfinite(vol.array[index])
        else:
            assert vol.array[index] == value
            finite[index] = value
    if value is not None:
        np.testing.assert_array_equal(vol.array, finite)
        assert path.read_bytes() == _with_nonfinite().tobytes()  # the memmapped file itself is never written


def test_sanitize_writable_arrays_in_place_and_read_only_ones_by_copy():
    a = _with_nonfinite()
    fixed, count = sanitize(a, "zero")
    assert count == 3 and fixed is a and np.all(np.isfinite(a))
    b = _with_nonfinite()
    b.flags.writeable = False
    fixed, count = sanitize(b, "min")
    assert count == 3 and fixed is not b and np.isnan(b[0, 0, 0]) and fixed[0, 0, 0] == 2.0


def test_sanitize_edge_cases():
    ints = np.arange(8, dtype=np.int16).reshape(2, 2, 2)
    assert sanitize(ints, "min") == (ints, 0)
    clean = np.ones((2, 2, 2), np.float64)
    assert sanitize(clean)[0] is clean and sanitize(clean)[1] == 0
    all_bad = np.full((2, 2, 2), np.nan, np.float32)
    fixed, count = sanitize(all_bad, "min")
    assert count == 8 and np.all(fixed == 0.0)  # no finite minimum exists: 0
    big = np.ones((300, 200, 100), np.float32)  # several slabs
    big[299, 199, 99] = np.nan
    big[0, 0, 0] = -5
    fixed, count = sanitize(big, "min")
    assert count == 1 and fixed[299, 199, 99] == -5
    with pytest.raises(ValueError, match="unknown fill"):
        sanitize(clean, "mean")


def test_negate_flips_signed_values_and_refuses_unsigned(tmp_path):
    import numpy as np

    from volray.addon.io.errors import VolumeReadError
    from volray.addon.io.formats import read_volume

    values = np.array([-1.5, 0.0, 2.0, 3.0], dtype=np.float32)
    (tmp_path / "ls_4x1x1_float32.raw").write_bytes(values.tobytes())
    vol = read_volume(tmp_path / "ls_4x1x1_float32.raw", negate=True)  # a read-only memory map: one copy
    assert vol.array.ravel().tolist() == [1.5, 0.0, -2.0, -3.0] and vol.metadata["negated"] is True
    (tmp_path / "u_4x1x1_uint8.raw").write_bytes(bytes([1, 2, 3, 4]))
    with pytest.raises(VolumeReadError, match="cannot negate unsigned uint8"):
        read_volume(tmp_path / "u_4x1x1_uint8.raw", negate=True)
