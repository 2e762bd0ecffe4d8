"""The extension's version, read from ``blender_manifest.toml`` (pure: no bpy).

The manifest is the one place the version is written (Blender's extension tool reads it too), so files
that record which VolRay made them (EXR metadata, stamp fields) read it from there instead of a copy.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["MANIFEST", "volray_version"]

#: ``blender_manifest.toml`` beside the package's ``__init__.py`` (two folders up from ``addon/core/``).
MANIFEST = Path(__file__).resolve().parents[2] / "blender_manifest.toml"


def volray_version(manifest: Path = MANIFEST) -> str:
    """The ``version`` field of the extension's manifest.

    Parameters
    ----------
    manifest : Path
        The manifest to read (the package's own by default).

    Returns
    -------
    str
        The version as written, like ``'0.1.0'``.

    >>> import re; bool(re.fullmatch(r"\\d+\\.\\d+\\.\\d+.*", volray_version()))
    True
    """
    import tomllib

    with open(manifest, "rb") as f:
        return str(tomllib.load(f)["version"])
