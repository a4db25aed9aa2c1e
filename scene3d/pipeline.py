"""The composite pipeline: it only chains the stages.

scene -> geometry (scene3d.geometry.analyse_scene) -> placement -> render -> compose
-> annotate. CompositeParams holds every setting of a composite; prepare_scene the per-scene
state reused across images; make_composite one image. Nothing here touches files.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from scene3d.annotate import Annotation, annotate, overlap_share
from scene3d.appearance import (
    SensorParams,
    SensorProfile,
    ShadowParams,
    apply_gains,
    colour_gains,
    contact_shadowed,
    match_sensor,
    sensor_profile,
)
from scene3d.compose import (
    BLENDERS,
    Blender,
    OcclusionParams,
    OcclusionReference,
    composite_depth,
    occlusion_reference,
    visible_instances_against,
)
from scene3d.composite import Composite
from scene3d.geometry import SceneGeometry
from scene3d.objects import ObjectAsset
from scene3d.placement import (
    PlacementParams,
    PlacementSpace,
    place_asset,
    placement_space,
)
from scene3d.render import Lighting, RenderedObject, Renderer, render_objects
from scene3d.scene import Scene
from scene3d.sensor import DepthSensor, measure_depth_sensor, simulate_readings
from scene3d.timing import stage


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
        antialias: the objects' colour and coverage 4x multisampled over each pixel, rather than
            taken at its centre (about three times the rendering time on a software renderer;
            the feathered blend softens edges either way); depth and masks are those at pixel
            centres either way.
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
    antialias: bool = False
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
    """The ScenePreparation of a scene under ``params`` (for positions by area, with the cells
    they are drawn from)."""
    space = placement_space(scene, geometry.targets, params.placement.clearance_m)
    if params.placement.positions == "area":
        space.supported_cells(params.placement.hidden_support_gap_m)
    return ScenePreparation(
        space,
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
    positions refused for range or size are counted in ``refusals``.

    The outcome is that of trying candidates strictly one after another, but the candidates
    still missing are placed together (each as if those before it were kept) and rendered in
    one batch; at the first one rejected, the ones placed after it are dropped and the random
    generator is put back to where that rejection left it.
    """
    space = prepared.space
    if count > 0 and (not space.surfaces or not assets):
        return [], "no support surface" if not space.surfaces else "no objects to place"
    accepted: list[RenderedObject] = []
    rejected: Counter[str] = Counter()
    while len(accepted) < count:
        placements, states, tallies, unplaced = [], [], [], None
        while len(accepted) + len(placements) < count:
            placed = (*(o.placement for o in accepted), *placements)
            asset = assets[int(rng.integers(len(assets)))] if order is None else order[len(placed)]
            tallies.append(Counter())
            with stage("placement"):
                placement = place_asset(space, asset, rng, params.placement, placed, tallies[-1])
            if placement is None:
                unplaced = f"no free spot for {asset.name}"
                break
            placements.append(placement)
            states.append(rng.bit_generator.state)
        with stage("render"):
            candidates = render_objects(scene.intrinsics, placements, renderer, lighting, params.antialias)
        reason = None
        for tried, (candidate, state) in enumerate(zip(candidates, states, strict=True), start=1):
            with stage("compose"):
                reason = _rejection([*accepted, candidate], prepared.occlusion, params)
            if reason is not None:
                rng.bit_generator.state = state
                del tallies[tried:]
                break
            accepted.append(candidate)
        for tally in tallies:
            refusals.update(tally)
        reason = reason or unplaced
        if reason is None:
            continue
        rejected[reason] += 1
        if rejected.total() >= params.rejection_budget:
            reasons = ", ".join(f"{n} {why}" for why, n in sorted(rejected.items()))
            return accepted, (
                f"placed {len(accepted)} of {count}: {rejected.total()} candidates rejected ({reasons})"
            )
    return accepted, None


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
        background = contact_shadowed(
            scene.rgb, prepared.space, [o.placement for o in objects], params.shadows
        )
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
