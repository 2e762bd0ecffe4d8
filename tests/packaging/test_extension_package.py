"""Packaging through Blender's own extension tool: validate, build, install the zip, enable, render."""

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from tools.build_extension import build, validate

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def built_zip(tmp_path_factory):
    return build(tmp_path_factory.mktemp("dist"))


def test_manifest_validates_with_blenders_tool():
    result = validate()
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Success" in result.stdout


def test_zip_holds_the_extension_and_no_tests_or_data(built_zip):
    names = zipfile.ZipFile(built_zip).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert "gpu_shaders/main_frag.glsl" in names and "addon/blender/engine.py" in names
    assert "addon/io/nrrd.py" in names
    forbidden = ("tests/", "samples/", "tools/", "docs/", ".venv", ".ci/", "out/", ".git/")
    assert not [n for n in names if n.startswith(forbidden)]
    assert not [n for n in names if n.endswith((".raw", ".raw.gz", ".vdb", ".exr", ".pyc"))]
    code = [n for n in names if not n.startswith("wheels/")]  # the bundled libraries are checked on their own
    assert sum(zipfile.ZipFile(built_zip).getinfo(n).file_size for n in code) < 2_000_000


def test_installed_zip_enables_and_renders_in_a_fresh_process(built_zip, tmp_path):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    script = Path(__file__).with_name("install_and_render.py")
    result = subprocess.run([sys.executable, str(script), str(built_zip), str(ROOT), str(tmp_path)],
                            capture_output=True, text=True, env=env, timeout=300, cwd=str(tmp_path))
    lines = [ln for ln in result.stdout.splitlines() if ln.startswith("SUMMARY ")]
    assert result.returncode == 0 and lines, result.stdout[-3000:] + result.stderr[-3000:]
    summary = json.loads(lines[-1][len("SUMMARY "):])
    assert summary["install"] == ["FINISHED"] and summary["enabled"]
    assert summary["unregistered"] and summary["re_registered"]
    assert str(tmp_path / "user") in summary["module_file"], "must run the installed copy, not the repository"
    assert summary["errors"] == []
    import OpenEXR

    with OpenEXR.File(summary["exr"]) as f:
        rgba = np.asarray(f.channels()["RGBA"].pixels)
    assert rgba.shape == (64, 64, 4) and np.isfinite(rgba).all()
    assert rgba[..., 3].max() > 0.5 and (rgba[..., 3] > 0.01).mean() > 0.05, "the phantom must be visible"


def test_installed_command_renders_without_openexr_or_the_repository(built_zip, tmp_path):
    """The issue's test: the installed extension's ``blender -c volray render`` writes a complete EXR frame using
    only what Blender ships (no OpenEXR package, nothing from the checkout)."""
    from samples.phantom import ensure_phantom

    volume = ensure_phantom(tmp_path / "samples")
    out = tmp_path / "frames" / "f.exr"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    env.pop("PYTHONPATH", None)
    script = Path(__file__).with_name("install_and_command.py")
    # -P: the script's folder (inside the repository) does not go on sys.path.
    result = subprocess.run([sys.executable, "-P", str(script), str(built_zip), str(ROOT), str(volume), str(out)],
                            capture_output=True, text=True, env=env, timeout=300, cwd=str(tmp_path))
    lines = [ln for ln in result.stdout.splitlines() if ln.startswith("SUMMARY ")]
    assert result.returncode == 0 and lines, result.stdout[-3000:] + result.stderr[-3000:]
    summary = json.loads(lines[-1][len("SUMMARY "):])
    assert summary["repository_on_path"] == [] and summary["volray_modules"] == []
    assert summary["openexr_blocked"] and summary["install"] == ["FINISHED"] and summary["commands"] == ["volray"]
    assert str(tmp_path / "user") in summary["module_file"], "must run the installed copy, not the repository"
    assert (summary["help"], summary["unknown"]) == (0, 2)
    assert summary["render"] == 0, result.stderr[-3000:]
    assert summary["still_enabled"], "rendering must not disable the extension (no read_factory_settings)"

    from exr_files import read_exr

    from volray.addon.core.version import volray_version

    channels, header = read_exr(out)
    assert sorted(channels) == ["A", "B", "G", "R", "Z", "samples"]
    assert all(c.dtype == np.float32 and c.shape == (32, 32) for c in channels.values())
    meta = {k: v for k, v in header.items() if k.startswith("volray.")}
    assert meta["volray.version"] == volray_version() and meta["volray.engine"] == "gpu"
    assert meta["volray.mode"] == "composite" and meta["volray.source"] == "phantom_ct.nhdr"
    assert meta["volray.camera"] == "iso" and meta["volray.frame"] == "1" and meta["volray.jitter"] == "seed 1"
    assert int(meta["volray.samples_total"]) == int(channels["samples"].sum()) > 0
    a = channels["A"]
    assert a.max() > 0.5 and (a > 0.01).mean() > 0.05 and a[0, 0] == 0.0, "the phantom must be visible, corners empty"
    assert np.all(channels["Z"][a == 0] == 1e10) and (channels["Z"] < 1e9).mean() > 0.05  # camera depth on hits


