"""Reading EXR files in tests with the OpenEXR package: independent of VolRay's own writer (``addon/io/exr.py``)."""

import numpy as np
import OpenEXR


def read_exr(path) -> tuple[dict, dict]:
    """``(channels, header)`` of a single-part EXR; channel arrays have row 0 at the *top* (file order)."""
    with OpenEXR.File(str(path), separate_channels=True) as exr:
        part = exr.parts[0]
        channels = {name: np.array(ch.pixels) for name, ch in part.channels.items()}
        header = dict(part.header)
    return channels, header

