"""GPU images of every mode against the float64 renderers (addon/core/reference.py).

Two comparisons, kept apart on purpose:
* against ``render_stepped`` (the GPU's own segments in float64): what is left is float32 and
  texture-filtering error, so tolerances are tight;
* against ``render_reference`` (converged continuous integral): the discretisation error,
  which must shrink as the step is halved.
"""

import numpy as np
import pytest
from gpu_harness import run_on_gpu
from scenes import box_transform, camera, sharp_tf, smooth_random_volume, smooth_tf, world_voxel

W, H = 40, 32


def gpu_render(array, t2w, tf, view, proj, *, step_voxels=0.5, mode="composite", features=(), width=W, height=H,
               **march):
    from volray.addon.render import draw_items, raycast
    from volray.addon.render.params import MarchSettings

    voxel = world_voxel(t2w, array.shape)
    step = step_voxels * voxel
    isovalue = march.pop("isovalue", 0.0)

    def job():
        item = draw_items.make_draw_item(array, t2w, tf, step_world=step, voxel_size=voxel, mode=mode,
                                           features=features, isovalue=isovalue)
        settings = MarchSettings(step, early_termination=march.pop("early_termination", 1.0), **march)
        return raycast.render_frame([item], view, proj, width, height, settings)

    return run_on_gpu(job), step


def lut_classify(tf, voxel):
    return tf.bake(voxel_size=voxel).lookup


@pytest.fixture(scope="module")
def scene(volray):
    array = smooth_random_volume()
    t2w = box_transform()
    return array, t2w, world_voxel(t2w, array.shape)


@pytest.mark.parametrize("cam", ["outside", "inside", "grazing", "ortho"])
def test_composite_matches_stepped_float64(scene, cam):
    from volray.addon.core.metrics import image_error
    from volray.addon.core.reference import render_stepped

    array, t2w, voxel = scene
    tf = smooth_tf()
    view, proj = camera(cam)
    frame, step = gpu_render(array, t2w, tf, view, proj)
    ref, _info = render_stepped(array, t2w, lut_classify(tf, voxel), view, proj, W, H, dt=step)
    err = image_error(frame.color, ref)
    assert err["nonfinite"] == 0
    assert ref[..., 3].max() > 0.2, "the scene must show the volume"
    assert err["max_abs"] < 2e-3, err  # float32 + hardware trilinear weights
    assert err["rmse"] < 2e-4, err


def test_composite_step_halving_converges_to_reference(scene):
    from volray.addon.core.reference import render_reference

    array, t2w, voxel = scene
    tf = smooth_tf()
    view, proj = camera("outside")
    ref, info = render_reference(array, t2w, tf.classify, view, proj, W, H, tolerance=1e-6)
    errors = []
    for step_voxels in (1.0, 0.5, 0.25):
        frame, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=step_voxels)
        errors.append(np.abs(frame.color - ref).max())
    assert errors[2] < errors[1] < errors[0], errors
    assert errors[2] < 0.5 * errors[0], errors


def test_rotated_scaled_object_matches_stepped(scene):
    from volray.addon.core.reference import render_stepped

    array, _t2w, _ = scene
    t2w = box_transform(size=(1.6, 0.7, 1.1), angle=0.7, offset=(0.3, -0.2, 0.05))
    voxel = world_voxel(t2w, array.shape)
    tf = smooth_tf()
    view, proj = camera("outside")
    frame, step = gpu_render(array, t2w, tf, view, proj)
    ref, _ = render_stepped(array, t2w, lut_classify(tf, voxel), view, proj, W, H, dt=step)
    assert np.abs(frame.color - ref).max() < 2e-3


def test_preintegrated_matches_stepped_table(scene):
    from volray.addon.core.reference import render_stepped
    from volray.addon.render.draw_items import bake_tables

    array, t2w, voxel = scene
    tf = sharp_tf()
    view, proj = camera("outside")
    frame, step = gpu_render(array, t2w, tf, view, proj, step_voxels=1.0, features=("preintegrated",))
    _lut, table = bake_tables(tf, voxel, ("preintegrated",))
    ref, _ = render_stepped(array, t2w, None, view, proj, W, H, dt=step, table=table)
    assert np.isfinite(frame.color).all()
    assert ref[..., 3].max() > 0.1
    assert np.abs(frame.color - ref).max() < 2e-3  # float32 + hardware trilinear weights (2.3e-5 on llvmpipe)


