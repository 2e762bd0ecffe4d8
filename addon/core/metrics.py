"""Image error metrics on linear, premultiplied float RGBA (NUMERICS.md, "Reference and error metrics").

Pure numpy. Non-finite values in the test image are counted and turn the error metrics into their
worst values, so a broken render can never pass a threshold on these numbers.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DISPLAY_QUANTUM", "image_error"]

#: Half an 8-bit display step: a pixel off by more than this may show on screen.
DISPLAY_QUANTUM = 0.5 / 255.0


def image_error(test, ref, threshold=DISPLAY_QUANTUM) -> dict:
    """Error of ``test`` against ``ref`` (same shape, e.g. ``[H, W, 4]``; last axis = channels).

    Parameters
    ----------
    test, ref : array_like
        Images, linear premultiplied RGBA (any float dtype; compared in float64).
    threshold : float
        Per-channel difference above which a pixel counts in ``share_over``.

    Returns
    -------
    dict
        ``max_abs``, ``rmse``, ``psnr`` (dB, peak 1, ``inf`` for identical images), ``share_over``
        (fraction of pixels with any channel off by more than ``threshold``), ``nonfinite`` (count of
        test values that are NaN or inf). With any non-finite value, ``max_abs`` and ``rmse`` are
        ``inf``, ``psnr`` is ``-inf`` and ``share_over`` counts those pixels as over, so no threshold
        test on the result passes silently.

    Examples
    --------
    >>> ref = np.zeros((1, 2, 4))
    >>> e = image_error(ref + [[[0.1, 0, 0, 0], [0, 0, 0, 0]]], ref)
    >>> round(e["max_abs"], 12), round(e["rmse"], 12), round(e["psnr"], 4), e["share_over"], e["nonfinite"]
    (0.1, 0.035355339059, 29.0309, 0.5, 0)
    >>> image_error(np.full((1, 1, 4), np.nan), np.zeros((1, 1, 4)))["nonfinite"]
    4
    """
    test = np.asarray(test, dtype=np.float64)
    ref = np.asarray(ref, dtype=np.float64)
    if test.shape != ref.shape:
        raise ValueError(f"images differ in shape: test {test.shape}, reference {ref.shape}")
    if not np.all(np.isfinite(ref)):
        raise ValueError("the reference image has non-finite values; fix the reference first")
    finite = np.isfinite(test)
    nonfinite = int(test.size - np.count_nonzero(finite))
    diff = np.abs(np.where(finite, test, 0.0) - ref)
    pixel_over = np.any((diff > threshold) | ~finite, axis=-1)
    share_over = float(np.mean(pixel_over)) if pixel_over.size else 0.0
    if nonfinite:
        return {"max_abs": np.inf, "rmse": np.inf, "psnr": -np.inf, "share_over": share_over, "nonfinite": nonfinite}
    max_abs = float(diff.max()) if diff.size else 0.0
    rmse = float(np.sqrt(np.mean(diff**2))) if diff.size else 0.0
    psnr = float(np.inf) if rmse == 0.0 else float(-20.0 * np.log10(rmse))
    return {"max_abs": max_abs, "rmse": rmse, "psnr": psnr, "share_over": share_over, "nonfinite": nonfinite}
