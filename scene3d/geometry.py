"""Point clouds, gravity and support surfaces of a Scene.

Conventions: camera frame (OpenCV), metres. A plane is ``n . x + d = 0`` with
``n`` the unit normal pointing up (against gravity), so ``n . x + d`` is the
signed height of point ``x`` above the plane. Gravity is a unit vector in the
camera frame pointing down.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cached_property

import cv2
import numpy as np
import shapely
import shapely.affinity
from scipy import ndimage, signal
from scipy.spatial import cKDTree
from shapely.geometry import Polygon

from scene3d.camera import Intrinsics
from scene3d.errors import InputError
from scene3d.scene import Scene
from scene3d.sensor import reading_tolerance_m, robust_sigma

SUPPORT_LABELS = ("counter", "table", "desk", "shelves")
"""Semantic classes that may carry objects: the RSS 2017 paper's counter, table and desk,
and (ours) NYU's shelves."""


@dataclass(frozen=True)
class PlaneParams:
    """Tuning of plane extraction.

    Attributes:
        max_depth_m: points farther than this are ignored (Kinect noise grows with z^2).
        voxel_m: voxel size for the RANSAC cloud.
        ransac_threshold_m: inlier distance for RANSAC on the voxel cloud.
        ransac_iterations: RANSAC hypotheses per plane.
        ransac_eval_points: hypotheses are scored on this many random voxel points.
        ransac_neighbours, ransac_neighbourhood_m: a hypothesis's second and third points
            are among the first one's nearest neighbours, this many within this radius.
        refit_band_m: full-resolution points this close to a RANSAC plane refit it; the band
            then narrows to three robust sigmas of the fit, but not below ``min_refit_band_m``.
        height_bin_m: bin width of the height histogram that finds level planes.
        min_camera_clearance_m: level planes lie at least this far below the camera.
        min_floor_depth_m, min_furniture_m, below_floor_m, min_below_share: how the floor is
            told from furniture without labels (see classify_floor).
        merge_distance_m, merge_angle_deg: a new plane this close to an earlier one, in
            about its direction, merges with it (real table tops bend by a few degrees).
        max_planes: planes extracted at most.
        min_plane_voxels: a plane with fewer voxel inliers ends the search.
        normal_tolerance_deg: a pixel's own surface normal is this close to its plane's.
        regrow_px: a surface region grows back this far through near-plane pixels whose
            normal is unknown or tilted less than ``regrow_max_tilt_deg`` from "up" (not walls).
        bridge_px: pieces of one level plane join across depth holes narrower than twice this
            (a glossy table top with half its readings missing is one surface).
        min_reading_share: a joined region needs at least this share of its pixels on-plane readings.
        min_facing_share: and this share of its readings with a normal within
            ``normal_tolerance_deg`` of up (a wall crossing the plane's height has few).
        parallel_tolerance_deg: planes this close in direction count as parallel.
        max_pitch_up_deg, level_pitch_deg, max_roll_deg, steep_prior, steep_pitch_deg,
            steep_max_distance_m: the prior on the camera pose a candidate "up" implies,
            when gravity is estimated (see ``_gravity_prior``).
        known_refine_deg: a known gravity within this angle of the scene's level planes is
            refined on them.
        min_area_m2: smallest support surface returned.
        support_gap_m: pieces of one level plane (with one label) whose outlines lie closer than
            this on the plane (slats, grille bars, a wire shelf's wires) are one surface, its
            outline closed across the gaps (see support_surfaces).
        max_cover_ratio: a surface's outline may cover at most this many times the area its
            pixels cover (see covered_area_m2); a larger one is cut down to the
            ``cover_cell_m`` cells its pixels fall in.
        cover_cell_m: side of the plane cells an outline is cut down to (metres).
        min_pixels: smallest image region of a support surface.
        min_hole_px: smaller holes in a surface region are sensor dropouts, not obstacles.
        mask_stride_px: surface regions are found on every this-many-th pixel, then upsampled.
        gravity_refine_planes: level planes an estimated gravity is refined on.
        seed: seeds the RANSAC random generator.
    """

    max_depth_m: float = 3.5
    voxel_m: float = 0.02
    ransac_threshold_m: float = 0.015
    ransac_iterations: int = 200
    ransac_eval_points: int = 1000
    ransac_neighbours: int = 32
    ransac_neighbourhood_m: float = 0.2
    refit_band_m: float = 0.03
    min_refit_band_m: float = 0.005
    height_bin_m: float = 0.01
    min_camera_clearance_m: float = 0.1
    min_floor_depth_m: float = 1.0
    min_furniture_m: float = 0.3
    below_floor_m: float = 0.15
    min_below_share: float = 0.01
    merge_distance_m: float = 0.03
    merge_angle_deg: float = 6.0
    max_planes: int = 8
    min_plane_voxels: int = 150
    normal_tolerance_deg: float = 45.0
    regrow_px: int = 12
    regrow_max_tilt_deg: float = 70.0
    bridge_px: int = 24
    min_reading_share: float = 0.25
    min_facing_share: float = 0.3
    parallel_tolerance_deg: float = 3.0
    max_pitch_up_deg: float = 30.0
    level_pitch_deg: float = 45.0
    max_roll_deg: float = 30.0
    steep_prior: float = 0.5
    steep_pitch_deg: float = 60.0
    steep_max_distance_m: float = 1.5
    known_refine_deg: float = 4.0
    min_area_m2: float = 0.1
    support_gap_m: float = 0.04
    max_cover_ratio: float = 2.0
    cover_cell_m: float = 0.05
    min_pixels: int = 400
    min_hole_px: int = 50
    mask_stride_px: int = 2
    gravity_refine_planes: int = 3
    seed: int = 0


