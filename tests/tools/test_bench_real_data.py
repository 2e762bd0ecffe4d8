"""The benchmark's real-data pieces (issue 19): the NIfTI-1 reader, the equal-error and frame-cost tables, and the
README block they write. Pure Python and numpy: no download, no GPU."""

import doctest
import gzip
import json
import math
import struct

import numpy as np
import pytest

from tools.bench import real_data, report


def nifti_bytes(array_zyx, datatype, order="<", spacing=(1.0, 1.0, 1.0), slope=1.0, inter=0.0, offset=352):
    nz, ny, nx = array_zyx.shape
    header = bytearray(offset)
    struct.pack_into(order + "i", header, 0, 348)
    struct.pack_into(order + "8h", header, 40, 3, nx, ny, nz, 1, 1, 1, 1)
    bitpix = np.dtype(real_data.NIFTI_TYPES[datatype]).itemsize * 8
    struct.pack_into(order + "hh", header, 70, datatype, bitpix)
    struct.pack_into(order + "8f", header, 76, 1.0, *spacing, 1.0, 1.0, 1.0, 1.0)
    struct.pack_into(order + "fff", header, 108, float(offset), slope, inter)
    header[344:348] = b"n+1\0"
    dtype = np.dtype(real_data.NIFTI_TYPES[datatype]).newbyteorder(order)
    return bytes(header) + np.ascontiguousarray(array_zyx, dtype=dtype).tobytes()


@pytest.mark.parametrize("order", ["<", ">"])
@pytest.mark.parametrize("datatype", [2, 4, 512, 16])
def test_nifti_reader_keeps_type_values_and_layout(order, datatype):
    rng = np.random.default_rng(datatype)
    dtype = real_data.NIFTI_TYPES[datatype]
    hi = 200 if np.dtype(dtype).kind in "ui" else 1.0
    array = (rng.random((3, 4, 5)) * hi).astype(dtype)
    for data in (nifti_bytes(array, datatype, order, spacing=(0.5, 0.7, 2.0)),
                 gzip.compress(nifti_bytes(array, datatype, order, spacing=(0.5, 0.7, 2.0)))):
        image = real_data.read_nifti1(data)
        assert image.array.dtype == np.dtype(dtype) and image.array.dtype.isnative
        np.testing.assert_array_equal(image.array, array)  # [z, y, x], x fastest as stored
        assert image.spacing_xyz == pytest.approx((0.5, 0.7, 2.0))
        assert image.byte_order == ("little" if order == "<" else "big")


def test_nifti_reader_applies_scaling_and_refuses_what_it_cannot_read():
    array = np.arange(6, dtype=np.int16).reshape(1, 2, 3)
    scaled = real_data.read_nifti1(nifti_bytes(array, 4, slope=0.5, inter=-1.0))
    assert scaled.array.dtype == np.float32
    np.testing.assert_allclose(scaled.array, array * 0.5 - 1.0)
    unscaled = real_data.read_nifti1(nifti_bytes(array, 4, slope=0.0))  # slope 0: no scaling (NIfTI-1)
    assert unscaled.array.dtype == np.int16
    good = bytearray(nifti_bytes(array, 4))
    for corrupt in (good[:300], good[:344] + b"abcd" + good[348:], good[:-2]):
        with pytest.raises(ValueError):
            real_data.read_nifti1(bytes(corrupt))
    four_d = bytearray(good)
    struct.pack_into("<8h", four_d, 40, 4, 3, 2, 1, 2, 1, 1, 1)
    with pytest.raises(ValueError, match="3D scalar"):
        real_data.read_nifti1(bytes(four_d))


def test_module_doctests():
    for module in (real_data, report):
        assert doctest.testmod(module).failed == 0, module.__name__


