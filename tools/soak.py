"""Soak run (issue 9, item 2): register/unregister cycles and hundreds of rendered frames in one bpy process.

    .venv/bin/python -m tools.soak                     # 50 cycles, 200 steady frames, 200 churn frames
    .venv/bin/python -m tools.soak --cycles 10 --frames 40

Measured after every cycle or frame: the process RSS (``VmRSS``), Python's tracked-object count, the live
``gpu.types`` objects (textures, shaders, uniform buffers, frame buffers) reachable from Python, the session's
``resources.stats()`` and the number of ``bpy.app.handlers`` entries. Three phases:

* ``cycles``: register, render one frame, unregister; after unregister nothing of VolRay may remain;
* ``steady``: one registered extension, frames rendered through ``bpy.ops.render.render`` with the VOLRAY engine
  (64x64), the TF changed every few frames and the render mode now and then (the caches fill, then stay put);
* ``churn``: as steady, plus the volume file replaced on disk (a data reload) and the object deleted and another
  made every few frames: textures of data nothing draws any more must leave the cache.

Prints a table, writes ``out/bench/soak.json`` and exits 1 when a bound below is broken. The same functions run,
smaller, in ``tests/blender/test_lifecycle.py``.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import bpy  # noqa: E402 (after the path setup above, like every import below)

from tools.volray_dev import registered_extension, unregister_extension  # noqa: E402
from volray.addon.io import tf_json  # noqa: E402

#: Bounds the soak (and the test) hold VolRay to.
RSS_GROWTH_MIB = 30.0  # after warm-up, over the steady frames
CYCLE_RSS_GROWTH_MIB = 30.0  # over all register/unregister cycles, after the first
GPU_TYPES = ("GPUTexture", "GPUShader", "GPUUniformBuf", "GPUFrameBuffer")
MODES = ("composite", "mip", "average")
VOLUME_SHAPE = (48, 48, 48)  # float32: 432 KiB of texture, so a leaked volume shows in RSS too


def rss_mib() -> float:
    """Resident set size of this process in MiB (Linux ``/proc/self/status``; else the peak from ``resource``)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def gpu_objects() -> dict:
    """Live ``gpu.types`` objects reachable from Python, by type name.

    They are not tracked by the garbage collector, and CPython untracks dicts and tuples that hold only untracked
    objects (a shader cache ``{('composite', ()): GPUShader}`` is one), so the walk starts at every tracked object
    and also descends into untracked containers; objects are deduplicated by identity.
    """
    import gpu

    types = tuple(getattr(gpu.types, name) for name in GPU_TYPES)
    containers = (dict, tuple, list, set, frozenset)
    gc.collect()
    found, visited = {}, set()
    stack = gc.get_objects()
    while stack:
        for ref in gc.get_referents(stack.pop()):
            if isinstance(ref, types):
                found[id(ref)] = type(ref).__name__
            elif isinstance(ref, containers) and not gc.is_tracked(ref) and id(ref) not in visited:
                visited.add(id(ref))
                stack.append(ref)
    counts = Counter(found.values())
    return {name: counts.get(name, 0) for name in GPU_TYPES}


def _session():
    """The loaded extension's session, or None before the package was imported (nothing to count then)."""
    module = sys.modules.get("volray.addon.blender.session")
    return None if module is None else module.current()


def handler_counts() -> dict:
    """Entries in all ``bpy.app.handlers`` lists, VolRay's among them, and whether its viewport overlay is on.

    VolRay's app handlers are counted in Blender's lists (by the module that defined them), not in the session's
    own records, so a handler the session lost track of still shows. The overlay is the session's draw handler.
    The total is informative only: Blender's own ``pose_library`` add-on appends a load_pre and a load_post handler
    on every ``read_factory_settings`` (bpy 5.0 and 5.3), so it grows with file resets whatever VolRay does.
    """
    lists = [getattr(bpy.app.handlers, name) for name in dir(bpy.app.handlers)
             if not name.startswith("_") and isinstance(getattr(bpy.app.handlers, name), list)]
    volray = sum(1 for handlers in lists for fn in handlers if getattr(fn, "__module__", "").startswith("volray"))
    session = _session()
    overlay = session.handlers.counts()["draw"] if session is not None else 0
    return {"total": sum(len(h) for h in lists), "volray": volray, "overlay": overlay}