@dataclass(frozen=True, eq=False)
class Plane:
    """An infinite plane ``normal . x + offset_m = 0``.

    ``support`` counts its RANSAC voxel inliers (a proxy for area); ``sigma_m`` is the
    robust spread (1.4826 MAD) of full-resolution points around it.
    """

    normal: np.ndarray
    offset_m: float
    support: int
    sigma_m: float

    def signed_distance_m(self, points_m: np.ndarray) -> np.ndarray:
        """Signed distance (..., ) of points (..., 3) along ``normal``."""
        return points_m @ self.normal + self.offset_m


@dataclass(frozen=True, eq=False)
class Gravity:
    """Gravity direction (unit, camera frame, pointing down) and how it was obtained.

    ``source`` is "known", "known, refined on the level planes", "known (the level planes
    disagree)", "planes" (estimated) or "camera-prior" (nothing to estimate it from).
    ``confidence`` is 1 for a known gravity, the share of the candidate planes' score that
    agrees with the estimate when estimated, and 0 when the camera-axis prior was used.
    ``given_down`` is the known gravity the scene came with, where it had one.
    """

    down: np.ndarray
    source: str
    confidence: float
    given_down: np.ndarray | None = None


class PlaneCoordinates:
    """Coordinates on a plane, for a record with ``normal`` (3,), ``offset_m``, ``origin_m`` (3,)
    and in-plane axes ``axis_u``, ``axis_v`` (3,): ``normal . x + offset_m`` is a point's height
    above the plane, ``(u, v)`` its position along the axes from the origin, metres."""

    normal: np.ndarray
    offset_m: float
    origin_m: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray

    def to_plane_uv(self, points_m: np.ndarray) -> np.ndarray:
        """Plane coordinates (..., 2) of points (..., 3), metres."""
        rel = points_m - self.origin_m
        return np.stack([rel @ self.axis_u, rel @ self.axis_v], axis=-1)

    def from_plane_uv(self, uv_m: np.ndarray) -> np.ndarray:
        """Points (..., 3) on the plane at plane coordinates (..., 2)."""
        uv_m = np.asarray(uv_m, dtype=np.float64)
        return self.origin_m + uv_m[..., :1] * self.axis_u + uv_m[..., 1:2] * self.axis_v

    def height_m(self, points_m: np.ndarray) -> np.ndarray:
        """Signed height (...,) of points (..., 3) above the plane."""
        return points_m @ self.normal + self.offset_m


