"""Safe parsing (issue 9, item 5): no eval or pickle in the product, the data-file path policy, odd paths.

Policy (``addon/readers/_paths.py``): a header's data file is resolved relative to the header's folder; absolute
paths and paths that leave the folder are allowed (datasets share data files that way, and the file is only
ever read as voxels) and are *named* in the error when the file is missing.
"""

import gzip
import io
import os
import tokenize
from pathlib import Path

import numpy as np
import pytest
from reader_samples import MET_TYPES, asymmetric, write_mhd, write_nhdr, write_vdb

from volray.addon.io import formats, metaimage, nrrd
from volray.addon.io.data_paths import check_data_file, resolve_data_file
from volray.addon.io.errors import VolumeReadError

ROOT = Path(__file__).resolve().parents[2]
PRODUCT = [ROOT / "__init__.py", ROOT / "tools" / "render_cli.py",
           *sorted((ROOT / "addon").rglob("*.py")), *sorted((ROOT / "operators").rglob("*.py")),
           *sorted((ROOT / "gpu_shaders").rglob("*.py"))]
#: Names that run or unpickle data: never in the product (ast.literal_eval is a different name and fine).
FORBIDDEN_CALLS = {"eval", "exec", "compile", "__import__"}
FORBIDDEN_MODULES = {"pickle", "cPickle", "_pickle", "dill", "cloudpickle", "marshal", "shelve", "joblib"}


def _code_tokens(path: Path):
    """(kind, text, line) of a file's code tokens: comments and strings (docstrings) are not code."""
    source = path.read_text(encoding="utf-8")
    return [(t.type, t.string, t.start[0]) for t in tokenize.generate_tokens(io.StringIO(source).readline)
            if t.type in (tokenize.NAME, tokenize.OP)]


def forbidden_uses(path: Path, root: Path = ROOT) -> list[str]:
    tokens = _code_tokens(path)
    found = []
    for i, (kind, text, line) in enumerate(tokens):
        following = tokens[i + 1][1] if i + 1 < len(tokens) else ""
        previous = tokens[i - 1][1] if i else ""
        if kind == tokenize.NAME and text in FORBIDDEN_CALLS and following == "(" and previous != ".":
            found.append(f"{path.relative_to(root)}:{line}: {text}(")
        if kind == tokenize.NAME and text in FORBIDDEN_MODULES and previous in ("import", "from", ","):
            found.append(f"{path.relative_to(root)}:{line}: import {text}")
        if kind == tokenize.NAME and text == "allow_pickle" and following == "=":
            found.append(f"{path.relative_to(root)}:{line}: allow_pickle=")
    return found


def test_product_sources_have_no_eval_exec_or_pickle():
    assert len(PRODUCT) > 30 and all(p.is_file() for p in PRODUCT)
    problems = [use for path in PRODUCT for use in forbidden_uses(path)]
    assert problems == []


def test_the_scan_finds_what_it_forbids(tmp_path):
    sample = tmp_path / "bad.py"
    sample.write_text("import os, pickle\nx = eval('1')\n# eval(comment) is fine\ns = 'exec(in a string)'\n"
                      "import numpy as np\nnp.load('f', allow_pickle=True)\nfrom marshal import loads\n"
                      "import ast\nast.literal_eval('1')\nobj.eval()\n")
    assert forbidden_uses(sample, tmp_path) == ["bad.py:1: import pickle", "bad.py:2: eval(",
                                                "bad.py:6: allow_pickle=", "bad.py:7: import marshal"]


# -- the data-file policy -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("name, expected, note", [
    ("v.raw", "/d/ct/v.raw", ""),
    ("sub/v.raw", "/d/ct/sub/v.raw", ""),
    ("sub/../v.raw", "/d/ct/v.raw", ""),
    ("  v.raw  ", "/d/ct/v.raw", ""),
    ("../shared/v.raw", "/d/shared/v.raw", "outside the header's folder /d/ct"),
    ("sub/../../v.raw", "/d/v.raw", "outside the header's folder /d/ct"),
    ("/abs/v.raw", "/abs/v.raw", "an absolute path"),
])
def test_resolve_data_file(name, expected, note):
    path, got_note = resolve_data_file("/d/ct/h.nhdr", name)
    assert (str(path), got_note) == (expected, note)


