"""TIFF stacks through tifffile: OME-TIFF and ImageJ files written by tifffile.imwrite, numbered 2D slices, time
and channel axes, and the equivalent NRRD's array and placement; pages of different sizes are refused."""

import doctest

import numpy as np
import pytest
import tifffile
from format_samples import volume, write_equivalent_nrrd

from volray.addon.io import formats, read_volume, tiff
from volray.addon.io.errors import VolumeReadError
from volray.addon.io.nrrd import read_nhdr


def test_doctests():
    result = doctest.testmod(tiff, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def _twin(tmp_path, array, spacing):
    return read_nhdr(write_equivalent_nrrd(tmp_path / "twin.nrrd", array, np.diag([*spacing, 1.0]), "3D-right-handed"))


def test_ome_tiff_with_physical_sizes_and_units_matches_the_nrrd(tmp_path):
    array = volume((4, 5, 6), np.uint16)
    meta = {"axes": "ZYX", "PhysicalSizeX": 0.25, "PhysicalSizeXUnit": "µm", "PhysicalSizeY": 0.5,
            "PhysicalSizeYUnit": "µm", "PhysicalSizeZ": 1500.0, "PhysicalSizeZUnit": "nm"}
    tifffile.imwrite(tmp_path / "cells.ome.tif", array, photometric="minisblack", metadata=meta)
    vol = read_volume(tmp_path / "cells.ome.tif")
    assert vol.metadata["spacing_source"] == "ome" and vol.metadata["unit"] == "µm"
    twin = _twin(tmp_path, array, (0.25, 0.5, 1.5))  # z converted from nm to the x axis's µm
    np.testing.assert_array_equal(vol.array, twin.array)
    np.testing.assert_allclose(vol.index_to_object, twin.index_to_object, atol=1e-12)


def test_imagej_hyperstack_takes_spacing_unit_time_and_first_channel(tmp_path):
    data = np.stack([np.stack([volume((3, 4, 5), np.uint16, seed=10 * t + c) + 1000 * c for c in range(2)], axis=1)
                     for t in range(2)])  # TZCYX
    tifffile.imwrite(tmp_path / "hyper.tif", data, imagej=True, resolution=(1 / 0.2, 1 / 0.3),
                     metadata={"axes": "TZCYX", "spacing": 0.8, "unit": "um"})
    vol = read_volume(tmp_path / "hyper.tif")
    assert vol.metadata["spacing_source"] == "imagej" and vol.metadata["unit"] == "um"
    np.testing.assert_allclose(vol.spacing, (0.2, 0.3, 0.8), rtol=1e-6)
    np.testing.assert_array_equal(vol.array, data[0, :, 0])
    notes = " ".join(vol.metadata["notes"])
    assert "2 time points" in notes and "2 values of channel: showing the first" in notes
    np.testing.assert_array_equal(read_volume(tmp_path / "hyper.tif", time_index=1).array, data[1, :, 0])


def test_plain_multipage_tiff_is_a_unit_stack(tmp_path):
    array = volume((3, 4, 5), np.float32)
    with tifffile.TiffWriter(tmp_path / "plain.tiff") as writer:
        for plane in array:
            writer.write(plane, photometric="minisblack", resolution=(72, 72))  # print dpi: not a voxel size
    vol = read_volume(tmp_path / "plain.tiff")
    np.testing.assert_array_equal(vol.array, array)
    np.testing.assert_allclose(vol.index_to_object, np.eye(4))


@pytest.mark.parametrize("given", ["folder", "member"])
def test_numbered_2d_tiffs_are_one_stack_in_number_order(tmp_path, given):
    array = volume((11, 4, 5), np.uint8)
    folder = tmp_path / "slices"
    folder.mkdir()
    for k, plane in enumerate(array):
        tifffile.imwrite(folder / f"z{k}.tif", plane, imagej=True, resolution=(2.0, 2.0),
                         metadata={"spacing": 3.0, "unit": "um"})
    path = folder if given == "folder" else folder / "z4.tif"
    assert formats.volume_format(path) == "tiff"
    vol = read_volume(path)
    assert vol.metadata["files"] == 11
    np.testing.assert_array_equal(vol.array, array)  # z10 after z9, not after z1
    np.testing.assert_allclose(vol.spacing, (0.5, 0.5, 3.0))


def test_pages_of_different_sizes_are_refused(tmp_path):
    with tifffile.TiffWriter(tmp_path / "odd.tif") as writer:
        writer.write(np.zeros((4, 5), np.uint8), photometric="minisblack")
        writer.write(np.zeros((6, 5), np.uint8), photometric="minisblack")
    with pytest.raises(VolumeReadError, match="odd.tif: pages of different sizes"):
        read_volume(tmp_path / "odd.tif")
    folder = tmp_path / "slices"
    folder.mkdir()
    tifffile.imwrite(folder / "s1.tif", np.zeros((4, 5), np.uint8))
    tifffile.imwrite(folder / "s2.tif", np.zeros((4, 6), np.uint8))
    with pytest.raises(VolumeReadError, match="s2.tif: 6x4 pixels, but s1.tif has 5x4"):
        read_volume(folder)


def test_damaged_and_mixed_inputs_are_refused(tmp_path):
    (tmp_path / "junk.tif").write_bytes(b"II*\x00garbage")
    with pytest.raises(VolumeReadError, match="junk.tif: not a readable TIFF volume"):
        read_volume(tmp_path / "junk.tif")
    folder = tmp_path / "two_sets"
    folder.mkdir()
    for name in ("a1.tif", "a2.tif", "b1.tif"):
        tifffile.imwrite(folder / name, np.zeros((2, 2), np.uint8))
    with pytest.raises(VolumeReadError, match="more than one set of TIFF files"):
        read_volume(folder)
