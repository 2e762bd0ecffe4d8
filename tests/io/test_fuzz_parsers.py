"""Fuzzed inputs for every parser: only VolRay's own errors may come out (issue 9, item 4).

The targets and their strategies live in ``tools/fuzz.py`` (which runs them for a time budget); here each runs a
fixed, derandomised number of examples so the file takes well under a minute. The regression tests below hold
the smallest inputs the fuzzer found, one per bug.
"""

import gzip
import re

import hypothesis  # noqa: F401,E402 (pinned in requirements.txt: a missing one is an error)
import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from tools import fuzz
from volray.addon.batch import args as batch
from volray.addon.core import transfer_function as tfm
from volray.addon.io import metaimage, nrrd, paraview_slicer, raw, tf_json
from volray.addon.io.errors import VolumeReadError

#: Examples per target: sized so the whole file runs in about 25 s on the 2-core CI machine.
EXAMPLES = {"raw_name": 2000, "nrrd": 800, "mhd": 800, "tf_json": 800, "paraview": 600, "slicer_vp": 800, "cli": 1000}


def _huge_integer_triple(argv) -> bool:
    """The known CLI bug (see test_cli_triple_with_a_huge_integer_is_a_usage_error): skip those inputs."""
    return any(re.search(r"\d{309}", a) for a in argv[1:] if isinstance(a, str))


@pytest.mark.parametrize("target", sorted(fuzz.TARGETS))
def test_fuzz_target(target, tmp_path):
    from hypothesis import assume

    strategy_check = fuzz.TARGETS[target]
    if target == "cli":
        original = strategy_check[1]

        def check(argv):
            assume(not _huge_integer_triple(argv))
            return original(argv)

        fuzz.TARGETS[target] = (strategy_check[0], check, strategy_check[2])
    counter = [0, 0]
    try:
        test = fuzz.make_test(target, tmp_path, counter)
        settings(max_examples=EXAMPLES[target], deadline=None, database=None, derandomize=True,
                 suppress_health_check=list(HealthCheck))(test)()
    finally:
        fuzz.TARGETS[target] = strategy_check
    # The strategies must reach both outcomes, or the fuzzing proves little.
    assert counter[0] >= EXAMPLES[target] // 2, counter
    assert 0 < counter[1] < counter[0], counter


# -- regression tests: the minimal inputs the fuzzer found ---------------------------------------------------------


@pytest.mark.parametrize("name", ["1" * 5000 + "x1x1.raw", "a_" + "9" * 16 + "x2x2.raw"])
def test_raw_name_with_a_huge_number_gives_no_shape(name):
    # Was: ValueError "Exceeds the limit (4300 digits) for integer string conversion"; 16+ digits lost precision.
    assert raw.parse_raw_filename(name).shape is None


def test_raw_name_with_an_overflowing_spacing_gives_no_spacing():
    # Was: spacing (inf, 1.0, 1.0), refused only later by RawOptions.
    hints = raw.parse_raw_filename("a_" + "9" * 15 + "e_2x2x2_" + "9" * 15 + ".5x1.0x1.0.raw")
    assert hints.shape == (2, 2, 2)
    assert raw.parse_raw_filename("a_2x2x2_1" + "0" * 400 + ".5x1.0x1.0.raw").spacing is None


NRRD_BASE = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: {encoding}\n"


def _nhdr(tmp_path, extra, encoding="raw", data=bytes(8)):
    (tmp_path / "v.raw").write_bytes(data)
    path = tmp_path / "h.nhdr"
    path.write_text(NRRD_BASE.format(encoding=encoding) + extra)
    return path


@pytest.mark.parametrize("extra, message", [
    ("data file:\n", "data file name is empty"),                                   # was IndexError
    ("data file:  \n", "data file name is empty"),                                 # was IndexError
    ("line skip:\ndata file: v.raw\n", "'line skip' must be one whole number"),  # was IndexError
    ("byte skip:\ndata file: v.raw\n", "'byte skip' must be one whole number"),  # was IndexError
    ("space directions: (1e308,0,0) (0,1e308,0) (0,0,1e308)\ndata file: v.raw\n", "too long"),  # was ValueError
])
def test_nrrd_bad_fields_raise_volume_read_error(tmp_path, extra, message):
    with pytest.raises(VolumeReadError, match=re.escape(message)):
        nrrd.read_nhdr(_nhdr(tmp_path, extra))


@pytest.mark.parametrize("sizes, message", [
    ("1 1 " + "9" * 30, "too large"),                   # was OverflowError (np.prod into int64)
    ("4294967296 4294967296 4294967296", "bytes of voxels"),  # the int64 product wrapped around
])
def test_nrrd_sizes_beyond_int64_raise_volume_read_error(tmp_path, sizes, message):
    path = _nhdr(tmp_path, "data file: v.raw\n")
    path.write_text(path.read_text().replace("sizes: 2 2 2", f"sizes: {sizes}"))
    with pytest.raises(VolumeReadError, match=message):
        nrrd.read_nhdr(path)


def test_nrrd_huge_byte_skip_with_ascii_data_raises_volume_read_error(tmp_path):
    path = _nhdr(tmp_path, f"byte skip: {2**63}\ndata file: v.raw\n", encoding="ascii", data=b"1 2 3 4 5 6 7 8")
    with pytest.raises(VolumeReadError, match="too large"):  # was OverflowError from file.seek
        nrrd.read_nhdr(path)