def _records():
    def volray(method, step, t, e, rmse, width=128, samples=None):
        return {"renderer": "volray", "scene": "mri", "method": method, "family": method, "step_voxels": step,
                "width": width, "height": width, "time": {"median": t}, "samples": samples or int(1e6 / step),
                "error": {"max_abs": e, "rmse": rmse}}

    def vtk(step, t, e, rmse, width=128):
        return {"renderer": "vtk", "scene": "mri", "method": "vtk gpu raycast", "family": "vtk", "step_voxels": step,
                "width": width, "height": width, "time": {"median": t}, "samples": None,
                "error": {"max_abs": e, "rmse": rmse}}

    return [volray("extinction", 2.0, 0.010, 0.04, 0.004), volray("extinction", 1.0, 0.019, 0.01, 0.001),
            volray("preint", 2.0, 0.012, 0.02, 0.003), volray("preint", 1.0, 0.022, 0.005, 0.0008),
            vtk(2.0, 0.05, 0.05, 0.005), vtk(1.0, 0.10, 0.012, 0.0015), vtk(0.5, 0.20, 0.006, 0.001),
            volray("extinction", 2.0, 0.1, 0.04, 0.004, width=512), vtk(2.0, 0.5, 0.05, 0.005, width=512)]


def test_equal_error_rows_per_size_target_and_method():
    rows = report.equal_error_rows({"scenes": {"mri": {}}, "records": _records()})
    assert [(r["width"], r["peer"]) for r in rows] == [(128, "vtk"), (512, "vtk")]
    small = {t["label"]: t for t in rows[0]["targets"]}
    # max 8/255 = 0.0314: preint gets there between 2 and 1 voxel, extinction too; the faster one is named
    t8 = small["8/255"]
    assert t8["volray_method"] in ("extinction", "preint")
    assert t8["volray_seconds"] == min(v for v in t8["volray_by_method"].values() if v is not None)
    expected_vtk = math.exp(math.log(0.05) + (math.log(8 / 255) - math.log(0.05)) / (math.log(0.012) - math.log(0.05))
                            * (math.log(0.10) - math.log(0.05)))
    assert t8["peer_seconds"] == pytest.approx(expected_vtk)
    assert t8["speedup"] == pytest.approx(expected_vtk / t8["volray_seconds"])
    # RMSE 0.5/255 = 0.00196: VolRay's preint gets there, VTK between 1 and 0.5 voxel
    rmse = small["0.5/255"]
    assert rmse["metric"] == "rmse" and rmse["volray_seconds"] is not None and rmse["peer_seconds"] is not None
    # 4/255 at 512: nobody measured gets there
    big = {t["label"]: t for t in rows[1]["targets"]}
    assert big["4/255"]["speedup"] is None


def test_frame_cost_rows_ratio_of_step_1_to_step_2():
    rows = {(r["method"], r["width"]): r for r in report.frame_cost_rows({"records": _records()})}
    assert rows["extinction", 128]["time_ratio"] == pytest.approx(1.9)
    assert rows["extinction", 128]["samples_ratio"] == pytest.approx(2.0)
    assert ("extinction", 512) not in rows  # one step only


def test_update_readme_rewrites_only_the_real_data_block(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"a\n{report.README_START} x -->\nold headline\n{report.README_END}\nb\n"
                      f"{report.REAL_START} y -->\nold real\n{report.REAL_END}\nc\n")
    (tmp_path / "docs").mkdir()
    (tmp_path / "pareto_mri_128.png").write_bytes(b"png")
    results = {"generated": "now", "machine": {"summary": "test machine", "loadavg_start": [1.0],
                                                "loadavg_end": [2.0]},
               "scenes": {"mri": {}}, "records": _records()}
    report.update_readme(results, readme, tmp_path, tmp_path / "docs")
    text = readme.read_text()
    assert "old headline" in text and "old real" not in text
    assert "| mri | 128x128 | vtk | max <= 8/255 |" in text and "test machine" in text
    assert json.loads((tmp_path / "docs" / "bench" / report.REAL_RESULTS).read_text())["machine"]["summary"] == \
        "test machine"
    assert (tmp_path / "docs" / "bench" / "pareto_mri_128.png").read_bytes() == b"png"
    with pytest.raises(ValueError):
        report.update_readme({"scenes": {}, "records": [], "machine": {}}, readme, tmp_path, tmp_path / "docs")
