"""Small deterministic scenes shared by the GPU tests (volumes, TFs, cameras)."""

import numpy as np


def smooth_random_volume(shape=(20, 24, 28), seed=3, scale=4.0) -> np.ndarray:
    """Band-limited noise in [0, 1] (Gaussian low-pass in Fourier space), float32, [z, y, x]."""
    rng = np.random.default_rng(seed)
    noise = rng.normal(size=shape)
    freqs = np.meshgrid(*[np.fft.fftfreq(n) for n in shape], indexing="ij")
    k2 = sum(f * f for f in freqs)
    field = np.real(np.fft.ifftn(np.fft.fftn(noise) * np.exp(-k2 * (2 * np.pi * scale) ** 2 / 2)))
    field = (field - field.min()) / (field.max() - field.min())
    return field.astype(np.float32)


def box_transform(size=(1.4, 1.2, 1.0), offset=(-0.2, -0.1, 0.0), angle=0.0) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=np.float64)
    m = rot @ np.diag([*size, 1.0])
    m[:3, 3] = offset
    return m


def world_voxel(texture_to_world, shape_zyx) -> float:
    nz, ny, nx = shape_zyx
    axes = np.asarray(texture_to_world)[:3, :3] / np.array([nx, ny, nz])
    return float(np.linalg.norm(axes, axis=0).min())


def smooth_tf(ref_length=0.25):
    from volray.addon.core.transfer_function import TransferFunction

    return TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (0.35, 0.0), (0.7, 0.4), (1.0, 0.9)),
                            colormap="viridis", ref_length=ref_length, ref_unit="world")


def sharp_tf(centre=0.6, width=0.02, ref_length=0.05):
    """A narrow opacity peak: the case pre-integration is for."""
    from volray.addon.core.transfer_function import TransferFunction

    pts = ((0.0, 0.0), (centre - width, 0.0), (centre, 0.95), (centre + width, 0.0), (1.0, 0.0))
    return TransferFunction(domain=(0.0, 1.0), opacity_points=pts, colormap="magma", ref_length=ref_length,
                            ref_unit="world")


def camera(kind="outside"):
    from volray.addon.core.camera import look_at, orthographic_matrix, perspective_matrix

    if kind == "outside":
        return look_at((2.2, -2.6, 1.9), (0.5, 0.5, 0.5)), perspective_matrix(0.75, 1.25, 0.1, 20.0)
    if kind == "inside":
        return look_at((0.5, 0.45, 0.5), (1.0, 0.9, 0.7)), perspective_matrix(1.2, 1.25, 0.05, 20.0)
    if kind == "grazing":
        # Rays skim the box's top face: the slab test's hardest case.
        return look_at((0.5, -3.0, 1.0), (0.5, 0.5, 1.0)), perspective_matrix(0.5, 1.25, 0.1, 20.0)
    if kind == "ortho":
        return look_at((0.5, -3.0, 0.5), (0.5, 0.5, 0.5)), orthographic_matrix(1.8, 1.25, 0.1, 20.0)
    raise ValueError(kind)
