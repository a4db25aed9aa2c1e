"""Object poses resting on support surfaces, free of the scene and of each other.

A placement rests an object on a surface, upright (the object's z axis along the
surface normal) or lying in one of its stable poses, its lowest point on the plane,
with a random yaw about the normal (a sprite, a flat photograph, stands and turns
its printed side to the camera instead). Its
footprint is the disc of the asset's ``footprint_radius_m`` around the base centre.
"""

from __future__ import annotations

import functools
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import cv2
import numpy as np
import shapely
from scipy import ndimage
from scipy.spatial import cKDTree
from shapely.geometry import Polygon

from scene3d.checks import is_array, is_number, is_points
from scene3d.geometry import PlaneCoordinates, SupportSurface
from scene3d.objects import ObjectAsset, RestingPose
from scene3d.scene import Scene
from scene3d.sensor import reading_tolerance_m
from scene3d.settings import setting

POSITIONS = ("area", "pixels")
"""How base centres may be drawn (see PlacementParams.positions)."""
SUPPORT_CELL_M = 0.01
"""Side of the squares base centres are drawn from by area (see PlacementSpace.supported_cells)."""
CELL_REACH_M = SUPPORT_CELL_M / np.sqrt(2.0)
"""How far a cell's points lie from its centre at most (half its diagonal)."""
MAX_CELL_CHOICES = 256
"""Cell choices (PlacementSpace.cells_for) kept per placement space and gap."""


@dataclass(frozen=True)
class PlacementParams:
    """Tuning of placement.

    Attributes:
        clearance_m: scene points higher than this above a surface are obstacles
            (below it they are the surface itself, within sensor noise).
        margin_m: extra gap kept between footprints and around obstacles.
        attempts_per_object: candidate positions tried before giving up on an object.
        sprite_yaw_jitter_deg: sprites face the camera, turned by up to this much either way.
        sprite_elevation_slack_deg: a multi-view sprite is drawn with the photograph taken from
            the elevation nearest the camera's over it, and not at all if none is this close.
        upright: a mesh stands upright with this probability, else lies in one of its other
            stable poses, drawn by trimesh's probabilities (sprites stand).
        positions: how base centres are drawn. "pixels": uniformly over the surfaces' visible
            image pixels, as the RSS 2017 paper's SP. "area": uniformly over the metric area
            where a centre is supported, within the convex hull of each plane's surfaces, so
            objects also stand where the surface is hidden behind things standing on it (see
            PlacementSpace for what counts as support; drawn from 1 cm cells, see
            PlacementSpace.supported_cells).
        hidden_support_gap_m: a footprint point on hidden support must lie this close to a
            plane point known to be hidden behind something standing on the surface.
        max_depth_m: objects stand no farther from the camera (z, metres) than this: the
            range planes are fitted in (scene3d.geometry.PlaneParams.max_depth_m).
        min_projected_px: nor where their size (the larger of height and footprint
            diameter) would span fewer pixels than this.
    """

    clearance_m: float = setting(0.02, low=0.0, high=1.0)
    margin_m: float = setting(0.005, low=0.0, high=1.0)
    attempts_per_object: int = setting(200, low=1, high=100_000)
    sprite_yaw_jitter_deg: float = setting(10.0, low=0.0, high=180.0)
    sprite_elevation_slack_deg: float = setting(15.0, low=0.0, high=90.0)
    upright: float = setting(
        0.8, low=0.0, high=1.0,
        help="probability that a mesh stands upright rather than lying in another stable pose",
    )  # fmt: skip
    positions: str = setting(
        "area", choices=POSITIONS,
        help="where objects stand: area (anywhere on a surface, also where it is hidden behind things "
        "standing on it) or pixels (on visible surface pixels, as the paper's SP)", frames_only=True,
    )  # fmt: skip
    hidden_support_gap_m: float = setting(0.02, low=0.0, high=1.0)
    max_depth_m: float = setting(3.5, low=0.1, high=100.0)
    min_projected_px: float = setting(16.0, low=0.0, high=10_000.0)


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

    @property
    def vertices_m(self) -> np.ndarray:
        """The asset's mesh vertices (N, 3) as placed: camera frame, metres."""
        return self.asset.mesh.vertices @ self.pose[:3, :3].T + self.pose[:3, 3]

    @property
    def hull_vertices_m(self) -> np.ndarray:
        """The asset's convex-hull vertices (K, 3) as placed (see ObjectAsset.hull_vertices)."""
        return self.asset.hull_vertices @ self.pose[:3, :3].T + self.pose[:3, 3]


def facing_yaw(surface: SupportSurface, base_uv_m: np.ndarray) -> float:
    """Yaw (radians) turning an object's -y side, a sprite's printed face, towards the camera."""
    toward = surface.to_plane_uv(np.zeros(3)) - base_uv_m
    return float(np.arctan2(toward[0], -toward[1]))


