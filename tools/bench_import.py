"""Benchmark VolRay's volume readers against plain numpy / OpenVDB baselines (a script, not a test).

Cases: a 256^3 uint8 raw, the same gzip-compressed, a 512^3 uint16 raw and a 256^3 float VDB. Every method runs
in its own subprocess (so peak memory is its own): three timed repetitions, the median reported, plus

* ``rss_peak_mib``: the process's peak resident set during the runs minus its resident set just before them
  (after imports; the kernel's high-water mark is reset there through ``/proc/self/clear_refs``), i.e. what
  reading costs in memory, including the file pages a memory map touches;
* ``heap_peak_mib``: ``tracemalloc``'s peak for the first run (numpy arrays and Python objects; not OpenVDB's
  C++ allocations and not memory-mapped pages).

Files are read from the page cache (they were just written): these are warm-cache numbers. Generated data live
in a temporary folder that is deleted at the end. Results go to ``out/bench/import.json`` and a table.

Usage: ``.venv/bin/python tools/bench_import.py``
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REPEATS = 3

# case -> (file name, methods)
CASES = {
    "raw u8 256^3": ("u8_256.raw", ["np.fromfile", "read_raw mmap", "read_raw mmap + touch", "read_raw copy",
                                    "import_raw operator", "import_raw operator + touch"]),
    "raw.gz u8 256^3": ("u8_256.raw.gz", ["gzip.decompress + frombuffer", "read_raw gzip"]),
    "raw u16 512^3": ("u16_512.raw", ["np.fromfile", "read_raw mmap", "read_raw mmap + touch", "read_raw copy",
                                      "import_raw operator", "import_raw operator + touch"]),
    "raw u16 512^3 BE": ("u16_512_be.raw", ["np.fromfile + astype native", "read_raw (swap in place)"]),
    "vdb f32 256^3": ("f32_256.vdb", ["copyToArray [i,j,k]", "copyToArray + transpose", "read_vdb"]),
}
SHAPES = {"u8_256": ((256, 256, 256), "uint8"), "u16_512": ((512, 512, 512), "uint16"), "f32_256": ((256,) * 3, "f4")}


def _status_mib(field: str) -> float:
    """``VmRSS`` / ``VmHWM`` of this process in MiB (``ru_maxrss`` survives exec on Linux, so it is not used)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024
    raise RuntimeError(f"no {field} in /proc/self/status")


def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")  # 5: reset the peak RSS to the current RSS
        return True
    except OSError:
        return False


def _openvdb():
    try:
        import openvdb
    except ImportError:
        import bpy

        bpy.utils.expose_bundled_modules()
        import openvdb
    return openvdb


def _method(name: str, path: Path):
    """A zero-argument callable performing one read with ``name``; everything it needs is imported here."""
    import numpy as np

    sys.path.insert(0, str(ROOT))
    from volray.addon.io import raw, vdb

    key = path.name.split(".")[0].removesuffix("_be")
    (nx, ny, nz), dtype = SHAPES[key]
    options = raw.RawOptions(shape=(nx, ny, nz), dtype=dtype)
    if name == "np.fromfile + astype native":
        return lambda: np.fromfile(path, dtype=">u2").astype(np.uint16).reshape(nz, ny, nx)
    if name == "read_raw (swap in place)":
        return lambda: raw.read_raw(path, raw.RawOptions(shape=(nx, ny, nz), dtype=dtype, byte_order="big")).array
    if name == "np.fromfile":
        return lambda: np.fromfile(path, dtype=dtype).reshape(nz, ny, nx)
    if name == "read_raw mmap":
        return lambda: raw.read_raw(path, options).array
    if name == "read_raw mmap + touch":
        # A memory map costs nothing until the data are used; the max() makes every page resident.
        return lambda: raw.read_raw(path, options).array.max()
    if name == "read_raw copy":
        return lambda: raw.read_raw(path, options, mmap=False).array
    if name.startswith("import_raw operator"):
        return _operator_method(path, (nx, ny, nz), dtype, touch=name.endswith("touch"))
    if name == "gzip.decompress + frombuffer":
        return lambda: np.frombuffer(gzip.decompress(path.read_bytes()), dtype=dtype).reshape(nz, ny, nx)
    if name == "read_raw gzip":
        return lambda: raw.read_raw(path, options).array
    openvdb = _openvdb()
    vdb.import_openvdb()

    def dense_ijk():
        grid = openvdb.read(str(path), "density")
        lo, hi = grid.evalActiveVoxelBoundingBox()
        out = np.empty(tuple(b - a + 1 for a, b in zip(lo, hi, strict=True)), dtype=np.float32)
        grid.copyToArray(out, ijk=lo)
        return out

    if name == "copyToArray [i,j,k]":
        return dense_ijk
    if name == "copyToArray + transpose":
        return lambda: np.ascontiguousarray(dense_ijk().transpose(2, 1, 0))
    if name == "read_vdb":
        return lambda: vdb.read_vdb(path).array
    raise ValueError(f"unknown method {name!r}")


