"""The pyramid on disk: whole or absent, found by content, in the folder the user sets."""

import numpy as np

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
