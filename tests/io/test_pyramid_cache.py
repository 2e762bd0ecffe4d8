"""The pyramid on disk: whole or absent, found by content, in the folder the user sets."""

import os

import numpy as np
import pytest

from volray.addon.io import pyramid_cache


def test_levels_round_trip_and_folder_is_whole(tmp_path):
    levels = (np.arange(8, dtype=np.uint8).reshape(2, 2, 2), np.ones((1, 1, 1), np.uint8))
    target = pyramid_cache.store_levels(tmp_path / "p", levels, (4, 4, 4))
    assert pyramid_cache.stored_factors(target) == (2, 4)
    assert np.array_equal(pyramid_cache.load_level(target, 2), levels[0])
    assert pyramid_cache.load_level(target, 8) is None
    assert [p.name for p in tmp_path.iterdir()] == ["p"]  # no temporary folder left


def test_signature_follows_content_not_name(tmp_path):
    a, b = tmp_path / "a.raw", tmp_path / "b.raw"
    data = np.zeros(300_000, np.uint8)
    data.tofile(a)
    data.tofile(b)
    assert pyramid_cache.content_signature(a) == pyramid_cache.content_signature(b)
    data[-1] = 1
    data.tofile(b)
    assert pyramid_cache.content_signature(a) != pyramid_cache.content_signature(b)
    assert pyramid_cache.content_signature(a, '{"shape": 1}') != pyramid_cache.content_signature(a)


def test_cache_folder_beside_the_data_or_where_the_user_says(tmp_path, monkeypatch):
    data = tmp_path / "d" / "v.raw"
    data.parent.mkdir()
    data.write_bytes(b"x")
    monkeypatch.delenv(pyramid_cache.CACHE_ENV, raising=False)
    assert pyramid_cache.cache_folder(data, "s1").parent == data.parent / ".volray_cache"
    monkeypatch.setenv(pyramid_cache.CACHE_ENV, str(tmp_path / "c"))
    assert pyramid_cache.cache_folder(data, "s1") == tmp_path / "c" / "v.raw.s1"
    assert pyramid_cache.cache_folder(data, "s1", folder=tmp_path / "e").parent == tmp_path / "e"


def test_the_users_cache_folder_comes_before_the_environment_and_the_data_folder(tmp_path, monkeypatch):
    from volray.addon.io import pyramid_cache

    data = tmp_path / "data" / "ct.raw"
    data.parent.mkdir()
    data.write_bytes(b"\0" * 64)
    monkeypatch.setenv(pyramid_cache.CACHE_ENV, str(tmp_path / "env"))
    try:
        pyramid_cache.set_cache_folder(tmp_path / "mine")
        assert pyramid_cache.cache_folder(data, "abc").parent == tmp_path / "mine"
        pyramid_cache.set_cache_folder(None)
        assert pyramid_cache.cache_folder(data, "abc").parent == tmp_path / "env"
        monkeypatch.delenv(pyramid_cache.CACHE_ENV)
        assert pyramid_cache.cache_folder(data, "abc").parent == data.parent / ".volray_cache"
    finally:
        pyramid_cache.set_cache_folder(None)


# --- stale pyramids: the data file's size and mtime are recorded ---------------------------------------------------


_SHAPE = (128, 256, 256)  # z, y, x: 8 MiB, so half of it lies between the sampled blocks


def _data_with_pyramid(tmp_path):
    """A raw file and its stored pyramid (found the way the renderer finds it: ``cache_folder`` of the file)."""
    path = tmp_path / "ct_256x256x128_uint8.raw"
    data = np.zeros(_SHAPE, np.uint8)
    data[10:20, 100:120, 100:120] = 100
    data.tofile(path)
    folder = pyramid_cache.cache_folder(path, pyramid_cache.content_signature(path), folder=tmp_path / "cache")
    levels = (data[::2, ::2, ::2].copy(), data[::4, ::4, ::4].copy())
    pyramid_cache.store_levels(folder, levels, _SHAPE)
    return path, folder


def _unsampled_slices(path):
    """Two z slices whose bytes no sampled block of the signature reads."""
    size = path.stat().st_size
    starts = sorted({0, max(0, size - pyramid_cache._BLOCK)} | {size * k // pyramid_cache._SAMPLES
                                                                 for k in range(1, pyramid_cache._SAMPLES)})
    slice_bytes = _SHAPE[1] * _SHAPE[2]
    missed = [z for z in range(_SHAPE[0])
              if not any(s < (z + 1) * slice_bytes and z * slice_bytes < s + pyramid_cache._BLOCK for s in starts)]
    assert missed, "every slice is sampled: the test needs a larger file"
    return missed[:2]


def _edit_in_place(path, slices, value=200):
    before = os.stat(path)
    mapped = np.memmap(path, np.uint8, mode="r+", shape=_SHAPE)
    for z in slices:
        mapped[z] = value
    mapped.flush()
    del mapped
    after = os.stat(path)
    if after.st_mtime_ns == before.st_mtime_ns:  # a coarse file-system clock: the edit still moves the mtime
        os.utime(path, ns=(after.st_atime_ns, before.st_mtime_ns + 1_000_000_000))
    return before