def cache_stats() -> dict:
    session = _session()
    if session is None:
        return {"volumes": 0, "luts": 0, "tables": 0, "shaders": 0, "volume_bytes": 0, "data": 0}
    resources = session.resources
    return {**resources.stats(), "data": len(resources.data_cache)}  # data: the CPU arrays (DataCache)


def measure(phase: str, step: int, seconds: float = 0.0, error: str = "") -> dict:
    row = {"phase": phase, "step": step, "rss_mib": round(rss_mib(), 2), "py_objects": len(gc.get_objects())}
    row.update(gpu_objects())
    row.update({f"cache_{k}": v for k, v in cache_stats().items()})
    row.update({f"handlers_{k}": v for k, v in handler_counts().items()})
    row.update(seconds=round(seconds, 4), error=error)
    return row


# -- the scene --------------------------------------------------------------------------------------------------


def volume_array(seed: int = 0) -> np.ndarray:
    """A smooth blob (float32, [z, y, x]); ``seed`` moves it so a reload changes the data."""
    nz, ny, nx = VOLUME_SHAPE
    z, y, x = np.meshgrid(np.linspace(-1, 1, nz), np.linspace(-1, 1, ny), np.linspace(-1, 1, nx), indexing="ij")
    shift = 0.1 * np.sin(seed)
    return np.clip(1.0 - np.sqrt((x - shift) ** 2 + y**2 + z**2), 0.0, 1.0).astype(np.float32)


def write_volume(folder: Path, name: str = "blob", seed: int = 0) -> Path:
    """A detached NRRD; rewritten through a temporary file and a rename, as editors and exporters save."""
    nz, ny, nx = VOLUME_SHAPE
    raw = folder / f"{name}.raw"
    tmp = folder / f".{name}.raw.tmp"
    tmp.write_bytes(volume_array(seed).astype("<f4").tobytes())
    os.replace(tmp, raw)
    header = folder / f"{name}.nhdr"
    header.write_text(f"NRRD0004\ntype: float\ndimension: 3\nsizes: {nx} {ny} {nz}\nspacings: 0.05 0.05 0.05\n"
                      f"endian: little\nencoding: raw\ndata file: {raw.name}\n")
    return header


def tf_text(k: int) -> str:
    """The k-th of an unbounded family of TFs (a new content hash for every k)."""
    from volray.addon.core import transfer_function as tfm

    tf = tfm.TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (0.4, 0.0), (1.0, 0.5 + 0.001 * k)),
                              colormap=("viridis", "magma", "grayscale")[k % 3], ref_length=0.2, ref_unit="world")
    return tf_json.to_json(tf)


