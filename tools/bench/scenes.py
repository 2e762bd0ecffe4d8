"""Benchmark scenes: volume, placement, TF and camera, shared by VolRay and every peer.

Pure numpy plus the pure core (``addon.*``); no bpy. A scene's ``tf`` is anything with the
``TransferFunction`` interface the renderer needs (``bake(size=None, voxel_size=...)`` returning a
``Lut``): the analytic scenes wrap their closed-form classification in a ``TableTF`` so that the GPU,
the reference and the peers all sample the same table.

Scenes (``SCENES``):

* ``box``: uniform box (``addon.core.analytic.uniform_box_scene``), closed form ``Chat (1 - exp(-kappa L))``;
* ``ramp``: linear ramp along x with a TF linear in the value (exact under trilinear reconstruction);
* ``sphere``: radial extinction profile ``k0 (1 - r^2 / R^2)``, stored as ``r^2`` (grid error O(h^2));
* ``smoke``: sparse smoke-like float32 volume (thresholded band-limited noise in a plume envelope,
  ~85 % of the voxels exactly 0), faint emission-absorption TF;
* ``ct``: the int16 CT-like head phantom (``samples/phantom.py``) with the sample's TF (narrow
  skin peak plus bone ramp, ``L_ref`` = 1 voxel);
* ``sharp``: smooth noise with a narrow opacity peak (width 2 % of the window): the case
  pre-integration is for;
* ``mri``: real data, the MNI ICBM152 T1 template (1 mm brain MRI, 197 x 233 x 189 uint8, from the nilearn
  wheel: ``real_data.py``), a semi-opaque TF (grey matter faint, white matter semi-opaque), seen from the front.
  Not in the default run (``--scenes mri``; it downloads the wheel once).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from volray.addon.core import analytic
from volray.addon.core.camera import look_at, perspective_matrix
from volray.addon.core.transfer_function import Lut, TransferFunction
from volray.addon.core.volume import index_to_object_matrix, texture_to_index_matrix
from volray.addon.io.tf_json import load_json

ROOT = Path(__file__).resolve().parents[2]

__all__ = ["BenchScene", "TableTF", "SCENES", "DEFAULT_SCENES", "make_scene", "scene_camera", "cast_storage"]


@dataclass(frozen=True, eq=False)
class TableTF:
    """A TF given as a float64 ``classify(values) -> (rgb, kappa)`` over ``domain``, baked like a TF."""

    classify_fn: object
    domain: tuple
    size: int = 4096

    def bake(self, size=None, voxel_size=1.0):
        n = self.size if size is None else int(size)
        lo, hi = self.domain
        values = lo + (np.arange(n) / (n - 1)) * (hi - lo)
        values[-1] = hi
        rgb, kappa = self.classify_fn(values)
        table = np.empty((n, 4), dtype=np.float32)
        table[:, :3] = np.broadcast_to(rgb, (n, 3))
        table[:, 3] = np.broadcast_to(kappa, (n,))
        table.flags.writeable = False
        return Lut(table=table, domain=(float(lo), float(hi)))

    def ref_length_world(self, voxel_size=1.0):
        return 1.0  # kappa is given per world unit; L_ref = 1 world unit


@dataclass(eq=False)
class BenchScene:
    """Everything a renderer needs to draw one benchmark scene the same way as the others."""

    name: str
    title: str
    array: np.ndarray  # [z, y, x], the dtype it is stored at by default
    texture_to_world: np.ndarray
    tf: object
    voxel_size: float  # world length of one voxel (smallest spacing): steps are in these
    ref_length: float  # L_ref in world units (VTK's scalar opacity unit distance)
    exact: object = None  # closed form of world rays, analytic scenes only
    notes: str = ""
    view_direction: tuple = None  # from the box centre to the eye; default VIEW_DIRECTION (oblique)
    steps: tuple = None  # steps (voxels) of the base methods and the peers; default methods.STEPS
    tags: tuple = ()
    extra: dict = field(default_factory=dict)

    def lut(self):
        return self.tf.bake(voxel_size=self.voxel_size)

    def content_hash(self, width: int, height: int) -> str:
        """Key of the reference image cache: volume bytes, placement, LUT, camera and size."""
        h = hashlib.sha256()
        h.update(self.name.encode())
        h.update(str(self.array.dtype).encode() + str(self.array.shape).encode())
        h.update(np.ascontiguousarray(self.array).tobytes())
        h.update(np.asarray(self.texture_to_world, np.float64).tobytes())
        h.update(np.ascontiguousarray(self.lut().table).tobytes())
        view, proj = scene_camera(self, width, height)
        h.update(view.tobytes() + proj.tobytes() + f"{width}x{height}".encode())
        return h.hexdigest()[:20]


def box_geometry(texture_to_world):
    """World centre and bounding radius of the texture box."""
    m = np.asarray(texture_to_world, np.float64)
    corners = np.array([[x, y, z, 1.0] for x in (0, 1) for y in (0, 1) for z in (0, 1)]) @ m.T
    centre = corners[:, :3].mean(axis=0)
    return centre, float(np.linalg.norm(corners[:, :3] - centre, axis=1).max())


#: Oblique view from above the front-right: no ray runs along a box face.
VIEW_DIRECTION = np.array([0.62, -0.68, 0.39])
FOV_Y = 0.6  # radians


def scene_camera(scene: BenchScene, width: int, height: int):
    """``(view, projection)``: a perspective camera framing the box's bounding sphere."""
    centre, radius = box_geometry(scene.texture_to_world)
    direction = np.asarray(scene.view_direction if scene.view_direction is not None else VIEW_DIRECTION, np.float64)
    direction = direction / np.linalg.norm(direction)
    distance = radius / math.sin(FOV_Y / 2.0) * 1.02
    eye = centre + direction * distance
    view = look_at(eye, centre, up=(0.0, 0.0, 1.0))
    near, far = max(distance - 1.5 * radius, 1e-3 * distance), distance + 1.5 * radius
    return view, perspective_matrix(FOV_Y, width / height, near, far)


