"""3D Slicer and ITK-SNAP colour tables (issue 16): names, colours (sRGB -> linear), opacity, visibility; a
malformed line is an error naming the file and line."""

import numpy as np
import pytest

from volray.addon.io.color_tables import ColorTableError, parse_color_table, read_color_table

SLICER = """# Color table file /tmp/seg.ctbl
# 3 values
0 Background 0 0 0 0
1 liver 221 130 101 255
2 vessel 0 151 206 128
"""

ITKSNAP = """################################################
# ITK-SnAP Label Description File
#    IDX   -R-  -G-  -B-  -A--  VIS MSH  LABEL
################################################
    0     0    0    0        0  0  0    "Clear Label"
    1   255    0    0        1  1  1    "Label 1"
    7     0  255    0      0.5  0  1    "left kidney"
"""


def test_slicer_table():
    table = parse_color_table(SLICER, "seg.ctbl")
    entries = table.by_value()
    assert sorted(entries) == [0, 1, 2]
    assert entries[1].name == "liver" and entries[1].opacity == 1.0
    assert entries[2].opacity == pytest.approx(128 / 255)
    srgb = 221 / 255  # sRGB display value -> linear
    assert entries[1].colour[0] == pytest.approx(((srgb + 0.055) / 1.055) ** 2.4)
    assert entries[0].opacity == 0.0


def test_itksnap_table(tmp_path):
    path = tmp_path / "labels.txt"
    path.write_text(ITKSNAP)
    entries = read_color_table(path).by_value()
    assert entries[7].name == "left kidney" and entries[7].opacity == 0.5 and not entries[7].visible
    assert entries[1].colour == (1.0, 0.0, 0.0) and entries[1].visible


@pytest.mark.parametrize("text, match", [
    ("1 liver 300 0 0 255\n", "line 1: colour component 300 is outside 0..255"),
    ("1 liver 10 0 0\n", "line 1: expected 'index name R G B A'"),
    ("1.5 liver 10 0 0 255\n", "line 1: the label value '1.5' is not a whole number"),
    ("1 a 1 2 3 4\n1 b 1 2 3 4\n", "line 2: label 1 is listed twice"),
    ("# only comments\n", "no label entries"),
    ('1 255 0 0 2 1 1 "x"\n', "line 1: the opacity 2 is outside 0..1"),
    ('1 255 0 0 1 1 1 "unclosed\n', "line 1: No closing quotation"),
])
def test_malformed_tables_are_refused(text, match):
    with pytest.raises(ColorTableError, match=match):
        parse_color_table(text, "bad.ctbl")


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ColorTableError, match="cannot read the colour table"):
        read_color_table(tmp_path / "nope.ctbl")


def test_table_rows_list_labels_without_entry():
    from volray.addon.core.labels import FALLBACK_COLOUR, label_rows, label_values

    table = parse_color_table(SLICER, "seg.ctbl")
    rows = label_rows(table, label_values(np.array([0, 1, 2, 5, 9], np.int16)), ref_length=1.0)
    assert rows.missing == (5, 9)
    assert "2 label value(s) with no colour table entry" in rows.warning() and "5, 9" in rows.warning()
    np.testing.assert_allclose(rows.table[5, :3], FALLBACK_COLOUR)
    assert rows.table[0, 3] == 0.0  # Background: opacity 0, no extinction


def test_a_table_saved_with_a_byte_order_mark_and_crlf_is_read(tmp_path):
    """Windows editors save UTF-8 with a BOM; its first line was refused as '\\ufeff# c'."""
    path = tmp_path / "bom.ctbl"
    path.write_bytes(b"\xef\xbb\xbf# c\r\n1 a 255 0 0 255\r\n")
    table = read_color_table(path)
    assert [e.name for e in table.entries] == ["a"]
