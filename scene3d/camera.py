"""Pinhole camera intrinsics in the OpenCV convention.

Camera frame: x right, y down, z forward, metres. Pixel (u, v) is column u,
row v, and its centre sits at the integer coordinate (u, v): a point at
``(x, y, z)`` projects to ``u = fx * x / z + cx``, ``v = fy * y / z + cy``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics: focal lengths and principal point in pixels, image size."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K (float64)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def padded(self, pad_px: int) -> Intrinsics:
        """The same camera on a canvas grown by ``pad_px`` pixels on every side."""
        return self.window(-pad_px, -pad_px, self.width + 2 * pad_px, self.height + 2 * pad_px)

    def window(self, x0_px: int, y0_px: int, width: int, height: int) -> Intrinsics:
        """The same camera on a ``width`` x ``height`` canvas whose top-left pixel is this
        image's pixel (x0, y0); the canvas may reach beyond the image."""
        return Intrinsics(self.fx, self.fy, self.cx - x0_px, self.cy - y0_px, width, height)

    def pixel_rays(self, offset_px: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """Ray directions with z = 1 through every pixel centre, shape (H, W, 3), float64.

        ``offset_px`` = (du, dv) moves every ray to (u + du, v + dv), e.g. for supersampling.
        """
        u, v = np.meshgrid(np.arange(self.width) + offset_px[0], np.arange(self.height) + offset_px[1])
        return np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones(u.shape)], axis=-1)

    def rays_through(self, pixels_uv: np.ndarray) -> np.ndarray:
        """Ray directions (N, 3) with z = 1 through pixel positions (N, 2) (u = column, pixel
        centres at integers), float64."""
        uv = np.asarray(pixels_uv, dtype=np.float64)
        return np.stack(
            [(uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy, np.ones(len(uv))], axis=1
        )

    def backproject(self, depth_m: np.ndarray) -> np.ndarray:
        """Camera-frame points (H, W, 3) in metres from a z-depth image (H, W) in metres."""
        return self.pixel_rays() * depth_m[..., None]

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N, 2) as (u, v) of camera-frame points (N, 3) with z > 0."""
        points_m = np.asarray(points_m, dtype=np.float64)
        z = points_m[:, 2]
        return np.stack(
            [self.fx * points_m[:, 0] / z + self.cx, self.fy * points_m[:, 1] / z + self.cy],
            axis=1,
        )


NYU_INTRINSICS = Intrinsics(518.86, 519.47, 325.58, 253.74, 640, 480)
"""The NYU Depth v2 colour camera (a Kinect v1, depth registered to it) at 640x480: the built-in
scenes' and the procedural rooms' camera."""