def test_home_relative_data_file_is_absolute():
    path, note = resolve_data_file("/d/ct/h.nhdr", "~/v.raw")
    assert path == Path(os.path.expanduser("~")) / "v.raw" and note == "an absolute path"


def test_empty_data_file_name_is_refused():
    with pytest.raises(VolumeReadError, match="data file name is empty"):
        resolve_data_file("/d/ct/h.nhdr", "  ")


def test_missing_data_file_error_names_where_it_points(tmp_path):
    with pytest.raises(VolumeReadError, match=r"\(an absolute path\) does not exist"):
        check_data_file(tmp_path / "h.nhdr", Path("/nonexistent/v.raw"), "an absolute path")
    with pytest.raises(VolumeReadError, match="is a folder"):
        check_data_file(tmp_path / "h.nhdr", tmp_path, "")


def _header_pair(folder: Path, fmt: str, data_ref: str, data_path: Path) -> Path:
    """A header in ``folder`` whose data file line is ``data_ref`` and the voxels (2x3x5 u8) at ``data_path``."""
    array = asymmetric(np.uint8)
    data_path.parent.mkdir(parents=True, exist_ok=True)
    data_path.write_bytes(array.tobytes())
    folder.mkdir(parents=True, exist_ok=True)
    if fmt == "nrrd":
        text = f"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 5 3 2\nencoding: raw\ndata file: {data_ref}\n"
        path = folder / "h.nhdr"
    else:
        text = f"NDims = 3\nDimSize = 5 3 2\nElementType = {MET_TYPES['u1']}\nElementDataFile = {data_ref}\n"
        path = folder / "h.mhd"
    path.write_text(text, encoding="utf-8")
    return path


def _read(fmt, path):
    return nrrd.read_nhdr(path) if fmt == "nrrd" else metaimage.read_mhd(path)


@pytest.mark.parametrize("fmt", ["nrrd", "metaimage"])
def test_data_file_outside_the_folder_is_read(tmp_path, fmt):
    header = _header_pair(tmp_path / "ct", fmt, "../shared/v.raw", tmp_path / "shared" / "v.raw")
    volume = _read(fmt, header)
    np.testing.assert_array_equal(volume.array, asymmetric(np.uint8))
    assert Path(volume.metadata["data_file"]) == tmp_path / "shared" / "v.raw"


@pytest.mark.parametrize("fmt", ["nrrd", "metaimage"])
def test_absolute_data_file_is_read(tmp_path, fmt):
    data = tmp_path / "elsewhere" / "v.raw"
    volume = _read(fmt, _header_pair(tmp_path / "ct", fmt, str(data), data))
    np.testing.assert_array_equal(volume.array, asymmetric(np.uint8))


@pytest.mark.parametrize("fmt", ["nrrd", "metaimage"])
@pytest.mark.parametrize("ref, note", [("../shared/gone.raw", "outside the header's folder"),
                                       ("/nonexistent/gone.raw", "an absolute path")])
def test_missing_escaping_data_file_is_reported_as_such(tmp_path, fmt, ref, note):
    header = _header_pair(tmp_path / "ct", fmt, ref, tmp_path / "unused.raw")
    with pytest.raises(VolumeReadError, match=f"gone.raw \\({note}.*\\) does not exist") as err:
        _read(fmt, header)
    assert str(header) in str(err.value)


@pytest.mark.parametrize("fmt", ["nrrd", "metaimage"])
def test_data_file_that_is_a_folder_is_refused(tmp_path, fmt):
    header = _header_pair(tmp_path / "ct", fmt, "..", tmp_path / "unused.raw")
    with pytest.raises(VolumeReadError, match="is a folder"):
        _read(fmt, header)


# -- odd paths: spaces and non-ASCII, for every reader ------------------------------------------------------------

