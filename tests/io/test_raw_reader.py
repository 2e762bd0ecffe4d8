"""Raw reader: layout options, byte orders, every voxel type, gzip, file-name hints, and every bad input."""

import doctest
import gzip
import os

import numpy as np
import pytest
from reader_samples import ORIGIN, SPACING, asymmetric, expected_index_to_object, world, write_raw

from volray.addon.io import raw
from volray.addon.io.binary import CANONICAL_DTYPES
from volray.addon.io.errors import VolumeReadError

OPTIONS = raw.RawOptions(shape=(5, 3, 2), dtype="f32", spacing=SPACING, origin=ORIGIN)


def test_doctests():
    result = doctest.testmod(raw, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def test_asymmetric_volume_axes_and_placement(tmp_path):
    expected = asymmetric(np.float32)
    vol = raw.read_raw(write_raw(tmp_path, expected), OPTIONS)
    assert vol.array.shape == (2, 3, 5) and vol.shape_xyz == (5, 3, 2)
    np.testing.assert_array_equal(vol.array, expected)
    assert vol.array[1, 2, 4] == 124  # k=1, j=2, i=4
    np.testing.assert_allclose(vol.index_to_object, expected_index_to_object())
    np.testing.assert_allclose(world(vol, (4, 2, 1)), [10 + 4 * 0.5, -20 + 2 * 0.25, 30 + 1 * 2.0])
    assert vol.metadata["format"] == "raw" and vol.metadata["gzip"] is False


@pytest.mark.parametrize("code", list(CANONICAL_DTYPES))
@pytest.mark.parametrize("endian", ["little", "big"])
def test_every_dtype_both_byte_orders(tmp_path, code, endian):
    dtype = np.dtype(CANONICAL_DTYPES[code])
    expected = asymmetric(dtype)
    if dtype.kind == "i":
        expected = expected - 60  # negative values check the sign survives the byte swap
    path = write_raw(tmp_path, expected, endian=endian)
    vol = raw.read_raw(path, raw.RawOptions(shape=(5, 3, 2), dtype=code, byte_order=endian))
    assert vol.array.dtype == dtype and vol.array.dtype.isnative
    np.testing.assert_array_equal(vol.array, expected)


def test_native_file_is_a_read_only_memmap(tmp_path):
    vol = raw.read_raw(write_raw(tmp_path, asymmetric(np.uint16)), raw.RawOptions(shape=(5, 3, 2), dtype="u16"))
    assert isinstance(vol.array, np.memmap)
    assert not vol.array.flags.writeable


def test_big_endian_is_swapped_into_a_native_array(tmp_path):
    path = write_raw(tmp_path, asymmetric(np.uint16), endian="big")
    vol = raw.read_raw(path, raw.RawOptions(shape=(5, 3, 2), dtype="uint16", byte_order="big"))
    assert not isinstance(vol.array, np.memmap) and vol.array.dtype == np.dtype("=u2")
    np.testing.assert_array_equal(vol.array, asymmetric(np.uint16))


def test_mmap_false_reads_a_writable_copy(tmp_path):
    vol = raw.read_raw(write_raw(tmp_path, asymmetric(np.int16)), raw.RawOptions((5, 3, 2), "i16"), mmap=False)
    assert not isinstance(vol.array, np.memmap) and vol.array.flags.writeable
    np.testing.assert_array_equal(vol.array, asymmetric(np.int16))


def test_header_bytes_are_skipped(tmp_path):
    path = write_raw(tmp_path, asymmetric(np.float64), header=b"X" * 37)
    vol = raw.read_raw(path, raw.RawOptions(shape=(5, 3, 2), dtype="double", header_bytes=37))
    np.testing.assert_array_equal(vol.array, asymmetric(np.float64))


@pytest.mark.parametrize("name", ["vol.raw.gz", "vol.raw"])  # by suffix and by magic bytes alone
def test_gzip_is_detected_and_decompressed(tmp_path, name):
    path = write_raw(tmp_path, asymmetric(np.uint16), name=name, endian="big", header=b"HEAD", compress=True)
    vol = raw.read_raw(path, raw.RawOptions(shape=(5, 3, 2), dtype="u16", byte_order="big", header_bytes=4))
    assert vol.metadata["gzip"] is True and vol.array.dtype.isnative
    np.testing.assert_array_equal(vol.array, asymmetric(np.uint16))


def test_gzip_false_reads_the_compressed_bytes_as_voxels_and_fails_the_size_check(tmp_path):
    path = write_raw(tmp_path, asymmetric(np.uint16), compress=True)
    with pytest.raises(VolumeReadError, match="expected 5\\*3\\*2\\*2 = 60 bytes"):
        raw.read_raw(path, raw.RawOptions(shape=(5, 3, 2), dtype="u16", gzip=False))


def test_gzip_size_mismatch_names_both_counts(tmp_path):
    path = write_raw(tmp_path, asymmetric(np.uint8), compress=True)  # 30 bytes decompressed
    with pytest.raises(VolumeReadError, match="expected 5\\*3\\*2\\*2 = 60 bytes .* decompressed data has 30 bytes"):
        raw.read_raw(path, raw.RawOptions(shape=(5, 3, 2), dtype="u16"))
    with pytest.raises(VolumeReadError, match="expected 5\\*3\\*1\\*1 = 15 bytes .* decompressed data has 30 bytes"):
        raw.read_raw(path, raw.RawOptions(shape=(5, 3, 1), dtype="u8"))


def test_truncated_gzip_is_reported_as_corrupt(tmp_path):
    path = tmp_path / "cut.raw.gz"
    path.write_bytes(gzip.compress(asymmetric(np.float32).tobytes())[:-12])
    with pytest.raises(VolumeReadError, match="corrupt or truncated"):
        raw.read_raw(path, OPTIONS)


def test_size_mismatch_message_names_expected_and_actual_bytes(tmp_path):
    path = tmp_path / "head.raw"
    path.write_bytes(b"\0" * 1000)
    with pytest.raises(VolumeReadError) as info:
        raw.read_raw(path, raw.RawOptions(shape=(256, 256, 128), dtype="uint16"))
    assert "expected 256*256*128*2 = 16777216 bytes after a 0-byte header, file has 1000 bytes" in str(info.value)
    assert str(path) in str(info.value)


def test_size_mismatch_suggests_header_and_type(tmp_path):
    path = write_raw(tmp_path, asymmetric(np.uint16), header=b"H" * 12)
    with pytest.raises(VolumeReadError, match="set the header size to 12"):
        raw.read_raw(path, raw.RawOptions(shape=(5, 3, 2), dtype="u16"))
    path = write_raw(tmp_path, asymmetric(np.float32), name="f.raw")
    with pytest.raises(VolumeReadError, match="a 4-byte voxel type would fit exactly"):
        raw.read_raw(path, raw.RawOptions(shape=(5, 3, 2), dtype="u16"))


@pytest.mark.parametrize("alias, code", [("uint8", "u8"), ("UINT16", "u16"), ("int16", "i16"), ("short", "i16"),
                                         ("float", "f32"), ("float32", "f32"), ("double", "f64"),
                                         ("unsigned char", "u8"), ("int32", "i32"), ("uint32", "u32"),
                                         ("int8", "i8"), ("16bit", "u16"), ("f4", "f32"),
                                         (np.uint16, "u16"), (np.dtype(">f8"), "f64")])  # fmt: skip
def test_dtype_aliases(alias, code):
    assert raw.RawOptions(shape=(1, 1, 1), dtype=alias).dtype == code


@pytest.mark.parametrize("dtype", ["complex64", "float16", "int64", "rgb", ""])
def test_unsupported_dtype_is_refused(dtype):
    with pytest.raises(VolumeReadError, match="unsupported voxel type"):
        raw.RawOptions(shape=(4, 4, 4), dtype=dtype)


@pytest.mark.parametrize("shape", [(0, 3, 2), (5, -1, 2), (5, 3, 0), (5, 3), (5, 3, 2, 1), (2.5, 3, 2), ("a", 1, 1)])
def test_zero_negative_or_malformed_dims_are_refused(shape):
    with pytest.raises(VolumeReadError, match="dimension|shape"):
        raw.RawOptions(shape=shape, dtype="u8")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"byte_order": "middle"}, "byte order"),
        ({"header_bytes": -4}, "header size"),
        ({"spacing": (1, 0, 1)}, "spacing"),
        ({"spacing": (1, float("nan"), 1)}, "spacing"),
        ({"origin": (0, float("inf"), 0)}, "origin"),
    ],
)
def test_other_bad_options_are_refused(kwargs, match):
    with pytest.raises(VolumeReadError, match=match):
        raw.RawOptions(shape=(2, 2, 2), **kwargs)


