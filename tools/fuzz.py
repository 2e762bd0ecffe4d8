"""Fuzz VolRay's parsers with hypothesis for a time budget per target and report the inputs tried.

    .venv/bin/python -m tools.fuzz                    # every target, 120 s each
    .venv/bin/python -m tools.fuzz --seconds 20 nrrd  # one target

Targets: the raw-name parser, the ``.nhdr`` and ``.mhd`` readers (fuzzed header text and a small data file
written to a temporary folder), TF JSON, ParaView colour-map JSON, Slicer ``.vp`` and the batch CLI's argument
parser. Each target calls the parser and accepts only VolRay's own errors (``VolumeReadError``,
``TransferFunctionError``, the CLI's usage error ``SystemExit(2)``); anything else is a bug, printed with the
smallest failing input hypothesis finds. Successful parses are checked too (shapes, finiteness, round trips).

``tests/core/test_fuzz_parsers.py`` runs the same targets with a small, fixed number of examples.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from volray.addon.batch import args as batch
from volray.addon.core import transfer_function as tfm
from volray.addon.io import metaimage, nrrd, paraview_slicer, raw, tf_json
from volray.addon.io.errors import VolumeReadError

# -- value strategies ------------------------------------------------------------------------------------------

#: Numbers as they appear in text: small, huge, negative, decimals, exponents, specials, long digit runs.
NUMBER_TEXT = st.one_of(
    st.integers(-5, 300).map(str),
    st.integers().map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["0", "-1", "1e308", "1e-308", "1e400", "nan", "inf", "-inf", "0x10", "1_000", "+3", ".5",
                     "5.", "9" * 40, "1" * 5000, "", " ", "١٢", "½"]),
)
_ODD_NAMES = ["v.raw", "données/crâne 1.raw", "with space.raw", "../v.raw", "/nonexistent/v.raw", "", " ",
              "v.raw\x00x", "LIST", "list v.raw", "v%03d.raw", "sub", "~/v.raw", "CON", "v.raw ", "\u202ev.raw"]


def _line_text(keys, separator):
    """Header lines ``key<separator>value`` for known keys with fuzzed values, or junk lines."""
    value = st.one_of(st.lists(NUMBER_TEXT, max_size=5).map(" ".join), NUMBER_TEXT,
                      st.text(max_size=30), st.sampled_from(_ODD_NAMES))
    known = st.tuples(st.sampled_from(keys), value).map(lambda kv: f"{kv[0]}{separator}{kv[1]}")
    return st.lists(st.one_of(known, known, known, st.text(max_size=40)), max_size=14)


# -- raw file names --------------------------------------------------------------------------------------------

_RAW_TOKENS = st.one_of(
    st.lists(st.one_of(st.integers(0, 600).map(str), NUMBER_TEXT), min_size=1, max_size=4).map("x".join),
    st.sampled_from(sorted(raw._DTYPE_ALIASES) + sorted(raw._BYTE_ORDERS) + sorted(raw._SUFFIXES)),
    st.text(max_size=8),
)
RAW_NAMES = st.one_of(
    st.text(),
    st.tuples(st.lists(_RAW_TOKENS, max_size=6), st.sampled_from(["_", "-", ".", " ", "x", ""]),
              st.sampled_from(["", ".raw", ".raw.gz", ".gz", ".dat", ".RAW"])).map(lambda t: t[1].join(t[0]) + t[2]),
)


def check_raw_name(name: str) -> None:
    hints = raw.parse_raw_filename(name)  # documented never to raise
    if hints.shape is not None:
        assert len(hints.shape) == 3 and all(isinstance(n, int) and n >= 1 for n in hints.shape), hints
    if hints.spacing is not None:
        assert len(hints.spacing) == 3 and all(0 < s < math.inf for s in hints.spacing), hints
    assert hints.dtype is None or hints.dtype in raw.CANONICAL_DTYPES, hints
    assert hints.byte_order in (None, "little", "big"), hints
    try:
        options = hints.options()
    except VolumeReadError as exc:
        assert hints.shape is None or hints.ambiguity, (hints, exc)  # no size, or two type words: refused
        return False
    assert options.shape == hints.shape, (options, hints)
    return True


# -- header mutations shared by NRRD and MetaImage ----------------------------------------------------------------

_ODD_VALUES = st.one_of(st.lists(NUMBER_TEXT, max_size=10).map(" ".join), st.text(max_size=30),
                        st.sampled_from(_ODD_NAMES))


@st.composite
def _mutated_lines(draw, lines, keys, separator, values):
    """A valid header's lines with 0-3 mutations: a value replaced, a line added, removed, duplicated or junk."""
    lines = list(lines)
    for _ in range(draw(st.sampled_from([0, 0, 1, 1, 2, 3]))):
        action = draw(st.sampled_from(["replace", "replace", "add", "remove", "duplicate", "junk", "shuffle"]))
        if action in ("replace", "add"):
            key = draw(st.sampled_from(keys))
            line = f"{key}{separator}{draw(values.get(key, _ODD_VALUES))}"
            if action == "replace":
                lines = [x for x in lines if x.split(separator.strip() or " ")[0].strip().lower() != key.lower()]
            lines.insert(draw(st.integers(0, len(lines))), line)
        elif action == "remove" and lines:
            del lines[draw(st.integers(0, len(lines) - 1))]
        elif action == "duplicate" and lines:
            lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(lines)))
        elif action == "junk":
            lines.insert(draw(st.integers(0, len(lines))), draw(st.text(max_size=40)))
        elif action == "shuffle":
            lines = draw(st.permutations(lines))
    return lines


