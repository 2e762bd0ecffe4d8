"""MetaImage reader: .mhd + raw / zlib data, .mha LOCAL data, geometry tags and their synonyms, bad headers."""

import doctest
import zlib

import numpy as np
import pytest
from reader_samples import ORIGIN, asymmetric, expected_index_to_object, rotation_z, world, write_mhd

from volray.addon.io import metaimage
from volray.addon.io.errors import VolumeReadError


def test_doctests():
    result = doctest.testmod(metaimage, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


@pytest.mark.parametrize("compressed", [False, True])
@pytest.mark.parametrize("msb", [False, True])
def test_asymmetric_volume_with_rotation(tmp_path, compressed, msb):
    direction = rotation_z(-40)
    vol = metaimage.read_mhd(write_mhd(tmp_path, asymmetric(np.uint16), compressed, msb, direction))
    np.testing.assert_array_equal(vol.array, asymmetric(np.uint16))
    assert vol.array.dtype.isnative
    np.testing.assert_allclose(vol.index_to_object, expected_index_to_object(direction), atol=1e-12)
    np.testing.assert_allclose(world(vol, (0, 0, 0)), ORIGIN)
    assert vol.metadata["compressed"] is compressed


@pytest.mark.parametrize("dtype", ["u1", "i1", "u2", "i2", "u4", "i4", "f4", "f8"])
def test_every_element_type(tmp_path, dtype):
    vol = metaimage.read_mhd(write_mhd(tmp_path, asymmetric(dtype), msb=True))
    assert vol.array.dtype == np.dtype(dtype)
    np.testing.assert_array_equal(vol.array, asymmetric(dtype))


DATA = asymmetric(np.float32).tobytes()


def _mhd(tmp_path, body: str, data: bytes | None = DATA, data_name="d.raw", name="h.mhd"):
    if data is not None:
        (tmp_path / data_name).write_bytes(data)
    path = tmp_path / name
    path.write_text(body)
    return path


BASIC = "NDims = 3\nDimSize = 5 3 2\nElementType = MET_FLOAT\n"


def test_synonyms_element_size_position_orientation(tmp_path):
    direction = rotation_z(90)
    matrix = " ".join(str(v) for v in direction.T.ravel())
    body = BASIC + f"ElementSize = 0.5 0.25 2\nPosition = 10 -20 30\nOrientation = {matrix}\nElementDataFile = d.raw\n"
    vol = metaimage.read_mhd(_mhd(tmp_path, body))
    np.testing.assert_allclose(vol.index_to_object, expected_index_to_object(direction), atol=1e-12)
    body = BASIC + f"ElementSpacing = 0.5 0.25 2\nOrigin = 10 -20 30\nRotation = {matrix}\nElementDataFile = d.raw\n"
    vol = metaimage.read_mhd(_mhd(tmp_path, body))
    np.testing.assert_allclose(vol.index_to_object, expected_index_to_object(direction), atol=1e-12)


def test_case_insensitive_tags_and_anatomical_orientation(tmp_path):
    body = "ndims = 3\ndimsize = 5 3 2\nelementtype = MET_FLOAT\nAnatomicalOrientation = RAI\nelementdatafile = d.raw\n"
    vol = metaimage.read_mhd(_mhd(tmp_path, body))
    np.testing.assert_array_equal(vol.array, asymmetric(np.float32))
    assert vol.metadata["space"] == "RAI"


def test_header_size_and_minus_one(tmp_path):
    vol = metaimage.read_mhd(_mhd(tmp_path, BASIC + "HeaderSize = 7\nElementDataFile = d.raw\n", b"1234567" + DATA))
    np.testing.assert_array_equal(vol.array, asymmetric(np.float32))
    vol = metaimage.read_mhd(_mhd(tmp_path, BASIC + "HeaderSize = -1\nElementDataFile = d.raw\n", b"xyz" * 9 + DATA))
    np.testing.assert_array_equal(vol.array, asymmetric(np.float32))


@pytest.mark.parametrize("compressed", [False, True])
def test_mha_with_local_data(tmp_path, compressed):
    payload = zlib.compress(DATA) if compressed else DATA
    path = tmp_path / "v.mha"
    header = BASIC + f"CompressedData = {compressed}\nElementDataFile = LOCAL\n"
    path.write_bytes(header.encode() + payload)
    vol = metaimage.read_mha(path)
    np.testing.assert_array_equal(vol.array, asymmetric(np.float32))
    assert vol.metadata["data_file"] == str(path)


def test_data_file_name_with_spaces(tmp_path):
    vol = metaimage.read_mhd(_mhd(tmp_path, BASIC + "ElementDataFile = my scan 1.raw\n", data_name="my scan 1.raw"))
    np.testing.assert_array_equal(vol.array, asymmetric(np.float32))


def test_4d_with_size_one_last_axis(tmp_path):
    body = "NDims = 4\nDimSize = 5 3 2 1\nElementType = MET_FLOAT\nElementSpacing = 0.5 0.25 2 1\n"
    body += "Offset = 10 -20 30 0\nElementDataFile = d.raw\n"
    vol = metaimage.read_mhd(_mhd(tmp_path, body))
    np.testing.assert_array_equal(vol.array, asymmetric(np.float32))
    np.testing.assert_allclose(vol.index_to_object, expected_index_to_object())


def test_compressed_data_size_larger_than_the_file_is_truncation(tmp_path):
    payload = zlib.compress(DATA)
    body = BASIC + f"CompressedData = True\nCompressedDataSize = {len(payload) + 50}\nElementDataFile = d.zraw\n"
    with pytest.raises(VolumeReadError, match="the file is truncated"):
        metaimage.read_mhd(_mhd(tmp_path, body, payload[:-10], data_name="d.zraw"))


def test_corrupt_zlib_data(tmp_path):
    body = BASIC + "CompressedData = True\nElementDataFile = d.zraw\n"
    with pytest.raises(VolumeReadError, match="corrupt or truncated"):
        metaimage.read_mhd(_mhd(tmp_path, body, b"not zlib at all" * 4, data_name="d.zraw"))
    payload = zlib.compress(DATA)
    with pytest.raises(VolumeReadError, match="corrupt or truncated"):
        metaimage.read_mhd(_mhd(tmp_path, body, payload[: len(payload) // 2], data_name="d.zraw"))


def test_compressed_data_of_the_wrong_size(tmp_path):
    body = BASIC.replace("5 3 2", "5 3 3") + "CompressedData = True\nElementDataFile = d.zraw\n"
    with pytest.raises(VolumeReadError, match="expected 5\\*3\\*3\\*4 = 180 bytes .* decompressed data has 120 bytes"):
        metaimage.read_mhd(_mhd(tmp_path, body, zlib.compress(DATA), data_name="d.zraw"))


def test_size_mismatch_names_both_counts(tmp_path):
    with pytest.raises(VolumeReadError, match="expected 5\\*3\\*2\\*4 = 120 bytes after a 0-byte header, file has 60"):
        metaimage.read_mhd(_mhd(tmp_path, BASIC + "ElementDataFile = d.raw\n", DATA[:60]))


@pytest.mark.parametrize(
    "body, match",
    [
        ("NDims = 3\nDimSize = 5 3 2\nElementType = MET_LONG_LONG\nElementDataFile = d.raw\n",
         "line 3 'ElementType = MET_LONG_LONG': MET_LONG_LONG is not supported"),
        ("NDims = 2\nDimSize = 5 3\nElementType = MET_FLOAT\nElementDataFile = d.raw\n", "only 3D"),
        ("NDims = 3\nDimSize = 5 3\nElementType = MET_FLOAT\nElementDataFile = d.raw\n", "expected 3 numbers, found 2"),
        ("NDims = 3\nDimSize = 5 -3 2\nElementType = MET_FLOAT\nElementDataFile = d.raw\n", "every size must be >= 1"),
        ("NDims = 3\nDimSize = 5 3 two\nElementType = MET_FLOAT\nElementDataFile = d.raw\n",
         "line 2 'DimSize = 5 3 two': expected numbers"),
        (BASIC + "ElementNumberOfChannels = 5\nElementDataFile = d.raw\n", "5 channels; VolRay shows 1 to 4"),
        (BASIC + "ElementSpacing = 1 0 1\nElementDataFile = d.raw\n", "spacing must be positive"),
        (BASIC + "TransformMatrix = 1 0 0 1 0 0 0 0 1\nElementDataFile = d.raw\n", "singular"),
        (BASIC + "ElementByteOrderMSB = Maybe\nElementDataFile = d.raw\n", "expected True or False"),
        (BASIC + "BinaryData = False\nElementDataFile = d.raw\n", "ASCII MetaImage"),
        (BASIC + "ElementDataFile = LIST\n", "multi-file"),
        (BASIC + "ElementDataFile = slice%03d.raw 1 10 1\n", "multi-file"),
        (BASIC + "HeaderSize = -5\nElementDataFile = d.raw\n", "HeaderSize must be >= 0"),
        (BASIC + "CompressedData = True\nHeaderSize = -1\nElementDataFile = d.raw\n", "not possible with compressed"),
        (BASIC + "NDims = 3\nElementDataFile = d.raw\n", "NDims given twice"),
        (BASIC, "no 'ElementDataFile' tag"),
        ("DimSize = 5 3 2\nElementType = MET_FLOAT\nElementDataFile = d.raw\n", "no 'ndims' tag"),
        ("ObjectType = Mesh\n" + BASIC + "ElementDataFile = d.raw\n", "only 'ObjectType = Image'"),
        (BASIC + "this is not a tag\nElementDataFile = d.raw\n", "line 4 'this is not a tag': expected 'Tag = value'"),
        (BASIC + "ElementDataFile = ../away/d.raw\n", "outside the header's folder .* does not exist"),
    ],
)  # fmt: skip
def test_bad_headers_quote_the_line(tmp_path, body, match):
    with pytest.raises(VolumeReadError, match=match):
        metaimage.read_mhd(_mhd(tmp_path, body))


def test_missing_header(tmp_path):
    with pytest.raises(VolumeReadError, match="not found"):
        metaimage.read_mhd(tmp_path / "none.mhd")
