"""Set-up shared by the benchmark's standalone GPU tools (``python -m tools.bench.<tool>``)."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def gpu_runner():
    """The tests' ``run_on_gpu`` (headless GPU context), with this checkout loaded as the ``volray`` package."""
    sys.path.insert(0, str(ROOT))
    from tools.volray_dev import load_extension

    load_extension()
    sys.path.insert(0, str(ROOT / "tests" / "support"))
    from gpu_harness import run_on_gpu

    return run_on_gpu


def scene_renderer(name: str, size: int):
    """``(scene, render)``: a full benchmark scene and ``render(QualitySetting, width, height)`` through the product's
    draw items, as the ``--max-error`` records draw (``max_error._renderer``), at a ``size x size`` camera."""
    from .max_error import _renderer
    from .scenes import make_scene, scene_camera

    scene = make_scene(name, False)
    view, proj = scene_camera(scene, size, size)
    return scene, _renderer(scene, view, proj)