def test_missing_file(tmp_path):
    with pytest.raises(VolumeReadError, match="not found"):
        raw.read_raw(tmp_path / "nope.raw", OPTIONS)


def test_folder_instead_of_file(tmp_path):
    with pytest.raises(VolumeReadError, match="is a folder"):
        raw.read_raw(tmp_path, OPTIONS)


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root can read files without read permission")
def test_unreadable_file(tmp_path):
    path = write_raw(tmp_path, asymmetric(np.float32))
    path.chmod(0)
    try:
        with pytest.raises(VolumeReadError, match="permission denied"):
            raw.read_raw(path, OPTIONS)
    finally:
        path.chmod(0o644)


def test_unreadable_file_as_any_user(tmp_path, monkeypatch):
    """The permission path even when running as root: the OS error becomes a message that says what to do."""
    from volray.addon.io import binary

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    path = write_raw(tmp_path, asymmetric(np.float32))
    monkeypatch.setattr(binary, "open", refuse, raising=False)
    with pytest.raises(VolumeReadError, match="permission denied reading the file; check the file's permissions"):
        raw.read_raw(path, OPTIONS)


def test_options_must_be_rawoptions(tmp_path):
    with pytest.raises(TypeError):
        raw.read_raw(write_raw(tmp_path, asymmetric()), {"shape": (5, 3, 2)})


