"""Hard cases for the GPU against the float64 reference (issue 18), with the tolerance real data meets:
max <= 8/255 and RMSE <= 1/255 of linear premultiplied RGBA.

* storage: values whose range or precision the dtype alone does not say (tiny ranges per dtype, large
  offsets, subnormal and huge magnitudes, wide integers) must reach the shader as the data says
  (core/texture_formats.py, the shader working in stored units: render/params.pack_params);
* the smallest volumes (1x1x1, 2x2x2, 1xNxM) from many directions, silhouettes included;
* MIP, MinIP, average and the isosurface on noise: the exact per-cell evaluation agrees with the reference at
  any step, the sampled one does not.

Volumes are random with fixed seeds (ranges, offsets, directions), not the issue's own examples.
"""

import numpy as np
import pytest
from gpu_harness import run_on_gpu
from scenes import smooth_random_volume

MAX_TOL, RMSE_TOL = 8 / 255, 1 / 255
W = H = 32


def tolerance_error(test, ref):
    diff = np.abs(np.asarray(test, np.float64) - ref)
    return float(diff.max()), float(np.sqrt(np.mean(diff**2)))


def assert_within_tolerance(test, ref, what=""):
    assert np.isfinite(test).all(), what
    err_max, err_rmse = tolerance_error(test, ref)
    assert err_max <= MAX_TOL and err_rmse <= RMSE_TOL, (what, err_max * 255, err_rmse * 255)


def unit_box(shape_zyx):
    """texture -> world: one world unit per voxel, centred on the origin."""
    n = np.array(shape_zyx[::-1], dtype=np.float64)
    t2w = np.diag([*n, 1.0])
    t2w[:3, 3] = -n / 2.0
    return t2w


def view_from(direction, shape_zyx, fov=0.55, ortho=False):
    """A camera on ``direction`` looking at the box centre and framing the box (perspective or orthographic)."""
    from volray.addon.core.camera import look_at, orthographic_matrix, perspective_matrix

    d = np.asarray(direction, np.float64)
    d = d / np.linalg.norm(d)
    radius = 0.5 * float(np.linalg.norm(shape_zyx))
    up = (0.0, 0.0, 1.0) if abs(d[2]) < 0.95 else (0.0, 1.0, 0.0)
    distance = 1.15 * radius / np.sin(fov / 2.0)
    view = look_at(d * distance, (0.0, 0.0, 0.0), up)
    if ortho:
        return view, orthographic_matrix(2.3 * radius, 1.0, 0.1, 4.0 * distance)
    return view, perspective_matrix(fov, 1.0, 0.1, 4.0 * distance)


