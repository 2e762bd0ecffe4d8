"""The hard cases of issue 18 through the batch command: ``./volray render`` with ``--engine gpu`` and
``--engine reference`` on the same volume and camera, compared pixel by pixel. A script, not a test
(the tests in tests/render/test_gpu_hard_cases.py cover the same classes with other volumes).

    ./volray python -m tools.hard_cases [--size 32x32] [--only NAME ...] [--json out/hard_cases.json]

Every case is rendered at the batch command's default settings (an error bound of 1/255, jitter on, iso camera;
a case may add options, like a fixed step) and must meet the real-data tolerance: max <= 8/255 and RMSE <= 1/255
of the linear premultiplied RGBA. Exit status 1 if one does not. The JSON records the command and each case's
errors, times and what the GPU render chose (its log line).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MAX_TOL, RMSE_TOL = 8 / 255, 1 / 255


def _smooth(shape, seed=3, scale=3.0):
    rng = np.random.default_rng(seed)
    noise = rng.normal(size=shape)
    freqs = np.meshgrid(*[np.fft.fftfreq(n) for n in shape], indexing="ij")
    k2 = sum(f * f for f in freqs)
    field = np.real(np.fft.ifftn(np.fft.fftn(noise) * np.exp(-k2 * (2 * np.pi * scale) ** 2 / 2)))
    return (field - field.min()) / (field.max() - field.min())


def _mask():
    a = np.zeros((24, 24, 24), np.uint8)
    a[8:16, 4:20, 6:18] = 1  # a 12 x 16 x 8 block (x, y, z) of ones
    return a


def _noise_int16(seed=7):
    rng = np.random.default_rng(seed)
    return np.clip(np.rint(rng.normal(0.0, 300.0, size=(24, 24, 24))), -32768, 32767).astype(np.int16)


def _with_nonfinite():
    a = _smooth((20, 20, 20), seed=4).astype(np.float32)
    a[3, 4, 5], a[10, 10, 10], a[15, 2, 7] = np.nan, np.inf, -np.inf
    return a


#: name -> (array maker, extra render options)
CASES = {
    "mask_uint8_0_1": (_mask, []),
    "mask_float32_0_1": (lambda: _mask().astype(np.float32), []),
    "mask_uint8_0_100": (lambda: _mask() * np.uint8(100), []),
    "subnormal_float32": (lambda: (_smooth((24, 24, 24)) * 1e-39).astype(np.float32), []),
    "int32_2e30_offset": (lambda: (np.rint(_smooth((24, 24, 24)) * 60).astype(np.int64) + 2**30).astype(np.int32),
                          []),
    "int32_2e30_offset_iso": (lambda: (np.rint(_smooth((24, 24, 24)) * 60).astype(np.int64) + 2**30).astype(np.int32),
                              ["--mode", "iso"]),
    "int32_2e30_offset_mip": (lambda: (np.rint(_smooth((24, 24, 24)) * 60).astype(np.int64) + 2**30).astype(np.int32),
                              ["--mode", "mip"]),
    "tiny_2x2x2_float32": (lambda: np.random.default_rng(2).random((2, 2, 2)).astype(np.float32), []),
    "tiny_2x2x2_step_0.05_no_jitter": (lambda: np.random.default_rng(2).random((2, 2, 2)).astype(np.float32),
                                       ["--step", "0.05", "--no-jitter"]),
    "tiny_2x2x2_arange": (lambda: np.arange(8, dtype=np.float32).reshape(2, 2, 2), []),
    "tiny_2x2x2_arange_mip": (lambda: np.arange(8, dtype=np.float32).reshape(2, 2, 2), ["--mode", "mip"]),
    "tiny_2x2x2_arange_iso": (lambda: np.arange(8, dtype=np.float32).reshape(2, 2, 2), ["--mode", "iso"]),
    "tiny_2x2x2_arange_average": (lambda: np.arange(8, dtype=np.float32).reshape(2, 2, 2), ["--mode", "average"]),
    "tiny_1x1x1": (lambda: np.full((1, 1, 1), 3.0, np.float32), []),
    "noise_int16_mip": (_noise_int16, ["--mode", "mip"]),
    "noise_int16_minip": (_noise_int16, ["--mode", "minip"]),
    "noise_int16_iso": (_noise_int16, ["--mode", "iso"]),
    "noise_int16_average": (_noise_int16, ["--mode", "average"]),
    "anisotropic_spacing": (lambda: _smooth((12, 20, 24), seed=5).astype(np.float32), ["--spacing", "0.2,1,5"]),
    "one_slice": (lambda: _smooth((1, 24, 24), seed=6).astype(np.float32), []),
    "near_1e30": (lambda: (_smooth((20, 20, 20), seed=8) * 1e30).astype(np.float32), []),
    "constant": (lambda: np.full((10, 10, 10), 7.0, np.float32), []),
    "nan_inf_mixed": (_with_nonfinite, []),
}


def _read_rgba(path: Path) -> tuple:
    """The EXR's RGBA (float64) and its ``volray.*`` header fields as text."""
    import OpenEXR

    with OpenEXR.File(str(path), separate_channels=True) as exr:
        ch = exr.parts[0].channels
        header = {k: str(v) for k, v in exr.parts[0].header.items() if str(k).startswith("volray.")}
        return np.stack([np.array(ch[c].pixels, dtype=np.float64) for c in "RGBA"], axis=-1), header


