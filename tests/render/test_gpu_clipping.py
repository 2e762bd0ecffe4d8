"""Clip planes and crop boxes (issue 16) on the GPU and in the float64 reference.

The rays' intervals are cut at the planes and the box, so a uniform box integrates exactly over the clipped
chord: ``alpha = 1 - exp(-kappa * chord)``, with the chord computed here from the world-space geometry (plane
and box slabs in their own coordinates, not through ``core.clipping``). Tolerances as
``test_gpu_closed_form.py``: 2e-5 inside, 2e-3 within a pixel of a silhouette; the other modes are compared
with the reference renderers under the same cuts, with the tolerances of ``test_gpu_modes.py``.
"""

from dataclasses import replace

import numpy as np
import pytest
from gpu_harness import run_on_gpu
from scenes import box_transform, camera, smooth_random_volume, smooth_tf, world_voxel
from test_gpu_closed_form import CHAT, assert_matches, scaled_rotated

W, H = 40, 32
KAPPA = 1.7
#: An oblique plane through the middle of the box, keeping the side its normal points to.
PLANE_POINT, PLANE_NORMAL = (0.55, 0.5, 0.45), (0.6, -0.5, 0.8)


def _slab(o, d, lo, hi):
    """Interval of rays o + t d (t >= 0) inside the axis box [lo, hi] (float64; no ray here is axis-parallel)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = (lo - o) / d, (hi - o) / d
    return np.maximum(np.nanmax(np.minimum(a, b), axis=-1), 0.0), np.nanmin(np.maximum(a, b), axis=-1)


def _local(matrix, origins, dirs):
    inv = np.linalg.inv(matrix)
    return origins @ inv[:3, :3].T + inv[:3, 3], dirs @ inv[:3, :3].T


def clipped_chord(view, projection, texture_to_world, plane=None, crop_to_world=None, planes=(), crop_outside=False):
    """World length of each pixel ray inside the volume box, the planes' kept half-spaces and the crop box (or, with
    ``crop_outside``, outside it: the chord without its part in the box)."""
    from volray.addon.core.camera import pixel_rays

    origins, dirs = pixel_rays(view, projection, W, H)
    t0, t1 = _slab(*_local(texture_to_world, origins, dirs), 0.0, 1.0)
    for point, normal in ([plane] if plane is not None else []) + list(planes):
        point, normal = np.asarray(point), np.asarray(normal)
        den = dirs @ normal
        t_hit = ((point - origins) @ normal) / den
        t0 = np.where(den > 0, np.maximum(t0, t_hit), t0)
        t1 = np.where(den < 0, np.minimum(t1, t_hit), t1)
    if crop_to_world is not None:
        c0, c1 = _slab(*_local(crop_to_world, origins, dirs), 0.0, 1.0)
        inside = np.clip(np.minimum(t1, c1) - np.maximum(t0, c0), 0.0, None)
        if crop_outside:
            return np.clip(t1 - t0, 0.0, None) - inside
        return inside
    return np.clip(t1 - t0, 0.0, None)


def closed_form(chord, kappa=KAPPA):
    alpha = -np.expm1(-kappa * chord)
    return np.concatenate([alpha[..., None] * CHAT, alpha[..., None]], axis=-1)


def constant_classify(kappa=KAPPA):
    return lambda v: (np.broadcast_to(CHAT, np.shape(v) + (3,)), np.full(np.shape(v), kappa))


def gpu_uniform_box(view, projection, texture_to_world, clipping, step, features=(), shape=(6, 7, 5)):
    from volray.addon.render import draw_items, raycast, textures
    from volray.addon.render.params import MarchSettings

    def job():
        volume = textures.upload_volume(np.full(shape, 3.0, np.float32))
        lut = textures.upload_lut(np.tile([[*CHAT, KAPPA]], (8, 1)).astype(np.float32), (0.0, 10.0))
        item = draw_items.DrawItem(volume, lut, texture_to_world, clipping=clipping,
                                   features=draw_items.with_clipping_feature(features, clipping))
        return raycast.render_frame([item], view, projection, W, H, MarchSettings(step, early_termination=1.0))

    return run_on_gpu(job)


def assert_closed_form(view, projection, texture_to_world, clipping, chord):
    """The uniform box under ``clipping`` gives ``1 - exp(-kappa chord)`` on the GPU (``assert_matches``) and in the
    reference (1e-9); returns the GPU frame."""
    from volray.addon.core.reference import render_reference

    expected = closed_form(chord)
    frame = gpu_uniform_box(view, projection, texture_to_world, clipping, step=0.05)
    assert_matches(frame, expected)
    ref, _info = render_reference(np.full((6, 7, 5), 3.0), texture_to_world, constant_classify(), view, projection,
                                  W, H, clipping=clipping)
    assert np.abs(ref - expected).max() < 1e-9
    return frame


def plane_clipping():
    from volray.addon.core.clipping import Clipping, plane_from_point_normal

    return Clipping((plane_from_point_normal(PLANE_POINT, PLANE_NORMAL),))


def crop_box():
    """A rotated box overlapping one corner of the volume box (unit cube -> world)."""
    c, s = np.cos(0.5), np.sin(0.5)
    m = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]) @ np.diag([0.7, 0.6, 0.8, 1.0])
    m[:3, 3] = (0.45, 0.1, 0.3)
    return m


@pytest.mark.parametrize("cam", ["outside", "inside", "ortho"])
def test_oblique_plane_gives_the_closed_form_of_the_clipped_chord(volray, cam):
    view, projection = camera(cam)
    t2w = scaled_rotated(scale=(1.2, 0.9, 1.1), angle=0.3, offset=(0.0, 0.05, 0.0))
    chord = clipped_chord(view, projection, t2w, plane=(PLANE_POINT, PLANE_NORMAL))
    full = clipped_chord(view, projection, t2w)
    assert (chord > 0.05).sum() > 50 and ((full > 0.05) & (chord < full - 0.05)).sum() > 50, "the plane must cut"
    clipping = plane_clipping()
    assert_closed_form(view, projection, t2w, clipping, chord)


def test_crop_box_gives_the_closed_form(volray):
    from volray.addon.core.clipping import Clipping

    view, projection = camera("outside")
    t2w = np.eye(4)
    crop = crop_box()
    chord = clipped_chord(view, projection, t2w, crop_to_world=crop)
    assert (chord > 0.05).sum() > 50
    clipping = Clipping(box=tuple(map(tuple, crop)))
    assert_closed_form(view, projection, t2w, clipping, chord)


def test_planes_and_crop_box_together(volray):
    from volray.addon.core.clipping import Clipping, plane_from_point_normal

    view, projection = camera("outside")
    second = ((0.5, 0.5, 0.9), (-0.3, 0.2, -1.0))
    chord = clipped_chord(view, projection, np.eye(4), planes=[(PLANE_POINT, PLANE_NORMAL), second],
                          crop_to_world=crop_box())
    assert (chord > 0.05).sum() > 20
    clipping = Clipping((plane_from_point_normal(PLANE_POINT, PLANE_NORMAL), plane_from_point_normal(*second)),
                        box=tuple(map(tuple, crop_box())))
    assert_closed_form(view, projection, np.eye(4), clipping, chord)


def test_clipped_away_pixels_equal_an_empty_volume_and_take_no_samples(volray):
    view, projection = camera("outside")
    from volray.addon.core.clipping import Clipping, plane_from_point_normal

    step, plane = 0.05, ((0.6, 0.5, 0.5), (1.0, 0.3, 0.2))
    clipping = Clipping((plane_from_point_normal(*plane),))
    frame = gpu_uniform_box(view, projection, np.eye(4), clipping, step)
    chord = clipped_chord(view, projection, np.eye(4), plane=plane)
    full = clipped_chord(view, projection, np.eye(4))
    gone = (full > 0.05) & (chord == 0.0)
    assert gone.sum() > 20
    assert np.all(frame.color[gone] == 0.0) and np.all(frame.samples[gone] == 0.0) and np.all(frame.depth[gone] == -1)
    interior = (chord > 2 * step) & ~gone
    expected = np.ceil(chord / step)
    assert np.abs(frame.samples - expected)[interior].max() <= 1  # segments of the clipped chord only
    unclipped = gpu_uniform_box(view, projection, np.eye(4), None, step)
    assert frame.total_samples < unclipped.total_samples


def test_crop_box_outside_the_volume_draws_nothing(volray):
    from volray.addon.core.clipping import Clipping

    far = np.diag([0.5, 0.5, 0.5, 1.0])
    far[:3, 3] = (3.0, 3.0, 3.0)
    frame = gpu_uniform_box(*camera("outside"), np.eye(4), Clipping(box=tuple(map(tuple, far))), step=0.05)
    assert frame.color.max() == 0.0 and frame.total_samples == 0


# -- every mode --------------------------------------------------------------------------------------------------


def gpu_volume(array, t2w, tf, view, proj, clipping, mode="composite", features=(), step_voxels=0.5, isovalue=0.0,
               limit=None):
    from volray.addon.render import draw_items, raycast
    from volray.addon.render.params import MarchSettings

    voxel = world_voxel(t2w, array.shape)
    step = step_voxels * voxel

    def job():
        if limit is None:
            items = [draw_items.make_draw_item(array, t2w, tf, step_world=step, voxel_size=voxel, mode=mode,
                                               features=features, isovalue=isovalue, clipping=clipping)]
        else:
            items = draw_items.make_bricked_items(array, t2w, tf, view, proj, step_world=step, voxel_size=voxel,
                                                  features=features, max_texture_size=limit, clipping=clipping)
        return raycast.render_frame(items, view, proj, W, H, MarchSettings(step, early_termination=1.0))

    return run_on_gpu(job), step


@pytest.fixture(scope="module")
def scene(volray):
    array = smooth_random_volume()
    t2w = box_transform()
    centre = t2w @ np.array([0.5, 0.5, 0.5, 1.0])
    from volray.addon.core.clipping import Clipping, plane_from_point_normal

    clipping = Clipping((plane_from_point_normal(centre[:3], (0.4, -0.7, 0.6)),))
    return array, t2w, world_voxel(t2w, array.shape), clipping


def composite_and_replay(scene, features):
    """The GPU frame of a composite variant under the scene's cuts, and the float64 replay of its segments with
    the cuts and without."""
    from volray.addon.core.reference import render_stepped
    from volray.addon.render.draw_items import preintegration_table

    array, t2w, voxel, clipping = scene
    tf = smooth_tf()
    view, proj = camera("outside")
    limit = 12 if "bricked" in features else None
    gpu_features = tuple(f for f in features if f != "bricked")
    frame, step = gpu_volume(array, t2w, tf, view, proj, clipping, features=gpu_features, limit=limit)
    lut = tf.bake(voxel_size=voxel)
    table = preintegration_table(lut) if "preintegrated" in features else None
    ref, _ = render_stepped(array, t2w, lut.lookup, view, proj, W, H, dt=step, table=table, clipping=clipping)
    unclipped, _ = render_stepped(array, t2w, lut.lookup, view, proj, W, H, dt=step, table=table)
    return frame, ref, unclipped


#: The other modes and their evaluations, as every cut is tested in them.
MODE_CASES = [("mip", "exact"), ("minip", "exact"), ("average", "exact"), ("iso", "exact"), ("mip", "sampled"),
              ("average", "sampled"), ("iso", "sampled")]


def mode_and_reference(scene, mode, evaluation):
    """The GPU frame of another mode under the scene's cuts (step 1/4 voxel, isovalue 0.6), and the reference
    with the cuts and without (images and infos)."""
    from volray.addon.core.reference import render_reference

    array, t2w, voxel, clipping = scene
    tf = smooth_tf()
    view, proj = camera("outside")
    features = ("sampled",) if evaluation == "sampled" else ()
    frame, _ = gpu_volume(array, t2w, tf, view, proj, clipping, mode=mode, features=features, step_voxels=0.25,
                          isovalue=0.6)
    lookup = tf.bake(voxel_size=voxel).lookup
    ref, info = render_reference(array, t2w, lookup, view, proj, W, H, mode=mode, isovalue=0.6, clipping=clipping)
    uncut, uncut_info = render_reference(array, t2w, lookup, view, proj, W, H, mode=mode, isovalue=0.6)
    return frame, (ref, info), (uncut, uncut_info)


def assert_mode_matches(frame, ref, mode, evaluation):
    """The tolerances of test_gpu_modes.py: iso by its hits (a surface on a pixel's edge may be missed), the
    others on every hit pixel."""
    hit = ref[..., 3] > 0
    if mode == "iso":
        both = hit & (frame.color[..., 3] > 0)
        assert both.sum() > 50 and (hit != (frame.color[..., 3] > 0)).mean() < 0.03
        assert np.median(np.abs(frame.color - ref)[both]) < 5e-3
        return
    assert hit.sum() > 100
    np.testing.assert_array_equal(frame.color[..., 3] > 0, hit)
    assert np.abs(frame.color - ref)[hit].max() < (0.02 if evaluation == "exact" else 0.05)
    assert np.abs(frame.color - ref)[hit].mean() < (2e-3 if evaluation == "exact" else 5e-3)


@pytest.mark.parametrize("features", [(), ("preintegrated",), ("skipping", "shading"), ("bricked",)])
def test_composite_variants_honour_the_plane(scene, features):
    frame, ref, unclipped = composite_and_replay(scene, features)
    assert np.abs(ref - unclipped).max() > 0.1, "the plane must change the image"
    tolerance = 2e-2 if "shading" in features else 2e-3  # the reference has no shading: compare alpha only then
    channels = slice(3, 4) if "shading" in features else slice(0, 4)
    assert np.abs(frame.color - ref)[..., channels].max() < tolerance


@pytest.mark.parametrize("mode, evaluation", MODE_CASES)
def test_other_modes_honour_the_plane(scene, mode, evaluation):
    frame, (ref, _), (uncut, _) = mode_and_reference(scene, mode, evaluation)
    assert np.abs(ref - uncut).max() > 0.05, "the plane must change the image"
    assert_mode_matches(frame, ref, mode, evaluation)


# -- a crop box that keeps its outside: two pieces per ray ------------------------------------------------------------


def inner_box():
    """A rotated box inside the volume box (unit cube -> world): most rays through it keep a piece on each side."""
    c, s = np.cos(0.4), np.sin(0.4)
    m = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]) @ np.diag([0.55, 0.5, 0.5, 1.0])
    m[:3, 3] = (0.3, 0.15, 0.25)
    return m


def outside_clipping_in(t2w, planes=()):
    """The inner box of the volume ``t2w`` maps, kept outside, with ``planes``."""
    from volray.addon.core.clipping import Clipping

    return Clipping(tuple(planes), box=tuple(map(tuple, np.asarray(t2w) @ inner_box())), box_outside=True)


@pytest.mark.parametrize("cam", ["outside", "inside"])
def test_crop_box_kept_outside_gives_the_closed_form_of_the_chord_without_the_box(volray, cam):

    view, projection = camera(cam)
    t2w = scaled_rotated(scale=(1.2, 0.9, 1.1), angle=0.3, offset=(0.0, 0.05, 0.0))
    chord = clipped_chord(view, projection, t2w, crop_to_world=t2w @ inner_box(), crop_outside=True)
    full = clipped_chord(view, projection, t2w)
    assert ((full > 0.05) & (chord < full - 0.05) & (chord > 0.05)).sum() > 30, "the box must take a middle out"
    clipping = outside_clipping_in(t2w)
    assert_closed_form(view, projection, t2w, clipping, chord)


def test_crop_box_kept_outside_with_a_plane(volray):
    from volray.addon.core.clipping import plane_from_point_normal
    from volray.addon.core.reference import render_stepped

    view, projection = camera("outside")
    plane = ((0.5, 0.5, 0.7), (0.2, -0.3, -1.0))
    chord = clipped_chord(view, projection, np.eye(4), planes=[plane], crop_to_world=inner_box(), crop_outside=True)
    clipping = outside_clipping_in(np.eye(4), [plane_from_point_normal(*plane)])
    frame = assert_closed_form(view, projection, np.eye(4), clipping, chord)
    stepped, info = render_stepped(np.full((6, 7, 5), 3.0), np.eye(4), constant_classify(), view, projection, W, H,
                                   dt=0.05, clipping=clipping)
    assert np.abs(stepped - closed_form(chord)).max() < 1e-12
    # The segments of both pieces, each on its own grid, and none in the box: as many as the GPU takes.
    assert abs(frame.total_samples - info.samples) <= 0.002 * info.samples


def test_rays_wholly_in_a_box_kept_outside_are_empty_and_take_no_samples(volray):
    from volray.addon.core.clipping import Clipping

    view, projection = camera("outside")
    big = np.diag([1.6, 3.0, 3.0, 1.0])
    big[:3, 3] = (-1.0, -1.0, -1.0)  # all of the volume with x < 0.6: rays through that part only keep nothing
    clipping = Clipping(box=tuple(map(tuple, big)), box_outside=True)
    frame = gpu_uniform_box(view, projection, np.eye(4), clipping, step=0.05)
    chord = clipped_chord(view, projection, np.eye(4), crop_to_world=big, crop_outside=True)
    full = clipped_chord(view, projection, np.eye(4))
    gone = (full > 0.05) & (chord < 1e-9)
    assert gone.sum() > 20
    assert np.all(frame.color[gone] == 0.0) and np.all(frame.samples[gone] == 0.0) and np.all(frame.depth[gone] == -1)
    unclipped = gpu_uniform_box(view, projection, np.eye(4), None, step=0.05)
    assert frame.total_samples < unclipped.total_samples


@pytest.fixture(scope="module")
def outside_scene(volray):
    array = smooth_random_volume()
    t2w = box_transform()
    # The inner box mapped into this volume's world box: the middle of the volume is taken out.
    return array, t2w, world_voxel(t2w, array.shape), outside_clipping_in(t2w)


@pytest.mark.parametrize("features", [(), ("preintegrated",), ("skipping",), ("bricked",)])
def test_composite_variants_honour_a_box_kept_outside(outside_scene, features):
    frame, ref, unclipped = composite_and_replay(outside_scene, features)
    assert np.abs(ref - unclipped).max() > 0.1, "the box must change the image"
    assert np.abs(frame.color - ref).max() < 2e-3


@pytest.mark.parametrize("mode, evaluation", MODE_CASES)
def test_other_modes_honour_a_box_kept_outside(outside_scene, mode, evaluation):
    frame, (ref, info), (uncut, uncut_info) = mode_and_reference(outside_scene, mode, evaluation)
    if mode != "minip":  # this volume's minima along each ray lie outside the box: MinIP keeps its image
        assert np.abs(ref - uncut).max() > 0.05, "the box must change the image"
    assert_mode_matches(frame, ref, mode, evaluation)
    if mode == "iso":  # surfaces hidden by the box's content are found behind it
        hit = ref[..., 3] > 0
        assert np.nanmax(info.scalar[hit] - uncut_info.scalar[hit]) > 0.05


@pytest.mark.parametrize("mode", ["mip", "minip", "iso", "composite"])
def test_a_box_kept_outside_whose_faces_lie_on_the_volumes_leaves_no_slivers(volray, mode):
    """A crop box sharing the volume's faces (``--crop=-0.5,-0.5,-0.5,7,15.5,15.5 --crop-outside`` on 16^3 voxels)
    takes all of the rays through that part. Its entry and exit are the volume's own to within rounding; the piece
    of a few ulps that rounding left in front (or behind) must not draw an extremum of its own (MIP and MinIP show
    any piece at alpha 1), on the GPU or in the reference."""
    from volray.addon.core.camera import look_at, perspective_matrix
    from volray.addon.core.clipping import Clipping, box_from_index
    from volray.addon.core.reference import render_reference

    n = 16
    array = np.broadcast_to(np.arange(n, dtype=np.float32), (n, n, n)).copy()  # the value is x
    t2w = box_transform(size=(1.0, 1.0, 1.0), offset=(0.0, 0.0, 0.0))
    index_to_world = t2w @ np.array([[1 / n, 0, 0, 0.5 / n], [0, 1 / n, 0, 0.5 / n], [0, 0, 1 / n, 0.5 / n],
                                     [0, 0, 0, 1]])
    box = box_from_index((-0.5, -0.5, -0.5), (7.0, n - 0.5, n - 0.5), index_to_world)
    clipping = Clipping(box=box, box_outside=True)
    tf = replace(smooth_tf(), domain=(0.0, n - 1.0))
    view, proj = look_at((0.5, -2.0, 0.5), (0.5, 0.5, 0.5)), perspective_matrix(0.9, W / H, 0.1, 20.0)
    frame, _ = gpu_volume(array, t2w, tf, view, proj, clipping, mode=mode, step_voxels=0.5, isovalue=3.0)
    ref, _ = render_reference(array, t2w, tf.bake(voxel_size=1.0 / n).lookup, view, proj, W, H, mode=mode,
                              isovalue=3.0, clipping=clipping)
    chord = clipped_chord(view, proj, t2w, crop_to_world=np.array(box), crop_outside=True)
    gone = (clipped_chord(view, proj, t2w) > 1e-3) & (chord < 1e-9)
    assert gone.sum() > 100
    assert np.all(frame.color[gone] == 0.0), int((frame.color[gone][:, 3] > 0).sum())
    assert np.all(ref[gone] == 0.0), int((ref[gone][:, 3] > 0).sum())