def test_an_unchanged_file_reuses_its_stored_levels(tmp_path):
    path, folder = _data_with_pyramid(tmp_path)
    again = pyramid_cache.cache_folder(path, pyramid_cache.content_signature(path), folder=tmp_path / "cache")
    assert again == folder
    assert pyramid_cache.stored_factors(folder) == (2, 4)
    assert pyramid_cache.load_level(folder, 2) is not None


def test_an_in_place_edit_that_misses_every_sampled_block_makes_the_levels_stale(tmp_path):
    path, folder = _data_with_pyramid(tmp_path)
    signature = pyramid_cache.content_signature(path)
    _edit_in_place(path, _unsampled_slices(path))
    assert pyramid_cache.content_signature(path) == signature  # the signature alone cannot see this edit
    again = pyramid_cache.cache_folder(path, signature, folder=tmp_path / "cache")
    assert again == folder
    assert pyramid_cache.stored_factors(folder) == ()
    assert pyramid_cache.load_level(folder, 2) is None
    # ... and the levels built again replace the stale ones, which then count as whole
    fresh = np.full((64, 128, 128), 7, np.uint8)
    pyramid_cache.store_levels(folder, (fresh,), _SHAPE)
    assert pyramid_cache.stored_factors(folder) == (2,)
    assert int(pyramid_cache.load_level(folder, 2)[0, 0, 0]) == 7
    assert [p.name for p in folder.parent.iterdir()] == [folder.name]  # nothing left of the old pyramid


def test_a_file_whose_mtime_is_set_back_to_the_recorded_one_reuses_its_levels(tmp_path):
    """The trade-off: an mtime preserved by the copy (cp -p, rsync -t) or set back is trusted."""
    path, folder = _data_with_pyramid(tmp_path)
    before = _edit_in_place(path, _unsampled_slices(path))
    os.utime(path, ns=(before.st_atime_ns, before.st_mtime_ns))
    pyramid_cache.cache_folder(path, pyramid_cache.content_signature(path), folder=tmp_path / "cache")
    assert pyramid_cache.stored_factors(folder) == (2, 4)


def test_a_copy_that_keeps_the_mtime_reuses_the_levels_and_a_plain_copy_rebuilds(tmp_path):
    import shutil

    path, folder = _data_with_pyramid(tmp_path)
    kept, plain = tmp_path / "kept" / path.name, tmp_path / "plain" / path.name
    kept.parent.mkdir()
    plain.parent.mkdir()
    shutil.copy2(path, kept)
    shutil.copyfile(path, plain)
    os.utime(plain, ns=(path.stat().st_atime_ns, path.stat().st_mtime_ns + 2_000_000_000))
    for copy, factors in ((kept, (2, 4)), (plain, ())):
        found = pyramid_cache.cache_folder(copy, pyramid_cache.content_signature(copy), folder=tmp_path / "cache")
        assert found == folder and pyramid_cache.stored_factors(found) == factors, copy


def test_the_renderer_sees_an_in_place_edit_of_a_detached_headers_data_file(tmp_path):
    """Through ``render.preparation`` and the data cache, as the engine's --level render does: the pyramid
    found for a .nhdr watches the data file it names."""
    from volray.addon.io.data_cache import DataCache
    from volray.addon.io.formats import read_volume
    from volray.addon.render import preparation

    class Resources:  # what preparation asks of the session's resources
        def __init__(self):
            self.tables = {}

        def cached(self, kind, key, factory):
            if (kind, key) not in self.tables:
                self.tables[kind, key] = factory()
            return self.tables[kind, key]

        def peek(self, kind, key):
            return self.tables.get((kind, key))

    data_file = tmp_path / "ct.raw"
    data = np.zeros(_SHAPE, np.uint8)
    data[10:20, 100:120, 100:120] = 100
    data.tofile(data_file)
    header = tmp_path / "ct.nhdr"
    header.write_text("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 256 256 128\nencoding: raw\n"
                      "data file: ct.raw\n")
    pyramid_cache.set_cache_folder(tmp_path / "cache")
    try:
        cache = DataCache(read_volume)

        def level_mean():
            key, volume = cache.get(str(header), {})
            resources = Resources()
            assert 2 in preparation.ensure_pyramid(key, volume.array, resources)
            level = preparation.preview_level(key, volume.array.shape, volume.array.size // 8, resources)
            return float(np.mean(level.array))

        before = level_mean()
        slices = _unsampled_slices(data_file)
        _edit_in_place(data_file, slices)
        expected = data.astype(np.float64)
        expected[10:20, 100:120, 100:120] = 100
        expected[slices] = 200
        assert level_mean() == pytest.approx(expected.mean(), rel=1e-6) != before
    finally:
        pyramid_cache.set_cache_folder(None)
