"""The scene's light: which one lights and shadows the inserted objects, and their cast shadows.

A light is one of three kinds (SceneLight.kind):

- ``overhead``: a soft area light above the scene. Objects are lit from above and cast only the
  soft contact shadow of scene3d.appearance (no direction to throw a shadow along).
- ``directional``: one dominant direction plus ambient light. Objects are lit from it and cast a
  shadow along it onto the scene (its depth) and onto the other objects, found with a shadow map:
  each object's depth seen from the light, against which every pixel's 3D point is tested.
- ``none``: no shadows at all (objects keep the renderer's overhead key light).

``--light AZ,EL`` gives the direction in degrees: elevation above the horizon (90 = straight
overhead) and azimuth about the up axis, measured from the camera's viewing direction towards its
right (0: the light stands beyond the scene and shadows fall towards the camera; 90: it stands to
the right and shadows fall to the left; 180: behind the camera). ``auto`` estimates the direction
from the frame's own shadows (estimate_light) where the evidence holds and falls back to overhead
otherwise, saying which it did in SceneLight.source.

Directions are unit vectors in the OpenCV camera frame; ``travel`` is the way the light goes
(from the light into the scene), the opposite of the direction towards it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from scene3d.camera import Intrinsics
from scene3d.checks import is_number
from scene3d.compose import Layer
from scene3d.errors import excerpt
from scene3d.geometry import SupportSurface
from scene3d.render import Lighting, RenderedObject, Renderer, canvas_window, look_along
from scene3d.scene import Scene

LIGHT_MODES = ("auto", "overhead", "none")
"""The named ``--light`` modes; the fourth form is a direction, ``AZ,EL`` in degrees."""

MIN_ELEVATION_DEG = 10.0
"""The lowest light a direction may have (a lower one throws shadows across the whole room)."""


@dataclass(frozen=True)
class LightRequest:
    """What a user asked for: ``mode`` of LIGHT_MODES or ``"direction"`` with its angles."""

    mode: str
    azimuth_deg: float = 0.0
    elevation_deg: float = 90.0


def parse_light(text: str) -> LightRequest:
    """The LightRequest a ``--light`` value spells (AZ in -360 to 360, taken modulo 360; EL in
    MIN_ELEVATION_DEG-90); ValueError naming what is wrong."""
    value = text.strip().lower() if isinstance(text, str) else text
    if value in LIGHT_MODES:
        return LightRequest(value)
    parts = value.split(",") if isinstance(value, str) and value.isascii() else []
    try:
        azimuth, elevation = (float(p) for p in parts)
    except ValueError:
        raise ValueError(
            f"unknown light {excerpt(text)} (use {', '.join(LIGHT_MODES)} or AZ,EL in degrees, e.g. 30,60)"
        ) from None
    if not (math.isfinite(azimuth) and math.isfinite(elevation)):
        raise ValueError(f"light {excerpt(text)}: the angles must be finite numbers")
    if not -360.0 <= azimuth <= 360.0:
        raise ValueError(f"light {excerpt(text)}: azimuth {azimuth:.12g} is outside -360 to 360 degrees")
    if not MIN_ELEVATION_DEG <= elevation <= 90.0:
        raise ValueError(
            f"light {excerpt(text)}: elevation {elevation:.12g} is outside {MIN_ELEVATION_DEG:g}-90 degrees "
            "above the horizon"
        )
    azimuth = azimuth % 360.0
    return LightRequest("direction", 0.0 if azimuth >= 360.0 or azimuth == 0.0 else azimuth, elevation)


def canonical_light(text: str) -> str:
    """The one spelling of a ``--light`` value (``" Overhead"`` -> ``overhead``, ``-30,60.0`` ->
    ``330,60``), so two spellings of one light are one setting; a value that is no light is
    returned as it is (CompositeParams.check_between refuses it)."""
    try:
        request = parse_light(text)
    except ValueError:
        return text
    if request.mode != "direction":
        return request.mode
    return f"{request.azimuth_deg:.12g},{request.elevation_deg:.12g}"


@dataclass(frozen=True)
class SceneLight:
    """The light a scene's composites are lit and shadowed by.

    Attributes:
        kind: "overhead", "directional" or "none" (see the module's docstring).
        travel: unit (3,) direction the light travels, camera frame (gravity's for overhead).
        darkness: share of the light a cast shadow takes away, 0-1 (directional only).
        source: how it was chosen, for the records (e.g. "asked: 30,60", "estimated from the
            frame's shadows: ...", "overhead: no shadows of standing objects found").
        azimuth_deg, elevation_deg: the direction towards the light (see the module's
            docstring; 0 and 90 for overhead and none).
    """

    kind: str
    travel: tuple[float, float, float]
    darkness: float
    source: str
    azimuth_deg: float = 0.0
    elevation_deg: float = 90.0

    def record(self) -> dict:
        """What a composite's record says of it (angles rounded to 0.1 degree)."""
        return {
            "kind": self.kind, "azimuth_deg": round(self.azimuth_deg, 1),
            "elevation_deg": round(self.elevation_deg, 1), "darkness": round(self.darkness, 3),
            "source": self.source,
        }  # fmt: skip

    def plausible(self) -> bool:
        """Whether it is made as scene_light makes one, for one read back from the cache."""
        return (
            self.kind in ("overhead", "directional", "none")
            and len(self.travel) == 3
            and all(is_number(t) for t in self.travel)
            and abs(math.hypot(*self.travel) - 1.0) < 1e-6
            and is_number(self.darkness)
            and 0.0 <= self.darkness <= 1.0
            and isinstance(self.source, str)
            and is_number(self.azimuth_deg)
            and is_number(self.elevation_deg)
        )


def horizontal_frame(down: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(forward, right, up): the camera's viewing direction levelled (perpendicular to gravity),
    the horizontal direction to its right, and up (all unit, camera frame). ``down`` is gravity."""
    up = -np.asarray(down, np.float64) / np.linalg.norm(down)
    forward = np.array([0.0, 0.0, 1.0]) - up[2] * up
    if np.linalg.norm(forward) < 1e-6:  # looking straight down or up: the image's up is forward
        forward = np.array([0.0, -1.0, 0.0]) - up[1] * up
    forward /= np.linalg.norm(forward)
    return forward, np.cross(-up, forward), up


def travel_from_angles(down: np.ndarray, azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """The unit travel direction (3,) of a light at ``azimuth_deg``/``elevation_deg`` (see the
    module's docstring) for a camera with gravity ``down``."""
    forward, right, up = horizontal_frame(down)
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    towards = math.cos(el) * (math.cos(az) * forward + math.sin(az) * right) + math.sin(el) * up
    return -towards / np.linalg.norm(towards)


def angles_of(down: np.ndarray, travel: np.ndarray) -> tuple[float, float]:
    """(azimuth, elevation) in degrees of a light travelling along ``travel`` (the inverse of
    travel_from_angles)."""
    forward, right, up = horizontal_frame(down)
    towards = -np.asarray(travel, np.float64)
    elevation = math.degrees(math.asin(float(np.clip(towards @ up, -1.0, 1.0))))
    azimuth = math.degrees(math.atan2(float(towards @ right), float(towards @ forward))) % 360.0
    return (0.0 if azimuth > 360.0 - 1e-9 else azimuth), elevation


def scene_light(
    request: LightRequest,
    scene: Scene,
    surfaces: tuple[SupportSurface, ...],
    down: np.ndarray,
    darkness: float,
) -> SceneLight:
    """The SceneLight for ``request`` on a scene whose gravity is ``down`` (camera frame): a given
    direction casts shadows of ``darkness``; ``auto`` uses estimate_light over ``surfaces``
    where its evidence holds."""
    down = np.asarray(down, np.float64)
    overhead = _tuple(down)
    if request.mode in ("overhead", "none"):
        return SceneLight(request.mode, overhead, 0.0, f"asked: {request.mode}")
    if request.mode == "direction":
        travel = travel_from_angles(down, request.azimuth_deg, request.elevation_deg)
        source = f"asked: {request.azimuth_deg:.12g},{request.elevation_deg:.12g}"
        return SceneLight(
            "directional", _tuple(travel), float(darkness), source, request.azimuth_deg, request.elevation_deg
        )
    estimate = estimate_light(scene, surfaces, down)
    if estimate.travel is None:
        return SceneLight("overhead", overhead, 0.0, f"overhead: {estimate.reason}")
    return SceneLight(
        "directional", _tuple(estimate.travel), estimate.darkness, estimate.reason,
        estimate.azimuth_deg, estimate.elevation_deg,
    )  # fmt: skip


def _tuple(vector: np.ndarray) -> tuple[float, float, float]:
    unit = np.asarray(vector, np.float64) / np.linalg.norm(vector)
    return float(unit[0]), float(unit[1]), float(unit[2])


# --- estimating the direction from the frame's own shadows --------------------------------------


@dataclass(frozen=True)
class LightEstimate:
    """What estimate_light found: the travel direction and darkness where the evidence holds
    (else None and 0) and a line saying why (the angles and contrast, or what was missing)."""

    travel: np.ndarray | None
    darkness: float
    reason: str
    azimuth_deg: float = 0.0
    elevation_deg: float = 90.0
    contrast: float = 1.0


@dataclass(frozen=True)
class EstimateParams:
    """How estimate_light searches and when it trusts what it finds.

    Attributes:
        object_heights_m: points this high above a support surface are its standing objects.
        reach_m: support within this distance of their footprints is compared, lit against shadowed.
        footprint_margin_m: support this close to a footprint is left out (its contact shadow
            darkens it from every direction).
        cell_m: the plane grid predicted shadows are drawn on.
        azimuth_step_deg, elevations_deg: the candidate directions.
        max_contrast: the best direction's shadowed support must be at most this bright
            relative to the lit support (mean linear luminances)...
        min_margin: ...and darker by at least this much than the median candidate's...
        min_shadow_px: ...over at least this many pixels...
        agree_deg, min_agreeing, min_agreeing_share: ...and at least ``min_agreeing`` of the
            objects, and this share of those with a shadow, each read alone, find their best
            direction within ``agree_deg`` of it, for the estimate to be used (a room's furniture
            often throws its shadow out of view, so a share, not a majority).
        max_points: standing-object points kept (evenly) for the search.
    """

    object_heights_m: tuple[float, float] = (0.015, 0.6)
    reach_m: float = 0.4
    footprint_margin_m: float = 0.02
    cell_m: float = 0.01
    azimuth_step_deg: float = 10.0
    elevations_deg: tuple[float, ...] = tuple(float(e) for e in range(20, 90, 5))
    max_contrast: float = 0.8
    min_margin: float = 0.08
    min_shadow_px: int = 200
    agree_deg: float = 30.0
    min_agreeing: int = 2
    min_agreeing_share: float = 0.2
    max_points: int = 6000


@dataclass(frozen=True, eq=False)
class _Evidence:
    """One standing object's evidence: its points (plane uv (N, 2), heights (N,)), the support
    pixels around it beyond every object's footprint margin (plane uv (M, 2), linear luminance
    (M,)), the plane grid (origin uv, shape) they are drawn on and the pixels' cells in it (M,)
    as flat indices into the grid (row-major, ``shape[0]`` columns)."""

    surface: SupportSurface
    points_uv: np.ndarray
    heights_m: np.ndarray
    pixels_uv: np.ndarray
    luminance: np.ndarray
    grid_origin: np.ndarray
    grid_shape: tuple[int, int]
    pixel_cells: np.ndarray


def estimate_light(
    scene: Scene,
    surfaces: tuple[SupportSurface, ...],
    down: np.ndarray,
    params: EstimateParams = EstimateParams(),
) -> LightEstimate:
    """The dominant light's direction from the shadows the frame's standing objects cast on its
    support ``surfaces`` (gravity ``down``, camera frame): every candidate direction (azimuth
    steps x elevations) projects those objects' 3D points (from the depth) along it onto their
    surface, and the direction whose predicted shadow best separates dark support from the lit
    support around the objects (Fisher's
    criterion on linear luminance: the squared gap of the means over the sum of the variances)
    wins. It is used only where the evidence holds (EstimateParams' gates: enough shadowed
    support, dark enough, darker than most directions', and the objects' own best directions
    agreeing with it, as a real light's shadows do and dark textures do not); else the reason."""
    evidence = [e for s in surfaces for e in _object_evidence(scene, s, params)]
    if not evidence:
        return LightEstimate(None, 0.0, "no standing objects on the support surfaces to read shadows from")
    down = np.asarray(down, np.float64)
    candidates = [
        (float(az), el)
        for el in params.elevations_deg
        for az in np.arange(0.0, 360.0, params.azimuth_step_deg)
    ]
    pooled, own = [], []  # (score, contrast, pixels) per candidate; each object's scores per candidate
    for azimuth, elevation in candidates:
        travel = travel_from_angles(down, azimuth, elevation)
        split = [_split(item, travel, params) for item in evidence]
        pooled.append(_separation([np.concatenate(x) for x in zip(*split, strict=True)], params))
        own.append([_separation(pair, params)[0] for pair in split])
    best = int(np.argmax([score for score, _, _ in pooled]))
    _, contrast, pixels = pooled[best]
    azimuth, elevation = candidates[best]
    margin = float(np.median([c for _, c, _ in pooled])) - contrast
    found = f"az {azimuth:g}, el {elevation:g}: shadowed support at {contrast:.2f} of the lit, {pixels} px"
    chosen = travel_from_angles(down, azimuth, elevation)
    voters = [scores for scores in np.array(own).T if max(scores) > 0]
    agree = sum(
        _angle_deg(chosen, travel_from_angles(down, *candidates[int(np.argmax(scores))])) <= params.agree_deg
        for scores in voters
    )
    found += f"; {agree} of {len(voters)} objects agree"
    if (
        pixels < params.min_shadow_px
        or contrast > params.max_contrast
        or margin < params.min_margin
        or agree < max(params.min_agreeing, math.ceil(params.min_agreeing_share * len(voters)))
    ):
        return LightEstimate(
            None,
            0.0,
            f"no clear shadow direction (best {found}; margin {margin:.2f})",
            azimuth,
            elevation,
            contrast,
        )
    darkness = float(np.clip(1.0 - contrast, 0.1, 0.8))
    return LightEstimate(
        chosen, darkness, f"estimated from the frame's shadows: {found}", azimuth, elevation, contrast
    )


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(float(np.clip(a @ b, -1.0, 1.0))))


def _split(item: _Evidence, travel: np.ndarray, params: EstimateParams) -> tuple[np.ndarray, np.ndarray]:
    """(shadowed, lit) luminances of an object's support pixels under a light along ``travel``."""
    inside = _predicted_shadow(item, travel, params)
    return item.luminance[inside], item.luminance[~inside]


def _separation(pair: tuple[np.ndarray, np.ndarray], params: EstimateParams) -> tuple[float, float, int]:
    """(Fisher's criterion, contrast of the means shadowed/lit, shadowed pixels) of (shadowed, lit)
    luminances; (0, 1, n) with fewer than ``params.min_shadow_px`` on either side (for one object,
    a quarter of it)."""
    shade, light = pair
    if min(len(shade), len(light)) < params.min_shadow_px // 4:
        return 0.0, 1.0, len(shade)
    gap = float(light.mean() - shade.mean())
    score = max(gap, 0.0) * gap / float(light.var() + shade.var() + 1e-12)
    return score, float(shade.mean() / max(float(light.mean()), 1e-6)), len(shade)


def _object_evidence(scene: Scene, surface: SupportSurface, params: EstimateParams) -> list[_Evidence]:
    """Each object standing on a support surface (a connected group of points above it) with the
    support around it, where there are enough of both."""
    depth = scene.depth_m
    valid = np.isfinite(depth) & (depth > 0)
    points = scene.intrinsics.backproject(np.where(valid, depth, 0.0))
    heights = surface.height_m(points)
    low, high = params.object_heights_m
    pixels_uv = surface.to_plane_uv(points[surface.mask & valid])
    if len(pixels_uv) < params.min_shadow_px:
        return []
    lo, hi = pixels_uv.min(axis=0) - params.reach_m, pixels_uv.max(axis=0) + params.reach_m
    standing = valid & ~surface.mask & (heights > low) & (heights < high)
    points_uv = surface.to_plane_uv(points[standing])
    near = np.all((points_uv >= lo) & (points_uv <= hi), axis=1)
    points_uv, object_heights = points_uv[near], heights[standing][near]
    if len(points_uv) < 50:
        return []
    keep = np.linspace(0, len(points_uv) - 1, min(len(points_uv), params.max_points)).astype(int)
    points_uv, object_heights = points_uv[keep], object_heights[keep]
    shape = tuple(int(n) for n in np.ceil((hi - lo) / params.cell_m).astype(int) + 1)
    footprints = _drawn(points_uv, lo, shape, params.cell_m)
    count, labels = cv2.connectedComponents(_dilated(footprints, 1.0).astype(np.uint8), connectivity=8)
    point_cells = _cells(points_uv, lo, params.cell_m)
    point_labels = labels[point_cells[:, 1], point_cells[:, 0]]
    cells = _cells(pixels_uv, lo, params.cell_m)
    margin = _dilated(footprints, params.footprint_margin_m / params.cell_m)[cells[:, 1], cells[:, 0]]
    luminance = _luminance(scene.rgb)[surface.mask & valid]
    items = []
    for label in range(1, count):
        mine = point_labels == label
        if mine.sum() < 50:
            continue
        reach = _dilated(labels == label, params.reach_m / params.cell_m)[cells[:, 1], cells[:, 0]] & ~margin
        if reach.sum() < params.min_shadow_px:
            continue
        near_uv = pixels_uv[reach]  # the object's own grid: just what its support pixels cover
        origin = near_uv.min(axis=0) - params.cell_m
        own_shape = tuple(
            int(n) for n in np.ceil((near_uv.max(axis=0) - origin) / params.cell_m).astype(int) + 2
        )
        own_cells = _cells(near_uv, origin, params.cell_m)
        items.append(
            _Evidence(
                surface,
                points_uv[mine],
                object_heights[mine],
                near_uv,
                luminance[reach],
                origin,
                own_shape,
                own_cells[:, 1] * own_shape[0] + own_cells[:, 0],
            )
        )
    return items


def _luminance(rgb: np.ndarray) -> np.ndarray:
    """Linear-light luminance (H, W) float32 of an sRGB uint8 image (H, W, 3)."""
    srgb = rgb.astype(np.float32) / 255.0
    linear = np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)
    return (linear @ np.array([0.2126, 0.7152, 0.0722], np.float32)).astype(np.float32)


def _cells(uv: np.ndarray, origin: np.ndarray, cell_m: float) -> np.ndarray:
    """Grid cells (N, 2) as (column, row) of plane coordinates (N, 2)."""
    return np.floor((uv - origin) / cell_m).astype(np.int64)


def _drawn(uv: np.ndarray, origin: np.ndarray, shape: tuple[int, int], cell_m: float) -> np.ndarray:
    """A (rows, columns) = ``shape[::-1]`` boolean grid with the cells of ``uv`` set, closed over
    the gaps between neighbouring points (one cell)."""
    grid = np.zeros((shape[1], shape[0]), np.uint8)
    cells = _cells(uv, origin, cell_m)
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < shape[0]) & (cells[:, 1] >= 0) & (cells[:, 1] < shape[1])
    grid[cells[inside, 1], cells[inside, 0]] = 1
    return cv2.morphologyEx(grid, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)) > 0


def _dilated(grid: np.ndarray, radius_cells: float) -> np.ndarray:
    """A boolean grid grown by a disc of ``radius_cells``."""
    size = 2 * math.ceil(radius_cells) + 1
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    return cv2.dilate(grid.astype(np.uint8), kernel) > 0


def _predicted_shadow(item: _Evidence, travel: np.ndarray, params: EstimateParams) -> np.ndarray:
    """Which of a surface's pixels (M,) the standing objects' points shadow along ``travel``."""
    normal = np.asarray(item.surface.normal, np.float64)
    down_rate = -float(travel @ normal)  # height lost per metre travelled
    step = np.array([travel @ item.surface.axis_u, travel @ item.surface.axis_v]) / max(down_rate, 1e-6)
    shadow_uv = item.points_uv + item.heights_m[:, None] * step[None, :]
    grid = _drawn(shadow_uv, item.grid_origin, item.grid_shape, params.cell_m)
    return grid.ravel()[item.pixel_cells]


# --- cast shadows of inserted objects -----------------------------------------------------------

SHADOW_MAP_DISTANCE_M = 20.0
"""The shadow map's camera stands this far from each object towards the light (a near-parallel
light: rays across a 30 cm object diverge by under a degree)."""

SHADOW_TEXEL_M = 0.002
"""The shadow map's resolution at the object (metres per texel), coarser for objects larger
than MAX_SHADOW_MAP_PX texels."""

MAX_SHADOW_MAP_PX = 320

UNBOUNDED_PX = 1 << 30
"""The light camera's nominal image size: a shadow map's canvas is only its object's (see
scene3d.render.canvas_window, which bounds canvases by the image)."""

SHADOW_BIAS_M = 0.006
"""A point is in shadow only if the object stands this much nearer the light (plus two texels),
so a surface never shadows itself by rounding."""

PENUMBRA_SIGMA_PX = 1.2
"""The cast shadow's edge is softened by a Gaussian of this many pixels (a lamp is not a point)."""


@dataclass(frozen=True, eq=False)
class ShadowMap:
    """One object's depth seen from the light: a pinhole camera far along the light's reverse.

    Attributes:
        rotation: (3, 3) camera-from-light rotation (columns: the light camera's x, y, z = travel).
        origin_m: (3,) the light camera's position, camera frame.
        intrinsics: its pinhole camera.
        depth_m: (h, w) the object's depth from it, 0 where the object is absent.
    """

    rotation: np.ndarray
    origin_m: np.ndarray
    intrinsics: Intrinsics
    depth_m: np.ndarray


def light_rotation(travel: np.ndarray) -> np.ndarray:
    """A (3, 3) rotation whose third column is ``travel``: the OpenCV camera looking along the
    light (scene3d.render.look_along's OpenGL one, its x and z turned round)."""
    return look_along(np.asarray(travel, np.float64))[:3, :3] * np.array([-1.0, 1.0, -1.0])


def shadow_maps(objects: list[RenderedObject], travel: np.ndarray, renderer: Renderer) -> list[ShadowMap]:
    """Each object's ShadowMap for a light travelling along ``travel``, rendered in one batch."""
    rotation = light_rotation(travel)
    jobs, frames = [], []
    for rendered in objects:
        placement = rendered.placement
        vertices = placement.vertices_m
        origin = vertices.mean(axis=0) - SHADOW_MAP_DISTANCE_M * rotation[:, 2]
        local = (vertices - origin) @ rotation  # light-camera coordinates
        plane = local[:, :2] / local[:, 2:3]
        extent = float(np.max(plane.max(axis=0) - plane.min(axis=0))) * SHADOW_MAP_DISTANCE_M
        focal = SHADOW_MAP_DISTANCE_M / max(SHADOW_TEXEL_M, extent / MAX_SHADOW_MAP_PX)
        unbounded = Intrinsics(focal, focal, 0.0, 0.0, UNBOUNDED_PX, UNBOUNDED_PX)
        intrinsics = unbounded.window(*canvas_window(unbounded, local))
        light_from_camera = np.eye(4)
        light_from_camera[:3, :3] = rotation.T
        light_from_camera[:3, 3] = -rotation.T @ origin
        jobs.append((intrinsics, placement.asset, light_from_camera @ placement.pose))
        frames.append((origin, intrinsics))
    renders = renderer.render_batch(jobs, Lighting(), False) if jobs else []
    return [
        ShadowMap(rotation, origin, intrinsics, render.depth_m)
        for (origin, intrinsics), render in zip(frames, renders, strict=True)
    ]


def occluder_distance_m(points_m: np.ndarray, shadow_map: ShadowMap) -> np.ndarray:
    """How far (N,) metres towards the light the shadow map's object stands from each camera-frame
    point (N, 3) it hides from the light; inf where it hides none."""
    local = (points_m - shadow_map.origin_m) @ shadow_map.rotation
    k = shadow_map.intrinsics
    z = np.maximum(local[:, 2], 1e-6)
    u = np.rint(k.fx * local[:, 0] / z + k.cx).astype(np.int64)
    v = np.rint(k.fy * local[:, 1] / z + k.cy).astype(np.int64)
    inside = (u >= 0) & (u < k.width) & (v >= 0) & (v < k.height) & (local[:, 2] > 0)
    distance = np.full(len(points_m), np.inf)
    occluder = shadow_map.depth_m[v[inside], u[inside]].astype(np.float64)
    gap = local[inside, 2] - occluder
    texel_m = SHADOW_MAP_DISTANCE_M / k.fx
    hides = (occluder > 0) & (gap > SHADOW_BIAS_M + 2.0 * texel_m)
    distance[np.flatnonzero(inside)[hides]] = gap[hides]
    return distance


SCENE_MARCH_STEPS = 24
"""Samples along each shadow ray tested against the scene's depth (scene_blocks)."""


def scene_blocks(
    points_m: np.ndarray,
    reach_m: np.ndarray,
    travel: np.ndarray,
    scene_depth_m: np.ndarray,
    intrinsics: Intrinsics,
) -> np.ndarray:
    """Which camera-frame points (N, 3) the scene itself hides from the light within ``reach_m``
    (N,) metres towards it (such a point is in the scene's own shadow, which an inserted object
    cannot darken further): a sample of the ray behind the surface the camera sees there (by
    more than the depth tolerance) blocks it (a screen-space shadow ray, over SCENE_MARCH_STEPS
    samples from 2 cm on)."""
    blocked = np.zeros(len(points_m), bool)
    height, width = scene_depth_m.shape
    for step in range(1, SCENE_MARCH_STEPS + 1):
        t = 0.02 + (reach_m - 0.02) * step / SCENE_MARCH_STEPS
        samples = points_m - t[:, None] * np.asarray(travel)[None, :]
        z = samples[:, 2]
        ahead = z > 1e-3
        u = np.full(len(z), -1, np.int64)
        v = np.full(len(z), -1, np.int64)
        u[ahead] = np.rint(intrinsics.fx * samples[ahead, 0] / z[ahead] + intrinsics.cx)
        v[ahead] = np.rint(intrinsics.fy * samples[ahead, 1] / z[ahead] + intrinsics.cy)
        seen = ahead & (u >= 0) & (u < width) & (v >= 0) & (v < height)
        surface = np.zeros(len(z))
        surface[seen] = scene_depth_m[v[seen], u[seen]]
        blocked |= seen & (surface > 0) & (surface < z - (0.03 + 0.02 * z))
    return blocked


def cast_shadow_light(
    intrinsics: Intrinsics,
    depth_m: tuple[np.ndarray, np.ndarray],
    instances: np.ndarray,
    objects: list[RenderedObject],
    light: SceneLight,
    renderer: Renderer,
) -> np.ndarray:
    """Light factors (H, W) float32 in [1 - darkness, 1] of the objects' cast shadows under a
    directional ``light``. ``depth_m`` is (the scene's depth, the scene's with the visible
    objects in it), metres, 0 where unknown. Every pixel with a depth whose 3D point one of
    ``objects`` hides from the light is darkened (an object's own pixels, ``instances`` == its
    index + 1, by the other objects only) unless the scene already hides it from the light
    before that object (scene_blocks); edges softened by PENUMBRA_SIGMA_PX."""
    scene_depth_m, with_objects_m = depth_m
    if light.kind != "directional" or not objects or light.darkness <= 0:
        return np.ones(with_objects_m.shape, np.float32)
    rows, cols = np.nonzero(np.isfinite(with_objects_m) & (with_objects_m > 0))
    z = with_objects_m[rows, cols].astype(np.float64)
    points = np.stack(
        [(cols - intrinsics.cx) / intrinsics.fx * z, (rows - intrinsics.cy) / intrinsics.fy * z, z], axis=1
    )
    owners = instances[rows, cols]
    reach = np.full(len(points), np.inf)
    travel = np.asarray(light.travel, np.float64)
    for index, shadow_map in enumerate(shadow_maps(objects, travel, renderer)):
        distance = occluder_distance_m(points, shadow_map)
        distance[owners == index + 1] = np.inf
        np.minimum(reach, distance, out=reach)
    candidates = np.flatnonzero(np.isfinite(reach))
    hidden = candidates[
        ~scene_blocks(points[candidates], reach[candidates], travel, scene_depth_m, intrinsics)
    ]
    shadow = np.zeros(with_objects_m.shape, np.float32)
    shadow[rows[hidden], cols[hidden]] = 1.0
    soft = cv2.GaussianBlur(shadow, (0, 0), PENUMBRA_SIGMA_PX, borderType=cv2.BORDER_REPLICATE)
    return (1.0 - light.darkness * np.clip(soft, 0.0, 1.0)).astype(np.float32)


def lit_background(background_rgb: np.ndarray, factors: np.ndarray) -> np.ndarray:
    """A uint8 image (H, W, 3) times light factors (H, W), rounded."""
    return np.clip(np.round(background_rgb * factors[..., None]), 0, 255).astype(np.uint8)


def lit_objects(
    objects: list[RenderedObject], factors: np.ndarray, instances: np.ndarray
) -> list[RenderedObject]:
    """The objects with their colour times the light factors (H, W) where each is visible."""
    lit = []
    for index, rendered in enumerate(objects):
        layer = rendered.layer
        mine = instances[layer.box] == index + 1
        factor = np.where(mine, factors[layer.box], 1.0).astype(np.float32)
        if np.all(factor == 1.0):
            lit.append(rendered)
            continue
        shaded = Layer((layer.rgb * factor[..., None]).astype(np.float32), layer.alpha, layer.origin_xy)
        lit.append(RenderedObject(rendered.placement, shaded, rendered.depth_m, rendered.silhouette))
    return lit
