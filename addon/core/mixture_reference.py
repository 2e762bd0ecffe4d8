"""Float64 reference for multi-channel volumes and label maps (pure numpy).

Composite (the emission-absorption integral of the mixture, docs/NUMERICS.md "Mixtures"): each ray's interval
(box, clip planes and crop box exactly as ``core.reference``) is cut at every plane of voxel centres and voxel faces
(index ``m / 2`` on each axis). Between two cuts every trilinear channel is one smooth cubic and every nearest
label is constant. Each piece is split into ``m`` equal parts integrated by 3-point Gauss-Legendre
(``kappa`` and ``sum kappa_c Chat_c``), each part composited as a constant medium with those means; ``m`` doubles
until the image changes by less than ``tolerance`` (``info['error_estimate']`` is the last change). A uniform
medium and nearest labels are exact at ``m = 1``; the smooth-label boundary (a jump inside a piece) converges at
first order. ``max_parts`` caps the doubling (``info['converged']`` says whether it was reached).

MIP and MinIP: each channel's exact extremum by ``core.reference.render_reference`` with that channel's classify,
the colours added (napari's additive blending), alpha 1 where a ray hits. Label maps are composite only.
"""

from __future__ import annotations

import numpy as np

from .camera import pixel_rays
from .channels import check_channels, mix
from .labels import classify_labels, nearest_labels, smooth_labels
from .reference import ReferenceSettings, _texture_rays, render_reference, sample_trilinear

__all__ = ["render_mixture_reference"]

_GAUSS_NODES = 0.5 + 0.5 * np.array([-np.sqrt(0.6), 0.0, np.sqrt(0.6)])
_GAUSS_WEIGHTS = np.array([5.0, 8.0, 5.0]) / 18.0


