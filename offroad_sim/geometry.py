"""Camera geometry shared by the simulator and the traversability step.

Conventions:
    * Pixels: row ``i`` down, column ``j`` right, pixel centres at ``(j + 0.5, i + 0.5)``.
    * Camera frame (OpenCV): x right, y down, z along the optical axis.
    * Vehicle frame: origin on the ground under the rear axle centre, x forward, y left, z up [m].
    * Depth images hold planar z-depth in metres (what ``mujoco.Renderer`` returns), not range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class CameraSpec:
    """A pinhole camera fixed to the vehicle.

    Attributes:
        width: image width [px].
        height: image height [px].
        fovy_deg: vertical field of view [deg].
        height_m: lens height above the vehicle-frame origin (the ground) [m].
        forward_m: lens position ahead of the rear axle [m].
        pitch_deg: downward pitch of the optical axis [deg] (positive looks down).
    """

    width: int = 128
    height: int = 128
    fovy_deg: float = 60.0
    height_m: float = 1.6
    forward_m: float = 1.2
    pitch_deg: float = 12.0

    @property
    def focal_px(self) -> float:
        """Focal length [px] (square pixels)."""
        return (self.height / 2.0) / math.tan(math.radians(self.fovy_deg) / 2.0)

    @property
    def fovx_deg(self) -> float:
        """Horizontal field of view [deg]."""
        return math.degrees(2.0 * math.atan((self.width / 2.0) / self.focal_px))

    @cached_property
    def rays_camera(self) -> np.ndarray:
        """Per-pixel ray directions in the camera frame with unit z, shape (H, W, 3)."""
        f = self.focal_px
        j = (np.arange(self.width) + 0.5 - self.width / 2.0) / f
        i = (np.arange(self.height) + 0.5 - self.height / 2.0) / f
        x, y = np.meshgrid(j, i)
        return np.stack([x, y, np.ones_like(x)], axis=-1)

    @cached_property
    def rays_vehicle(self) -> np.ndarray:
        """Per-pixel ray directions in the vehicle frame (x fwd, y left, z up), (H, W, 3)."""
        return camera_to_vehicle_dirs(self.rays_camera, self.pitch_deg)

    @property
    def origin_vehicle(self) -> np.ndarray:
        """Lens position in the vehicle frame [m]."""
        return np.array([self.forward_m, 0.0, self.height_m])

    def backproject(self, depth: np.ndarray) -> np.ndarray:
        """Points in the vehicle frame [m] for a planar depth image (H, W) -> (H, W, 3)."""
        return self.origin_vehicle + self.rays_vehicle * depth[..., None]

    def ground_points(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Intersects pixel rays with the flat ground plane z = 0 (vehicle frame).

        Args:
            rows, cols: pixel coordinates (float allowed, pixel centres at +0.5).

        Returns:
            (N, 3) points [m]; NaN for rays that do not hit the ground ahead.
        """
        f = self.focal_px
        rays = np.stack(
            [
                (np.asarray(cols, float) - self.width / 2.0) / f,
                (np.asarray(rows, float) - self.height / 2.0) / f,
                np.ones(np.shape(rows)),
            ],
            axis=-1,
        )
        dirs = camera_to_vehicle_dirs(rays, self.pitch_deg)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(dirs[..., 2] < -1e-6, -self.height_m / dirs[..., 2], np.nan)
        return self.origin_vehicle + dirs * t[..., None]


def camera_to_vehicle_dirs(rays: np.ndarray, pitch_deg: float) -> np.ndarray:
    """Rotates camera-frame (OpenCV) vectors into the vehicle frame for a camera pitched down."""
    p = math.radians(pitch_deg)
    xc, yc, zc = rays[..., 0], rays[..., 1], rays[..., 2]
    fwd = zc * math.cos(p) - yc * math.sin(p)
    left = -xc
    up = -yc * math.cos(p) - zc * math.sin(p)
    return np.stack([fwd, left, up], axis=-1)