def test_zip_holds_the_manifests_wheels_pinned_as_the_test_venvs_are(built_zip):
    """Every wheel the manifest lists is in the zip, pure, and the same version requirements.txt installs."""
    import re
    import tomllib

    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    names = set(zipfile.ZipFile(built_zip).namelist())
    wheels = [entry.removeprefix("./") for entry in manifest["wheels"]]
    assert wheels and all(w.endswith("-py3-none-any.whl") for w in wheels)
    assert sorted(n for n in names if n.startswith("wheels/")) == sorted(wheels)  # nothing stale, nothing missing
    pins = dict(re.findall(r"^([A-Za-z0-9_.-]+)==([^\s;]+)", (ROOT / "requirements.txt").read_text(), re.M))
    for lib in ("nibabel", "pydicom", "tifffile"):
        wheel = next(w for w in wheels if w.startswith(f"wheels/{lib}-"))
        assert wheel == f"wheels/{lib}-{pins[lib]}-py3-none-any.whl"


def test_installed_extension_reads_nifti_dicom_and_ome_tiff_with_only_its_wheels(built_zip, tmp_path):
    """The issue's test: a NIfTI file, a DICOM folder and an OME-TIFF import and render through the installed
    extension, with the libraries importable only from the wheels it installed."""
    import tifffile
    from format_samples import rotation, volume, write_dicom_series, write_nifti

    blob = volume((16, 16, 16), np.int16) * 4
    affine = np.eye(4)
    affine[:3, :3] = rotation((0, 0, 1), 20) @ np.diag([1.5, 1.5, 2.0])
    nifti = write_nifti(tmp_path / "brain.nii.gz", blob, affine)
    dicom_dir = tmp_path / "ct"
    write_dicom_series(dicom_dir, blob.astype(np.uint16), slope=1.0, intercept=-1024.0,
                       names=[f"IM{(7 * k) % 16:02d}.dcm" for k in range(16)])
    ome = tmp_path / "cells.ome.tif"
    tifffile.imwrite(ome, blob.astype(np.uint16), photometric="minisblack",
                     metadata={"axes": "ZYX", "PhysicalSizeX": 0.4, "PhysicalSizeY": 0.4, "PhysicalSizeZ": 1.0})
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    env.pop("PYTHONPATH", None)
    script = Path(__file__).with_name("install_and_read_formats.py")
    result = subprocess.run([sys.executable, "-P", str(script), str(built_zip), str(tmp_path), str(nifti),
                             str(dicom_dir), str(ome)], capture_output=True, text=True, env=env, timeout=300,
                            cwd=str(tmp_path))
    lines = [ln for ln in result.stdout.splitlines() if ln.startswith("SUMMARY ")]
    assert result.returncode == 0 and lines, result.stdout[-3000:] + result.stderr[-3000:]
    summary = json.loads(lines[-1][len("SUMMARY "):])
    assert summary["preloaded"] == [] and summary["install"] == ["FINISHED"]
    assert str(tmp_path / "user") in summary["module_file"]
    for lib in ("nibabel", "pydicom", "tifffile"):
        assert str(tmp_path / "user" / "extensions" / ".local") in summary["libraries"][lib], (lib, summary)
    assert [i["format"].get("series") is not None for i in summary["imports"]] == [False, True, False]
    np.testing.assert_allclose(sorted(summary["imports"][2]["dimensions"]), [6.4, 6.4, 16.0], rtol=1e-5)
    from exr_files import read_exr

    for status, out in summary["renders"]:
        assert status == 0, result.stderr[-3000:]
        channels, _header = read_exr(out)
        assert channels["A"].max() > 0.2 and np.isfinite(channels["A"]).all(), out
