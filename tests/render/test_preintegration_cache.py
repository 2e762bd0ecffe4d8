"""The pre-integration table through ``prepare_items`` and a ``ResourceCache`` (uploads stubbed, no GPU context):
one table per TF, at the LUT's resolution, for every step."""

from types import SimpleNamespace

import numpy as np
import pytest

from volray.addon.core.transfer_function import TransferFunction
from volray.addon.render import draw_items, resource_cache, textures


@pytest.fixture
def uploads(monkeypatch):
    made = []
    monkeypatch.setattr(textures, "upload_volume",
                        lambda array, plan=None: made.append(("volume",)) or SimpleNamespace(gpu_bytes=array.nbytes))
    monkeypatch.setattr(textures, "upload_lut",
                        lambda table, domain: made.append(("lut", len(table))) or SimpleNamespace(domain=domain))
    monkeypatch.setattr(textures, "upload_preintegration",
                        lambda table: made.append(("preintegration", table)) or SimpleNamespace(domain=(table.lo,
                                                                                                     table.hi)))
    return made


def _prepare(cache, tf, step):
    array = np.linspace(0.0, 1.0, 8 * 8 * 8, dtype=np.float32).reshape(8, 8, 8)
    return draw_items.prepare_items(array, np.eye(4), tf, step_world=step, voxel_size=0.125,
                                    features=("preintegrated",), data_key=("v", 1), resources=cache)


def test_a_step_change_rebuilds_nothing_and_a_tf_change_one_table(uploads):
    cache = resource_cache.ResourceCache()
    tf = TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (0.6, 0.02), (0.62, 0.9), (1.0, 0.1)))
    first = [_prepare(cache, tf, step)[0] for step in (0.0625, 0.03125, 0.01)]
    assert all(item.preintegration is first[0].preintegration for item in first)
    tables = [entry[1] for entry in uploads if entry[0] == "preintegration"]
    assert len(tables) == 1
    lut = tf.bake(voxel_size=0.125)
    assert tables[0].size == lut.size >= 4096  # the LUT's own resolution, not a coarser table
    np.testing.assert_array_equal(tables[0].kappa, lut.table[:, 3].astype(np.float64))
    assert (tables[0].lo, tables[0].hi) == lut.domain
    moved = TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (0.5, 0.02), (0.52, 0.9), (1.0, 0.1)))
    _prepare(cache, moved, 0.01)
    assert sum(entry[0] == "preintegration" for entry in uploads) == 2


def test_bake_tables_gives_the_luts_own_table():
    tf = TransferFunction(domain=(-100.0, 1100.0))
    lut, table = draw_items.bake_tables(tf, 0.01, ("preintegrated",))
    assert table.size == lut.size and (table.lo, table.hi) == lut.domain
    assert draw_items.bake_tables(tf, 0.01)[1] is None
