"""Multi-channel volumes and label maps (issue 16) on the GPU and in the float64 reference.

* Two uniform channels with extinctions ``k1``, ``k2`` are one medium of extinction ``k1 + k2`` and colour
  ``(k1 C1 + k2 C2) / (k1 + k2)``: per pixel ``alpha = 1 - exp(-(k1 + k2) chord)`` (tolerances of
  ``test_gpu_closed_form.py``: 2e-5 inside, 2e-3 within a pixel of the silhouette), on the GPU and in
  ``core.mixture_reference``.
* Smooth channels with real TFs: the GPU against the mixture reference (step 1/4 voxel: 2e-3).
* A two-label volume (red 1, blue 3; green 2 listed in the table but absent) shows no green anywhere, nearest and
  smooth boundary, GPU and reference; interpolating the label values through a table would show green.
* MIP of two channels: each channel's maximum, colours added (napari's additive blending).
"""

import numpy as np
import pytest
from gpu_harness import run_on_gpu
from scenes import box_transform, camera, smooth_random_volume, world_voxel
from test_gpu_closed_form import assert_matches, closed_form_box

W, H = 40, 32
K1, K2 = 1.1, 2.3
C1, C2 = np.array([1.0, 0.2, 0.1]), np.array([0.1, 0.3, 1.0])


def _constant_tf(colour, kappa):
    """A TF whose baked table is ``(colour, kappa)`` everywhere (a stand-in with bake())."""
    from volray.addon.core.transfer_function import Lut

    class Constant:
        def bake(self, voxel_size=1.0):
            return Lut(np.tile([[*colour, kappa]], (8, 1)).astype(np.float32), (0.0, 10.0))

    return Constant()


def _constant_classify(colour, kappa):
    return lambda v: (np.broadcast_to(colour, np.shape(v) + (3,)), np.full(np.shape(v), kappa))


def gpu_mixture(channels, view, projection, step, labels=None, mode="composite", texture_to_world=None,
                clipping=None):
    from volray.addon.render import mixture, raycast
    from volray.addon.render.params import MarchSettings

    t2w = box_transform() if texture_to_world is None else texture_to_world

    def job():
        items = mixture.prepare_mixture_items(channels, t2w, step_world=step, voxel_size=step, mode=mode,
                                              labels=labels, clipping=clipping)
        return raycast.render_frame(items, view, projection, W, H, MarchSettings(step, early_termination=1.0))

    return run_on_gpu(job)


def mixture_closed_form(view, projection, t2w):
    kappa = K1 + K2
    single = closed_form_box(view, projection, W, H, t2w, kappa)  # alpha * CHAT with the test's CHAT
    alpha = single[..., 3:]
    return np.concatenate([alpha * (K1 * C1 + K2 * C2) / kappa, alpha], axis=-1)


@pytest.mark.parametrize("kind", ["outside", "inside"])
def test_two_uniform_channels_give_the_closed_form_of_their_sum(volray, kind):
    from volray.addon.core.mixture_reference import render_mixture_reference

    view, projection = camera(kind)
    t2w = box_transform()
    shape = (6, 7, 5)
    a1 = np.full(shape, 7, np.uint8)  # R8 beside R32F: each channel by its own storage plan
    a2 = np.full(shape, 0.3, np.float32)
    frame = gpu_mixture([(a1, _constant_tf(C1, K1)), (a2, _constant_tf(C2, K2))], view, projection, 0.05)
    expected = mixture_closed_form(view, projection, t2w)
    assert_matches(frame, expected)
    ref, info = render_mixture_reference([(a1, _constant_classify(C1, K1)), (a2, _constant_classify(C2, K2))], t2w,
                                         view, projection, W, H)
    assert info["converged"]
    assert np.abs(ref - expected).max() < 1e-12


