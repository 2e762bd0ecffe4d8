"""Plain sampling's segment value: the midpoint rule against the old front-value rule, in the float64 replay.

    ./volray python -m tools.bench.sampling_rules [--size 128] [--scenes box,ramp,...] [--out out/bench]

Both rules cut the ray into the same exact-length segments (docs/CONVENTIONS.md, "Segments"; no jitter) and
classify each segment by one trilinear sample: at its midpoint (VolRay since issue 19, second order in the step
on smooth data) or at its front end (VolRay before, first order). The replay is float64 and CPU only, so the
difference is the rule alone; each image is compared with the benchmark's float64 reference of the scene
(``references.reference_image``, cached like the benchmark's). The midpoint replay is checked against
``core.reference.render_rays_stepped`` (the GPU's discretisation) on every image.

Writes ``sampling_rules.json`` and ``sampling_rules.md`` (errors per step, which rule is better at each step,
and the fitted slopes: ``report.fit_slope`` of max abs error against step) to the output folder.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
STEPS = (2.0, 1.0, 0.5, 0.25, 0.125)
SMOOTH = ("ramp", "sphere", "smoke")  # smooth data and TF: where second order shows (box: exact at any step)


def replay(scene, width, height, step_voxels, rule: str) -> np.ndarray:
    """Float64 image with one sample per segment at its ``'mid'``-point or its ``'front'`` end."""
    from volray.addon.core.camera import pixel_rays, ray_box_intersect, world_rays_to_texture
    from volray.addon.core.reference import sample_trilinear
    from volray.addon.core.segment_optics import composite_front_to_back, segment_opacity

    from .scenes import scene_camera

    dt = step_voxels * scene.voxel_size
    origins, dirs = pixel_rays(*scene_camera(scene, width, height), width, height)
    o_tex, d_tex = world_rays_to_texture(origins.reshape(-1, 3), dirs.reshape(-1, 3), scene.texture_to_world)
    t_start, t_end, hit = ray_box_intersect(o_tex, d_tex)
    lut = scene.lut()
    array = np.asarray(scene.array, np.float64)
    out = np.zeros((len(hit), 4))
    index = np.nonzero(hit)[0]
    chunk = max(1, (1 << 19) // (int((t_end - t_start)[hit].max(initial=0.0) / dt) + 3))
    for c0 in range(0, len(index), chunk):
        idx = index[c0:c0 + chunk]
        t0, t1 = t_start[idx], t_end[idx]
        k = np.arange(int(np.ceil(((t1 - t0) / dt).max())) + 1)
        edges = np.concatenate([t0[:, None], np.minimum(t0[:, None] + (k[None, :] + 1) * dt, t1[:, None])], axis=1)
        length = np.diff(edges, axis=1)
        where = edges[:, :-1] if rule == "front" else 0.5 * (edges[:, :-1] + edges[:, 1:])
        points = o_tex[idx][:, None, :] + where[..., None] * d_tex[idx][:, None, :]
        rgb, kappa = lut.lookup(sample_trilinear(array, points))
        opacity = segment_opacity(kappa * length)
        out[idx] = composite_front_to_back(rgb * opacity[..., None], opacity)
    return out.reshape(height, width, 4)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="tools.bench.sampling_rules", description=__doc__.splitlines()[0])
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--scenes", default="box,ramp,sphere,smoke,ct,sharp")
    p.add_argument("--out", default=str(ROOT / "out" / "bench"))
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from tools.volray_dev import load_extension

    load_extension()
    from volray.addon.core.camera import pixel_rays
    from volray.addon.core.metrics import image_error
    from volray.addon.core.reference import render_rays_stepped

    from .references import reference_image
    from .report import fit_slope
    from .scenes import make_scene, scene_camera

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    size = args.size
    rows, fits = [], []
    for name in [s for s in args.scenes.split(",") if s]:
        scene = make_scene(name)
        ref, ref_info = reference_image(scene, True, size, size, 1, out / "cache")
        per_rule = {"mid": [], "front": []}
        for step in STEPS:
            start = time.perf_counter()
            images = {rule: replay(scene, size, size, step, rule) for rule in per_rule}
            # The midpoint replay is the GPU's discretisation (core.reference.render_rays_stepped), in float64.
            o, d = pixel_rays(*scene_camera(scene, size, size), size, size)
            stepped, _ = render_rays_stepped(scene.array, scene.texture_to_world, scene.lut().lookup, o, d,
                                             step * scene.voxel_size)
            check = float(np.abs(stepped - images["mid"]).max())
            errors = {rule: image_error(img, ref) for rule, img in images.items()}
            for rule in per_rule:
                per_rule[rule].append((step, errors[rule]["max_abs"], errors[rule]["rmse"]))
            rows.append({"scene": name, "step_voxels": step, "mid": errors["mid"], "front": errors["front"],
                         "mid_vs_render_rays_stepped": check,
                         "mid_not_worse": errors["mid"]["max_abs"] <= errors["front"]["max_abs"]
                         and errors["mid"]["rmse"] <= errors["front"]["rmse"]})
            print(f"{name:7s} step {step:5.3g}: max mid {errors['mid']['max_abs']:.2e} front "
                  f"{errors['front']['max_abs']:.2e}; rmse mid {errors['mid']['rmse']:.2e} front "
                  f"{errors['front']['rmse']:.2e} (replay check {check:.1e}, {time.perf_counter() - start:.1f} s)",
                  flush=True)
        floor = max(float(ref_info.get("max_change", 0.0)), 1e-6)
        for rule, pts in per_rule.items():
            slope, _ = fit_slope([q[0] for q in pts], [q[1] for q in pts], floor=floor)
            slope_rmse, _ = fit_slope([q[0] for q in pts], [q[2] for q in pts], floor=floor / 10)
            fits.append({"scene": name, "rule": rule, "slope": slope, "slope_rmse": slope_rmse, "floor": floor,
                         "smooth": name in SMOOTH})
    result = {"size": size, "steps_voxels": list(STEPS), "rows": rows, "slopes": fits,
              "all_mid_not_worse": all(r["mid_not_worse"] for r in rows)}
    (out / "sampling_rules.json").write_text(json.dumps(result, indent=1))
    lines = [f"# Midpoint against front-value sampling (float64 replay, {size}x{size}, no jitter)", "",
             "| scene | step (voxel) | max abs, midpoint | max abs, front | RMSE, midpoint | RMSE, front | "
             "midpoint not worse |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['step_voxels']:g} | {r['mid']['max_abs']:.2e} | "
                     f"{r['front']['max_abs']:.2e} | {r['mid']['rmse']:.2e} | {r['front']['rmse']:.2e} | "
                     f"{'yes' if r['mid_not_worse'] else 'NO'} |")
    lines += ["", "| scene | rule | slope (max abs) | slope (RMSE) | error floor left out |",
              "| --- | --- | --- | --- | --- |"]
    for f in fits:
        lines.append(f"| {f['scene']}{' (smooth)' if f['smooth'] else ''} | {f['rule']} | {f['slope']:.2f} | "
                     f"{f['slope_rmse']:.2f} | {f['floor']:.1e} |")
    (out / "sampling_rules.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
