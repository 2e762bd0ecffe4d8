"""Multi-channel volumes: up to 4 scalar channels of one grid, combined per sample (pure numpy, no bpy).

Composite mode treats the channels as one medium made of several emitting and absorbing components
(docs/NUMERICS.md, "Mixtures"): the extinctions add, ``kappa = sum_c kappa_c``, and the colour is the
extinction-weighted mean, ``Chat = sum_c kappa_c Chat_c / kappa`` (0 where ``kappa = 0``). MIP and MinIP take each
channel's extremum on its own and add the colours (napari's additive blending), alpha 1.

>>> rgb, kappa = mix([np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])], [np.array(1.0), np.array(3.0)])
>>> rgb.tolist(), float(kappa)
([0.25, 0.0, 0.75], 4.0)
"""

from __future__ import annotations

import numpy as np

__all__ = ["MAX_CHANNELS", "ChannelError", "check_channels", "same_placement", "placement_text", "mix",
           "mixture_classify", "additive_colour"]

#: Channels one object holds (the shader's channel samplers: volume_tx and channel1_tx .. channel3_tx).
MAX_CHANNELS = 4


class ChannelError(ValueError):
    """Channels that cannot be one object: too many, none, or grids of different shapes."""


#: Largest difference, in voxels, between two index-to-world matrices that still place voxels the same.
PLACEMENT_TOLERANCE_VOXELS = 1e-5


def same_placement(a, b) -> bool:
    """Whether two 4x4 index-to-world matrices put every voxel of a grid at the same place: their columns (the
    voxel's edges and the origin) agree to ``PLACEMENT_TOLERANCE_VOXELS`` of the largest voxel edge.

    >>> two = np.diag([2.0, 2, 2, 1])
    >>> same_placement(two, two + 1e-9), same_placement(np.eye(4), two)
    (True, False)
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    edge = max(np.linalg.norm(a[:3, :3], axis=0).max(), np.linalg.norm(b[:3, :3], axis=0).max())
    return bool(np.abs(a[:3] - b[:3]).max() <= PLACEMENT_TOLERANCE_VOXELS * max(edge, 1e-300))


def placement_text(matrix) -> str:
    """A placement in words: voxel size, where voxel (0, 0, 0) is and, when turned, the axes' directions.

    >>> placement_text(np.diag([3.0, 3, 3, 1]) + np.pad([[500.0], [0], [0]], ((0, 1), (3, 0))))
    'voxels 3 x 3 x 3 with voxel (0, 0, 0) at (500, 0, 0)'
    """
    m = np.asarray(matrix, dtype=np.float64)
    size = np.linalg.norm(m[:3, :3], axis=0)
    origin = ", ".join(f"{v:.6g}" for v in m[:3, 3])
    text = f"voxels {' x '.join(f'{v:.6g}' for v in size)} with voxel (0, 0, 0) at ({origin})"
    axes = m[:3, :3] / np.where(size > 0, size, 1.0)
    if not np.allclose(axes, np.eye(3), atol=1e-9):
        text += ", axes " + " ".join("(" + ", ".join(f"{v:.4g}" for v in col) + ")" for col in axes.T)
    return text


def _placement_misfit(names, placements) -> str:
    """``'one placement: A has ..., B has ...; resample ...'`` for the first channel placed unlike the first, or ''."""
    placements = [np.asarray(p, dtype=np.float64) for p in placements]
    for name, placement in zip(names[1:], placements[1:], strict=True):
        if not same_placement(placements[0], placement):
            return (f"one placement: {names[0]} has {placement_text(placements[0])}, {name} has "
                    f"{placement_text(placement)}; resample them onto one grid (same voxel size, origin and axes) "
                    "first")
    return ""


def check_channels(arrays, names=None, placements=None) -> tuple:
    """The channels as a tuple of 3D arrays of one shape, or a ``ChannelError`` saying what differs. With
    ``placements`` (each channel's 4x4 index-to-world matrix) they must also sit at one place
    (:func:`same_placement`): channels are drawn voxel by voxel on one grid, so a moved or rescaled one would be
    drawn at the wrong place.

    >>> try:
    ...     check_channels([np.zeros((2, 3, 4)), np.zeros((2, 3, 5))], ["a.nrrd", "b.nrrd"])
    ... except ChannelError as err:
    ...     print(err)
    channels must have one shape: a.nrrd is 4 x 3 x 2 voxels (x y z), b.nrrd is 5 x 3 x 2
    """
    arrays = tuple(np.asarray(a) for a in arrays)
    names = list(names) if names is not None else [f"channel {k + 1}" for k in range(len(arrays))]
    if not arrays:
        raise ChannelError("a multi-channel volume needs at least one channel")
    if len(arrays) > MAX_CHANNELS:
        raise ChannelError(f"{len(arrays)} channels given; one object holds at most {MAX_CHANNELS} "
                           f"({', '.join(names)})")
    for name, a in zip(names, arrays, strict=True):
        if a.ndim != 3 or min(a.shape) < 1:
            raise ChannelError(f"{name} is not a 3D volume (shape {a.shape})")
    shapes = {a.shape for a in arrays}
    shape_text = ""
    if len(shapes) > 1:
        parts = [f"{n} is {' x '.join(map(str, a.shape[::-1]))}" for n, a in zip(names, arrays, strict=True)]
        parts[0] += " voxels (x y z)"
        shape_text = f"channels must have one shape: {', '.join(parts)}"
    placed = _placement_misfit(names, placements) if placements is not None else ""
    if shape_text or placed:
        raise ChannelError("; nor ".join(t for t in (shape_text, placed) if t) if shape_text else
                           f"channels must have {placed}")
    return arrays


def mix(rgbs, kappas):
    """The mixture of components with colours ``rgbs[c]`` (``[..., 3]``) and extinctions ``kappas[c]``:
    ``(sum kappa_c Chat_c / sum kappa_c, sum kappa_c)``, colour 0 where nothing absorbs. Float64."""
    kappas = [np.asarray(k, dtype=np.float64) for k in kappas]
    kappa = np.sum(np.broadcast_arrays(*kappas), axis=0)
    weighted = sum(np.asarray(c, dtype=np.float64) * k[..., None] for c, k in zip(rgbs, kappas, strict=True))
    with np.errstate(invalid="ignore", divide="ignore"):
        rgb = np.where(kappa[..., None] > 0.0, weighted / np.where(kappa > 0.0, kappa, 1.0)[..., None], 0.0)
    return rgb, kappa


def mixture_classify(classifies):
    """A classify of stacked channel values (``[..., C]``, channel last): each channel by its own classify
    (``values -> (rgb, kappa)``), mixed by ``mix``."""

    def classify(values):
        values = np.asarray(values, dtype=np.float64)
        parts = [c(values[..., k]) for k, c in enumerate(classifies)]
        return mix([np.broadcast_to(rgb, values.shape[:-1] + (3,)) for rgb, _ in parts], [k for _, k in parts])

    return classify


def additive_colour(rgbs):
    """napari's additive blending of per-channel MIP colours: their sum (linear, not clamped)."""
    return np.sum([np.asarray(c, dtype=np.float64) for c in rgbs], axis=0)