def _render(volume: Path, engine: str, out: Path, size: str, extra) -> tuple:
    cmd = [str(ROOT / "volray"), "render", str(volume), "--size", size, "--camera", "iso", "--engine", engine,
           "--out", str(out), *extra]
    start = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr[-2000:]}")
    rgba, header = _read_rgba(out)
    return rgba, header, time.perf_counter() - start


def run_case(name: str, folder: Path, size: str) -> dict:
    make, extra = CASES[name]
    array = make()
    nz, ny, nx = array.shape
    dtype = {"uint8": "uint8", "int16": "int16", "int32": "int32", "float32": "float32"}[array.dtype.name]
    volume = folder / f"{name.replace('.', '_')}_{nx}x{ny}x{nz}_{dtype}.raw"
    volume.write_bytes(np.ascontiguousarray(array).astype(array.dtype.newbyteorder("<")).tobytes())
    gpu, header, seconds = _render(volume, "gpu", folder / f"{name}_gpu.exr", size, extra)
    ref, _, _ = _render(volume, "reference", folder / f"{name}_ref.exr", size, [e for e in extra if e != "--no-jitter"])
    diff = np.abs(gpu - ref)
    result = {"case": name, "options": extra, "max_255": float(diff.max() * 255),
              "rmse_255": float(np.sqrt(np.mean(diff**2)) * 255),
              "ref_alpha_max": float(ref[..., 3].max()), "gpu_alpha_max": float(gpu[..., 3].max()),
              "gpu_command_seconds": seconds, "step_voxels_used": header.get("volray.step_voxels_used"),
              "max_error_summary": header.get("volray.max_error_summary", "")}
    result["ok"] = bool(diff.max() <= MAX_TOL and np.sqrt(np.mean(diff**2)) <= RMSE_TOL)
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", default="32x32")
    parser.add_argument("--only", nargs="*", choices=sorted(CASES))
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    results = []
    with tempfile.TemporaryDirectory(prefix="volray_hard_") as tmp:
        for name in args.only or CASES:
            r = run_case(name, Path(tmp), args.size)
            results.append(r)
            print(f"{name:34s} max {r['max_255']:7.2f}/255  RMSE {r['rmse_255']:6.2f}/255  "
                  f"{'ok' if r['ok'] else 'FAIL'}", flush=True)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        command = "./volray python -m tools.hard_cases " + " ".join(argv if argv is not None else sys.argv[1:])
        args.json.write_text(json.dumps({"command": command.strip(), "generated": datetime.now().isoformat(
            timespec="seconds"), "size": args.size, "tolerance_255": {"max": 8, "rmse": 1}, "cases": results},
            indent=1) + "\n")
    return 0 if all(r["ok"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
