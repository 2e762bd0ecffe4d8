"""Where a segment's time goes: the product shaders timed beside copies with one piece of work taken out.

Run from the repository root (needs the headless GPU context of the tests)::

    LP_NUM_THREADS=1 .venv/bin/python -m tools.bench.cost_breakdown [--json docs/bench/cost_breakdown.json]

Each ablation is a copy of ``gpu_shaders/`` with one edit (a text replacement that must apply, so an ablation
that no longer matches the shaders fails loudly instead of timing the product twice). The copies draw wrong
images on purpose: they are for timing only, interleaved frame by frame with the product shader in one process
(``tools/bench/skipping_speed.py``), and a part's cost is the product's time minus the copy's, as a share of the
product's. The fetch-only mode (one trilinear fetch per segment, nothing else) is timed beside them.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: name -> (what it takes out, the variants it applies to, [(file, old text, new text)])
ABLATIONS = {
    "no_lut": ("the LUT lookup of plain sampling (classification from the value's LUT coordinate, no texture)",
               ("plain", "skip"),
               [("classify_lib.glsl", "vec4 classify(float value)\n{\n  return fetch_lut(lut_coord(value));\n}",
                 "vec4 classify(float value)\n{\n  float c = lut_coord(value);\n  return vec4(c, c, c, 3.0 * c);\n}")]),
    "no_exp": ("the segment opacity's exp (opacity = clamp(tau, 0, 1))", ("plain", "skip", "preint"),
               [("composite_lib.glsl", "  x = clamp(x, 0.0, 80.0);\n  if (x < 0.03) {\n"
                 "    return x * (1.0 - x * (0.5 - x * (1.0 / 6.0)));\n  }\n  return 1.0 - exp(-x);",
                 "  return clamp(x, 0.0, 1.0);")]),
    "no_fold": ("the two-level sums' fold every 64 segments", ("plain", "skip"),
                [("march_composite.glsl", "  if ((seg.steps & (COMPOSITE_BLOCK - 1)) == 0) {"
                  " /* steps count jumps too: at most 64 segments a block */\n"
                  "    composite_fold(m.acc, state.block, state.remaining);\n  }\n", "")]),
    "no_table": ("pre-integration's table reads (4 texelFetch per point, 4 points a segment)", ("preint",),
                 [("preint_lib.glsl", "  q.node = texelFetch(preint_tx, ivec2(q.i, 2), 0);\n"
                   "  q.slope = texelFetch(preint_tx, ivec2(q.i + 1, 2), 0) - q.node;\n"
                   "  q.hi = texelFetch(preint_tx, ivec2(q.i, 0), 0);",
                   "  q.node = vec4(0.001 * q.p);\n  q.slope = vec4(0.002 * q.p);\n  q.hi = vec4(0.003 * q.p);"),
                  ("preint_lib.glsl", "  q.lo = texelFetch(preint_tx, ivec2(q.i, 1), 0) + part;", "  q.lo = part;")]),
}


def ablated_copy(name: str, folder: Path) -> Path:
    """``gpu_shaders/`` copied into ``folder / name`` with the ablation's edits applied (each must match once)."""
    target = folder / name / "gpu_shaders"
    shutil.copytree(ROOT / "gpu_shaders", target, ignore=shutil.ignore_patterns("__pycache__"))
    for file, old, new in ABLATIONS[name][2]:
        path = target / file
        text = path.read_text(encoding="utf-8")
        if text.count(old) != 1:
            raise RuntimeError(f"ablation {name}: its text is not found once in gpu_shaders/{file}; update "
                               f"tools/bench/cost_breakdown.py to the shader")
        path.write_text(text.replace(old, new), encoding="utf-8")
    return target


def shares(rows: list) -> list:
    """Per scene and variant: the product's time, fetch-only's, and each ablated part's share of the product's.

    >>> shares([{"scene": "s", "variant": "plain", "new": [2.0, 10], "no_exp": [1.5, 10]},
    ...         {"scene": "s", "variant": "fetch", "new": [1.0, 10]}])[0]["parts"]
    {'no_exp': 0.25}
    """
    fetch = {r["scene"]: r["new"][0] for r in rows if r["variant"] == "fetch"}
    out = []
    for r in rows:
        if r["variant"] == "fetch":
            continue
        total = r["new"][0]
        parts = {k: round((total - v[0]) / total, 4) for k, v in r.items() if k in ABLATIONS}
        out.append({"scene": r["scene"], "variant": r["variant"], "seconds": total, "samples": r["new"][1],
                    "fetch_only_seconds": fetch.get(r["scene"]),
                    "fetch_only_share_of_time": round(fetch[r["scene"]] / total, 4) if r["scene"] in fetch else None,
                    "parts": parts})
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default="smoke,ct")
    parser.add_argument("--size", type=int, default=384)
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    from . import skipping_speed

    rows = []
    with tempfile.TemporaryDirectory(prefix="volray-ablations-") as tmp:
        for variant in ("plain", "skip", "preint", "fetch"):
            alts = [f"{name}={ablated_copy(name, Path(tmp) / variant)}" for name, (_, applies, _) in
                    ABLATIONS.items() if variant in applies]
            out = Path(tmp) / f"{variant}.json"
            skipping_speed.main(["--scenes", args.scenes, "--variants", variant, "--size", str(args.size),
                                 "--runs", str(args.runs), "--json", str(out)]
                                + [x for alt in alts for x in ("--alt", alt)])
            rows += json.loads(out.read_text(encoding="utf-8"))["rows"]
    result = {"command": "python -m tools.bench.cost_breakdown " + " ".join(sys.argv[1:] if argv is None else argv),
              "size": args.size, "runs": args.runs, "step_voxels": 0.5,
              "ablations": {k: v[0] for k, v in ABLATIONS.items()}, "rows": rows, "shares": shares(rows)}
    for s in result["shares"]:
        print(f"{s['scene']:6s} {s['variant']:7s} {s['seconds'] * 1e3:7.1f} ms, fetch-only "
              f"{s['fetch_only_share_of_time']:.0%} of it; " + ", ".join(f"{k} {v:.0%}" for k, v in s["parts"].items()))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