_TYPES = {"uchar": ("u1", "MET_UCHAR"), "signed char": ("i1", "MET_CHAR"), "ushort": ("u2", "MET_USHORT"),
          "short": ("i2", "MET_SHORT"), "uint": ("u4", "MET_UINT"), "int": ("i4", "MET_INT"),
          "float": ("f4", "MET_FLOAT"), "double": ("f8", "MET_DOUBLE")}


@st.composite
def _volume_layout(draw):
    """A small valid layout: type, sizes (x, y, z), byte order, compression, the voxel bytes (compressed)."""
    import bz2
    import gzip
    import zlib

    type_name = draw(st.sampled_from(sorted(_TYPES)))
    code = _TYPES[type_name][0]
    sizes = draw(st.tuples(st.integers(1, 4), st.integers(1, 4), st.integers(1, 4)))
    big = draw(st.booleans())
    count = sizes[0] * sizes[1] * sizes[2]
    values = np.asarray(draw(st.lists(st.integers(0, 100), min_size=count, max_size=count)))
    body = values.astype(np.dtype(code).newbyteorder(">" if big else "<")).tobytes()
    compression = draw(st.sampled_from([None, None, "gzip", "bz2", "zlib"]))
    data = {None: lambda b: b, "gzip": gzip.compress, "bz2": bz2.compress, "zlib": zlib.compress}[compression](body)
    if draw(st.integers(0, 5)) == 0:  # a damaged data file: cut or padded
        data = data[: draw(st.integers(0, len(data)))] + draw(st.binary(max_size=3))
    return type_name, sizes, big, compression, data, values


# -- NRRD ------------------------------------------------------------------------------------------------------

_NRRD_KEYS = ["type", "dimension", "sizes", "endian", "encoding", "data file", "datafile", "line skip", "byte skip",
              "spacings", "space", "space dimension", "space directions", "space origin", "kinds", "content",
              "Sizes", "TYPE", "modality:", "lineskip"]