def test_preintegration_beats_plain_sampling_on_sharp_tf(scene):
    from volray.addon.core.reference import render_reference

    array, t2w, voxel = scene
    tf = sharp_tf()
    view, proj = camera("outside")
    ref, _ = render_reference(array, t2w, tf.bake(voxel_size=voxel).lookup, view, proj, W, H, tolerance=1e-6)
    plain, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=1.0)
    pre, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=1.0, features=("preintegrated",))
    err_plain = np.abs(plain.color - ref).max()
    err_pre = np.abs(pre.color - ref).max()
    assert err_pre < 0.5 * err_plain, (err_pre, err_plain)


@pytest.mark.parametrize("tf_name", ["sharp", "smooth"])
def test_preintegration_is_never_worse_than_plain_sampling(scene, tf_name):
    """At every step, on a sharp TF (where it is far better) and a smooth one (where midpoint sampling is
    second order too): the pre-integrated segment is never the worse of the two."""
    from volray.addon.core.reference import render_reference

    array, t2w, voxel = scene
    tf = sharp_tf() if tf_name == "sharp" else smooth_tf()
    view, proj = camera("outside")
    ref, _ = render_reference(array, t2w, tf.bake(voxel_size=voxel).lookup, view, proj, W, H, tolerance=1e-7)
    for step_voxels in (2.0, 1.0, 0.5, 0.25, 0.125):
        plain, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=step_voxels)
        pre, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=step_voxels, features=("preintegrated",))
        err_plain, err_pre = np.abs(plain.color - ref).max(), np.abs(pre.color - ref).max()
        assert err_pre <= err_plain, (step_voxels, err_pre, err_plain)
        assert pre.total_samples <= plain.total_samples * 1.01  # one segment per plain sample


def test_preintegration_has_no_error_floor(scene):
    """The table has the LUT's own resolution (no coarser TF), so on a smooth scene the error keeps falling at
    second order down to steps where a 256-entry table sat on its floor (about 4e-4 here)."""
    from volray.addon.core.reference import render_reference

    array, t2w, voxel = scene
    tf = smooth_tf()
    view, proj = camera("outside")
    ref, _ = render_reference(array, t2w, tf.bake(voxel_size=voxel).lookup, view, proj, W, H, tolerance=1e-8)
    errors = []
    for step_voxels in (0.5, 0.25, 0.125, 0.0625):
        pre, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=step_voxels, features=("preintegrated",))
        errors.append(np.abs(pre.color - ref).max())
    assert all(a > 2.5 * b for a, b in zip(errors[:-1], errors[1:])), errors
    assert errors[-1] < 1e-5, errors


def test_preintegration_of_a_step_window_matches_its_float64_replay(scene):
    """A zero-width window (a step TF, the LUT over a sliver of values) and a field on both sides of it: the
    ramps' shares outside the LUT's range carry the whole segment, finite and as in float64."""
    from volray.addon.core.reference import render_stepped
    from volray.addon.core.transfer_function import TransferFunction
    from volray.addon.render.draw_items import bake_tables

    array, t2w, voxel = scene
    tf = TransferFunction(domain=(0.5, 0.5), opacity_points=((0.0, 0.0), (1.0, 0.6)), colormap="viridis",
                          ref_length=0.25, ref_unit="world")
    view, proj = camera("outside")
    frame, step = gpu_render(array, t2w, tf, view, proj, step_voxels=1.0, features=("preintegrated",))
    _lut, table = bake_tables(tf, voxel, ("preintegrated",))
    ref, _ = render_stepped(array, t2w, None, view, proj, W, H, dt=step, table=table)
    assert np.isfinite(frame.color).all() and ref[..., 3].max() > 0.5
    assert np.abs(frame.color - ref).max() < 2e-3