def _operator_method(path: Path, shape_xyz, dtype, touch: bool):
    """The whole File > Import path: bpy.ops.volray.import_raw (read, NaN check, box object), cache emptied first."""
    import bpy
    import numpy as np

    from tools.volray_dev import registered_extension

    registered_extension()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    from volray.addon.blender import scene_volumes, session

    def run():
        for obj in list(bpy.data.objects):  # the previous repetition's object and mesh
            mesh = obj.data
            bpy.data.objects.remove(obj)
            bpy.data.meshes.remove(mesh)
        session.current().resources.free_all()  # a cold data cache: the file is read again
        result = bpy.ops.volray.import_raw(filepath=str(path), shape=shape_xyz, dtype={"uint8": "u8"}.get(dtype, "u16"))
        assert result == {"FINISHED"}, result
        if touch:  # what the first draw does with the memory map: every page resident
            obj = bpy.context.active_object
            return scene_volumes.load_object(obj, np.eye(4)).volume.array.max()
        return result

    return run


def worker(name: str, path: Path) -> dict:
    run = _method(name, path)
    reset = _reset_peak()
    rss_before = _status_mib("VmRSS")
    times = []
    heap_peak = None
    for repeat in range(REPEATS):
        if repeat == 0:
            tracemalloc.start()
        start = time.perf_counter()
        result = run()
        times.append(time.perf_counter() - start)
        if repeat == 0:
            heap_peak = tracemalloc.get_traced_memory()[1] / 2**20
            tracemalloc.stop()
        del result
    peak = _status_mib("VmHWM")
    return {
        "median_s": statistics.median(times),
        "times_s": times,
        "rss_peak_mib": peak - rss_before,
        # Without the reset, an import that peaked higher than the reads would hide their peak.
        "rss_peak_reset": reset,
        "heap_peak_mib": heap_peak,
    }


def make_data(folder: Path) -> None:
    import numpy as np

    for key, ((nx, ny, nz), dtype) in SHAPES.items():
        # Cheap deterministic content that is neither constant nor trivially compressible.
        values = (np.arange(nx * ny * nz, dtype=np.uint64) * 2654435761 % 65521).astype(np.float64)
        if key == "f32_256":
            openvdb = _openvdb()
            grid = openvdb.FloatGrid()
            grid.name = "density"
            dense = (values.reshape(nx, ny, nz) / 65521 + 0.01).astype(np.float32)  # all active: > background
            grid.copyFromArray(dense)
            openvdb.write(str(folder / f"{key}.vdb"), grid)
            continue
        data = (values % np.iinfo(dtype).max).astype(dtype).tobytes()
        (folder / f"{key}.raw").write_bytes(data)
        if key == "u16_512":
            (folder / f"{key}_be.raw").write_bytes((values % np.iinfo(dtype).max).astype(">u2").tobytes())
        if key == "u8_256":
            (folder / f"{key}.raw.gz").write_bytes(gzip.compress(data, compresslevel=6))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worker", nargs=2, metavar=("METHOD", "PATH"), help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "bench" / "import.json")
    parser.add_argument("--cases", default="", help="run only the cases whose name contains this text")
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker[0], Path(args.worker[1]))))
        return

    results = []
    with tempfile.TemporaryDirectory(prefix="volray_bench_") as tmp:
        folder = Path(tmp)
        make_data(folder)
        for case, (filename, methods) in CASES.items():
            if args.cases not in case:
                continue
            path = folder / filename
            for method in methods:
                done = subprocess.run(
                    [sys.executable, __file__, "--worker", method, str(path)],
                    capture_output=True,
                    text=True,
                    check=False,
                )
                lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
                if done.returncode != 0 or not lines:
                    raise SystemExit(f"{case} / {method} failed:\n{done.stderr[-2000:]}")
                row = {"case": case, "method": method, "file_mib": path.stat().st_size / 2**20}
                row.update(json.loads(lines[-1]))
                results.append(row)
                print(f"  {case:16} {method:30} {row['median_s'] * 1000:9.1f} ms", file=sys.stderr)
    report = {
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(), "platform": platform.platform()},
        "repeats": REPEATS,
        "note": "warm page cache; rss_peak_mib = peak RSS during the runs minus RSS before them",
        "results": results,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    print(f"\n{'case':16} {'method':30} {'file MiB':>8} {'median ms':>10} {'RSS peak MiB':>12} {'heap MiB':>9}")
    for row in results:
        print(
            f"{row['case']:16} {row['method']:30} {row['file_mib']:8.1f} {row['median_s'] * 1000:10.1f} "
            f"{row['rss_peak_mib']:12.1f} {row['heap_peak_mib']:9.1f}"
        )
    print(f"\nwritten {args.out}")


if __name__ == "__main__":
    main()
