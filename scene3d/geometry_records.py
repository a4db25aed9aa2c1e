"""The geometry stage's tuning and records: planes, gravity, plane coordinates, support surfaces.

Conventions: camera frame (OpenCV), metres. A plane is ``n . x + d = 0`` with
``n`` the unit normal pointing up (against gravity), so ``n . x + d`` is the
signed height of point ``x`` above the plane. Gravity is a unit vector in the
camera frame pointing down.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from shapely.geometry import Polygon

from scene3d.camera import Intrinsics
from scene3d.checks import is_array, is_number, is_optional, is_points, is_vector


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
            told from furniture without labels (see scene3d.support_surfaces.classify_floor).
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
            when gravity is estimated (see ``scene3d.gravity._gravity_prior``).
        known_refine_deg: a known gravity within this angle of the scene's level planes is
            refined on them.
        min_area_m2: smallest support surface returned.
        support_gap_m: pieces of one level plane (with one label) whose outlines lie closer than
            this on the plane (slats, grille bars, a wire shelf's wires) are one surface, its
            outline closed across the gaps (see scene3d.support_surfaces).
        max_cover_ratio: a surface's outline may cover at most this many times the area its
            pixels cover (see scene3d.support_surfaces.covered_area_m2); a larger one is cut down to the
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

    def plausible(self) -> bool:
        """Whether its fields are made as extract_planes makes them (types, dtypes, shapes,
        finite values), for one read back from the cache."""
        return (
            is_vector(self.normal)
            and is_number(self.offset_m)
            and is_number(self.sigma_m)
            and isinstance(self.support, int)
        )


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

    def plausible(self) -> bool:
        """Whether its fields are made as the gravity stage makes them (a unit ``down``, types,
        finite values), for one read back from the cache."""
        return (
            is_vector(self.down)
            and abs(float(np.linalg.norm(self.down)) - 1.0) < 1e-6
            and isinstance(self.source, str)
            and is_number(self.confidence)
            and is_optional(self.given_down, is_vector)
        )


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
        return rays_to_plane(intrinsics, np.asarray(pixels_uv, dtype=np.float64), self.normal, self.offset_m)

    def plausible(self, image_shape: tuple[int, ...]) -> bool:
        """Whether its fields are made as support_surfaces makes them over an image of
        ``image_shape`` (types, dtypes, shapes, finite values), for one read back from the
        cache; values are not checked further."""
        return (
            all(is_vector(getattr(self, name)) for name in ("normal", "origin_m", "axis_u", "axis_v"))
            and is_number(self.offset_m)
            and is_points(self.polygon_uv_m)
            and isinstance(self.holes_uv_m, tuple)
            and all(is_points(hole) for hole in self.holes_uv_m)
            and is_array(self.mask, "b", 2)
            and self.mask.shape == image_shape
            and is_optional(self.label, lambda label: isinstance(label, str))
            and isinstance(self.kind, str)
            and isinstance(self.plane_support, int)
            and is_optional(self.height_above_floor_m, is_number)
            and is_optional(self.free_height_m, is_number)
        )


def plane_frame(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """In-plane axes: u along the camera x axis projected on the plane, v = normal x u."""
    axis_u = np.array([1.0, 0.0, 0.0]) - normal[0] * normal
    if np.linalg.norm(axis_u) < 1e-6:
        axis_u = np.array([0.0, 0.0, 1.0]) - normal[2] * normal
    axis_u /= np.linalg.norm(axis_u)
    return axis_u, np.cross(normal, axis_u)


def rays_to_plane(k: Intrinsics, pixels_uv: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """Intersections (N, 3) of the rays through pixel centres (N, 2) with a plane."""
    rays = k.rays_through(pixels_uv)
    return rays * (-offset / (rays @ normal))[:, None]
