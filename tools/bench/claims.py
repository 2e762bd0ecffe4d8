"""The benchmark's claims, computed from a results.json alone (pure; no bpy).

* ``validation_rows``: each peer on the closed-form scenes (box, ramp), its error against its own floor
  (``floors``): a setup more than 2x off its floor is not a fair peer;
* ``equal_scope_rows``: per scene, size, peer and metric (max error, RMSE), the peer's best error and the time
  each side needs to reach it, in two scopes: ray casting alone (``time``) and the whole frame (``frame_time``);
* ``speed_rows``: composite and skipping shaders against the fetch-only limit, and skipping's speed-up on the
  sparse scene at the same steps (the same image);
* ``readme_block_lines``: the README's whole benchmark headline block, every figure from the results;
  ``tests/tools/test_bench_readme.py`` renders it from docs/bench/results.json and compares it with the README.
"""

from __future__ import annotations

import math

import numpy as np

from .floors import FLOOR_FACTOR, floor_ratios
from .report import (
    ERROR_TARGETS,
    REAL_SCENES,
    _widths,
    drift_clause,
    fastest_time_to_error,
    fetch_pair_seconds,
    fetch_share_rows,
    peer_points,
    time_to_error,
)

METRICS = (("max_abs", "max error"), ("rmse", "RMSE"))
CLOCKS = (("time", "ray casting"), ("frame_time", "whole frame"))
SPARSE_SCENE = "smoke"


def _num(x):
    """A results.json number (non-finite ones are stored as strings) as a float; None stays None."""
    return None if x is None else float(x)


def _finite(x) -> bool:
    return x is not None and math.isfinite(_num(x))


def _setting_text(r) -> str:
    s = {k: v for k, v in r["settings"].items() if k not in ("step_voxels", "slice_world", "features")}
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in s.items())


def closed_form_scenes(results) -> list:
    return [s for s, info in results["scenes"].items() if info.get("reference_vs_closed_form") is not None]


def validation_rows(results) -> list:
    """Every peer record on a closed-form scene with its floor: errors, floors, ratios, within 2x or not."""
    closed = set(closed_form_scenes(results))
    rows = []
    for r in results["records"]:
        if r["renderer"] == "volray" or r["scene"] not in closed or not r.get("error") or not r.get("floor"):
            continue
        error = {k: _num(r["error"].get(k)) for k in ("max_abs", "rmse", "p99")}
        floor = {k: _num(r["floor"].get(k)) for k in ("max_abs", "rmse", "p99")}
        judged = floor_ratios(error, floor)
        rows.append({"scene": r["scene"], "width": r.get("width"), "peer": r["renderer"], "method": r["method"],
                     "setting": _setting_text(r), "error": error, "floor": floor, "kind": r["floor"].get("kind"),
                     "time": _num(r["time"]["median"]), **judged})
    return rows


def best_validation(results) -> list:
    """Per peer, method, closed-form scene and size: its most accurate setting (lowest RMSE), judged against
    its floor (the setting a Pareto comparison ends at, so a bias there shows)."""
    best = {}
    for row in validation_rows(results):
        key = (row["peer"], row["method"], row["scene"], row["width"])
        rmse = row["error"]["rmse"]
        if rmse is not None and math.isfinite(rmse) and (key not in best or rmse < best[key]["error"]["rmse"]):
            best[key] = row
    return [best[k] for k in sorted(best, key=lambda k: (k[0], k[1], k[2], k[3] or 0))]


def _peer_best(records, scene, peer, width, metric):
    errors = [e for _t, e in peer_points(records, scene, peer, width=width, metric=metric) if _finite(e)]
    return min(errors) if errors else None


