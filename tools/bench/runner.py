"""``./volray bench [--quick]``: the speed-versus-error benchmark (see tools/bench/__init__.py)."""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
REQUIREMENTS = Path(__file__).resolve().parent / "requirements.txt"


#: Errors are measured on pixels [::ERROR_STRIDE, ::ERROR_STRIDE]: every pixel at every size. The certificate of
#: --max-error looks at every pixel of its frame, so a sweep judged on a quarter of them would meet a target the
#: certificate (rightly) does not (the references and the report still take a lattice).
ERROR_STRIDE = 1

def parse_args(argv):
    p = argparse.ArgumentParser(prog="volray bench", description="VolRay speed-versus-error benchmark")
    p.add_argument("--quick", action="store_true", help="small images and sweeps, one peer scene (a few minutes)")
    p.add_argument("--out", default=str(ROOT / "out" / "bench"), help="output folder (default out/bench)")
    p.add_argument("--scenes", default="", help="comma-separated subset of scenes (default: all)")
    p.add_argument("--peers", default="cycles,eevee,vtk", help="comma-separated peers, or 'none'")
    p.add_argument("--peer-scenes", default="",
                   help="scenes the peers render (default: box, ramp, ct, plus smoke in the full run)")
    p.add_argument("--peer-sizes", default="",
                   help="image sizes per peer, e.g. 'cycles=128,eevee=128' (default: every size; the Blender peers "
                        "take minutes a frame at 512 on a CPU)")
    p.add_argument("--size", type=int, default=0, help="image width and height (default 128 quick, 512 full)")
    p.add_argument("--sizes", default="", help="comma-separated image sizes measured in one run (e.g. 128,512)")
    p.add_argument("--runs", type=int, default=0, help="timed runs per setting (default 3 quick, 5 full)")
    p.add_argument("--update-readme", action="store_true",
                   help="rewrite README.md's headline table from this run and copy the CT Pareto plot to docs/")
    p.add_argument("--from-results", default="", metavar="RESULTS_JSON",
                   help="measure nothing: derive the tables of this results.json again (their code may have changed), "
                        "write them with report.md and the plots into --out (the file itself when --out is its folder)")
    return p.parse_args(argv)


def ensure_bench_packages(log=print) -> None:
    """Install tools/bench/requirements.txt into this interpreter's venv once (stamped by hash).

    numpy is constrained to the product's pin, so the benchmark never changes what the product runs on.
    """
    stamp = Path(sys.prefix) / ".volray-bench-requirements"
    want = hashlib.sha256(REQUIREMENTS.read_bytes()).hexdigest()
    if stamp.exists() and stamp.read_text().strip() == want:
        return
    log("volray bench: installing benchmark-only packages (tools/bench/requirements.txt) ...")
    import tempfile

    import numpy

    # pip constraints cannot carry extras (requirements.txt has dask[distributed]), so the pin that
    # matters, numpy's, is written to a constraints file of its own.
    with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False) as constraints:
        constraints.write(f"numpy=={numpy.__version__}\n")
    try:
        subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--disable-pip-version-check", "-r",
                        str(REQUIREMENTS), "-c", constraints.name], check=True)
    finally:
        Path(constraints.name).unlink(missing_ok=True)
    stamp.write_text(want)


def machine_info() -> dict:
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform()}


def peer_sizes(text: str, sizes) -> dict:
    """``--peer-sizes`` as ``{peer: [sizes]}`` (peers not named render every size).

    >>> peer_sizes("cycles=128,eevee=128", [128, 512])["cycles"]
    [128]
    """
    out = {}
    for item in filter(None, (t.strip() for t in text.split(","))):
        peer, size = item.split("=")
        out.setdefault(peer.strip(), []).append(int(size))
    return {peer: [s for s in sizes if s in wanted] for peer, wanted in out.items()}


