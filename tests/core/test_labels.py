"""Label maps (issue 16): nearest and smooth-boundary sampling, the table's rows, bad volumes."""

import numpy as np
import pytest

from volray.addon.core.labels import (
    FALLBACK_COLOUR,
    LabelEntry,
    LabelError,
    LabelTable,
    label_rows,
    label_values,
    nearest_labels,
    smooth_labels,
)


def test_nearest_label_is_the_nearest_voxel_centre():
    lab = np.array([[[1, 3]]])  # nx = 2: centres at u = 0.25, 0.75, the face at 0.5
    tex = np.array([[0.0, 0.5, 0.5], [0.49, 0.5, 0.5], [0.5, 0.5, 0.5], [1.0, 0.5, 0.5]])
    assert nearest_labels(lab, tex).tolist() == [1, 1, 3, 3]


def test_smooth_labels_pick_the_largest_indicator_never_a_value_between():
    lab = np.zeros((1, 3, 3), np.int32)
    lab[0, 1, 1] = 5  # one voxel of 5 in 0: its indicator is 0.5 on a rounded square around the centre
    u = np.linspace(0, 1, 61)
    tex = np.stack(np.meshgrid(u, u, [0.5], indexing="ij"), -1).reshape(-1, 3)
    got = smooth_labels(lab, tex)
    assert set(np.unique(got)) == {0, 5}
    inside = np.abs(tex[:, 0] - 0.5) + np.abs(tex[:, 1] - 0.5) < 0.15
    assert (got[inside] == 5).all()
    # The boundary is the indicator's 0.5 crossing, not the voxel faces: corners of the face square are 0.
    corner = np.array([[0.5 + 1 / 6 - 0.01, 0.5 + 1 / 6 - 0.01, 0.5]])
    assert smooth_labels(lab, corner).tolist() == [0] and nearest_labels(lab, corner).tolist() == [5]


def test_rows_cover_the_volume_range_with_fallback_for_unlisted_labels():
    table = LabelTable((LabelEntry(2, "a", (0.0, 1.0, 0.0), 1.0), LabelEntry(4, "b", (0.0, 0.0, 1.0), 0.5, False)))
    rows = label_rows(table, label_values(np.array([2, 3, 4], np.uint8)), ref_length=2.0)
    assert rows.lo == 2 and rows.missing == (3,)
    np.testing.assert_allclose(rows.table[1, :3], FALLBACK_COLOUR)
    assert rows.table[2, 3] == 0.0  # hidden
    assert rows.table[0, 3] == pytest.approx(-np.log1p(-(1 - 1e-12)) / 2.0, rel=1e-6)


def test_bad_label_volumes_are_refused():
    with pytest.raises(LabelError, match="whole numbers only"):
        label_values(np.array([0.0, 1.5]))
    with pytest.raises(LabelError, match="at most 65536 consecutive"):
        label_values(np.array([0, 70000], np.int32))
