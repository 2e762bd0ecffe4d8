"""TIFF stacks through tifffile: OME-TIFF and ImageJ files written by tifffile.imwrite, numbered 2D slices, time
axes, channel (C) and sample (S, RGB) axes read as channels, and the equivalent NRRD's array and placement; pages
of different sizes and more than 4 channels are refused."""

import doctest

import numpy as np
import pytest
import tifffile
from format_samples import volume, write_equivalent_nrrd

from volray.addon.io import formats, read_volume, tiff
from volray.addon.io.errors import VolumeReadError
from volray.addon.io.loaded import channel_notes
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


def test_imagej_hyperstack_takes_spacing_unit_time_and_both_channels(tmp_path, monkeypatch):
    data = np.stack([np.stack([volume((3, 4, 5), np.uint16, seed=10 * t + c) + 1000 * c for c in range(2)], axis=1)
                     for t in range(2)])  # TZCYX
    tifffile.imwrite(tmp_path / "hyper.tif", data, imagej=True, resolution=(1 / 0.2, 1 / 0.3),
                     metadata={"axes": "TZCYX", "spacing": 0.8, "unit": "um"})
    vol = read_volume(tmp_path / "hyper.tif")
    assert vol.metadata["spacing_source"] == "imagej" and vol.metadata["unit"] == "um"
    np.testing.assert_allclose(vol.spacing, (0.2, 0.3, 0.8), rtol=1e-6)
    assert len(vol.all_channels) == 2
    for c, got in enumerate(vol.all_channels):
        np.testing.assert_array_equal(got, data[0, :, c])
    notes = " ".join(vol.metadata["notes"])
    assert "2 time points" in notes and "2 channels per voxel" in notes and "showing the first" not in notes
    keys = []
    read_pages = tifffile.TiffFile.asarray
    monkeypatch.setattr(tifffile.TiffFile, "asarray", lambda self, key=None, **kw: (
        keys.append(key), read_pages(self, key=key, **kw))[1])
    later = read_volume(tmp_path / "hyper.tif", time_index=1)
    assert sorted(keys[0]) == list(range(6, 12))  # the pages of time point 1 (3 z x 2 channels), no others
    for c, got in enumerate(later.all_channels):
        np.testing.assert_array_equal(got, data[1, :, c])
        assert got.flags.c_contiguous


@pytest.mark.parametrize("count", [2, 3])
def test_imagej_zcyx_channels_become_channels(tmp_path, count):
    data = np.arange(4 * count * 5 * 6, dtype=np.uint16).reshape(4, count, 5, 6)  # ZCYX
    tifffile.imwrite(tmp_path / f"ij_c{count}.tif", data, imagej=True, metadata={"axes": "ZCYX"})
    vol = read_volume(tmp_path / f"ij_c{count}.tif")
    assert len(vol.all_channels) == count and vol.array.shape == (4, 5, 6)
    for c, got in enumerate(vol.all_channels):
        np.testing.assert_array_equal(got, data[:, c])
        assert got.dtype == np.uint16 and got.flags.c_contiguous
    assert vol.metadata["notes"] == channel_notes(vol.all_channels)["notes"]
    assert vol.metadata["notes"][0].startswith(f"{count} channels per voxel")


def test_ome_tiff_channel_axis_becomes_channels(tmp_path):
    data = np.stack([volume((3, 4, 5), np.uint16, seed=c) + 1000 * c for c in range(3)])  # CZYX
    meta = {"axes": "CZYX", "PhysicalSizeX": 0.5, "PhysicalSizeY": 0.5, "PhysicalSizeZ": 2.0}
    tifffile.imwrite(tmp_path / "cells.ome.tif", data, photometric="minisblack", metadata=meta)
    vol = read_volume(tmp_path / "cells.ome.tif")
    assert vol.metadata["spacing_source"] == "ome" and len(vol.channels) == 2
    for c, got in enumerate(vol.all_channels):
        np.testing.assert_array_equal(got, data[c])
    np.testing.assert_allclose(vol.spacing, (0.5, 0.5, 2.0))


