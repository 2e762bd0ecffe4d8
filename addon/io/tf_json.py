"""The ``volray-tf`` JSON format (docs/TF_JSON.md): transfer functions as text and files (pure, no bpy).

The document layout is :func:`~volray.addon.core.transfer_function.as_dict`; this module writes it
as readable text and reads it back with a check of every key, so ``from_json(to_json(tf)) == tf``.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..core.transfer_function import FORMAT_NAME, FORMAT_VERSION, TransferFunction, TransferFunctionError, as_dict

__all__ = ["from_json", "load_json", "save_json", "to_json"]


def to_json(tf, compact=False):
    """Serialise a TF to the ``volray-tf`` JSON format (docs/TF_JSON.md).

    Floats are written with ``repr``, so ``from_json(to_json(tf)) == tf`` exactly. The default
    layout puts one key, and one control point, per line (readable, diff-friendly); ``compact``
    gives a single line.

    >>> print(to_json(TransferFunction(opacity_points=((0.0, 0.0), (1.0, 0.5)))))
    {
      "format": "volray-tf",
      "version": 1,
      "domain": [0.0, 1.0],
      "gamma": 1.0,
      "invert": false,
      "colormap": "grayscale",
      "opacity_points": [
        [0.0, 0.0],
        [1.0, 0.5]
      ],
      "ref_length": 1.0,
      "ref_unit": "voxel"
    }
    """
    doc = as_dict(tf)
    if compact:
        return json.dumps(doc, allow_nan=False)
    lines = []
    for key, value in doc.items():
        if key.endswith("_points"):
            text = "[\n" + ",\n".join(f"    {json.dumps(p, allow_nan=False)}" for p in value) + "\n  ]"
        else:
            text = json.dumps(value, allow_nan=False)
        lines.append(f"  {json.dumps(key)}: {text}")
    return "{\n" + ",\n".join(lines) + "\n}"


_REQUIRED_KEYS = ("format", "version", "domain", "gamma", "invert", "opacity_points", "ref_length", "ref_unit")
_KNOWN_KEYS = (*_REQUIRED_KEYS, "colormap", "color_points", "gradient_opacity_points")
_KEYS_SINCE_VERSION = {"gradient_opacity_points": 2}


class _NonFinite(str):
    """Where the JSON text had NaN / Infinity / -Infinity (refused after parsing, naming the key)."""


def _nonfinite_at(doc):
    """``(key path, constant)`` of the first non-finite constant in a parsed document, or None (iterative: a
    document nested as deep as the parser allows must not overflow the stack here)."""
    stack = [("", doc)]
    while stack:
        where, value = stack.pop()
        if isinstance(value, _NonFinite):
            return where, str(value)
        if isinstance(value, dict):
            items = [(f"{where}.{k}" if where else str(k), v) for k, v in value.items()]
        elif isinstance(value, list):
            items = [(f"{where}[{i}]", v) for i, v in enumerate(value)]
        else:
            continue
        stack.extend(reversed(items))  # document order
    return None


def _parse_document(text, source):
    if not isinstance(text, str):
        raise TransferFunctionError(f"{source}: expected JSON text (str), got {type(text).__name__}")
    try:
        constants = []
        doc = json.loads(text, parse_constant=lambda name: constants.append(name) or _NonFinite(name))
    except json.JSONDecodeError as exc:
        raise TransferFunctionError(
            f"{source}: not valid JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}"
        ) from exc
    except ValueError as exc:  # an integer of more than 4300 digits (Python's int limit)
        raise TransferFunctionError(f"{source}: not a usable TF JSON: {exc}") from None
    except RecursionError:  # arrays or objects nested thousands deep
        raise TransferFunctionError(f"{source}: not a usable TF JSON: nested too deeply") from None
    found = _nonfinite_at(doc) if constants else None
    if found:
        raise TransferFunctionError(f"{source}: {found[0] or 'the document'}: {found[1]} is not allowed (numbers "
                                    "must be finite)")
    if not isinstance(doc, dict):
        raise TransferFunctionError(f"{source}: the top level must be a JSON object, got {type(doc).__name__}")
    return doc


def _check_header(doc):
    missing = [k for k in _REQUIRED_KEYS if k not in doc]
    if missing:
        raise TransferFunctionError(f"missing key(s): {', '.join(missing)}")
    unknown = sorted(set(doc) - set(_KNOWN_KEYS))
    if unknown:
        raise TransferFunctionError(f"unknown key(s): {', '.join(unknown)}; known keys: {', '.join(_KNOWN_KEYS)}")
    if doc["format"] != FORMAT_NAME:
        raise TransferFunctionError(f"format: expected {FORMAT_NAME!r}, got {doc['format']!r}")
    version = doc["version"]
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise TransferFunctionError(f"version: expected a positive integer, got {version!r}")
    if version > FORMAT_VERSION:
        raise TransferFunctionError(
            f"version: the file has version {version}, written by a newer VolRay; this one reads "
            f"versions 1 to {FORMAT_VERSION}: update VolRay"
        )
    for key, since in _KEYS_SINCE_VERSION.items():
        if key in doc and version < since:
            raise TransferFunctionError(f"{key}: needs version {since} or later, but the file says version {version}")
    if doc.get("colormap") is None and doc.get("color_points") is None:
        raise TransferFunctionError("missing key: one of colormap or color_points")
    for key in ("colormap", "ref_unit"):
        if key in doc and doc[key] is not None and not isinstance(doc[key], str):
            raise TransferFunctionError(f"{key}: expected a string, got {doc[key]!r}")


def from_json(text, source="<string>"):
    """Read a TF from ``volray-tf`` JSON text (docs/TF_JSON.md).

    Parameters
    ----------
    text : str
        The JSON document.
    source : str, optional
        Where it came from (a path), used in error messages.

    Returns
    -------
    TransferFunction

    Raises
    ------
    TransferFunctionError
        If the text is not JSON, a key is missing, unknown or of the wrong type, a value is
        invalid, or the version is newer than this VolRay reads; the message names the key.

    Examples
    --------
    >>> from_json(to_json(TransferFunction(gamma=0.5))).gamma
    0.5
    >>> from_json('{"format": "volray-tf", "version": 1}')  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    volray.addon.core.transfer_function.TransferFunctionError: <string>: missing key(s): domain, gamma, invert, ...
    """
    doc = _parse_document(text, source)
    try:
        _check_header(doc)
        fields = {k: v for k, v in doc.items() if k not in ("format", "version")}
        return TransferFunction(**fields)
    except TransferFunctionError as exc:
        raise TransferFunctionError(f"{source}: {exc}") from exc


def save_json(tf, path):
    """Write a TF to ``path`` as ``volray-tf`` JSON (UTF-8, trailing newline).

    >>> import tempfile, os
    >>> path = os.path.join(tempfile.mkdtemp(), "tf.json")
    >>> save_json(TransferFunction(), path); load_json(path) == TransferFunction()
    True
    """
    Path(path).write_text(to_json(tf) + "\n", encoding="utf-8")


def load_json(path):
    """Read a TF from a ``volray-tf`` JSON file; errors name the file (see ``from_json``).

    >>> import tempfile, os
    >>> path = os.path.join(tempfile.mkdtemp(), "tf.json")
    >>> _ = Path(path).write_text("[1, 2]")
    >>> load_json(path)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    volray.addon.core.transfer_function.TransferFunctionError: ...tf.json: the top level must be a JSON object, got list
    """
    return from_json(Path(path).read_text(encoding="utf-8"), source=str(path))
