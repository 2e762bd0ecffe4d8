"""Label colour tables: 3D Slicer (``.ctbl`` / ``.txt``) and ITK-SNAP label description files (pure, no bpy).

* Slicer: ``index name R G B A`` per line (0-255 each, ``#`` comments), the name one word;
* ITK-SNAP: ``IDX -R- -G- -B- -A-- VIS MSH "LABEL"`` per line: R G B 0-255, A an opacity 0-1, VIS 0/1, the name
  quoted (may hold spaces).

The format is told by the line, so a ``.txt`` file of either kind reads. Colours are sRGB display colours and
become linear (``core.labels.srgb_to_linear``). A line that fits neither is an error naming the file and line;
nothing is returned half read.

>>> table = parse_color_table('# Slicer\\n0 Background 0 0 0 0\\n1 liver 255 0 0 255\\n', "seg.ctbl")
>>> [(e.value, e.name, e.colour, e.opacity) for e in table.entries][1]
(1, 'liver', (1.0, 0.0, 0.0), 1.0)
>>> parse_color_table('  5   0 255   0  0.5  1  1    "left kidney"\\n', "labels.txt").entries[0].name
'left kidney'
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

from ..core.labels import LabelEntry, LabelTable, srgb_to_linear

__all__ = ["ColorTableError", "parse_color_table", "read_color_table"]


class ColorTableError(ValueError):
    """A colour table that cannot be read; the message names the file and the line."""


_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


def _byte(text, where):
    value = float(text)
    if not 0.0 <= value <= 255.0:
        raise ColorTableError(f"{where}: colour component {text} is outside 0..255")
    return value / 255.0


def _colour(parts, where):
    return tuple(float(c) for c in srgb_to_linear([_byte(p, where) for p in parts]))


def _label_value(text, where):
    if not re.fullmatch(r"[+-]?\d+", text):
        raise ColorTableError(f"{where}: the label value {text!r} is not a whole number")
    return int(text)


def _itksnap_entry(fields, where):
    """``IDX R G B A VIS MSH "LABEL"``: eight fields, the first seven numbers."""
    value = _label_value(fields[0], where)
    alpha = float(fields[4])
    if not 0.0 <= alpha <= 1.0:
        raise ColorTableError(f"{where}: the opacity {fields[4]} is outside 0..1")
    return LabelEntry(value, fields[7], _colour(fields[1:4], where), alpha, fields[5] not in ("0", "0.0"))


def _slicer_entry(fields, where):
    """``index name R G B A``: the name one word, the colours and alpha 0..255."""
    value = _label_value(fields[0], where)
    return LabelEntry(value, fields[1], _colour(fields[2:5], where), _byte(fields[5], where))


def _entry(line, where):
    try:
        fields = shlex.split(line, comments=False, posix=True)
    except ValueError as exc:
        raise ColorTableError(f"{where}: {exc} in {line.strip()!r}") from None
    numeric = [bool(_NUMBER.match(f)) for f in fields]
    if len(fields) == 8 and all(numeric[:7]):
        return _itksnap_entry(fields, where)
    if len(fields) == 6 and numeric[0] and all(numeric[2:]):
        return _slicer_entry(fields, where)
    raise ColorTableError(f"{where}: expected 'index name R G B A' (3D Slicer) or 'IDX R G B A VIS MSH \"LABEL\"' "
                          f"(ITK-SNAP), got {line.strip()!r}")


def parse_color_table(text: str, source: str = "<string>") -> LabelTable:
    """A ``LabelTable`` from the text of a Slicer or ITK-SNAP colour table (see the module docstring)."""
    entries, seen = [], {}
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        where = f"{source}, line {number}"
        entry = _entry(stripped, where)
        if entry.value in seen:
            raise ColorTableError(f"{where}: label {entry.value} is listed twice (first on line {seen[entry.value]})")
        seen[entry.value] = number
        entries.append(entry)
    if not entries:
        raise ColorTableError(f"{source}: no label entries found (lines like 'index name R G B A')")
    return LabelTable(tuple(entries))


def read_color_table(path) -> LabelTable:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig", errors="replace")
    except OSError as exc:
        raise ColorTableError(f"{path}: cannot read the colour table ({exc.strerror or exc})") from None
    return parse_color_table(text, str(path))