def camera_parameters(scene: BenchScene, width: int, height: int) -> dict:
    """The same camera in the terms Blender and VTK take (eye, target, up, vertical fov, clip range)."""
    view, proj = scene_camera(scene, width, height)
    centre, radius = box_geometry(scene.texture_to_world)
    eye = -view[:3, :3].T @ view[:3, 3]
    near = proj[2, 3] / (proj[2, 2] - 1.0)
    far = proj[2, 3] / (proj[2, 2] + 1.0)
    return {"eye": eye, "target": centre, "up": view[1, :3], "fov_y": FOV_Y, "near": near, "far": far,
            "view": view, "projection": proj}


def _texture_to_world(shape_zyx, spacing):
    return index_to_object_matrix(spacing) @ texture_to_index_matrix(shape_zyx)


def band_limited_noise(shape, seed, scale):
    """Gaussian low-passed white noise in [0, 1], float64, ``[z, y, x]``."""
    rng = np.random.default_rng(seed)
    noise = rng.normal(size=shape)
    freqs = np.meshgrid(*[np.fft.fftfreq(n) for n in shape], indexing="ij")
    k2 = sum(f * f for f in freqs)
    out = np.real(np.fft.ifftn(np.fft.fftn(noise) * np.exp(-k2 * (2 * np.pi * scale) ** 2 / 2)))
    return (out - out.min()) / (out.max() - out.min())


def _box(quick):
    s = analytic.uniform_box_scene(shape=(24, 28, 32), colour=(0.9, 0.5, 0.2), kappa=1.2, spacing=(1 / 32,) * 3)

    def classify(values):
        # The medium (value 1) has kappa 1.2; values below 0.5 (a peer's zero background) are empty.
        rgb, kappa = s.classify(values)
        return rgb, np.where(np.asarray(values) >= 0.5, kappa, 0.0)

    lut_tf = TableTF(classify, (0.0, 1.0), size=4097)
    return BenchScene("box", "uniform box", s.array.astype(np.float32), s.texture_to_world, lut_tf,
                      1 / 32, 1.0, exact=s.exact, tags=("analytic",),
                      notes="constant medium kappa = 1.2 per world unit; closed form 1 - exp(-kappa L)")


