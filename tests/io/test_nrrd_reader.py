"""NRRD reader: detached and attached headers, encodings, geometry, skips, data-file policy, bad headers."""

import bz2
import doctest
import gzip

import numpy as np
import pytest
from reader_samples import ORIGIN, asymmetric, expected_index_to_object, rotation_z, world, write_nhdr

from volray.addon.io import nrrd
from volray.addon.io.errors import VolumeReadError


def test_doctests():
    result = doctest.testmod(nrrd, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


@pytest.mark.parametrize("encoding", ["raw", "gzip"])
@pytest.mark.parametrize("endian", ["little", "big"])
def test_asymmetric_volume_with_rotation(tmp_path, encoding, endian):
    direction = rotation_z(30)
    vol = nrrd.read_nhdr(write_nhdr(tmp_path, asymmetric(np.int16), encoding, endian, direction))
    np.testing.assert_array_equal(vol.array, asymmetric(np.int16))
    assert vol.array.dtype.isnative
    np.testing.assert_allclose(vol.index_to_object, expected_index_to_object(direction), atol=1e-12)
    np.testing.assert_allclose(world(vol, (0, 0, 0)), ORIGIN)
    assert vol.metadata["space"] == "left-posterior-superior"
    assert vol.metadata["data_file"].endswith("vol.raw" + (".gz" if encoding == "gzip" else ""))


@pytest.mark.parametrize("dtype", ["u1", "i1", "u2", "i2", "u4", "i4", "f4", "f8"])
def test_every_type(tmp_path, dtype):
    vol = nrrd.read_nhdr(write_nhdr(tmp_path, asymmetric(dtype), endian="big"))
    assert vol.array.dtype == np.dtype(dtype)
    np.testing.assert_array_equal(vol.array, asymmetric(dtype))


def _header(tmp_path, body: str, data: bytes | None = None, data_name="d.raw", name="h.nhdr"):
    if data is not None:
        (tmp_path / data_name).write_bytes(data)
    path = tmp_path / name
    path.write_text("NRRD0005\n" + body)
    return path


BASIC = "type: float\ndimension: 3\nsizes: 5 3 2\nendian: little\n"
DATA = asymmetric(np.float32).tobytes()


def test_spacings_without_space(tmp_path):
    path = _header(tmp_path, BASIC + "encoding: raw\nspacings: 0.5 nan 2\ndata file: d.raw\n", DATA)
    vol = nrrd.read_nhdr(path)
    np.testing.assert_allclose(np.diag(vol.index_to_object)[:3], [0.5, 1.0, 2.0])  # nan -> unit spacing
    np.testing.assert_allclose(vol.index_to_object[:3, 3], 0)


def test_no_geometry_is_unit_spacing(tmp_path):
    vol = nrrd.read_nhdr(_header(tmp_path, BASIC + "encoding: raw\ndata file: d.raw\n", DATA))
    np.testing.assert_allclose(vol.index_to_object, np.eye(4))


def test_4d_with_a_size_one_axis(tmp_path):
    body = (
        "type: float\ndimension: 4\nsizes: 1 5 3 2\nendian: little\nencoding: raw\nkinds: scalar space space space\n"
        "space: right-anterior-superior\nspace directions: none (0.5,0,0) (0,0.25,0) (0,0,2)\n"
        "space origin: (10,-20,30)\ndata file: d.raw\n"
    )
    vol = nrrd.read_nhdr(_header(tmp_path, body, DATA))
    np.testing.assert_array_equal(vol.array, asymmetric(np.float32))
    np.testing.assert_allclose(vol.index_to_object, expected_index_to_object())
    assert vol.metadata["space"] == "right-anterior-superior"


def test_4d_without_a_size_one_axis_is_refused(tmp_path):
    body = "type: float\ndimension: 4\nsizes: 2 5 3 2\nendian: little\nencoding: raw\ndata file: d.raw\n"
    with pytest.raises(VolumeReadError, match="line 4 'sizes: 2 5 3 2'.*one component axis"):
        nrrd.read_nhdr(_header(tmp_path, body, DATA * 2))


def test_bzip2_and_ascii_encodings(tmp_path):
    vol = nrrd.read_nhdr(_header(tmp_path, BASIC + "encoding: bzip2\ndata file: d.raw.bz2\n", bz2.compress(DATA),
                                 data_name="d.raw.bz2"))  # fmt: skip
    np.testing.assert_array_equal(vol.array, asymmetric(np.float32))
    text = " ".join(str(v) for v in asymmetric(np.float32).ravel()).encode()
    vol = nrrd.read_nhdr(_header(tmp_path, BASIC + "encoding: ascii\ndata file: d.txt\n", text, data_name="d.txt"))
    np.testing.assert_array_equal(vol.array, asymmetric(np.float32))


def test_attached_nrrd_raw_and_gzip(tmp_path):
    for encoding, payload in (("raw", DATA), ("gzip", gzip.compress(DATA))):
        path = tmp_path / f"a_{encoding}.nrrd"
        path.write_bytes(f"NRRD0004\n{BASIC}encoding: {encoding}\n\n".encode() + payload)
        vol = nrrd.read_nrrd(path)
        np.testing.assert_array_equal(vol.array, asymmetric(np.float32))
        assert vol.metadata["data_file"] == str(path)


def test_line_skip_and_byte_skip(tmp_path):
    data = b"# preamble line 1\r\npreamble line 2\n" + b"\x07" * 5 + DATA
    body = BASIC + "encoding: raw\nline skip: 2\nbyte skip: 5\ndata file: d.raw\n"
    np.testing.assert_array_equal(nrrd.read_nhdr(_header(tmp_path, body, data)).array, asymmetric(np.float32))


def test_byte_skip_applies_to_decompressed_gzip_data(tmp_path):
    body = BASIC + "encoding: gzip\nbyte skip: 3\ndata file: d.raw.gz\n"
    vol = nrrd.read_nhdr(_header(tmp_path, body, gzip.compress(b"abc" + DATA), data_name="d.raw.gz"))
    np.testing.assert_array_equal(vol.array, asymmetric(np.float32))


def test_byte_skip_minus_one_reads_the_end_of_the_file(tmp_path):
    body = BASIC + "encoding: raw\nbyte skip: -1\ndata file: d.raw\n"
    vol = nrrd.read_nhdr(_header(tmp_path, body, b"some unknown header of any length" + DATA))
    np.testing.assert_array_equal(vol.array, asymmetric(np.float32))


def test_field_spelling_variants_and_key_values(tmp_path):
    body = "Type: float\ndimension: 3\nsizes: 5 3 2\nendian: little\nencoding: raw\ndatafile: ./d.raw\nbyteskip: 0\n"
    body += "patient:=anonymous: yes\n"
    vol = nrrd.read_nhdr(_header(tmp_path, body, DATA))
    assert vol.metadata["nrrd_keys"] == {"patient": "anonymous: yes"}


def test_data_file_outside_the_header_folder_is_allowed(tmp_path):
    (tmp_path / "shared").mkdir()
    (tmp_path / "headers").mkdir()
    (tmp_path / "shared" / "d.raw").write_bytes(DATA)
    path = tmp_path / "headers" / "h.nhdr"
    path.write_text("NRRD0004\n" + BASIC + "encoding: raw\ndata file: ../shared/d.raw\n")
    np.testing.assert_array_equal(nrrd.read_nhdr(path).array, asymmetric(np.float32))
    path.write_text("NRRD0004\n" + BASIC + f"encoding: raw\ndata file: {tmp_path / 'shared' / 'd.raw'}\n")
    np.testing.assert_array_equal(nrrd.read_nhdr(path).array, asymmetric(np.float32))


@pytest.mark.parametrize(
    "name, note",
    [
        ("../elsewhere/d.raw", "outside the header's folder"),
        ("/no/such/dir/d.raw", "an absolute path"),
        ("missing.raw", "does not exist"),
    ],
)
def test_missing_data_file_reports_where_it_pointed(tmp_path, name, note):
    path = _header(tmp_path, BASIC + f"encoding: raw\ndata file: {name}\n")
    with pytest.raises(VolumeReadError, match="data file .* does not exist") as info:
        nrrd.read_nhdr(path)
    assert note in str(info.value) and str(path) in str(info.value)


def test_size_mismatch_names_both_counts(tmp_path):
    path = _header(tmp_path, BASIC + "encoding: raw\ndata file: d.raw\n", DATA[:-8])
    with pytest.raises(VolumeReadError, match="expected 5\\*3\\*2\\*4 = 120 bytes after a 0-byte header, file has 112"):
        nrrd.read_nhdr(path)


@pytest.mark.parametrize(
    "body, match",
    [
        ("type: float\ndimension: 3\nsizes: 5 3 x\nendian: little\nencoding: raw\ndata file: d.raw\n",
         "line 4 'sizes: 5 3 x': 'sizes' must be whole numbers"),
        ("type: float\ndimension: 2\nsizes: 5 3\nendian: little\nencoding: raw\ndata file: d.raw\n",
         "line 3 'dimension: 2': only 3D"),
        ("type: float\ndimension: 3\nsizes: 5 3\nendian: little\nencoding: raw\ndata file: d.raw\n",
         "needs 3 sizes, found 2"),
        ("type: float\ndimension: 3\nsizes: 5 0 2\nendian: little\nencoding: raw\ndata file: d.raw\n",
         "every size must be >= 1"),
        ("type: int64\ndimension: 3\nsizes: 5 3 2\nendian: little\nencoding: raw\ndata file: d.raw\n",
         "line 2 'type: int64': type 'int64' is not supported"),
        ("type: quaternion\ndimension: 3\nsizes: 5 3 2\nendian: little\nencoding: raw\ndata file: d.raw\n",
         "unknown type 'quaternion'"),
        ("type: float\ndimension: 3\nsizes: 5 3 2\nendian: little\nencoding: hex\ndata file: d.raw\n",
         "line 6 'encoding: hex': encoding 'hex' is not supported"),
        ("type: float\ndimension: 3\nsizes: 5 3 2\nencoding: raw\ndata file: d.raw\n",
         "multi-byte data needs 'endian: little' or 'endian: big'"),
        ("type: float\ndimension: 3\nsizes: 5 3 2\nendian: little\nencoding: raw\nsizes: 5 3 2\ndata file: d.raw\n",
         "line 7 'sizes: 5 3 2': field 'sizes' given twice"),
        ("type: float\ndimension: 3\nsizes: 5 3 2\nendian: little\nencoding: raw\ndata file: LIST\n",
         "LIST or a numbered pattern"),
        ("type: float\ndimension: 3\nsizes: 5 3 2\nendian: little\nencoding: raw\n",
         "a detached header needs a 'data file:'"),
        ("dimension: 3\nsizes: 5 3 2\nendian: little\nencoding: raw\ndata file: d.raw\n", "no 'type' field"),
        ("type: float\ndimension: 3\nsizes: 5 3 2\nendian: little\nencoding: raw\nthis line is junk\n",
         "line 7 'this line is junk': expected 'field: value'"),
        (BASIC + "encoding: raw\nspace directions: (1,0,0) (0,1,0)\ndata file: d.raw\n",
         "needs 3 entries .* found 2"),
        (BASIC + "encoding: raw\nspace directions: (1,0,0) (0,1,0) (1,x,0)\ndata file: d.raw\n",
         "must be numbers like"),
        (BASIC + "encoding: raw\nspace directions: (1,0,0) (0,1,0) none\ndata file: d.raw\n", "direction 'none'"),
        (BASIC + "encoding: raw\nspace directions: (1,0,0) (0,1,0) (1,1,0)\ndata file: d.raw\n", "not independent"),
        (BASIC + "encoding: raw\nspace directions: (1,0,0) (0,1,0) [0,0,1]\ndata file: d.raw\n",
         "must be vectors like"),
        (BASIC + "encoding: raw\nspace origin: (1,2)\ndata file: d.raw\n", "one vector of 3 numbers"),
        (BASIC + "encoding: gzip\nbyte skip: -1\ndata file: d.raw\n", "works only with 'encoding: raw'"),
        (BASIC + "encoding: raw\nline skip: 9\ndata file: d.raw\n", "'line skip: 9' but the file ends after 0 lines"),
        (BASIC + "encoding: raw\nspacings: 1 1\ndata file: d.raw\n", "needs 3 entries"),
    ],
)  # fmt: skip
def test_bad_headers_quote_the_line(tmp_path, body, match):
    with pytest.raises(VolumeReadError, match=match):
        nrrd.read_nhdr(_header(tmp_path, body, DATA))


def test_not_a_nrrd_file(tmp_path):
    path = tmp_path / "x.nhdr"
    path.write_bytes(b"\x89PNG\r\n\x1a\n...")
    with pytest.raises(VolumeReadError, match="not a NRRD file"):
        nrrd.read_nhdr(path)


def test_missing_header(tmp_path):
    with pytest.raises(VolumeReadError, match="not found"):
        nrrd.read_nhdr(tmp_path / "none.nhdr")


def test_corrupt_gzip_data(tmp_path):
    body = BASIC + "encoding: gzip\ndata file: d.raw.gz\n"
    path = _header(tmp_path, body, gzip.compress(DATA)[:20], data_name="d.raw.gz")
    with pytest.raises(VolumeReadError, match="corrupt or truncated"):
        nrrd.read_nhdr(path)


def test_header_values_are_never_evaluated(tmp_path):
    body = BASIC + "encoding: raw\nspace origin: (__import__('os').system('false'),0,0)\ndata file: d.raw\n"
    with pytest.raises(VolumeReadError, match="must be numbers"):
        nrrd.read_nhdr(_header(tmp_path, body, DATA))


def test_a_list_of_data_files_is_refused_with_its_own_message(tmp_path):
    """``data file: LIST`` is followed by one file name a line; those lines were reported as malformed fields."""
    (tmp_path / "s0.raw").write_bytes(DATA)
    path = tmp_path / "list.nhdr"
    path.write_text("NRRD0004\n" + BASIC + "encoding: raw\ndata file: LIST\ns0.raw\ns1.raw\n")
    with pytest.raises(VolumeReadError, match="multi-file data .LIST or a numbered pattern. is not supported"):
        nrrd.read_nhdr(path)
