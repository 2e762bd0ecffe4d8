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

__all__ = ["MAX_CHANNELS", "ChannelError", "check_channels", "mix", "mixture_classify", "additive_colour"]

#: Channels one object holds (the shader's channel samplers: volume_tx and channel1_tx .. channel3_tx).
MAX_CHANNELS = 4


class ChannelError(ValueError):
    """Channels that cannot be one object: too many, none, or grids of different shapes."""


def check_channels(arrays, names=None) -> tuple:
    """The channels as a tuple of 3D arrays of one shape, or a ``ChannelError`` saying what differs.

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
    if len(shapes) > 1:
        parts = [f"{n} is {' x '.join(map(str, a.shape[::-1]))}" for n, a in zip(names, arrays, strict=True)]
        parts[0] += " voxels (x y z)"
        raise ChannelError(f"channels must have one shape: {', '.join(parts)}")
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
