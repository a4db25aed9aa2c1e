"""The composite pipeline, one call per stage.

scene -> geometry -> placement -> render -> compose -> annotate.

The CLI and dataset writers call these functions; nothing here touches files.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import cv2
import numpy as np

from scene3d.annotate import Annotation, Silhouette, annotate, overlap_share, silhouette
from scene3d.appearance import (
    SensorParams,
    SensorProfile,
    ShadowParams,
    apply_gains,
    colour_gains,
    match_sensor,
    sensor_profile,
    shadow_factors,
)
from scene3d.camera import Intrinsics
from scene3d.compose import (
    BLENDERS,
    Blender,
    Layer,
    OcclusionParams,
    OcclusionReference,
    composite_depth,
    occlusion_reference,
    visible_instances_against,
)
from scene3d.composite import Composite
from scene3d.errors import InputError
from scene3d.geometry import (
    Gravity,
    Plane,
    PlaneParams,
    SupportSurface,
    estimate_gravity,
    extract_planes,
    placement_surfaces,
    refine_gravity,
    scene_cloud,
    support_surfaces,
)
from scene3d.objects import ObjectAsset
from scene3d.placement import (
    Placement,
    PlacementParams,
    PlacementSpace,
    place_asset,
    placement_space,
)
from scene3d.render import Lighting, Renderer, canvas_window
from scene3d.scene import Scene
from scene3d.sensor import DepthSensor, measure_depth_sensor, simulate_readings
from scene3d.timing import stage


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


@dataclass(frozen=True)
class CompositeParams:
    """Everything but the inputs that decides a composite.

    Attributes:
        placement, occlusion: see PlacementParams and OcclusionParams.
        lighting_intensity: the key light's intensity.
        colour_match: strength of :func:`scene3d.appearance.match_colour` (0 = off).
        shadows: contact shadows (strength 0 = off).
        sensor: blur and noise matched to the background, or None for none.
        blend: how the objects are blended in, a key of scene3d.compose.BLENDERS.
        sensor_depth: the objects' depth read as the scene's depth sensor would (noise,
            quantisation, holes; see scene3d.sensor) rather than exact; annotations stay exact.
        min_visib_fract: an object less visible than this (counting the part beyond the
            image border as hidden), or one making an earlier object so, is re-drawn.
        max_overlap: if set, the RSS 2017 paper's occlusion cap: no two objects'
            silhouettes may overlap by more than this share of the smaller one.
        rejection_budget: candidates given up before an image is left with fewer objects
            than asked: drawn objects with no free spot (after the placement attempts)
            or rejected by the two rules above.
    """

    placement: PlacementParams = field(default_factory=PlacementParams)
    occlusion: OcclusionParams = field(default_factory=OcclusionParams)
    lighting_intensity: float = 2.5
    colour_match: float = 0.3
    shadows: ShadowParams = field(default_factory=ShadowParams)
    sensor: SensorParams | None = field(default_factory=SensorParams)
    blend: str = "feather"
    sensor_depth: bool = True
    min_visib_fract: float = 0.1
    max_overlap: float | None = None
    rejection_budget: int = 20


@dataclass(frozen=True, eq=False)
class ScenePreparation:
    """What every composite on one scene shares under one CompositeParams, computed once.

    Attributes:
        space: where objects may stand (over the geometry's target surfaces); None for a frame
            of a video, whose objects stand in the world (scene3d.sequence).
        occlusion: the scene depth objects are z-tested against.
        sensor: the background's blur and noise (None when sensor effects are off).
        depth_sensor: the errors of the scene's depth sensor (None when sensor depth is off).
    """

    space: PlacementSpace | None
    occlusion: OcclusionReference
    sensor: SensorProfile | None
    depth_sensor: DepthSensor | None


def prepare_scene(scene: Scene, geometry: SceneGeometry, params: CompositeParams) -> ScenePreparation:
    """The ScenePreparation of a scene under ``params``."""
    return ScenePreparation(
        placement_space(scene, geometry.targets, params.placement.clearance_m),
        occlusion_reference(scene.depth_m, params.occlusion),
        sensor_profile(scene.rgb) if params.sensor is not None else None,
        scene_depth_sensor(scene, geometry) if params.sensor_depth else None,
    )


def scene_depth_sensor(scene: Scene, geometry: SceneGeometry) -> DepthSensor:
    """The depth sensor the scene's readings show (scene3d.sensor.measure_depth_sensor), its noise
    measured on the target surfaces."""
    surfaces = np.zeros(scene.depth_m.shape, bool)
    for surface in geometry.targets:
        surfaces |= surface.mask
    return measure_depth_sensor(scene.depth_m, surfaces)


@dataclass(frozen=True, eq=False)
class RenderedObject:
    """A placement rendered alone, on the part of the image around it.

    Attributes:
        placement: what was rendered.
        layer: its colour and coverage over a region of the image (see Layer).
        depth_m: float32 (h, w) z-depth over the same region, 0 where absent.
        silhouette: its full projection, including any part beyond the image.
    """

    placement: Placement
    layer: Layer
    depth_m: np.ndarray
    silhouette: Silhouette


def render_window(intrinsics: Intrinsics, placement: Placement) -> tuple[int, int, int, int]:
    """The canvas (x0, y0, width, height) a placement is rendered on (see canvas_window)."""
    return canvas_window(intrinsics, placement.vertices_m)


def render_object(
    intrinsics: Intrinsics, placement: Placement, renderer: Renderer, lighting: Lighting
) -> RenderedObject:
    """A placement rendered alone on a canvas around its projection (see render_window)."""
    x0, y0, width, height = render_window(intrinsics, placement)
    window = intrinsics.window(x0, y0, width, height)
    render = renderer.render(window, placement.asset, placement.pose, lighting)
    left, top = min(max(x0, 0), intrinsics.width), min(max(y0, 0), intrinsics.height)
    right = max(left, min(x0 + width, intrinsics.width))
    bottom = max(top, min(y0 + height, intrinsics.height))
    inside = (slice(top - y0, bottom - y0), slice(left - x0, right - x0))
    return RenderedObject(
        placement,
        Layer(render.rgb[inside], render.alpha[inside], (left, top)),
        render.depth_m[inside],
        silhouette(render.mask, (x0, y0), (intrinsics.height, intrinsics.width)),
    )


def visible_instance_map(reference: OcclusionReference, objects: list[RenderedObject]) -> np.ndarray:
    """The exclusive instance map (H, W) of rendered objects against the scene."""
    return visible_instances_against(
        reference, [o.depth_m for o in objects], [o.layer.origin_xy for o in objects]
    )


def _rejection(
    objects: list[RenderedObject], reference: OcclusionReference, params: CompositeParams
) -> str | None:
    """Why the last of ``objects`` may not join the others, or None if it may."""
    candidate = objects[-1]
    if params.max_overlap is not None and any(
        overlap_share(candidate.silhouette.mask, o.silhouette.mask) > params.max_overlap for o in objects[:-1]
    ):
        return f"overlapping another object by more than {params.max_overlap:.0%}"
    instances = visible_instance_map(reference, objects)
    for index, rendered in enumerate(objects):
        total = rendered.silhouette.px_count_all
        visible = np.count_nonzero(instances[rendered.layer.box] == index + 1)
        if total == 0 or visible < params.min_visib_fract * total:
            return f"under {params.min_visib_fract:.0%} visible"
    return None


def _accepted_objects(
    scene: Scene,
    prepared: ScenePreparation,
    assets: list[ObjectAsset],
    count: int,
    rng: np.random.Generator,
    renderer: Renderer,
    lighting: Lighting,
    params: CompositeParams,
    order: list[ObjectAsset] | None,
    refusals: Counter[str],
) -> tuple[list[RenderedObject], str | None]:
    """Objects placed and rendered one at a time, each kept only if the visibility and
    overlap rules still hold for all; and why fewer than ``count`` were kept, if so.
    Each object is drawn from ``assets``, or is the next of ``order`` if given; candidate
    positions refused for range or size are counted in ``refusals``."""
    space = prepared.space
    if count > 0 and (not space.surfaces or not assets):
        return [], "no support surface" if not space.surfaces else "no objects to place"
    accepted: list[RenderedObject] = []
    rejected: Counter[str] = Counter()
    while len(accepted) < count:
        placed = tuple(o.placement for o in accepted)
        asset = assets[int(rng.integers(len(assets)))] if order is None else order[len(accepted)]
        with stage("placement"):
            placement = place_asset(space, asset, rng, params.placement, placed, refusals)
        if placement is None:
            reason = f"no free spot for {asset.name}"
        else:
            with stage("render"):
                candidate = render_object(scene.intrinsics, placement, renderer, lighting)
            with stage("compose"):
                reason = _rejection([*accepted, candidate], prepared.occlusion, params)
        if reason is None:
            accepted.append(candidate)
            continue
        rejected[reason] += 1
        if rejected.total() >= params.rejection_budget:
            reasons = ", ".join(f"{n} {why}" for why, n in sorted(rejected.items()))
            return accepted, (
                f"placed {len(accepted)} of {count}: {rejected.total()} candidates rejected ({reasons})"
            )
    return accepted, None


FOOTPRINT_OUTLINE_TOLERANCE_M = 0.002
"""Footprint outlines for contact shadows are simplified to this many metres."""


def footprint_outline(hull: np.ndarray, tolerance_m: float = FOOTPRINT_OUTLINE_TOLERANCE_M) -> np.ndarray:
    """Vertices (M, 2) float64 of a cv2 convex hull (M0, 1, 2) simplified to ``tolerance_m``."""
    return cv2.approxPolyDP(hull, tolerance_m, closed=True)[:, 0, :].astype(np.float64)


def _shadowed(
    background_rgb: np.ndarray, space: PlacementSpace, objects: list[RenderedObject], params: ShadowParams
) -> np.ndarray:
    """The background (H, W, 3) uint8 darkened by all objects' contact shadows on the surfaces
    of the planes they stand on (every piece of the plane, so a shadow crosses their borders)."""
    light = np.ones(background_rgb.shape[0] * background_rgb.shape[1], np.float32)
    for rendered in objects:
        placement = rendered.placement
        for index in space.same_plane[placement.surface_index]:
            uv = space.surfaces[index].to_plane_uv(placement.vertices_m).astype(np.float32)
            near, factor = shadow_factors(
                space.pixel_uv_m[index],
                footprint_outline(cv2.convexHull(uv)),
                params.falloff_m(placement.footprint_radius_m),
                params.strength,
            )
            light[space.pixel_indices[index][near]] *= factor
    shaded = np.flatnonzero(light < 1.0)
    result = background_rgb.copy()
    flat = result.reshape(-1, 3)
    flat[shaded] = np.clip(np.round(flat[shaded] * light[shaded, None]), 0, 255)
    return result


def make_composite(
    scene: Scene,
    geometry: SceneGeometry,
    assets: list[ObjectAsset],
    count: int,
    rng: np.random.Generator,
    renderer: Renderer,
    blender: Blender | None = None,
    params: CompositeParams = CompositeParams(),
    prepared: ScenePreparation | None = None,
    order: list[ObjectAsset] | None = None,
) -> Composite:
    """Place ``count`` objects on the scene's support surfaces and composite them.

    ``prepared`` is the scene's preparation under ``params`` (made here if not given;
    pass it to reuse it across images). Objects are drawn uniformly from ``assets``,
    or, with ``order`` (``count`` assets), are those in that order. ``blender`` replaces the
    one ``params.blend`` names.
    """
    if prepared is None:
        prepared = prepare_scene(scene, geometry, params)
    blender = BLENDERS[params.blend]() if blender is None else blender
    lighting = Lighting(key_direction=tuple(geometry.gravity.down), key_intensity=params.lighting_intensity)
    refusals: Counter[str] = Counter()
    objects, reason = _accepted_objects(
        scene, prepared, assets, count, rng, renderer, lighting, params, order, refusals
    )
    with stage("compose"):
        background = _shadowed(scene.rgb, prepared.space, objects, params.shadows)
        composed = compose_objects(scene, objects, background, prepared, params, blender, rng)
        return Composite(
            scene.scene_id,
            scene.intrinsics,
            composed.rgb,
            composed.instances,
            composed.depth_m,
            tuple(o.placement for o in objects),
            composed.annotations,
            reason,
            dict(sorted(refusals.items())),
        )


@dataclass(frozen=True, eq=False)
class ComposedImage:
    """Rendered objects put into a background: colour (H, W, 3) uint8, the exclusive instance map
    (H, W) int32 (object k at k + 1), depth (H, W) float32 metres, and the annotations."""

    rgb: np.ndarray
    instances: np.ndarray
    depth_m: np.ndarray
    annotations: tuple[Annotation, ...]


def compose_objects(
    scene: Scene,
    objects: list[RenderedObject],
    background_rgb: np.ndarray,
    prepared: ScenePreparation,
    params: CompositeParams,
    blender: Blender,
    rng: np.random.Generator,
    gains: list[np.ndarray | None] | None = None,
) -> ComposedImage:
    """The compose stage: visibility against the scene's depth, colour matched (with ``gains``
    where given, else measured here; see scene3d.appearance.colour_gains), blur and noise,
    blending into ``background_rgb``, the depth as the sensor reads it, and the annotations."""
    instances = visible_instance_map(prepared.occlusion, objects)
    layers = [o.layer for o in objects]
    if gains is None:
        gains = colour_gains(background_rgb, layers, instances, params.colour_match)
    layers = apply_gains(layers, gains)
    if params.sensor is not None:
        layers = match_sensor(layers, instances, prepared.sensor, rng, params.sensor)
    depth = composite_depth(
        scene.depth_m, instances, [o.depth_m for o in objects], [o.layer.origin_xy for o in objects]
    )
    if prepared.depth_sensor is not None:
        depth = simulate_readings(depth, instances > 0, scene.intrinsics, prepared.depth_sensor, rng)
    placements = [o.placement for o in objects]
    annotations = annotate(
        instances,
        [o.silhouette for o in objects],
        [(p.asset.name, p.asset.category) for p in placements],
        [p.pose for p in placements],
    )
    return ComposedImage(
        blender.blend(background_rgb, layers, instances), instances, depth, tuple(annotations)
    )