def equal_scope_rows(results) -> list:
    """Per synthetic scene, size, peer and metric: the peer's best error, and each side's time to reach it in
    both scopes (``None`` where a side never got there); VolRay: its fastest method."""
    records = _numeric_records(results["records"])
    rows = []
    for scene in results["scenes"]:
        if scene in REAL_SCENES:
            continue
        for width in _widths(records, scene):
            peers = sorted({r["renderer"] for r in records if r["renderer"] != "volray" and r["scene"] == scene
                            and r.get("width") == width and r.get("error")})
            for peer in peers:
                for metric, _label in METRICS:
                    target = _peer_best(records, scene, peer, width, metric)
                    if target is None:
                        continue
                    row = {"scene": scene, "width": width, "peer": peer, "metric": metric, "target": target}
                    for clock, _name in CLOCKS:
                        tp = time_to_error(peer_points(records, scene, peer, width=width, metric=metric,
                                                       clock=clock), target)
                        tv, method, _per_method = fastest_time_to_error(records, scene, width, target, metric, clock)
                        row[clock] = {"peer_seconds": tp, "volray_seconds": tv, "volray_method": method,
                                      "speedup": (tp / tv) if (tp and tv) else None}
                    rows.append(row)
    return rows


def _numeric_records(records) -> list:
    """Records with their errors and times as floats (a loaded results.json stores 'inf' as a string)."""
    out = []
    for r in records:
        r = dict(r)
        if r.get("error"):
            r["error"] = {k: (_num(v) if isinstance(v, (int, float, str)) else v) for k, v in r["error"].items()}
        out.append(r)
    return out


def speed_rows(results) -> list:
    """Per VolRay scene at the largest size: composite, skipping and fetch-only shares (``fetch_share_rows``)."""
    width = max(results["config"].get("sizes") or [results["config"]["width"]])
    return [r for r in fetch_share_rows(results) if r.get("width") == width and r["scene"] not in REAL_SCENES]


def _against_fetch(plain: dict, skip: dict) -> tuple:
    """The two records' times, each over the fetch-only frame timed beside it where both have one (the same frame at
    the same step: what remains is the machine's drift between the two sweeps, removed), else as measured."""
    pairs = fetch_pair_seconds(plain), fetch_pair_seconds(skip)
    if all(pairs):
        return plain["time"]["median"] / pairs[0], skip["time"]["median"] / pairs[1]
    return plain["time"]["median"], skip["time"]["median"]


def skipping_speedup(results, scene=SPARSE_SCENE) -> dict:
    """Median over steps of time and samples without skipping over with, at the largest size (same image: the
    skipped cells are empty; times against the fetch-only frames beside them, ``_against_fetch``). None where the
    scene or a variant is missing."""
    width = max(results["config"].get("sizes") or [results["config"]["width"]])
    out = {}
    for plain, skip in (("extinction", "extinction+skip"), ("preint", "preint+skip")):
        at = {}
        for r in results["records"]:
            if r["renderer"] == "volray" and r["scene"] == scene and r.get("width") == width \
                    and r["method"] in (plain, skip):
                at.setdefault(r["step_voxels"], {})[r["method"]] = r
        pairs = [v for v in at.values() if plain in v and skip in v]
        if pairs:
            times = [_against_fetch(p[plain], p[skip]) for p in pairs]
            out[plain] = {"time": float(np.median([a / b for a, b in times])),
                          "samples": float(np.median([p[plain]["samples"] / p[skip]["samples"] for p in pairs])),
                          "steps": len(pairs),
                          "paired": all(fetch_pair_seconds(p[plain]) and fetch_pair_seconds(p[skip]) for p in pairs)}
    return out


# --------------------------------------------------------------------------------------------
# The README block


def _s(seconds) -> str:
    if seconds is None:
        return "not reached"
    return f"{seconds * 1e3:.1f} ms" if seconds < 1.0 else f"{seconds:.2f} s"


def _x(v) -> str:
    return "-" if v is None else f"{v:.2f}x"


def _e(v) -> str:
    return "-" if v is None else f"{v:.2e}"


def _r(v) -> str:
    return "-" if v is None else f"{v:.2f}"


