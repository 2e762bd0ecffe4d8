"""VolRay's own EXR writer (addon/io/exr.py), checked against the independent OpenEXR package.

Every file is read back with OpenEXR (the reference implementation's Python binding): pixels bit for bit (FLOAT,
and HALF against numpy's round-to-nearest-even conversion), channel names and types, every string attribute, for
odd sizes (1x1, 17 wide x 33 high: blocks of 16 lines that do not divide the height) and both compressions.
"""

import struct
import zlib

import numpy as np
import OpenEXR
import pytest
from exr_files import read_exr

from volray.addon.io import exr

SIZES = [(1, 1), (33, 17), (16, 5), (40, 48)]  # (height, width)
COMPRESSIONS = {"zip": OpenEXR.ZIP_COMPRESSION, "none": OpenEXR.NO_COMPRESSION}


def _channels(height, width, seed=0):
    """A frame's kind of content: smooth colour and alpha, 1e10 depth outside, sample counts above 2048, NaN, inf."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:height, 0:width]
    alpha = np.clip(1.0 - np.hypot(x - width / 2, y - height / 2) / max(height, width, 2) * 2, 0, 1)
    channels = {
        "R": (alpha * 0.7 + rng.random((height, width)) * 1e-3).astype(np.float32),
        "G": (alpha ** 2).astype(np.float32),
        "B": rng.random((height, width)).astype(np.float16),
        "A": alpha.astype(np.float16),
        "Z": np.where(alpha > 0, 10.0 + rng.random((height, width)), 1e10).astype(np.float32),
        "samples": rng.integers(0, 100_000, (height, width)).astype(np.float32),
    }
    channels["R"].flat[0] = np.nan
    channels["G"].flat[-1] = np.inf
    channels["B"].flat[-1] = -np.inf
    return channels


def _same_bits(a, b) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("compression", sorted(COMPRESSIONS))
@pytest.mark.parametrize("size", SIZES)
def test_openexr_reads_every_pixel_channel_and_attribute(tmp_path, compression, size):
    channels = _channels(*size)
    attributes = {"volray.tf": '{"domain": [0, 1], "name": "crâne"}' * 40, "volray.mode": "mip", "volray.empty": "",
                  "volray.a_name_that_is_longer_than_31_bytes": "long names are flagged in the version field"}
    path = exr.write_exr(tmp_path / "f.exr", channels, compression=compression, attributes=attributes)
    read, header = read_exr(path)
    assert list(read) == sorted(channels) == ["A", "B", "G", "R", "Z", "samples"]  # EXR order: sorted by name
    for name, array in channels.items():
        assert _same_bits(read[name], array), name  # NaN, inf and 1e10 included
    assert header["compression"] == COMPRESSIONS[compression]
    assert header["type"] == OpenEXR.scanlineimage
    assert tuple(header["dataWindow"][1]) == (size[1] - 1, size[0] - 1)
    assert tuple(header["displayWindow"][1]) == (size[1] - 1, size[0] - 1)
    assert header["pixelAspectRatio"] == 1.0 and header["screenWindowWidth"] == 1.0
    assert {k: v for k, v in header.items() if k.startswith("volray.")} == attributes


def test_half_channels_are_numpys_round_to_nearest_even_conversion(tmp_path):
    """The caller converts float32 -> float16 (numpy: IEEE round to nearest even); the file keeps those bits."""
    values = np.array([[0.1, 1 / 3, 65504.0, 65520.0, 6e-8, 1e-4, -2.5, 1.0 + 2 ** -11]], np.float32)
    with np.errstate(over="ignore"):  # 65520 overflows to inf on purpose
        half = values.astype(np.float16)
    path = exr.write_exr(tmp_path / "h.exr", {"Y": half})
    read, _ = read_exr(path)
    assert read["Y"].dtype == np.float16 and _same_bits(read["Y"], half)
    assert read["Y"][0, 3] == np.inf and read["Y"][0, 7] == 1.0  # overflow, and a tie rounds to even


def test_pixels_equal_what_the_openexr_package_writes(tmp_path):
    channels = _channels(33, 17, seed=3)
    ours = exr.write_exr(tmp_path / "ours.exr", channels, attributes={"volray.mode": "iso"})
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage, "volray.mode": "iso"}
    with OpenEXR.File(header, channels) as f:
        f.write(str(tmp_path / "theirs.exr"))
    a, header_a = read_exr(ours)
    b, header_b = read_exr(tmp_path / "theirs.exr")
    assert a.keys() == b.keys() and all(_same_bits(a[n], b[n]) for n in a)
    shared = header_a.keys() & header_b.keys()
    assert {"channels", "compression", "dataWindow", "displayWindow", "lineOrder", "volray.mode"} <= shared
    assert {k: str(header_a[k]) for k in shared} == {k: str(header_b[k]) for k in shared}


@pytest.mark.parametrize("compression", sorted(COMPRESSIONS))
def test_same_input_same_bytes(tmp_path, compression):
    channels = _channels(40, 48)
    first = exr.encode_exr(channels, compression=compression, attributes={"b": "2", "a": "1"})
    again = exr.encode_exr(dict(reversed(list(channels.items()))), compression=compression,
                           attributes={"a": "1", "b": "2"})
    assert first == again  # channel and attribute order of the arguments does not matter


def test_zip_blocks_are_16_lines_and_compress(tmp_path):
    """The layout read by hand: the offset table, one chunk per 16 lines, each a zlib stream when it pays."""
    height, width = 33, 17
    smooth = {"Y": np.tile(np.linspace(0, 1, width, dtype=np.float32), (height, 1))}
    data = exr.encode_exr(smooth, compression="zip")
    # The last attribute (sorted by name) is screenWindowWidth: name, type, size, a float, then the header's NUL.
    header_end = data.index(b"screenWindowWidth\0float\0") + len(b"screenWindowWidth\0float\0") + 4 + 4 + 1
    offsets = struct.unpack("<3Q", data[header_end:header_end + 24])
    ys, sizes = [], []
    for offset in offsets:
        y, size = struct.unpack("<ii", data[offset:offset + 8])
        ys.append(y)
        sizes.append(size)
        lines = min(16, height - y)
        assert len(zlib.decompress(data[offset + 8:offset + 8 + size])) == lines * width * 4
    assert ys == [0, 16, 32] and offsets[-1] + 8 + sizes[-1] == len(data)
    assert len(data) < len(exr.encode_exr(smooth, compression="none"))


def test_bad_channels_and_attributes_say_what_to_do():
    good = np.zeros((2, 2), np.float32)
    with pytest.raises(TypeError, match=r"float64.*astype\(np.float32\)"):
        exr.encode_exr({"R": np.zeros((2, 2))})
    with pytest.raises(ValueError, match="one shape"):
        exr.encode_exr({"R": good, "G": np.zeros((2, 3), np.float32)})
    with pytest.raises(ValueError, match="2-D"):
        exr.encode_exr({"R": np.zeros((2, 2, 3), np.float32)})
    with pytest.raises(ValueError, match="at least one channel"):
        exr.encode_exr({})
    with pytest.raises(ValueError, match="compression must be one of none, zip"):
        exr.encode_exr({"R": good}, compression="piz")
    with pytest.raises(ValueError, match="written by the EXR writer itself"):
        exr.encode_exr({"R": good}, attributes={"compression": "zip"})
    with pytest.raises(TypeError, match="must be a string"):
        exr.encode_exr({"R": good}, attributes={"volray.frame": 3})
    with pytest.raises(ValueError, match="longer than 255 bytes"):
        exr.encode_exr({"R": good}, attributes={"x" * 256: ""})
