"""Float64 reference and stepped renderers (addon/reference.py) against closed forms and theory."""

import doctest

import numpy as np
import pytest

from volray.addon.core import analytic, reference
from volray.addon.core.camera import look_at, orthographic_matrix, perspective_matrix
from volray.addon.core.preintegration import build_preintegration_table
from volray.addon.core.reference import (
    KNOWN_MODES,
    ReferenceSettings,
    render_rays_reference,
    render_rays_stepped,
    render_reference,
    render_stepped,
    sample_trilinear,
    sample_trilinear_gradient,
)

KINDS = ("outside", "inside", "face", "edge")


def _rotated_scaled():
    c, s = np.cos(0.6), np.sin(0.6)
    rot = np.eye(4)
    rot[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.array([[1, 0, 0], [0, c, s], [0, -s, c]])
    m = rot @ np.diag([1.3, 0.7, 2.0, 1.0])
    m[:3, 3] = [0.2, -0.4, 1.0]
    return m


SCENES = {
    "box": lambda: analytic.uniform_box_scene(),
    "box_1_1_5_rotated_scaled": lambda: analytic.uniform_box_scene(spacing=(1, 1, 5), matrix_world=_rotated_scaled()),
    "box_one_voxel_thick": lambda: analytic.uniform_box_scene(shape=(1, 4, 4), kappa=0.8),
    "ramp": lambda: analytic.ramp_scene(),
    "ramp_1_1_5_rotated_scaled": lambda: analytic.ramp_scene(
        shape=(3, 2, 6), spacing=(1, 1, 5), matrix_world=_rotated_scaled()
    ),
    "ramp_one_voxel_thick": lambda: analytic.ramp_scene(shape=(1, 1, 5), kappa_range=(0.2, 1.0)),
}


def _smooth_tf(v):
    v = np.asarray(v, dtype=np.float64)
    return np.stack([v**2, 1.0 - v, 0.5 + 0.3 * np.cos(4.0 * v)], axis=-1), 2.0 + 1.5 * np.sin(3.0 * v)


def _slope(steps, errors):
    return np.polyfit(np.log(steps), np.log(errors), 1)[0]


def test_doctests():
    assert doctest.testmod(reference).failed == 0


def test_trilinear_is_gl_linear_with_clamp_to_edge():
    rng = np.random.default_rng(2)
    a = rng.uniform(size=(3, 4, 5))
    # Linear functions of the index are reproduced exactly inside the voxel-centre hull.
    k, j, i = np.meshgrid(np.arange(3), np.arange(4), np.arange(5), indexing="ij")
    lin = 0.3 + 0.5 * i - 0.25 * j + 2.0 * k
    p = rng.uniform([0, 0, 0], [4, 3, 2], size=(50, 3))
    tex = (p + 0.5) / [5, 4, 3]
    np.testing.assert_allclose(sample_trilinear(lin, tex), 0.3 + 0.5 * p[:, 0] - 0.25 * p[:, 1] + 2 * p[:, 2])
    # Voxel centres give the voxel values; the half-voxel border is clamped to the edge voxels.
    centres = (np.stack([i, j, k], axis=-1).reshape(-1, 3) + 0.5) / [5, 4, 3]
    np.testing.assert_allclose(sample_trilinear(a, centres), a.reshape(-1), rtol=1e-15)
    border = np.array([[0.01, 0.01, 0.01], [0.999, 0.999, 0.999]])
    np.testing.assert_allclose(sample_trilinear(a, border), [a[0, 0, 0], a[-1, -1, -1]])


def test_trilinear_gradient_matches_finite_differences():
    a = np.random.default_rng(4).uniform(size=(4, 5, 6))
    tex = np.array([[0.41, 0.52, 0.33], [0.6, 0.27, 0.7]])
    h = 1e-6
    n = np.array([6, 5, 4])
    numeric = np.stack(
        [(sample_trilinear(a, tex + h * e / n) - sample_trilinear(a, tex - h * e / n)) / (2 * h) for e in np.eye(3)],
        axis=-1,
    )
    np.testing.assert_allclose(sample_trilinear_gradient(a, tex), numeric, rtol=1e-6)


def test_unknown_mode_names_the_known_ones():
    with pytest.raises(ValueError, match="known modes are composite, mip, minip, average, iso"):
        ReferenceSettings(mode="xray")
    with pytest.raises(ValueError, match="unknown render mode"):
        render_rays_reference(np.ones((1, 1, 1)), np.eye(4), _smooth_tf, np.zeros((1, 3)), [[1.0, 0, 0]], mode="max")
    assert set(KNOWN_MODES) == {"composite", "mip", "minip", "average", "iso"}


@pytest.mark.parametrize("name", sorted(SCENES))
@pytest.mark.parametrize("kind", KINDS)
def test_reference_equals_closed_form(name, kind):
    scene = SCENES[name]()
    origins, dirs = analytic.camera_rays(scene.texture_to_world, kind)
    rgba, info = render_rays_reference(scene.array, scene.texture_to_world, scene.classify, origins, dirs)
    assert np.all(np.isfinite(rgba))
    assert info.converged
    np.testing.assert_allclose(rgba, scene.exact(origins, dirs), rtol=0, atol=1e-7)


def test_halving_substeps_changes_nothing_above_tolerance():
    scene = SCENES["ramp_1_1_5_rotated_scaled"]()
    origins, dirs = analytic.camera_rays(scene.texture_to_world, "outside")
    args = (scene.array, scene.texture_to_world, _smooth_tf, origins, dirs)
    rgba, info = render_rays_reference(*args)
    assert info.converged and info.max_change <= 1e-7
    m = 2 * info.substeps
    finer, _ = render_rays_reference(*args, initial_substeps=m, max_substeps=m)
    assert np.abs(finer - rgba).max() <= 1e-7


def test_unconverged_render_is_reported():
    scene = SCENES["ramp"]()
    origins, dirs = analytic.camera_rays(scene.texture_to_world, "outside")
    _, info = render_rays_reference(
        scene.array, scene.texture_to_world, _smooth_tf, origins, dirs, tolerance=1e-15, max_substeps=4
    )
    assert not info.converged and info.substeps == 4 and info.max_change > 1e-15


def test_camera_inside_uniform_box_starts_at_near_plane():
    scene = analytic.uniform_box_scene(shape=(4, 4, 4), kappa=0.7)  # box [-0.5, 3.5]^3
    view = look_at([1.5, 1.5, 1.5], [1.5, 1.5, -5.0], [0, 1, 0])
    img, info = render_reference(
        scene.array, scene.texture_to_world, scene.classify, view, perspective_matrix(1.2, 1.0, 0.1, 50.0), 6, 6
    )
    assert info.rays_hit == 36
    alpha = img[..., 3]
    assert np.all(alpha > 0) and np.all(np.isfinite(img))
    np.testing.assert_allclose(img[2, 2, 3], -np.expm1(-0.7 * (2.0 - 0.1) * np.linalg.norm([1, 1, 12]) / 12), atol=0.05)


def test_image_orientation_row_zero_is_bottom():
    y = np.arange(4.0)[None, :, None] * np.ones((2, 4, 3))  # value = y index
    view = look_at([1.5, 2.0, 5.0], [1.5, 2.0, 0.0], [0, 1, 0])  # box [0, 3] x [0, 4] x [0, 2]
    _, info = render_reference(
        y,
        np.diag([3.0, 4.0, 2.0, 1.0]),
        lambda v: (np.ones(v.shape + (3,)), v),
        view,
        orthographic_matrix(4.0, 0.75, 0.1, 10.0),
        3,
        4,
        mode="mip",
    )
    np.testing.assert_allclose(info.scalar[:, 1], [0.0, 1.0, 2.0, 3.0])


def _shift(offset):
    m = np.eye(4)
    m[:3, 3] = offset
    return m


def test_orthographic_mip_minip_average_equal_numpy_reductions():
    rng = np.random.default_rng(11)
    data = rng.uniform(size=(5, 3, 4))
    m = np.diag([4.0, 3.0, 5.0, 1.0]) @ _shift(0.0)  # texture -> world: voxel centres at (i + 0.5)
    view = look_at([2.0, 1.5, 9.0], [2.0, 1.5, 0.0], [0, 1, 0])
    proj = orthographic_matrix(3.0, 4.0 / 3.0, 0.1, 20.0)
    results = {}
    for mode in ("mip", "minip", "average"):
        img, info = render_reference(data, m, lambda v: (np.stack([v, v, v], -1), v), view, proj, 4, 3, mode=mode)
        results[mode] = info.scalar
        np.testing.assert_allclose(img[..., 0], info.scalar, rtol=1e-14)
        assert np.all(img[..., 3] == 1.0)
    np.testing.assert_allclose(results["mip"], data.max(axis=0), rtol=1e-12)
    np.testing.assert_allclose(results["minip"], data.min(axis=0), rtol=1e-12)
    np.testing.assert_allclose(results["average"], data.mean(axis=0), rtol=1e-12)


def test_mip_finds_interior_maximum_of_the_cubic():
    # Along a diagonal of one cell the trilinear field is a cubic with an interior maximum.
    a = np.zeros((2, 2, 2))
    a[0, 0, 0] = a[1, 1, 1] = 0.0
    a[0, 0, 1] = a[0, 1, 0] = a[1, 0, 0] = 1.0
    tex0, tex1 = np.full(3, 0.25), np.full(3, 0.75)  # voxel centres (0,0,0) and (1,1,1)
    d = (tex1 - tex0) / np.linalg.norm(tex1 - tex0)
    _, info = render_rays_reference(a, np.eye(4), lambda v: (np.ones(v.shape + (3,)), v), [tex0 - d], [d], mode="mip")
    # value 3 u (1 - u)^2 along the diagonal, largest at u = 1/3: 4/9
    assert info.scalar[0] == pytest.approx(4.0 / 9.0, rel=1e-13)


def test_iso_depth_and_shading_on_ramp():
    scene = analytic.ramp_scene(shape=(2, 2, 11))  # value = i / 10 along x
    origins = np.array([[-2.0, 0.5, 0.5], [-2.0, 0.2, 0.5]])
    d = np.array([[1.0, 0.0, 0.0], [1.0, 0.1, 0.0]])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rgba, info = render_rays_reference(
        scene.array, scene.texture_to_world, scene.classify, origins, d, mode="iso", isovalue=0.37
    )
    x_hit = origins[:, 0] + info.scalar * d[:, 0]
    np.testing.assert_allclose(x_hit, 3.7, atol=1e-12)
    chat, _ = scene.classify(np.array([0.37]))
    np.testing.assert_allclose(rgba[:, :3], chat * np.abs(d[:, :1]), rtol=1e-12)
    assert np.all(rgba[:, 3] == 1.0)
    _, info = render_rays_reference(
        scene.array, scene.texture_to_world, scene.classify, origins, d, mode="iso", isovalue=2.0
    )
    assert np.all(np.isinf(info.scalar))


def test_rays_along_faces_and_edges_no_nan_in_any_mode():
    scene = SCENES["ramp_1_1_5_rotated_scaled"]()
    for kind in ("face", "edge"):
        origins, dirs = analytic.camera_rays(scene.texture_to_world, kind)
        for mode in KNOWN_MODES:
            rgba, _ = render_rays_reference(
                scene.array, scene.texture_to_world, scene.classify, origins, dirs, mode=mode
            )
            assert np.all(np.isfinite(rgba)), (kind, mode)
        stepped, _ = render_rays_stepped(scene.array, scene.texture_to_world, scene.classify, origins, dirs, 0.3)
        assert np.all(np.isfinite(stepped))


def test_anisotropic_chord_through_stretched_box():
    scene = analytic.uniform_box_scene(shape=(2, 2, 2), spacing=(1, 1, 5), kappa=0.1)  # z extent 10
    rgba, _ = render_rays_reference(
        scene.array, scene.texture_to_world, scene.classify, [[0.5, 0.5, -20.0]], [[0.0, 0.0, 1.0]]
    )
    assert rgba[0, 3] == pytest.approx(-np.expm1(-0.1 * 10.0), rel=1e-14)


def test_stepped_uniform_medium_is_exact_at_any_step_and_jitter():
    scene = SCENES["box_1_1_5_rotated_scaled"]()
    origins, dirs = analytic.camera_rays(scene.texture_to_world, "outside")
    jitter = np.random.default_rng(1).uniform(0, 1, origins.shape[:-1])
    for dt, j in ((0.37, 0.0), (1.3, jitter), (5.0, 0.999)):
        rgba, info = render_rays_stepped(scene.array, scene.texture_to_world, scene.classify, origins, dirs, dt, j)
        np.testing.assert_allclose(rgba, scene.exact(origins, dirs), rtol=0, atol=1e-14)
        assert info.segments > 0


def test_stepped_validates_arguments():
    args = (np.ones((2, 2, 2)), np.eye(4), _smooth_tf, [[-1.0, 0.5, 0.5]], [[1.0, 0, 0]])
    with pytest.raises(ValueError, match="dt"):
        render_rays_stepped(*args, dt=0.0)
    with pytest.raises(ValueError, match="jitter"):
        render_rays_stepped(*args, dt=0.1, jitter=1.0)


def test_stepped_image_matches_ray_version_with_per_pixel_jitter():
    scene = SCENES["ramp"]()
    view = look_at([9.0, -3.0, 6.0], [3.5, 1.5, 1.5], [0, 0, 1])
    proj = perspective_matrix(0.7, 1.0, 0.5, 40.0)
    jitter = np.random.default_rng(0).uniform(0, 1, (5, 5))
    img, _ = render_stepped(scene.array, scene.texture_to_world, scene.classify, view, proj, 5, 5, 0.4, jitter)
    ref, _ = render_reference(scene.array, scene.texture_to_world, scene.classify, view, proj, 5, 5)
    assert np.abs(img - ref).max() < 0.05 and np.abs(img - ref).max() > 0


def _oblique_rays(starts, ends):
    d = np.asarray(ends, float) - np.asarray(starts, float)
    return np.asarray(starts, float), d / np.linalg.norm(d, axis=1, keepdims=True)


def test_plain_sampling_is_second_order_on_ramp_with_nonlinear_tf():
    # Piecewise-linear field, smooth nonlinear TF: midpoint sampling is the midpoint rule of the
    # segment integrals, second order in dt (a front-value rule would be first order).
    scene = analytic.ramp_scene(shape=(2, 2, 16))
    origins, dirs = _oblique_rays([[-1.0, 0.3, 0.2], [-1.0, 1.2, 1.0]], [[17.0, 1.5, 1.8], [17.0, 0.7, 1.0]])
    args = (scene.array, scene.texture_to_world, _smooth_tf, origins, dirs)
    ref, info = render_rays_reference(*args, tolerance=1e-11, max_substeps=256)
    assert info.converged
    steps = 2.0 ** -np.arange(1, 6)
    errors = [np.abs(render_rays_stepped(*args, dt)[0] - ref).max() for dt in steps]
    assert _slope(steps, errors) > 1.8, errors


def _product_scene(n=12):
    """Field x * y (index units scaled to [0, 1]): trilinear reproduces it exactly, and along an
    oblique ray it is a smooth quadratic, so the pre-integration's linear-ramp assumption has an
    O(dt^2) error per unit length and nothing else (the TF is the same LUT in the reference)."""
    j, i = np.mgrid[0:n, 0:n] / (n - 1)
    array = np.broadcast_to(i * j, (2, n, n)).copy()
    values = np.linspace(0.0, 1.0, 256)
    lut_rgb, lut_kappa = _smooth_tf(values)

    def lut(v):
        v = np.asarray(v, dtype=np.float64)
        return np.stack([np.interp(v, values, lut_rgb[:, c]) for c in range(3)], -1), np.interp(v, values, lut_kappa)

    return array, np.diag([n, n, 2.0, 1.0]), lut, lut_rgb, lut_kappa


def test_preintegration_is_second_order_on_smooth_nonlinear_field():
    array, m, lut, lut_rgb, lut_kappa = _product_scene()
    origins, dirs = _oblique_rays([[-0.5, -0.3, 1.0], [-0.5, 0.5, 0.7]], [[12.5, 12.2, 1.0], [12.5, 10.0, 1.2]])
    args = (array, m, lut, origins, dirs)
    ref, info = render_rays_reference(*args, tolerance=1e-10, max_substeps=1024)
    assert info.converged
    steps = 2.0 ** -np.arange(-1, 5)
    table = build_preintegration_table(lut_rgb, lut_kappa)  # one table for every step
    pre = [np.abs(render_rays_stepped(*args, dt, table=table)[0] - ref).max() for dt in steps]
    plain = [np.abs(render_rays_stepped(*args, dt)[0] - ref).max() for dt in steps]
    assert abs(_slope(steps, pre) - 2.0) < 0.3
    # Midpoint sampling is second order too on a smooth TF; pre-integration's edge is sharp TFs
    # (tests/render/test_gpu_modes.py::test_preintegration_beats_plain_sampling_on_sharp_tf).
    assert _slope(steps, plain) > 1.8


def test_preintegration_on_piecewise_linear_field_leaves_only_the_emission_order():
    # On the ramp a segment's scalar is exactly linear, except across the clamp kinks at the first and
    # last voxel centre (x = 0 and x = 15). Rays along x with boundaries on the kinks leave only the
    # pre-integration's one approximation: Chat is weighted without the attenuation inside a quarter segment
    # (an O(dt^2) error, far below the midpoint rule's on this nonlinear TF).
    scene = analytic.ramp_scene(shape=(2, 2, 16))  # box x in [-0.5, 15.5], ray enters at t = 1
    values = np.linspace(0.0, 1.0, 256)
    lut_rgb, lut_kappa = _smooth_tf(values)
    origins = np.array([[-1.5, 0.3, 0.2], [-1.5, 1.1, 0.7]])
    dirs = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    ref, _ = render_rays_reference(
        scene.array, scene.texture_to_world, _smooth_tf, origins, dirs, tolerance=1e-11, max_substeps=256
    )
    for dt, jitter in ((0.5, 0.0), (1.5, 1.0 / 3.0)):  # boundaries at x = 0, ..., 15
        table = build_preintegration_table(lut_rgb, lut_kappa)
        args = (scene.array, scene.texture_to_world, _smooth_tf, origins, dirs, dt, jitter)
        pre, _ = render_rays_stepped(*args, table=table)
        plain, _ = render_rays_stepped(*args)
        assert np.abs(pre - ref).max() < np.abs(plain - ref).max() / 10