_NRRD_VALUES = {"type": st.sampled_from(["uchar", "short", "ushort", "float", "double", "int", "uint64", "block",
                                         "signed char", "unsigned short int", "float32"]),
                "encoding": st.sampled_from(["raw", "gzip", "gz", "bzip2", "ascii", "text", "hex", "zip"]),
                "endian": st.sampled_from(["little", "big", "middle", ""]),
                "space directions": st.lists(st.one_of(
                    st.lists(NUMBER_TEXT, min_size=0, max_size=4).map(lambda v: "(" + ",".join(v) + ")"),
                    st.just("none")), max_size=5).map(" ".join),
                "space origin": st.lists(NUMBER_TEXT, max_size=4).map(lambda v: "(" + ",".join(v) + ")"),
                "data file": st.sampled_from(_ODD_NAMES)}


@st.composite
def nrrd_files(draw):
    """(header bytes, data bytes, header name, data name): a valid detached header and data, then mutated."""
    type_name, sizes, big, compression, data, values = draw(_volume_layout())
    encoding = {None: "raw", "gzip": "gzip", "bz2": "bzip2", "zlib": "gzip"}[compression]
    if compression is None and draw(st.integers(0, 4)) == 0:
        encoding, data = "ascii", " ".join(map(str, values.tolist())).encode()
    data_name = draw(st.sampled_from(["v.raw", "données/crâne 1.raw", "with space.raw"]))
    lines = [f"type: {type_name}", "dimension: 3", "sizes: {} {} {}".format(*sizes),
             f"endian: {'big' if big else 'little'}", f"encoding: {encoding}", f"data file: {data_name}"]
    if draw(st.booleans()):
        lines.insert(3, "space directions: (0.5,0,0) (0,0.5,0) (0,0,2)" if draw(st.booleans())
                     else "spacings: 1 1 2.5")
    lines = draw(_mutated_lines(lines, _NRRD_KEYS, ": ", _NRRD_VALUES))
    magic = draw(st.sampled_from(["NRRD0004"] * 6 + ["NRRD0001", "NRRD", "nrrd0004", "NRRD00004", ""]))
    header = magic + "\n" + "\n".join(lines) + draw(st.sampled_from(["\n", "", "\r\n", "\n# end\n"]))
    header_name = draw(st.sampled_from(["h.nhdr", "crâne 1.nhdr"]))
    return header.encode("utf-8", "surrogatepass"), data, header_name, data_name


def _write(folder: Path, files) -> Path:
    header, data, header_name, data_name = files
    for old in sorted(folder.rglob("*"), key=lambda p: len(p.parts), reverse=True):
        old.unlink() if old.is_file() else old.rmdir()
    data_path = folder / data_name
    data_path.parent.mkdir(parents=True, exist_ok=True)
    data_path.write_bytes(data)
    if data_name != "v.raw":
        (folder / "v.raw").write_bytes(data)
    header_path = folder / header_name
    header_path.write_bytes(header)
    return header_path


def _check_volume(volume) -> None:
    assert volume.array.ndim == 3 and min(volume.array.shape) >= 1
    assert volume.array.dtype.isnative
    assert np.all(np.isfinite(volume.index_to_object)), volume.index_to_object
    assert np.linalg.matrix_rank(volume.index_to_object[:3, :3]) == 3


def check_nrrd(files, folder: Path) -> bool:
    path = _write(folder, files)
    try:
        header = nrrd.parse_nrrd_header(path)
        volume = nrrd.read_nhdr(path)
    except VolumeReadError:
        return False
    assert "sizes" in header.fields
    _check_volume(volume)
    return True


# -- MetaImage -------------------------------------------------------------------------------------------------

_MHD_KEYS = ["ObjectType", "NDims", "DimSize", "ElementType", "ElementSpacing", "ElementSize", "Offset", "Origin",
             "Position", "TransformMatrix", "Orientation", "ElementByteOrderMSB", "BinaryDataByteOrderMSB",
             "BinaryData", "CompressedData", "CompressedDataSize", "HeaderSize", "ElementNumberOfChannels",
             "AnatomicalOrientation", "ndims", "elementtype"]