def _run_line(results, json_path) -> str:
    cfg, machine = results["config"], results["machine"]
    sizes = ", ".join(f"{s} x {s}" for s in cfg.get("sizes") or [cfg["width"]])
    strides = {int(k): v for k, v in (cfg.get("error_stride_by_size") or {}).items() if v > 1}
    lattice = "".join(f"; errors on pixels [::{v}, ::{v}] at {k}" for k, v in sorted(strides.items()))
    load = (machine.get("loadavg_start") or [None])[0], (machine.get("loadavg_end") or [None])[0]
    scenes = ", ".join(results["scenes"])
    only = "".join(f"; {p} at {', '.join(str(v) for v in s)} only" for p, s in (cfg.get("peer_sizes") or {}).items())
    kind = "Quick" if cfg["quick"] else "Full-sweep"
    return (f"**{kind} run** of {scenes} (`{cfg.get('command', './volray bench')}`, {sizes}{only}, "
            f"{_num(results.get('wall_seconds', 0)) / 60:.0f} min{lattice}) on {machine.get('summary', '?')}; "
            f"load average {_r(load[0])} at the start and {_r(load[1])} at the end (a shared machine: other "
            f"processes slow both sides){drift_clause(machine)}; generated {results.get('generated', '?')}, from "
            f"`{json_path}`.")


