"""Object poses resting on support surfaces, free of the scene and of each other.

A placement rests an object on a surface, upright (the object's z axis along the
surface normal) or lying in one of its stable poses, its lowest point on the plane,
with a random yaw about the normal (a sprite, a flat photograph, stands and turns
its printed side to the camera instead). Its
footprint is the disc of the asset's ``footprint_radius_m`` around the base centre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from scipy.spatial import cKDTree

from scene3d.geometry import SupportSurface, scene_points
from scene3d.objects import ObjectAsset, RestingPose
from scene3d.scene import Scene


@dataclass(frozen=True)
class PlacementParams:
    """Tuning of placement.

    Attributes:
        clearance_m: scene points higher than this above a surface are obstacles
            (below it they are the surface itself, within sensor noise).
        margin_m: extra gap kept between footprints and around obstacles.
        attempts_per_object: candidate positions tried before giving up on an object.
        sprite_yaw_jitter_deg: sprites face the camera, turned by up to this much either way.
        upright_probability: a mesh stands upright with this probability, else lies in one
            of its other stable poses, drawn by trimesh's probabilities (sprites stand).
    """

    clearance_m: float = 0.02
    margin_m: float = 0.005
    attempts_per_object: int = 200
    sprite_yaw_jitter_deg: float = 10.0
    upright_probability: float = 0.8


@dataclass(frozen=True, eq=False)
class Placement:
    """One object standing on a surface.

    Attributes:
        asset: the object.
        pose: 4x4 camera-from-object transform (OpenCV camera frame, metres).
        surface_index: index into the surfaces list the object stands on.
        footprint_radius_m: radius of its footprint disc as it rests (upright or lying).
        height_m: its height above the surface as it rests.
        base_uv_m: base centre in that surface's plane coordinates.
        yaw_rad: rotation about the surface normal from the plane's u axis.
    """

    asset: ObjectAsset
    pose: np.ndarray
    surface_index: int
    base_uv_m: np.ndarray
    yaw_rad: float
    footprint_radius_m: float
    height_m: float


@dataclass(frozen=True)
class PlacementResult:
    """The placements made, and why fewer than asked were made (None if all were)."""

    placements: tuple[Placement, ...]
    shortfall_reason: str | None


def facing_yaw(surface: SupportSurface, base_uv_m: np.ndarray) -> float:
    """Yaw (radians) turning an object's -y side, a sprite's printed face, towards the camera."""
    toward = surface.to_plane_uv(np.zeros(3)) - base_uv_m
    return float(np.arctan2(toward[0], -toward[1]))


def upright_pose(surface: SupportSurface, base_uv_m: np.ndarray, yaw_rad: float) -> np.ndarray:
    """Camera-from-object 4x4 pose standing an object on ``surface`` at ``base_uv_m``."""
    x_axis = np.cos(yaw_rad) * surface.axis_u + np.sin(yaw_rad) * surface.axis_v
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x_axis, np.cross(surface.normal, x_axis), surface.normal], axis=1)
    pose[:3, 3] = surface.from_plane_uv(base_uv_m)
    return pose


@dataclass(frozen=True, eq=False)
class _Obstacles:
    """Scene points above one surface: a k-d tree over their plane coordinates and heights."""

    tree: cKDTree | None
    heights_m: np.ndarray

    def blocks(self, uv_m: np.ndarray, radius_m: float, height_m: float) -> bool:
        if self.tree is None:
            return False
        near = self.tree.query_ball_point(uv_m, radius_m)
        return bool(near) and bool(np.any(self.heights_m[near] < height_m))


def _obstacles(points_m: np.ndarray, surface: SupportSurface, clearance_m: float) -> _Obstacles:
    heights = surface.height_m(points_m)
    above = heights > clearance_m
    if not np.any(above):
        return _Obstacles(None, np.zeros(0))
    return _Obstacles(cKDTree(surface.to_plane_uv(points_m[above])), heights[above])


@dataclass(frozen=True, eq=False)
class PlacementSpace:
    """Where objects may stand in one scene; built once per scene and reused for every image.

    Attributes:
        surfaces: the target support surfaces.
        pixel_indices: per surface, the flat image indices (N,) of its mask pixels.
        pixel_uv_m: per surface, plane coordinates (N, 2) where those pixels' rays meet it.
        obstacles: per surface, the scene points more than ``clearance_m`` above it.
    """

    surfaces: tuple[SupportSurface, ...]
    pixel_indices: tuple[np.ndarray, ...]
    pixel_uv_m: tuple[np.ndarray, ...]
    obstacles: tuple[_Obstacles, ...]

    @property
    def pixel_offsets(self) -> np.ndarray:
        """Cumulative pixel counts (len(surfaces) + 1,) for drawing one pixel over all surfaces."""
        return np.cumsum([0] + [len(p) for p in self.pixel_indices])


def placement_space(
    scene: Scene, surfaces: list[SupportSurface] | tuple[SupportSurface, ...], clearance_m: float = 0.02
) -> PlacementSpace:
    """The placement space of ``scene`` over ``surfaces``; ``clearance_m`` as in PlacementParams."""
    points, usable = scene_points(scene)
    points = points[usable]
    pixel_indices, pixel_uv = [], []
    for surface in surfaces:
        flat = np.flatnonzero(surface.mask)
        rows, cols = np.divmod(flat, scene.intrinsics.width)
        on_plane = surface.pixels_on_plane_m(np.stack([cols, rows], axis=1), scene.intrinsics)
        pixel_indices.append(flat)
        pixel_uv.append(surface.to_plane_uv(on_plane))
    return PlacementSpace(
        tuple(surfaces),
        tuple(pixel_indices),
        tuple(pixel_uv),
        tuple(_obstacles(points, s, clearance_m) for s in surfaces),
    )


def _choose_rest(asset: ObjectAsset, rng: np.random.Generator, upright_probability: float) -> RestingPose:
    """Upright with ``upright_probability``, else a lying stable pose by its probability."""
    poses = asset.resting_poses
    if len(poses) == 1 or rng.random() < upright_probability:
        return poses[0]
    weights = np.array([p.probability for p in poses[1:]])
    return poses[1 + int(rng.choice(len(weights), p=weights / weights.sum()))]


def _collides(
    space: PlacementSpace,
    other: Placement,
    surface: SupportSurface,
    base_m: np.ndarray,
    radius_m: float,
    height_m: float,
    margin_m: float,
) -> bool:
    """Whether an object standing on ``surface`` at ``base_m`` (camera frame), within the
    upright cylinder of ``radius_m`` and ``height_m``, would meet ``other``'s cylinder
    (each kept ``margin_m`` apart), on the same surface or another one."""
    other_base = space.surfaces[other.surface_index].from_plane_uv(other.base_uv_m)
    rise = float(surface.height_m(other_base))
    if rise >= height_m + margin_m or rise + other.height_m <= -margin_m:
        return False
    across = other_base - base_m
    across = across - (across @ surface.normal) * surface.normal
    return bool(np.linalg.norm(across) < radius_m + other.footprint_radius_m + margin_m)


def _place_one(
    space: PlacementSpace,
    asset: ObjectAsset,
    rng: np.random.Generator,
    params: PlacementParams,
    placed: list[Placement],
) -> Placement | None:
    """One placement of ``asset`` clear of the scene and of ``placed``, or None after the attempts."""
    rest = _choose_rest(asset, rng, params.upright_probability)
    radius = rest.footprint_radius_m + params.margin_m
    offsets = space.pixel_offsets
    for _ in range(params.attempts_per_object):
        draw = int(rng.integers(offsets[-1]))
        index = int(np.searchsorted(offsets, draw, side="right") - 1)
        surface = space.surfaces[index]
        uv = space.pixel_uv_m[index][draw - offsets[index]]
        if asset.is_sprite:
            jitter = np.radians(params.sprite_yaw_jitter_deg)
            yaw = facing_yaw(surface, uv) + float(rng.uniform(-jitter, jitter))
        else:
            yaw = float(rng.uniform(0.0, 2.0 * np.pi))
        if not surface.polygon.contains(shapely.Point(uv).buffer(radius, 32)):
            continue
        if space.obstacles[index].blocks(uv, radius, rest.height_m + params.margin_m):
            continue
        base = surface.from_plane_uv(uv)
        if any(
            _collides(space, other, surface, base, radius, rest.height_m, params.margin_m) for other in placed
        ):
            continue
        pose = upright_pose(surface, uv, yaw) @ rest.transform
        return Placement(asset, pose, index, uv, yaw, rest.footprint_radius_m, rest.height_m)
    return None


def shortfall(placed: int, asked: int, asset: ObjectAsset, params: PlacementParams) -> str:
    """The reason recorded when no free spot was found for the next object."""
    attempts = params.attempts_per_object
    return f"placed {placed} of {asked}: no free spot for {asset.name} after {attempts} attempts"


def draw_placement(
    space: PlacementSpace,
    assets: list[ObjectAsset],
    rng: np.random.Generator,
    params: PlacementParams,
    placed: tuple[Placement, ...],
) -> tuple[ObjectAsset, Placement | None]:
    """One asset drawn uniformly and its placement clear of ``placed`` (None if no spot was found)."""
    asset = assets[int(rng.integers(len(assets)))]
    return asset, _place_one(space, asset, rng, params, list(placed))


def sample_placements(
    space: PlacementSpace,
    assets: list[ObjectAsset],
    count: int,
    rng: np.random.Generator,
    params: PlacementParams = PlacementParams(),
) -> PlacementResult:
    """Place ``count`` objects (assets drawn uniformly) in ``space``.

    Base centres are drawn uniformly over the surfaces' image pixels, as the RSS 2017
    paper's SP positions are, so nearby surfaces get as many objects as they show.
    Every footprint lies inside its surface polygon, overlaps no other footprint,
    and contains no scene point between ``clearance_m`` and the object's height
    (plus margin) above the surface.
    """
    if count <= 0:
        return PlacementResult((), None)
    if not space.surfaces or not assets:
        return PlacementResult((), "no support surface" if not space.surfaces else "no objects to place")
    placed: tuple[Placement, ...] = ()
    for _ in range(count):
        asset, placement = draw_placement(space, assets, rng, params, placed)
        if placement is None:
            return PlacementResult(placed, shortfall(len(placed), count, asset, params))
        placed = (*placed, placement)
    return PlacementResult(placed, None)
