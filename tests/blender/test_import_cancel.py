"""Cancelling an import (Esc in the operator's modal timer) leaves the scene exactly as it was; a finished import
has prepared the data (storage plan, macro grid, pyramid) where the renderer finds it."""

import json

import bpy  # noqa: E402 (the tier conftest fails without it)
import numpy as np
import pytest

from volray.addon.core import streaming

pytestmark = pytest.mark.usefixtures("volray")  # the extension registered: objects have their VolRay settings


def _scene_state():
    return (sorted(o.name for o in bpy.data.objects), sorted(m.name for m in bpy.data.meshes),
            sorted(o.name for o in bpy.context.scene.collection.all_objects))


@pytest.fixture
def volume_file(tmp_path, monkeypatch):
    from volray.addon.io import pyramid_cache

    monkeypatch.setenv(pyramid_cache.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setattr(streaming, "SLAB_BYTES", 4096)  # many slabs: many points to cancel at
    path = tmp_path / "waves_48x40x64_uint8.raw"
    z, y, x = np.mgrid[0:64, 0:40, 0:48]
    (127 + 120 * np.sin(x / 5.0) * np.cos(y / 7.0 + z / 9.0)).astype(np.uint8).tofile(path)
    return path


def _job(paths):
    from volray.addon.blender.import_job import ImportJob

    clock = iter(range(10**6)).__next__  # each clock reading is one second later: one slab per step(0.5)
    return ImportJob(paths, bpy.context.scene.collection, lambda p: {}, clock=lambda: float(clock()))


def test_cancel_during_preparation_leaves_the_scene_unchanged(volume_file):
    before = _scene_state()
    job = _job([str(volume_file)])
    assert not job.step(0.5) and not job.step(0.5)
    assert 0.0 < job.fraction < 1.0 and "Esc cancels" in job.text
    job.cancel()
    assert _scene_state() == before and not job.results


def test_cancel_after_one_of_two_files_removes_the_first(volume_file, tmp_path):
    second = tmp_path / "other_48x40x64_uint8.raw"
    second.write_bytes(volume_file.read_bytes()[::-1])
    before = _scene_state()
    job = _job([str(volume_file), str(second)])
    while len(job.results) < 1:
        job.step(0.5)
    assert job.results[0].object.name in bpy.data.objects
    job.step(0.5)
    job.cancel()
    assert _scene_state() == before


def test_cancel_from_a_progress_callback_makes_nothing(volume_file):
    from volray.addon.blender.importer import import_volume_report

    before = _scene_state()

    def esc(done, total, text):
        if done:
            raise streaming.PreparationCancelled

    with pytest.raises(streaming.PreparationCancelled):
        import_volume_report(str(volume_file), progress=esc)
    assert _scene_state() == before


def test_finished_import_is_prepared_for_the_renderer(volume_file):
    from volray.addon.blender import session
    from volray.addon.render import preparation

    job = _job([str(volume_file)])
    while not job.step(0.5):
        pass
    (result,) = job.results
    assert result.object.name in bpy.data.objects and job.fraction == 1.0
    resources = session.current().resources
    key, _ = resources.data_cache.get(str(volume_file), json.loads(result.object.volray.read_options))
    assert resources.peek("prepared", key).plan.texture_format == "R8"
    level = preparation.preview_level(key, (64, 40, 48), 10_000, resources)
    assert level is not None and level.factor == 4


def test_render_engine_shows_preparation_and_esc_stops_it():
    from types import SimpleNamespace

    from volray.addon.blender.preparation_progress import engine_progress

    shown, stats, breaks = [], [], iter([False, True])
    engine = SimpleNamespace(update_progress=shown.append, update_stats=lambda a, b: stats.append(b),
                             test_break=lambda: next(breaks))
    with pytest.raises(streaming.PreparationCancelled), engine_progress(engine):
        streaming.prepare_volume(np.zeros((64, 8, 8), np.uint8), slab_bytes=512)
    assert shown == [0.0, 0.125] and stats[-1] == "VolRay: preparing 12%"
