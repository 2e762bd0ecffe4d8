"""Preparation time and peak memory against volume size, with the numpy baseline measured in the same run.

    ./volray python -m tools.bench.large_volumes [--sizes-mib 64,256,512,1024,2048,4096] [--render 512,4096]

Volumes are uint8 smooth waves written once under ``/tmp/volray_large`` (never into the checkout). Each
measurement runs in a fresh subprocess and reads its own peak resident memory (``ru_maxrss``):

* ``baseline``: ``np.fromfile`` then ``astype(np.float32)`` (one numpy pass reading and converting the data);
* ``prepare``: ``core.streaming.prepare_volume`` over the memory-mapped file (statistics, storage plan, macro grid,
  the pyramid) plus the float32 staging of every upload brick (``staging_float32``), as the renderer makes them;
* ``render`` (the sizes in ``--render``): ``./volray render FILE --shape ... --dtype u8 --size 256x256`` under
  ``/usr/bin/time -v``, its wall time, peak memory and the "data+upload+tables" time it reports;
* ``preview``: the largest size's cached pyramid level for a 64 Mi-texel budget, uploaded and drawn at 256x256;
* ``fixed_render_1mib``: the render of a 1 MiB volume, the process's fixed cost (bpy, the extension, Mesa).

Results go to ``docs/bench/large_volumes.json`` and a plot to ``docs/bench/large_volumes.png``.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DATA = Path("/tmp/volray_large")
MIB = 1 << 20
_SHAPES = {1: (128, 128, 64), 64: (512, 512, 256), 256: (1024, 512, 512), 512: (1024, 1024, 512),
           1024: (1024, 1024, 1024), 2048: (2048, 1024, 1024), 4096: (2048, 2048, 1024)}  # x, y, z

_GENERATE = """
import sys, numpy as np
nx, ny, nz = map(int, sys.argv[1:4]); path = sys.argv[4]
x = np.arange(nx, dtype=np.float32); y = np.arange(ny, dtype=np.float32)
plane = np.sin(x * (6 * np.pi / nx))[None, :] * np.cos(y * (4 * np.pi / ny))[:, None]
with open(path, "wb") as f:
    for z in range(nz):
        v = 127.5 + 127.0 * (0.6 * plane + 0.4 * np.sin(z * (4 * np.pi / nz) + x[None, :] * 0.01)
                             * np.cos(y[:, None] * 0.013))
        f.write(np.clip(v, 0, 255).astype(np.uint8).tobytes())
