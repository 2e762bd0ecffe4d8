"""NIfTI, DICOM and TIFF in Blender: the import operator and its File > Import entries, drag-and-drop handlers,
the script function, the same world box as the equivalent NRRD, the DICOM series choice, reload from a saved
.blend in a new process, the batch command's input rules, and bad input that leaves nothing behind."""

import json
from types import SimpleNamespace

import bpy  # noqa: E402 (the tier conftest fails without it)
import numpy as np
import pytest
import tifffile
from format_samples import rotation, volume, write_dicom_series, write_equivalent_nrrd, write_nifti
from test_import import _reopen_and_render, add_camera, box_world, counts, ramp_tf_json, render


def _affine():
    m = np.eye(4)
    m[:3, :3] = rotation((0, 1, 1), 35) @ np.diag([-0.2, 0.25, 0.3])
    m[:3, 3] = (0.4, -0.3, 0.2)
    return m


def _samples(tmp_path):
    """A NIfTI, a tilted DICOM folder, an OME-TIFF, each with the NRRD that means the same."""
    blob = volume((6, 7, 8), np.int16)
    nifti = write_nifti(tmp_path / "head.nii.gz", blob, _affine())
    nifti_twin = write_equivalent_nrrd(tmp_path / "head.nrrd", blob, _affine(), "right-anterior-superior")
    tilt = rotation((1, 0, 0), 25)
    step = np.cross(tilt[:, 0], tilt[:, 1]) * 0.35
    write_dicom_series(tmp_path / "ct", blob.astype(np.uint16), row=tilt[:, 0], col=tilt[:, 1], origin=(1, 2, 3),
                       pixel_spacing=(0.3, 0.2), step=step, intercept=-1024.0, description="Head CT",
                       names=[f"IM{(5 * k) % 6}" for k in range(6)])
    matrix = np.eye(4)
    matrix[:3, 0], matrix[:3, 1], matrix[:3, 2], matrix[:3, 3] = tilt[:, 0] * 0.2, tilt[:, 1] * 0.3, step, (1, 2, 3)
    dicom_twin = write_equivalent_nrrd(tmp_path / "ct.nrrd", blob.astype(np.int16) - 1024, matrix,
                                       "left-posterior-superior")
    ome = tmp_path / "cells.ome.tif"
    tifffile.imwrite(ome, blob.astype(np.uint16), photometric="minisblack",
                     metadata={"axes": "ZYX", "PhysicalSizeX": 0.1, "PhysicalSizeY": 0.15, "PhysicalSizeZ": 0.5})
    tiff_twin = write_equivalent_nrrd(tmp_path / "cells.nrrd", blob.astype(np.uint16), np.diag([0.1, 0.15, 0.5, 1]),
                                      "3D-right-handed")
    return {"nifti": (nifti, nifti_twin), "dicom": (tmp_path / "ct", dicom_twin), "tiff": (ome, tiff_twin)}


@pytest.mark.parametrize("kind", ["nifti", "dicom", "tiff"])
def test_operator_gives_the_world_box_and_values_of_the_equivalent_nrrd(volray, tmp_path, kind):
    path, twin = _samples(tmp_path)[kind]
    assert bpy.ops.volray.import_scan(filepath=str(path)) == {"FINISHED"}
    obj = bpy.context.active_object
    assert bpy.ops.volray.import_raw(filepath=str(twin)) == {"FINISHED"}
    reference = bpy.context.active_object
    lo, hi, loaded = box_world(obj)
    lo_ref, hi_ref, loaded_ref = box_world(reference)
    np.testing.assert_allclose(lo, lo_ref, atol=1e-6)
    np.testing.assert_allclose(hi, hi_ref, atol=1e-6)
    np.testing.assert_allclose(loaded.volume.texture_to_object, loaded_ref.volume.texture_to_object, atol=1e-6)
    np.testing.assert_array_equal(loaded.volume.array, loaded_ref.volume.array)
    options = json.loads(obj.volray.read_options)
    assert ("series" in options) == (kind == "dicom")
    if kind == "dicom":
        assert obj.name == "Head CT"


def test_file_handlers_menus_and_script_function(volray, tmp_path):
    from volray.addon.blender.importer import import_volume

    handlers = {cls.bl_idname: cls for cls in bpy.types.FileHandler.__subclasses__()
                if cls.bl_idname.startswith("VOLRAY")}
    scan = handlers["VOLRAY_FH_scan"]
    assert scan.bl_import_operator == "volray.import_scan"
    assert {".nii", ".nii.gz", ".dcm", ".tif", ".tiff", ".ome.tif"} <= set(scan.bl_file_extensions.split(";"))
    assert ".raw.gz" in handlers["VOLRAY_FH_raw"].bl_file_extensions.split(";")
    assert scan.poll_drop(SimpleNamespace(area=SimpleNamespace(type="VIEW_3D")))
    samples = _samples(tmp_path)
    for kind in ("nifti", "dicom", "tiff"):
        obj = import_volume(samples[kind][0], name=f"script {kind}")
        assert obj.name == f"script {kind}" and obj.volray.source_path == str(samples[kind][0])


