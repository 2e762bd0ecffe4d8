"""``ResourceCache`` as a plain object (uploads stubbed, no GPU context): what it keeps, for how long, and that
``Uncached`` keeps nothing behind the same interface. The session's own cache is tested through the engine in
tests/blender/test_lifecycle.py and test_register.py."""

from types import SimpleNamespace

import numpy as np
import pytest

from volray.addon.render import resource_cache, textures


@pytest.fixture
def uploads(monkeypatch):
    """Stand-ins for the GPU uploads, counting them."""
    made = []

    def volume(array):
        made.append("volume")
        return SimpleNamespace(gpu_bytes=array.nbytes)

    def lut(table, domain):
        made.append("lut")
        return SimpleNamespace(table=table, domain=domain)

    monkeypatch.setattr(textures, "upload_volume", volume)
    monkeypatch.setattr(textures, "upload_lut", lut)
    return made


def data_key(path="/data/ct.nhdr", size=100, mtime=1):
    return (path, size, mtime, "{}", ())


def test_each_key_is_uploaded_once(uploads):
    cache = resource_cache.ResourceCache()
    block = np.zeros(10, np.uint8)
    assert cache.gpu_volume(data_key(), block) is cache.gpu_volume(data_key(), block)
    assert uploads == ["volume"] and cache.build_counts == {"volume": 1}
    baked = []
    bake = lambda: baked.append(1) or SimpleNamespace(table=np.zeros((2, 4)), domain=(0.0, 1.0))
    assert cache.gpu_lut("tf", bake) is cache.gpu_lut("tf", bake) and baked == [1]


def test_a_newer_version_of_a_file_replaces_the_older_textures(uploads):
    cache = resource_cache.ResourceCache()
    block = np.zeros(10, np.uint8)
    cache.gpu_volume(data_key(mtime=1), block)
    cache.gpu_volume((data_key(mtime=1), "brick", 16, 3, 0), block)
    cache.gpu_volume(data_key(path="/data/other.nhdr"), block)
    cache.gpu_volume(data_key(mtime=2), block)
    assert set(cache.volume_keys()) == {data_key(path="/data/other.nhdr"), data_key(mtime=2)}


def test_textures_not_drawn_for_unused_draws_draws_are_dropped(uploads):
    cache = resource_cache.ResourceCache(unused_draws=2)
    block = np.zeros(10, np.uint8)
    cache.begin_draw()
    cache.gpu_volume(data_key(path="/data/gone.nhdr"), block)
    cache.gpu_volume(data_key(), block)
    cache.end_draw()
    for draw in range(3):
        cache.begin_draw()
        cache.gpu_volume(data_key(), block)
        cache.end_draw()
        assert (data_key(path="/data/gone.nhdr") in cache.volume_keys()) == (draw < 2)
    assert cache.volume_keys() == (data_key(),)


def test_derived_resources_keep_the_last_few_of_each_kind():
    cache = resource_cache.ResourceCache(max_per_kind=2)
    for key in range(4):
        cache.cached("table", key, lambda key=key: f"table {key}")
        cache.cached("grid", key, lambda key=key: f"grid {key}")
    assert cache.cached("table", 3, lambda: "rebuilt") == "table 3"
    assert cache.cached("table", 0, lambda: "rebuilt") == "rebuilt"
    assert cache.stats()["tables"] == 4 and cache.build_counts == {"table": 5, "grid": 4}


def test_two_caches_share_nothing(uploads):
    first, second = resource_cache.ResourceCache(), resource_cache.ResourceCache()
    first.gpu_volume(data_key(), np.zeros(10, np.uint8))
    assert first.stats()["volumes"] == 1 and second.stats()["volumes"] == 0
    assert first.data_cache is not second.data_cache


def test_uncached_builds_every_time_behind_the_same_interface(uploads):
    uncached = resource_cache.Uncached()
    assert isinstance(uncached, resource_cache.Resources)
    uncached.begin_draw()
    uncached.gpu_volume(data_key(), np.zeros(10, np.uint8))
    uncached.gpu_volume(data_key(), np.zeros(10, np.uint8))
    uncached.end_draw()
    assert uploads == ["volume", "volume"]
    assert uncached.cached("table", 1, lambda: "a") == "a" and uncached.cached("table", 1, lambda: "b") == "b"