@pytest.mark.parametrize(
    "name, shape, dtype, spacing",
    [
        ("name_256x256x128_uint16.raw", (256, 256, 128), "u16", None),
        ("head_256x256x113_u16.raw", (256, 256, 113), "u16", None),
        ("foo_64x64x64_8bit.raw", (64, 64, 64), "u8", None),
        ("bonsai_256x256x256_uint8.raw", (256, 256, 256), "u8", None),
        ("x_128x128x64_float32.raw", (128, 128, 64), "f32", None),
        ("ct_512x512x100_int16_0.5x0.5x1.25.raw", (512, 512, 100), "i16", (0.5, 0.5, 1.25)),
        ("scan_1.0x1.0x2.5.raw", None, None, (1.0, 1.0, 2.5)),
        ("/data/256x256x99_dir/v_8x8x8_double.raw.gz", (8, 8, 8), "f64", None),  # folders are ignored
        ("engine256x256x128.raw", (256, 256, 128), None, None),
        ("vol_256x256x128x2.raw", None, None, None),  # four numbers: not a volume triple
        ("vol_0x10x10_uint8.raw", None, "u8", None),  # a zero dimension is no shape
        ("single_cell_10x20x30.raw", (10, 20, 30), None, None),  # "single" here is not a type
        ("notes.txt", None, None, None),
        ("", None, None, None),
        ("___xx__.raw", None, None, None),
        ("🙂_3x3x3_😀.raw", (3, 3, 3), None, None),
    ],
)
def test_parse_raw_filename(name, shape, dtype, spacing):
    hints = raw.parse_raw_filename(name)
    assert (hints.shape, hints.dtype, hints.spacing) == (shape, dtype, spacing)


def test_parse_raw_filename_byte_order_and_odd_inputs():
    assert raw.parse_raw_filename("v_4x4x4_u16_be.raw").byte_order == "big"
    assert raw.parse_raw_filename("v_4x4x4_u16_le.raw").byte_order == "little"
    for odd in (None, 123, b"bytes_4x4x4.raw", "a" * 5000, "\0_4x4x4.raw"):
        assert isinstance(raw.parse_raw_filename(odd), raw.RawFilenameHints)


def test_filename_hints_become_options(tmp_path):
    hints = raw.parse_raw_filename("t_5x3x2_float32_0.5x0.25x2.0.raw")
    vol = raw.read_raw(write_raw(tmp_path, asymmetric(np.float32)), hints.options(origin=ORIGIN))
    np.testing.assert_allclose(vol.index_to_object, expected_index_to_object())
    with pytest.raises(VolumeReadError, match="dimensions"):
        raw.parse_raw_filename("plain.raw").options()


@pytest.mark.parametrize("name, words", [
    ("short_64x64x64_uint8.raw", ("short", "uint8")),
    ("ct_16bit_8x8x8_float32.raw.gz", ("16bit", "float32")),
    ("a_u8_double_int16_2x2x2.raw", ("u8", "double", "int16")),
])
def test_two_type_words_are_refused_naming_both(tmp_path, name, words):
    """A name with words of different voxel types is ambiguous: no type is taken from it, and reading it
    without an explicit type is refused with a message naming every word."""
    hints = raw.parse_raw_filename(name)
    assert hints.dtype is None and hints.type_words == words
    assert all(repr(w) in hints.ambiguity for w in words) and "explicitly" in hints.ambiguity
    with pytest.raises(VolumeReadError, match="explicitly") as caught:
        hints.options()
    assert all(repr(w) in str(caught.value) for w in words)
    assert hints.options(dtype="u8").dtype == "u8"  # an explicit type settles it


def test_same_type_twice_is_not_ambiguous():
    hints = raw.parse_raw_filename("ct_uint16_64x64x64_u16.raw")
    assert hints.dtype == "u16" and not hints.ambiguity


def test_ambiguous_name_refused_when_read_by_name(tmp_path):
    from volray.addon.io import read_volume

    path = write_raw(tmp_path, np.zeros((2, 2, 2), np.uint8), name="short_2x2x2_uint8.raw")
    with pytest.raises(VolumeReadError, match=r"'short' \(i16\) and 'uint8' \(u8\); give the type explicitly"):
        read_volume(path)
    assert read_volume(path, raw_options={"shape": (2, 2, 2), "dtype": "u8"}).array.dtype == np.uint8
