"""Closed forms of the analytic scenes (addon/analytic.py), checked independently of the renderer."""

import doctest
import math

import numpy as np
import pytest

from volray.addon.core import analytic
from volray.addon.core.analytic import camera_rays, ramp_scene, ramp_segment, sphere_scene, uniform_box_scene
from volray.addon.core.reference import render_rays_reference


def _gauss(f, a, b, n=200):
    x, w = np.polynomial.legendre.leggauss(n)
    t = 0.5 * (b - a) * (x + 1) + a
    return 0.5 * (b - a) * np.sum(w * f(t))


def test_doctests():
    assert doctest.testmod(analytic).failed == 0


@pytest.mark.parametrize(("k0", "k1", "length"), [(0.5, 2.0, 1.3), (3.0, 0.1, 2.0), (0.0, 5.0, 0.7)])
def test_erfc_closed_form_agrees_with_quadrature(k0, k1, length):
    closed = analytic._exp_quadratic_integral(k0, k1, length)
    numeric = _gauss(lambda t: np.exp(-(k0 * t + 0.5 * k1 * t * t)), 0.0, length)
    assert closed == pytest.approx(numeric, rel=1e-13)
    # and the erfc expression itself, written out with math.erfc
    z0 = k0 / math.sqrt(2 * k1)
    z1 = z0 + length * math.sqrt(k1 / 2)
    assert closed == pytest.approx(
        math.sqrt(math.pi / (2 * k1)) * math.exp(z0 * z0) * (math.erfc(z0) - math.erfc(z1)), rel=1e-14
    )


@pytest.mark.parametrize(("kappa0", "kappa1"), [(0.5, 3.0), (3.0, 0.5), (2.0, 2.0), (0.0, 1e-9)])
def test_ramp_segment_against_direct_quadrature(kappa0, kappa1):
    c0, c1, length = np.array([1.0, 0.2, 0.0]), np.array([0.0, 0.5, 1.0]), 1.7
    colour, tau = ramp_segment(kappa0, kappa1, c0, c1, length)

    def integrand(t, channel):
        kappa = kappa0 + (kappa1 - kappa0) * t / length
        depth = kappa0 * t + 0.5 * (kappa1 - kappa0) / length * t * t
        return (c0[channel] + (c1[channel] - c0[channel]) * t / length) * kappa * np.exp(-depth)

    expected = [_gauss(lambda t, c=c: integrand(t, c), 0.0, length) for c in range(3)]
    np.testing.assert_allclose(colour, expected, rtol=1e-11, atol=1e-20)
    assert tau == pytest.approx(0.5 * length * (kappa0 + kappa1), rel=1e-15)


def test_ramp_segment_constant_kappa_and_zero_length():
    colour, _ = ramp_segment(2.0, 2.0, [1.0, 0, 0], [0.0, 0, 1], 0.5)
    e = math.exp(-1.0)
    c1 = -1.0 / 0.5
    assert colour[0] == pytest.approx((1 - e) + c1 * ((1 - e) / 2.0 - 0.5 * e), rel=1e-13)
    colour, tau = ramp_segment(2.0, 3.0, [1.0, 0, 0], [0.0, 0, 1], 0.0)
    assert np.all(colour == 0.0) and tau == 0.0


def test_uniform_box_chords_including_anisotropic_1_1_5():
    scene = uniform_box_scene(shape=(2, 2, 2), spacing=(1, 1, 5), kappa=0.05)  # box [-0.5,1.5]^2 x [-2.5,7.5]
    o = np.array([[0.5, 0.5, -20.0], [-3.0, 0.5, 0.0], [0.5, 0.5, 0.0]])
    d = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.6, 0.8]])
    chords = np.array([10.0, 2.0, 1.0 / 0.6])  # the last ray starts inside and leaves through y = 1.5
    np.testing.assert_allclose(scene.exact(o, d)[:, 3], -np.expm1(-0.05 * chords), rtol=1e-14)


def test_ramp_scene_exact_on_a_ray_along_x():
    scene = ramp_scene(shape=(1, 1, 5), kappa_range=(1.0, 1.0), colour_range=((1, 1, 1), (1, 1, 1)))
    # Constant kappa = 1 and colour: alpha from the chord 5 only (clamped borders included).
    rgba = scene.exact(np.array([[-3.0, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.0]]))
    assert rgba[0, 3] == pytest.approx(-math.expm1(-5.0), rel=1e-14)


def test_sphere_tau_against_quadrature_outside_and_inside():
    scene = sphere_scene(n=8, radius=0.3, k0=3.0)
    centre, r = np.array([0.5, 0.5, 0.5]), 0.3
    o = np.array([[0.5, 0.6, -2.0], [0.55, 0.45, 0.5], [0.5, 0.95, -1.0]])
    d = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, 0.0, 1.0]])
    for origin, direction, rgba in zip(o, d, scene.exact(o, d)):

        def kappa(t, origin=origin, direction=direction):
            p = origin[None, :] + t[:, None] * direction[None, :]
            return 3.0 * np.maximum(0.0, 1.0 - np.sum((p - centre) ** 2, axis=1) / r**2)

        # integrate only over the part inside the sphere (smooth there)
        oc = origin - centre
        b = oc @ direction
        disc = b * b - (oc @ oc - r * r)
        tau = 0.0 if disc <= 0 else _gauss(kappa, max(-b - math.sqrt(disc), 0.0), max(-b + math.sqrt(disc), 0.0))
        assert rgba[3] == pytest.approx(-math.expm1(-tau), rel=1e-13, abs=1e-300)


def test_sphere_grid_refinement_is_second_order():
    # r^2 is reconstructed with error h^2/4 per axis: the image error must fall as h^2.
    errors, sizes = [], [8, 16, 32]
    for n in sizes:
        scene = sphere_scene(n=n, radius=0.35, k0=3.0)
        o, d = camera_rays(scene.texture_to_world, "outside", count=4)
        rgba, _ = render_rays_reference(
            scene.array, scene.texture_to_world, scene.classify, o, d, tolerance=1e-9, max_substeps=32
        )
        errors.append(np.abs(rgba - scene.exact(o, d)).max())
    slope = np.polyfit(np.log(1.0 / np.array(sizes)), np.log(errors), 1)[0]
    assert abs(slope - 2.0) < 0.3


def test_camera_rays_kinds():
    m = np.diag([2.0, 3.0, 0.5, 1.0])
    for kind in ("outside", "inside", "face", "edge"):
        o, d = camera_rays(m, kind, count=4)
        assert o.shape == d.shape == (4, 4, 3)
        np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0)
    o, d = camera_rays(m, "face", count=4)
    np.testing.assert_allclose(o[..., 2], 0.0)  # in the face plane z = 0
    np.testing.assert_allclose(d[..., 2], 0.0)
    scene = uniform_box_scene(shape=(2, 2, 2), spacing=(1, 1, 1))
    o, d = camera_rays(scene.texture_to_world, "edge", count=4)
    alpha = scene.exact(o, d)[..., 3]
    assert np.all(alpha[:, :2] > 0.9)  # along the edge: the full chord
    np.testing.assert_allclose(alpha[:, 2:], 0.0, atol=1e-12)  # grazing: touches only the edge
    with pytest.raises(ValueError, match="known kinds"):
        camera_rays(m, "fisheye")