def _cuts(o_tex, d_tex, t_start, t_end, shape_zyx, gap=None):
    """Sorted cut distances per ray (``[R, P]``): the interval's ends, its crossings of index planes ``m / 2`` and
    the ends of the gap a crop box kept outside takes out (``gap``, or None)."""
    n = np.array(shape_zyx[::-1], dtype=np.float64)
    parts = [t_start[:, None], t_end[:, None]] + ([] if gap is None else [gap[0][:, None], gap[1][:, None]])
    for axis in range(3):
        u = np.arange(0, 2 * int(n[axis]) + 1) / (2.0 * n[axis])  # faces and centres, texture coordinates
        d = d_tex[:, axis:axis + 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (u[None, :] - o_tex[:, axis:axis + 1]) / d
        parts.append(np.where(np.abs(d) > 1e-30, t, t_start[:, None]))
    cuts = np.concatenate(parts, axis=1)
    return np.sort(np.clip(cuts, t_start[:, None], t_end[:, None]), axis=1)


def _sample_mixture(points, channels, labels):
    """Mixture ``(rgb, kappa)`` at texture points ``[..., 3]``."""
    rgbs, kappas = [], []
    for array, classify in channels:
        rgb, kappa = classify(sample_trilinear(array, points))
        rgbs.append(np.broadcast_to(rgb, points.shape[:-1] + (3,)))
        kappas.append(np.broadcast_to(kappa, points.shape[:-1]))
    if labels is not None:
        array, rows, smooth = labels
        rgb, kappa = classify_labels(rows)((smooth_labels if smooth else nearest_labels)(array, points))
        rgbs.append(rgb)
        kappas.append(kappa)
    return mix(rgbs, kappas)


def _composite_rays(o_tex, d_tex, cuts, kept, channels, labels, parts):
    """Premultiplied RGBA of rays whose cut pieces (``kept``: not in a gap) are each split into ``parts`` equal
    parts."""
    a = cuts[:, :-1, None] + (cuts[:, 1:] - cuts[:, :-1])[..., None] * (np.arange(parts) / parts)
    length = np.repeat((np.where(kept, cuts[:, 1:] - cuts[:, :-1], 0.0) / parts)[..., None], parts, axis=2)
    a, length = a.reshape(len(cuts), -1), length.reshape(len(cuts), -1)
    t = a[..., None] + length[..., None] * _GAUSS_NODES
    points = o_tex[:, None, None, :] + t[..., None] * d_tex[:, None, None, :]
    rgb, kappa = _sample_mixture(points, channels, labels)
    mean_kappa = kappa @ _GAUSS_WEIGHTS
    emitted = np.einsum("rpgc,rpg,g->rpc", rgb, kappa, _GAUSS_WEIGHTS)
    chat = np.where(mean_kappa[..., None] > 0.0, emitted / np.where(mean_kappa > 0, mean_kappa, 1.0)[..., None], 0.0)
    tau = mean_kappa * length
    alpha = -np.expm1(-tau)
    before = np.exp(-(np.cumsum(tau, axis=1) - tau))
    out = np.empty((len(cuts), 4))
    out[:, :3] = np.einsum("rp,rpc->rc", before * alpha, chat)
    out[:, 3] = -np.expm1(-tau.sum(axis=1))
    return out


def _composite(origins, dirs, texture_to_world, shape, channels, labels, clipping, tolerance, max_parts):
    all_rays, hit = _texture_rays(origins, dirs, texture_to_world, clipping)
    out = np.zeros((len(origins), 4))
    info = {"converged": True, "error_estimate": 0.0, "parts": 1}
    if not hit.any():
        return out, info
    rays = all_rays.subset(hit)
    cuts = _cuts(rays.o_tex, rays.d_tex, rays.t_start, rays.t_end, shape, rays.gap)
    kept = ~rays.in_gap(np.arange(len(cuts))[:, None], cuts[:, :-1], cuts[:, 1:])
    parts, previous = 1, None
    while True:
        current = _composite_rays(rays.o_tex, rays.d_tex, cuts, kept, channels, labels, parts)
        if previous is not None:
            info["error_estimate"] = float(np.abs(current - previous).max(initial=0.0))
            if info["error_estimate"] <= tolerance:
                break
        elif labels is None or not labels[2]:  # smooth fields: one doubling shows the change; constants need none
            if _is_constant_per_piece(channels):
                break
        if 2 * parts > max_parts:
            info["converged"] = False
            break
        previous, parts = current, 2 * parts
    info["parts"] = parts
    out[hit] = current
    return out, info


def _is_constant_per_piece(channels):
    """No trilinear channel varies (every channel uniform): every piece is a constant medium, exact at once."""
    return all(np.ptp(np.asarray(a)) == 0 for a, _ in channels)


def render_mixture_reference(channels, texture_to_world, view, projection, width, height, *, mode="composite",
                             labels=None, clipping=None, tolerance=1e-7, max_parts=64):
    """RGBA image ``[height, width, 4]`` (row 0 at the bottom) and an info dict.

    ``channels``: ``(array, classify)`` per visible scalar channel (one grid, ``check_channels``); ``labels``:
    ``(label_array, core.labels.LabelRows, smooth)`` or None.
    """
    check_channels([a for a, _ in channels] + ([labels[0]] if labels is not None else []))
    shape = (channels[0][0] if channels else labels[0]).shape
    if mode in ("mip", "minip"):
        if labels is not None:
            raise ValueError("label maps render in composite mode only")
        parts = [render_reference(np.asarray(a, np.float64), texture_to_world, c, view, projection, width, height,
                                  ReferenceSettings(mode=mode), clipping=clipping) for a, c in channels]
        images = [image for image, _info in parts]
        image = images[0].copy()
        image[..., :3] = np.sum([im[..., :3] for im in images], axis=0)
        return image, {"converged": True, "error_estimate": 0.0}
    if mode != "composite":
        raise ValueError(f"multi-channel volumes render in composite, mip or minip mode, not {mode!r}")
    origins, dirs = pixel_rays(view, projection, width, height)
    channels = [(np.asarray(a, np.float64), c) for a, c in channels]
    rgba, info = _composite(origins.reshape(-1, 3), dirs.reshape(-1, 3), np.asarray(texture_to_world, np.float64),
                            shape, channels, labels, clipping, tolerance, max_parts)
    return rgba.reshape(height, width, 4), info
