"""The pinhole camera of the rasterizer, with Mitsuba's ``perspective`` conventions.

Camera space is Mitsuba's sensor-local frame: +z looks forward, +y is up and
+x points to the *left* of the image (so that the frame is right-handed with
``look_at``). A camera-space point (x, y, z), z > 0, lands on the raster
position (pixel units, origin at the top-left corner of the image, pixel
centres at half integers)::

    px = W/2 - f x / z,     py = H/2 - f y / z,     f = W / (2 tan(fov_x / 2))

which is what ``sensor.sample_ray`` inverts (checked in the tests).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mitsuba_shade.errors import InputError


@dataclass
class Camera:
    """A perspective camera.

    Attributes
    ----------
    to_world : (4, 4) float64, camera-to-world matrix (Mitsuba's sensor ``to_world``)
    fov_x : float, horizontal field of view in degrees, 0 < fov_x < 180
    width, height : int, image size in pixels
    near, far : float, clip distances along the view axis, 0 < near < far
    """

    to_world: np.ndarray
    fov_x: float
    width: int
    height: int
    near: float = 1e-2
    far: float = 1e4

    def __post_init__(self):
        self.to_world = np.asarray(self.to_world, dtype=np.float64).reshape(4, 4)
        if not np.all(np.isfinite(self.to_world)):
            raise InputError("camera to_world has NaN or Inf entries")
        if not 0 < self.fov_x < 180:
            raise InputError(f"camera fov must be in (0, 180) degrees, got {self.fov_x}")
        if self.width < 1 or self.height < 1:
            raise InputError(f"camera image size must be positive, got {self.width}x{self.height}")
        if not 0 < self.near < self.far:
            raise InputError(f"camera clip distances need 0 < near < far, got near={self.near}, far={self.far}")

    @classmethod
    def look_at(cls, origin, target, up, fov_x: float, width: int, height: int, near=1e-2, far=1e4) -> "Camera":
        """A camera at ``origin`` looking at ``target`` (Mitsuba's ``look_at`` frame)."""
        origin, target, up = (np.asarray(v, dtype=np.float64) for v in (origin, target, up))
        forward = target - origin
        if np.linalg.norm(forward) == 0:
            raise InputError("camera origin and target coincide")
        forward /= np.linalg.norm(forward)
        left = np.cross(up, forward)
        if np.linalg.norm(left) == 0:
            raise InputError("camera up vector is parallel to the view direction")
        left /= np.linalg.norm(left)
        new_up = np.cross(forward, left)
        matrix = np.eye(4)
        matrix[:3, 0], matrix[:3, 1], matrix[:3, 2], matrix[:3, 3] = left, new_up, forward, origin
        return cls(matrix, fov_x, width, height, near, far)

    @property
    def origin(self) -> np.ndarray:
        """(3,) float64, the eye position in world space."""
        return self.to_world[:3, 3].copy()

    @property
    def world_to_camera(self) -> np.ndarray:
        """(4, 4) float64, the inverse of ``to_world``."""
        return np.linalg.inv(self.to_world)

    @property
    def focal_pixels(self) -> float:
        """f = W / (2 tan(fov_x / 2)): pixels per unit of x/z."""
        return self.width / (2.0 * math.tan(math.radians(self.fov_x) / 2.0))

    def scaled(self, factor: int) -> "Camera":
        """The same view at ``factor`` times the resolution (supersampling)."""
        return Camera(self.to_world, self.fov_x, self.width * factor, self.height * factor, self.near, self.far)