def build_scene(folder: Path, size: int = 64):
    """Empty file with one VolRay object and a camera looking at it; returns the object."""
    from mathutils import Vector

    from volray.addon.blender import objects

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    obj = objects.create_volume_object(scene.collection, "Blob", str(write_volume(folder)), {}, tf_json=tf_text(0))
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    cam.location = (4.0, -4.0, 3.5)
    cam.rotation_euler = (Vector((1.2, 1.2, 1.2)) - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.render.engine = "VOLRAY"
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    return obj


def render() -> tuple[float, str]:
    """One frame through the engine; (seconds, error message or '')."""
    from volray.addon.blender import session

    start = time.perf_counter()
    try:
        bpy.ops.render.render()
    except RuntimeError as exc:
        return time.perf_counter() - start, str(exc)
    return time.perf_counter() - start, "; ".join(session.current().last_render.errors)


# -- phases -----------------------------------------------------------------------------------------------------


def register_cycles(count: int, folder: Path, render_each: bool = True) -> list[dict]:
    """``count`` times: register, (render a frame,) unregister; measured after each unregister."""
    unregister_extension()
    rows = [measure("cycles", 0)]
    for cycle in range(1, count + 1):
        registered_extension()
        seconds, error = 0.0, ""
        if render_each:
            if cycle == 1 or bpy.data.objects.get("Blob") is None:
                build_scene(folder)
            bpy.context.scene.render.engine = "VOLRAY"
            seconds, error = render()
        unregister_extension()
        rows.append(measure("cycles", cycle, seconds, error))
    registered_extension()
    return rows


def render_frames(count: int, folder: Path, phase: str = "steady", tf_every: int = 2, mode_every: int = 25,
                  reload_every: int = 0, replace_every: int = 0, measure_every: int = 5) -> list[dict]:
    """``count`` frames with TF / mode changes; ``churn`` adds file reloads and object replacement.

    Every frame has a new TF every ``tf_every`` frames (each a new content hash, so the bounded caches must evict)
    and cycles the mode; a row is measured every ``measure_every`` frames (a measurement walks every Python object,
    about 0.2 s, far longer than a 64x64 frame) and after any frame that failed.
    """
    from volray.addon.blender import objects

    registered_extension()
    obj = build_scene(folder)
    rows = []
    made = 0
    mode, name = MODES[0], "blob"
    for frame in range(1, count + 1):
        if reload_every and frame % reload_every == 0:
            write_volume(folder, name=name, seed=frame)  # the drawn file rewritten (new content, mtime): a reload
        if replace_every and frame % replace_every == 0:
            made += 1
            name = f"other{made}"
            path = write_volume(folder, name=name, seed=frame)
            bpy.data.objects.remove(obj)  # the object is deleted; another volume is drawn from now on
            obj = objects.create_volume_object(bpy.context.scene.collection, "Blob", str(path), {},
                                               tf_json=tf_text(frame), mode=mode)
        if tf_every and frame % tf_every == 0:
            obj.volray.tf_json = tf_text(frame // tf_every)
        if mode_every and frame % mode_every == 0:
            mode = obj.volray.mode = MODES[(frame // mode_every) % len(MODES)]
        seconds, error = render()
        if frame % measure_every == 0 or frame == 1 or error:
            rows.append(measure(phase, frame, seconds, error))
    return rows


# -- bounds -----------------------------------------------------------------------------------------------------


def growth(rows: list[dict], key: str, warmup: int) -> float:
    """Largest value after warm-up minus the value at the end of warm-up."""
    after = [r[key] for r in rows if r["step"] >= warmup]
    return max(after) - after[0] if after else 0.0


def check_cycles(rows: list[dict]) -> list[str]:
    base = rows[0]
    problems = []
    for row in rows[1:]:
        if row["error"]:
            problems.append(f"cycle {row['step']}: render error {row['error']}")
        leftovers = {k: row[k] for k in (*GPU_TYPES, "cache_volumes", "cache_luts", "cache_tables", "cache_shaders",
                                         "cache_data", "handlers_volray", "handlers_overlay") if row[k]}
        if leftovers:
            problems.append(f"cycle {row['step']}: left after unregister: {leftovers}")
    if base["handlers_volray"] or base["handlers_overlay"]:
        problems.append("VolRay handlers before the first cycle: the baseline is not clean")
    rss = growth(rows, "rss_mib", 1)
    if rss > CYCLE_RSS_GROWTH_MIB:
        problems.append(f"RSS grew {rss:.1f} MiB over the cycles (bound {CYCLE_RSS_GROWTH_MIB})")
    return problems


def check_frames(rows: list[dict], warmup: int, rss_bound: float = RSS_GROWTH_MIB) -> list[str]:
    problems = [f"frame {r['step']}: {r['error']}" for r in rows if r["error"]]
    for key in (*GPU_TYPES, "cache_volumes", "cache_luts", "cache_tables", "cache_shaders", "cache_volume_bytes",
                "cache_data", "handlers_volray", "handlers_overlay"):
        grew = growth(rows, key, warmup)
        if grew > 0:
            problems.append(f"{key} grew by {grew} after frame {warmup}")
    rss = growth(rows, "rss_mib", warmup)
    if rss > rss_bound:
        problems.append(f"RSS grew {rss:.1f} MiB after frame {warmup} (bound {rss_bound})")
    return problems


COLUMNS = ("phase", "step", "rss_mib", "py_objects", *GPU_TYPES, "cache_volumes", "cache_luts", "cache_tables",
           "cache_shaders", "cache_volume_bytes", "cache_data", "handlers_total", "handlers_volray", "seconds")
HEADINGS = ("phase", "step", "RSS MiB", "py objs", "tex", "shader", "ubo", "fbo", "c.vol", "c.lut", "c.tab", "c.shd",
            "vol bytes", "c.data", "hand", "h.vr", "s")


def print_table(rows: list[dict], every: int) -> None:
    print(" ".join(f"{h:>9}" for h in HEADINGS))
    for i, row in enumerate(rows):
        if i % every == 0 or i == len(rows) - 1:
            print(" ".join(f"{row[c]:>9}" for c in COLUMNS))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.soak", description=__doc__.split("\n\n")[0])
    parser.add_argument("--cycles", type=int, default=50, help="register/unregister cycles (default 50)")
    parser.add_argument("--frames", type=int, default=200, help="frames per frame phase (default 200)")
    parser.add_argument("--warmup", type=int, default=100, help="frames before growth is measured (default 100; "
                        "the caches fill by then: 8 TFs per mode at one change per 2 frames, 3 modes in 75 frames)")
    parser.add_argument("--json", default=str(ROOT / "out" / "bench" / "soak.json"), help="results file")
    args = parser.parse_args(argv)
    results = {"bounds": {"rss_growth_mib": RSS_GROWTH_MIB, "cycle_rss_growth_mib": CYCLE_RSS_GROWTH_MIB,
                          "gpu_objects": "constant after warm-up", "warmup_frames": args.warmup},
               "blender": bpy.app.version_string}
    problems = {}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        registered_extension()
        cycles = register_cycles(args.cycles, folder)
        print_table(cycles, max(1, args.cycles // 10))
        problems["cycles"] = check_cycles(cycles)
        steady = render_frames(args.frames, folder, "steady")
        print_table(steady, max(1, args.frames // 10))
        problems["steady"] = check_frames(steady, args.warmup)
        churn = render_frames(args.frames, folder, "churn", reload_every=10, replace_every=50)
        print_table(churn, max(1, args.frames // 10))
        problems["churn"] = check_frames(churn, args.warmup)
    results.update(rows=cycles + steady + churn, problems=problems, summary={
        "cycles_rss_growth_mib": round(growth(cycles, "rss_mib", 1), 2),
        "steady_rss_growth_mib": round(growth(steady, "rss_mib", args.warmup), 2),
        "churn_rss_growth_mib": round(growth(churn, "rss_mib", args.warmup), 2),
        "steady_gpu_objects_end": {k: steady[-1][k] for k in GPU_TYPES},
        "churn_gpu_objects_end": {k: churn[-1][k] for k in GPU_TYPES},
        "churn_cache_volumes_end": churn[-1]["cache_volumes"],
        "median_frame_seconds": float(np.median([r["seconds"] for r in steady])),
    })
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(results, indent=1))
    for phase, found in problems.items():
        print(f"{phase}: {'within bounds' if not found else 'BOUND BROKEN: ' + '; '.join(found)}")
    print(f"summary: {json.dumps(results['summary'])}")
    print(f"wrote {args.json}")
    return 1 if any(problems.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
