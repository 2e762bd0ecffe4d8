"""Volume file readers: pure Python with numpy (plus OpenVDB's module for ``.vdb``, and the bundled nibabel, pydicom
and tifffile, imported when such a file is read), no ``bpy`` at import.

Every reader returns a :class:`~addon.readers.loaded.LoadedVolume` (a ``VolumeData`` with reader metadata) and
raises :class:`~addon.readers.errors.VolumeReadError` for anything wrong with the file, with a message meant
for the user. :func:`~addon.readers.dispatch.read_volume` picks the reader from the file name.
"""

from .dicom import SeriesInfo, list_series, read_dicom
from .errors import VolumeReadError
from .formats import SUPPORTED_SUFFIXES, read_volume, sanitize, volume_format
from .loaded import LoadedVolume
from .metaimage import read_mhd
from .nifti import read_nifti
from .nrrd import read_nhdr
from .raw import RawOptions, parse_raw_filename, read_raw
from .sequence import Sequence, find_sequence, frame_path
from .tiff import read_tiff
from .vdb import GridInfo, list_grids, read_vdb

__all__ = [
    "SUPPORTED_SUFFIXES",
    "GridInfo",
    "LoadedVolume",
    "RawOptions",
    "Sequence",
    "SeriesInfo",
    "VolumeReadError",
    "find_sequence",
    "frame_path",
    "list_grids",
    "list_series",
    "parse_raw_filename",
    "read_dicom",
    "read_mhd",
    "read_nhdr",
    "read_nifti",
    "read_raw",
    "read_tiff",
    "read_vdb",
    "read_volume",
    "sanitize",
    "volume_format",
]