def test_preintegration_is_exact_for_a_constant_tf(scene):
    """A TF constant over the LUT's range (and, clamped, beyond it) is a uniform medium whatever the field
    does: every segment is the closed form, at any step, on the GPU as in float64."""
    from volray.addon.core.reference import render_reference
    from volray.addon.core.transfer_function import Lut

    class ConstantTF:
        def bake(self, size=None, voxel_size=1.0):
            return Lut(table=np.tile(np.array([0.9, 0.4, 0.2, 3.0], np.float32), (4096, 1)), domain=(0.2, 0.8))

    array, t2w, voxel = scene  # values 0 .. 1: part of every ray lies outside the LUT's range
    view, proj = camera("outside")
    tf = ConstantTF()
    ref, _ = render_reference(array, t2w, tf.bake().lookup, view, proj, W, H, tolerance=1e-10)
    assert ref[..., 3].max() > 0.9
    for step_voxels in (2.0, 0.5):
        plain, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=step_voxels)
        pre, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=step_voxels, features=("preintegrated",))
        err_pre, err_plain = np.abs(pre.color - ref).max(), np.abs(plain.color - ref).max()
        assert err_pre < 1e-5 and err_pre < 2.0 * err_plain + 1e-6, (step_voxels, err_pre, err_plain)  # float32


def test_skipping_changes_no_pixel_and_saves_samples(volray):
    """A sparse volume: blobs in a mostly empty box."""
    array = smooth_random_volume(shape=(32, 32, 32), seed=5, scale=3.0)
    array = np.where(array > 0.72, array, 0.0).astype(np.float32)  # about 90 % empty
    t2w = box_transform(size=(1.0, 1.0, 1.0), offset=(0.0, 0.0, 0.0))
    from volray.addon.core.transfer_function import TransferFunction

    tf = TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (0.7, 0.0), (1.0, 0.6)), colormap="inferno",
                          ref_length=0.1, ref_unit="world")
    view, proj = camera("outside")
    plain, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=0.5)
    skipped, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=0.5, features=("skipping",))
    assert np.abs(plain.color - skipped.color).max() < 1e-5
    assert plain.color[..., 3].max() > 0.1
    assert skipped.total_samples < 0.6 * plain.total_samples, (skipped.total_samples, plain.total_samples)


def test_skipping_with_preintegration_changes_no_pixel(volray):
    array = smooth_random_volume(shape=(32, 32, 32), seed=5, scale=3.0)
    array = np.where(array > 0.72, array, 0.0).astype(np.float32)
    t2w = box_transform(size=(1.0, 1.0, 1.0), offset=(0.0, 0.0, 0.0))
    tf = sharp_tf(centre=0.85, width=0.05, ref_length=0.1)
    view, proj = camera("outside")
    a, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=1.0, features=("preintegrated",))
    b, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=1.0, features=("preintegrated", "skipping"))
    assert np.abs(a.color - b.color).max() < 1e-5
    assert b.total_samples < a.total_samples


@pytest.mark.parametrize("mode", ["mip", "minip", "average"])
def test_projection_modes_match_reference(scene, mode):
    from volray.addon.core.reference import render_reference

    array, t2w, voxel = scene
    tf = smooth_tf()
    view, proj = camera("outside")
    frame, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=0.25, mode=mode)
    ref, info = render_reference(array, t2w, lut_classify(tf, voxel), view, proj, W, H, mode=mode)
    hit = ref[..., 3] > 0
    assert hit.sum() > 100
    np.testing.assert_array_equal(frame.color[..., 3] > 0, hit)
    # Colour error from sampling the extreme/mean at quarter-voxel steps, through the colour map.
    assert np.abs(frame.color - ref)[hit].max() < 0.02
    assert np.abs(frame.color - ref)[hit].mean() < 2e-3