"""

_BASELINE = """
import json, resource, sys, time, numpy as np
t = time.perf_counter(); a = np.fromfile(sys.argv[1], np.uint8).astype(np.float32); seconds = time.perf_counter() - t
print(json.dumps({"seconds": seconds, "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""

_PREPARE = """
import json, resource, sys, time, numpy as np
from tools import volray_dev  # noqa: F401  (the checkout as the ``volray`` package)
from volray.addon.core import bricking, streaming, texture_formats
nx, ny, nz = map(int, sys.argv[2:5])
start_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
array = np.memmap(sys.argv[1], np.uint8, "r", shape=(nz, ny, nx))
t = time.perf_counter()
prepared = streaming.prepare_volume(array, pyramid=True)
pass_seconds = time.perf_counter() - t
cap = streaming.STAGING_BYTES // 4
bricks = bricking.plan_bricks(array.shape, 1, 2048, cap, bricking.brick_overlap(0.5))
out = np.empty(cap, np.float32)
for brick in bricks:  # the float copy of every upload, one brick at a time (the GPU upload itself apart)
    block = array[brick.slices()]
    texture_formats.staging_float32(block, prepared.plan, out=out[: block.size])
    streaming.release_pages(array)
seconds = time.perf_counter() - t
print(json.dumps({"seconds": seconds, "pass_seconds": pass_seconds, "bricks": len(bricks),
                  "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "start_mib": start_mib}))
"""


def volume_file(mib: int) -> tuple:
    nx, ny, nz = _SHAPES[mib]
    path = DATA / f"waves_{nx}x{ny}x{nz}_uint8.raw"
    if not path.is_file() or path.stat().st_size != nx * ny * nz:
        DATA.mkdir(parents=True, exist_ok=True)
        subprocess.run([sys.executable, "-c", _GENERATE, str(nx), str(ny), str(nz), str(path)], check=True)
    return path, (nx, ny, nz)


def _json_run(code: str, *args) -> dict:
    done = subprocess.run([sys.executable, "-c", code, *map(str, args)], cwd=ROOT, capture_output=True, text=True)
    if done.returncode:
        raise RuntimeError(f"measurement failed ({done.returncode}):\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def measure_render(path: Path, shape) -> dict:
    out = DATA / "out"
    out.mkdir(exist_ok=True)
    for old in out.glob("*.exr"):
        old.unlink()
    command = ["/usr/bin/time", "-v", str(ROOT / "volray"), "render", str(path), "--shape", ",".join(map(str, shape)),
               "--dtype", "u8", "--size", "256x256", "--step", "0.5", "--out", str(out / "frame_####.exr")]
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    text = done.stdout + done.stderr
    peak = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", text).group(1)) / 1024
    wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (?:(\d+):)?(\d+):([\d.]+)", text)
    data = re.search(r"data\+upload\+tables in all frames ([\d.]+) s", text)
    raycast = re.search(r"ray casting ([\d.]+) s\)", text)
    return {"exit_status": done.returncode, "peak_mib": peak,
            "wall_seconds": int(wall.group(1) or 0) * 3600 + int(wall.group(2)) * 60 + float(wall.group(3)),
            "data_upload_tables_seconds": float(data.group(1)) if data else None,
            "raycast_seconds": float(raycast.group(1)) if raycast else None}


_PREVIEW = """
import json, sys, time, numpy as np
argv = list(sys.argv)  # bpy rewrites sys.argv
from tools.volray_dev import registered_extension
registered_extension()
sys.path.insert(0, "tests/support")
from gpu_harness import run_on_gpu
from scenes import camera
from volray.addon.core.transfer_function import preset
from volray.addon.io.data_cache import file_key
from volray.addon.render import draw_items, preparation, raycast
from volray.addon.render.params import MarchSettings
from volray.addon.render.resource_cache import ResourceCache
nx, ny, nz = map(int, argv[2:5])
from volray.addon.batch.args import build_parser
from volray.addon.batch.job import _read_options
from pathlib import Path
parsed = build_parser().parse_args([argv[1], "--shape", f"{nx},{ny},{nz}", "--dtype", "u8"])
key = file_key(argv[1], _read_options(parsed, Path(argv[1]))) + ((),)
def job():
    t = time.perf_counter()
    level = preparation.preview_level(key, (nz, ny, nx), int(argv[5]), ResourceCache())
    array = np.asarray(level.array)
    view, proj = camera("outside")
    tf = preset("grayscale_ramp", domain=(0.0, 255.0))
    items = draw_items.prepare_items(array, np.eye(4), tf, step_world=1.0 / max(array.shape) * 0.5,
                                     voxel_size=1.0 / max(array.shape))
    frame = raycast.render_frame(items, view, proj, 256, 256, MarchSettings(0.5 / max(array.shape)))
    return {"seconds": time.perf_counter() - t, "factor": level.factor, "level_shape_zyx": list(array.shape),
            "visible": float(frame.color[..., 3].max())}
print(json.dumps(run_on_gpu(job)))
"""


def measure_preview(path: Path, shape, max_texels: int) -> dict:
    """The viewport's first image: the cached level for ``max_texels`` read, uploaded and drawn (a fresh process,
    so nothing is in memory but the file's pages in the kernel's cache)."""
    return dict(_json_run(_PREVIEW, path, *shape, max_texels), max_texels=max_texels)


def plot(results: list, target: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = [r["array_mib"] for r in results]
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    left.plot(sizes, [r["baseline"]["seconds"] for r in results], "o-", label="numpy fromfile + astype(float32)")
    left.plot(sizes, [r["prepare"]["seconds"] for r in results], "s-", label="VolRay preparation (streaming)")
    left.plot(sizes, [2 * r["baseline"]["seconds"] for r in results], ":", label="2x baseline")
    right.plot(sizes, [r["baseline"]["peak_mib"] for r in results], "o-", label="numpy baseline")
    right.plot(sizes, [r["prepare"]["peak_mib"] for r in results], "s-", label="VolRay preparation")
    right.plot(sizes, [1.5 * s for s in sizes], ":", label="1.5x the array")
    rendered = [r for r in results if "render" in r]
    right.plot([r["array_mib"] for r in rendered], [r["render"]["peak_mib"] for r in rendered], "^",
               label="./volray render (whole process)")
    for axis, label in ((left, "seconds"), (right, "peak resident MiB")):
        axis.set_xscale("log", base=2)
        axis.set_yscale("log")
        axis.set_xlabel("volume (MiB, uint8)")
        axis.set_ylabel(label)
        axis.legend(fontsize=7)
        axis.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(target, dpi=110)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes-mib", default="64,256,512,1024,2048,4096")
    parser.add_argument("--render", default="512,4096", help="sizes also rendered through ./volray render")
    parser.add_argument("--out", default=str(ROOT / "docs" / "bench" / "large_volumes.json"))
    args = parser.parse_args(argv)
    render_sizes = {int(s) for s in args.render.split(",") if s}
    results = []
    for mib in (int(s) for s in args.sizes_mib.split(",")):
        path, shape = volume_file(mib)
        row = {"array_mib": mib, "shape_xyz": list(shape),
               "baseline": _json_run(_BASELINE, path), "prepare": _json_run(_PREPARE, path, *shape)}
        if mib in render_sizes:
            row["render"] = measure_render(path, shape)
        print(json.dumps(row), flush=True)
        results.append(row)
    fixed = measure_render(*volume_file(1))  # the process's own cost: bpy, extension, GL, one tiny volume
    largest = max(results, key=lambda r: r["array_mib"])
    path, shape = volume_file(largest["array_mib"])
    preview = measure_preview(path, shape, min(64 << 20, largest["array_mib"] * MIB // 8))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": "2 cores, 24 GiB, Mesa llvmpipe", "fixed_render_1mib": fixed,
                               "results": results,
                               "preview": dict(preview, array_mib=largest["array_mib"])}, indent=1) + "\n")
    plot(results, out.with_suffix(".png"))
    print(json.dumps(preview))
    return 0


if __name__ == "__main__":
    sys.exit(main())