def test_dicom_series_choice_lists_uid_description_size_and_reads_the_one_chosen(volray, tmp_path):
    from volray.operators.import_volume import _series_items

    write_dicom_series(tmp_path / "mix", volume((5, 4, 4), np.uint16), series_uid="1.2.826.0.9.1",
                       description="axial")
    write_dicom_series(tmp_path / "mix", volume((3, 4, 4), np.uint16, seed=9), series_uid="1.2.826.0.9.2",
                       description="scout", names=[f"s{k}.dcm" for k in range(3)])
    items = _series_items(SimpleNamespace(filepath=str(tmp_path / "mix" / "s0.dcm")), bpy.context)
    assert [item[0] for item in items] == ["AUTO", "1.2.826.0.9.1", "1.2.826.0.9.2"]
    assert items[1][1] == "axial (CT, 5 files)" and items[2][1] == "scout (CT, 3 files)"
    assert bpy.ops.volray.import_scan(filepath=str(tmp_path / "mix") + "/", series="1.2.826.0.9.2") == {"FINISHED"}
    obj = bpy.context.active_object
    assert json.loads(obj.volray.read_options)["series"] == "1.2.826.0.9.2" and obj.dimensions[2] == pytest.approx(
        3 * 1.25)
    from volray.addon.blender.importer import import_volume_report

    result = import_volume_report(tmp_path / "mix")  # no choice: the largest, said in the messages
    assert json.loads(result.object.volray.read_options)["series"] == "1.2.826.0.9.1"
    assert any("2 series in the folder; showing the largest, axial" in text for _level, text in result.messages)


def test_saved_blend_reloads_each_format_in_a_new_process(volray, tmp_path):
    samples = _samples(tmp_path)
    blend = tmp_path / "scene.blend"
    for kind, x in (("nifti", 0.0), ("dicom", 3.0), ("tiff", 6.0)):
        bpy.ops.volray.import_scan(filepath=str(samples[kind][0]), use_relative_path=False)
        obj = bpy.context.active_object
        obj.location = (x - obj.dimensions[0] / 2, 0, 0)
        obj.volray.tf_json = ramp_tf_json(hi=700.0)
    add_camera((3.0, 0.0, 0.0), distance=12.0)
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    before = render(tmp_path / "before.exr")
    assert before[..., 3].max() > 0.2
    result = _reopen_and_render(blend, tmp_path / "after.exr")
    assert not result["error"], result
    from test_engine_render import read_exr_rgba

    np.testing.assert_array_equal(read_exr_rgba(tmp_path / "after.exr"), before)


def test_batch_takes_a_dicom_folder_and_its_files_as_one_volume(volray, tmp_path):
    from volray.addon.batch.job import _find_volume

    samples = _samples(tmp_path)
    folder = samples["dicom"][0]
    assert _find_volume(str(folder)) == (folder, None)
    one = sorted(folder.iterdir())[0]
    assert _find_volume(str(one)) == (one, None)  # IM0 ... IM5 are slices, not frames of a sequence
    assert _find_volume(str(samples["nifti"][0]))[1] is None


def _bad_inputs(tmp_path):
    good = write_nifti(tmp_path / "good.nii", volume((8, 8, 8), np.int16), _affine()).read_bytes()
    (tmp_path / "truncated.nii").write_bytes(good[:-200])
    write_dicom_series(tmp_path / "two", volume((3, 4, 4), np.uint16), series_uid="1.2.3.4",
                       names=["a1.dcm", "a2.dcm", "a3.dcm"])
    tilt = rotation((0, 0, 1), 40)
    write_dicom_series(tmp_path / "two", volume((3, 4, 4), np.uint16), series_uid="1.2.3.4", row=tilt[:, 0],
                       col=tilt[:, 1], origin=(0, 0, 40), names=["b1.dcm", "b2.dcm", "b3.dcm"])
    with tifffile.TiffWriter(tmp_path / "odd.tif") as writer:
        writer.write(np.zeros((4, 5), np.uint8), photometric="minisblack")
        writer.write(np.zeros((6, 5), np.uint8), photometric="minisblack")
    return {"truncated nifti": (tmp_path / "truncated.nii", "truncated"),
            "two orientations": (tmp_path / "two", "mixed orientations"),
            "pages of different sizes": (tmp_path / "odd.tif", "pages of different sizes")}


@pytest.mark.parametrize("case", ["truncated nifti", "two orientations", "pages of different sizes"])
def test_bad_input_is_refused_with_a_message_and_leaves_nothing(volray, tmp_path, case):
    from volray.addon.blender.importer import import_volume
    from volray.addon.io.errors import VolumeReadError

    path, message = _bad_inputs(tmp_path)[case]
    before = counts()
    with pytest.raises(RuntimeError, match=message) as info:
        bpy.ops.volray.import_scan(filepath=str(path))
    assert "VolRay import failed" in str(info.value)
    assert counts() == before
    with pytest.raises(VolumeReadError, match=message):
        import_volume(path)
    assert counts() == before


def test_numbered_nifti_files_are_a_sequence_that_follows_the_frame(volray, tmp_path):
    """3D volumes in numbered files follow the scene frame through the existing sequence mechanism."""
    from volray.addon.blender import scene_volumes
    from volray.addon.blender.importer import import_volume

    frames = {n: volume((3, 4, 5), np.int16, seed=n) + 100 * n for n in (1, 2, 3)}
    for n, data in frames.items():
        write_nifti(tmp_path / f"bold_{n:04d}.nii.gz", data, _affine())
    obj = import_volume(tmp_path / "bold_0001.nii.gz", sequence=True, frame=1)
    assert obj.volray.use_sequence
    for n in (1, 2, 3, 7):
        loaded = scene_volumes.load_object(obj, np.array(obj.matrix_world), frame=n)
        np.testing.assert_array_equal(loaded.volume.array, frames[min(n, 3)])
