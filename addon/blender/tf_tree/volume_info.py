"""The volume a TF tree is edited for: its data through the shared data cache, its histogram and summary.

Histograms are computed by operators (and a Volume Input's update), kept in the session per file and
read options, and only read by drawing code: a panel never reads a file.
"""

from __future__ import annotations

import json

import bpy
import numpy as np

from .. import session


def volume_data(obj):
    """``(key, VolumeData)`` of a VolRay object through the shared data cache (reads the file once)."""
    settings = obj.volray
    options = json.loads(settings.read_options or "{}")
    return session.current().resources.data_cache.get(bpy.path.abspath(settings.source_path), options)


def _histogram_key(obj):
    return (bpy.path.abspath(obj.volray.source_path), obj.volray.read_options or "{}")


def cached_histogram(obj):
    """The histogram an operator computed for this object's data, or None (draw code never computes it)."""
    return session.current().histograms.get(_histogram_key(obj)) if obj is not None else None


def compute_histogram(obj, bins=256):
    from ...core import windowing

    _key, volume = volume_data(obj)
    hist = windowing.histogram(volume.array, bins=bins)
    session.current().histograms[_histogram_key(obj)] = hist
    return hist, volume


def refresh_volume_info(node):
    """Fill a Volume Input node's range, percentiles and summary from its volume (reads the data once)."""
    from ...core import windowing

    obj = node.volume
    if obj is None or not obj.volray.source_path:
        node.summary = ""
        return
    hist, volume = compute_histogram(obj)
    node.data_min, node.data_max = windowing.data_range(volume.array)
    node.data_p_lo, node.data_p_hi = windowing.data_range(volume.array, percentiles=(0.5, 99.5))
    peak = float(hist.centers[int(np.argmax(hist.counts))])
    node.summary = f"{volume.array.size:,} voxels, peak at {peak:.5g}, {hist.nonfinite} non-finite"
