"""How much of a frame's march is lanes waiting: samples per pixel against the most in each SIMD-sized block.

Run from the repository root (needs the headless GPU context of the tests)::

    .venv/bin/python -m tools.bench.lane_divergence [--size 512] [--step 0.5]

llvmpipe shades a block of neighbouring pixels as the lanes of one vector (8 floats with 256-bit registers) and
runs the march loop until the block's longest ray is done, so a block costs its most samples times its lanes. The
ratio of that to the samples taken is the loop's extra work where rays of one block differ (1 where they agree).
Printed per scene, with and without empty-space skipping, for blocks of 2 x 2 to 8 x 8 pixels. Jumps over empty
cells are taken in the same iteration as the segment that leaves them, so samples count the iterations but for at
most one per ray (the last jump).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
BLOCKS = ((2, 2), (4, 2), (4, 4), (8, 8))


def block_excess(samples: np.ndarray, width: int, height: int) -> float:
    """Sum over ``width x height`` pixel blocks of (their most samples x their pixels), over all samples.

    >>> block_excess(np.array([[1.0, 3.0], [1.0, 3.0]]), 2, 1)
    1.5
    """
    rows, cols = samples.shape
    blocks = samples[:rows - rows % height, :cols - cols % width].reshape(rows // height, height, cols // width,
                                                                           width)
    return float(blocks.max(axis=(1, 3)).sum() * width * height / max(samples.sum(), 1.0))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--step", type=float, default=0.5, help="step in voxels")
    parser.add_argument("--scenes", default="smoke,ct")
    args = parser.parse_args(argv)
    from .standalone import gpu_runner, scene_renderer

    run_on_gpu = gpu_runner()
    from volray.addon.core.quality import QualitySetting

    def job():
        rows = []
        for name in args.scenes.split(","):
            _scene, render = scene_renderer(name, args.size)
            for skipping in (False, True):
                frame = render(QualitySetting(args.step, False, 0.998, skipping=skipping), args.size, args.size)
                samples = np.asarray(frame.samples, np.float64)
                rows.append((name, skipping, int(samples.sum()), [block_excess(samples, w, h) for w, h in BLOCKS]))
        return rows

    for name, skipping, total, excess in run_on_gpu(job):
        cells = ", ".join(f"{w}x{h}: {e:.3f}" for (w, h), e in zip(BLOCKS, excess, strict=True))
        print(f"{name:6s} {'skipping' if skipping else 'plain   '} {total:>10d} samples; block max / samples: {cells}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