def test_smooth_channels_match_the_mixture_reference(volray):
    from volray.addon.core.mixture_reference import render_mixture_reference
    from volray.addon.core.transfer_function import TransferFunction

    view, projection = camera("outside")
    t2w = box_transform()
    a = smooth_random_volume((10, 12, 14), seed=3)
    b = smooth_random_volume((10, 12, 14), seed=8) * 50.0 + 100.0  # another window in other units
    tf_a = TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (0.5, 0.1), (1.0, 0.8)),
                            colormap="viridis", ref_length=0.3, ref_unit="world")
    tf_b = TransferFunction(domain=(110.0, 150.0), opacity_points=((0.0, 0.0), (1.0, 0.6)), colormap="magma",
                            ref_length=0.3, ref_unit="world")
    step = 0.25 * world_voxel(t2w, a.shape)
    frame = gpu_mixture([(a, tf_a), (b, tf_b)], view, projection, step)
    luts = [tf.bake(voxel_size=step) for tf in (tf_a, tf_b)]
    ref, info = render_mixture_reference([(a, luts[0].lookup), (b, luts[1].lookup)], t2w, view, projection, W, H,
                                         tolerance=1e-5)
    err = np.abs(frame.color - ref).max()
    assert ref[..., 3].max() > 0.3, "the scene must show the channels"
    assert err < 2e-3, err


@pytest.mark.parametrize("mode", ["composite", "mip"])
def test_channels_honour_a_crop_box_kept_outside(volray, mode):
    """Both pieces of each ray mix the channels per sample (composite) or keep each channel's extremum (MIP)."""
    from test_gpu_clipping import outside_clipping_in

    from volray.addon.core.mixture_reference import render_mixture_reference
    from volray.addon.core.transfer_function import TransferFunction

    view, projection = camera("outside")
    t2w = box_transform()
    a = smooth_random_volume((10, 12, 14), seed=3)
    b = smooth_random_volume((10, 12, 14), seed=8)
    tfs = [TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (1.0, 0.7)), colormap=c, ref_length=0.3,
                            ref_unit="world") for c in ("viridis", "magma")]
    step = 0.25 * world_voxel(t2w, a.shape)
    clipping = outside_clipping_in(t2w)
    frame = gpu_mixture([(a, tfs[0]), (b, tfs[1])], view, projection, step, clipping=clipping, mode=mode)
    luts = [tf.bake(voxel_size=step) for tf in tfs]
    channels = [(a, luts[0].lookup), (b, luts[1].lookup)]
    ref, _ = render_mixture_reference(channels, t2w, view, projection, W, H, mode=mode, clipping=clipping,
                                      tolerance=1e-5)
    whole, _ = render_mixture_reference(channels, t2w, view, projection, W, H, mode=mode, tolerance=1e-5)
    assert np.abs(ref - whole).max() > 0.05, "the box must change the image"
    if mode == "composite":
        assert np.abs(frame.color - ref).max() < 2e-3
    else:  # sampled maxima of smooth fields at 1/4 voxel
        hit = (ref[..., 3] > 0) & (frame.color[..., 3] > 0)
        assert hit.sum() > 50 and np.abs(frame.color - ref)[hit].max() < 0.03


def _two_labels():
    from volray.addon.core.labels import LabelEntry, LabelTable, label_rows, label_values

    lab = np.ones((6, 7, 8), np.uint8)
    zz, yy, xx = np.mgrid[0:6, 0:7, 0:8]
    lab[(xx - 3.5) ** 2 + (yy - 3.0) ** 2 + (zz - 2.5) ** 2 < 6.0] = 3  # a ball of 3 inside 1: curved boundaries
    table = LabelTable((LabelEntry(1, "outer", (1.0, 0.0, 0.0), 0.3), LabelEntry(2, "between", (0.0, 1.0, 0.0), 0.9),
                        LabelEntry(3, "inner", (0.0, 0.0, 1.0), 0.9)))
    return lab, label_rows(table, label_values(lab), ref_length=0.2)


@pytest.mark.parametrize("smooth", [False, True])
def test_two_label_volume_shows_no_third_colour(volray, smooth):
    from volray.addon.core.mixture_reference import render_mixture_reference

    view, projection = camera("outside")
    t2w = box_transform()
    lab, rows = _two_labels()
    # The smooth boundary is a jump inside a piece: the reference converges at first order there (to 1e-3 here).
    ref, info = render_mixture_reference([], t2w, view, projection, W, H, labels=(lab, rows, smooth),
                                         tolerance=1e-3 if smooth else 1e-7, max_parts=128)
    assert info["converged"], info
    assert ref[..., 1].max() == 0.0
    errors = []
    for voxels in (0.25, 0.0625):
        frame = gpu_mixture([], view, projection, voxels * world_voxel(t2w, lab.shape), labels=(lab, rows, smooth))
        assert frame.color[..., 2].max() > 0.05 and frame.color[..., 0].max() > 0.05, "both labels must show"
        assert frame.color[..., 1].max() == 0.0, "green (label 2) must not appear between 1 and 3"
        errors.append(np.abs(frame.color - ref).max())
    # The labels jump at voxel faces (or indicator crossings), which the segments' midpoints miss by up to half a
    # step: first order, so a quarter of the step gives about a quarter of the error.
    print("label map GPU - reference, max abs error at 1/4 and 1/16 voxel:", errors)
    assert errors[1] < 0.5 * errors[0] and errors[1] < 0.04, errors