def upright_pose(surface: PlaneCoordinates, base_uv_m: np.ndarray, yaw_rad: float) -> np.ndarray:
    """Camera-from-object 4x4 pose standing an object on ``surface`` at ``base_uv_m``."""
    x_axis = np.cos(yaw_rad) * surface.axis_u + np.sin(yaw_rad) * surface.axis_v
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x_axis, np.cross(surface.normal, x_axis), surface.normal], axis=1)
    pose[:3, 3] = surface.from_plane_uv(base_uv_m)
    return pose


@dataclass(frozen=True, eq=False)
class PlaneObstacles:
    """Scene points above one surface: a k-d tree over their plane coordinates and heights."""

    tree: cKDTree | None
    heights_m: np.ndarray

    def moved(self, to_uv: Callable[[np.ndarray], np.ndarray]) -> PlaneObstacles:
        """The same points in other coordinates of the plane (``to_uv`` maps (N, 2) to them)."""
        return self if self.tree is None else PlaneObstacles(_tree(to_uv(self.tree.data)), self.heights_m)

    def plausible(self) -> bool:
        """Whether its fields are made as placement_space makes them (types, dtypes, one height
        per point), for one read back from the cache."""
        return (
            _plausible_tree(self.tree)
            and is_array(self.heights_m, "f", 1)
            and len(self.heights_m) == (0 if self.tree is None else self.tree.n)
        )

    def blocks(self, uv_m: np.ndarray, radius_m: float, height_m: float) -> bool:
        """Whether a point lower than ``height_m`` lies within ``radius_m`` of ``uv_m``."""
        if self.tree is None:
            return False
        near = self.tree.query_ball_point(uv_m, radius_m)
        return bool(near) and bool(np.any(self.heights_m[near] < height_m))

    def lowest_by_cell(self, low_uv_m: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """The lowest height (metres; inf for none) of the points in each SUPPORT_CELL_M cell of
        a grid (rows along v, columns along u) whose first cell starts at ``low_uv_m``."""
        lowest = np.full(shape, np.inf)
        if self.tree is not None:
            cell = np.floor((self.tree.data - low_uv_m) / SUPPORT_CELL_M).astype(np.int64)
            inside = np.all((cell >= 0) & (cell < [shape[1], shape[0]]), axis=1)
            np.minimum.at(lowest, (cell[inside, 1], cell[inside, 0]), self.heights_m[inside])
        return lowest


def plane_obstacles(points_m: np.ndarray, surface: PlaneCoordinates, clearance_m: float) -> PlaneObstacles:
    """The points (N, 3) higher than ``clearance_m`` above ``surface``, as PlaneObstacles: what
    an object standing on it must keep clear of (single frames and world placement alike)."""
    heights = surface.height_m(points_m)
    above = heights > clearance_m
    if not np.any(above):
        return PlaneObstacles(None, np.zeros(0))
    return PlaneObstacles(_tree(surface.to_plane_uv(points_m[above])), heights[above])


def _tree(uv_m: np.ndarray) -> cKDTree | None:
    """A k-d tree over plane points (N, 2), None for none. Split at sliding midpoints rather
    than medians: twice as fast to build, and queries answer the same for any tree's shape."""
    return cKDTree(uv_m, balanced_tree=False) if len(uv_m) else None


def _plausible_tree(tree: object) -> bool:
    """Whether ``tree`` is one _tree makes: None, or a k-d tree over finite plane points."""
    return tree is None or (isinstance(tree, cKDTree) and is_points(tree.data))


@dataclass(frozen=True, eq=False)
class SupportCells:
    """The cells base centres are drawn from by area (see PlacementSpace.supported_cells).

    Attributes:
        centres_uv_m: (K, 2) cell centres, in their plane's first surface's coordinates.
        owners: (K,) that surface's index.
        clearances_m: (K,) how far support reaches around each cell's centre.
        see_through_m: (K,) the distance from each cell's centre to the nearest point where
            the camera sees through the plane (inf for none).
        grid_rc: (K, 2) each cell's row (along v) and column (along u) in its plane's grid.
        near_outline: (K,) whether any point of the cell may lie on the plane's visible
            outline (its centre within CELL_REACH_M of it).
        lowest_obstacle_m: per plane (by its first surface's index), the lowest obstacle in
            each cell of its grid (see PlaneObstacles.lowest_by_cell).
    """

    centres_uv_m: np.ndarray
    owners: np.ndarray
    clearances_m: np.ndarray
    see_through_m: np.ndarray
    grid_rc: np.ndarray
    near_outline: np.ndarray
    lowest_obstacle_m: dict[int, np.ndarray]

    def plausible(self, count: int) -> bool:
        """Whether its fields are made as PlacementSpace.supported_cells makes them over
        ``count`` surfaces (types, dtypes, one row per cell, owners and planes among the
        surfaces), for one read back from the cache."""
        columns = (self.centres_uv_m, self.owners, self.clearances_m, self.see_through_m)
        rows = len(self.centres_uv_m) if isinstance(self.centres_uv_m, np.ndarray) else -1
        return (
            is_points(self.centres_uv_m)
            and is_array(self.owners, "i", 1)
            and bool(np.all((self.owners >= 0) & (self.owners < count)))
            and is_array(self.clearances_m, "f", 1)
            and is_array(self.see_through_m, "f", 1)
            and is_array(self.grid_rc, "i", 2)
            and self.grid_rc.shape[1:] == (2,)
            and is_array(self.near_outline, "b", 1)
            and all(len(column) == rows for column in (*columns, self.grid_rc, self.near_outline))
            and isinstance(self.lowest_obstacle_m, dict)
            and all(
                isinstance(plane, int) and 0 <= plane < count and is_array(lowest, "f", 2)
                for plane, lowest in self.lowest_obstacle_m.items()
            )
        )


@dataclass(frozen=True, eq=False)
class PlaneEvidence:
    """What the depth shows about one plane: where it is seen through, and where it is hidden
    behind something standing on it (k-d trees over plane coordinates, or None)."""

    see_through: cKDTree | None
    hidden: cKDTree | None

    def moved(self, to_uv: Callable[[np.ndarray], np.ndarray]) -> PlaneEvidence:
        """The same evidence in other coordinates of the plane (``to_uv`` maps (N, 2) to them)."""
        return PlaneEvidence(
            *(None if t is None else _tree(to_uv(t.data)) for t in (self.see_through, self.hidden))
        )

    def plausible(self) -> bool:
        """Whether its trees are ones placement_space makes, for one read back from the cache."""
        return _plausible_tree(self.see_through) and _plausible_tree(self.hidden)


def _plane_evidence(
    rays: np.ndarray,
    points_m: np.ndarray,
    surface: SupportSurface,
    hull: Polygon,
    clearance_m: float,
    gaps: shapely.Geometry | None = None,
) -> PlaneEvidence:
    """Crossings of the pixel rays (N, 3; z = 1) of the readings ``points_m`` (N, 3) with the
    plane, within 0.5 m of ``hull``. "See-through" where the scene is seen more than the noise
    tolerance beyond the plane: no support there. "Hidden" where the pixel sees a point above
    the plane whose foot lies inside ``hull``, and crosses the plane inside ``hull`` too:
    something standing on the surface hides the surface behind it, and the surface is taken
    to go on there no farther than the hull of what is seen of it. Seeing through a gap the
    plane's outline bridges (``gaps``, between slats: see SupportSurface.gaps_uv_m) is not
    seeing through the support: crossings in them count as neither."""
    with np.errstate(divide="ignore"):
        crossing_z = -surface.offset_m / (rays @ surface.normal)  # <= 0: never, or behind the camera
    ahead = np.flatnonzero(crossing_z > 0)
    crossing_uv = surface.to_plane_uv(rays[ahead] * crossing_z[ahead, None])
    near = _inside(hull.buffer(0.5), crossing_uv, np.ones(len(ahead), bool))
    kept = ahead[near]
    crossing_uv, crossing_z, points_m = crossing_uv[near], crossing_z[kept], points_m[kept]
    beyond = points_m[:, 2] > crossing_z + reading_tolerance_m(crossing_z, clearance_m)
    if gaps is not None and not gaps.is_empty:
        beyond &= ~_inside(gaps, crossing_uv, beyond)
    above = np.flatnonzero((surface.height_m(points_m) > clearance_m) & (points_m[:, 2] < crossing_z))
    foot_inside = np.zeros(len(points_m), bool)
    foot_inside[above] = _inside(hull, surface.to_plane_uv(points_m[above]), np.ones(len(above), bool))
    hidden = _inside(hull, crossing_uv, foot_inside)
    return PlaneEvidence(_tree(crossing_uv[beyond]), _tree(crossing_uv[hidden]))


def _inside(polygon: shapely.Geometry, uv_m: np.ndarray, among: np.ndarray) -> np.ndarray:
    """(N,) bool: which of the plane points (N, 2) flagged in ``among`` (N,) lie inside
    ``polygon`` (only those within its bounds are tested)."""
    inside = np.zeros(len(uv_m), bool)
    if polygon.is_empty:
        return inside
    low, high = np.array(polygon.bounds[:2]), np.array(polygon.bounds[2:])
    candidates = np.flatnonzero(among & np.all((uv_m >= low) & (uv_m <= high), axis=1))
    inside[candidates] = shapely.contains_xy(polygon, uv_m[candidates, 0], uv_m[candidates, 1])
    return inside


@dataclass(frozen=True, eq=False)
class PlacementSpace:
    """Where objects may stand in one scene; built once per scene and reused for every image.

    Support: a footprint point is supported where it lies on the visible outline of a
    surface of its plane (holes excluded; gaps between slats that the outline bridges
    included, for a footprint at least as wide as SupportSurface.gap_bridge_m, whose base
    then rests on the slats either side: see bridges), or where the surface is hidden behind something
    standing on it (within ``hidden_support_gap_m`` of a hidden plane point: the table is
    taken to go on behind the fruit bowl), and nowhere the camera sees through the plane.
    A footprint on hidden support must have no scene point above it at any height, as
    nothing is known of what is under a seen point there.

    Attributes:
        surfaces: the target support surfaces.
        focal_px: the camera's focal length (geometric mean of fx and fy), pixels.
        pixel_indices: per surface, the flat image indices (N,) of its mask pixels.
        pixel_uv_m: per surface, plane coordinates (N, 2) where those pixels' rays meet it.
        obstacles: per surface, the scene points more than ``clearance_m`` above it.
        same_plane: per surface, the indices of the surfaces on its plane (itself first of all
            of them by index).
        outline: per surface, the union of the visible outlines on its plane.
        hull: per surface, the convex hull of ``outline``.
        evidence: per surface, where its plane is seen through or hidden.
        gaps: per surface, the gaps the outlines on its plane bridge (SupportSurface.gaps_uv_m,
            grown by a quarter of the widest, GAP_EDGE_SHARE), an empty geometry for none.
        gap_bridge_m: per surface, the widest gap the outlines on its plane bridge (0 for none).
        cells_by_gap: what supported_cells found, by gap (filled as it is asked; a kept
            preparation holds it, see scene3d.io.analyses).
    """

    surfaces: tuple[SupportSurface, ...]
    focal_px: float
    pixel_indices: tuple[np.ndarray, ...]
    pixel_uv_m: tuple[np.ndarray, ...]
    obstacles: tuple[PlaneObstacles, ...]
    same_plane: tuple[tuple[int, ...], ...]
    outline: tuple[shapely.Geometry, ...]
    hull: tuple[Polygon, ...]
    evidence: tuple[PlaneEvidence, ...]
    gaps: tuple[shapely.Geometry, ...] = ()
    gap_bridge_m: tuple[float, ...] = ()
    cells_by_gap: dict[float, SupportCells] = field(default_factory=dict, repr=False)

    def plausible(self, count: int, image_shape: tuple[int, ...]) -> bool:
        """Whether it is made as placement_space makes one over ``count`` surfaces of an image of
        ``image_shape`` (types, dtypes, shapes, index ranges, finite coordinates; its
        ``surfaces``, kept apart, are not looked at), for one read back from the cache; values
        are not checked further."""
        fields = (self.pixel_indices, self.pixel_uv_m, self.obstacles, self.same_plane, self.outline)
        if not all(isinstance(f, tuple) and len(f) == count for f in (*fields, self.hull, self.evidence)):
            return False
        pixels = int(np.prod(image_shape))
        return (
            is_number(self.focal_px)
            and self.focal_px > 0
            and all(
                is_array(indices, "i", 1)
                and (len(indices) == 0 or (indices.min() >= 0 and indices.max() < pixels))
                and is_points(uv)
                and len(uv) == len(indices)
                for indices, uv in zip(self.pixel_indices, self.pixel_uv_m, strict=True)
            )
            and all(
                isinstance(obstacles, PlaneObstacles) and obstacles.plausible()
                for obstacles in self.obstacles
            )
            and all(
                isinstance(group, tuple)
                and len(group) > 0
                and all(isinstance(j, int) and 0 <= j < count for j in group)
                for group in self.same_plane
            )
            and all(outline.geom_type in ("Polygon", "MultiPolygon") for outline in self.outline)
            and all(hull.geom_type == "Polygon" for hull in self.hull)
            and all(
                isinstance(evidence, PlaneEvidence) and evidence.plausible() for evidence in self.evidence
            )
            and isinstance(self.cells_by_gap, dict)
            and all(
                is_number(gap) and isinstance(cells, SupportCells) and cells.plausible(count)
                for gap, cells in self.cells_by_gap.items()
            )
        )

    @functools.cached_property
    def pixel_offsets(self) -> np.ndarray:
        """Cumulative pixel counts (len(surfaces) + 1,) for drawing one pixel over all surfaces."""
        return np.cumsum([0] + [len(p) for p in self.pixel_indices])

    @functools.cached_property
    def pixels_by_u(self) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
        """Per surface, its pixels' order by plane coordinate u (indices into pixel_uv_m[i]) and
        their u in that order: the pixels within a range of u are one slice."""
        orders = [np.argsort(uv[:, 0], kind="stable") for uv in self.pixel_uv_m]
        return tuple((order, uv[order, 0]) for order, uv in zip(orders, self.pixel_uv_m, strict=True))

    def supported_cells(self, gap_m: float) -> SupportCells:
        """Where a base centre can be supported, for drawing positions by area: the
        SUPPORT_CELL_M squares tiling each plane's hull whose centre is supported (see support;
        ``gap_m`` as there), each with its clearance: about how far (metres) support reaches
        around its centre (a distance transform of the cells), and its distance to the nearest
        point where the camera sees through the plane. Computed once per gap."""
        if gap_m not in self.cells_by_gap:
            centres, owners, clearances = [np.zeros((0, 2))], [np.zeros(0, int)], [np.zeros(0)]
            grid_rc, near_outline, seen_past = [np.zeros((0, 2), int)], [np.zeros(0, bool)], [np.zeros(0)]
            lowest: dict[int, np.ndarray] = {}
            for index, (hull, group) in enumerate(zip(self.hull, self.same_plane, strict=True)):
                if group[0] != index or hull.is_empty:
                    continue
                low, high = np.array(hull.bounds[:2]), np.array(hull.bounds[2:])
                u, v = (
                    np.arange(a + SUPPORT_CELL_M / 2, b, SUPPORT_CELL_M)
                    for a, b in zip(low, high, strict=True)
                )
                grid = np.stack(np.meshgrid(u, v), axis=-1).reshape(-1, 2)
                supported = shapely.contains_xy(hull, grid[:, 0], grid[:, 1])
                supported[supported] = self._support_of(index, grid[supported], gap_m)[1]
                cells = np.pad(supported.reshape(len(v), len(u)), 1).astype(np.uint8)
                distance = ndimage.distance_transform_edt(cells)[1:-1, 1:-1]  # exact, and the same each run
                clearances.append((distance.ravel()[supported] - 0.5) * SUPPORT_CELL_M)
                see_through = self.evidence[index].see_through
                seen_past.append(
                    see_through.query(grid[supported])[0]
                    if see_through is not None and supported.any()
                    else np.full(int(supported.sum()), np.inf)
                )
                centres.append(grid[supported])
                owners.append(np.full(int(supported.sum()), index))
                grid_rc.append(np.stack(np.divmod(np.flatnonzero(supported), len(u)), axis=1))
                lowest[index] = self.obstacles[index].lowest_by_cell(low, (len(v), len(u)))
                near_outline.append(
                    shapely.dwithin(self.outline[index], shapely.points(grid[supported]), CELL_REACH_M)
                )
            self.cells_by_gap[gap_m] = SupportCells(
                np.concatenate(centres),
                np.concatenate(owners),
                np.concatenate(clearances),
                np.concatenate(seen_past),
                np.concatenate(grid_rc),
                np.concatenate(near_outline),
                lowest,
            )
        return self.cells_by_gap[gap_m]

    def cells_for(self, gap_m: float, reach_m: float, top_m: float) -> np.ndarray:
        """Indices into supported_cells(gap_m) of the cells a footprint of radius ``reach_m``
        may fit around (clearance within one cell of it: the support check decides), where the
        plane is seen through nowhere within ``reach_m - CELL_REACH_M`` of the centre (so
        within ``reach_m`` of every point of the cell), and that obstacles do not block
        wholly: an obstacle lower than ``top_m`` (any obstacle, where no
        point of the cell is on the visible outline, so that support there is hidden; see
        place_asset) in a cell whose centre lies within ``reach_m - sqrt(2) * SUPPORT_CELL_M``
        of the cell's centre is within ``reach_m`` of every point of the cell. Kept for the
        last MAX_CELL_CHOICES (reach, top) pairs."""
        key = (gap_m, reach_m, top_m)
        if key not in self._choices:
            cells = self.supported_cells(gap_m)
            usable = (cells.clearances_m >= reach_m - SUPPORT_CELL_M) & (
                cells.see_through_m >= reach_m - CELL_REACH_M
            )
            radius = reach_m / SUPPORT_CELL_M - np.sqrt(2.0)  # in cells
            if radius >= 0:
                steps = np.arange(-int(radius), int(radius) + 1)
                disc = (steps[:, None] ** 2 + steps[None, :] ** 2 <= radius**2).astype(np.uint8)
                for plane, lowest in cells.lowest_obstacle_m.items():
                    mine = np.flatnonzero(cells.owners == plane)
                    rows, cols = cells.grid_rc[mine, 0], cells.grid_rc[mine, 1]
                    below_top, any_height = (
                        cv2.dilate((lowest < height).astype(np.uint8), disc).astype(bool)[rows, cols]
                        for height in (top_m, np.inf)
                    )
                    usable[mine] &= ~np.where(cells.near_outline[mine], below_top, any_height)
            if len(self._choices) >= MAX_CELL_CHOICES:
                self._choices.clear()
            self._choices[key] = np.flatnonzero(usable)
        return self._choices[key]

    @functools.cached_property
    def _choices(self) -> dict[tuple[float, float, float], np.ndarray]:
        return {}

    def _support_of(self, index: int, points_uv_m: np.ndarray, gap_m: float) -> tuple[np.ndarray, np.ndarray]:
        """(N,) bool twice: which plane points (N, 2) lie on the visible outline of surface
        ``index``'s plane, and which are supported there at all (outline or hidden support)."""
        on_outline = shapely.contains_xy(self.outline[index], points_uv_m[:, 0], points_uv_m[:, 1])
        supported = on_outline.copy()
        hidden = self.evidence[index].hidden
        if hidden is not None and not on_outline.all():
            distance, _ = hidden.query(points_uv_m[~on_outline], distance_upper_bound=gap_m)
            supported[~on_outline] = np.isfinite(distance)
        return on_outline, supported

    def support(self, index: int, points_uv_m: np.ndarray, gap_m: float) -> str | None:
        """How plane points (N, 2) are supported on surface ``index``'s plane: "seen" (all on
        the visible outline), "hidden" (some only on hidden support), or None (not all)."""
        on_outline, supported = self._support_of(index, points_uv_m, gap_m)
        return "seen" if on_outline.all() else "hidden" if supported.all() else None

    def bridges(self, index: int, points_uv_m: np.ndarray, reach_m: float) -> bool:
        """Whether a footprint of radius ``reach_m`` (metres) whose points (N, 2) are supported
        may rest there across the gaps of surface ``index``'s plane: it touches none, or it is
        at least as wide as the widest (its base then reaches the slats either side)."""
        if not self.gaps or self.gaps[index].is_empty or 2.0 * reach_m >= self.gap_bridge_m[index]:
            return True
        return not np.any(shapely.contains_xy(self.gaps[index], points_uv_m[:, 0], points_uv_m[:, 1]))

    def seen_through(self, index: int, uv_m: np.ndarray, radius_m: float) -> bool:
        """Whether the camera sees past the plane anywhere within ``radius_m`` of ``uv_m``."""
        tree = self.evidence[index].see_through
        return tree is not None and tree.query_ball_point(uv_m, radius_m, return_length=True) > 0


def _same_plane(a: SupportSurface, b: SupportSurface) -> bool:
    return abs(a.offset_m - b.offset_m) < 1e-3 and float(a.normal @ b.normal) > np.cos(np.radians(0.1))


PLACEMENT_RECORDS = (PlacementSpace, PlaneObstacles, PlaneEvidence, SupportCells)
"""The dataclasses a PlacementSpace is made of (for keeping one, see scene3d.store.cache)."""


GAP_EDGE_SHARE = 0.25
"""A bridged gap (SupportSurface.gaps_uv_m) is grown by this share of the widest gap bridged, for
the crossings of rays seen through it just beside its outline (pixel-sized)."""


def _outline_on(surface: SupportSurface, other: SupportSurface) -> shapely.Geometry:
    """``other``'s outline in ``surface``'s plane coordinates (the two share a plane)."""
    return shapely.transform(other.polygon, lambda uv: surface.to_plane_uv(other.from_plane_uv(uv)))


def _gaps_on(surface: SupportSurface, others: list[SupportSurface]) -> tuple[shapely.Geometry, float]:
    """The gaps ``others``' outlines bridge (grown, see GAP_EDGE_SHARE), in ``surface``'s plane
    coordinates, and the widest gap bridged (metres); all share a plane."""
    widest = max([0.0, *(other.gap_bridge_m for other in others if other.gaps_uv_m)])
    rings = [
        shapely.transform(Polygon(ring), lambda uv, o=other: surface.to_plane_uv(o.from_plane_uv(uv)))
        for other in others
        for ring in other.gaps_uv_m
    ]
    if not rings:
        return Polygon(), 0.0
    gaps = shapely.union_all(rings).buffer(GAP_EDGE_SHARE * widest)
    shapely.prepare(gaps)
    return gaps, widest


def placement_space(
    scene: Scene, surfaces: list[SupportSurface] | tuple[SupportSurface, ...], clearance_m: float = 0.02
) -> PlacementSpace:
    """The placement space of ``scene`` over ``surfaces``; ``clearance_m`` as in PlacementParams."""
    rays = scene.intrinsics.pixel_rays()[scene.valid_depth]
    points = rays * scene.depth_m[scene.valid_depth, None].astype(np.float64)
    pixel_indices, pixel_uv = [], []
    for surface in surfaces:
        flat = np.flatnonzero(surface.mask)
        rows, cols = np.divmod(flat, scene.intrinsics.width)
        on_plane = surface.pixels_on_plane_m(np.stack([cols, rows], axis=1), scene.intrinsics)
        pixel_indices.append(flat)
        pixel_uv.append(surface.to_plane_uv(on_plane))
    groups = tuple(tuple(j for j, other in enumerate(surfaces) if _same_plane(s, other)) for s in surfaces)
    outlines: list[shapely.Geometry] = []
    hulls: list[Polygon] = []
    evidence: list[PlaneEvidence] = []
    obstacles: list[PlaneObstacles] = []
    gaps: list[tuple[shapely.Geometry, float]] = []
    for index, surface in enumerate(surfaces):
        gaps.append(_gaps_on(surface, [surfaces[j] for j in groups[index]]))
        outline = shapely.union_all([_outline_on(surface, surfaces[j]) for j in groups[index]])
        shapely.prepare(outline)
        outlines.append(outline)
        hulls.append(outline.convex_hull)
        shapely.prepare(hulls[-1])
        first = groups[index][0]
        if first == index:
            evidence.append(_plane_evidence(rays, points, surface, hulls[-1], clearance_m, gaps[-1][0]))
            obstacles.append(plane_obstacles(points, surface, clearance_m))
        else:  # the plane's first surface has it: only the plane coordinates differ

            def to_uv(
                uv: np.ndarray, source: SupportSurface = surfaces[first], target: SupportSurface = surface
            ) -> np.ndarray:
                return target.to_plane_uv(source.from_plane_uv(uv))

            evidence.append(evidence[first].moved(to_uv))
            obstacles.append(obstacles[first].moved(to_uv))
    return PlacementSpace(
        tuple(surfaces),
        float(np.sqrt(scene.intrinsics.fx * scene.intrinsics.fy)),
        tuple(pixel_indices),
        tuple(pixel_uv),
        tuple(obstacles),
        groups,
        tuple(outlines),
        tuple(hulls),
        tuple(evidence),
        tuple(g for g, _ in gaps),
        tuple(w for _, w in gaps),
    )


def _draw_position(
    space: PlacementSpace, rng: np.random.Generator, params: PlacementParams, cells: np.ndarray | None
) -> tuple[int, np.ndarray] | None:
    """A surface index and base centre (plane coordinates) drawn as ``params.positions`` says:
    for "area" from ``cells`` (indices into space.supported_cells, see PlacementSpace.cells_for);
    None when there is nowhere to draw from."""
    if params.positions == "pixels":
        offsets = space.pixel_offsets
        draw = int(rng.integers(offsets[-1]))
        index = int(np.searchsorted(offsets, draw, side="right") - 1)
        return index, space.pixel_uv_m[index][draw - offsets[index]]
    if cells is None or len(cells) == 0:
        return None
    supported = space.supported_cells(params.hidden_support_gap_m)
    cell = int(cells[rng.integers(len(cells))])
    offset = rng.uniform(-SUPPORT_CELL_M / 2, SUPPORT_CELL_M / 2, 2)
    return int(supported.owners[cell]), supported.centres_uv_m[cell] + offset


def _unit_disc_pattern() -> np.ndarray:
    """The centre and two rings (8 points at half radius, 16 at the rim) of a unit disc (25, 2)."""
    rings = [
        fraction * np.stack([np.cos(a), np.sin(a)], axis=1)
        for fraction, a in (
            (0.5, np.linspace(0, 2 * np.pi, 8, endpoint=False)),
            (1.0, np.linspace(0, 2 * np.pi, 16, endpoint=False)),
        )
    ]
    return np.concatenate([np.zeros((1, 2)), *rings])


_UNIT_DISC = _unit_disc_pattern()


def disc_points(centre_uv_m: np.ndarray, radius_m: float) -> np.ndarray:
    """The centre and two rings (8 and 16 points) of a disc, plane coordinates (25, 2)."""
    return centre_uv_m + radius_m * _UNIT_DISC


def choose_rest(asset: ObjectAsset, rng: np.random.Generator, upright_probability: float) -> RestingPose:
    """Upright with ``upright_probability``, else a lying stable pose by its probability."""
    poses = asset.resting_poses
    if len(poses) == 1 or rng.random() < upright_probability:
        return poses[0]
    weights = np.array([p.probability for p in poses[1:]])
    return poses[1 + int(rng.choice(len(weights), p=weights / weights.sum()))]


class Cylinder(NamedTuple):
    """An upright cylinder standing on a level surface: its base centre (3,) in the camera (or
    world) frame, its radius and height, metres."""

    base_m: np.ndarray
    radius_m: float
    height_m: float


def cylinders_meet(surface: PlaneCoordinates, one: Cylinder, other: Cylinder, margin_m: float) -> bool:
    """Whether ``one``, standing on ``surface``, meets ``other`` (standing on the same surface or
    another level one), each kept ``margin_m`` apart; heights along the surface's normal."""
    rise = float(surface.height_m(other.base_m))
    if rise >= one.height_m + margin_m or rise + other.height_m <= -margin_m:
        return False
    across = other.base_m - one.base_m
    across = across - (across @ surface.normal) * surface.normal
    return bool(np.linalg.norm(across) < one.radius_m + other.radius_m + margin_m)


def place_asset(
    space: PlacementSpace,
    asset: ObjectAsset,
    rng: np.random.Generator,
    params: PlacementParams,
    placed: tuple[Placement, ...],
    refusals: Counter[str] | None = None,
) -> Placement | None:
    """A placement of ``asset`` clear of the scene and of ``placed``, or None after the attempts.

    Base centres are drawn as ``params.positions`` says. A position beyond ``max_depth_m`` or
    where the object would look smaller than ``min_projected_px`` is refused, and counted in
    ``refusals`` (by reason) if given. The footprint disc is supported (see PlacementSpace),
    meets no other object's cylinder, and contains no scene point between ``clearance_m`` and
    the object's height (plus margin) above the surface.
    """
    rest = choose_rest(asset, rng, params.upright)
    size_m = max(rest.height_m, 2.0 * rest.footprint_radius_m)
    cells = None
    if params.positions == "area":  # the smallest footprint and top any view may stand with
        smallest = min([rest.footprint_radius_m, *(view.asset.footprint_radius_m for view in asset.views)])
        lowest = min([rest.height_m, *(view.asset.height_m for view in asset.views)])
        cells = space.cells_for(
            params.hidden_support_gap_m, smallest + params.margin_m, lowest + params.margin_m
        )
    for _ in range(params.attempts_per_object):
        drawn = _draw_position(space, rng, params, cells)
        if drawn is None:
            return None
        index, uv = drawn
        surface = space.surfaces[index]
        depth = float(surface.from_plane_uv(uv)[2])
        refusal = None
        if depth > params.max_depth_m:
            refusal = f"farther than {params.max_depth_m:g} m"
        elif space.focal_px * size_m < params.min_projected_px * depth:
            refusal = f"smaller than {params.min_projected_px:g} px"
        view = asset
        if refusal is None and asset.views:
            view, refusal = _sprite_view(asset, surface.from_plane_uv(uv), surface.normal, rng, params)
        if refusal is not None:
            if refusals is not None:
                refusals[refusal] += 1
            continue
        standing = (
            rest if view is asset else RestingPose(np.eye(4), view.footprint_radius_m, view.height_m, 1.0)
        )
        reach = standing.footprint_radius_m + params.margin_m
        if asset.is_sprite:
            jitter = np.radians(params.sprite_yaw_jitter_deg)
            yaw = facing_yaw(surface, uv) + float(rng.uniform(-jitter, jitter))
        else:
            yaw = float(rng.uniform(0.0, 2.0 * np.pi))
        disc = disc_points(uv, reach)
        support = space.support(index, disc, params.hidden_support_gap_m)
        if support is None or not space.bridges(index, disc, reach) or space.seen_through(index, uv, reach):
            continue
        # over hidden support nothing is known under a seen point (a box's top): any blocks
        top = standing.height_m + params.margin_m if support == "seen" else np.inf
        if space.obstacles[index].blocks(uv, reach, top):
            continue
        base = surface.from_plane_uv(uv)
        if any(
            cylinders_meet(
                surface,
                Cylinder(base, reach, standing.height_m),
                Cylinder(
                    space.surfaces[other.surface_index].from_plane_uv(other.base_uv_m),
                    other.footprint_radius_m,
                    other.height_m,
                ),
                params.margin_m,
            )
            for other in placed
        ):
            continue
        pose = upright_pose(surface, uv, yaw) @ standing.transform
        return Placement(view, pose, index, uv, yaw, standing.footprint_radius_m, standing.height_m)
    return None


def _sprite_view(
    asset: ObjectAsset, base_m: np.ndarray, up: np.ndarray, rng: np.random.Generator, params: PlacementParams
) -> tuple[ObjectAsset, str | None]:
    """The view of a multi-view sprite a camera at the origin sees of it standing at ``base_m``:
    one of those photographed from the elevation nearest the camera's over the object's centre
    (drawn among them), and why not if no view lies within ``sprite_elevation_slack_deg``."""
    centre = base_m + 0.5 * asset.height_m * up
    towards = -centre / np.linalg.norm(centre)
    elevation = float(np.degrees(np.arcsin(np.clip(towards @ up, -1.0, 1.0))))
    gaps = np.array([abs(v.elevation_deg - elevation) for v in asset.views])
    if gaps.min() > params.sprite_elevation_slack_deg:
        return asset, "seen from an elevation none of its views covers"
    nearest = np.flatnonzero(gaps <= gaps.min() + 1e-9)
    return asset.views[int(nearest[rng.integers(len(nearest))])].asset, None