def test_orthographic_mip_equals_numpy_max(volray):
    """Rays through voxel centres along z: MIP is the max over the column (vispy's oracle)."""
    from volray.addon.core.camera import look_at, orthographic_matrix
    from volray.addon.core.transfer_function import TransferFunction

    array = smooth_random_volume(shape=(12, 8, 10))
    t2w = np.diag([1.0, 0.8, 1.2, 1.0])  # 10 x 8 voxels of 0.1, 12 of 0.1
    tf = TransferFunction(domain=(0.0, 1.0), color_points=((0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 1.0, 1.0)))
    view = look_at((0.5, 0.4, 5.0), (0.5, 0.4, 0.0), up=(0.0, 1.0, 0.0))
    proj = orthographic_matrix(0.8, 1.25, 0.1, 20.0)  # 1.0 x 0.8 view: pixel centres on voxel centres
    # The box face is half a voxel above the top centre: half-voxel steps land on every centre.
    frame, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=0.5, mode="mip", width=10, height=8)
    expected = array.max(axis=0)  # [y, x]; row 0 = bottom = y index 0
    np.testing.assert_allclose(frame.color[..., 0], expected, atol=2e-3)


def test_iso_matches_reference(scene):
    from volray.addon.core.reference import render_reference

    array, t2w, voxel = scene
    tf = smooth_tf()
    view, proj = camera("outside")
    frame, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=0.5, mode="iso", isovalue=0.6)
    ref, info = render_reference(array, t2w, lut_classify(tf, voxel), view, proj, W, H, mode="iso", isovalue=0.6)
    both = (ref[..., 3] > 0) & (frame.color[..., 3] > 0)
    assert both.sum() > 50
    mismatch = (ref[..., 3] > 0) != (frame.color[..., 3] > 0)
    assert mismatch.mean() < 0.03  # silhouette pixels where a half-voxel step misses a thin cap
    assert np.median(np.abs(frame.color - ref)[both]) < 5e-3
    depth_ref = info.scalar.reshape(H, W)
    assert np.median(np.abs(frame.depth - depth_ref)[both]) < 1e-3


@pytest.mark.parametrize("mode, features", [("composite", ()), ("composite", ("shading",)),
                                            ("composite", ("preintegrated", "skipping", "shading")),
                                            ("mip", ()), ("minip", ()), ("average", ()), ("iso", ())])
def test_no_nan_or_inf_in_any_pass(volray, mode, features):
    """Constant volume (zero gradient everywhere), inside and grazing cameras."""
    array = np.full((6, 5, 4), 0.8, np.float32)
    t2w = box_transform()
    for cam in ("inside", "grazing"):
        view, proj = camera(cam)
        frame, _ = gpu_render(array, t2w, smooth_tf(), view, proj, mode=mode, features=features, isovalue=0.5)
        for name in ("color", "depth", "samples"):
            assert np.isfinite(getattr(frame, name)).all(), (cam, name)


def test_shading_changes_image_and_flat_regions_stay_unshaded(scene):
    array, t2w, voxel = scene
    tf = smooth_tf()
    view, proj = camera("outside")
    plain, _ = gpu_render(array, t2w, tf, view, proj)
    shaded, _ = gpu_render(array, t2w, tf, view, proj, features=("shading",))
    assert np.abs(plain.color - shaded.color).max() > 0.01
    np.testing.assert_allclose(shaded.color[..., 3], plain.color[..., 3], atol=1e-6)  # shading never changes alpha


def test_jitter_is_deterministic_and_unbiased(scene):
    array, t2w, voxel = scene
    tf = smooth_tf()
    view, proj = camera("outside")
    fine, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=0.125)
    a, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=1.0, jitter=True, jitter_seed=1)
    b, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=1.0, jitter=True, jitter_seed=1)
    c, _ = gpu_render(array, t2w, tf, view, proj, step_voxels=1.0, jitter=True, jitter_seed=2)
    np.testing.assert_array_equal(a.color, b.color)
    assert np.abs(a.color - c.color).max() > 0
    hit = fine.color[..., 3] > 0.05
    bias = (a.color - fine.color)[hit].mean()
    assert abs(bias) < 5e-3, bias


