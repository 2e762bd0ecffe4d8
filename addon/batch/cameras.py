"""The generated cameras of ``volray render --camera``: fixed views and the orbit (pure: numpy, no bpy).

Every camera looks at the centre of the volume's box and frames its bounding sphere; an orbit's camera depends
on the frame number only, so any frame can be rendered by any worker.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.camera import look_at, perspective_matrix

__all__ = ["CAMERA_VIEWS", "DEFAULT_FOV", "FRAME_FILL", "ORBIT_ELEVATION", "CameraPose", "CameraSpec",
           "bounding_sphere", "box_corners", "camera_for_frame"]

#: Fixed views: direction from the volume's centre to the camera, and the camera's up vector (Blender: Z up,
#: the front view looks along +Y, like the numpad views).
CAMERA_VIEWS = {
    "front": ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    "back": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "right": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "left": ((-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "top": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "bottom": ((0.0, 0.0, -1.0), (0.0, -1.0, 0.0)),
    "iso": ((1.0, -1.0, 1.0), (0.0, 0.0, 1.0)),
}
#: Vertical field of view of the generated cameras (radians): about a 50 mm lens on a 24 mm high sensor.
DEFAULT_FOV = 2.0 * math.atan(12.0 / 50.0)
#: Orbit elevation above the volume's horizontal mid-plane (radians).
ORBIT_ELEVATION = math.radians(20.0)
#: The volume's bounding sphere fills this share of the smaller image side.
FRAME_FILL = 0.9


@dataclass(frozen=True)
class CameraSpec:
    """A generated camera: ``kind`` is ``'orbit'`` (``orbit_frames`` per turn) or a name in ``CAMERA_VIEWS``."""

    kind: str
    orbit_frames: int = 0

    def __str__(self):
        return f"orbit:{self.orbit_frames}" if self.kind == "orbit" else self.kind


def bounding_sphere(corners) -> tuple[np.ndarray, float]:
    """Centre and radius of the sphere around a box's world corners (``[8, 3]``)."""
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 3)
    centre = 0.5 * (corners.min(axis=0) + corners.max(axis=0))
    return centre, float(np.linalg.norm(corners - centre, axis=1).max())


def box_corners(texture_to_world) -> np.ndarray:
    """World positions of the texture box ``[0, 1]^3``'s 8 corners."""
    unit = np.array([[x, y, z, 1.0] for z in (0.0, 1.0) for y in (0.0, 1.0) for x in (0.0, 1.0)])
    return (unit @ np.asarray(texture_to_world, dtype=np.float64).T)[:, :3]


@dataclass(frozen=True)
class CameraPose:
    """A generated camera: matrices for the renderers and what a Blender camera object needs.

    ``fov_y`` is the full vertical angle (the Blender camera uses ``sensor_fit='VERTICAL'``), ``eye`` the
    position, ``view`` world -> eye, ``projection`` eye -> clip (docs/CONVENTIONS.md).
    """

    view: np.ndarray
    projection: np.ndarray
    eye: np.ndarray
    fov_y: float
    near: float
    far: float

    @property
    def camera_to_world(self) -> np.ndarray:
        return np.linalg.inv(self.view)


def camera_for_frame(spec: CameraSpec, frame: int, base_frame: int, corners, width: int, height: int,
                     fov_y: float = DEFAULT_FOV) -> CameraPose:
    """The camera of ``frame``: every view looks at the centre of the volume's box and frames its bounding sphere.

    ``orbit:N`` turns counter-clockwise seen from above, ``2 pi (frame - base_frame) / N`` from the front view
    at ``base_frame``, 20 degrees above the horizontal mid-plane; so frame ``base_frame + N`` equals frame
    ``base_frame`` and any frame's camera is independent of the range being rendered.

    >>> corners = box_corners(np.diag([2.0, 2.0, 2.0, 1.0]))
    >>> pose = camera_for_frame(CameraSpec("front"), 1, 1, corners, 64, 64)
    >>> centre = pose.view @ [1.0, 1.0, 1.0, 1.0]
    >>> bool(abs(centre[0]) < 1e-9 and abs(centre[1]) < 1e-9 and centre[2] < 0)
    True
    >>> a = camera_for_frame(CameraSpec("orbit", 4), 2, 1, corners, 64, 64).eye
    >>> [round(float(x), 6) + 0.0 for x in (a - 1.0) / np.linalg.norm(a - 1.0)]  # a quarter turn: seen from +x
    [0.939693, 0.0, 0.34202]
    """
    centre, radius = bounding_sphere(corners)
    radius = max(radius, 1e-9)
    aspect = width / height
    fov_x = 2.0 * math.atan(math.tan(fov_y / 2.0) * aspect)
    half_angle = min(fov_y, fov_x) / 2.0
    distance = radius / math.sin(half_angle) / FRAME_FILL
    if spec.kind == "orbit":
        angle = 2.0 * math.pi * (int(frame) - int(base_frame)) / spec.orbit_frames
        # Front view (from -y) at angle 0, counter-clockwise seen from +z.
        direction = np.array([math.sin(angle) * math.cos(ORBIT_ELEVATION), -math.cos(angle) * math.cos(ORBIT_ELEVATION),
                              math.sin(ORBIT_ELEVATION)])
        up = np.array([0.0, 0.0, 1.0])
    else:
        direction, up = (np.asarray(v, dtype=np.float64) for v in CAMERA_VIEWS[spec.kind])
        direction = direction / np.linalg.norm(direction)
    eye = centre + distance * direction
    near = max(distance - radius * 1.5, distance * 1e-3)
    far = distance + radius * 1.5
    view = look_at(eye, centre, up)
    projection = perspective_matrix(fov_y, aspect, near, far)
    return CameraPose(view, projection, eye, fov_y, near, far)