ODD_FOLDER = "données"
ODD_STEM = "crâne 1"


def _odd_files(tmp_path: Path) -> dict:
    folder = tmp_path / ODD_FOLDER
    folder.mkdir()
    array = asymmetric(np.int16)
    files = {}
    files["raw (name)"] = folder / f"{ODD_STEM}_5x3x2_int16.raw"
    files["raw (name)"].write_bytes(array.astype("<i2").tobytes())
    files["raw.gz (name)"] = folder / f"{ODD_STEM} é_5x3x2_int16.raw.gz"
    files["raw.gz (name)"].write_bytes(gzip.compress(array.astype("<i2").tobytes()))
    files["nhdr"] = write_nhdr(folder, array, name=ODD_STEM)  # data file 'crâne 1.raw', header written as UTF-8
    files["nhdr gzip"] = write_nhdr(folder, array, encoding="gzip", name=ODD_STEM + " gz")
    files["mhd"] = write_mhd(folder, array, name=ODD_STEM)
    files["mhd zlib"] = write_mhd(folder, array, compressed=True, name=ODD_STEM + " z")
    attached = folder / f"{ODD_STEM}.nrrd"
    attached.write_bytes(b"NRRD0004\ntype: short\ndimension: 3\nsizes: 5 3 2\nendian: little\nencoding: raw\n\n"
                         + array.astype("<i2").tobytes())
    files["nrrd attached"] = attached
    mha = folder / f"{ODD_STEM}.mha"
    mha.write_bytes(b"NDims = 3\nDimSize = 5 3 2\nElementType = MET_SHORT\nElementDataFile = LOCAL\n"
                    + array.astype("<i2").tobytes())
    files["mha"] = mha
    return files


@pytest.mark.parametrize("kind", ["raw (name)", "raw.gz (name)", "nhdr", "nhdr gzip", "mhd", "mhd zlib",
                                  "nrrd attached", "mha"])
@pytest.mark.parametrize("as_text", [True, False])
def test_odd_paths_work_for_every_reader(tmp_path, kind, as_text):
    path = _odd_files(tmp_path)[kind]
    assert ODD_FOLDER in str(path) and " " in path.name and not path.name.isascii()
    volume = formats.read_volume(str(path) if as_text else path)
    np.testing.assert_array_equal(volume.array, asymmetric(np.int16))
    assert volume.source == str(path)


def test_odd_path_vdb(tmp_path):
    folder = tmp_path / ODD_FOLDER
    folder.mkdir()
    path = write_vdb(folder, asymmetric(np.float32), name=f"{ODD_STEM}.vdb")  # skips without OpenVDB
    volume = formats.read_volume(path)
    assert volume.array.shape == asymmetric().shape
    np.testing.assert_array_equal(volume.array, asymmetric(np.float32))


@pytest.mark.parametrize("fmt", ["nrrd", "metaimage"])
def test_non_ascii_data_file_name_in_a_utf8_header(tmp_path, fmt):
    # Was: the header was decoded as latin-1, so 'crâne 1.raw' became 'crÃ¢ne 1.raw' and "does not exist".
    header = _header_pair(tmp_path / ODD_FOLDER, fmt, "sous dossier/crâne 1.raw",
                          tmp_path / ODD_FOLDER / "sous dossier" / "crâne 1.raw")
    np.testing.assert_array_equal(_read(fmt, header).array, asymmetric(np.uint8))


@pytest.mark.parametrize("fmt", ["nrrd", "metaimage"])
def test_latin1_byte_in_a_comment_does_not_stop_the_parse(tmp_path, fmt):
    header = _header_pair(tmp_path / "ct", fmt, "v.raw", tmp_path / "ct" / "v.raw")
    lines = header.read_bytes().split(b"\n")
    lines.insert(1, b"# scanner: G\xe9n\xe9ral \xff")
    header.write_bytes(b"\n".join(lines))
    np.testing.assert_array_equal(_read(fmt, header).array, asymmetric(np.uint8))
