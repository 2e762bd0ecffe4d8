"""``LoadedVolume``: a :class:`~addon.volume.VolumeData` plus what the reader learnt about the file.

Readers return this subclass so everything that accepts a ``VolumeData`` accepts a reader's result, while the
renderer and the UI can still see facts that do not fit the core type (a level set's isovalue, a VDB background,
a reported downsample, the NRRD space name, the count of replaced NaN/Inf values).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.volume import VolumeData

__all__ = ["LoadedVolume", "TIME_POINT_NOTE", "channel_notes", "reading_notes", "split_channels"]


#: How a reader's note on the time point it read ends (NIfTI, TIFF), so that a caller showing every time point as
#: a frame (the batch) can leave it out.
TIME_POINT_NOTE = "(read option time_index)"


@dataclass
class LoadedVolume(VolumeData):
    """A volume read from a file, with reader metadata.

    Attributes
    ----------
    metadata : dict
        Plain Python values only (str, int, float, bool, tuples), so it can be shown in the UI or logged.
        Keys a reader may set:

        ``format``
            ``'raw'``, ``'nrrd'``, ``'metaimage'``, ``'vdb'``, ``'nifti'``, ``'dicom'`` or ``'tiff'``.
        ``notes``
            Sentences the import shows as information: what was chosen for the user (the first channel, one time
            point, the largest of several DICOM series) and how to choose otherwise.
        ``data_file``
            The file the voxels came from (a detached header's data file).
        ``space``
            NRRD ``space`` / MetaImage ``AnatomicalOrientation`` as written in the file, ``'right-anterior-superior'``
            for NIfTI, ``'left-posterior-superior'`` for DICOM; object coordinates are the file's own space
            coordinates, never flipped (LPS stays LPS).
        ``grid``, ``grid_class``, ``background``
            VDB grid name, class (``'fog volume'``, ``'level set'``, ``'unknown'``, ...) and background value,
            the value of every voxel outside the active bounding box.
        ``level_set``, ``iso_value``
            ``True`` and ``0.0`` for a VDB level set: the array holds signed distances in world units, and the
            renderer should draw the zero crossing as an isosurface instead of integrating it as a density.
        ``vector_magnitude``
            ``True`` when a vector grid was reduced to its magnitude.
        ``downsample``
            Integer factor applied per axis to fit a memory budget (1 = full resolution).
        ``nonfinite_count``, ``nonfinite_fill``
            Set by :func:`addon.readers.dispatch.read_volume`: how many NaN/Inf voxels were found and what
            replaced them.

    >>> import numpy as np
    >>> vol = LoadedVolume(np.zeros((2, 3, 4), np.uint8), metadata={"format": "raw"})
    >>> vol.shape_xyz, vol.metadata["format"]
    ((4, 3, 2), 'raw')
    """

    metadata: dict = field(default_factory=dict)
    #: The 2nd, 3rd, ... channels of a multi-component file (each the shape of ``array``, which is the first):
    #: ``all_channels`` gives them in order. Empty for a scalar file.
    channels: tuple = ()

    @property
    def all_channels(self) -> tuple:
        return (self.array, *self.channels)


def split_channels(block: np.ndarray, axis: int, source: str) -> tuple:
    """The channels of an interleaved block (``axis``: the component axis of the numpy array), each C-contiguous,
    or a ``VolumeReadError`` for more than ``core.channels.MAX_CHANNELS``."""
    from ..core.channels import MAX_CHANNELS
    from .errors import VolumeReadError

    count = block.shape[axis]
    if count > MAX_CHANNELS:
        raise VolumeReadError(f"{source}: {count} components per voxel; VolRay shows at most {MAX_CHANNELS} channels "
                              "of one volume (extract the ones you need)")
    return tuple(np.ascontiguousarray(np.take(block, c, axis=axis)) for c in range(count))


def channel_notes(parts) -> dict:
    """The ``notes`` metadata of a multi-component read: how many channels, and that ``array`` is the first."""
    if len(parts) < 2:
        return {}
    return {"notes": (f"{len(parts)} channels per voxel, each drawn as a channel of its own with its own TF "
                      "(Channels panel; volray render: one --tf per channel)",)}


def reading_notes(metadata: dict, fill_option: str) -> list:
    """``(level, sentence)`` of what a read did to the data that the user should hear of: NaN/Inf voxels replaced
    (``fill_option`` names where to choose otherwise), a downsample to fit memory (``'WARNING'``), and the
    reader's own notes (``'INFO'``).

    >>> reading_notes({"nonfinite_count": 3, "nonfinite_fill": "zero", "notes": ("2 series",)}, "--nonfinite")
    [('WARNING', '3 NaN/Inf voxels replaced with 0; --nonfinite chooses otherwise'), ('INFO', '2 series')]
    """
    out = []
    count = int(metadata.get("nonfinite_count", 0) or 0)
    if count:
        fill = metadata.get("nonfinite_fill", "zero")
        what = {"zero": "replaced with 0", "min": "replaced with the smallest finite value",
                "none": "kept (they may blank whole rays)"}.get(fill, fill)
        out.append(("WARNING", f"{count} NaN/Inf voxels {what}; {fill_option} chooses otherwise"))
    factor = int(metadata.get("downsample", 1) or 1)
    if factor > 1:
        out.append(("WARNING", f"downsampled {factor}x per axis to fit the memory budget"))
    out.extend(("INFO", str(note)) for note in metadata.get("notes", ()))
    return out
