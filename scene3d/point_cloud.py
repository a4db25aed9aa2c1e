"""A scene's per-pixel geometry: back-projected points and their surface normals.

Conventions: camera frame (OpenCV), metres (see scene3d.geometry_records).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from scene3d.scene import Scene


def scene_points(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame points (H, W, 3) of every pixel and the boolean (H, W) mask of those with a reading."""
    return scene.intrinsics.backproject(scene.depth_m.astype(np.float64)), scene.valid_depth


@dataclass(frozen=True, eq=False)
class SceneCloud:
    """A scene's per-pixel geometry, computed once and shared by the geometry functions.

    Attributes:
        points_m: camera-frame points (H, W, 3), metres (zero where there is no reading).
        usable: boolean (H, W), pixels with a depth reading.
        normals: unit camera-facing surface normals (H, W, 3), zero where unknown.
    """

    points_m: np.ndarray
    usable: np.ndarray
    normals: np.ndarray


def scene_cloud(scene: Scene, normal_stride_px: int = 2) -> SceneCloud:
    """Back-projected points, their usable mask and pixel normals of ``scene``.

    Normals are estimated on every ``normal_stride_px``-th pixel (with the step and
    window scaled to match) and copied to the pixels between, where usable: a quarter
    of the work, and the normals are window averages anyway.
    """
    points, usable = scene_points(scene)
    s = normal_stride_px
    coarse = pixel_normals(
        points[::s, ::s], usable[::s, ::s], step_px=max(1, 5 // s), smooth_px=max(3, 11 // s)
    )
    rows, cols = usable.shape
    normals = np.repeat(np.repeat(coarse, s, axis=0), s, axis=1)[:rows, :cols]
    return SceneCloud(points, usable, np.where(usable[..., None], normals, 0.0))


DISCONTINUITY_SHARE = 0.1
"""A depth change of more than this share of the depth between two nearby pixels is a
discontinuity: no surface normal is taken across it."""


def _one_sided_difference(points_m: np.ndarray, step_px: int, axis: int) -> np.ndarray:
    """Point differences ``step_px`` apart along an image axis, taken on the side whose
    depth changes least, so a difference never spans a depth discontinuity if one side
    stays on the surface. NaN where neither side has a reading, or where both cross a
    discontinuity (see DISCONTINUITY_SHARE: readings through holes in a glossy table
    top, say, of what lies beyond it)."""
    s = step_px
    forward = np.full(points_m.shape, np.nan)
    backward = np.full(points_m.shape, np.nan)
    if axis == 1:
        forward[:, :-s] = points_m[:, s:] - points_m[:, :-s]
        backward[:, s:] = points_m[:, s:] - points_m[:, :-s]
    else:
        forward[:-s] = points_m[s:] - points_m[:-s]
        backward[s:] = points_m[s:] - points_m[:-s]
    use_backward = np.isnan(forward[..., 2]) | (np.abs(backward[..., 2]) < np.abs(forward[..., 2]))
    chosen = np.where(use_backward[..., None], backward, forward)
    with np.errstate(invalid="ignore"):
        across = np.abs(chosen[..., 2]) > DISCONTINUITY_SHARE * points_m[..., 2]
    chosen[across] = np.nan
    return chosen


def pixel_normals(
    points_m: np.ndarray, usable: np.ndarray, step_px: int = 5, smooth_px: int = 11
) -> np.ndarray:
    """Unit surface normals (H, W, 3) of an organised point image, zero where unknown.

    One-sided differences ``step_px`` pixels apart in u and v (the side that stays on
    the surface, see ``_one_sided_difference``) give a raw normal per pixel; these are
    averaged over ``smooth_px`` square windows against sensor noise. Normals face the
    camera.
    """
    points = np.where(usable[..., None], points_m, np.nan)
    raw = np.cross(_one_sided_difference(points, step_px, 1), _one_sided_difference(points, step_px, 0))
    raw *= np.where(np.sum(raw * points_m, axis=-1, keepdims=True) > 0, -1.0, 1.0)
    length = np.linalg.norm(raw, axis=-1, keepdims=True)
    known = np.isfinite(length[..., 0]) & (length[..., 0] > 0) & usable
    unit = np.where(known[..., None], raw / np.where(known[..., None], length, 1.0), 0.0)
    summed = cv2.blur(unit.astype(np.float32), (smooth_px, smooth_px)).astype(np.float64)
    length = np.linalg.norm(summed, axis=-1, keepdims=True)
    return np.divide(summed, length, out=np.zeros_like(summed), where=(length > 0.3) & known[..., None])
