"""Statistics and report writing for ``./volray bench`` (pure Python + numpy; no bpy, no matplotlib).

The functions here are what the numbers in ``out/bench/report.md`` mean, and are covered by
``tests/core/test_bench_report.py``:

* ``timing_stats``: median (the reported time), quartiles, min and max of the timed runs;
* ``pareto_front``: the (time, error) points no other point beats in both;
* ``fit_slope``: least-squares slope of log(error) against log(step): the convergence order;
* ``time_to_error``: time needed to reach an error target along a Pareto front, interpolated
  log-log between the two front points that bracket it (``None`` if no point reaches it);
* ``speedups``: a peer's time-to-error divided by VolRay's, per target;
* ``equal_error_rows``: the same at max errors 8/255 and 4/255 and at RMSE 0.5/255, per scene, image size
  and peer, with the VolRay method that gets there first (the real-data comparison of issue 19);
* ``frame_cost_rows``: frame time at step 1 over frame time at step 2 voxel, next to the samples' ratio: a
  frame without fixed cost takes twice as long when its samples double.
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import numpy as np

SCHEMA_VERSION = 1
ERROR_TARGETS = (1.0 / 255.0, 1e-3)


def timing_stats(seconds) -> dict:
    """Median, quartiles, min, max and count of timed runs (seconds).

    >>> timing_stats([3.0, 1.0, 2.0])["median"]
    2.0
    """
    values = np.asarray(list(seconds), dtype=np.float64)
    if values.size == 0:
        raise ValueError("timing_stats needs at least one run")
    q1, med, q3 = np.percentile(values, [25, 50, 75])
    return {"median": float(med), "q1": float(q1), "q3": float(q3), "min": float(values.min()),
            "max": float(values.max()), "runs": int(values.size)}


def pareto_front(points) -> list:
    """Indices of the points on the lower-left front of ``(time, error)`` pairs, fastest first.

    A point is on the front if no other point is at most as slow and strictly more accurate, or
    strictly faster and at most as inaccurate. Points with a non-finite coordinate are skipped.

    >>> pareto_front([(1.0, 0.5), (2.0, 0.1), (3.0, 0.2), (0.5, 0.9)])
    [3, 0, 1]
    """
    finite = [(t, e, i) for i, (t, e) in enumerate(points) if math.isfinite(t) and math.isfinite(e)]
    finite.sort(key=lambda p: (p[0], p[1]))
    front, best = [], math.inf
    for _t, e, i in finite:
        if e < best:
            front.append(i)
            best = e
    return front


def fit_slope(steps, errors, floor: float = 0.0):
    """Convergence order: slope and intercept of ``log(error) = slope log(step) + c`` (least squares).

    Points with an error ``<= floor`` (e.g. the reference's own uncertainty) or non-finite are
    left out; fewer than two points left give ``(nan, nan)``.

    >>> slope, _ = fit_slope([1.0, 0.5, 0.25], [0.1, 0.025, 0.00625])
    >>> round(slope, 12)
    2.0
    """
    s = np.asarray(steps, dtype=np.float64)
    e = np.asarray(errors, dtype=np.float64)
    keep = np.isfinite(s) & np.isfinite(e) & (s > 0) & (e > max(floor, 0.0))
    if np.count_nonzero(keep) < 2 or np.unique(s[keep]).size < 2:
        return math.nan, math.nan
    slope, intercept = np.polyfit(np.log(s[keep]), np.log(e[keep]), 1)
    return float(slope), float(intercept)


def time_to_error(points, target: float):
    """Time needed to reach ``error <= target``, from ``(time, error)`` points of one method family.

    Walks the Pareto front fastest first. If the fastest front point already meets the target,
    its time is returned (no extrapolation below measured times). Otherwise the first front point
    that meets it and the one before bracket the target and the time is interpolated linearly in
    ``log(time)`` against ``log(error)``. ``None`` if no point reaches the target.

    >>> time_to_error([(1.0, 1e-2), (4.0, 1e-4)], 1e-3)
    2.0
    >>> time_to_error([(1.0, 1e-2)], 1e-3) is None
    True
    """
    pts = list(points)
    front = [pts[i] for i in pareto_front(pts)]
    for k, (t, e) in enumerate(front):
        if e <= target:
            if k == 0:
                return float(t)
            t0, e0 = front[k - 1]
            if e <= 0.0:
                return float(t)
            w = (math.log(target) - math.log(e0)) / (math.log(e) - math.log(e0))
            return float(math.exp(math.log(t0) + w * (math.log(t) - math.log(t0))))
    return None


def _time_fn(volray):
    """``target -> seconds or None``: ``volray`` itself where callable, else its ``(time, error)`` points' front."""
    return volray if callable(volray) else (lambda target: time_to_error(volray, target))


def speedups(volray, peer_points, targets=ERROR_TARGETS) -> dict:
    """Per target: VolRay's and the peer's time-to-error and ``peer / volray`` (None where either fails).
    ``volray``: ``(time, error)`` points of one front, or ``target -> seconds`` (``fastest_time_to_error``).

    >>> speedups([(1.0, 1e-4)], [(10.0, 1e-4)], targets=(1e-3,))["0.001"]["speedup"]
    10.0
    """
    out = {}
    volray_time = _time_fn(volray)
    for target in targets:
        tv, tp = volray_time(target), time_to_error(peer_points, target)
        out[f"{target:.6g}"] = {"target": target, "volray_seconds": tv, "peer_seconds": tp,
                                "speedup": (tp / tv) if (tv and tp) else None}
    out["peer_best"] = at_peer_best(volray_time, peer_points)
    return out


def at_peer_best(volray, peer_points) -> dict:
    """Equal error at the peer's most accurate setting: its error and time, VolRay's time to match it.

    >>> at_peer_best([(1.0, 1e-2), (2.0, 1e-4)], [(30.0, 1e-2), (90.0, 5e-3)])["speedup"] > 40
    True
    """
    finite = [(t, e) for t, e in peer_points if math.isfinite(t) and math.isfinite(e)]
    if not finite:
        return {"target": None, "volray_seconds": None, "peer_seconds": None, "speedup": None}
    best = min(finite, key=lambda p: (p[1], p[0]))
    tv = _time_fn(volray)(best[1])
    return {"target": best[1], "volray_seconds": tv, "peer_seconds": best[0],
            "speedup": (best[0] / tv) if tv else None}


# --------------------------------------------------------------------------------------------
# Writing


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else ("inf" if v > 0 else "-inf" if v < 0 else "nan")
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    return value


def _restored(value):
    if isinstance(value, dict):
        return {k: _restored(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_restored(v) for v in value]
    return float(value) if value in ("inf", "-inf", "nan") else value


def read_json(path: Path) -> dict:
    """A results.json as ``write_json`` wrote it, its 'inf'/'nan' strings floats again.

    >>> import tempfile
    >>> path = Path(tempfile.mkdtemp()) / "r.json"
    >>> write_json({"a": [float("inf"), 1.0], "b": "x"}, path)
    >>> read_json(path)
    {'a': [inf, 1.0], 'b': 'x'}
    """
    return _restored(json.loads(Path(path).read_text(encoding="utf-8")))


def write_json(results: dict, path: Path) -> None:
    """Write ``results`` (docs/BENCH_SCHEMA.md); non-finite floats become the strings 'inf'/'nan'."""
    Path(path).write_text(json.dumps(_jsonable(results), indent=1), encoding="utf-8")


def _fmt(x, digits=3):
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if not math.isfinite(x):
        return str(x)
    if x == 0:
        return "0"
    if abs(x) >= 1000 or abs(x) < 1e-3:
        return f"{x:.{digits - 1}e}"
    return f"{x:.{digits}g}"


def _ms(seconds):
    return "-" if seconds is None else f"{seconds * 1000:.1f}"


def volray_points(records, scene, family=None, width=None, metric="max_abs", method=None, clock="time"):
    """``(time, error)`` of VolRay records of a scene (optionally one method family or method, one image width);
    ``metric`` is a key of the error dict (``max_abs``, ``rmse``), ``clock`` the timing (``time``: wall,
    ``cpu_time``: the process's CPU time, all threads)."""
    return [(r[clock]["median"], r["error"][metric]) for r in records
            if r["renderer"] == "volray" and r["scene"] == scene and r["method"] != "fetch_only" and r.get("error")
            and r.get(clock) and (family is None or r["family"] == family)
            and (method is None or r["method"] == method) and (width is None or r.get("width") == width)]


def peer_points(records, scene, renderer, width=None, metric="max_abs", clock="time"):
    return [(r[clock]["median"], r["error"][metric]) for r in records
            if r["renderer"] == renderer and r["scene"] == scene and r.get("error") and r.get(clock)
            and (width is None or r.get("width") == width)]


def _widths(records, scene) -> list:
    """Image widths measured for a scene, smallest first (``[None]`` for records without one)."""
    widths = sorted({r.get("width") for r in records if r["scene"] == scene}, key=lambda w: (w is None, w or 0))
    return widths or [None]


def volray_methods(records, scene, width) -> list:
    """VolRay's methods measured on a scene at an image width, fetch-only (no image) left out."""
    return sorted({r["method"] for r in records if r["renderer"] == "volray" and r["scene"] == scene
                   and r.get("width") == width and r["method"] != "fetch_only"})


def fastest_time_to_error(records, scene, width, target, metric="max_abs", clock="time") -> tuple:
    """``(seconds, method, {method: seconds or None})``: VolRay's time to reach ``metric <= target``, the fastest of
    its methods, each interpolated log-log along its own front (the steps of one method); ``(None, None, ...)`` where
    none reaches it. One front over all methods would interpolate between settings of different methods, a time
    no setting has: on the CT phantom at 512 x 512 it put 211 ms at VTK's best max error between pre-integration at
    step 1 and plain sampling at 1/8, where plain sampling's own front gives 199 ms.

    >>> recs = [{"renderer": "volray", "scene": "a", "method": m, "width": 8, "time": {"median": t},
    ...          "error": {"max_abs": e}} for m, t, e in (("p", 1.0, 1e-1), ("p", 4.0, 1e-3), ("q", 1.5, 1e-2))]
    >>> fastest_time_to_error(recs, "a", 8, 1e-2)[:2]
    (1.5, 'q')
    """
    per_method = {m: time_to_error(volray_points(records, scene, width=width, metric=metric, method=m, clock=clock),
                                   target) for m in volray_methods(records, scene, width)}
    reached = {m: t for m, t in per_method.items() if t is not None}
    best = min(reached, key=reached.get) if reached else None
    return (reached[best] if best else None), best, per_method


def headline(results: dict) -> list:
    """Rows of the headline table: per scene, image size and peer, time to 1/255 and 1e-3 and VolRay's speed-up
    (VolRay's fastest method at each target: ``fastest_time_to_error``)."""
    rows = []
    records = results["records"]
    for scene in results["scenes"]:
        for width in _widths(records, scene):
            @functools.lru_cache(maxsize=None)  # the same for every peer of the scene
            def vp(target, scene=scene, width=width):
                return fastest_time_to_error(records, scene, width, target)[0]

            for peer in sorted({r["renderer"] for r in records
                                if r["renderer"] != "volray" and r["scene"] == scene and r.get("width") == width}):
                pp = peer_points(records, scene, peer, width=width)
                rows.append({"scene": scene, "peer": peer, "width": width,
                             "height": next((r.get("height") for r in records if r["scene"] == scene
                                             and r.get("width") == width), None), "speedups": speedups(vp, pp)})
    return rows


#: Equal-error comparison targets (issue 19): max abs error 8/255 and 4/255, RMSE 0.5/255.
EQUAL_ERROR_TARGETS = (("max_abs", 8.0 / 255.0, "8/255"), ("max_abs", 4.0 / 255.0, "4/255"),
                       ("rmse", 0.5 / 255.0, "0.5/255"))


def equal_error_rows(results: dict, targets=EQUAL_ERROR_TARGETS) -> list:
    """Per scene, image size and peer: at each target, VolRay's time-to-error (the fastest of its methods, each
    method's own front interpolated log-log) and the peer's, and ``peer / volray``.

    >>> recs = [{"renderer": "volray", "scene": "a", "method": "m", "family": "m", "width": 8,
    ...          "time": {"median": t}, "error": {"max_abs": e, "rmse": e / 10}} for t, e in ((1.0, 0.1), (2.0, 0.01))]
    >>> recs += [{"renderer": "vtk", "scene": "a", "method": "v", "family": "vtk", "width": 8,
    ...           "time": {"median": 6.0}, "error": {"max_abs": 0.01, "rmse": 0.001}}]
    >>> row = equal_error_rows({"scenes": {"a": {}}, "records": recs}, targets=(("max_abs", 0.01, "x"),))[0]
    >>> row["targets"][0]["speedup"], row["targets"][0]["volray_method"]
    (3.0, 'm')
    """
    rows = []
    records = results["records"]
    for scene in results["scenes"]:
        for width in _widths(records, scene):
            for peer in sorted({r["renderer"] for r in records
                                if r["renderer"] != "volray" and r["scene"] == scene and r.get("width") == width}):
                cells = []
                for metric, target, label in targets:
                    cell = {"metric": metric, "target": target, "label": label}
                    for clock, prefix in (("time", ""), ("cpu_time", "cpu_")):
                        tv, best, per_method = fastest_time_to_error(records, scene, width, target, metric, clock)
                        tp = time_to_error(peer_points(records, scene, peer, width=width, metric=metric,
                                                       clock=clock), target)
                        cell.update({f"volray_{prefix}seconds": tv, f"volray_{prefix}method": best,
                                     f"volray_{prefix}by_method": per_method, f"peer_{prefix}seconds": tp,
                                     f"{prefix}speedup": (tp / tv) if (tv and tp) else None})
                    cells.append(cell)
                rows.append({"scene": scene, "width": width, "peer": peer, "targets": cells})
    return rows


def max_error_rows(results: dict) -> list:
    """Per ``--max-error`` record: its measured error and times beside the fastest swept VolRay setting (of the
    same scene and size, any method but fetch-only) whose measured max error met the same target. Where the record
    timed that setting again, interleaved with its own frames (``fastest_swept``), that time is the one compared
    (the same load; the sweep's is kept as ``fastest_seconds_sweep``).

    >>> sweep = [{"renderer": "volray", "scene": "a", "method": "m", "width": 8, "step_voxels": s,
    ...           "time": {"median": t}, "error": {"max_abs": e}} for s, t, e in ((1, 1.0, 0.1), (0.5, 2.0, 0.01))]
    >>> chosen = [{"scene": "a", "width": 8, "target": 0.01, "time": {"median": 1.5}, "search_seconds": 0.4,
    ...            "check_seconds": 0.1,
    ...            "error": {"max_abs": 0.008}, "step_voxels": 0.6, "settings": {"preintegrated": False}}]
    >>> row = max_error_rows({"records": sweep, "max_error": chosen})[0]
    >>> row["fastest_seconds"], row["ratio_frame"], row["ratio_with_search"], row["meets_target"]
    (2.0, 0.75, 1.0, True)
    >>> chosen[0]["fastest_swept"] = {"method": "m", "step_voxels": 0.5, "time": {"median": 1.2}}
    >>> row = max_error_rows({"records": sweep, "max_error": chosen})[0]
    >>> row["fastest_seconds"], row["fastest_seconds_sweep"], row["ratio_frame"], row["fastest_retimed"]
    (1.2, 2.0, 1.25, True)
    """
    rows = []
    for rec in results.get("max_error", []):
        target = rec["target"]
        met = [r for r in results["records"] if r["renderer"] == "volray" and r["scene"] == rec["scene"]
               and r.get("width") == rec["width"] and r["method"] != "fetch_only" and r.get("error")
               and r["error"]["max_abs"] <= target]
        fastest = min(met, key=lambda r: r["time"]["median"]) if met else None
        seconds, search = rec["time"]["median"], rec["search_seconds"] + rec.get("check_seconds", 0.0)
        swept = fastest["time"]["median"] if fastest else None
        # timed again beside the chosen frames (max_error.run_max_error), where it was: the same load for both
        again = (rec.get("fastest_swept") or {}).get("time")
        best = again["median"] if (fastest and again) else swept
        rows.append({"scene": rec["scene"], "width": rec["width"], "target": target,
                     "measured": rec["error"]["max_abs"], "meets_target": rec["error"]["max_abs"] <= target,
                     "chosen": f"{'pre-integrated' if rec['settings']['preintegrated'] else 'plain'}, step "
                               f"{rec['step_voxels']:.3g}"
                               + (", no skipping" if rec["settings"].get("skipping") is False else ""),
                     "seconds": seconds, "search_seconds": search,
                     "fastest_seconds": best, "fastest_seconds_sweep": swept,
                     "fastest_retimed": bool(fastest and again),
                     "fastest_method": f"{fastest['method']} step {fastest['step_voxels']:g}" if fastest else None,
                     "ratio_frame": seconds / best if best else None,
                     "ratio_with_search": (seconds + search) / best if best else None})
    return rows


def frame_cost_rows(results: dict) -> list:
    """Per VolRay scene, method and image size: frame time and samples at step 1 over those at step 2 voxel.

    >>> recs = [{"renderer": "volray", "scene": "a", "method": "m", "width": 8, "step_voxels": s,
    ...          "time": {"median": t}, "samples": n} for s, t, n in ((2.0, 1.0, 100), (1.0, 1.8, 200))]
    >>> row = frame_cost_rows({"records": recs})[0]
    >>> row["time_ratio"], row["samples_ratio"]
    (1.8, 2.0)
    """
    rows = []
    vr = [r for r in results["records"] if r["renderer"] == "volray" and r.get("samples")]
    for key in sorted({(r["scene"], r["method"], r.get("width") or 0) for r in vr}):
        at = {r["step_voxels"]: r for r in vr if (r["scene"], r["method"], r.get("width") or 0) == key}
        if 2.0 in at and 1.0 in at:
            two, one = at[2.0], at[1.0]
            rows.append({"scene": key[0], "method": key[1], "width": key[2] or None,
                         "seconds_step2": two["time"]["median"], "seconds_step1": one["time"]["median"],
                         "time_ratio": one["time"]["median"] / two["time"]["median"],
                         "samples_ratio": one["samples"] / two["samples"]})
    return rows


def fetch_pair_seconds(record: dict):
    """Median seconds of the fetch-only frames timed beside the record's own (``fetch_pair``), None where the run
    has none (results from before the pairs)."""
    pair = record.get("fetch_pair")
    return pair["time"]["median"] if pair and pair["time"]["median"] > 0 else None


def _fetch_rate(record: dict, sweep: dict):
    """Fetch-only samples/s at the record's step: of its fetch pair, else of the fetch-only sweep at that step, else
    None."""
    seconds = fetch_pair_seconds(record)
    return record["fetch_pair"]["samples"] / seconds if seconds else sweep.get(record["step_voxels"])


def fetch_share_rows(results: dict) -> list:
    """Per scene, image size and shader family: median samples/s over steps, and its share of fetch_only at the
    same steps (``_fetch_rate``: the fetch-only frames drawn beside the record's own where the run has them)."""
    rows = []
    records = [r for r in results["records"] if r["renderer"] == "volray"]
    for scene in results["scenes"]:
        for width in _widths(records, scene):
            mine = [r for r in records if r["scene"] == scene and r.get("width") == width]
            fetch = {r["step_voxels"]: r["samples_per_second"] for r in mine
                     if r["method"] == "fetch_only" and r["samples_per_second"]}
            for method in sorted({r["method"] for r in mine if r["method"] != "fetch_only"}):
                shares, rates, fetch_rates, paired = [], [], [], []
                for r in mine:
                    rate = _fetch_rate(r, fetch) if r["method"] == method else None
                    if rate and r["samples_per_second"] and r["settings"].get("early_termination") == results[
                            "config"]["default_early_termination"]:
                        rates.append(r["samples_per_second"])
                        fetch_rates.append(rate)
                        shares.append(r["samples_per_second"] / rate)
                        paired.append(fetch_pair_seconds(r) is not None)
                if rates:
                    rows.append({"scene": scene, "width": width, "method": method,
                                 "samples_per_second": float(np.median(rates)),
                                 "fetch_share": float(np.median(shares)),
                                 "fetch_samples_per_second": float(np.median(fetch_rates)),
                                 "paired": all(paired)})
    return rows


def write_markdown(results: dict, path: Path, plots: dict) -> None:
    """The human report: setup, headline ratios, per-scene tables, slopes, peer notes, plots."""
    cfg = results["config"]
    lines = [f"# VolRay speed-versus-error benchmark ({'quick' if cfg['quick'] else 'full'})", ""]
    strides = cfg.get("error_stride_by_size") or {str(cfg["width"]): cfg["error_stride"]}
    lines += [f"Generated by `./volray bench{' --quick' if cfg['quick'] else ''}` on {results['machine']['summary']}.",
              f"Images {', '.join(f'{w}x{w}' for w in cfg.get('sizes', [cfg['width']]))}; timings are medians of "
              f"{cfg['runs']} runs after "
              f"{cfg['warmup']} warm-up run(s); shader compile and table/upload setup are reported apart. "
              f"Errors are against the float64 reference (`addon.core.reference.render_reference`, same trilinear "
              f"reconstruction and baked TF table), linear premultiplied RGBA"
              + ("".join(f", on the pixels [::{k}, ::{k}] at {w}x{w} (a lattice of pixel centres)"
                         for w, k in strides.items() if k > 1) or ", on every pixel") + ".", ""]
    if cfg.get("command"):
        lines += [f"Command: `{cfg['command']}`. Load average (1, 5, 15 min) at the start "
                  f"{results['machine'].get('loadavg_start')}, at the end {results['machine'].get('loadavg_end')} "
                  "(the machine is shared: other processes inflate wall times).", ""]
    lines += ["## Headline: time to reach a max error, and VolRay's speed-up at equal error", "",
              "| scene | size | peer | VolRay @1/255 (ms) | peer @1/255 (ms) | speed-up | VolRay @1e-3 (ms) | "
              "peer @1e-3 (ms) | speed-up | peer's best max error | peer (ms) | VolRay at that error (ms) | speed-up |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for row in headline(results):
        a, b = (row["speedups"][f"{t:.6g}"] for t in ERROR_TARGETS)

        def cell(d):
            if d["peer_seconds"] is None:
                return [_ms(d["volray_seconds"]), "not reached", "-"]
            if d["volray_seconds"] is None:
                return ["not reached", _ms(d["peer_seconds"]), "-"]
            return [_ms(d["volray_seconds"]), _ms(d["peer_seconds"]), f"{d['speedup']:.1f}x"]

        best = row["speedups"]["peer_best"]
        tail = [_fmt(best["target"]), _ms(best["peer_seconds"]), _ms(best["volray_seconds"]),
                f"{best['speedup']:.1f}x" if best["speedup"] else "-"]
        lines.append("| " + " | ".join([row["scene"], f"{row.get('width')}", row["peer"], *cell(a), *cell(b),
                                         *tail]) + " |")
    lines += ["", "'not reached': no measured setting of that renderer got the max error below the target. "
              "The last four columns compare at the peer's own best max error (equal error by construction).", ""]
    lines += _claims_sections(results)
    equal = equal_error_rows(results)
    if equal:
        lines += ["## Equal error: max 8/255 and 4/255, RMSE 0.5/255", "",
                  "Time per frame each renderer needs to reach the target, interpolated log-log along its own "
                  "(time, error) front (a renderer whose fastest setting already meets it: that setting's time, no "
                  "extrapolation); VolRay: the fastest of its methods (named). The last column does the same with "
                  "each process's CPU time (all threads; less sensitive to other load on a shared machine).", "",
                  "| scene | size | peer | target | VolRay (ms) | method | peer (ms) | speed-up | "
                  "speed-up in CPU time |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for row in equal:
            for t in row["targets"]:
                speed = f"{t['speedup']:.2f}x" if t["speedup"] else "-"
                cpu = f"{t['cpu_speedup']:.2f}x" if t.get("cpu_speedup") else "-"
                lines.append(f"| {row['scene']} | {row['width']} | {row['peer']} | {t['metric']} <= {t['label']} | "
                             f"{_ms(t['volray_seconds']) if t['volray_seconds'] else 'not reached'} | "
                             f"{t['volray_method'] or '-'} | "
                             f"{_ms(t['peer_seconds']) if t['peer_seconds'] else 'not reached'} | {speed} | {cpu} |")
        lines.append("")
    cost = frame_cost_rows(results)
    if cost:
        lines += ["## Frame cost: step 1 against step 2 voxel", "",
                  "A frame with no fixed cost takes as much longer as it takes more samples.", "",
                  "| scene | method | size | step 2 (ms) | step 1 (ms) | time ratio | samples ratio |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
        for r in cost:
            lines.append(f"| {r['scene']} | {r['method']} | {r['width']} | {_ms(r['seconds_step2'])} | "
                         f"{_ms(r['seconds_step1'])} | {r['time_ratio']:.2f} | {r['samples_ratio']:.2f} |")
        lines.append("")
    chosen = max_error_rows(results)
    if chosen:
        lines += ["## Error-bounded quality (`--max-error`)", "",
                  "VolRay chose step and method from probes on every 4th pixel (`addon/core/quality.py`); the "
                  "full frame's max error is measured against the float64 reference. Beside it, the fastest swept "
                  "setting whose measured max error met the same target (found only by rendering every setting), timed "
                  "again with its frames interleaved with the chosen setting's (the same load).",
                  "", "| scene | size | target | chosen | measured | frame (ms) | search (ms) | fastest swept (ms) "
                  "| ratio (frame) | ratio (with search) |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- "
                  "| --- |"]
        lines.insert(len(lines) - 3, "Search: the probes; check: the full frame at twice the step that certifies it.")
        lines.insert(len(lines) - 3, "")
        for r in chosen:
            def ratio(x):
                return f"{x:.2f}" if x else "n/a"
            lines.append(f"| {r['scene']} | {r['width']} | {r['target']:.3g} | {r['chosen']} | {r['measured']:.2e}"
                         f"{'' if r['meets_target'] else ' (OVER)'} | {_ms(r['seconds'])} | "
                         f"{_ms(r['search_seconds'])} | "
                         f"{_ms(r['fastest_seconds']) if r['fastest_seconds'] else 'none met it'}"
                         f"{' (' + r['fastest_method'] + ')' if r['fastest_method'] else ''} | "
                         f"{ratio(r['ratio_frame'])} | {ratio(r['ratio_with_search'])} |")
        lines.append("")
    shares = fetch_share_rows(results)
    if shares:
        lines += ["## Throughput against the fetch-only limit", "",
                  "Median over steps of samples/s (samples actually taken, FrameResult.samples) and its share of "
                  "the `fetch_only` mode (one trilinear fetch per step, nothing else) at the same steps"
                  + (": a fetch-only frame at the step is timed right after each timed frame (`fetch_pair` in the "
                     "records), so both are measured under the same load." if all(r.get("paired") for r in shares)
                     else "."), "",
                  "| scene | size | method | M samples/s | share of fetch-only |", "| --- | --- | --- | --- | --- |"]
        for r in shares:
            lines.append(f"| {r['scene']} | {r.get('width')} | {r['method']} | {r['samples_per_second'] / 1e6:.1f} | "
                         f"{r['fetch_share'] * 100:.0f} % |")
        lines.append("")
    lines += ["## Convergence slopes (max abs error against step, log-log)", "",
              "Fitted over the steps whose error is above twice the run's float32 floor at that size (the box "
              "scene's largest error: exact at any step in exact arithmetic); the fit over every step beside it.", "",
              "| scene | size | method | slope | slope (RMSE) | steps used | floor | slope, every step |",
              "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for s in results.get("slopes", []):
        lines.append(f"| {s['scene']} | {s.get('width')} | {s['method']} | {_fmt(s['slope'])} | "
                     f"{_fmt(s.get('slope_rmse'))} | {s['points']} | {_fmt(s.get('floor_max_abs'))} | "
                     f"{_fmt(s.get('slope_all_points'))} |")
    lines.append("")
    if results.get("preint_vs_plain"):
        lines += ["## Pre-integration against plain sampling (max abs error at the same step)", "",
                  "Met where pre-integration's error is at most 1.1x plain sampling's, or where both are within the "
                  "run's float32 floor (the same floor as the slope fits).", "",
                  "| scene | size | step (voxel) | pre-integrated | plain | ratio | at the floor | met |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in results["preint_vs_plain"]:
            lines.append(f"| {r['scene']} | {r['width']} | {r['step_voxels']:g} | {_fmt(r['preint_max_abs'])} | "
                         f"{_fmt(r['plain_max_abs'])} | {r['ratio']:.2f} | {'yes' if r['at_floor'] else 'no'} | "
                         f"{'yes' if r['meets'] else 'no'} |")
        lines.append("")
    for scene, info in results["scenes"].items():
        lines += [f"## Scene `{scene}`: {info['title']}", "", info["notes"], "",
                  f"Reference: {info['reference']['seconds']:.1f} s to compute"
                  f"{' (cached)' if info['reference'].get('cached') else ''}, "
                  f"sub-steps {info['reference']['substeps']}, "
                  f"converged {info['reference']['converged']}, last refinement change "
                  f"{_fmt(info['reference']['max_change'])} (errors below about that are not resolved)."]
        if info.get("reference_vs_closed_form") is not None:
            lines.append(f"Reference against the closed form: max abs {_fmt(info['reference_vs_closed_form'])}.")
        lines.append("")
        for key, name in plots.get("pareto", {}).items():
            if key == scene or key.startswith(f"{scene}@"):
                lines += [f"![Pareto {key}]({name})", ""]
        lines += ["| renderer | size | method | step (voxel) | settings | time (ms) | whole frame (ms) | samples | "
                  "M samples/s | max abs | RMSE | p99 | PSNR | share > 0.5/255 |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in results["records"]:
            if r["scene"] != scene:
                continue
            err = r.get("error") or {}
            settings = ", ".join(f"{k}={v}" for k, v in r["settings"].items() if k not in ("features",))
            sps = r.get("samples_per_second")
            lines.append(
                f"| {r['renderer']} | {r.get('width')} | {r['method']} | {_fmt(r.get('step_voxels'))} | {settings} | "
                f"{_ms(r['time']['median'])} | {_ms((r.get('frame_time') or {}).get('median'))} | "
                f"{_fmt(r.get('samples'))} | {_fmt(sps / 1e6 if sps else None)} | "
                f"{_fmt(err.get('max_abs'))} | {_fmt(err.get('rmse'))} | {_fmt(err.get('p99'))} | "
                f"{_fmt(err.get('psnr'))} | "
                f"{_fmt(err.get('share_over'))} |")
        lines.append("")
    lines += ["## Peers: setup, model differences, failures", ""]
    for name, info in results.get("peers", {}).items():
        lines += [f"### {name}", "", info.get("summary", ""), ""]
        for note in info.get("notes", []):
            lines.append(f"* {note}")
        lines.append("")
    for key in ("steps", "convergence", "throughput"):
        if key in plots:
            lines += [f"![{key}]({plots[key]})", ""]
    Path(path).write_text("\n".join(lines), encoding="utf-8")


def _claims_sections(results: dict) -> list:
    """report.md's peer validation (every setting on the closed-form scenes) and equal-error tables (two scopes)."""
    from . import claims

    lines = []
    rows = claims.validation_rows(roundtrip(results))
    if rows:
        lines += ["## Peer validation: error against each peer's own floor (closed-form scenes)", "",
                  "| scene | size | peer | setting | time (ms) | max abs | floor | ratio | RMSE | floor | ratio | "
                  "p99 | floor | floor kind | within 2x |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in rows:
            e, f, q = r["error"], r["floor"], r["ratios"]
            lines.append(f"| {r['scene']} | {r['width']} | {r['peer']} | {r['method']}: {r['setting']} | "
                         f"{_ms(r['time'])} | {_fmt(e['max_abs'])} | {_fmt(f['max_abs'])} | {_fmt(q['max_abs'])} | "
                         f"{_fmt(e['rmse'])} | {_fmt(f['rmse'])} | {_fmt(q['rmse'])} | {_fmt(e['p99'])} | "
                         f"{_fmt(f['p99'])} | {r['kind']} | {'yes' if r['within'] else 'no'} |")
        lines.append("")
    block = claims.readme_block_lines(roundtrip(results), json_path="results.json")
    block = [x.replace("](docs/bench/", "](") for x in block[1:]]  # report.md sits beside the plots
    lines += ["## Headline block (as written to the README)", "", *block, ""]
    return lines


README_START = "<!-- bench-headline:start"
README_END = "<!-- bench-headline:end -->"


def readme_headline_lines(results: dict) -> list:
    """The README's headline table: per scene and peer, VolRay's time at the peer's best max error."""
    lines = ["| scene | peer | peer's best max error | peer time | VolRay time at that error | VolRay speed-up |",
             "| --- | --- | --- | --- | --- | --- |"]
    for row in headline(results):
        best = row["speedups"]["peer_best"]

        def seconds(x):
            return "-" if x is None else f"{x:.3g} s"

        speedup = f"{best['speedup']:.3g}x" if best.get("speedup") else "-"
        lines.append(f"| {row['scene']} | {row['peer']} | {_fmt(best['target'])} | {seconds(best['peer_seconds'])} | "
                     f"{seconds(best['volray_seconds'])} | {speedup} |")
    return lines


#: Real-data scenes: their equal-error table has its own README block (``REAL_START`` / ``REAL_END``) and its
#: results.json is kept under docs/bench/ so the figures can be traced.
REAL_SCENES = ("mri",)
REAL_START = "<!-- bench-real-data:start"
REAL_END = "<!-- bench-real-data:end -->"
REAL_RESULTS = "mri_results.json"


def drift_clause(machine: dict) -> str:
    """"; machine drift: ..." from results.json's ``machine.drift`` (a fixed VolRay frame timed before VolRay's sweep
    and after the peers), or "" for a run without it."""
    d = machine.get("drift")
    if not d:
        return ""
    return (f"; machine drift: a fixed VolRay frame ({d['scene']} fetch-only, {d['size']} x {d['size']}) took "
            f"{d['before'] * 1e3:.1f} ms before VolRay's sweep and {d['after'] * 1e3:.1f} ms after the peers "
            f"(x{d['ratio']:.2f})")


def readme_real_data_lines(results: dict, json_path: str = f"docs/bench/{REAL_RESULTS}") -> list:
    """The README's real-data block: equal-error speed-ups against each peer, and the frame-cost ratio."""
    machine = results["machine"]
    lines = [f"From `{json_path}` ({results.get('generated', '?')}; {machine.get('summary', '?')}; load average "
             f"{_fmt((machine.get('loadavg_start') or [None])[0])} at the start, "
             f"{_fmt((machine.get('loadavg_end') or [None])[0])} at the end{drift_clause(machine)}).", "",
             "| scene | size | peer | target | VolRay | VolRay method | peer | VolRay speed-up | in CPU time |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for row in equal_error_rows(results):
        if row["scene"] not in REAL_SCENES:
            continue
        for t in row["targets"]:
            volray = f"{_ms(t['volray_seconds'])} ms" if t["volray_seconds"] else "not reached"
            peer = f"{_ms(t['peer_seconds'])} ms" if t["peer_seconds"] else "not reached"
            speedup = f"{t['speedup']:.2f}x" if t["speedup"] else "-"
            cpu = f"{t['cpu_speedup']:.2f}x" if t.get("cpu_speedup") else "-"
            lines.append(f"| {row['scene']} | {row['width']}x{row['width']} | {row['peer']} | "
                         f"{t['metric'].replace('max_abs', 'max')} <= {t['label']} | {volray} | "
                         f"{t['volray_method'] or '-'} | {peer} | {speedup} | {cpu} |")
    cost = [r for r in frame_cost_rows(results) if r["scene"] in REAL_SCENES]
    if cost:
        lines += ["", "| scene | size | method | step 2 voxel | step 1 voxel | frame time ratio | samples ratio |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
        for r in cost:
            lines.append(f"| {r['scene']} | {r['width']}x{r['width']} | {r['method']} | {_ms(r['seconds_step2'])} ms | "
                         f"{_ms(r['seconds_step1'])} ms | {r['time_ratio']:.2f} | {r['samples_ratio']:.2f} |")
    return lines


def _replace_block(text: str, start_marker: str, end_marker: str, lines: list, readme: Path) -> str:
    start, end = text.find(start_marker), text.find(end_marker)
    if start < 0 or end < start:
        raise ValueError(f"{readme}: the {start_marker[5:]} markers are missing; nothing was changed")
    first_line_end = text.index("\n", start) + 1
    return text[:first_line_end] + "\n".join(lines) + "\n" + text[end:]


#: What the synthetic run's --update-readme keeps under docs/bench/ (with the plots report.md cites).
RUN_RESULTS = "results.json"


def roundtrip(results: dict) -> dict:
    """``results`` as a reader of its results.json sees them (non-finite floats as strings)."""
    return json.loads(json.dumps(_jsonable(results)))


def publish_run(results: dict, plot_dir: Path, bench_dir: Path) -> None:
    """Copy the run's results.json, report.md, the plots report.md cites and the machine description to
    ``bench_dir`` (plots of older runs lying in ``plot_dir`` stay behind)."""
    import re
    import shutil

    bench_dir.mkdir(parents=True, exist_ok=True)
    write_json(results, bench_dir / RUN_RESULTS)
    (bench_dir / "machine.json").write_text(json.dumps(_jsonable(results["machine"]), indent=1), encoding="utf-8")
    source = Path(plot_dir) / "report.md"
    if not source.exists():
        return
    shutil.copyfile(source, bench_dir / "report.md")
    for name in sorted(set(re.findall(r"\]\(([\w.-]+\.png)\)", source.read_text(encoding="utf-8")))):
        if (Path(plot_dir) / name).exists():
            shutil.copyfile(Path(plot_dir) / name, bench_dir / name)


def update_readme(results: dict, readme: Path, plot_dir: Path, docs_dir: Path) -> None:
    """Rewrite the README's benchmark blocks between their markers from this run, and copy what they cite.

    * the headline block (``claims.readme_block_lines``: run, peer validation, equal-error table, every
      figure of its prose), from the synthetic scenes, rendered from the run's results as stored; the run's
      results.json, report.md, plots and machine description go to ``docs/bench/`` (``publish_run``);
    * the real-data block, from the real-data scenes (``REAL_SCENES``); the run's results.json goes to
      ``docs/bench/mri_results.json`` and its real-data Pareto plots beside it.

    A run without either leaves the other block as it is.
    """
    import shutil

    from .claims import readme_block_lines

    text = readme.read_text(encoding="utf-8")
    rows = headline(results)
    synthetic = [r for r in rows if r["scene"] not in REAL_SCENES]
    real = [r for r in rows if r["scene"] in REAL_SCENES]
    if not synthetic and not real:
        raise ValueError("the run has no peer measurements: no README table to write")
    if synthetic:
        stored = roundtrip(results)
        text = _replace_block(text, README_START, README_END, readme_block_lines(stored), readme)
    if real:
        text = _replace_block(text, REAL_START, REAL_END, readme_real_data_lines(results), readme)
    readme.write_text(text, encoding="utf-8")
    if synthetic:
        publish_run(results, plot_dir, docs_dir / "bench")
    if real:
        (docs_dir / "bench").mkdir(parents=True, exist_ok=True)
        write_json(results, docs_dir / "bench" / REAL_RESULTS)
        for scene in REAL_SCENES:
            for plot in Path(plot_dir).glob(f"pareto_{scene}*.png"):
                shutil.copyfile(plot, docs_dir / "bench" / plot.name)