@pytest.mark.parametrize("planar", ["contig", "separate"])
def test_rgb_z_stack_samples_become_channels(tmp_path, planar):
    data = np.stack([volume((3, 4, 5), np.uint8, seed=s) + 50 * s for s in range(3)], axis=-1)  # ZYXS
    stored = data if planar == "contig" else np.moveaxis(data, -1, 1)  # ZSYX pages
    tifffile.imwrite(tmp_path / "rgb.tif", stored, photometric="rgb", planarconfig=planar)
    vol = read_volume(tmp_path / "rgb.tif")
    assert len(vol.all_channels) == 3 and vol.array.shape == (3, 4, 5)
    for s, got in enumerate(vol.all_channels):
        np.testing.assert_array_equal(got, data[..., s])
        assert got.flags.c_contiguous
    assert "showing the first" not in " ".join(vol.metadata["notes"])


def test_ome_tiff_with_time_channels_and_rgba_samples(tmp_path):
    data = np.arange(2 * 2 * 3 * 4 * 5, dtype=np.float32).reshape(2, 2, 3, 4, 5)  # TCZYX
    tifffile.imwrite(tmp_path / "tc.ome.tif", data, photometric="minisblack", metadata={"axes": "TCZYX"})
    vol = read_volume(tmp_path / "tc.ome.tif", time_index=1)
    assert vol.metadata["time_points"] == 2 and len(vol.all_channels) == 2
    for c, got in enumerate(vol.all_channels):
        np.testing.assert_array_equal(got, data[1, c])
    rgba = np.arange(2 * 4 * 5 * 4, dtype=np.uint8).reshape(2, 4, 5, 4)  # ZYXS, S = 4: alpha is a channel too
    tifffile.imwrite(tmp_path / "rgba.tif", rgba, photometric="rgb", extrasamples=["unassalpha"])
    vol = read_volume(tmp_path / "rgba.tif")
    assert len(vol.all_channels) == 4
    np.testing.assert_array_equal(vol.channels[2], rgba[..., 3])


def test_channels_and_samples_together(tmp_path):
    data = np.arange(2 * 3 * 4 * 5 * 2, dtype=np.uint8).reshape(2, 3, 4, 5, 2)  # CZYXS, grey + alpha per channel
    tifffile.imwrite(tmp_path / "ga.ome.tif", data, photometric="minisblack", extrasamples=["unassalpha"],
                     planarconfig="contig", metadata={"axes": "CZYXS"})
    vol = read_volume(tmp_path / "ga.ome.tif")
    assert len(vol.all_channels) == 4  # channel-major: c0 s0, c0 s1, c1 s0, c1 s1
    for k, got in enumerate(vol.all_channels):
        np.testing.assert_array_equal(got, data[k // 2, ..., k % 2])
    tifffile.imwrite(tmp_path / "two_rgb.ome.tif", np.zeros((2, 3, 4, 5, 3), np.uint8), photometric="rgb",
                     metadata={"axes": "CZYXS"})
    with pytest.raises(VolumeReadError, match=r"two_rgb.ome.tif: 2 channels of 3 samples \(colour components\) "
                                              "each: 6 components per voxel; VolRay shows at most 4 channels"):
        read_volume(tmp_path / "two_rgb.ome.tif")


def test_more_than_four_channels_are_refused_before_reading(tmp_path, monkeypatch):
    tifffile.imwrite(tmp_path / "c5.tif", np.zeros((3, 5, 4, 5), np.uint16), imagej=True, metadata={"axes": "ZCYX"})
    monkeypatch.setattr(tifffile.TiffPageSeries, "asarray", lambda *a, **k: pytest.fail("pages were read"))
    with pytest.raises(VolumeReadError, match=r"c5.tif: 5 components per voxel; VolRay shows at most 4 channels"):
        read_volume(tmp_path / "c5.tif")


def test_numbered_rgb_slices_are_a_stack_of_channels(tmp_path):
    data = np.stack([volume((4, 3, 5), np.uint8, seed=s) + 60 * s for s in range(3)], axis=-1)  # ZYXS
    folder = tmp_path / "slices"
    folder.mkdir()
    for k, plane in enumerate(data):
        tifffile.imwrite(folder / f"z{k}.tif", plane, photometric="rgb")
    for path in (folder, folder / "z2.tif"):
        vol = read_volume(path)
        assert vol.metadata["files"] == 4 and len(vol.all_channels) == 3
        for s, got in enumerate(vol.all_channels):
            np.testing.assert_array_equal(got, data[..., s])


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