def random_directions(count, seed):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(count, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def tf_over(lo, hi, opacity=0.8):
    from volray.addon.core.transfer_function import TransferFunction

    return TransferFunction(domain=(float(lo), float(hi)), opacity_points=((0.0, 0.0), (1.0, opacity)),
                            colormap="viridis", ref_length=1.0, ref_unit="voxel")


def gpu_frames(array, t2w, tf, cameras, *, step_voxels=0.5, mode="composite", features=(), isovalue=0.0,
               jitter=True):
    """One GPU frame per camera, the voxels uploaded once (uncached draw items)."""
    from volray.addon.render import draw_items, raycast
    from volray.addon.render.params import MarchSettings

    step = step_voxels  # one world unit per voxel
    settings = MarchSettings(step, jitter=jitter, jitter_seed=1)

    def job():
        item = draw_items.make_draw_item(array, t2w, tf, step_world=step, voxel_size=1.0, mode=mode,
                                         features=features, isovalue=isovalue)
        return [raycast.render_frame([item], view, proj, W, H, settings) for view, proj in cameras]

    return run_on_gpu(job)


def reference_image(array, t2w, tf, camera, mode="composite", isovalue=0.0):
    """The float64 reference, on the data as they are (offset data included: it keeps their digits itself)."""
    from volray.addon.core.reference import render_reference

    view, proj = camera
    extra = {"tolerance": 1e-5} if mode == "composite" else {}  # converged far below the 1/255 compared here
    image, _info = render_reference(array, t2w, tf.bake(voxel_size=1.0).lookup, view, proj, W, H, mode=mode,
                                    isovalue=isovalue, **extra)
    return image


# -- storage: the values as the data says -------------------------------------------------------------------------


def _smooth(shape=(14, 16, 18), seed=0):
    return smooth_random_volume(shape=shape, seed=seed, scale=2.5).astype(np.float64)


def _integer_case(dtype, seed):
    """A smooth field as whole numbers over a small random range at a random offset that the dtype holds."""
    rng = np.random.default_rng(seed)
    info = np.iinfo(dtype)
    width = int(rng.integers(40, 200))
    lo = int(rng.integers(max(info.min, -(2**31)), min(info.max, 2**31 - 1) - width, endpoint=True))
    return (lo + np.rint(_smooth(seed=seed) * width)).astype(dtype)


STORAGE_CASES = {
    "uint8 tiny range": lambda: _integer_case(np.uint8, 1),
    "int8 tiny range": lambda: _integer_case(np.int8, 2),
    "uint16 tiny range": lambda: _integer_case(np.uint16, 3),
    "int16 tiny range": lambda: _integer_case(np.int16, 4),
    "int32 tiny range, large offset": lambda: _integer_case(np.int32, 5),
    "uint32 tiny range, large offset": lambda: _integer_case(np.uint32, 6),
    "int32 over 2^30": lambda: (np.rint(_smooth(seed=7) * (2**30 - 1)) - 2**29).astype(np.int32),
    "float32 offset 1e6": lambda: (1.0e6 + 8.0 * _smooth(seed=8)).astype(np.float32),
    "float64 offset 1e12": lambda: 1.0e12 + 1e-2 * _smooth(seed=9),
    "float32 subnormal": lambda: (3e-40 * _smooth(seed=10)).astype(np.float32),
    "float64 tiny": lambda: 1e-300 * (1.0 + _smooth(seed=11)),
    "float32 huge": lambda: (-2e37 * _smooth(seed=12)).astype(np.float32),
    "float64 huge": lambda: 1e300 * _smooth(seed=13),
    "float32 whole numbers 0..3": lambda: np.rint(3.0 * _smooth(seed=14)).astype(np.float32),
}


@pytest.mark.parametrize("name", list(STORAGE_CASES))
def test_storage_keeps_what_the_data_says(volray, name):
    array = STORAGE_CASES[name]()
    lo, hi = float(array.min()), float(array.max())
    assert hi > lo
    t2w = unit_box(array.shape)
    tf = tf_over(lo, hi)
    cameras = [view_from(random_directions(1, seed=len(name))[0], array.shape)]
    frames = gpu_frames(array, t2w, tf, cameras)
    for frame, camera in zip(frames, cameras):
        ref = reference_image(array, t2w, tf, camera)
        assert ref[..., 3].max() > 0.3, "the scene must show the volume"
        assert_within_tolerance(frame.color, ref, name)


@pytest.mark.parametrize("name", ["int32 tiny range, large offset", "float64 offset 1e12", "float32 subnormal",
                                  "float64 huge"])
@pytest.mark.parametrize("mode", ["mip", "iso"])
def test_storage_cases_in_exact_modes(volray, name, mode):
    """MIP and iso compare stored values with the window and the isovalue: both converted to stored units."""
    array = STORAGE_CASES[name]()
    lo, hi = float(array.min()), float(array.max())
    iso = lo + 0.55 * (hi - lo)
    t2w = unit_box(array.shape)
    tf = tf_over(lo, hi)
    cameras = [view_from(d, array.shape) for d in random_directions(2, seed=3)]
    frames = gpu_frames(array, t2w, tf, cameras, mode=mode, isovalue=iso)
    for frame, camera in zip(frames, cameras):
        ref = reference_image(array, t2w, tf, camera, mode=mode, isovalue=iso)
        assert ref[..., 3].max() == 1.0
        assert_within_tolerance(frame.color, ref, (name, mode))


# -- the smallest volumes -----------------------------------------------------------------------------------------

TINY_SHAPES = [(1, 1, 1), (2, 2, 2), (1, 5, 4), (3, 1, 1), (2, 1, 3)]


def _tiny(shape, seed):
    return np.random.default_rng(seed).random(shape).astype(np.float32)


def _tiny_cameras(shape, seed):
    """Random directions, the axes and their diagonals (faces, edges and corners seen edge-on), both
    projections: rays graze every face and edge somewhere on the silhouette."""
    dirs = list(random_directions(5, seed)) + [(1, 0, 0), (0, -1, 0), (0, 0, 1), (1, 1, 0), (-1, 1, 1)]
    return [view_from(d, shape, ortho=(i % 3 == 2)) for i, d in enumerate(dirs)]


@pytest.mark.parametrize("shape", TINY_SHAPES)
@pytest.mark.parametrize("mode", ["mip", "minip", "iso", "average"])
def test_smallest_volumes_match_reference(volray, shape, mode):
    array = _tiny(shape, seed=sum(shape))
    lo, hi = (0.0, 1.0)
    iso = float(np.median(array)) if array.size > 1 else 0.5
    t2w = unit_box(shape)
    tf = tf_over(lo, hi)
    cameras = _tiny_cameras(shape, seed=len(shape) + sum(shape))
    frames = gpu_frames(array, t2w, tf, cameras, mode=mode, isovalue=iso)
    for k, (frame, camera) in enumerate(zip(frames, cameras)):
        ref = reference_image(array, t2w, tf, camera, mode=mode, isovalue=iso)
        assert_within_tolerance(frame.color, ref, (shape, mode, k))


@pytest.mark.parametrize("shape", TINY_SHAPES)
def test_smallest_volumes_composite_is_the_float64_replay_of_its_segments(volray, shape):
    """Composite on a 2-voxel box is plain midpoint sampling of a field that spans the whole window within one
    voxel: its difference to the converged reference is step error (render_stepped has it too), so the GPU is
    held to the float64 replay of its own segments, and to the reference at a step that resolves the field."""
    from volray.addon.core.reference import render_stepped

    array = _tiny(shape, seed=sum(shape) + 1)
    t2w = unit_box(shape)
    tf = tf_over(0.0, 1.0, opacity=0.6)
    cameras = _tiny_cameras(shape, seed=sum(shape))[::2]
    frames = gpu_frames(array, t2w, tf, cameras, jitter=False)
    fine = gpu_frames(array, t2w, tf, cameras, step_voxels=0.05, jitter=False)
    lut = tf.bake(voxel_size=1.0)
    for k, (frame, finer, (view, proj)) in enumerate(zip(frames, fine, cameras)):
        stepped, _ = render_stepped(array, t2w, lut.lookup, view, proj, W, H, dt=0.5)
        assert np.abs(frame.color - stepped).max() < 2e-3, (shape, k)  # float32 and the LUT's filtering
        assert_within_tolerance(finer.color, reference_image(array, t2w, tf, (view, proj)), (shape, k))


# -- extrema and crossings between the samples ---------------------------------------------------------------------

NOISE_CASES = {
    "int16 noise": lambda: np.rint(np.random.default_rng(21).normal(100.0, 450.0, (20, 18, 22))).astype(np.int16),
    "uint8 noise": lambda: np.random.default_rng(22).integers(0, 256, (16, 20, 18)).astype(np.uint8),
    "float32 noise": lambda: np.random.default_rng(23).normal(0.0, 1.0, (18, 18, 16)).astype(np.float32),
}


@pytest.mark.parametrize("name", list(NOISE_CASES))
@pytest.mark.parametrize("mode", ["mip", "minip", "average", "iso"])
@pytest.mark.parametrize("step_voxels", [0.5, 2.0])
def test_noise_extrema_and_crossings_are_exact_at_any_step(volray, name, mode, step_voxels):
    array = NOISE_CASES[name]()
    lo, hi = np.percentile(array, [1.0, 99.0])
    iso = float(lo + 0.6 * (hi - lo))
    t2w = unit_box(array.shape)
    tf = tf_over(lo, hi)
    cameras = [view_from(d, array.shape, ortho=(k == 1)) for k, d in enumerate(random_directions(2, seed=31))]
    frames = gpu_frames(array, t2w, tf, cameras, step_voxels=step_voxels, mode=mode, isovalue=iso)
    for frame, camera in zip(frames, cameras):
        ref = reference_image(array, t2w, tf, camera, mode=mode, isovalue=iso)
        assert_within_tolerance(frame.color, ref, (name, mode, step_voxels))


@pytest.mark.parametrize("mode", ["mip", "iso"])
def test_sampled_search_misses_what_the_exact_one_finds(volray, mode):
    """The 'sampled' feature only looks at the samples: at two voxels per step it misses peaks and surfaces
    that the exact search finds (the reason exact is the default)."""
    array = NOISE_CASES["float32 noise"]()
    lo, hi = np.percentile(array, [1.0, 99.0])
    iso = float(lo + 0.8 * (hi - lo))
    t2w = unit_box(array.shape)
    tf = tf_over(lo, hi)
    camera = view_from((0.3, -1.0, 0.6), array.shape)
    ref = reference_image(array, t2w, tf, camera, mode=mode, isovalue=iso)
    (exact,) = gpu_frames(array, t2w, tf, [camera], step_voxels=2.0, mode=mode, isovalue=iso)
    (sampled,) = gpu_frames(array, t2w, tf, [camera], step_voxels=2.0, mode=mode, isovalue=iso,
                            features=("sampled",))
    assert_within_tolerance(exact.color, ref, mode)
    assert tolerance_error(sampled.color, ref)[0] > 4 * MAX_TOL


def test_gradient_features_see_data_units_whatever_the_storage(volray):
    """Shading and gradient opacity use gradients in data units: the same field stored as R8 (whole numbers
    0..10 times 25: stored unit 10.2) and as R32F (offset by 0.25, scaled by 16) gives the same image."""
    from dataclasses import replace

    from scenes import smooth_tf

    field = np.rint(10.0 * smooth_random_volume(shape=(12, 14, 16), seed=41))
    whole = field.astype(np.int16)
    shifted = (field + 0.25).astype(np.float32)
    t2w = unit_box(whole.shape)
    tf = smooth_tf(ref_length=4.0)
    tf = replace(tf, domain=(0.0, 10.0), ref_unit="voxel", gradient_opacity_points=((0.0, 0.1), (1.5, 1.0)))
    tf_shifted = replace(tf, domain=(0.25, 10.25))
    camera = view_from((0.4, -1.0, 0.5), whole.shape)
    features = ("gradient_opacity", "shading")
    (a,) = gpu_frames(whole, t2w, tf, [camera], features=features, jitter=False)
    (b,) = gpu_frames(shifted, t2w, tf_shifted, [camera], features=features, jitter=False)
    (plain,) = gpu_frames(whole, t2w, tf, [camera], jitter=False)
    assert a.color[..., 3].max() > 0.2
    assert np.abs(a.color - plain.color).max() > 0.02  # the features do something
    assert np.abs(a.color - b.color).max() < 6e-3  # llvmpipe filters R8 in 8 bits: 1/255 of the range 0..10


# -- the filter's precision -----------------------------------------------------------------------------------------


def test_exact_filter_removes_the_hardware_filters_bias(volray):
    """A 2x2x2 field of the integers 0..7 (stored R8, as the storage plan chooses for them) spanning the window
    within one voxel, through a steep TF, at a fine step: the float64 replay of the GPU's own segments is the
    answer. llvmpipe filters 8-bit textures with 8-bit sub-texel weights, off it by far more than float32; the
    exact_filter feature (the shader's float32 filter) is not."""
    from volray.addon.core.reference import render_stepped

    array = np.arange(8, dtype=np.float32).reshape(2, 2, 2)
    t2w = unit_box(array.shape)
    tf = tf_over(0.0, 7.0, opacity=0.95)
    cameras = _tiny_cameras(array.shape, seed=5)[:2]
    step = 0.05
    hardware = gpu_frames(array, t2w, tf, cameras, step_voxels=step, jitter=False)
    exact = gpu_frames(array, t2w, tf, cameras, step_voxels=step, jitter=False, features=("exact_filter",))
    lut = tf.bake(voxel_size=1.0)
    hardware_error = exact_error = 0.0
    for hw, ex, (view, proj) in zip(hardware, exact, cameras):
        stepped, _ = render_stepped(array, t2w, lut.lookup, view, proj, W, H, dt=step)
        hardware_error = max(hardware_error, float(np.abs(hw.color - stepped).max()))
        exact_error = max(exact_error, float(np.abs(ex.color - stepped).max()))
    assert exact_error < 2e-4, exact_error
    from volray import gpu_shaders

    if run_on_gpu(gpu_shaders.hardware_filtering):  # Blender 5.0 filters in the shader anyway: both are exact
        assert hardware_error > 10 * exact_error, (hardware_error, exact_error)