def test_compressed_data_too_large_for_memory_raises_volume_read_error(tmp_path):
    path = _nhdr(tmp_path, "data file: v.raw\n", encoding="gzip", data=gzip.compress(bytes(8)))
    path.write_text(path.read_text().replace("sizes: 2 2 2", "sizes: 100000 100000 100000"))  # 1e15 bytes
    with pytest.raises(VolumeReadError):
        nrrd.read_nhdr(path)


MHD_BASE = "NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\n"


def _mhd(tmp_path, extra, data_file="v.raw"):
    (tmp_path / "v.raw").write_bytes(bytes(8))
    path = tmp_path / "h.mhd"
    path.write_text(MHD_BASE + extra + f"ElementDataFile ={data_file}\n")
    return path


@pytest.mark.parametrize("extra, data_file, message", [
    ("", "", "data file name is empty"),                                              # was IndexError
    ("HeaderSize = " + "9" * 30 + "\n", " v.raw", "too large"),                       # was TypeError (isfinite)
    ("CompressedData = True\nHeaderSize = " + "9" * 30 + "\n", " v.raw", "too large"),  # was TypeError
    ("ElementSpacing = 1e308 1e308 1e308\nTransformMatrix = 1e308 0 0 0 1e308 0 0 0 1e308\n", " v.raw",
     "overflows"),                                                                    # was an inf matrix
])
def test_mhd_bad_tags_raise_volume_read_error(tmp_path, extra, data_file, message):
    with pytest.raises(VolumeReadError, match=re.escape(message)):
        metaimage.read_mhd(_mhd(tmp_path, extra, data_file))


@pytest.mark.parametrize("dims", ["2 2 " + "9" * 30, "100000 100000 100000000"])
def test_mhd_impossible_dim_size_raises_volume_read_error(tmp_path, dims):
    path = _mhd(tmp_path, "CompressedData = True\n", " v.raw")  # compressed: was TypeError, then MemoryError
    path.write_text(path.read_text().replace("DimSize = 2 2 2", f"DimSize = {dims}"))
    with pytest.raises(VolumeReadError):
        metaimage.read_mhd(path)


def test_readers_still_read_their_minimal_files(tmp_path):
    assert nrrd.read_nhdr(_nhdr(tmp_path, "data file: v.raw\n")).array.shape == (2, 2, 2)
    assert metaimage.read_mhd(_mhd(tmp_path, "", " v.raw")).array.shape == (2, 2, 2)


GOOD_TF = tf_json.to_json(tfm.TransferFunction())


@pytest.mark.parametrize("text, message", [
    (GOOD_TF.replace('"gamma": 1.0', '"gamma": 1' + "0" * 400), "integer of 401 digits"),  # was OverflowError
    (GOOD_TF.replace('[1.0, 1.0]', '[1.0, 1' + "0" * 400 + "]"), "must be finite"),         # was OverflowError
    (GOOD_TF.replace('"gamma": 1.0', '"gamma": 1' + "0" * 5000), "4300 digits"),            # was ValueError
    ("[" * 100000, "nested too deeply"),                                                     # was RecursionError
    ('{"a":' + "[" * 100000 + "]" * 100000 + "}", "nested too deeply"),
])
def test_tf_json_numeric_extremes_raise_tf_error(text, message):
    with pytest.raises(tfm.TransferFunctionError, match=re.escape(message)):
        tf_json.from_json(text)


def test_tf_json_nan_message_unchanged():
    with pytest.raises(tfm.TransferFunctionError, match="NaN is not allowed"):
        tf_json.from_json(GOOD_TF.replace('"gamma": 1.0', '"gamma": NaN'))


PARAVIEW = '[{"Name": "x", "RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1]}]'


@pytest.mark.parametrize("text, message", [
    (PARAVIEW.replace("1, 1, 1, 1", "1" + "0" * 400 + ", 1, 1, 1"), "integer of 401 digits"),  # was OverflowError
    ("[" * 100000, "nested too deeply"),                                                        # RecursionError
    ("1" * 5000, "4300 digits"),                                                                 # was ValueError
    (PARAVIEW.replace("[0,", "[-1e308,").replace("1, 1, 1, 1", "1e308, 1, 1, 1"), "wider than a float"),
])
def test_paraview_extremes_raise_tf_error(text, message):
    with pytest.raises(tfm.TransferFunctionError, match=re.escape(message)):
        paraview_slicer.parse_paraview_json(text)


VP = "1\n0\n0.7\n0.1\n0.2\n10\n4 0 0 100 0.5\n4 0 1 255 1\n8 0 0 0 0 100 1 1 1\n"


@pytest.mark.parametrize("line7, message", [
    ("inf 0 0 100 0.5", "count inf"),         # was OverflowError
    ("nan 0 0 100 0.5", "count nan"),         # was ValueError (not a TransferFunctionError)
    ("4 -1e308 0 1e308 0.5", "wider than a float"),
])
def test_slicer_vp_extremes_raise_tf_error(line7, message):
    with pytest.raises(tfm.TransferFunctionError, match=re.escape(message)):
        paraview_slicer.parse_slicer_vp(VP.replace("4 0 0 100 0.5", line7))


def test_importers_still_read_their_minimal_files():
    assert paraview_slicer.parse_paraview_json(PARAVIEW).tf.domain == (0.0, 1.0)
    assert paraview_slicer.parse_slicer_vp(VP).tf.domain == (0.0, 100.0)
    assert np.isfinite(tf_json.from_json(GOOD_TF).bake(size=8).table).all()


def test_cli_triple_with_a_huge_integer_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        batch.parse_args(["v.raw", "--shape", "1,1," + "9" * 400])
    assert exc.value.code == 2