@dataclass(frozen=True, eq=False)
class SupportSurface(PlaneCoordinates):
    """A horizontal surface objects may stand on.

    Attributes:
        normal: unit normal (3,) pointing up, camera frame.
        offset_m: plane offset: ``normal . x + offset_m`` is the height above the plane.
        origin_m: a point (3,) on the plane, the origin of the plane coordinates.
        axis_u, axis_v: orthonormal in-plane axes (3,) with ``axis_u x axis_v = normal``.
        polygon_uv_m: exterior ring (N, 2) of the surface in plane coordinates, metres.
        holes_uv_m: interior rings (each (M, 2)) in plane coordinates.
        mask: boolean (H, W) image region of the surface.
        area_m2: polygon area.
        label: majority semantic label of the region, if the scene has labels.
        plane_support: voxels of the level plane the surface lies on (a proxy for its area).
        kind: "floor", or "elevated" (furniture and other raised surfaces).
        height_above_floor_m: height above the floor when the floor is known, else None.
        free_height_m: typical free space above the surface (median over 5 cm cells of the
            lowest scene point above each cell, a cell with nothing above counting as
            unbounded); None where it is unbounded, e.g. an open table top.
        gaps_uv_m: exterior rings (each (K, 2), plane coordinates) of the gaps between its
            pieces that its outline bridges (slats: the gaps between them); none for a solid
            surface.
        gap_bridge_m: the widest gap its outline bridges (PlaneParams.support_gap_m where it
            has gaps, else 0): an object's base must be at least this wide to stand across one.
    """

    normal: np.ndarray
    offset_m: float
    origin_m: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray
    polygon_uv_m: np.ndarray
    holes_uv_m: tuple[np.ndarray, ...]
    mask: np.ndarray
    area_m2: float
    label: str | None = None
    plane_support: int = 0
    kind: str = "elevated"
    height_above_floor_m: float | None = None
    free_height_m: float | None = None
    gaps_uv_m: tuple[np.ndarray, ...] = ()
    gap_bridge_m: float = 0.0

    @property
    def camera_height_m(self) -> float:
        """Height of the camera centre above this plane (its offset, as the normal points up)."""
        return self.offset_m

    @cached_property
    def polygon(self) -> Polygon:
        """The surface as a shapely polygon in plane coordinates (metres)."""
        return Polygon(self.polygon_uv_m, list(self.holes_uv_m))

    def pixels_on_plane_m(self, pixels_uv: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
        """Camera-frame points (N, 3) where the rays through pixel centres (N, 2) (u = column)
        meet the plane."""
        return _rays_to_plane(intrinsics, np.asarray(pixels_uv, dtype=np.float64), self.normal, self.offset_m)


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


def _fit_plane(points_m: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane (unit normal, offset) through points (N, 3)."""
    centroid = points_m.mean(axis=0)
    centred = points_m - centroid
    _, vectors = np.linalg.eigh(centred.T @ centred)
    normal = vectors[:, 0]  # the direction of least spread
    return normal, float(-normal @ centroid)


def voxel_representatives(points_m: np.ndarray, voxel_m: float) -> np.ndarray:
    """Indices of one point per occupied voxel (the first in input order), sorted by voxel."""
    cells = np.floor(points_m / voxel_m).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    _, first = np.unique(keys, return_index=True)
    return first


def _ransac_plane(
    points_m: np.ndarray,
    normals: np.ndarray,
    alive: np.ndarray,
    tree: cKDTree,
    rng: np.random.Generator,
    params: PlaneParams,
) -> np.ndarray:
    """Boolean inliers, among the ``alive`` points, of the best of ``ransac_iterations`` planes.

    Each hypothesis is a random alive point and two random alive neighbours among its
    ``ransac_neighbours`` nearest within ``ransac_neighbourhood_m`` (``tree`` indexes
    all points), so a small table top is hypothesised about as often as its share of
    the points, not its cube. A point is an inlier when it lies within
    ``ransac_threshold_m`` of the plane and its own normal is within
    ``normal_tolerance_deg`` of the plane's. Hypotheses are scored on a random subset
    of at most ``ransac_eval_points`` alive points.
    """
    count = len(points_m)
    candidates = np.flatnonzero(alive)
    first = candidates[rng.integers(0, len(candidates), size=params.ransac_iterations)]
    k = min(params.ransac_neighbours, count)
    _, near = tree.query(points_m[first], k=k, distance_upper_bound=params.ransac_neighbourhood_m)
    columns = rng.integers(1, max(k, 2), size=(params.ransac_iterations, 2))
    second, third = np.take_along_axis(near.reshape(len(first), -1), columns, axis=1).T
    found = (second < count) & (third < count) & (second != third)
    second, third = np.where(found, second, first), np.where(found, third, first)
    found &= alive[second] & alive[third]
    a, b, c = points_m[first], points_m[second], points_m[third]
    candidate = np.cross(b - a, c - a)
    length = np.linalg.norm(candidate, axis=1)
    candidate = candidate / np.maximum(length, 1e-12)[:, None]
    offsets = -np.sum(candidate * a, axis=1)
    subset = rng.choice(candidates, size=min(len(candidates), params.ransac_eval_points), replace=False)
    min_cos = np.cos(np.radians(params.normal_tolerance_deg))
    close = np.abs(points_m[subset] @ candidate.T + offsets) < params.ransac_threshold_m
    agree = np.abs(normals[subset] @ candidate.T) >= min_cos
    score = np.where(found & (length > 1e-9), np.sum(close & agree, axis=0), -1)
    best = int(np.argmax(score))
    return (
        alive
        & (np.abs(points_m @ candidate[best] + offsets[best]) < params.ransac_threshold_m)
        & (np.abs(normals @ candidate[best]) >= min_cos)
    )


def _is_duplicate(
    plane: Plane, normal: np.ndarray, offset: float, centroid_m: np.ndarray, params: PlaneParams
) -> bool:
    """Whether plane (normal, offset), its inliers centred at ``centroid_m``, repeats ``plane``.

    Near-parallel, and either the offsets or the centroid's distance to ``plane`` agree
    within ``merge_distance_m`` (the second catches a bent surface split in two).
    """
    if _angle_deg(plane.normal, normal) > params.merge_angle_deg:
        return False
    distance = abs(float(plane.signed_distance_m(centroid_m)))
    return min(abs(plane.offset_m - offset), distance) <= params.merge_distance_m


def extract_planes(cloud: SceneCloud, params: PlaneParams = PlaneParams()) -> list[Plane]:
    """Dominant planes by sequential RANSAC on a truncated, voxelised cloud.

    One point per ``voxel_m`` voxel (with its pixel normal, from every third pixel in
    each direction) is kept, so support counts measure area rather than closeness to
    the camera. Each plane is refitted by least squares, three times, on the points
    of every fifth pixel near it (a band narrowing from ``refit_band_m`` to three robust
    sigmas) whose normals agree; a plane that repeats an earlier one is merged into
    it and refitted (see ``_is_duplicate``). Normals face the camera (``offset_m >
    0``: the camera centre is on the positive side). Deterministic for
    ``params.seed`` (numpy RANSAC; Open3D's multi-threaded ``segment_plane`` was not
    repeatable from run to run).
    """
    usable = cloud.usable & (cloud.points_m[..., 2] <= params.max_depth_m) & np.any(cloud.normals, axis=-1)

    def pick(stride: int) -> tuple[np.ndarray, np.ndarray]:
        chosen = usable[::stride, ::stride]
        return cloud.points_m[::stride, ::stride][chosen], cloud.normals[::stride, ::stride][chosen]

    sampled, sampled_normals = pick(3)
    if len(sampled) < max(3, params.min_plane_voxels):
        return []
    full, full_normals = pick(5)
    keep = voxel_representatives(sampled, params.voxel_m)
    voxels, voxel_normals = sampled[keep], sampled_normals[keep]
    tree = cKDTree(voxels)
    alive = np.ones(len(voxels), dtype=bool)
    rng = np.random.default_rng(params.seed)
    min_cos = np.cos(np.radians(params.normal_tolerance_deg))

    def refit(normal: np.ndarray, offset: float) -> tuple[np.ndarray, float, np.ndarray]:
        band = params.refit_band_m
        for _ in range(3):
            residual = full @ normal + offset
            near = (np.abs(residual) < band) & (np.abs(full_normals @ normal) >= min_cos)
            normal, offset = _fit_plane(full[near])
            spread = robust_sigma(full[near] @ normal + offset)
            band = float(np.clip(3.0 * spread, params.min_refit_band_m, params.refit_band_m))
        return (normal, offset, near) if offset >= 0 else (-normal, -offset, near)

    planes: list[Plane] = []
    for _ in range(params.max_planes):
        if alive.sum() < max(3, params.min_plane_voxels):
            break
        inliers = _ransac_plane(voxels, voxel_normals, alive, tree, rng, params)
        if inliers.sum() < params.min_plane_voxels:
            break
        normal, offset, near = refit(*_fit_plane(voxels[inliers]))
        centroid = voxels[inliers].mean(axis=0)
        support = int(inliers.sum())
        alive &= ~inliers
        twins = [i for i, p in enumerate(planes) if _is_duplicate(p, normal, offset, centroid, params)]
        if twins:
            twin = planes.pop(twins[0])
            merged = np.abs(full @ twin.normal + twin.offset_m) < params.refit_band_m
            normal, offset = _fit_plane(
                full[near | (merged & (np.abs(full_normals @ twin.normal) >= min_cos))]
            )
            normal, offset, near = refit(normal, offset)
            support += twin.support
        residual = np.abs(full[near] @ normal + offset)
        planes.append(Plane(normal, offset, support, robust_sigma(residual)))
    return planes


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1, 1))))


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
        if _angle_deg(p.normal, best.normal) <= params.parallel_tolerance_deg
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
    if _angle_deg(refined, -gravity.down) <= params.known_refine_deg:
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
                normal, _ = _fit_plane(members)
                total += len(members) * (normal if normal @ up > 0 else -normal)
        if not np.any(total):
            break
        up = total / np.linalg.norm(total)
    return up


def plane_frame(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """In-plane axes: u along the camera x axis projected on the plane, v = normal x u."""
    axis_u = np.array([1.0, 0.0, 0.0]) - normal[0] * normal
    if np.linalg.norm(axis_u) < 1e-6:
        axis_u = np.array([0.0, 0.0, 1.0]) - normal[2] * normal
    axis_u /= np.linalg.norm(axis_u)
    return axis_u, np.cross(normal, axis_u)


def _rays_to_plane(k: Intrinsics, pixels_uv: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """Intersections (N, 3) of the rays through pixel centres (N, 2) with a plane."""
    rays = k.rays_through(pixels_uv)
    return rays * (-offset / (rays @ normal))[:, None]


def _majority_label(scene: Scene, mask: np.ndarray) -> str | None:
    if scene.labels is None:
        return None
    ids, counts = np.unique(scene.labels[mask], return_counts=True)
    named = [(c, i) for i, c in zip(ids, counts, strict=True) if i in scene.label_names]
    return scene.label_names[max(named)[1]] if named else None


def _largest_polygon(geometry: shapely.Geometry) -> Polygon | None:
    """The largest polygon inside any (possibly nested) shapely geometry."""
    if isinstance(geometry, Polygon):
        return geometry if not geometry.is_empty else None
    parts = [_largest_polygon(part) for part in getattr(geometry, "geoms", [])]
    parts = [part for part in parts if part is not None]
    return max(parts, key=lambda part: part.area) if parts else None


def _region_polygon(
    scene: Scene,
    points_m: np.ndarray,
    region: np.ndarray,
    plane_frame: tuple[np.ndarray, float, np.ndarray, np.ndarray, np.ndarray],
    min_hole_px: int,
    stride: int = 1,
) -> Polygon | None:
    """The outline of a connected region cast onto its plane, in plane coordinates.

    Each outline pixel maps to the point it sees dropped onto the plane (where its ray
    meets the plane if it has no reading). Outline pixels within the noise tolerance
    of the plane can lie on a wall just above a counter or on a table's front face
    just below its edge; dropping them keeps the surface from extending behind the
    wall or beyond the edge, as following their rays would. ``plane_frame`` is
    (normal, offset, origin, axis_u, axis_v). ``region`` and ``points_m`` may be on a
    grid of every ``stride``-th pixel. Holes smaller than ``min_hole_px`` grid pixels
    (sensor dropouts) are ignored.
    """
    normal, offset, origin, axis_u, axis_v = plane_frame
    contours, hierarchy = cv2.findContours(region.astype(np.uint8), cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    if hierarchy is None:
        return None

    def to_uv(contour: np.ndarray) -> np.ndarray:
        simplified = cv2.approxPolyDP(contour, 1.0, True).reshape(-1, 2)
        on_plane = _rays_to_plane(scene.intrinsics, stride * simplified.astype(np.float64), normal, offset)
        seen = points_m[simplified[:, 1], simplified[:, 0]]
        dropped = seen - (seen @ normal + offset)[:, None] * normal
        rel = np.where((seen[:, 2] > 0)[:, None], dropped, on_plane) - origin
        return np.stack([rel @ axis_u, rel @ axis_v], axis=1)

    links = hierarchy[0]
    shells = [i for i, link in enumerate(links) if link[3] < 0]
    shell = max(shells, key=lambda i: cv2.contourArea(contours[i]))
    holes = [
        to_uv(contours[i])
        for i, link in enumerate(links)
        if link[3] == shell and cv2.contourArea(contours[i]) >= min_hole_px
    ]
    outline = to_uv(contours[shell])
    if len(outline) < 3:
        return None
    polygon = Polygon(outline, [h for h in holes if len(h) >= 3])
    return _largest_polygon(polygon if polygon.is_valid else shapely.make_valid(polygon))


def _bridge_holes(region: np.ndarray, holes: np.ndarray, radius_px: int) -> np.ndarray:
    """``region`` with the ``holes`` pixels that a morphological closing of radius ``radius_px``
    fills: gaps of missing readings narrower than about twice the radius between its pieces
    (never a pixel that has a reading elsewhere)."""
    if radius_px < 1:
        return region
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_px + 1,) * 2)
    closed = cv2.morphologyEx(region.astype(np.uint8), cv2.MORPH_CLOSE, kernel).astype(bool)
    return region | (closed & holes)


def _grow_within(region: np.ndarray, allowed: np.ndarray, steps: int) -> np.ndarray:
    """Geodesic dilation: grow ``region`` by up to ``steps`` pixels through ``allowed`` pixels."""
    grown = region.astype(np.uint8)
    allowed_u8 = (allowed | region).astype(np.uint8)
    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    for _ in range(steps):
        grown = cv2.dilate(grown, cross) & allowed_u8
    return grown.astype(bool)


def level_planes(cloud: SceneCloud, up: np.ndarray, params: PlaneParams) -> list[Plane]:
    """Horizontal planes found as peaks of the height histogram of upward-facing points.

    Points at least ``min_camera_clearance_m`` below the camera (else a surface's top
    is not seen) whose camera-facing normal lies within ``normal_tolerance_deg`` of
    ``up``, every other pixel and one per ``voxel_m`` voxel (so counts measure area),
    are binned by height along ``up`` in
    ``height_bin_m`` bins; every peak (peaks at least ``merge_distance_m`` apart)
    holding ``min_plane_voxels`` voxels within ``merge_distance_m`` of it is a plane
    at the median height of those voxels. Surfaces that carry objects are level, so
    this finds small and far ones that sequential RANSAC misses, in one pass.
    Returned by support, largest first.
    """
    points, normals = cloud.points_m[::2, ::2], cloud.normals[::2, ::2]
    below = points @ up <= -params.min_camera_clearance_m
    facing_up = (
        cloud.usable[::2, ::2] & below & (normals @ up >= np.cos(np.radians(params.normal_tolerance_deg)))
    )
    candidates = points[facing_up]
    if len(candidates) == 0:
        return []
    heights = candidates[voxel_representatives(candidates, params.voxel_m)] @ up
    low = heights.min() - params.merge_distance_m
    counts, edges = np.histogram(
        heights, bins=np.arange(low, heights.max() + 2 * params.merge_distance_m, params.height_bin_m)
    )
    smooth = ndimage.gaussian_filter1d(counts.astype(np.float64), 1.0)
    spacing = max(1, round(params.merge_distance_m / params.height_bin_m))
    peaks, _ = signal.find_peaks(smooth, distance=spacing)
    centres = (edges[:-1] + edges[1:]) / 2
    planes = []
    for peak in peaks:
        members = heights[np.abs(heights - centres[peak]) <= params.merge_distance_m]
        if len(members) < params.min_plane_voxels:
            continue
        height = float(np.median(members))
        spread = robust_sigma(members - height)
        planes.append(Plane(up, -height, len(members), spread))
    return sorted(planes, key=lambda p: -p.support)


def support_surfaces(
    scene: Scene, cloud: SceneCloud, gravity: Gravity, params: PlaneParams = PlaneParams()
) -> list[SupportSurface]:
    """Horizontal surfaces, one per connected image region of each level plane.

    Level planes come from :func:`level_planes`. A pixel belongs to a plane when its
    point lies within 2.5 of the plane's measured sigmas, three sensor-model sigmas at
    its depth, or 1 cm, whichever is largest, and its local surface normal is within
    ``normal_tolerance_deg`` of "up" (this keeps the band where a wall crosses the
    plane out). That core is closed then opened morphologically to bridge sensor
    noise, then grown back by up to ``regrow_px`` through pixels near the plane that
    are not clearly vertical (smoothed normals fail at edges); regions are kept if
    they reach ``min_pixels`` and ``min_area_m2``, and returned largest first. Regions
    are found on every ``mask_stride_px``-th pixel; the full-resolution mask is the
    upsampled region less the pixels whose reading lies off the plane.
    """
    up = -gravity.down
    stride = params.mask_stride_px
    points, usable, normals = (a[::stride, ::stride] for a in (cloud.points_m, cloud.usable, cloud.normals))
    model_tolerance = reading_tolerance_m(scene.depth_m[::stride, ::stride])
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * (3 // stride) + 1,) * 2)
    full_size = (scene.intrinsics.width, scene.intrinsics.height)
    full_heights = cloud.points_m @ up
    full_tolerance = reading_tolerance_m(scene.depth_m)
    surfaces: list[SupportSurface] = []
    taken = np.zeros(usable.shape, dtype=bool)
    heights = points @ up
    upness = normals @ up
    facing_up = upness >= np.cos(np.radians(params.normal_tolerance_deg))
    not_vertical = ~np.any(normals, axis=-1) | (upness >= np.cos(np.radians(params.regrow_max_tilt_deg)))
    for plane in level_planes(cloud, up, params):
        tolerance = np.maximum(model_tolerance, 2.5 * plane.sigma_m)
        near = usable & (np.abs(heights + plane.offset_m) < tolerance) & ~taken
        on_plane = near & not_vertical
        on_plane = cv2.morphologyEx(on_plane.astype(np.uint8), cv2.MORPH_OPEN, kernel).astype(bool)
        joined = _bridge_holes(on_plane, ~usable & ~taken, params.bridge_px // stride)
        count, components, stats, _ = cv2.connectedComponentsWithStats(
            joined.astype(np.uint8), connectivity=8
        )
        readings = np.bincount(components[on_plane], minlength=count)
        facing = np.bincount(components[on_plane & facing_up], minlength=count)
        axis_u, axis_v = plane_frame(plane.normal)
        off_plane = np.abs(full_heights + plane.offset_m) >= np.maximum(full_tolerance, 2.5 * plane.sigma_m)
        pieces: list[_Piece] = []
        for component in range(1, count):
            area_px = stats[component, cv2.CC_STAT_AREA]
            too_small = area_px * stride**2 < params.min_pixels
            if too_small or readings[component] < params.min_reading_share * area_px:
                continue
            if facing[component] < params.min_facing_share * readings[component]:
                continue
            region = components == component
            origin = points[region & usable].mean(axis=0)
            origin = origin - plane.signed_distance_m(origin) * plane.normal
            frame = (plane.normal, plane.offset_m, origin, axis_u, axis_v)
            polygon = _region_polygon(scene, points, region, frame, params.min_hole_px // stride**2, stride)
            if polygon is not None:
                pieces.append(_Piece(region, origin, polygon, np.array([origin @ axis_u, origin @ axis_v])))
        for group in _gap_groups(
            pieces, params.support_gap_m, lambda piece: _region_label(scene, piece.region, stride)
        ):
            region = np.logical_or.reduce([piece.region for piece in group])
            origin, polygon, gaps = group[0].origin, group[0].polygon, ()
            if len(group) > 1:
                origin = points[region & usable].mean(axis=0)
                origin = origin - plane.signed_distance_m(origin) * plane.normal
                polygon, gaps = _bridged_outline(
                    group, origin @ axis_u, origin @ axis_v, params.support_gap_m
                )
            if polygon is None or polygon.area < params.min_area_m2:
                continue
            coarse = cv2.resize(region.astype(np.uint8), full_size, interpolation=cv2.INTER_NEAREST)
            mask = coarse.astype(bool) & ~(cloud.usable & off_plane)
            surface = SupportSurface(
                normal=plane.normal,
                offset_m=plane.offset_m,
                origin_m=origin,
                axis_u=axis_u,
                axis_v=axis_v,
                polygon_uv_m=np.asarray(polygon.exterior.coords),
                holes_uv_m=tuple(np.asarray(ring.coords) for ring in polygon.interiors),
                mask=mask,
                area_m2=float(polygon.area),
                label=_majority_label(scene, mask),
                plane_support=plane.support,
                gaps_uv_m=gaps,
                gap_bridge_m=params.support_gap_m if gaps else 0.0,
            )
            surface = _bounded_by_cover(surface, scene, params)
            if surface is None:
                continue
            taken |= region
            surfaces.append(surface)
    sparse = cloud.points_m[::4, ::4][cloud.usable[::4, ::4]]
    surfaces = [replace(s, free_height_m=free_height_m(s, sparse)) for s in surfaces]
    return sorted(classify_floor(surfaces, cloud.points_m, cloud.usable, params), key=lambda s: -s.area_m2)


@dataclass(frozen=True, eq=False)
class _Piece:
    """One connected region (mask grid) of a level plane: its outline in plane coordinates about
    its own ``origin`` (3,), and that origin's plane coordinates (2,) from the camera's foot."""

    region: np.ndarray
    origin: np.ndarray
    polygon: Polygon
    origin_uv: np.ndarray


def _region_label(scene: Scene, region: np.ndarray, stride: int) -> str | None:
    """Majority label of a region on the every-``stride``-th-pixel grid (None without labels)."""
    if scene.labels is None:
        return None
    full = np.zeros(scene.labels.shape, bool)
    full[::stride, ::stride] = region
    return _majority_label(scene, full)


def _gap_groups(
    pieces: list[_Piece], gap_m: float, label_of: Callable[[_Piece], str | None]
) -> list[list[_Piece]]:
    """Pieces of one plane grouped (transitively) where their outlines lie less than ``gap_m``
    apart and their labels agree; groups in the order of their first piece."""
    placed = [shapely.affinity.translate(p.polygon, *p.origin_uv) for p in pieces]
    labels = [label_of(p) for p in pieces] if len(pieces) > 1 else [None] * len(pieces)
    parent = list(range(len(pieces)))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for i in range(len(pieces)):
        for j in range(i + 1, len(pieces)):
            if (
                labels[i] == labels[j]
                and root(i) != root(j)
                and shapely.distance(placed[i], placed[j]) < gap_m
            ):
                parent[max(root(i), root(j))] = min(root(i), root(j))
    groups: dict[int, list[_Piece]] = {}
    for i, piece in enumerate(pieces):
        groups.setdefault(root(i), []).append(piece)
    return list(groups.values())


def _bridged_outline(
    group: list[_Piece], origin_u: float, origin_v: float, gap_m: float
) -> tuple[Polygon | None, tuple[np.ndarray, ...]]:
    """The outline of pieces of one plane closed across the gaps between them, about the origin
    at plane coordinates (``origin_u``, ``origin_v``) from the camera's foot: their union
    buffered out and back in by ``gap_m / 2`` (mitred, so straight edges and corners stay put),
    and the exterior rings of the gaps it bridges."""
    parts = shapely.union_all(
        [
            shapely.affinity.translate(p.polygon, p.origin_uv[0] - origin_u, p.origin_uv[1] - origin_v)
            for p in group
        ]
    )
    closed = parts.buffer(gap_m / 2, join_style="mitre").buffer(-gap_m / 2, join_style="mitre")
    polygon = _largest_polygon(closed if closed.is_valid else shapely.make_valid(closed))
    if polygon is None:
        return None, ()
    bridged = polygon.difference(parts)
    rings = tuple(
        np.asarray(piece.exterior.coords)
        for piece in getattr(bridged, "geoms", [bridged])
        if isinstance(piece, Polygon) and piece.area > 1e-6
    )
    return polygon, rings


def covered_pixels(surface: SupportSurface, scene: Scene, max_depth_m: float = np.inf) -> np.ndarray:
    """(H, W) bool: the mask pixels that show the surface within ``max_depth_m`` (z, metres):
    those with a reading, and those without one whose ray meets the plane no farther than its
    farthest reading (a hole beyond every reading, towards the plane's horizon, shows nothing
    of it). Beyond PlaneParams.max_depth_m a reading's noise fits any level plane."""
    readings = surface.mask & scene.valid_depth & (scene.depth_m <= max_depth_m)
    if not np.any(readings):
        return readings
    farthest = float(scene.depth_m[readings].max())
    rays = scene.intrinsics.pixel_rays()
    with np.errstate(divide="ignore"):
        crossing_z = -surface.offset_m / (rays @ surface.normal)
    holes = surface.mask & ~scene.valid_depth & (crossing_z > 0) & (crossing_z <= farthest)
    return readings | holes


def covered_area_m2(surface: SupportSurface, scene: Scene, max_depth_m: float = np.inf) -> float:
    """The area (m^2) the surface's pixels cover on its plane within ``max_depth_m``: the sum over
    its covered pixels (see covered_pixels) of each pixel's footprint ``h^2 / (fx fy |n . r|^3)``,
    ``r`` the pixel's ray (z = 1), ``h`` the camera's height above the plane."""
    k = scene.intrinsics
    rays = k.pixel_rays()[covered_pixels(surface, scene, max_depth_m)]
    return float(np.sum(surface.offset_m**2 / np.abs(rays @ surface.normal) ** 3) / (k.fx * k.fy))


def _bounded_by_cover(surface: SupportSurface, scene: Scene, params: PlaneParams) -> SupportSurface | None:
    """``surface`` itself when its outline covers at most ``max_cover_ratio`` times the area its
    pixels cover (see covered_area_m2); else its outline cut down to the
    ``cover_cell_m`` cells of the plane its covered pixels fall in (the largest piece), or None
    when that is under ``min_area_m2`` or it has no covered pixel. An outline far larger than its
    pixels comes from far pixels (whose noise fits any level plane) or from rays meeting the
    plane near its horizon, not from anything seen."""
    if not np.any(covered_pixels(surface, scene)) and surface.area_m2 > 0:
        return None
    if surface.area_m2 <= params.max_cover_ratio * covered_area_m2(surface, scene):
        return surface
    pixels = np.argwhere(covered_pixels(surface, scene))[:, ::-1].astype(np.float64)
    uv = surface.to_plane_uv(surface.pixels_on_plane_m(pixels, scene.intrinsics))
    cell = params.cover_cell_m
    corners = np.unique(np.floor(uv / cell).astype(np.int64), axis=0) * cell
    cells = shapely.union_all(
        shapely.box(corners[:, 0], corners[:, 1], corners[:, 0] + cell, corners[:, 1] + cell)
    )
    polygon = _largest_polygon(surface.polygon.intersection(cells))
    if polygon is None or polygon.area < params.min_area_m2:
        return None
    return replace(
        surface,
        polygon_uv_m=np.asarray(polygon.exterior.coords),
        holes_uv_m=tuple(np.asarray(ring.coords) for ring in polygon.interiors),
        area_m2=float(polygon.area),
    )


def classify_floor(
    surfaces: list[SupportSurface],
    points_m: np.ndarray | None = None,
    usable: np.ndarray | None = None,
    params: PlaneParams = PlaneParams(),
) -> list[SupportSurface]:
    """Surfaces marked floor or elevated, with their height above the floor where it is known.

    The floor is what the labels call floor if any surface is labelled so. Otherwise it is the
    lowest surface, unless the scene shows it is not: readings more than
    ``below_floor_m`` below its plane outside its own region (the floor beyond a desk's edge,
    a table's legs; glossy reflections inside a floor's region do not count) make it
    furniture, and then no floor is seen. With another surface at least ``min_furniture_m``
    above it, the lowest surface is the floor whatever the camera's height (a cart camera
    0.9 m up seeing the floor and the cart top, a camera 2.5 m up); alone, it is the floor
    only at least ``min_floor_depth_m`` below a camera that does not look down on it more
    steeply than ``steep_pitch_deg`` (else it is a desk filling the view, as table-top
    datasets see them: the support, not a floor). Every surface on the floor's plane (within
    ``merge_distance_m``) is floor. ``points_m`` (H, W, 3) and ``usable`` (H, W) are the
    scene's readings the cue below the lowest surface is taken from (none: no such cue).
    """
    if not surfaces:
        return []
    labelled = [s for s in surfaces if s.label == "floor"]
    lowest = max(labelled or surfaces, key=lambda s: s.camera_height_m)
    if not labelled:
        above = [s for s in surfaces if lowest.camera_height_m - s.camera_height_m >= params.min_furniture_m]
        if _seen_below(lowest, points_m, usable, params) or (
            not above and lowest.camera_height_m < params.min_floor_depth_m
        ):
            return [replace(s, kind="elevated", height_above_floor_m=None) for s in surfaces]
    floor = lowest.camera_height_m
    return [
        replace(
            s,
            kind="floor" if abs(floor - s.camera_height_m) <= params.merge_distance_m else "elevated",
            height_above_floor_m=float(floor - s.camera_height_m),
        )
        for s in surfaces
    ]


def _seen_below(
    surface: SupportSurface, points_m: np.ndarray | None, usable: np.ndarray | None, params: PlaneParams
) -> bool:
    """Whether readings outside the surface's region lie well below its plane (see classify_floor)."""
    if points_m is None or usable is None:
        return False
    region = cv2.dilate(surface.mask.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    candidates = usable & ~region
    below = np.count_nonzero(surface.height_m(points_m[candidates]) < -params.below_floor_m)
    return below >= params.min_below_share * np.count_nonzero(usable)


def free_height_m(surface: SupportSurface, points_m: np.ndarray, cell_m: float = 0.05) -> float | None:
    """The surface's typical free height (see ``SupportSurface.free_height_m``); points (N, 3)."""
    min_u, min_v, max_u, max_v = surface.polygon.bounds
    heights = surface.height_m(points_m)
    uv = surface.to_plane_uv(points_m)
    above = (heights > 0.02) & np.all((uv >= [min_u, min_v]) & (uv <= [max_u, max_v]), axis=1)
    uv, heights = uv[above], heights[above]
    inside = shapely.contains_xy(surface.polygon, uv[:, 0], uv[:, 1])
    shape = (int((max_u - min_u) / cell_m) + 1, int((max_v - min_v) / cell_m) + 1)
    lowest = np.full(shape, np.inf)
    cells = ((uv[inside] - [min_u, min_v]) / cell_m).astype(int)
    np.minimum.at(lowest, (cells[:, 0], cells[:, 1]), heights[inside])
    centres_u = min_u + (np.arange(shape[0]) + 0.5) * cell_m
    centres_v = min_v + (np.arange(shape[1]) + 0.5) * cell_m
    grid_u, grid_v = np.meshgrid(centres_u, centres_v, indexing="ij")
    on_surface = shapely.contains_xy(surface.polygon, grid_u, grid_v) | np.isfinite(lowest)
    typical = float(np.median(lowest[on_surface])) if np.any(on_surface) else np.inf
    return typical if np.isfinite(typical) else None


def placement_surfaces(
    surfaces: list[SupportSurface], params: PlaneParams = PlaneParams()
) -> list[SupportSurface]:
    """The surfaces objects should go on: furniture rather than the floor.

    Surfaces labelled counter/table/desk/shelves when labels name any; otherwise the
    elevated ones at least ``min_furniture_m`` above the floor where it is seen (not a rug or
    a fragment of the floor a few centimetres up; see :func:`classify_floor`); otherwise all.
    """
    labelled = [s for s in surfaces if s.label in SUPPORT_LABELS]
    if labelled:
        return labelled
    furniture = [
        s
        for s in surfaces
        if s.kind == "elevated"
        and (s.height_above_floor_m is None or s.height_above_floor_m >= params.min_furniture_m)
    ]
    return furniture or surfaces


@dataclass(frozen=True, eq=False)
class SceneGeometry:
    """What the geometry stage knows about a scene; computed once and reused per image.

    ``planes`` are the RANSAC planes gravity was estimated from (none when it was known);
    ``surfaces`` every support surface, ``targets`` those objects are placed on.
    """

    gravity: Gravity
    planes: tuple[Plane, ...]
    surfaces: tuple[SupportSurface, ...]
    targets: tuple[SupportSurface, ...]


def analyse_scene(scene: Scene, params: PlaneParams = PlaneParams()) -> SceneGeometry:
    """Gravity, planes and support surfaces; InputError if no surface can carry objects."""
    cloud = scene_cloud(scene)
    planes = [] if scene.gravity is not None else extract_planes(cloud, params)
    gravity = refine_gravity(cloud, estimate_gravity(scene, planes, params), params)
    surfaces = support_surfaces(scene, cloud, gravity, params)
    targets = placement_surfaces(surfaces, params)
    if not targets:
        raise InputError(scene.scene_id, _no_support_reason(gravity, params))
    return SceneGeometry(gravity, tuple(planes), tuple(surfaces), tuple(targets))


def _no_support_reason(gravity: Gravity, params: PlaneParams) -> str:
    """Why a scene has no support surface, naming the likely cause and the fix."""
    fix = "give 'gravity' (the down direction in the camera frame) in scene.json"
    if gravity.source == "camera-prior":
        return (
            "gravity could not be estimated: no plane in the depth (up to "
            f"{params.max_depth_m} m) could be the floor or a table top; {fix}"
        )
    surface = f"no upward-facing level surface of at least {params.min_area_m2} m^2 below the camera"
    if gravity.source == "planes":
        estimate = f"the gravity estimated from its planes (confidence {gravity.confidence:.2f})"
        return f"{surface} under {estimate}; if it is wrong, {fix}"
    return f"{surface} under the scene's gravity ({gravity.source})"
