"""Statistics and report writing for ``./volray bench`` (pure Python + numpy; no bpy, no matplotlib).

The functions here are what the numbers in ``out/bench/report.md`` mean, and are covered by
``tests/core/test_bench_report.py``:

* ``timing_stats``: median (the reported time), quartiles, min and max of the timed runs;
* ``pareto_front``: the (time, error) points no other point beats in both;
* ``fit_slope``: least-squares slope of log(error) against log(step): the convergence order;
* ``time_to_error``: time needed to reach an error target along a Pareto front, interpolated
  log-log between the two front points that bracket it (``None`` if no point reaches it);
* ``speedups``: a peer's time-to-error divided by VolRay's, per target.
"""

from __future__ import annotations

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


def speedups(volray_points, peer_points, targets=ERROR_TARGETS) -> dict:
    """Per target: VolRay's and the peer's time-to-error and ``peer / volray`` (None where either fails).

    >>> speedups([(1.0, 1e-4)], [(10.0, 1e-4)], targets=(1e-3,))["0.001"]["speedup"]
    10.0
    """
    out = {}
    for target in targets:
        tv, tp = time_to_error(volray_points, target), time_to_error(peer_points, target)
        out[f"{target:.6g}"] = {"target": target, "volray_seconds": tv, "peer_seconds": tp,
                                "speedup": (tp / tv) if (tv and tp) else None}
    out["peer_best"] = at_peer_best(volray_points, peer_points)
    return out


def at_peer_best(volray_points, peer_points) -> dict:
    """Equal error at the peer's most accurate setting: its error and time, VolRay's time to match it.

    >>> at_peer_best([(1.0, 1e-2), (2.0, 1e-4)], [(30.0, 1e-2), (90.0, 5e-3)])["speedup"] > 40
    True
    """
    finite = [(t, e) for t, e in peer_points if math.isfinite(t) and math.isfinite(e)]
    if not finite:
        return {"target": None, "volray_seconds": None, "peer_seconds": None, "speedup": None}
    best = min(finite, key=lambda p: (p[1], p[0]))
    tv = time_to_error(volray_points, best[1])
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


def volray_points(records, scene, family=None):
    """``(time, max_abs)`` of VolRay records of a scene (optionally one method family)."""
    return [(r["time"]["median"], r["error"]["max_abs"]) for r in records
            if r["renderer"] == "volray" and r["scene"] == scene and r["method"] != "fetch_only"
            and (family is None or r["family"] == family)]


def peer_points(records, scene, renderer):
    return [(r["time"]["median"], r["error"]["max_abs"]) for r in records
            if r["renderer"] == renderer and r["scene"] == scene and r.get("error")]


def headline(results: dict) -> list:
    """Rows of the headline table: per scene and peer, time to 1/255 and 1e-3 and VolRay's speed-up."""
    rows = []
    records = results["records"]
    for scene in results["scenes"]:
        vp = volray_points(records, scene)
        for peer in sorted({r["renderer"] for r in records if r["renderer"] != "volray" and r["scene"] == scene}):
            pp = peer_points(records, scene, peer)
            rows.append({"scene": scene, "peer": peer, "speedups": speedups(vp, pp)})
    return rows


def fetch_share_rows(results: dict) -> list:
    """Per scene and shader family: median samples/s over steps, and its share of fetch_only at the same steps."""
    rows = []
    records = [r for r in results["records"] if r["renderer"] == "volray"]
    for scene in results["scenes"]:
        fetch = {r["step_voxels"]: r["samples_per_second"] for r in records
                 if r["scene"] == scene and r["method"] == "fetch_only" and r["samples_per_second"]}
        for method in sorted({r["method"] for r in records if r["scene"] == scene and r["method"] != "fetch_only"}):
            shares, rates = [], []
            for r in records:
                if r["scene"] == scene and r["method"] == method and r["step_voxels"] in fetch \
                        and r["samples_per_second"] and r["settings"].get("early_termination") == results["config"][
                            "default_early_termination"]:
                    rates.append(r["samples_per_second"])
                    shares.append(r["samples_per_second"] / fetch[r["step_voxels"]])
            if rates:
                rows.append({"scene": scene, "method": method, "samples_per_second": float(np.median(rates)),
                             "fetch_share": float(np.median(shares)),
                             "fetch_samples_per_second": float(np.median(list(fetch.values())))})
    return rows


