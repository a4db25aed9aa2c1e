"""Support surfaces: the connected image regions of a scene's level planes, outlined on their
planes, bounded by what their pixels cover, and told floor from furniture.

Conventions: camera frame (OpenCV), metres; plane coordinates (u, v) as in
scene3d.geometry_records.PlaneCoordinates.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import cv2
import numpy as np
import shapely
import shapely.affinity
from shapely.geometry import Polygon

from scene3d.geometry_records import Gravity, PlaneParams, SupportSurface, plane_frame, rays_to_plane
from scene3d.plane_fitting import level_planes
from scene3d.point_cloud import SceneCloud
from scene3d.scene import Scene
from scene3d.sensor import reading_tolerance_m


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
        on_plane = rays_to_plane(scene.intrinsics, stride * simplified.astype(np.float64), normal, offset)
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