_MHD_VALUES = {"ElementType": st.sampled_from(["MET_UCHAR", "MET_SHORT", "MET_FLOAT", "MET_DOUBLE", "MET_LONG",
                                               "met_ushort", "MET_UINT"]),
               "ObjectType": st.sampled_from(["Image", "Mesh", "image"]),
               "ElementByteOrderMSB": st.sampled_from(["True", "False", "1", "maybe"]),
               "CompressedData": st.sampled_from(["True", "False", "yes"]),
               "BinaryData": st.sampled_from(["True", "False"]),
               "ElementDataFile": st.sampled_from(_ODD_NAMES + ["LOCAL", "local"])}


@st.composite
def mhd_files(draw):
    type_name, sizes, big, compression, data, _values = draw(_volume_layout())
    local = draw(st.integers(0, 3)) == 0
    data_name = draw(st.sampled_from(["v.raw", "données/crâne 1.raw", "with space.raw"]))
    lines = ["ObjectType = Image", "NDims = 3", "DimSize = {} {} {}".format(*sizes),
             f"ElementType = {_TYPES[type_name][1]}", f"ElementByteOrderMSB = {big}"]
    if compression is not None:  # MetaImage has no bzip2: such a file is corrupt data
        lines.append("CompressedData = True")
    if draw(st.booleans()):
        lines.append("ElementSpacing = 0.5 0.5 2")
    if draw(st.booleans()):
        lines.append("TransformMatrix = 0 1 0 -1 0 0 0 0 1")
    lines = draw(_mutated_lines(lines, _MHD_KEYS, " = ", _MHD_VALUES))
    if draw(st.integers(0, 7)):
        lines.append(f"ElementDataFile = {'LOCAL' if local else data_name}")
    body = ("\n".join(lines) + "\n").encode("utf-8", "surrogatepass")
    if local:
        body += data
    return body, data, draw(st.sampled_from(["h.mhd", "crâne 1.mhd"])), data_name


def check_mhd(files, folder: Path) -> bool:
    path = _write(folder, files)
    try:
        metaimage.parse_mhd_header(path)
        volume = metaimage.read_mhd(path)
    except VolumeReadError:
        return False
    _check_volume(volume)
    return True


# -- TF JSON ---------------------------------------------------------------------------------------------------

JSON_VALUES = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.integers(-2, 2).map(lambda k: k * 10**400),
              st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=10)),
    lambda inner: st.one_of(st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=8), inner, max_size=4)),
    max_leaves=20,
)
_POINT = st.lists(st.one_of(st.floats(0, 1), st.floats(-2, 2), st.integers(0, 1), JSON_VALUES), min_size=1,
                  max_size=5)
_TF_FIELDS = {
    "format": st.one_of(st.just(tfm.FORMAT_NAME), JSON_VALUES),
    "version": st.one_of(st.integers(0, 3), JSON_VALUES),
    "domain": st.one_of(st.lists(st.floats(-1e308, 1e308), min_size=2, max_size=2), JSON_VALUES),
    "gamma": st.one_of(st.floats(-1, 10), JSON_VALUES),
    "invert": st.one_of(st.booleans(), JSON_VALUES),
    "colormap": st.one_of(st.sampled_from(["grayscale", "viridis", "nope"]), JSON_VALUES),
    "color_points": st.one_of(st.lists(_POINT, max_size=5), JSON_VALUES),
    "opacity_points": st.one_of(st.lists(_POINT, max_size=5), JSON_VALUES),
    "ref_length": st.one_of(st.floats(-1, 10), JSON_VALUES),
    "ref_unit": st.one_of(st.sampled_from(["voxel", "world", "mm"]), JSON_VALUES),
    "gradient_opacity_points": st.one_of(st.lists(_POINT, max_size=4), JSON_VALUES),
    "extra": JSON_VALUES,
}


