"""Every reader gives the same array and the same world position for the same voxel.

One asymmetric volume (x = 5, y = 3, z = 2, ``array[k, j, i] = 100 k + 10 j + i``) is written as raw, NRRD +
raw, NRRD + gzip, MetaImage + raw, MetaImage + zlib and VDB (through OpenVDB's ``copyFromArray`` of the
``[i, j, k]`` array, at an offset index box, with voxel size and translation in its transform).
"""

import numpy as np
import pytest
from reader_samples import ORIGIN, SPACING, asymmetric, rotation_z, world, write_mhd, write_nhdr, write_raw, write_vdb

from volray.addon.io import raw, read_volume
from volray.addon.io.metaimage import read_mhd
from volray.addon.io.nrrd import read_nhdr
from volray.addon.io.vdb import read_vdb

VOXELS = [(0, 0, 0), (4, 0, 0), (0, 2, 0), (0, 0, 1), (4, 2, 1), (3, 1, 0)]


def _read_all(folder, direction=None):
    expected = asymmetric(np.float32)
    volumes = {}
    if direction is None:
        options = raw.RawOptions(shape=(5, 3, 2), dtype="float32", spacing=SPACING, origin=ORIGIN)
        volumes["raw"] = raw.read_raw(write_raw(folder, expected), options)
        volumes["raw.gz"] = raw.read_raw(write_raw(folder, expected, name="v.raw.gz", compress=True), options)
    for encoding in ("raw", "gzip"):
        volumes[f"nhdr+{encoding}"] = read_nhdr(write_nhdr(folder, expected, encoding, direction=direction,
                                                           name=f"n_{encoding}"))  # fmt: skip
    for compressed in (False, True):
        volumes[f"mhd+{'zlib' if compressed else 'raw'}"] = read_mhd(
            write_mhd(folder, expected, compressed, direction=direction, name=f"m_{compressed}")
        )
    try:
        volumes["vdb"] = read_vdb(write_vdb(folder, expected, direction=direction, lo=(3, -2, 7)))
    except pytest.skip.Exception:
        pass  # VDB is checked where OpenVDB exists; the other formats still have to agree
    return expected, volumes


@pytest.mark.parametrize("direction", [None, rotation_z(30)], ids=["axis-aligned", "rotated"])
def test_all_readers_agree(tmp_path, direction):
    expected, volumes = _read_all(tmp_path, direction)
    assert len(volumes) >= 4
    reference = volumes["nhdr+raw"]
    for name, vol in volumes.items():
        assert vol.array.shape == (2, 3, 5), name
        np.testing.assert_array_equal(vol.array, expected, err_msg=name)
        assert vol.array[1, 2, 4] == 124 and vol.array[0, 1, 3] == 13, name
        for ijk in VOXELS:
            np.testing.assert_allclose(world(vol, ijk), world(reference, ijk), atol=1e-9, err_msg=f"{name} {ijk}")
    # And the positions are the intended ones, not merely equal to each other.
    d = np.eye(3) if direction is None else direction
    np.testing.assert_allclose(world(reference, (4, 2, 1)), d @ (np.array(SPACING) * (4, 2, 1)) + ORIGIN)


def test_dispatch_agrees_with_the_readers(tmp_path):
    _, volumes = _read_all(tmp_path)
    for name, vol in volumes.items():
        again = read_volume(vol.source, raw_options=raw.RawOptions((5, 3, 2), "f32", spacing=SPACING, origin=ORIGIN))
        np.testing.assert_array_equal(again.array, vol.array, err_msg=name)
        np.testing.assert_allclose(again.index_to_object, vol.index_to_object, err_msg=name)
