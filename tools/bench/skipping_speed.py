"""A/B timing of the empty-space-skipping shaders: this tree's GLSL against another tree's, in one process.

Run from the repository root (needs the headless GPU context of the tests)::

    git worktree add /tmp/base HEAD    # the unmodified tree
    LP_NUM_THREADS=1 .venv/bin/python -m tools.bench.skipping_speed --base /tmp/base [--runs 9] [--size 384]

For each scene and variant every program draws its own item (the base program with the base tree's occupancy
upload; ``--alt NAME=DIR[:CELL]`` adds more ``gpu_shaders`` folders, with this tree's upload), interleaved frame
by frame, so a machine whose load changes slows all alike; the median of the timed frames is printed with the
samples, and the largest colour difference from the base image (skipping may only skip segments that contribute
nothing; the fold points of the two-level sums move with the iteration count, so float32 roundings may differ).
``LP_NUM_THREADS=1`` keeps llvmpipe on one thread: steadier on a shared machine. Scenes: ``dense`` (smooth noise,
every macro cell visible: skipping's pure overhead), ``smoke`` and ``ct`` (the benchmark's sparse scenes),
``blobs`` (six small blobs in a 192^3 box: large and sparse).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
#: Shader variants timed: name -> (mode, features). ``fetch`` is the fetch-only mode, the march's throughput limit.
VARIANTS = {"plain": ("composite", ()), "skip": ("composite", ("skipping",)),
            "skip+proxy": ("composite", ("skipping", "proxy_start")), "preint": ("composite", ("preintegrated",)),
            "preint+skip": ("composite", ("preintegrated", "skipping")), "fetch": ("fetch_only", ())}


def _scenes(names):
    sys.path.insert(0, str(ROOT / "tests" / "support"))
    from scenes import box_transform, camera, smooth_random_volume, smooth_tf, world_voxel

    from .scenes import make_scene, scene_camera

    out = {}
    for name in names:
        if name == "dense":
            array = smooth_random_volume((96, 96, 96), seed=3)
            t2w = box_transform()
            out[name] = (array, t2w, smooth_tf(), world_voxel(t2w, array.shape), lambda w, h: camera("outside"))
        elif name == "blobs":  # large and sparse: a few small blobs in a 192^3 box, most macro cells far from them
            n = 192
            z, y, x = np.meshgrid(*(np.arange(n, dtype=np.float32),) * 3, indexing="ij")
            array = np.zeros((n, n, n), np.float32)
            for cz, cy, cx in np.random.default_rng(4).uniform(20, n - 20, size=(6, 3)):
                array = np.maximum(array, np.exp(-((x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2) / 60.0) - 0.05)
            t2w = box_transform()
            out[name] = (array, t2w, smooth_tf(), world_voxel(t2w, array.shape), lambda w, h: camera("outside"))
        else:
            s = make_scene(name, quick=True)
            out[name] = (s.array, s.texture_to_world, s.tf, s.voxel_size, lambda w, h, s=s: scene_camera(s, w, h))
    return out


def _base_upload(base: Path):
    """The base tree's ``upload_occupancy`` (its texture's contents may differ from this tree's)."""
    text = (base / "addon" / "render" / "textures.py").read_text(encoding="utf-8")
    start = text.index("def upload_occupancy")
    end = text.find("\ndef ", start + 1)
    namespace = {"np": np}
    exec(text[start:end if end > 0 else len(text)], namespace)  # noqa: S102 - the bench's own checkout
    return namespace["upload_occupancy"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", type=Path, default=None)
    parser.add_argument("--alt", action="append", default=[], metavar="NAME=DIR[:CELL]",
                        help="more gpu_shaders folders to time beside (this tree's occupancy upload; CELL: its size)")
    parser.add_argument("--runs", type=int, default=9)
    parser.add_argument("--size", type=int, default=384)
    parser.add_argument("--scenes", default="dense,smoke,ct")
    parser.add_argument("--cap", type=int, default=None, help="empty_distance cap of this tree's items")
    parser.add_argument("--cell", type=int, default=None,
                        help="macro-cell size (voxels) of this tree's items (default: per volume, "
                             "core.skipping.macro_cell_for)")
    parser.add_argument("--variants", default="plain,skip,skip+proxy,preint,preint+skip",
                        help="comma-separated, of: " + ", ".join(VARIANTS))
    parser.add_argument("--json", type=Path, default=None, help="write the rows here")
    args = parser.parse_args(argv)

    sys.path.insert(0, str(ROOT))
    from tools.volray_dev import load_extension

    load_extension()
    sys.path.insert(0, str(ROOT / "tests" / "support"))
    from gpu_harness import run_on_gpu

    import volray.gpu_shaders as gs
    from volray.addon.core import skipping
    from volray.addon.core.skipping import build_macro_grid, occupancy
    from volray.addon.render import draw_items, raycast
    from volray.addon.render.params import MarchSettings

    base_upload = _base_upload(args.base) if args.base else None

    def compile_from(directory, key):
        saved = gs._DIR
        gs._DIR = directory
        try:
            import gpu

            return gpu.shader.create_from_info(gs.create_info(key))
        finally:
            gs._DIR = saved

    def job():
        rows = []
        w = h = args.size
        for name, (array, t2w, tf, voxel, cam) in _scenes(args.scenes.split(",")).items():
            view, proj = cam(w, h)
            for vname in args.variants.split(","):
                mode, feats = VARIANTS[vname]
                step = 0.5 * voxel
                settings = MarchSettings(step, early_termination=1.0)
                key = gs.shader_key(mode, feats)

                def make_item(cell, cap=None, mode=mode, feats=feats, step=step, scene=(array, t2w, tf, voxel)):
                    array, t2w, tf, voxel = scene
                    saved, draw_items.MACRO_CELL = draw_items.MACRO_CELL, cell
                    saved_cap = skipping.EMPTY_DISTANCE_CAP
                    skipping.EMPTY_DISTANCE_CAP = cap or saved_cap
                    try:
                        return draw_items.make_draw_item(array, t2w, tf, step_world=step, voxel_size=voxel,
                                                         mode=mode, features=feats)
                    finally:
                        draw_items.MACRO_CELL = saved
                        skipping.EMPTY_DISTANCE_CAP = saved_cap

                programs = {"new": compile_from(gs._DIR, key)}
                items = {"new": make_item(args.cell, args.cap)}
                if args.base:
                    programs["base"] = compile_from(args.base / "gpu_shaders", key)
                    items["base"] = make_item(8)
                    if "skipping" in feats:
                        lut = tf.bake(voxel_size=voxel)
                        items["base"].occupancy = base_upload(occupancy(build_macro_grid(array, 8), lut.table[:, 3],
                                                                        lut.domain))
                for alt in args.alt:
                    alt_name, folder = alt.split("=", 1)
                    folder, _, cell = folder.partition(":")
                    programs[alt_name] = compile_from(Path(folder), key)
                    items[alt_name] = make_item(int(cell) if cell else args.cell)
                caches = {k: raycast.FrameCache() for k in programs}
                times = {k: [] for k in programs}
                results = {}
                for run in range(args.runs + 2):
                    for k, program in programs.items():
                        gs._cache[key] = program  # render_frame takes the cached program of the variant
                        f = raycast.render_frame([items[k]], view, proj, w, h, settings, cache=caches[k])
                        if run >= 2:
                            times[k].append(f.seconds)
                        results[k] = f
                gs._cache[key] = programs["new"]  # the product's program again for whatever draws next
                row = {"scene": name, "variant": vname}
                for k in programs:
                    row[k] = (statistics.median(times[k]), results[k].total_samples)
                if "base" in results:
                    b = results["base"]
                    row["diff"] = max(float(np.abs(a.color - b.color).max()) for a in results.values())
                rows.append(row)
                print(_line(row), flush=True)
        return rows

    rows = run_on_gpu(job)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"command": "python -m tools.bench.skipping_speed " + " ".join(
            sys.argv[1:] if argv is None else argv), "size": args.size, "runs": args.runs, "rows": rows}, indent=1),
            encoding="utf-8")
    return 0


def _line(row) -> str:
    text = f"{row['scene']:6s} {row['variant']:12s}"
    for k in ["base", "new"] + [k for k in row if k not in ("base", "new", "scene", "variant", "diff")]:
        if k in row:
            text += f"  {k} {row[k][0]:.4f} s {row[k][1]:>9d}"
    if "base" in row:
        text += f"  new/base {row['new'][0] / row['base'][0]:.3f}  max |colour - base| {row['diff']:.1e}"
    return text


if __name__ == "__main__":
    raise SystemExit(main())