def test_interpolated_label_values_would_show_the_third_colour():
    """The control: the same volume's values through a trilinear lookup pass through 2 (green) at the boundary."""
    from volray.addon.core.labels import classify_labels, nearest_labels
    from volray.addon.core.reference import sample_trilinear

    lab, rows = _two_labels()
    tex = np.stack(np.meshgrid(np.linspace(0, 1, 33), [0.43], [0.42], indexing="ij"), -1).reshape(-1, 3)
    interpolated = np.round(sample_trilinear(lab.astype(np.float64), tex))
    assert (classify_labels(rows)(interpolated)[0][:, 1] > 0).any()
    assert (classify_labels(rows)(nearest_labels(lab, tex))[0][:, 1] == 0).all()


def test_labels_over_a_scalar_channel(volray):
    from volray.addon.core.mixture_reference import render_mixture_reference

    view, projection = camera("outside")
    t2w = box_transform()
    lab, rows = _two_labels()
    scalar = np.full(lab.shape, 2.0, np.float32)
    step = 0.0625 * world_voxel(t2w, lab.shape)  # the labels' jumps converge at first order (see above)
    frame = gpu_mixture([(scalar, _constant_tf((0.0, 1.0, 0.0), 0.5))], view, projection, step,
                        labels=(lab, rows, False))
    ref, _ = render_mixture_reference([(scalar, _constant_classify((0.0, 1.0, 0.0), 0.5))], t2w, view, projection, W,
                                      H, labels=(lab, rows, False))
    assert frame.color[..., 1].max() > 0.05  # the scalar channel's green, mixed with the labels
    assert np.abs(frame.color - ref).max() < 0.04


def test_mip_of_two_channels_adds_their_colours(volray):
    from volray.addon.core.mixture_reference import render_mixture_reference
    from volray.addon.core.transfer_function import TransferFunction

    view, projection = camera("outside")
    t2w = box_transform()
    zz, yy, xx = np.mgrid[0:8, 0:9, 0:10].astype(np.float32)
    ramp_x, ramp_z = xx / 9.0, zz / 7.0  # monotone along every ray: the extremum is at an end, which is sampled
    tfs = [TransferFunction(domain=(0.0, 1.0), colormap=c, ref_length=0.3, ref_unit="world")
           for c in ("viridis", "magma")]
    step = 0.5 * world_voxel(t2w, ramp_x.shape)
    frame = gpu_mixture([(ramp_x, tfs[0]), (ramp_z, tfs[1])], view, projection, step, mode="mip")
    luts = [tf.bake(voxel_size=step) for tf in tfs]
    ref, _ = render_mixture_reference([(ramp_x, luts[0].lookup), (ramp_z, luts[1].lookup)], t2w, view, projection,
                                      W, H, mode="mip")
    hit = ref[..., 3] > 0
    assert frame.color[..., :3].max() > 1.0  # added, not averaged
    assert np.abs(frame.color - ref)[hit & (frame.color[..., 3] > 0)].max() < 2e-3


def test_channels_of_different_shapes_are_refused(volray):
    from volray.addon.core.channels import ChannelError
    from volray.addon.render import mixture

    tf = _constant_tf(C1, K1)
    with pytest.raises(ChannelError, match="one shape"):
        mixture.prepare_mixture_items([(np.zeros((4, 4, 4)), tf), (np.zeros((4, 4, 5)), tf)], np.eye(4),
                                      step_world=0.1, voxel_size=0.1)
    with pytest.raises(ChannelError, match="at most 4"):
        mixture.prepare_mixture_items([(np.zeros((4, 4, 4)), tf)] * 5, np.eye(4), step_world=0.1, voxel_size=0.1)