def _sizes(args, quick) -> list:
    if args.sizes:
        return [int(v) for v in args.sizes.split(",") if v.strip()]
    return [args.size or (128 if quick else 512)]


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    quick = args.quick
    sizes = _sizes(args, quick)
    runs = args.runs or (3 if quick else 5)
    warmup = 1
    out = Path(args.out).resolve()
    if args.from_results:
        return rederive(Path(args.from_results), out, args.update_readme)
    (out / "cache").mkdir(parents=True, exist_ok=True)
    (out / "peers").mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("VOLRAY_BENCH_CACHE", str(out / "cache"))  # real data (tools/bench/real_data.py)
    log_file = open(out / "bench.log", "w", encoding="utf-8")

    def log(msg):
        print(msg, flush=True)
        log_file.write(msg + "\n")
        log_file.flush()

    wall = time.perf_counter()
    load_start = os.getloadavg()
    ensure_bench_packages(log)
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from . import max_error, methods, report
    from .references import reference_image
    from .scenes import DEFAULT_SCENES, make_scene

    names = [s for s in (args.scenes.split(",") if args.scenes else DEFAULT_SCENES) if s]
    peer_names = [] if args.peers == "none" else [p for p in args.peers.split(",") if p]
    peer_scenes = [s for s in (args.peer_scenes.split(",") if args.peer_scenes else
                               (["box", "ramp", "ct"] if quick else ["box", "ramp", "ct", "smoke"])) if s in names]
    scenes = {n: make_scene(n, quick) for n in names}

    # 1. References (CPU, float64, cached), before any GPU work so timings are not disturbed.
    refs = {}
    for size in sizes:
        for n, scene in scenes.items():
            refs[n, size] = reference_image(scene, quick, size, size, ERROR_STRIDE, out / "cache", log=log)
            info = refs[n, size][1]
            log(f"reference {n} {size}x{size}: {info.get('seconds', 0):.1f} s{' (cached)' if info['cached'] else ''}, "
                f"max change {info['max_change']:.2e}")

    # 2. VolRay on the GPU (Blender's gpu module inside a render engine's GPU context).
    import bpy

    from tools.volray_dev import gpu_bench_session

    run_on_gpu = gpu_bench_session()
    gl = run_on_gpu(lambda: __import__("gpu").platform.renderer_get())
    machine = machine_info()
    machine.update({"gl_renderer": gl, "blender": bpy.app.version_string})
    machine["summary"] = f"{machine['cpu']} ({machine['cores']} cores), OpenGL {gl}, Blender {bpy.app.version_string}"
    drift_scene = scenes.get("ct") or next(iter(scenes.values()))
    drift = {"scene": drift_scene.name, "size": sizes[-1], "before": run_on_gpu(
        lambda: methods.drift_probe(drift_scene, sizes[-1], sizes[-1]))}
    records, max_error_records = [], []
    scene_info = {}
    # Peers, each in its own process (isolated crashes, own timing and memory).
    peers = {peer: {"summary": "", "notes": []} for peer in peer_names}
    only = peer_sizes(args.peer_sizes, sizes)

    def run_peer_scene(peer, n):
        for size in only.get(peer, sizes):
            log(f"peer {peer}: scene {n} at {size}x{size}")
            folder = out / "peers" / (f"{size}x{size}" if len(sizes) > 1 else "")
            recs, info = run_peer(peer, n, quick, size, size, runs, folder, log)
            ref, _ = refs[n, size]
            for r in recs:
                score_peer_record(r, scenes[n], ref, ERROR_STRIDE)
                e = r.get("error")
                if e:
                    log(f"  {peer:7s} {n:6s} {json.dumps(r['settings'])[:60]:60s} "
                        f"{r['time']['median'] * 1e3:9.1f} ms max {e['max_abs']:.2e} rmse {e['rmse']:.2e} "
                        f"floor {_sci(r['floor']['max_abs'])} / {_sci(r['floor']['rmse'])}")
            records.extend(recs)
            peers[peer]["summary"] = info.get("summary", peers[peer]["summary"])
            tag = f"[{n}]" if len(sizes) == 1 else f"[{n} {size}x{size}]"
            peers[peer]["notes"] += [f"{tag} {x}" for x in info.get("notes", [])]
            if info.get("failure"):
                peers[peer].setdefault("failures", []).append({"scene": n, "size": size, "reason": info["failure"]})
                peers[peer]["notes"].append(f"{tag} FAILED: {info['failure']}")

    for n, scene in scenes.items():
        scene_info[n] = {"title": scene.title, "notes": scene.notes, "shape_zyx": list(scene.array.shape),
                         "dtype": str(scene.array.dtype), "voxel_size": scene.voxel_size,
                         "ref_length": scene.ref_length, "reference": refs[n, sizes[0]][1],
                         "references": {f"{size}x{size}": refs[n, size][1] for size in sizes},
                         "reference_vs_closed_form": None}
        for size in sizes:
            ref, _ref_info = refs[n, size]
            stride = ERROR_STRIDE
            log(f"VolRay: scene {n} ({scene.title}) at {size}x{size}")
            sweep = run_on_gpu(lambda scene=scene, ref=ref, size=size, stride=stride: methods.run_scene(
                scene, ref, methods.methods_for(scene, quick), size, size, runs, warmup, stride, log))
            records += sweep
            # the fastest swept setting meeting each target is timed again beside the chosen one (same load)
            max_error_records += run_on_gpu(lambda scene=scene, ref=ref, size=size, stride=stride, sweep=sweep:
                                            max_error.run_max_error(scene, ref, size, size, stride, runs, log=log,
                                                                    sweep=sweep, frames=methods.LAST_FRAMES))
            methods.LAST_FRAMES.clear()
            if scene.exact is not None and size == sizes[0]:
                from volray.addon.core.camera import pixel_rays

                from .scenes import scene_camera

                o, d = pixel_rays(*scene_camera(scene, size, size), size, size)
                scene_info[n]["reference_vs_closed_form"] = float(
                    np.abs(scene.exact(o[::stride, ::stride], d[::stride, ::stride]) - ref).max())
        for peer in INTERLEAVED_PEERS:  # right after VolRay's frames of the same scene
            if peer in peer_names and n in peer_scenes:
                run_peer_scene(peer, n)

    # 3. The other peers, after every scene.
    for peer in peer_names:
        if peer not in INTERLEAVED_PEERS:
            for n in peer_scenes:
                run_peer_scene(peer, n)

    drift["after"] = run_on_gpu(lambda: methods.drift_probe(drift_scene, sizes[-1], sizes[-1]))
    drift["ratio"] = drift["after"] / drift["before"]
    machine["drift"] = drift
    log(f"machine drift: {drift['scene']} fetch-only frame {drift['before'] * 1e3:.1f} ms before VolRay's sweep, "
        f"{drift['after'] * 1e3:.1f} ms after the peers (x{drift['ratio']:.2f})")
    machine["loadavg_start"], machine["loadavg_end"] = list(load_start), list(os.getloadavg())
    config = {"quick": quick, "width": sizes[0], "height": sizes[0], "sizes": sizes, "runs": runs, "warmup": warmup,
              "error_stride": ERROR_STRIDE, "error_stride_by_size": {str(s): ERROR_STRIDE for s in sizes},
              "steps_voxels": list(methods.STEPS), "default_early_termination": methods.DEFAULT_ET,
              "peer_scenes": peer_scenes, "peers": peer_names, "peer_sizes": only,
              "command": "./volray bench " + " ".join(sys.argv[1:] if argv is None else argv)}
    results = {"schema_version": report.SCHEMA_VERSION, "generated": time.strftime("%Y-%m-%dT%H:%M:%S"),
               "machine": machine, "config": config, "scenes": scene_info, "records": records, "peers": peers,
               "max_error": max_error_records}
    results["wall_seconds"] = time.perf_counter() - wall
    publish(derive(results), out, args.update_readme, log)
    log_file.close()
    return 0


