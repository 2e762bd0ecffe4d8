"""PNG plots of results.json (matplotlib, Agg backend): Pareto per scene, error vs step, throughput."""

from __future__ import annotations

import math
from pathlib import Path

from .report import _widths, pareto_front


def _finite(x):
    return x is not None and isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def make_plots(results: dict, out: Path) -> dict:
    """Write the plots under ``out`` and return their paths relative to ``out`` (for report.md)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    paths = {"pareto": {}}
    records = [r for r in results["records"] if r.get("error") and _finite(r["error"].get("max_abs"))]
    pareto_keys = [(scene, width) for scene in results["scenes"] for width in _widths(records, scene)]
    several = len({w for _s, w in pareto_keys}) > 1
    for scene, width in pareto_keys:
        fig, ax = plt.subplots(figsize=(7.5, 5.0))
        groups = {}
        for r in records:
            if r["scene"] != scene or r.get("width") != width:
                continue
            key = r["method"] if r["renderer"] == "volray" else r["renderer"]
            groups.setdefault((r["renderer"], key), []).append((r["time"]["median"] * 1e3, r["error"]["max_abs"]))
        if not groups:
            plt.close(fig)
            continue
        for (renderer, key), pts in sorted(groups.items()):
            pts.sort()
            style = "-o" if renderer == "volray" else "--s"
            ax.plot([p[0] for p in pts], [p[1] for p in pts], style, ms=4, lw=1, label=key if renderer == "volray"
                    else f"{key} (peer)", alpha=0.85)
        allpts = [p for pts in groups.values() for p in pts]
        front = [allpts[i] for i in pareto_front(allpts)]
        ax.plot([p[0] for p in front], [p[1] for p in front], "k:", lw=2, label="Pareto front (all)")
        for target, name in ((1 / 255, "1/255"), (1e-3, "1e-3")):
            ax.axhline(target, color="grey", lw=0.8, ls="-.")
            ax.text(ax.get_xlim()[0] if False else min(p[0] for p in allpts), target, f" {name}", va="bottom",
                    fontsize=7, color="grey")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("time per frame (ms, median)")
        ax.set_ylabel("max abs error vs float64 reference")
        size = width or results["config"]["width"]
        ax.set_title(f"{scene}: {results['scenes'][scene]['title']} ({size}x{size})")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6, ncol=2)
        name = f"pareto_{scene}_{width}.png" if several else f"pareto_{scene}.png"
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        paths["pareto"][f"{scene}@{width}" if several else scene] = name

    # Error against step with fitted slopes (base families, default settings).
    base = ("pow", "extinction", "preint")
    scenes = list(results["scenes"])
    cols = min(3, len(scenes)) or 1
    rows = math.ceil(len(scenes) / cols) or 1
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    slope_of = {(s["scene"], s["method"], s.get("width") or 0): s["slope"] for s in results.get("slopes", [])}
    for ax, scene in zip(axes.ravel(), scenes, strict=False):  # the grid may have more axes than scenes
        for method in base:
            for width in _widths(records, scene):
                pts = sorted((r["step_voxels"], r["error"]["max_abs"]) for r in records
                             if r["renderer"] == "volray" and r["scene"] == scene and r["method"] == method
                             and r.get("width") == width)
                if not pts:
                    continue
                slope = slope_of.get((scene, method, width or 0), float("nan"))
                label = f"{method}{f' {width}px' if several else ''} (slope {slope:.2f})"
                ax.plot([p[0] for p in pts], [p[1] for p in pts], "-o", ms=3, label=label)
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_title(scene, fontsize=9)
        ax.set_xlabel("step (voxels)", fontsize=8)
        ax.set_ylabel("max abs error", fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6)
    for ax in axes.ravel()[len(scenes):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(out / "convergence.png", dpi=110)
    plt.close(fig)
    paths["convergence"] = "convergence.png"

    # Samples per second per shader variant against fetch-only.
    vr = [r for r in results["records"] if r["renderer"] == "volray" and r.get("samples_per_second")
          and r["settings"].get("early_termination") == results["config"]["default_early_termination"]
          and "/" not in r["method"]]
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    for ax, scene in zip(axes.ravel(), scenes, strict=False):  # the grid may have more axes than scenes
        methods = sorted({r["method"] for r in vr if r["scene"] == scene}, key=lambda m: (m != "fetch_only", m))
        for method in methods:
            for width in _widths(vr, scene):
                pts = sorted((r["step_voxels"], r["samples_per_second"] / 1e6) for r in vr
                             if r["scene"] == scene and r["method"] == method and r.get("width") == width)
                if pts:
                    ax.plot([p[0] for p in pts], [p[1] for p in pts], "k--o" if method == "fetch_only" else "-o",
                            ms=3, label=f"{method}{f' {width}px' if several else ''}")
        ax.set_xscale("log", base=2)
        ax.set_title(scene, fontsize=9)
        ax.set_xlabel("step (voxels)", fontsize=8)
        ax.set_ylabel("M samples/s", fontsize=8)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6)
    for ax in axes.ravel()[len(scenes):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(out / "throughput.png", dpi=110)
    plt.close(fig)
    paths["throughput"] = "throughput.png"
    return paths
