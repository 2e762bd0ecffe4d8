"""Numbered sequences: discovery from a member or a pattern, padding rules, and the out-of-range policy."""

import doctest

import pytest

from volray.addon.io import sequence
from volray.addon.io.errors import VolumeReadError
from volray.addon.io.sequence import Sequence, find_sequence, frame_path


def _touch(folder, *names):
    for name in names:
        (folder / name).write_bytes(b"")


def test_doctests():
    result = doctest.testmod(sequence, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def test_from_a_member(tmp_path):
    _touch(tmp_path, "smoke_0001.vdb", "smoke_0002.vdb", "smoke_0003.vdb", "smoke_0010.vdb")
    _touch(tmp_path, "smoke_0004.vdb.bak", "smoke_0005.VDB", "fire_0001.vdb", "smoke_001.vdb", "smoke_00001.vdb")
    seq = find_sequence(tmp_path / "smoke_0002.vdb")
    assert (seq.folder, seq.prefix, seq.suffix, seq.padding) == (tmp_path, "smoke_", ".vdb", 4)
    assert seq.frames == (1, 2, 3, 10) and (seq.first, seq.last, len(seq)) == (1, 10, 4)
    assert seq.paths[-1] == tmp_path / "smoke_0010.vdb"


def test_the_member_need_not_exist(tmp_path):
    _touch(tmp_path, "a_0001.vdb", "a_0002.vdb")
    assert find_sequence(tmp_path / "a_0007.vdb").frames == (1, 2)


@pytest.mark.parametrize("pattern", ["smoke_####.vdb", "smoke_%04d.vdb"])
def test_from_a_pattern(tmp_path, pattern):
    _touch(tmp_path, "smoke_0001.vdb", "smoke_0002.vdb", "smoke_12345.vdb", "smoke_002.vdb")
    seq = find_sequence(tmp_path / pattern)
    assert seq.padding == 4 and seq.frames == (1, 2, 12345)  # wider numbers belong; narrower padding does not
    assert seq.pattern == "smoke_####.vdb"


def test_unpadded_sequence(tmp_path):
    _touch(tmp_path, "f1.raw", "f2.raw", "f10.raw", "f100.raw", "f01.raw")
    seq = find_sequence(tmp_path / "f2.raw")
    assert seq.padding == 0 and seq.frames == (1, 2, 10, 100)
    assert frame_path(seq, 10).name == "f10.raw"
    assert find_sequence(tmp_path / "f#.raw").frames == (1, 2, 10, 100)


def test_full_width_member_of_a_padded_sequence(tmp_path):
    _touch(tmp_path, "s_0998.vdb", "s_0999.vdb", "s_1000.vdb")
    seq = find_sequence(tmp_path / "s_1000.vdb")
    assert seq.padding == 4 and seq.frames == (998, 999, 1000)


def test_last_number_is_the_frame_and_multi_part_suffix(tmp_path):
    _touch(tmp_path, "sim_v2_0001.raw.gz", "sim_v2_0002.raw.gz", "sim_v3_0001.raw.gz")
    seq = find_sequence(tmp_path / "sim_v2_0001.raw.gz")
    assert (seq.prefix, seq.suffix, seq.frames) == ("sim_v2_", ".raw.gz", (1, 2))


def test_prefix_with_regex_characters(tmp_path):
    _touch(tmp_path, "a+b (1)[x]_01.vdb", "a+b (1)[x]_02.vdb", "aab (1)[x]_03.vdb")
    assert find_sequence(tmp_path / "a+b (1)[x]_01.vdb").frames == (1, 2)


def test_errors(tmp_path):
    with pytest.raises(VolumeReadError, match="has no frame number"):
        find_sequence(tmp_path / "smoke.vdb")
    with pytest.raises(VolumeReadError, match="does not exist"):
        find_sequence(tmp_path / "nowhere" / "smoke_0001.vdb")
    with pytest.raises(VolumeReadError, match="no files match 'smoke_####.vdb'"):
        find_sequence(tmp_path / "smoke_0001.vdb")


SEQ = Sequence(folder=__import__("pathlib").Path("/sim"), prefix="f_", suffix=".vdb", padding=3, frames=(2, 3, 4, 6))


@pytest.mark.parametrize(
    "mode, frame, expected",
    [
        ("extend", 0, 2), ("extend", 2, 2), ("extend", 5, 4), ("extend", 6, 6), ("extend", 99, 6),
        ("clip", 1, None), ("clip", 7, None), ("clip", 5, 4), ("clip", 3, 3),
        ("repeat", 7, 2), ("repeat", 8, 3), ("repeat", 1, 6), ("repeat", -3, 2),
        ("ping_pong", 7, 4), ("ping_pong", 8, 4), ("ping_pong", 10, 2), ("ping_pong", 11, 3), ("ping_pong", 1, 3),
        ("error", 3, 3), ("EXTEND", 1, 2),
    ],
)  # fmt: skip
def test_frame_modes(mode, frame, expected):
    result = frame_path(SEQ, frame, mode)
    assert (None if result is None else int(result.name[2:5])) == expected


@pytest.mark.parametrize("frame", [1, 5, 7])
def test_error_mode_refuses_missing_frames(frame):
    with pytest.raises(VolumeReadError, match=f"frame {frame} of f_###.vdb is missing"):
        frame_path(SEQ, frame, "error")


def test_unknown_mode():
    with pytest.raises(ValueError, match="known: extend, clip, repeat, ping_pong, error"):
        frame_path(SEQ, 2, "bounce")


def test_single_frame_sequence_ping_pong_and_repeat():
    one = Sequence(folder=SEQ.folder, prefix="f_", suffix=".vdb", padding=3, frames=(5,))
    assert {frame_path(one, f, m).name for f in (1, 5, 9) for m in ("extend", "repeat", "ping_pong")} == {"f_005.vdb"}