def _validation_lines(results) -> list:
    rows = best_validation(results)
    if not rows:
        return []
    lines = ["", f"Peer validation on the closed-form scenes: each peer method's most accurate setting (lowest RMSE) "
             f"against its own floor (VTK: 8-bit read-back; Cycles: Monte Carlo noise of one image at its spp, from "
             f"two seeds; EEVEE: what one froxel slice emits); within {FLOOR_FACTOR:g}x of the floor in max error and "
             "RMSE passes.", "",
             "| scene | size | peer | setting | max error | its floor | ratio | RMSE | its floor | ratio | within |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        ratio = r["ratios"]
        lines.append(f"| {r['scene']} | {r['width']} | {r['peer']} | {r['method']}: {r['setting']} | "
                     f"{_e(r['error']['max_abs'])} | {_e(r['floor']['max_abs'])} | {_r(ratio['max_abs'])} | "
                     f"{_e(r['error']['rmse'])} | {_e(r['floor']['rmse'])} | {_r(ratio['rmse'])} | "
                     f"{'yes' if r['within'] else 'no'} |")
    return lines


def _equal_scope_lines(results) -> list:
    rows = equal_scope_rows(results)
    lines = ["", "Equal error: at each peer's best max error and best RMSE, the time each side needs to reach it "
             "(log-log along its own time-error front; VolRay: its fastest method), ray casting alone and the whole "
             "frame:", "",
             "| scene | size | peer | metric | peer's best | peer, ray cast | VolRay, ray cast | speed-up | "
             "peer, whole frame | VolRay, whole frame | speed-up |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        a, b = r["time"], r["frame_time"]
        method = f" ({a['volray_method']})" if a["volray_method"] else ""
        lines.append(f"| {r['scene']} | {r['width']} | {r['peer']} | {dict(METRICS)[r['metric']]} | "
                     f"{_e(r['target'])} | {_s(a['peer_seconds'])} | {_s(a['volray_seconds'])}{method} | "
                     f"{_x(a['speedup'])} | {_s(b['peer_seconds'])} | {_s(b['volray_seconds'])} | "
                     f"{_x(b['speedup'])} |")
    return lines


def _targets_sentence(results) -> str:
    """Who reached the max-error targets 1/255 and 1e-3, per scene with peers (VolRay: its fastest time)."""
    records = _numeric_records(results["records"])
    parts = []
    for scene in results["scenes"]:
        if scene in REAL_SCENES:
            continue
        width = max(_widths(records, scene), key=lambda w: w or 0)
        peers = sorted({r["renderer"] for r in records if r["renderer"] != "volray" and r["scene"] == scene
                        and r.get("width") == width and r.get("error")})
        if not peers:
            continue
        cells = []
        for target, label in zip(ERROR_TARGETS, ("1/255", "1e-3"), strict=True):
            tv = fastest_time_to_error(records, scene, width, target)[0]
            got = [p for p in peers if time_to_error(peer_points(records, scene, p, width=width), target) is not None]
            cells.append(f"{label}: VolRay {_s(tv)}, peers {', '.join(got) if got else 'none'}")
        parts.append(f"{scene} ({'; '.join(cells)})")
    return ("Max error 1/255 and 1e-3, ray casting time to reach them and the peers that reach them at all: "
            + "; ".join(parts) + ".") if parts else ""


SPEED_METHODS = (("extinction", "plain composite (extinction)"), ("preint", "pre-integrated"),
                 ("extinction+skip", "plain with skipping"), ("preint+skip", "pre-integrated with skipping"))


def _speed_sentence(results) -> str:
    """Each shader's share of the fetch-only rate, per scene at the largest size, and skipping on the sparse scene."""
    rows = speed_rows(results)
    if not rows:
        return ""
    width = rows[0]["width"]
    parts = []
    for method, label in SPEED_METHODS:
        cells = [f"{r['scene']} {r['fetch_share'] * 100:.0f} %" for r in rows if r["method"] == method]
        if cells:
            parts.append(f"{label}: {', '.join(cells)}")
    paired = "; each frame against a fetch-only frame at its step timed beside it" if all(
        r.get("paired") for r in rows) else ""
    text = (f"Throughput against the fetch-only limit (samples/s, median over steps, at {width} x {width}{paired}): "
            + "; ".join(parts) + ".")
    for method, v in skipping_speedup(results).items():
        text += (f" On the sparse {SPARSE_SCENE}, skipping makes {method} {v['time']:.2f}x faster for "
                 f"{v['samples']:.2f}x fewer samples (median over {v['steps']} steps, the same image"
                 + ("; each time over the fetch-only frame beside it" if v.get("paired") else "") + ").")
    return text


VALIDATION_NOTE = (
    "Why a setup misses its floor (from this run's images): VTK's error falls in proportion to its sample "
    "distance (a first-order rule at the box's faces, as if its first and last samples were not clipped to the "
    "box), so on the box and the ramp it nears its 8-bit floor only at the finest distance measured; Cycles' "
    "ray-marched integrator keeps a bias at the box's faces, of a sign that depends on the face (cause not found: "
    "shifting the grid by half a refined voxel either way makes it larger), which its unbiased integrator does not "
    "have; EEVEE's floor is a bound on its slices only: its error follows its froxel grid (a band along the "
    "silhouette, a step where rays leave through the far faces), within the bound in RMSE, over it in max error.")


SCOPE_NOTE = ("Ray casting: VolRay's draw until the GPU has finished it (`render_frame_gpu`, the viewport's frame, "
              "then `readback.wait_for`: one texel read), VTK's `Render()` + glFinish, neither reading its image back; "
              "Cycles' and EEVEE's render call minus the same render at a few pixels (sync, grid build, shaders and "
              "file write: an estimate, Blender does not time its phases apart), but at least a tenth of the call "
              "(where the few-pixel render takes as long as the full one, as for Cycles' unbiased integrator and "
              "EEVEE's coarse froxels, that tenth is reported: a lower bound that favours the peer). Whole frame: "
              "VolRay's `render_frame` (draw and float read-backs) plus its upload and table builds, VTK adds its "
              "8-bit read-back, Blender is the whole render call with the EXR write. Compile and first-frame costs "
              "are in `report.md`, apart.")


def readme_block_lines(results, json_path: str = "docs/bench/results.json") -> list:
    """Everything between the README's bench-headline markers."""
    lines = [_run_line(results, json_path)]
    validation = _validation_lines(results)
    lines += validation + (["", VALIDATION_NOTE] if validation else [])
    lines += _equal_scope_lines(results)
    lines += ["", SCOPE_NOTE]
    for sentence in (_targets_sentence(results), _speed_sentence(results)):
        if sentence:
            lines += ["", sentence]
    lines += _pareto_lines(results)
    return lines


def _pareto_lines(results) -> list:
    """The CT Pareto plot of each size (plots.make_plots names them ``pareto_ct_<size>.png`` when there are several)."""
    if "ct" not in results["scenes"]:
        return []
    sizes = results["config"].get("sizes") or [results["config"]["width"]]
    names = [(s, f"pareto_ct_{s}.png" if len(sizes) > 1 else "pareto_ct.png") for s in sizes]
    return ["", " ".join(f"![Pareto: time per frame against max error, CT phantom, {s} x {s}](docs/bench/{name})"
                         for s, name in names)]