def derive(results: dict) -> dict:
    """The tables computed from a run's records (slopes, headline, equal error, ...), set on ``results``."""
    from . import report

    records = results["records"]
    results["slopes"] = slopes(records)
    results["preint_vs_plain"] = preint_vs_plain(records)
    results["headline"] = report.headline(results)
    results["equal_error"] = report.equal_error_rows(results)
    results["frame_cost"] = report.frame_cost_rows(results)
    results["fetch_share"] = report.fetch_share_rows(results)
    results["max_error_rows"] = report.max_error_rows(results)
    return results


def publish(results: dict, out: Path, update_readme: bool, log=print) -> None:
    """results.json, report.md and the plots into ``out``; README.md's generated blocks with ``update_readme``."""
    from . import plots, report

    plot_paths = plots.make_plots(results, out)
    report.write_json(results, out / "results.json")
    report.write_markdown(results, out / "report.md", plot_paths)
    if update_readme:
        report.update_readme(results, ROOT / "README.md", out, ROOT / "docs")
        log(f"volray bench: rewrote the benchmark tables of {ROOT / 'README.md'} that this run measured")
    log(f"volray bench: wrote {out / 'results.json'} and {out / 'report.md'} in {results['wall_seconds']:.0f} s")
    for row in results["headline"]:
        for key, d in row["speedups"].items():
            key = d["target"] if key == "peer_best" else key
            log(f"  {row['scene']:6s} {row.get('width')}px vs {row['peer']:6s} @ {key}: VolRay "
                f"{d['volray_seconds']} s, peer {d['peer_seconds']} s, speed-up {d['speedup']}")
    for row in results["equal_error"]:
        for t in row["targets"]:
            log(f"  {row['scene']:6s} {row['width']}px vs {row['peer']:6s} at {t['metric']} <= {t['label']}: VolRay "
                f"{t['volray_seconds']} s ({t['volray_method']}), peer {t['peer_seconds']} s, speed-up {t['speedup']}")
    for row in results["max_error_rows"]:
        log(f"  max error {row['scene']} {row['width']}px <= {row['target']:.3g}: measured {row['measured']:.2e}, "
            f"frame {row['seconds']} s + search {row['search_seconds']} s; fastest swept setting meeting it "
            f"{row['fastest_seconds']} s ({row['fastest_method']}); ratio {row['ratio_frame']} / "
            f"{row['ratio_with_search']} with the search")
    for row in results["frame_cost"]:
        log(f"  frame cost {row['scene']} {row['method']} {row['width']}px: step 1 / step 2 = "
            f"{row['time_ratio']:.2f} (samples x{row['samples_ratio']:.2f})")


