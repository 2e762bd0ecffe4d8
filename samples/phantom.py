"""A small CT-like head phantom, made in numpy (no downloads), written as NRRD (.nhdr + .raw.gz).

Values are Hounsfield units in int16: air -1000, skin and soft tissue ~40, skull ~1000 with a
denser outer table, brain ~30, ventricles ~0. Edges are smoothed over about one voxel so that
sampling at half a voxel is meaningful. The shape is deliberately asymmetric (x != y != z,
an off-centre "eye socket" notch) so that axis-order mistakes are visible in renders.

    python -m samples.phantom out/samples      # writes phantom_ct.nhdr and phantom_ct.raw.gz
"""

from __future__ import annotations

import gzip
import sys
from pathlib import Path

import numpy as np

SHAPE_XYZ = (96, 80, 64)
SPACING_XYZ = (1.0, 1.0, 1.25)  # millimetres


def _ellipsoid_distance(x, y, z, centre, radii):
    """Signed distance (approx., in voxels) to an ellipsoid surface: negative inside."""
    r = np.sqrt(((x - centre[0]) / radii[0]) ** 2 + ((y - centre[1]) / radii[1]) ** 2
                + ((z - centre[2]) / radii[2]) ** 2)
    return (r - 1.0) * min(radii)


def _smooth_inside(distance):
    """Soft indicator of 'inside' with a ~1 voxel wide edge."""
    return 0.5 * (1.0 - np.tanh(distance / 0.7))


def make_phantom(seed: int = 7) -> np.ndarray:
    """Phantom array indexed [z, y, x], int16 Hounsfield units."""
    nx, ny, nz = SHAPE_XYZ
    z, y, x = np.meshgrid(np.arange(nz, dtype=np.float64), np.arange(ny, dtype=np.float64),
                          np.arange(nx, dtype=np.float64), indexing="ij")
    # Physical coordinates (mm) so the anisotropic z spacing gives a round head in space.
    zs = z * SPACING_XYZ[2]
    c = (47.0, 39.0, 40.0)
    head = _smooth_inside(_ellipsoid_distance(x, y, zs, c, (40.0, 34.0, 36.0)))
    skull_outer = _smooth_inside(_ellipsoid_distance(x, y, zs, c, (37.0, 31.0, 33.0)))
    skull_inner = _smooth_inside(_ellipsoid_distance(x, y, zs, c, (33.0, 27.0, 29.0)))
    ventricle_l = _smooth_inside(_ellipsoid_distance(x, y, zs, (40.0, 40.0, 42.0), (4.0, 9.0, 6.0)))
    ventricle_r = _smooth_inside(_ellipsoid_distance(x, y, zs, (54.0, 40.0, 42.0), (4.0, 9.0, 6.0)))
    notch = _smooth_inside(_ellipsoid_distance(x, y, zs, (70.0, 12.0, 44.0), (9.0, 9.0, 7.0)))
    hu = -1000.0 + 1040.0 * head
    hu += (1000.0 - 40.0) * (skull_outer - skull_inner)
    hu += (30.0 - 40.0) * skull_inner
    hu += (0.0 - 30.0) * np.clip(ventricle_l + ventricle_r, 0.0, 1.0)
    hu = hu * (1.0 - notch) + -1000.0 * notch
    rng = np.random.default_rng(seed)
    hu += rng.normal(0.0, 6.0, hu.shape) * head
    return np.clip(np.rint(hu), -1024, 3071).astype(np.int16)


def write_nrrd(folder: Path, name: str, array: np.ndarray, spacing_xyz) -> Path:
    """Write a detached NRRD header and a gzip data file; returns the header path."""
    folder.mkdir(parents=True, exist_ok=True)
    data_name = f"{name}.raw.gz"
    with gzip.open(folder / data_name, "wb", compresslevel=6) as f:
        f.write(np.ascontiguousarray(array.astype("<i2")).tobytes())
    nz, ny, nx = array.shape
    header = "\n".join([
        "NRRD0004",
        "# VolRay CT-like head phantom (samples/phantom.py), Hounsfield units",
        "type: short",
        "dimension: 3",
        f"sizes: {nx} {ny} {nz}",
        f"spacings: {spacing_xyz[0]} {spacing_xyz[1]} {spacing_xyz[2]}",
        "endian: little",
        "encoding: gzip",
        f"data file: {data_name}",
        "",
    ])
    path = folder / f"{name}.nhdr"
    path.write_text(header, encoding="ascii")
    return path


def ensure_phantom(folder: Path) -> Path:
    """Header path of the phantom in ``folder``, written if missing (deterministic content)."""
    path = Path(folder) / "phantom_ct.nhdr"
    if not path.exists() or not (Path(folder) / "phantom_ct.raw.gz").exists():
        write_nrrd(Path(folder), "phantom_ct", make_phantom(), SPACING_XYZ)
    return path


if __name__ == "__main__":
    print(ensure_phantom(Path(sys.argv[1] if len(sys.argv) > 1 else "out/samples")))