def test_gradient_opacity_scales_extinction_by_gradient_magnitude(scene):
    """factor 1 everywhere = no modulation; factor 0 = nothing; a ramp lies in between, per pixel."""
    from dataclasses import replace

    array, t2w, voxel = scene
    tf = smooth_tf()
    view, proj = camera("outside")
    plain, _ = gpu_render(array, t2w, tf, view, proj)
    ones, _ = gpu_render(array, t2w, replace(tf, gradient_opacity_points=((0.0, 1.0), (1.0, 1.0))), view, proj,
                         features=("gradient_opacity",))
    zeros, _ = gpu_render(array, t2w, replace(tf, gradient_opacity_points=((0.0, 0.0), (1.0, 0.0))), view, proj,
                          features=("gradient_opacity",))
    ramp, _ = gpu_render(array, t2w, replace(tf, gradient_opacity_points=((0.0, 0.0), (8.0, 1.0))), view, proj,
                         features=("gradient_opacity",))
    np.testing.assert_allclose(ones.color, plain.color, atol=1e-6)
    assert zeros.color.max() == 0.0
    a, r = plain.color[..., 3], ramp.color[..., 3]
    assert np.all(r <= a + 1e-6) and (a - r).max() > 0.05 and r.max() > 0.05


def bricked_render(array, t2w, tf, view, proj, *, limit, step_voxels=0.5, features=(), lazy=False, **march):
    from volray.addon.render import draw_items, raycast
    from volray.addon.render.params import MarchSettings

    voxel = world_voxel(t2w, array.shape)
    step = step_voxels * voxel

    def job():
        items = draw_items.make_bricked_items(array, t2w, tf, view, proj, step_world=step, voxel_size=voxel,
                                                features=features, max_texture_size=limit, lazy=lazy)
        frame = raycast.render_frame(items, view, proj, W, H, MarchSettings(step, early_termination=1.0, **march))
        return frame, len(items)

    return run_on_gpu(job)


@pytest.mark.parametrize("cam", ["outside", "inside", "ortho"])
@pytest.mark.parametrize("features", [(), ("preintegrated", "shading")])
def test_bricked_volume_equals_single_texture(scene, cam, features):
    """A texture limit below the volume's size (lowered on purpose) splits it into bricks; the
    image equals the one-texture image up to float rounding and matches the float64 replay."""
    array, t2w, voxel = scene
    tf = smooth_tf()
    view, proj = camera(cam)
    whole, _ = gpu_render(array, t2w, tf, view, proj, features=features)
    (bricked, count) = bricked_render(array, t2w, tf, view, proj, limit=14, features=features)
    assert count >= 8
    assert np.abs(bricked.color - whole.color).max() < 2e-5
    np.testing.assert_array_equal(bricked.samples, whole.samples)  # every segment integrated exactly once


def test_bricks_over_budget_are_drawn_one_at_a_time(scene):
    from volray.addon.core.reference import render_stepped

    array, t2w, voxel = scene
    tf = smooth_tf()
    view, proj = camera("outside")
    (frame, count) = bricked_render(array, t2w, tf, view, proj, limit=12, lazy=True, jitter=True, jitter_seed=3)
    assert count >= 8
    whole, step = gpu_render(array, t2w, tf, view, proj, jitter=True, jitter_seed=3)
    assert np.abs(frame.color - whole.color).max() < 2e-5
    ref, _ = render_stepped(array, t2w, lut_classify(tf, voxel), view, proj, W, H, dt=step)
    assert np.abs(frame.color - ref).max() < 0.05  # jittered vs unjittered float64: same integral, other grid


@pytest.mark.parametrize("cam", ["outside", "inside", "ortho"])
def test_proxy_start_changes_no_pixel(volray, cam):
    """Object-order skipping (rasterised faces around visible cells start the rays) = shader skipping."""
    array = smooth_random_volume(shape=(32, 32, 32), seed=5, scale=3.0)
    array = np.where(array > 0.72, array, 0.0).astype(np.float32)
    t2w = box_transform(size=(1.0, 1.0, 1.0), offset=(0.0, 0.0, 0.0))
    tf = sharp_tf(centre=0.85, width=0.05, ref_length=0.1)
    view, proj = camera(cam)
    for extra in ((), ("preintegrated",)):
        a, _ = gpu_render(array, t2w, tf, view, proj, features=("skipping",) + extra, jitter=True, jitter_seed=2)
        b, _ = gpu_render(array, t2w, tf, view, proj, features=("skipping", "proxy_start") + extra, jitter=True,
                          jitter_seed=2)
        assert np.abs(a.color - b.color).max() < 1e-5, extra
        assert b.total_samples <= a.total_samples