@st.composite
def tf_json_texts(draw):
    kind = draw(st.integers(0, 9))
    if kind == 0:
        return draw(st.text())
    if kind == 1:
        depth = draw(st.integers(1, 100000))
        return "[" * depth + "]" * draw(st.sampled_from([0, depth]))
    doc = json.loads(tf_json.to_json(tfm.preset(draw(st.sampled_from(sorted(tfm.PRESETS))))))
    for key in draw(st.lists(st.sampled_from(sorted(_TF_FIELDS)), max_size=4, unique=True)):
        if draw(st.integers(0, 4)) == 0:
            doc.pop(key, None)
        else:
            doc[key] = draw(_TF_FIELDS[key])
    text = json.dumps(doc, allow_nan=True)
    if draw(st.integers(0, 5)) == 0:  # a byte-level cut or splice
        cut = draw(st.integers(0, len(text)))
        text = text[:cut] + draw(st.text(max_size=5)) + text[cut + draw(st.integers(0, 3)):]
    return text


def check_tf_json(text: str) -> None:
    try:
        tf = tf_json.from_json(text)
    except tfm.TransferFunctionError:
        return False
    assert tf_json.from_json(tf_json.to_json(tf)) == tf
    try:
        lut = tf.bake(size=16)
    except tfm.TransferFunctionError:  # e.g. a ref_length so small the extinction overflows float32: said so
        return True
    assert np.all(np.isfinite(lut.table))
    return True


# -- ParaView and Slicer ----------------------------------------------------------------------------------------

_PV_ODD = st.one_of(st.floats(allow_nan=False), st.sampled_from([1e308, -1e308, 10**400, True, None, "1", -0.0, 2.0]),
                    st.integers(-5, 5))


@st.composite
def _points_row(draw, count, width):
    """``count`` points of ``width`` numbers: x sorted (data units), the rest in [0, 1]."""
    xs = sorted(draw(st.lists(st.one_of(st.floats(-1e4, 1e4), st.integers(-100, 100)), min_size=count,
                              max_size=count)))
    if count > 1 and draw(st.integers(0, 3)) == 0:
        xs[1] = xs[0]  # a jump
    values = []
    for x in xs:
        values.append(x)
        values.extend(draw(st.lists(st.floats(0, 1), min_size=width - 1, max_size=width - 1)))
    return values


@st.composite
def _mutated_numbers(draw, values):
    values = list(values)
    for _ in range(draw(st.sampled_from([0, 0, 0, 1, 2]))):
        action = draw(st.sampled_from(["set", "insert", "delete"]))
        if action == "set" and values:
            values[draw(st.integers(0, len(values) - 1))] = draw(_PV_ODD)
        elif action == "insert":
            values.insert(draw(st.integers(0, len(values))), draw(_PV_ODD))
        elif values:
            del values[draw(st.integers(0, len(values) - 1))]
    return values


@st.composite
def paraview_texts(draw):
    if draw(st.integers(0, 14)) == 0:
        return draw(st.one_of(st.text(), st.just("[" * 50000), st.just("9" * 5000)))
    entries = []
    for _ in range(draw(st.sampled_from([1, 1, 1, 2, 0]))):
        entry = {"Name": draw(st.one_of(st.text(max_size=6), JSON_VALUES)) if draw(st.integers(0, 5)) == 0
                 else "map"}
        spaces = st.sampled_from(paraview_slicer.PARAVIEW_COLOR_SPACES)
        entry["ColorSpace"] = draw(st.one_of(spaces, JSON_VALUES) if draw(st.integers(0, 5)) == 0 else spaces)
        if draw(st.integers(0, 9)):
            entry["RGBPoints"] = draw(_mutated_numbers(draw(_points_row(draw(st.integers(1, 5)), 4))))
        if draw(st.booleans()):
            entry["Points"] = draw(_mutated_numbers(draw(_points_row(draw(st.integers(1, 5)), 4))))
        for key in draw(st.lists(st.sampled_from(["NanColor", "Annotations", "IndexedColors", "Creator"]),
                                 max_size=2)):
            entry[key] = draw(JSON_VALUES)
        entries.append(entry)
    doc = entries[0] if len(entries) == 1 and draw(st.booleans()) else entries
    return json.dumps(doc, allow_nan=True)


