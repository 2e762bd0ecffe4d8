"""What a tighter early termination costs: benchmark frames at one step, timed at several thresholds, interleaved.

Run from the repository root (needs the headless GPU context of the tests)::

    .venv/bin/python -m tools.bench.early_termination_cost [--runs 7] [--json docs/bench/early_termination_cost.json]

The thresholds are those ``core.quality.early_termination_for`` gives the batch command's targets with a tenth and a
fiftieth of the target left to the bias, the sweep's 0.998, and 1 (off). Each scene is drawn with the product's draw
items (skipping on), every threshold once untimed, then the thresholds in turn ``runs`` times; medians are printed.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: (scene, image size, step in voxels, pre-integrated): the scenes whose --max-error rows sit nearest 1.5x.
CASES = (("ct", 512, 0.25, False), ("smoke", 512, 0.3, False), ("sharp", 128, 0.5, True))
TARGETS = (1 / 255, 1e-3)
SHARES = (0.1, 0.02)


def thresholds() -> list:
    """0.998, 1 - share * target for each share and target, and 1, sorted."""
    values = {0.998, 1.0} | {round(1.0 - share * target, 12) for share in SHARES for target in TARGETS}
    return sorted(values)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--json", type=Path, default=None, help="write the rows here")
    args = parser.parse_args(argv)
    from .standalone import gpu_runner, scene_renderer

    run_on_gpu = gpu_runner()
    from volray.addon.core.quality import QualitySetting

    def job():
        rows = []
        for name, size, step, preintegrated in CASES:
            _scene, render = scene_renderer(name, size)
            settings = {a: QualitySetting(step, preintegrated, a) for a in thresholds()}
            for setting in settings.values():
                render(setting, size, size)
            times = {a: [] for a in settings}
            samples = {}
            for _ in range(args.runs):
                for a, setting in settings.items():
                    frame = render(setting, size, size)
                    times[a].append(frame.seconds)
                    samples[a] = frame.total_samples
            rows.append({"scene": name, "size": size, "step_voxels": step, "preintegrated": preintegrated,
                         "runs": args.runs, "thresholds": [
                             {"early_termination": a, "median_seconds": statistics.median(times[a]),
                              "samples": samples[a]} for a in settings]})
        return rows

    rows = run_on_gpu(job)
    for row in rows:
        base = next(t for t in row["thresholds"] if t["early_termination"] == 0.998)
        cells = ", ".join(f"{t['early_termination']:.6g}: {t['median_seconds'] * 1e3:.1f} ms "
                          f"({t['samples'] / base['samples']:.3f}x samples)" for t in row["thresholds"])
        print(f"{row['scene']} {row['size']} step {row['step_voxels']}: {cells}")
    if args.json:
        args.json.write_text(json.dumps({"command": "python -m tools.bench.early_termination_cost "
                                         + " ".join(argv if argv is not None else sys.argv[1:]),
                                         "rows": rows}, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
