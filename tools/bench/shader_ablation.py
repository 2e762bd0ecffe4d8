"""Where a segment's time goes: the renderer's march timed against copies of it with one part taken out.

Run from the repository root (needs the headless GPU context of the tests)::

    .venv/bin/python -m tools.bench.shader_ablation [--ablations no_lut,alu] [--scenes dense,smoke]
        [--variants plain,fetch] [--size 384] [--runs 9]

Each ablation is a copy of ``gpu_shaders/`` with a few lines replaced (``ABLATIONS``: most give a wrong image, on
purpose: they measure what a part costs, not a way to render), timed beside the product's shaders by
``tools/bench/skipping_speed.py --alt`` (interleaved frame by frame, medians, samples counted). An ablation whose
text is no longer in the shaders is an error, not a silent no-op (``tests/tools/test_shader_ablation.py``).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SHADERS = ROOT / "gpu_shaders"

_SERIES = ("composite_lib.glsl", "  if (x < 0.03) {\n    return x * (1.0 - x * (0.5 - x * (1.0 / 6.0)));\n  }\n", "")
_DEPTH = ("march_composite.glsl", "if (!(m.depth > NO_DEPTH) && opacity >= params.frame.w) {", "if (false) {")
_FOLD = ("march_composite.glsl", "if ((seg.steps & (COMPOSITE_BLOCK - 1)) == 0) {", "if (false) {")
_TERMINATION = ("march_composite.glsl", "return (opacity >= params.march.z) ? STEP_DONE : STEP_NEXT;",
                "return STEP_NEXT;")
#: name -> (what it takes out, edits (file in gpu_shaders, text, replacement)).
ABLATIONS = {
    "no_lut": ("the LUT lookup (the value stands in for colour and extinction)",
               [("classify_lib.glsl", "return fetch_lut(lut_coord(value));",
                 "return vec4(value, value, value, value * 0.01);")]),
    "no_series": ("the Taylor branch of the segment opacity", [_SERIES]),
    "no_depth": ("the depth pass's test", [_DEPTH]),
    "no_fold": ("the two-level sums' fold", [_FOLD]),
    "no_termination": ("early ray termination's test", [_TERMINATION]),
    "alu": ("the series, depth, fold and termination together", [_SERIES, _DEPTH, _FOLD, _TERMINATION]),
    "alu_exp": ("those and the exp of the segment opacity",
                [_SERIES, _DEPTH, _FOLD, _TERMINATION,
                 ("composite_lib.glsl", "return 1.0 - exp(-x);", "return min(x, 1.0);")]),
    "termination_as_end": ("early termination by ending the segment range (no break of its own)",
                           [("march_composite.glsl", _TERMINATION[1],
                             "seg.t_end = (opacity >= params.march.z) ? -3.0e38 : seg.t_end;\n  return STEP_NEXT;")]),
    "no_cell_fetch": ("skipping's macro-cell fetch (every cell occupied: the same image only where no cell is "
                      "empty, the dense scene)",
                      [("skipping_lib.glsl", "float distance = texelFetch(occupancy_tx, cell, 0).r * 255.0;",
                        "float distance = float(cell.x + cell.y + cell.z) * 1e-30;")]),
}


def ablated_copy(name: str, into: Path, source: Path = SHADERS) -> Path:
    """A copy of ``source`` under ``into/name`` with ablation ``name``'s edits made; ValueError where an edit's
    text is not in its file exactly once."""
    target = into / name
    shutil.copytree(source, target, ignore=shutil.ignore_patterns("__pycache__", "*.py"))
    for filename, text, replacement in ABLATIONS[name][1]:
        path = target / filename
        content = path.read_text(encoding="utf-8")
        if content.count(text) != 1:
            raise ValueError(f"ablation {name!r}: {filename} holds {content.count(text)} copies of {text!r}, not 1; "
                             "update tools/bench/shader_ablation.py to the shaders")
        path.write_text(content.replace(text, replacement), encoding="utf-8")
    return target


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ablations", default=",".join(ABLATIONS), help="comma-separated, of: " + ", ".join(ABLATIONS))
    parser.add_argument("--scenes", default="dense,smoke")
    parser.add_argument("--variants", default="plain,fetch")
    parser.add_argument("--size", type=int, default=384)
    parser.add_argument("--runs", type=int, default=9)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    names = args.ablations.split(",")
    for name in names:
        print(f"{name}: {ABLATIONS[name][0]}")
    from . import skipping_speed

    with tempfile.TemporaryDirectory(prefix="volray_ablation_") as tmp:
        alts = []
        for name in names:
            alts += ["--alt", f"{name}={ablated_copy(name, Path(tmp))}"]
        rest = ["--scenes", args.scenes, "--variants", args.variants, "--size", str(args.size), "--runs",
                str(args.runs)] + (["--json", str(args.json)] if args.json else [])
        return skipping_speed.main(alts + rest)


if __name__ == "__main__":
    sys.exit(main())
