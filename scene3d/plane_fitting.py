"""Planes in a scene's cloud: sequential RANSAC (any direction) and level planes (peaks of the
height histogram along a known "up").

Conventions: camera frame (OpenCV), metres; a plane is ``n . x + d = 0`` (see
scene3d.geometry_records).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage, signal
from scipy.spatial import cKDTree

from scene3d.geometry_records import Plane, PlaneParams
from scene3d.point_cloud import SceneCloud
from scene3d.sensor import robust_sigma


def fit_plane(points_m: np.ndarray) -> tuple[np.ndarray, float]:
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
    if angle_deg(plane.normal, normal) > params.merge_angle_deg:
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
            normal, offset = fit_plane(full[near])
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
        normal, offset, near = refit(*fit_plane(voxels[inliers]))
        centroid = voxels[inliers].mean(axis=0)
        support = int(inliers.sum())
        alive &= ~inliers
        twins = [i for i, p in enumerate(planes) if _is_duplicate(p, normal, offset, centroid, params)]
        if twins:
            twin = planes.pop(twins[0])
            merged = np.abs(full @ twin.normal + twin.offset_m) < params.refit_band_m
            normal, offset = fit_plane(
                full[near | (merged & (np.abs(full_normals @ twin.normal) >= min_cos))]
            )
            normal, offset, near = refit(normal, offset)
            support += twin.support
        residual = np.abs(full[near] @ normal + offset)
        planes.append(Plane(normal, offset, support, robust_sigma(residual)))
    return planes


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """The angle (degrees, 0 to 180) between vectors ``a`` and ``b`` (3,)."""
    return float(np.degrees(np.arccos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1, 1))))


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
