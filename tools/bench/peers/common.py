"""Helpers shared by the peer processes (pure; no bpy)."""

from __future__ import annotations

import json
import resource
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def parse(argv, prog):
    import argparse

    p = argparse.ArgumentParser(prog=prog)
    p.add_argument("--scene", required=True)
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--out", required=True)
    p.add_argument("--quick", action="store_true")
    return p.parse_args(argv)


def peak_rss() -> int:
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def write(out, peer, scene, records, info):
    Path(out).mkdir(parents=True, exist_ok=True)
    (Path(out) / f"{peer}_{scene}.json").write_text(json.dumps({"records": records, "info": info}, indent=1))


def record(peer, scene, method, settings, times, width, height, image_path, extra=None):
    from tools.bench.report import timing_stats

    r = {"renderer": peer, "scene": scene, "method": method, "family": peer, "settings": settings,
         "step_voxels": settings.get("step_voxels"), "width": width, "height": height, "time": timing_stats(times),
         "samples": None, "samples_per_second": None, "memory": {"host_peak_rss_bytes": peak_rss()},
         "image_path": str(image_path), "error": None}
    r.update(extra or {})
    return r