def _bake_or_refuse(tf) -> np.ndarray:
    """A small LUT, or an empty table when baking refuses the TF with VolRay's own error."""
    try:
        return tf.bake(size=16).table
    except tfm.TransferFunctionError:
        return np.zeros(0)


def check_paraview(text: str) -> bool:
    try:
        imported = paraview_slicer.parse_paraview_json(text)
    except tfm.TransferFunctionError:
        return False
    lo, hi = imported.tf.domain
    assert math.isfinite(lo) and math.isfinite(hi) and lo <= hi
    assert np.all(np.isfinite(_bake_or_refuse(imported.tf)))
    return True


@st.composite
def vp_texts(draw):
    if draw(st.integers(0, 14)) == 0:
        return draw(st.text())
    lines = [draw(st.sampled_from(["0", "1"])), draw(st.sampled_from(["0", "1"])), "0.7", "0.1", "0.2", "10"]
    for line, width in ((7, 2), (8, 2), (9, 4)):
        values = draw(_points_row(draw(st.integers(1, 5)), width))
        if line == 8:  # gradient magnitudes are >= 0
            values[::2] = sorted(abs(v) for v in values[::2])
        if draw(st.integers(0, 2)) == 0:
            values = draw(_mutated_numbers(values))
        stated = str(len(values)) if draw(st.integers(0, 6)) else draw(NUMBER_TEXT)
        lines.append(" ".join([stated, *(v if isinstance(v, str) else repr(v) for v in values)]))
    for _ in range(draw(st.sampled_from([0, 0, 0, 1]))):
        index = draw(st.integers(0, len(lines) - 1))
        lines[index] = draw(st.one_of(NUMBER_TEXT, st.text(max_size=10)))
    return "\n".join(lines) + draw(st.sampled_from(["\n", "", "\r\n", "\n\n"]))


def check_vp(text: str) -> bool:
    try:
        imported = paraview_slicer.parse_slicer_vp(text)
    except tfm.TransferFunctionError:
        return False
    assert np.all(np.isfinite(_bake_or_refuse(imported.tf)))
    if imported.tf.gradient_opacity_points is not None:
        assert np.all(np.isfinite(imported.tf.gradient_factor([0.0, 1.0, 1e3])))
    return True


# -- the CLI ---------------------------------------------------------------------------------------------------

_CLI_OPTIONS = ["--grid", "--shape", "--dtype", "--spacing", "--header-bytes", "--byte-order", "--tf", "--window",
                "--mode", "--isovalue", "--step", "--no-jitter", "--seed", "--size", "--camera", "--camera-from",
                "--frames", "--out", "--png", "--half", "--engine", "--resume", "--shard", "--keep-going",
                "--scheduler", "--sh", "--fr", "-h", "--", "-"]
_CLI_VALUES = st.one_of(NUMBER_TEXT, st.text(max_size=12),
                        st.sampled_from(["512x512", "0x0", "1-36", "9-3", "-5--1", "0/4", "4/4", "1/0", "0:1",
                                         "1:0", "nan:1", "1,1,1", "0,1,1", "1x1x1", "1,1," + "9" * 400, "orbit:36",
                                         "orbit:0", "iso", "top", "tcp://h:1", "x.exr", "out/f_####.exr", "v.raw",
                                         "v.nhdr", "v.vdb", "u16", "little", "mip", "reference", "ct_bone"]))


@st.composite
def cli_argvs(draw):
    argv = [draw(st.sampled_from(["v.raw", "v.nhdr", "données/crâne 1.nhdr", "s_####.vdb", "-x", ""]))]
    for _ in range(draw(st.integers(0, 8))):
        argv.append(draw(st.sampled_from(_CLI_OPTIONS)))
        if draw(st.integers(0, 4)):
            argv.append(draw(_CLI_VALUES))
    return draw(st.permutations(argv)) if draw(st.integers(0, 4)) == 0 else argv


