"""What one lookup per sample costs on this GL, by the storage it reads: LUTs and macro-cell grids.

Run from the repository root (needs the headless GPU context of the tests)::

    .venv/bin/python -m tools.bench.lookup_cost [--size 384] [--steps 400] [--runs 9] [--json FILE]

Each program marches ``--steps`` trilinear fetches of a random 96^3 volume per pixel (``glsl/lookup_cost_frag.glsl``)
and makes one lookup after each; the programs are drawn in turn, frame by frame, so a change of the machine's load
slows all alike, and the median of the timed frames is printed with its cost over the fetch-only program, in
fetches (0.5: half a trilinear fetch per sample). LUT lookups (4096 RGBA entries, linearly interpolated, then
composited as the renderer does): a filtered 1D texture (the renderer's), ``texelFetch`` twice with a manual
lerp, a uniform block; ``lut_none`` composites the value itself (the compositing alone). Macro-cell lookups
(64 x 64 x 16 cells, one byte each): a 3D R8 texture with ``texelFetch`` (the renderer's), a 1D RGBA32F texture
of packed 5-bit cells, a storage buffer (Blender 5.3) and a uniform block (64 KiB, the size every desktop driver
allows).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
_GLSL = Path(__file__).resolve().parent / "glsl" / "lookup_cost_frag.glsl"
#: Lookups timed: name -> the LOOKUP define's value (lookup_cost_frag.glsl). ``none`` is the fetch-only program.
LOOKUPS = {"none": 0, "lut_none": 1, "lut_texture": 2, "lut_texel_fetch": 3, "lut_uniform": 4,
           "cell_texture_3d": 10, "cell_texture_1d": 11, "cell_storage": 12, "cell_uniform": 13}
LUT_SIZE = 4096
CELLS = (64, 64, 16)  # x, y, z: 65,536 cells, one byte each in a 64 KiB uniform block
VOLUME = 96


def _defines(lookup: str, size: int, steps: int) -> dict:
    out = {f"LOOKUP_{name.upper()}": str(value) for name, value in LOOKUPS.items()}
    out.update(LOOKUP=str(LOOKUPS[lookup]), STEPS=str(steps), FRAME_SIZE=f"vec2({size}.0)", LUT_SIZE=str(LUT_SIZE),
               CELLS="ivec3({}, {}, {})".format(*CELLS))
    return out


def _program(gpu, lookup: str, size: int, steps: int):
    info = gpu.types.GPUShaderCreateInfo()
    info.typedef_source(f"struct LutBlock {{ vec4 entries[{LUT_SIZE}]; }};\n"
                        f"struct CellBlock {{ uvec4 words[{int(np.prod(CELLS)) // 16}]; }};\n")
    info.sampler(0, "FLOAT_3D", "volume_tx")
    info.sampler(1, "FLOAT_1D", "lut_tx")
    info.sampler(2, "FLOAT_3D", "cell_tx")
    info.sampler(3, "FLOAT_1D", "cell_words_tx")
    info.uniform_buf(0, "LutBlock", "lut_block")
    info.uniform_buf(1, "CellBlock", "cell_block")
    if lookup == "cell_storage":
        info.storage_buf(0, "uint", "cell_storage[]", qualifiers={"READ"})
    info.vertex_in(0, "VEC2", "pos")
    info.fragment_out(0, "VEC4", "out_color")
    for name, value in _defines(lookup, size, steps).items():
        info.define(name, value)
    info.vertex_source("void main() { gl_Position = vec4(pos, 0.0, 1.0); }")
    info.fragment_source(_GLSL.read_text(encoding="utf-8"))
    return gpu.shader.create_from_info(info)


def _texture(gpu, shape, fmt: str, data: np.ndarray, linear: bool):
    flat = np.ascontiguousarray(data, dtype=np.float32).ravel()
    texture = gpu.types.GPUTexture(shape, format=fmt, data=gpu.types.Buffer("FLOAT", flat.size, flat))
    if linear:
        texture.filter_mode(True)
    return texture


def _resources(gpu):
    """The textures and buffers every program binds (the same data in each storage)."""
    rng = np.random.default_rng(1)
    cells = rng.integers(0, 17, CELLS[::-1]).astype(np.uint32)  # zyx, distances 0..16 as the renderer's
    flat = cells.ravel()
    packed = (flat.reshape(-1, 4) * (32 ** np.arange(4, dtype=np.uint32))).sum(axis=1).astype(np.float32)
    lut = rng.random((LUT_SIZE, 4), dtype=np.float32)
    return {
        "volume_tx": _texture(gpu, (VOLUME,) * 3, "R32F", rng.random((VOLUME,) * 3, dtype=np.float32), True),
        "lut_tx": _texture(gpu, (LUT_SIZE,), "RGBA32F", lut, True),
        "cell_tx": _texture(gpu, CELLS, "R8", cells / 255.0, False),
        "cell_words_tx": _texture(gpu, (packed.size // 4,), "RGBA32F", packed, False),
        "lut_block": gpu.types.GPUUniformBuf(lut.tobytes()),
        "cell_block": gpu.types.GPUUniformBuf(flat.astype(np.uint8).tobytes()),
        "cell_storage": (gpu.types.GPUStorageBuf(gpu.types.Buffer("UINT", flat.size // 4,
                                                                  flat.astype(np.uint8).view(np.uint32)))
                         if hasattr(gpu.types, "GPUStorageBuf") else None),
    }


def _draw(gpu, batch, program, resources, offscreen, size: int) -> float:
    """Seconds of one frame, from the draw to the read-back of its pixels."""
    with offscreen.bind():
        framebuffer = gpu.state.active_framebuffer_get()
        framebuffer.read_color(0, 0, 1, 1, 4, 0, "FLOAT")  # the frame before is done
        start = time.perf_counter()
        program.bind()
        for name in ("volume_tx", "lut_tx", "cell_tx", "cell_words_tx"):
            program.uniform_sampler(name, resources[name])
        program.uniform_block("lut_block", resources["lut_block"])
        program.uniform_block("cell_block", resources["cell_block"])
        if resources.get("bind_storage"):
            program.storage_block("cell_storage", resources["cell_storage"])
        batch.draw(program)
        framebuffer.read_color(0, 0, size, size, 4, 0, "FLOAT")
        return time.perf_counter() - start


def measure(size: int, steps: int, runs: int, lookups=None) -> list:
    """Rows ``{lookup, seconds, fetches}``: the median frame and its cost over ``none`` in trilinear fetches."""
    import gpu
    from gpu_extras.batch import batch_for_shader

    resources = _resources(gpu)
    names = [n for n in (lookups or LOOKUPS) if n != "cell_storage" or resources["cell_storage"] is not None]
    names = ["none"] + [n for n in names if n != "none"]
    programs = {n: _program(gpu, n, size, steps) for n in names}
    batches = {n: batch_for_shader(p, "TRI_FAN", {"pos": ((-1, -1), (1, -1), (1, 1), (-1, 1))})
               for n, p in programs.items()}
    offscreen = gpu.types.GPUOffScreen(size, size, format="RGBA32F")
    times = {n: [] for n in names}
    for run in range(runs + 2):  # two warm-up frames each
        for n in names:
            seconds = _draw(gpu, batches[n], programs[n], {**resources, "bind_storage": n == "cell_storage"},
                            offscreen, size)
            if run >= 2:
                times[n].append(seconds)
    offscreen.free()
    base = statistics.median(times["none"])
    return [{"lookup": n, "seconds": statistics.median(times[n]),
             "fetches": (statistics.median(times[n]) - base) / base} for n in names]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=384)
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--runs", type=int, default=9)
    parser.add_argument("--lookups", default=None, help="comma-separated, of: " + ", ".join(LOOKUPS))
    parser.add_argument("--json", type=Path, default=None, help="write the rows here")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT / "tests" / "support"))
    from gpu_harness import run_on_gpu

    rows = run_on_gpu(lambda: measure(args.size, args.steps, args.runs,
                                      args.lookups.split(",") if args.lookups else None))
    for row in rows:
        print(f"{row['lookup']:16s} {row['seconds']:.4f} s  +{row['fetches']:.2f} fetches a sample")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"command": "python -m tools.bench.lookup_cost " + " ".join(
            sys.argv[1:] if argv is None else argv), "size": args.size, "steps": args.steps, "runs": args.runs,
            "rows": rows}, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
