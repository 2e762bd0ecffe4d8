"""Frame following (addon/sequence_frames.py): doctests, and VolRay's frame mapping against Blender's Volume formula."""

import doctest

import pytest

from volray.addon.io import sequence_frames


def test_doctests():
    assert doctest.testmod(sequence_frames).failed == 0


def blender_file_frame(scene, frame_start, duration, offset, mode):
    """Blender's BKE_volume_sequence_frame (source/blender/blenkernel/intern/volume.cc), CLIP left out."""
    frame = scene - frame_start + 1
    if mode == "EXTEND":
        frame = min(max(frame, 1), duration)
    elif mode == "REPEAT":
        frame %= duration
        frame = duration if frame == 0 else frame
    elif mode == "PING_PONG":
        period = duration * 2 - 2
        frame %= period
        frame = period if frame == 0 else frame
        frame = duration * 2 - frame if frame > duration else frame
    return frame + offset


@pytest.mark.parametrize("mode", ["extend", "repeat", "ping_pong"])
@pytest.mark.parametrize("volray_offset", [0, 7, -12])
def test_blender_settings_show_the_same_file(tmp_path, mode, volray_offset):
    for n in range(5, 10):
        (tmp_path / f"smoke_{n:04d}.vdb").write_bytes(b"")
    seq = sequence_frames.sequence_of(tmp_path / "smoke_0005.vdb")
    blender = sequence_frames.blender_volume_sequence(seq, volray_offset, mode)
    back_offset, back_mode, note = sequence_frames.from_blender_volume(blender["frame_start"], blender["frame_offset"],
                                                                 blender["sequence_mode"])
    assert (back_offset, back_mode, note) == (volray_offset, mode, "")
    for scene in range(-30, 40):
        ours = sequence_frames.frame_file(tmp_path / "smoke_0005.vdb", scene, volray_offset, mode)
        theirs = blender_file_frame(scene, blender["frame_start"], blender["frame_duration"], blender["frame_offset"],
                                    blender["sequence_mode"])
        assert ours.endswith(f"smoke_{theirs:04d}.vdb"), (scene, ours, theirs)


def test_clip_maps_to_hold_with_a_note():
    offset, mode, note = sequence_frames.from_blender_volume(1, 0, "CLIP")
    assert (offset, mode) == (0, "extend") and "Clip" in note


def test_sequence_cache_sees_new_files(tmp_path):
    (tmp_path / "f_01.vdb").write_bytes(b"")
    assert sequence_frames.sequence_of(tmp_path / "f_01.vdb").frames == (1,)
    (tmp_path / "f_02.vdb").write_bytes(b"")
    import os
    os.utime(tmp_path, ns=(1, os.stat(tmp_path).st_mtime_ns + 1_000_000))  # coarse-mtime file systems
    assert sequence_frames.sequence_of(tmp_path / "f_01.vdb").frames == (1, 2)


def test_unknown_mode_is_refused(tmp_path):
    (tmp_path / "f_01.vdb").write_bytes(b"")
    with pytest.raises(ValueError, match="known: extend, repeat, ping_pong, error"):
        sequence_frames.frame_file(tmp_path / "f_01.vdb", 1, 0, "clip")