def check_cli(argv) -> None:
    sink = io.StringIO()
    try:
        with contextlib.redirect_stderr(sink), contextlib.redirect_stdout(sink):
            args = batch.parse_args(list(argv))
    except SystemExit as exc:
        assert exc.code in (0, 2), (exc.code, sink.getvalue()[-500:])
        return False
    assert args.out.lower().endswith(".exr")
    assert args.size is None or (len(args.size) == 2 and min(args.size) >= 1)
    assert math.isfinite(args.step) and args.step > 0
    assert args.shape is None or all(isinstance(n, int) and n > 0 for n in args.shape)
    return True


# -- running ---------------------------------------------------------------------------------------------------

#: name -> (strategy, check, needs a scratch folder)
TARGETS = {
    "raw_name": (RAW_NAMES, check_raw_name, False),
    "nrrd": (nrrd_files(), check_nrrd, True),
    "mhd": (mhd_files(), check_mhd, True),
    "tf_json": (tf_json_texts(), check_tf_json, False),
    "paraview": (paraview_texts(), check_paraview, False),
    "slicer_vp": (vp_texts(), check_vp, False),
    "cli": (cli_argvs(), check_cli, False),
}
HEALTH = list(HealthCheck)


def make_test(name: str, folder: Path | None, counter: list | None = None):
    """A hypothesis-driven callable for one target (undecorated by settings: the caller sizes it)."""
    strategy, check, needs_folder = TARGETS[name]

    @given(strategy)
    def run(value):
        parsed = check(value, folder) if needs_folder else check(value)
        if counter is not None:
            counter[0] += 1
            counter[1] += bool(parsed)

    return run


def fuzz(name: str, seconds: float, batch_size: int = 500) -> dict:
    """Run one target for about ``seconds``; return inputs tried and the first failure (text) if any."""
    counter = [0, 0]  # inputs tried, inputs that parsed
    start = time.perf_counter()
    failure = ""
    with tempfile.TemporaryDirectory() as tmp:
        while time.perf_counter() - start < seconds:
            configured = settings(max_examples=batch_size, deadline=None, database=None,
                                  suppress_health_check=HEALTH)(make_test(name, Path(tmp), counter))
            try:
                configured()
            except Exception as exc:  # noqa: BLE001  a bug: report it with hypothesis's shrunk example
                notes = " | ".join(getattr(exc, "__notes__", []))
                failure = f"{type(exc).__name__}: {exc} {notes}"
                break
    return {"target": name, "seconds": round(time.perf_counter() - start, 1), "inputs": counter[0],
            "parsed": counter[1], "failure": failure}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.fuzz", description=__doc__.split("\n\n")[0])
    parser.add_argument("targets", nargs="*", metavar="TARGET",
                        help=f"targets to run (default all): {', '.join(TARGETS)}")
    parser.add_argument("--seconds", type=float, default=120.0, help="time budget per target (default 120)")
    parser.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = parser.parse_args(argv)
    names = args.targets or list(TARGETS)
    unknown = [n for n in names if n not in TARGETS]
    if unknown:
        parser.error(f"unknown target(s) {', '.join(unknown)}; known: {', '.join(TARGETS)}")
    results = []
    print(f"{'target':<10} {'seconds':>8} {'inputs':>9} {'parsed':>8} {'per s':>7}  result", flush=True)
    for name in names:
        result = fuzz(name, args.seconds)
        results.append(result)
        rate = result["inputs"] / max(result["seconds"], 1e-9)
        print(f"{name:<10} {result['seconds']:>8.1f} {result['inputs']:>9d} {result['parsed']:>8d} {rate:>7.0f}  "
              f"{result['failure'] or 'no failure'}", flush=True)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 1 if any(r["failure"] for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