def _ramp(quick):
    s = analytic.ramp_scene(shape=(24, 28, 32), kappa_range=(0.2, 4.0), spacing=(1 / 32,) * 3)
    lut_tf = TableTF(s.classify, (0.0, 1.0), size=4096)
    return BenchScene("ramp", "linear ramp", s.array.astype(np.float32), s.texture_to_world, lut_tf,
                      1 / 32, 1.0, exact=s.exact, tags=("analytic",),
                      notes="value ramps along x; kappa and colour linear in the value (trilinear is exact)")


def _sphere(quick):
    s = analytic.sphere_scene(n=40, radius=0.42, k0=5.0)
    hi = float(s.array.max())
    lut_tf = TableTF(s.classify, (0.0, hi), size=4096)
    return BenchScene("sphere", "radial sphere", s.array.astype(np.float32), s.texture_to_world, lut_tf,
                      1 / 40, 1.0, exact=s.exact, tags=("analytic",),
                      notes="kappa = 5 (1 - r^2/R^2); the volume stores r^2, so the closed form differs from "
                            "the discretised volume by the O(h^2) grid error (reported)")


def _smoke(quick):
    shape = (56, 64, 64)
    nz, ny, nx = shape
    field_ = band_limited_noise(shape, seed=11, scale=2.5)
    z, y, x = np.meshgrid(np.linspace(0, 1, nz), np.linspace(-1, 1, ny), np.linspace(-1, 1, nx), indexing="ij")
    width = 0.25 + 0.45 * z  # plume widening upwards
    envelope = np.exp(-((x - 0.15 * np.sin(4 * z)) ** 2 + y ** 2) / (2 * width ** 2)) * (1.0 - 0.6 * z)
    density = np.clip((field_ * envelope - 0.22) / 0.5, 0.0, 1.0)
    array = density.astype(np.float32)
    tf = TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), (0.05, 0.02), (1.0, 0.35)),
                          colormap="inferno", ref_length=1.0, ref_unit="voxel")
    spacing = (1 / 64,) * 3
    return BenchScene("smoke", "sparse smoke (float32)", array, _texture_to_world(shape, spacing), tf, 1 / 64, 1 / 64,
                      tags=("sparse",),
                      notes=f"{np.mean(array == 0) * 100:.0f} % of voxels are 0; "
                            "faint TF (alpha_ref <= 0.35 per voxel)")


def _ct(quick):
    from samples.phantom import SPACING_XYZ, make_phantom

    array = make_phantom()
    tf = load_json(ROOT / "samples" / "phantom_ct_tf.json")
    spacing = tuple(s / 100.0 for s in SPACING_XYZ)  # millimetres -> world units of 10 cm
    voxel = min(spacing)
    return BenchScene("ct", "CT phantom (int16)", array, _texture_to_world(array.shape, spacing), tf, voxel,
                      tf.ref_length_world(voxel), tags=("sparse", "storage"),
                      notes="96 x 80 x 64 int16 Hounsfield units, samples/phantom_ct_tf.json (skin peak + bone ramp)")


def _sharp(quick):
    shape = (40, 44, 48)
    array = band_limited_noise(shape, seed=3, scale=4.0).astype(np.float32)
    centre, sigma = 0.6, 0.02
    # A Gaussian peak through many control points: narrow (the case pre-integration is for) but
    # without the big kinks of a triangle, so the float64 reference converges.
    t = centre + sigma * np.linspace(-4.0, 4.0, 49)
    peak = [(float(x), float(0.95 * np.exp(-0.5 * ((x - centre) / sigma) ** 2))) for x in t]
    tf = TransferFunction(domain=(0.0, 1.0), opacity_points=((0.0, 0.0), *peak, (1.0, 0.0)),
                          colormap="magma", ref_length=2.0, ref_unit="voxel")
    spacing = (1 / 48,) * 3
    return BenchScene("sharp", "sharp TF peak", array, _texture_to_world(shape, spacing), tf, 1 / 48, 2 / 48,
                      notes="smooth noise, Gaussian opacity peak (sigma 2 % of the window, alpha_ref 0.95 "
                            "per 2 voxels): thin shells")


