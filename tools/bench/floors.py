"""Error metrics beyond ``addon.core.metrics.image_error`` and each peer's own error floor (pure numpy).

* ``bench_error``: ``image_error`` plus ``p99``, the 99th percentile over pixels of the largest channel error
  (Monte Carlo peers' max error is set by a few noise outliers; their RMSE and p99 say more);
* floors, the error a peer cannot go below however well it is set up, to judge its setup by on the scenes
  with a closed form (box, ramp):
  ``quantization_floor`` (VTK: 8 bits per channel read back), ``noise_floor`` (Cycles: the difference of two
  renders with different seeds at the same settings), ``slice_floor`` (EEVEE: what one froxel slice of the
  densest medium emits, the size of a boundary misplaced by a slice).
"""

from __future__ import annotations

import math

import numpy as np

#: A setup whose error exceeds its floor by more than this is not a fair peer (issue 14).
FLOOR_FACTOR = 2.0


def _p99(pixel_error) -> float:
    return float(np.percentile(pixel_error, 99)) if np.all(np.isfinite(pixel_error)) else math.inf


def bench_error(image, reference) -> dict:
    """``image_error`` (max_abs, rmse, psnr, share_over, nonfinite) plus ``p99``.

    >>> e = bench_error(np.zeros((10, 10, 4)) + 0.01, np.zeros((10, 10, 4)))
    >>> round(e["p99"], 12), round(e["rmse"], 12)
    (0.01, 0.01)
    """
    from volray.addon.core.metrics import image_error

    test, ref = np.asarray(image, np.float64), np.asarray(reference, np.float64)
    out = image_error(test, ref)
    out["p99"] = _p99(np.abs(test - ref).max(axis=-1))
    return out


def quantization_floor(reference, levels: int = 255) -> dict:
    """The error of the reference itself stored at ``levels`` steps per channel (rounded): an 8-bit read-back's.

    >>> quantization_floor(np.full((2, 2, 4), 0.5 / 255 + 1e-9))["max_abs"] < 0.5 / 255 + 1e-8
    True
    """
    ref = np.asarray(reference, np.float64)
    e = bench_error(np.round(np.clip(ref, 0.0, 1.0) * levels) / levels, ref)
    return {"max_abs": e["max_abs"], "rmse": e["rmse"], "p99": e["p99"], "kind": f"{levels + 1}-level read-back"}


def noise_floor(first, second, samples=None) -> dict:
    """Monte Carlo noise of one image, from two renders that differ only in the seed: ``|a - b| / sqrt(2)``.

    >>> f = noise_floor(np.zeros((1, 2, 4)), np.array([[[0.2, 0, 0, 0], [0, 0, 0, 0]]]))
    >>> round(f["max_abs"], 6), round(f["rmse"], 6)
    (0.141421, 0.05)
    """
    a, b = np.asarray(first, np.float64), np.asarray(second, np.float64)
    d = np.abs(a - b) / math.sqrt(2.0)
    kind = "Monte Carlo noise" + (f" at {samples} spp" if samples else "")
    return {"max_abs": float(d.max()), "rmse": float(np.sqrt(np.mean(d * d))), "p99": _p99(d.max(axis=-1)),
            "kind": kind}


def slice_floor(lut_table, slice_world: float) -> dict:
    """What one slice of length ``slice_world`` of the densest, brightest medium of the LUT emits.

    >>> round(slice_floor(np.array([[1.0, 0.5, 0.5, 2.0]]), 0.01)["max_abs"], 6)
    0.019801
    """
    t = np.asarray(lut_table, np.float64)
    v = float(t[:, :3].max() * -math.expm1(-t[:, 3].max() * slice_world))
    return {"max_abs": v, "rmse": v, "p99": v, "kind": f"one froxel slice ({slice_world:.3g} world units)"}


def floor_ratios(error: dict, floor: dict) -> dict:
    """``error / floor`` per metric (None where the floor is 0 or missing), and whether the worse is within 2x.

    >>> floor_ratios({"max_abs": 0.02, "rmse": 0.001}, {"max_abs": 0.01, "rmse": 0.001})["within"]
    True
    """
    ratios = {}
    for key in ("max_abs", "rmse", "p99"):
        f, e = floor.get(key), error.get(key)
        ratios[key] = (e / f) if (f and e is not None and math.isfinite(e)) else None
    judged = [ratios[k] for k in ("max_abs", "rmse") if ratios[k] is not None]
    return {"ratios": ratios, "worst": max(judged) if judged else None,
            "within": bool(judged) and max(judged) <= FLOOR_FACTOR}
