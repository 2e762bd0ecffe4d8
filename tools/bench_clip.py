"""Cost of clipping: one composite frame with the clip feature off, on without cutting, and with half cut away.

``./volray python -m tools.bench_clip``: median ray-casting time of 5 frames (after 2 warm-ups), 256x256 pixels,
a 64^3 volume, headless GPU (llvmpipe without a GPU).
"""

import sys

import numpy as np

sys.path[:0] = ["tests/support", "."]  # the GPU harness and the test scenes

CASES = ("off", "on, cuts nothing", "on, half cut away")


def main() -> None:
    from tools.volray_dev import registered_extension

    registered_extension()
    from gpu_harness import run_on_gpu
    from scenes import camera, smooth_random_volume, smooth_tf, world_voxel

    from volray.addon.core.clipping import Clipping, plane_from_point_normal
    from volray.addon.render import draw_items, raycast
    from volray.addon.render.params import MarchSettings

    array, t2w, tf = smooth_random_volume((64, 64, 64)), np.eye(4), smooth_tf()
    voxel = world_voxel(t2w, array.shape)
    view, proj = camera("outside")
    cuts = dict(zip(CASES, (None, Clipping((plane_from_point_normal((0, 0, -5), (0, 0, 1)),)),
                            Clipping((plane_from_point_normal((0.5, 0.5, 0.5), (0.3, -0.5, 0.8)),))), strict=True))
    march = MarchSettings(0.5 * voxel, early_termination=1.0)

    def job():
        out = {}
        for name, clipping in cuts.items():
            item = draw_items.make_draw_item(array, t2w, tf, step_world=march.step_world, voxel_size=voxel,
                                             clipping=clipping)
            cache = raycast.FrameCache()
            frames = [raycast.render_frame([item], view, proj, 256, 256, march, cache=cache) for _ in range(7)]
            out[name] = (float(np.median([f.seconds for f in frames[2:]])), frames[-1].total_samples)
        return out

    for name, (seconds, samples) in run_on_gpu(job).items():
        print(f"clipping {name:18s} {seconds * 1000:7.1f} ms  {samples:>10,} samples")


if __name__ == "__main__":
    main()