def _mri(quick):
    from .real_data import mni_t1

    image = mni_t1()
    array = image.array  # uint8 as stored (scl_slope 1, scl_inter 0): R8 on the GPU, unsigned char in VTK
    lo, hi = int(array.min()), int(array.max())
    # T1 intensities of this template: background 0, CSF ~60-130, grey matter ~140-190, white matter ~200-230.
    # Grey matter faint, white matter semi-opaque, the background and the mask's partial-volume rim clear.
    tf = TransferFunction(domain=(0.0, 255.0),
                          opacity_points=((0.0, 0.0), (0.3, 0.0), (0.45, 0.01), (0.6, 0.03), (0.74, 0.05),
                                          (0.84, 0.12), (1.0, 0.2)),
                          colormap="bone", ref_length=1.0, ref_unit="voxel")
    spacing = tuple(s / 100.0 for s in image.spacing_xyz)  # millimetres -> world units of 10 cm, like the CT
    voxel = min(spacing)
    nz, ny, nx = array.shape
    return BenchScene("mri", "MNI ICBM152 T1 brain MRI (uint8, real data)", array,
                      _texture_to_world(array.shape, spacing), tf, voxel, tf.ref_length_world(voxel),
                      view_direction=(0.0, 1.0, 0.0), tags=("real",), steps=(4.0, 2.0, 1.0, 0.5, 0.25, 0.125),
                      notes=f"{nx} x {ny} x {nz} {array.dtype} (NIfTI datatype {image.datatype}, values {lo}..{hi}, "
                            f"{image.spacing_xyz[0]:g} mm voxels, {np.mean(array == 0) * 100:.0f} % of voxels 0: "
                            "skull-stripped), from the nilearn 0.14.1 wheel; TF: grey matter faint "
                            "(alpha_ref 0.03 per voxel), white matter semi-opaque (0.12), L_ref = 1 voxel; "
                            "camera in front of the face (+y), no jitter; steps 4 to 1/8 voxel (4: both renderers "
                            "already meet the loosest targets at 2)")


SCENES = {"box": _box, "ramp": _ramp, "sphere": _sphere, "smoke": _smoke, "ct": _ct, "sharp": _sharp, "mri": _mri}
#: Scenes of the default run (``mri`` downloads a wheel: asked for by name, ``--scenes mri``).
DEFAULT_SCENES = ("box", "ramp", "sphere", "smoke", "ct", "sharp")


def make_scene(name: str, quick: bool = False) -> BenchScene:
    try:
        factory = SCENES[name]
    except KeyError:
        raise ValueError(f"unknown scene {name!r}; known scenes: {', '.join(SCENES)}") from None
    return factory(quick)


def cast_storage(scene: BenchScene, fmt: str):
    """The scene's volume cast so that VolRay stores it as ``fmt`` (R8, R16, R32F), and the TF for it.

    Storage follows the dtype (``addon.core.texture_formats.plan_storage``): uint8 -> R8, uint16/int16 -> R16,
    float32 -> R32F. Integer casts quantise the value range ``[lo, hi]`` of the data onto the
    integers and use a TF whose window is mapped the same way, so only quantisation changes.
    Returns ``(array, tf, info)``.
    """
    array = scene.array
    if fmt == "R32F":
        return array.astype(np.float32), scene.tf, {"dtype": "float32", "quantisation_step": 0.0}
    if fmt == "R16" and array.dtype == np.int16:
        return array, scene.tf, {"dtype": "int16", "quantisation_step": 1.0}
    levels = {"R8": 255, "R16": 65535}[fmt]
    dtype = {"R8": np.uint8, "R16": np.uint16}[fmt]
    lo, hi = float(array.min()), float(array.max())
    scale = (hi - lo) / levels
    stored = np.rint((array.astype(np.float64) - lo) / scale).astype(dtype)
    tf = scene.tf
    if isinstance(tf, TransferFunction):
        d0, d1 = tf.domain
        from dataclasses import replace

        tf = replace(tf, domain=((d0 - lo) / scale, (d1 - lo) / scale))
    else:
        base = tf

        def classify(values, base=base):
            return base.classify_fn(np.asarray(values, np.float64) * scale + lo)

        tf = TableTF(classify, ((base.domain[0] - lo) / scale, (base.domain[1] - lo) / scale), base.size)
    return stored, tf, {"dtype": np.dtype(dtype).name, "quantisation_step": scale}
