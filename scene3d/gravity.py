"""A scene's gravity: known, or estimated from its planes, and refined on its level planes.

Gravity is a unit vector in the camera frame (OpenCV) pointing down.
"""

from __future__ import annotations

import numpy as np

from scene3d.geometry_records import Gravity, Plane, PlaneParams
from scene3d.plane_fitting import angle_deg, fit_plane, level_planes
from scene3d.point_cloud import SceneCloud
from scene3d.scene import Scene


def _gravity_prior(plane: Plane, params: PlaneParams) -> float:
    """How plausible a plane's normal (facing the camera) is as "up", by the camera pose it
    implies: 1 for a camera pitched between ``max_pitch_up_deg`` up and ``level_pitch_deg``
    down and rolled less than ``max_roll_deg``; falling linearly to ``steep_prior`` for a
    camera looking straight down (a desk seen from above), where a plane farther than
    ``steep_max_distance_m`` from a camera pitched down more than ``steep_pitch_deg`` is no
    candidate (it is a wall the camera faces); to 0 at 15 degrees more pitch up or down (past
    the vertical) or 30 more roll."""
    normal = plane.normal
    pitch = float(np.degrees(np.arctan2(-normal[2], -normal[1])))  # down is positive
    roll = float(np.degrees(np.arcsin(np.clip(abs(normal[0]), 0.0, 1.0))))
    roll_prior = float(np.clip((params.max_roll_deg + 30.0 - roll) / 30.0, 0.0, 1.0))
    if pitch < -params.max_pitch_up_deg:
        return roll_prior * float(np.clip((params.max_pitch_up_deg + 15.0 + pitch) / 15.0, 0.0, 1.0))
    if pitch <= params.level_pitch_deg:
        return roll_prior
    if pitch > 105.0 or (pitch > params.steep_pitch_deg and plane.offset_m > params.steep_max_distance_m):
        return 0.0
    if pitch > 90.0:
        return roll_prior * params.steep_prior * (105.0 - pitch) / 15.0
    steep = (pitch - params.level_pitch_deg) / (90.0 - params.level_pitch_deg)
    return roll_prior * (1.0 - (1.0 - params.steep_prior) * steep)


def estimate_gravity(scene: Scene, planes: list[Plane], params: PlaneParams = PlaneParams()) -> Gravity:
    """The scene's gravity: known if the scene has it, else from the plane normals.

    Without known gravity every plane is a candidate for "up" (its normal facing the camera),
    over the whole sphere of directions: each scores its support times a prior on the camera
    pose it implies (see ``_gravity_prior``), the best fixes "up", and every plane within
    ``parallel_tolerance_deg`` of it refines the direction by a support-weighted mean; the
    confidence is the share of the candidates' score that agrees with it. With no candidate
    the camera's +y axis is returned with confidence 0.
    """
    if scene.gravity is not None:
        return Gravity(np.asarray(scene.gravity, dtype=np.float64), "known", 1.0)
    camera_up = np.array([0.0, -1.0, 0.0])
    scores = [p.support * _gravity_prior(p, params) for p in planes]
    if not planes or max(scores) <= 0:
        return Gravity(-camera_up, "camera-prior", 0.0)
    best = planes[int(np.argmax(scores))]
    agreeing = [
        (p, score)
        for p, score in zip(planes, scores, strict=True)
        if angle_deg(p.normal, best.normal) <= params.parallel_tolerance_deg
    ]
    up = sum(p.support * p.normal for p, _ in agreeing)
    up = up / np.linalg.norm(up)
    confidence = sum(score for _, score in agreeing) / sum(scores)
    return Gravity(-up, "planes", float(confidence))


def refine_gravity(cloud: SceneCloud, gravity: Gravity, params: PlaneParams = PlaneParams()) -> Gravity:
    """Gravity refined on the level surfaces it reveals (floor, tables).

    Each of the ``gravity_refine_planes`` best-supported level planes under the current
    "up" is refitted by least squares on its upward-facing points (every third pixel), and
    "up" becomes their point-weighted mean normal; twice. An estimated gravity takes the
    result. A known gravity (an accelerometer, SUN RGB-D's Rtilt) is often a few degrees
    off the scene's own floor: it takes the result if the two agree within
    ``known_refine_deg``, and keeps its value otherwise; the value it came with is kept in
    ``Gravity.given_down`` either way. The camera prior is returned unchanged.
    """
    if gravity.source == "camera-prior":
        return gravity
    refined = _refit_up(cloud, -gravity.down, params)
    if gravity.source == "planes":
        return Gravity(-refined, gravity.source, gravity.confidence)
    if angle_deg(refined, -gravity.down) <= params.known_refine_deg:
        return Gravity(-refined, "known, refined on the level planes", 1.0, gravity.down)
    return Gravity(gravity.down, "known (the level planes disagree)", 1.0, gravity.down)


def _refit_up(cloud: SceneCloud, up: np.ndarray, params: PlaneParams) -> np.ndarray:
    """ "up" refitted on the largest level planes under it (see refine_gravity)."""
    points = cloud.points_m[::3, ::3]
    for _ in range(2):
        facing = cloud.usable[::3, ::3] & (
            cloud.normals[::3, ::3] @ up >= np.cos(np.radians(params.normal_tolerance_deg))
        )
        candidates = points[facing]
        total = np.zeros(3)
        for plane in level_planes(cloud, up, params)[: params.gravity_refine_planes]:
            band = max(0.01, 2.5 * plane.sigma_m)
            members = candidates[np.abs(candidates @ up + plane.offset_m) < band]
            if len(members) >= params.min_plane_voxels:
                normal, _ = fit_plane(members)
                total += len(members) * (normal if normal @ up > 0 else -normal)
        if not np.any(total):
            break
        up = total / np.linalg.norm(total)
    return up