def rederive(path: Path, out: Path, update_readme: bool) -> int:
    """``--from-results``: the run's records as measured, every table derived again by this tree's code."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from . import report

    results = report.read_json(path)
    out.mkdir(parents=True, exist_ok=True)
    publish(derive(results), out, update_readme)
    print(f"volray bench: derived the tables of {path} again into {out}")
    return 0


#: Peers whose runs take seconds: each scene's follow VolRay's of the same scene, so the two sides of a comparison are
#: measured minutes apart, not a quarter of an hour (the machine is shared: a fixed frame took 38.9 ms before
#: VolRay's sweep and 27.5 ms after the peers in one run). The Blender peers take minutes a frame and run after.
INTERLEAVED_PEERS = ("vtk",)
#: A point whose error is within this factor of the run's arithmetic floor is float32, not convergence.
ARITHMETIC_FLOOR_FACTOR = 2.0
#: Fallback floors of the fits where the run has no box scene (max abs error, RMSE).
FIXED_FLOORS = (1e-6, 1e-7)


def arithmetic_floors(records, width) -> tuple:
    """``(max abs, RMSE)`` below which a fit at this image size is left: ``ARITHMETIC_FLOOR_FACTOR`` times the
    GPU's largest error on the box scene in this run (a uniform medium: exact at any step in exact arithmetic,
    so all of its error is float32's), or ``FIXED_FLOORS`` where the run has no box at this size.

    >>> rows = [{"renderer": "volray", "scene": "box", "width": 128, "method": "extinction",
    ...          "error": {"max_abs": 5e-7, "rmse": 1e-7}}]
    >>> arithmetic_floors(rows, 128), arithmetic_floors(rows, 512)
    ((1e-06, 2e-07), (1e-06, 1e-07))
    """
    box = [r["error"] for r in records if r["renderer"] == "volray" and r["scene"] == "box" and r["error"]
           and (r.get("width") or 0) == width and r["method"] != "fetch_only"]
    if not box:
        return FIXED_FLOORS
    return (ARITHMETIC_FLOOR_FACTOR * max(e["max_abs"] for e in box),
            ARITHMETIC_FLOOR_FACTOR * max(e["rmse"] for e in box))


def slopes(records) -> list:
    """Log-log fits of max abs error (and RMSE) against step, per scene, VolRay method and image size, over the
    points above the run's arithmetic floor (``arithmetic_floors``); ``slope_all_points`` fits every point."""
    from .report import fit_slope

    out = []
    keys = sorted({(r["scene"], r["method"], r.get("width") or 0) for r in records
                   if r["renderer"] == "volray" and r["error"] and r["method"] != "fetch_only"})
    for scene, method, width in keys:
        rows = [r for r in records if r["renderer"] == "volray" and r["scene"] == scene and r["method"] == method
                and (r.get("width") or 0) == width and r["error"]]
        if len(rows) < 3:
            continue
        floor_max, floor_rmse = arithmetic_floors(records, width)
        steps = [r["step_voxels"] for r in rows]
        errors = [r["error"]["max_abs"] for r in rows]
        s, c = fit_slope(steps, errors, floor=floor_max)
        s_all, _ = fit_slope(steps, errors)
        s_rmse, _ = fit_slope(steps, [r["error"]["rmse"] for r in rows], floor=floor_rmse)
        out.append({"scene": scene, "method": method, "width": width, "slope": s, "intercept": c,
                    "slope_rmse": s_rmse, "slope_all_points": s_all, "floor_max_abs": floor_max,
                    "floor_rmse": floor_rmse, "points": sum(e > floor_max for e in errors)})
    return out


