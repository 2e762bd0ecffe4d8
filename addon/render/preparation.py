"""Where the renderer gets a volume's prepared facts, and the pyramid level a viewport can draw at once (no bpy).

``prepared`` runs the one streaming pass (``core.streaming``) once per data key: the storage plan, the macro grid
and, for a volume read from a file whose pyramid is not on disk yet, the pyramid, written to its cache folder
(``io.pyramid_cache``). ``preview_level`` is the viewport's entry point: the finest stored pyramid level that
fits a texel budget, read from disk (a memory map) without touching the data.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace

import numpy as np

from ..core import pyramid, streaming
from ..io import pyramid_cache

__all__ = ["PreviewLevel", "ensure_pyramid", "prepare_steps_for", "prepared", "pyramid_folder", "preview_level"]


@dataclass(frozen=True)
class PreviewLevel:
    """A pyramid level to draw instead of the data: ``array`` (z, y, x) averaged ``factor`` times per axis, drawn
    with the data's own ``texture_to_object``; ``key`` is its data key for ``draw_items.prepare_items``."""

    array: np.ndarray
    factor: int
    key: tuple


def _file_of(data_key):
    """The file whose voxels a data key reads (a detached header's data file), or None for keys of no file."""
    if not (isinstance(data_key, tuple) and data_key and isinstance(data_key[0], str)):
        return None
    data_stat = data_key[4] if len(data_key) > 4 and isinstance(data_key[4], tuple) else ()  # DataCache keys
    data_file = data_stat[0] if data_stat else data_key[0]
    return data_file if os.path.isfile(data_file) else None


def pyramid_folder(data_key, resources):
    """The cache folder of a data key's pyramid (its content signature is computed once per key), or None."""
    path = _file_of(data_key)
    if path is None:
        return None

    def find():
        options = data_key[3] if len(data_key) > 3 else ""
        return pyramid_cache.cache_folder(path, pyramid_cache.content_signature(path, str(options)))

    return resources.cached("pyramid_folder", data_key, find)


def _prepare(array, data_key, resources, name):
    folder = pyramid_folder(data_key, resources)
    build = folder is not None and not pyramid_cache.stored_factors(folder)
    result = streaming.prepare_volume(array, pyramid=build, text=f"preparing {name}")
    if build and result.levels:
        result = _store_pyramid(folder, result, array.shape)
    return result


def prepare_steps_for(array, data_key, resources, name: str = "volume"):
    """``prepared`` as a generator yielding ``(done, total, text)`` per slab (the import operator steps it from a
    timer, so Esc can stop it); returns at once when the data key is prepared already. Nothing is cached or
    stored unless it runs to the end."""
    known = resources.peek("prepared", data_key) if data_key is not None else None
    if known is not None:
        return known
    folder = pyramid_folder(data_key, resources) if data_key is not None else None
    build = folder is not None and not pyramid_cache.stored_factors(folder)
    steps = streaming.prepare_steps(array, pyramid=build)
    text = f"preparing {name}"
    while True:
        try:
            done, total = next(steps)
        except StopIteration as finished:
            result = finished.value
            break
        yield done, total, text
    if build and result.levels:
        result = _store_pyramid(folder, result, array.shape)
    return result if data_key is None else resources.cached("prepared", data_key, lambda: result)


def _store_pyramid(folder, result, shape_zyx):
    """Write the levels to disk; what stays in memory is the result without them (they are read back from there)."""
    try:
        pyramid_cache.store_levels(folder, result.levels, shape_zyx)
    except OSError:
        return result  # a read-only place: the previews stay in memory, and are built again next time
    return replace(result, levels=())


def prepared(array, data_key, resources, name: str = "volume") -> streaming.PreparedVolume:
    """The volume's storage plan, macro grid (and pyramid, stored to disk) from one pass, once per data key."""
    if data_key is None:
        return streaming.prepare_volume(array, pyramid=False, text=f"preparing {name}")
    return resources.cached("prepared", data_key, lambda: _prepare(array, data_key, resources, name))


def stored_factors(data_key, resources) -> tuple:
    """The factors of the data key's pyramid on disk. Read from disk until there are some, then kept: a viewport
    asks at every coarse redraw, and a pyramid built later is still found."""
    held = resources.peek("pyramid_factors", data_key)
    if held:
        return held
    folder = pyramid_folder(data_key, resources)
    factors = pyramid_cache.stored_factors(folder) if folder is not None else ()
    return resources.cached("pyramid_factors", data_key, lambda: factors) if factors else ()


def ensure_pyramid(data_key, array, resources, name: str = "volume") -> tuple:
    """Build (one pass, with progress) and store the pyramid if it is not on disk; returns the stored factors."""
    prepared(array, data_key, resources, name)
    return stored_factors(data_key, resources)


def preview_level(data_key, shape_zyx, max_texels: int, resources) -> PreviewLevel | None:
    """The finest stored level with at most ``max_texels`` voxels (the coarsest stored one if none fits), or None
    when the data itself fits the budget or no pyramid is stored. Reads only the level's file."""
    if math.prod(shape_zyx) <= max_texels:
        return None
    factors = stored_factors(data_key, resources)
    if not factors:
        return None
    folder = pyramid_folder(data_key, resources)
    wanted = pyramid.factor_for_budget(shape_zyx, max_texels, finest=2)
    factor = min((f for f in factors if f >= wanted), default=max(factors))
    array = resources.cached("pyramid_level", (data_key, factor), lambda: pyramid_cache.load_level(folder, factor))
    return None if array is None else PreviewLevel(array, factor, (data_key, "pyramid", factor))
