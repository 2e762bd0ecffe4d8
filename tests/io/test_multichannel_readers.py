"""Multi-component NRRD and MetaImage files read as channels (issue 16): interleaved (components fastest) and
planar (components slowest) NRRD, interleaved MetaImage; more than 4 components are refused before reading."""

import numpy as np
import pytest

from volray.addon.io import metaimage, nrrd
from volray.addon.io.errors import VolumeReadError

SHAPE = (2, 3, 5)  # z y x


def _channels(count):
    rng = np.random.default_rng(4)
    return [rng.integers(0, 1000, SHAPE).astype(np.uint16) for _ in range(count)]


def _write(tmp_path, name, header: str, data: bytes):
    (tmp_path / "d.raw").write_bytes(data)
    path = tmp_path / name
    path.write_text(header)
    return path


@pytest.mark.parametrize("layout", ["interleaved", "planar"])
def test_nrrd_components_become_channels(tmp_path, layout):
    parts = _channels(3)
    if layout == "interleaved":  # NRRD axis 0 (fastest) runs over the components
        data, sizes, kinds = np.stack(parts, axis=-1), "3 5 3 2", "vector domain domain domain"
    else:
        data, sizes, kinds = np.stack(parts, axis=0), "5 3 2 3", "domain domain domain list"
    header = (f"NRRD0004\ntype: ushort\ndimension: 4\nsizes: {sizes}\nkinds: {kinds}\nendian: little\n"
              "encoding: raw\nspacings: 1 2 3 nan\ndata file: d.raw\n")
    vol = nrrd.read_nhdr(_write(tmp_path, "c.nhdr", header, np.ascontiguousarray(data).astype("<u2").tobytes()))
    assert len(vol.all_channels) == 3
    for got, want in zip(vol.all_channels, parts, strict=True):
        np.testing.assert_array_equal(got, want)
        assert got.flags.c_contiguous


def test_nrrd_space_directions_none_marks_the_component_axis(tmp_path):
    parts = _channels(2)
    header = ("NRRD0004\ntype: ushort\ndimension: 4\nsizes: 2 5 3 2\nspace: left-posterior-superior\n"
              "space directions: none (1,0,0) (0,1,0) (0,0,1)\nendian: little\nencoding: raw\ndata file: d.raw\n")
    vol = nrrd.read_nhdr(_write(tmp_path, "c.nhdr", header, np.stack(parts, axis=-1).astype("<u2").tobytes()))
    np.testing.assert_array_equal(vol.channels[0], parts[1])


def test_nrrd_too_many_components_are_refused(tmp_path):
    header = ("NRRD0004\ntype: ushort\ndimension: 4\nsizes: 6 5 3 2\nkinds: list domain domain domain\n"
              "endian: little\nencoding: raw\ndata file: d.raw\n")
    with pytest.raises(VolumeReadError, match="6 components per voxel; VolRay shows at most 4"):
        nrrd.read_nhdr(_write(tmp_path, "c.nhdr", header, b"\0" * (6 * 30 * 2)))


def test_metaimage_interleaved_channels(tmp_path):
    parts = _channels(2)
    header = ("NDims = 3\nDimSize = 5 3 2\nElementType = MET_USHORT\nElementNumberOfChannels = 2\n"
              "ElementDataFile = d.raw\n")
    vol = metaimage.read_mhd(_write(tmp_path, "c.mhd", header, np.stack(parts, axis=-1).astype("<u2").tobytes()))
    assert len(vol.all_channels) == 2
    for got, want in zip(vol.all_channels, parts, strict=True):
        np.testing.assert_array_equal(got, want)
    assert vol.array.shape == SHAPE


def test_nan_and_inf_are_filled_in_every_channel_not_only_the_first(tmp_path):
    """read_volume's NaN/Inf fill touched only channel 0: a NaN in another channel reached the GPU."""
    from volray.addon.io.formats import read_volume

    parts = [np.arange(30, dtype=np.float32).reshape(SHAPE) for _ in range(2)]
    parts[0][0, 0, 0] = np.nan
    parts[1][1, 2, 3] = np.inf
    parts[1][1, 1, 1] = np.nan
    header = ("NRRD0004\ntype: float\ndimension: 4\nsizes: 2 5 3 2\nkinds: vector domain domain domain\n"
              "endian: little\nencoding: raw\ndata file: d.raw\n")
    path = _write(tmp_path, "c.nhdr", header, np.stack(parts, axis=-1).astype("<f4").tobytes())
    for fill, value in (("zero", 0.0), ("min", 0.0)):
        vol = read_volume(path, nonfinite=fill)
        assert vol.metadata["nonfinite_count"] == 3
        assert all(np.isfinite(c).all() for c in vol.all_channels)
        assert vol.channels[0][1, 2, 3] == value and vol.channels[0][1, 1, 1] == value
    kept = read_volume(path, nonfinite="none")
    assert kept.metadata["nonfinite_count"] == 3 and np.isinf(kept.channels[0][1, 2, 3])
