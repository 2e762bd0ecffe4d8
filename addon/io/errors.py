"""The one error type every VolRay reader raises.

The import operator turns a :class:`VolumeReadError` into ``self.report({'ERROR'}, str(err))``, so its message
is written for the user: what was wrong (naming the file, the field or the sizes involved) and how to fix it.
"""

from __future__ import annotations

__all__ = ["VolumeReadError"]


class VolumeReadError(ValueError):
    """A volume file could not be read; the message says why and what to do.

    It derives from ``ValueError`` so callers that already catch bad values keep working.

    >>> try:
    ...     raise VolumeReadError("head.raw: file not found; check the path")
    ... except ValueError as err:
    ...     print(err)
    head.raw: file not found; check the path
    """