#: Pre-integration may be this much above plain sampling's max error at the same step (issue 13).
PREINT_TOLERANCE = 1.1


def preint_vs_plain(records) -> list:
    """Per scene, image size and step: pre-integration's max error over plain sampling's (methods ``preint`` and
    ``extinction``), and whether it is at most ``PREINT_TOLERANCE`` times it or both lie within the run's arithmetic
    floor (``arithmetic_floors``: float32 rounding, which neither method can go below).

    >>> rows = [{"renderer": "volray", "scene": "a", "method": m, "width": 8, "step_voxels": 1.0,
    ...          "error": {"max_abs": e, "rmse": e}} for m, e in (("extinction", 1e-3), ("preint", 4e-4))]
    >>> [(r["ratio"], r["meets"]) for r in preint_vs_plain(rows)]
    [(0.4, True)]
    """
    out = []
    by_key = {(r["scene"], r.get("width") or 0, r["step_voxels"], r["method"]): r["error"] for r in records
              if r["renderer"] == "volray" and r.get("error") and r["method"] in ("extinction", "preint")}
    floors = {width: arithmetic_floors(records, width)[0] for _, width, _, _ in by_key}
    for scene, width, step, method in sorted(by_key):
        if method != "preint" or (scene, width, step, "extinction") not in by_key:
            continue
        mine, plain = by_key[scene, width, step, "preint"]["max_abs"], by_key[scene, width, step, "extinction"][
            "max_abs"]
        floor = floors[width]
        ratio = mine / plain if plain > 0 else (1.0 if mine == 0 else float("inf"))
        out.append({"scene": scene, "width": width, "step_voxels": step, "preint_max_abs": mine,
                    "plain_max_abs": plain, "ratio": round(ratio, 4), "floor_max_abs": floor,
                    "at_floor": mine <= floor and plain <= floor,
                    "meets": ratio <= PREINT_TOLERANCE or (mine <= floor and plain <= floor)})
    return out


def _sci(x) -> str:
    return "-" if x is None else f"{x:.2e}"


def score_peer_record(r, scene, ref, stride) -> None:
    """A peer record's error against the reference (with p99) and its own floor (tools/bench/floors.py)."""
    from .floors import bench_error, noise_floor, quantization_floor, slice_floor

    img, noise = r.pop("image_path", None), r.pop("noise_image_path", None)
    if not (img and Path(img).exists()):
        return
    image = np.load(img)[::stride, ::stride]
    r["error"] = bench_error(image, ref)
    if r["renderer"] == "vtk":
        r["floor"] = quantization_floor(ref)
    elif r["renderer"] == "cycles" and noise and Path(noise).exists():
        r["floor"] = noise_floor(image, np.load(noise)[::stride, ::stride], r["settings"].get("samples"))
    elif r["renderer"] == "eevee" and r["settings"].get("slice_world"):
        r["floor"] = slice_floor(scene.lut().table, r["settings"]["slice_world"])
    else:
        r["floor"] = {"max_abs": None, "rmse": None, "p99": None, "kind": "unknown"}


def run_peer(peer, scene, quick, width, height, runs, folder, log):
    """Run one peer in a subprocess; returns (records, info). A crash becomes a recorded failure."""
    module = {"cycles": "tools.bench.peers.cycles", "eevee": "tools.bench.peers.eevee",
              "vtk": "tools.bench.peers.vtk_peer"}[peer]
    folder.mkdir(parents=True, exist_ok=True)
    result = folder / f"{peer}_{scene}.json"
    result.unlink(missing_ok=True)
    cmd = [sys.executable, "-m", module, "--scene", scene, "--size", str(width), "--runs", str(runs),
           "--out", str(folder)] + (["--quick"] if quick else [])
    start = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=2400 if not quick else 1200)
        tail = (proc.stdout + proc.stderr)[-3000:]
        (folder / f"{peer}_{scene}.log").write_text(proc.stdout + "\n--- stderr ---\n" + proc.stderr)
    except subprocess.TimeoutExpired:
        return [], {"failure": f"timed out after {time.perf_counter() - start:.0f} s", "notes": []}
    if not result.exists():
        return [], {"failure": f"the peer process exited with {proc.returncode} and wrote no result; "
                               f"last output: {tail[-600:]}", "notes": []}
    data = json.loads(result.read_text())
    log(f"  {peer}: {len(data['records'])} settings in {time.perf_counter() - start:.0f} s")
    return data["records"], data["info"]
