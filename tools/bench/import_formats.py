"""Import time of the NIfTI, DICOM and TIFF readers against each library's own read of the same file (a script,
not a test; issue 17's target: VolRay within 1.5x of the library).

    ./volray python -m tools.bench.import_formats [--repeats 7] [--out docs/bench/import_formats.json]

Each case writes one CT-like volume (256 x 256 x 128 int16/uint16 values, 16 MiB) with the library's own writer
into a temporary folder, then times, alternating, VolRay's ``read_volume`` (what an import reads through the data
cache: the format's reader, NaN/Inf check, voxel type) and the library's plain read to a full array:

* NIfTI ``.nii`` / ``.nii.gz``: ``np.asanyarray(nibabel.load(f).dataobj)`` (scaled, the type nibabel picks), and
  ``get_fdata()`` (float64) for scale; VolRay reads with ``mmap=False`` so both produce the voxels in memory;
* DICOM folder of 128 files: ``pydicom.dcmread`` of every file, sorted by ImagePositionPatient z, ``pixel_array``
  stacked, RescaleSlope / RescaleIntercept applied;
* OME-TIFF and a folder of 128 numbered 2D TIFFs: ``tifffile.imread`` (of the file, of the file list).

The median of ``--repeats`` runs of each is reported with the ratio VolRay / library. Files come from the page
cache (just written): warm-cache numbers.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SHAPE = (128, 256, 256)  # z, y, x


def _volume() -> np.ndarray:
    k, j, i = np.indices(SHAPE, dtype=np.int32)
    return ((k * 7 + j * 3 + i) % 3000).astype(np.uint16)


def _nifti_cases(folder: Path, data: np.ndarray) -> dict:
    import nibabel

    cases = {}
    for name in ("ct.nii", "ct.nii.gz"):
        image = nibabel.Nifti1Image(data.T.astype(np.int16), np.diag([0.7, 0.7, 1.25, 1.0]))
        image.header.set_slope_inter(1.0, -1024.0)
        nibabel.save(image, str(folder / name))
        path = folder / name
        cases[f"NIfTI {name.split('.', 1)[1]}"] = {
            "file": path, "read_options": {"mmap": False},
            "library": {"nibabel dataobj": lambda p=path: np.asanyarray(nibabel.load(str(p), mmap=False).dataobj),
                        "nibabel get_fdata": lambda p=path: nibabel.load(str(p), mmap=False).get_fdata()}}
    return cases


def _dicom_case(folder: Path, data: np.ndarray) -> dict:
    sys.path.insert(0, str(ROOT / "tests" / "support"))
    import pydicom
    from format_samples import write_dicom_series

    names = [f"IM{(k * 37) % len(data):04d}" for k in range(len(data))]
    write_dicom_series(folder / "dicom", data, pixel_spacing=(0.7, 0.7), intercept=-1024.0, names=names)

    def library(p=folder / "dicom"):
        slices = [pydicom.dcmread(f) for f in sorted(p.iterdir())]
        slices.sort(key=lambda ds: float(ds.ImagePositionPatient[2]))
        stack = np.stack([ds.pixel_array for ds in slices]).astype(np.int16)
        return stack * int(slices[0].RescaleSlope) + np.int16(slices[0].RescaleIntercept)

    return {"DICOM folder (128 files)": {"file": folder / "dicom", "read_options": {},
                                         "library": {"pydicom dcmread + stack": library}}}


def _tiff_cases(folder: Path, data: np.ndarray) -> dict:
    import tifffile

    ome = folder / "cells.ome.tif"
    tifffile.imwrite(ome, data, photometric="minisblack",
                     metadata={"axes": "ZYX", "PhysicalSizeX": 0.2, "PhysicalSizeY": 0.2, "PhysicalSizeZ": 0.5})
    stack = folder / "slices"
    stack.mkdir()
    for k, plane in enumerate(data):
        tifffile.imwrite(stack / f"z{k:04d}.tif", plane, photometric="minisblack")
    files = sorted(stack.iterdir())
    return {"OME-TIFF": {"file": ome, "read_options": {}, "library": {"tifffile.imread": lambda: tifffile.imread(ome)}},
            "numbered 2D TIFFs (128 files)": {"file": stack, "read_options": {},
                                              "library": {"tifffile.imread(files)": lambda: tifffile.imread(files)}}}


def _median_seconds(fn, repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return times


def run(repeats: int) -> dict:
    from tools.volray_dev import load_extension

    load_extension()
    from volray.addon.io.formats import read_volume

    data = _volume()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        cases = {**_nifti_cases(folder, data), **_dicom_case(folder, data), **_tiff_cases(folder, data)}
        for name, case in cases.items():
            ours, theirs = [], {label: [] for label in case["library"]}
            read_volume(case["file"], **case["read_options"])  # warm-up: imports, page cache
            for _ in range(repeats):  # alternate, so a change of load hits both alike
                ours += _median_seconds(lambda c=case: read_volume(c["file"], **c["read_options"]), 1)
                for label, fn in case["library"].items():
                    theirs[label] += _median_seconds(fn, 1)
            first = next(iter(case["library"]))
            row = {"volray_s": statistics.median(ours), "library": first,
                   "library_s": statistics.median(theirs[first])}
            row["ratio"] = row["volray_s"] / row["library_s"]
            row["others"] = {label: statistics.median(t) for label, t in theirs.items() if label != first}
            results[name] = row
            print(f"{name:32s} VolRay {row['volray_s'] * 1e3:8.1f} ms   {first:26s} {row['library_s'] * 1e3:8.1f} ms"
                  f"   ratio {row['ratio']:.2f}", flush=True)
    return results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.bench.import_formats", description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--out", default=str(ROOT / "docs" / "bench" / "import_formats.json"))
    args = parser.parse_args(argv)
    import nibabel
    import pydicom
    import tifffile

    results = run(args.repeats)
    report = {"command": "./volray python -m tools.bench.import_formats", "shape_zyx": list(SHAPE),
              "repeats": args.repeats, "statistic": "median wall seconds, warm page cache",
              "python": platform.python_version(), "numpy": np.__version__, "nibabel": nibabel.__version__,
              "pydicom": pydicom.__version__, "tifffile": tifffile.__version__, "machine": platform.machine(),
              "target_ratio": 1.5, "cases": results}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0 if all(r["ratio"] <= 1.5 for r in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