def write_markdown(results: dict, path: Path, plots: dict) -> None:
    """The human report: setup, headline ratios, per-scene tables, slopes, peer notes, plots."""
    cfg = results["config"]
    lines = [f"# VolRay speed-versus-error benchmark ({'quick' if cfg['quick'] else 'full'})", ""]
    lines += [f"Generated by `./volray bench{' --quick' if cfg['quick'] else ''}` on {results['machine']['summary']}.",
              f"Images {cfg['width']}x{cfg['height']}; timings are medians of {cfg['runs']} runs after "
              f"{cfg['warmup']} warm-up run(s); shader compile and table/upload setup are reported apart. "
              f"Errors are against the float64 reference (`addon.core.reference.render_reference`, same trilinear "
              f"reconstruction and baked TF table), linear premultiplied RGBA"
              + (f", on the pixels [::{cfg['error_stride']}, ::{cfg['error_stride']}] (a lattice of pixel centres)"
                 if cfg["error_stride"] > 1 else "") + ".", ""]
    lines += ["## Headline: time to reach a max error, and VolRay's speed-up at equal error", "",
              "| scene | peer | VolRay @1/255 (ms) | peer @1/255 (ms) | speed-up | VolRay @1e-3 (ms) | "
              "peer @1e-3 (ms) | speed-up | peer's best max error | peer (ms) | VolRay at that error (ms) | speed-up |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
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
        lines.append("| " + " | ".join([row["scene"], row["peer"], *cell(a), *cell(b), *tail]) + " |")
    lines += ["", "'not reached': no measured setting of that renderer got the max error below the target. "
              "The last four columns compare at the peer's own best max error (equal error by construction).", ""]
    shares = fetch_share_rows(results)
    if shares:
        lines += ["## Throughput against the fetch-only limit", "",
                  "Median over steps of samples/s (samples actually taken, FrameResult.samples) and its share of "
                  "the `fetch_only` mode (one trilinear fetch per step, nothing else) at the same steps.", "",
                  "| scene | method | M samples/s | share of fetch-only |", "| --- | --- | --- | --- |"]
        for r in shares:
            lines.append(f"| {r['scene']} | {r['method']} | {r['samples_per_second'] / 1e6:.1f} | "
                         f"{r['fetch_share'] * 100:.0f} % |")
        lines.append("")
    lines += ["## Convergence slopes (max abs error against step, log-log)", "",
              "| scene | method | slope | steps used |", "| --- | --- | --- | --- |"]
    for s in results.get("slopes", []):
        lines.append(f"| {s['scene']} | {s['method']} | {_fmt(s['slope'])} | {s['points']} |")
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
        if scene in plots.get("pareto", {}):
            lines += [f"![Pareto {scene}]({plots['pareto'][scene]})", ""]
        lines += ["| renderer | method | step (voxel) | settings | time (ms) | samples | M samples/s | max abs | "
                  "RMSE | PSNR | share > 0.5/255 |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in results["records"]:
            if r["scene"] != scene:
                continue
            err = r.get("error") or {}
            settings = ", ".join(f"{k}={v}" for k, v in r["settings"].items() if k not in ("features",))
            sps = r.get("samples_per_second")
            lines.append(
                f"| {r['renderer']} | {r['method']} | {_fmt(r.get('step_voxels'))} | {settings} | "
                f"{_ms(r['time']['median'])} | {_fmt(r.get('samples'))} | {_fmt(sps / 1e6 if sps else None)} | "
                f"{_fmt(err.get('max_abs'))} | {_fmt(err.get('rmse'))} | {_fmt(err.get('psnr'))} | "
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


def update_readme(results: dict, readme: Path, plot_dir: Path, docs_dir: Path) -> None:
    """Rewrite the README's headline table between its markers and copy the CT Pareto plot to docs/."""
    import shutil

    text = readme.read_text(encoding="utf-8")
    start, end = text.find(README_START), text.find(README_END)
    if start < 0 or end < start:
        raise ValueError(f"{readme}: the bench-headline markers are missing; nothing was changed")
    first_line_end = text.index("\n", start) + 1
    body = "\n".join(readme_headline_lines(results)) + "\n"
    readme.write_text(text[:first_line_end] + body + text[end:], encoding="utf-8")
    plot = plot_dir / "pareto_ct.png"
    if plot.exists():
        shutil.copyfile(plot, docs_dir / "pareto_ct.png")
