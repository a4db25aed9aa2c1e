"""The composite pipeline: it only chains the stages.

scene -> geometry (scene3d.geometry.analyse_scene) -> placement -> render -> compose
-> annotate. CompositeParams holds every setting of a composite; a PreparedScene the per-scene
state reused across images; a Compositor makes the images. Nothing here touches files.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from dataclasses import dataclass

import numpy as np

from scene3d.annotate import MIN_VISIB_FRACT, annotate
from scene3d.appearance import (
    BlurNoiseParams,
    BlurNoiseProfile,
    ShadowParams,
    apply_gains,
    blur_noise_profile,
    colour_gains,
    contact_shadowed,
    match_blur_noise,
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
from scene3d.errors import InputError
from scene3d.geometry import SceneGeometry, SupportSurface
from scene3d.light import (
    SceneLight,
    canonical_light,
    cast_shadow_light,
    lit_background,
    lit_objects,
    parse_light,
    scene_light,
)
from scene3d.masks import overlap_share
from scene3d.objects import ObjectAsset
from scene3d.placement import (
    PLACEMENT_RECORDS,
    PlacementParams,
    PlacementSpace,
    place_asset,
    placement_space,
)
from scene3d.render import Lighting, RenderedObject, Renderer, render_objects
from scene3d.scene import Scene
from scene3d.sensor import DepthSensor, measure_depth_sensor, simulate_readings
from scene3d.settings import check_ranges, nested, setting
from scene3d.timing import stage


@dataclass(frozen=True)
class CompositeParams:
    """Everything but the inputs that decides a composite: the settings tree of the 3D compositor
    (its settings with help lines are the command line's options, see scene3d.settings).

    Attributes:
        placement, occlusion: see PlacementParams and OcclusionParams.
        lighting_intensity: the key light's intensity.
        colour_match: strength of the colour matching, scene3d.appearance.colour_gains (0 = off).
        shadow: darkness of the contact shadows (0 = off; see scene3d.appearance.ShadowParams),
            and of the cast shadows of a light given as a direction.
        light: the light objects are lit and shadowed by (scene3d.light): ``overhead`` (a soft
            area light above: contact shadows), ``AZ,EL`` (a direction in degrees: cast shadows),
            ``auto`` (the direction of the frame's own shadows where they show one, else
            overhead) or ``none`` (no shadows).
        blur_noise: blur and noise matched to the background (scene3d.appearance.match_blur_noise).
        blend: how the objects are blended in, a key of scene3d.compose.BLENDERS.
        sensor_depth: the objects' depth read as the scene's depth sensor would (noise,
            quantisation, holes; see scene3d.sensor) rather than exact; annotations stay exact.
        antialias: the objects' colour and coverage 4x multisampled over each pixel, rather than
            taken at its centre (about three times the rendering time on a software renderer;
            the feathered blend softens edges either way); depth and masks are those at pixel
            centres either way.
        min_visible: an object less visible than this share (counting the part beyond the
            image border as hidden), or one making an earlier object so, is re-drawn.
        max_overlap: if set, the RSS 2017 paper's occlusion cap: no two objects'
            silhouettes may overlap by more than this share of the smaller one.
        rejection_budget: candidates given up before an image is left with fewer objects
            than asked: drawn objects with no free spot (after the placement attempts)
            or rejected by the two rules above.
        visibility: occlusion on request, (low, high): every object's visible fraction (the
            scene, the other objects and the image border hiding the rest) lies in that range;
            None: any, above ``min_visible``. Each object gets a target fraction drawn uniformly
            in the range and the candidate position (of ``visibility_candidates`` placed and
            rendered together, up to three rounds) nearest to it that keeps every object in
            range; an object with none is a rejection (see ``rejection_budget``).
        visibility_candidates: candidate positions tried together per round for one object.
        distractors_per_image: unannotated distractor objects placed first in each image when
            the compositor has some (see Compositor).
    """

    placement: PlacementParams = nested(PlacementParams)
    occlusion: OcclusionParams = nested(OcclusionParams)
    lighting_intensity: float = setting(2.5, low=0.0, high=100.0)
    colour_match: float = setting(
        0.3, low=0.0, high=1.0, help="tint objects towards the scene's light around them, 0 (off) to 1"
    )
    shadow: float = setting(
        0.45, low=0.0, high=1.0,
        help="darkness of the contact shadow under each object and of the cast shadows of a light given as "
        "AZ,EL, 0 (off) to 1",
    )  # fmt: skip
    light: str = setting(
        "overhead",
        help="the light objects are lit and shadowed by: overhead (soft, contact shadows), AZ,EL (a "
        "direction in degrees: azimuth from the view direction towards the right, elevation above the "
        "horizon; cast shadows), auto (the direction of the frame's own shadows where they show one, "
        "else overhead) or none (no shadows)",
    )  # fmt: skip
    blur_noise: bool = setting(True, help="give the objects the background's blur and noise")
    blend: str = setting(
        "feather", choices=tuple(sorted(BLENDERS)),
        help="blending: none (plain paste), feather, gaussian, poisson (seamless cloning as the paper's "
        "BL), laplacian (pyramid)",
    )  # fmt: skip
    sensor_depth: bool = setting(
        True, help="write the objects' depth as the scene's depth sensor reads it (off: exact depth)"
    )
    antialias: bool = setting(
        False, help="anti-alias the objects' colour edges (4x multisampling: about three times the "
        "rendering time on a software renderer; the feathered blend softens edges either way)",
    )  # fmt: skip
    min_visible: float = setting(
        MIN_VISIB_FRACT,
        low=0.0,
        high=1.0,
        help="re-draw objects less visible than this share",
        frames_only=True,
    )
    max_overlap: float | None = setting(
        None, low=0.0, high=1.0, help="the RSS 2017 occlusion cap: at most this overlap between two "
        "objects' silhouettes, as a share of the smaller (the paper uses 0.4; default: no cap)",
        frames_only=True,
    )  # fmt: skip
    rejection_budget: int = setting(20, low=1, high=1_000_000)
    visibility: tuple[float, float] | None = setting(
        None, low=0.0, high=1.0,
        help="occlusion on request: every object's visible fraction in LOW-HIGH (e.g. 0.3-0.7), "
        "hidden by the scene, by other objects or by the image border (default: any)",
    )  # fmt: skip
    visibility_candidates: int = setting(8, low=1, high=256)
    distractors_per_image: int = setting(
        3, low=0, high=1000, frames_only=True,
        help="distractors placed in each image when a job names some (--distractors)",
    )  # fmt: skip

    def __post_init__(self) -> None:
        object.__setattr__(self, "light", canonical_light(self.light))

    @property
    def shadow_params(self) -> ShadowParams:
        """The contact shadows' shape at this darkness."""
        return ShadowParams(strength=self.shadow)

    def contact_shadow_params(self, light_kind: str) -> ShadowParams:
        """The contact shadows under a light of ``light_kind`` (scene3d.light.SceneLight.kind):
        at this darkness under the overhead light, at half beside a directional light's cast
        shadows, none without light."""
        share = {"overhead": 1.0, "directional": 0.5, "none": 0.0}[light_kind]
        return ShadowParams(strength=share * self.shadow)

    @property
    def blur_noise_params(self) -> BlurNoiseParams | None:
        """The blur and noise matching, or None when it is off."""
        return BlurNoiseParams() if self.blur_noise else None

    def validate(self, where: str, prefix: str = "") -> None:
        """InputError naming ``where`` and the key (after ``prefix``) for a value out of its range
        or settings that contradict one another."""
        check_ranges(self, where, prefix)
        self.check_between(where, prefix)

    def check_between(self, where: str, prefix: str = "") -> None:
        """InputError naming ``where`` and the key (after ``prefix``) for settings that contradict
        one another or a light that is no light (their ranges are check_ranges')."""
        try:
            parse_light(self.light)
        except ValueError as error:
            raise InputError(where, f"{prefix}light: {error}") from None
        if self.visibility is not None:
            low, high = self.visibility
            if not 0.0 < low <= high:
                raise InputError(
                    where, f"{prefix}visibility: needs 0 < LOW <= HIGH <= 1, got {low:g}-{high:g}"
                )
            if low < self.min_visible:
                raise InputError(
                    where,
                    f"{prefix}visibility: LOW {low:g} is below min_visible {self.min_visible:g}, which "
                    "re-draws such objects (lower --min-visible too)",
                )


@dataclass(frozen=True, eq=False)
class PreparedScene:
    """A scene ready for composites under one CompositeParams: what every composite on it
    shares, computed once (scene3d.io.analyses.prepared_scene keeps it in the scene cache).

    Attributes:
        scene: the background.
        geometry: its gravity and support surfaces; None for a frame of a video, whose objects
            stand in the world (scene3d.world).
        space: where objects may stand (over the geometry's target surfaces); None for a frame
            of a video.
        occlusion: the scene depth objects are z-tested against.
        blur_noise: the background's blur and noise (None when their matching is off).
        depth_sensor: the errors of the scene's depth sensor (None when sensor depth is off).
        light: the light its objects are lit and shadowed by (scene3d.light.scene_light).
    """

    scene: Scene
    geometry: SceneGeometry | None
    space: PlacementSpace | None
    occlusion: OcclusionReference
    blur_noise: BlurNoiseProfile | None
    depth_sensor: DepthSensor | None
    light: SceneLight

    def plausible(
        self, image_shape: tuple[int, ...], targets: tuple[SupportSurface, ...], params: CompositeParams
    ) -> bool:
        """Whether it is made as prepare_scene makes one over ``targets`` of an image of
        ``image_shape`` under ``params`` (types, dtypes, shapes, index ranges, finite
        coordinates; its scene and geometry, kept apart, are not looked at), for one read back
        from the cache; values are not checked further."""
        return (
            isinstance(self.space, PlacementSpace)
            and self.space.plausible(len(targets), image_shape)
            and isinstance(self.occlusion, OcclusionReference)
            and self.occlusion.plausible(image_shape)
            and (self.blur_noise is None) == (not params.blur_noise)
            and (
                self.blur_noise is None
                or (isinstance(self.blur_noise, BlurNoiseProfile) and self.blur_noise.plausible())
            )
            and (self.depth_sensor is None) == (not params.sensor_depth)
            and (
                self.depth_sensor is None
                or (isinstance(self.depth_sensor, DepthSensor) and self.depth_sensor.plausible())
            )
            and isinstance(self.light, SceneLight)
            and self.light.plausible()
        )


PREPARATION_RECORDS = (
    PreparedScene, *PLACEMENT_RECORDS, OcclusionReference, BlurNoiseProfile, DepthSensor, SceneLight,
)  # fmt: skip
"""The dataclasses a PreparedScene is made of, its surfaces left out (they are the geometry's
targets; for keeping one, see scene3d.store.cache)."""


def prepare_scene(scene: Scene, geometry: SceneGeometry, params: CompositeParams) -> PreparedScene:
    """The PreparedScene of a scene under ``params`` (for positions by area, with the cells
    they are drawn from)."""
    space = placement_space(scene, geometry.targets, params.placement.clearance_m)
    if params.placement.positions == "area":
        space.supported_cells(params.placement.hidden_support_gap_m)
    return PreparedScene(
        scene,
        geometry,
        space,
        occlusion_reference(scene.depth_m, params.occlusion),
        blur_noise_profile(scene.rgb) if params.blur_noise else None,
        scene_depth_sensor(scene, geometry) if params.sensor_depth else None,
        scene_light(parse_light(params.light), scene, geometry.targets, geometry.gravity.down, params.shadow),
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


def visible_counts(reference: OcclusionReference, objects: list[RenderedObject]) -> list[tuple[int, int]]:
    """Each object's (visible pixels, pixels of its whole silhouette) among ``objects`` against the
    scene (the part beyond the image border counts as hidden), from one instance map."""
    instances = visible_instance_map(reference, objects)
    return [
        (int(np.count_nonzero(instances[rendered.layer.box] == index + 1)), rendered.silhouette.px_count_all)
        for index, rendered in enumerate(objects)
    ]


def cast_shadowed(
    prepared: PreparedScene, objects: list[RenderedObject], background_rgb: np.ndarray, renderer: Renderer
) -> tuple[list[RenderedObject], np.ndarray]:
    """The objects and the background (H, W, 3) uint8 darkened by the cast shadows of the
    prepared scene's light (scene3d.light.cast_shadow_light: onto the scene's depth, holes filled
    as the occlusion reference fills them, and onto the other objects); unchanged for a light
    that is not directional."""
    if prepared.light.kind != "directional":
        return objects, background_rgb
    scene = prepared.scene
    instances = visible_instance_map(prepared.occlusion, objects)
    surface = prepared.occlusion.surface_m
    scene_depth = np.where(scene.depth_m > 0, scene.depth_m, np.where(np.isfinite(surface), surface, 0.0))
    depth = composite_depth(
        scene_depth, instances, [o.depth_m for o in objects], [o.layer.origin_xy for o in objects]
    )
    factors = cast_shadow_light(
        scene.intrinsics, (scene_depth, depth), instances, objects, prepared.light, renderer
    )
    return lit_objects(objects, factors, instances), lit_background(background_rgb, factors)


def visible_fraction(visible: int, total: int) -> float:
    """An object's visible share from its visible_counts (0 for an empty silhouette)."""
    return visible / total if total else 0.0


def rejection(
    objects: list[RenderedObject], reference: OcclusionReference, params: CompositeParams, exempt: int = 0
) -> str | None:
    """Why the last of ``objects`` may not join the others under the visibility and overlap
    rules of ``params``, or None if it may. The first ``exempt`` objects (distractors) are not
    held to the visibility rules (they still count as occluders and for the overlap cap)."""
    return _breach(objects, None, reference, params, exempt)


def _breach(
    objects: list[RenderedObject],
    counts: list[tuple[int, int]] | None,
    reference: OcclusionReference,
    params: CompositeParams,
    exempt: int,
) -> str | None:
    """``rejection``, with the objects' visible_counts when already known (else counted here)."""
    candidate = objects[-1]
    if params.max_overlap is not None and any(
        overlap_share(candidate.silhouette.mask, o.silhouette.mask) > params.max_overlap for o in objects[:-1]
    ):
        return f"overlapping another object by more than {params.max_overlap:.0%}"
    counts = visible_counts(reference, objects) if counts is None else counts
    for visible, total in counts[exempt:]:
        if total == 0 or visible < params.min_visible * total:
            return f"under {params.min_visible:.0%} visible"
    if params.visibility is not None:
        low, high = params.visibility
        if any(not low <= visible_fraction(*c) <= high for c in counts[exempt:]):
            return f"visible outside {low:.0%}-{high:.0%}"
    return None


@dataclass(frozen=True, eq=False)
class _Draw:
    """Which object a composite places next: one drawn uniformly from ``assets``, or, with
    ``order``, the next of those."""

    assets: list[ObjectAsset]
    order: list[ObjectAsset] | None = None

    def next(self, placed: int, rng: np.random.Generator) -> ObjectAsset:
        if self.order is not None:
            return self.order[placed]
        return self.assets[int(rng.integers(len(self.assets)))]


def _shortfall(placed: int, count: int, rejected: Counter[str]) -> str:
    """Why an image holds ``placed`` of the ``count`` objects asked: the candidates rejected."""
    reasons = ", ".join(f"{n} {why}" for why, n in sorted(rejected.items()))
    return f"placed {placed} of {count}: {rejected.total()} candidates rejected ({reasons})"


@dataclass(frozen=True, eq=False)
class _Image:
    """One composite being made: its scene, its light, the candidate positions refused so far
    (by reason), and the objects already standing in it (distractors), which the new ones must
    clear and may be hidden by but which the visibility rules do not hold."""

    prepared: PreparedScene
    lighting: Lighting
    refusals: Counter[str]
    standing: tuple[RenderedObject, ...] = ()


class Compositor:
    """Makes composites under one CompositeParams with one renderer (scene -> placement ->
    render -> compose -> annotate).

    ``make`` places objects drawn from a list; ``make_ordered`` places given objects in order
    (the same objects as another method's image); ``compose`` puts already rendered objects
    into a background (the frames of a video, whose objects stand in the world). With
    ``distractors``, every image first gets ``params.distractors_per_image`` of them: placed,
    rendered and composited as the others (they occlude, shade and appear in the depth and the
    instance map, as instances 1..n) but not annotated (Composite.distractors counts them)."""

    def __init__(
        self,
        renderer: Renderer,
        params: CompositeParams = CompositeParams(),
        distractors: tuple[ObjectAsset, ...] = (),
    ) -> None:
        self.renderer = renderer
        self.params = params
        self.distractors = tuple(distractors)
        self.blender: Blender = BLENDERS[params.blend]()

    def prepare(self, scene: Scene, geometry: SceneGeometry) -> PreparedScene:
        """The scene prepared under this compositor's params (not cached; see
        scene3d.io.analyses.prepared_scene for the cached one)."""
        return prepare_scene(scene, geometry, self.params)

    def make(
        self, prepared: PreparedScene, assets: list[ObjectAsset], count: int, rng: np.random.Generator
    ) -> Composite:
        """``count`` objects drawn uniformly from ``assets``, placed on the scene's support
        surfaces and composited (fewer, with the reason, when no more fit)."""
        return self._make(prepared, _Draw(assets), count, rng)

    def make_ordered(
        self, prepared: PreparedScene, order: list[ObjectAsset], rng: np.random.Generator
    ) -> Composite:
        """The objects of ``order``, in that order, placed and composited as by ``make``."""
        return self._make(prepared, _Draw(order, order), len(order), rng)

    def _make(self, prepared: PreparedScene, draw: _Draw, count: int, rng: np.random.Generator) -> Composite:
        params = self.params
        lighting = Lighting(key_direction=prepared.light.travel, key_intensity=params.lighting_intensity)
        image = _Image(prepared, lighting, Counter())
        if self.distractors and params.distractors_per_image:
            loose = dataclasses.replace(params, min_visible=0.0, visibility=None)  # clutter may hide
            clutter = Compositor(self.renderer, loose)
            count_d = loose.distractors_per_image
            standing, _ = clutter._accepted(image, _Draw(list(self.distractors)), count_d, rng)
            image = dataclasses.replace(image, standing=tuple(standing))
        accept = self._accepted if params.visibility is None else self._accepted_in_range
        objects, reason = accept(image, draw, count, rng)
        objects = [*image.standing, *objects]
        with stage("compose"):
            objects, background = self._shadowed(prepared, objects)
            composite = self.compose(prepared, objects, background, rng)
            first = len(image.standing)
            return dataclasses.replace(
                composite,
                annotations=tuple(a for a in composite.annotations if a.instance_id > first),
                shortfall_reason=reason,
                placement_refusals=dict(sorted(image.refusals.items())),
                distractors=first,
                light=None if params.light == "overhead" else prepared.light,
            )

    def _shadowed(
        self, prepared: PreparedScene, objects: list[RenderedObject]
    ) -> tuple[list[RenderedObject], np.ndarray]:
        """The objects and the background under the scene's light: contact shadows as
        CompositeParams.contact_shadow_params says, and a directional light's cast shadows."""
        scene, light = prepared.scene, prepared.light
        if light.kind == "none":
            return objects, scene.rgb
        placements = [o.placement for o in objects]
        contact = self.params.contact_shadow_params(light.kind)
        background = contact_shadowed(scene.rgb, prepared.space, placements, contact)
        return cast_shadowed(prepared, objects, background, self.renderer)

    def _accepted(
        self, image: _Image, draw: _Draw, count: int, rng: np.random.Generator
    ) -> tuple[list[RenderedObject], str | None]:
        """Objects placed and rendered one at a time among those standing in ``image``, each kept
        only if the visibility and overlap rules still hold for all; and why fewer than ``count``
        were kept, if so. Candidate positions refused for range or size are counted in the
        image's refusals.

        The outcome is that of trying candidates strictly one after another, but the candidates
        still missing are placed together (each as if those before it were kept) and rendered in
        one batch; at the first one rejected, the ones placed after it are dropped and the random
        generator is put back to where that rejection left it.
        """
        prepared, lighting, refusals = image.prepared, image.lighting, image.refusals
        space, params, first = prepared.space, self.params, len(image.standing)
        if count > 0 and (not space.surfaces or not draw.assets):
            return [], "no support surface" if not space.surfaces else "no objects to place"
        accepted: list[RenderedObject] = list(image.standing)
        rejected: Counter[str] = Counter()
        while len(accepted) - first < count:
            placements, states, tallies, unplaced = [], [], [], None
            while len(accepted) + len(placements) - first < count:
                placed = (*(o.placement for o in accepted), *placements)
                asset = draw.next(len(placed) - first, rng)
                tallies.append(Counter())
                with stage("placement"):
                    placement = place_asset(space, asset, rng, params.placement, placed, tallies[-1])
                if placement is None:
                    unplaced = f"no free spot for {asset.name}"
                    break
                placements.append(placement)
                states.append(rng.bit_generator.state)
            with stage("render"):
                candidates = render_objects(
                    prepared.scene.intrinsics, placements, self.renderer, lighting, params.antialias
                )
            reason = None
            for tried, (candidate, state) in enumerate(zip(candidates, states, strict=True), start=1):
                with stage("compose"):
                    reason = rejection([*accepted, candidate], prepared.occlusion, params, first)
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
                return accepted[first:], _shortfall(len(accepted) - first, count, rejected)
        return accepted[first:], None

    def _accepted_in_range(
        self, image: _Image, draw: _Draw, count: int, rng: np.random.Generator
    ) -> tuple[list[RenderedObject], str | None]:
        """As ``_accepted``, under ``params.visibility``: per object a target visible fraction
        drawn in the range, and of up to three rounds of ``visibility_candidates`` positions
        (placed and rendered together), the one nearest the target that keeps every object in
        range, with the overlap and minimum-visibility rules."""
        prepared, lighting, refusals = image.prepared, image.lighting, image.refusals
        space, params, first = prepared.space, self.params, len(image.standing)
        if count > 0 and (not space.surfaces or not draw.assets):
            return [], "no support surface" if not space.surfaces else "no objects to place"
        low, high = params.visibility
        accepted: list[RenderedObject] = list(image.standing)
        rejected: Counter[str] = Counter()
        while len(accepted) - first < count:
            placed = tuple(o.placement for o in accepted)
            asset = draw.next(len(placed) - first, rng)
            target = float(rng.uniform(low, high))
            best, reason = None, f"no spot {low:.0%}-{high:.0%} visible"
            for _ in range(3):
                placements = []
                for _ in range(params.visibility_candidates):
                    with stage("placement"):
                        placement = place_asset(space, asset, rng, params.placement, placed, refusals)
                    if placement is not None:
                        placements.append(placement)
                if not placements:
                    reason = f"no free spot for {asset.name}"
                    break
                with stage("render"):
                    candidates = render_objects(
                        prepared.scene.intrinsics, placements, self.renderer, lighting, params.antialias
                    )
                with stage("compose"):
                    fits = []
                    for i, candidate in enumerate(candidates):
                        objects = [*accepted, candidate]
                        counts = visible_counts(prepared.occlusion, objects)
                        if _breach(objects, counts, prepared.occlusion, params, first) is None:
                            fits.append((abs(visible_fraction(*counts[-1]) - target), i))
                if fits:
                    best = candidates[min(fits)[1]]
                    break
            if best is not None:
                accepted.append(best)
                continue
            rejected[reason] += 1
            if rejected.total() >= params.rejection_budget:
                return accepted[first:], _shortfall(len(accepted) - first, count, rejected)
        return accepted[first:], None

    def compose(
        self,
        prepared: PreparedScene,
        objects: list[RenderedObject],
        background_rgb: np.ndarray,
        rng: np.random.Generator,
        gains: list[np.ndarray | None] | None = None,
    ) -> Composite:
        """The compose stage: visibility against the scene's depth, colour matched (with ``gains``
        where given, else measured here; see scene3d.appearance.colour_gains), blur and noise,
        blending into ``background_rgb``, the depth as the sensor reads it, and the annotations:
        the Composite of ``objects`` (no shortfall, no refusals)."""
        scene, params = prepared.scene, self.params
        instances = visible_instance_map(prepared.occlusion, objects)
        layers = [o.layer for o in objects]
        if gains is None:
            gains = colour_gains(background_rgb, layers, instances, params.colour_match)
        layers = apply_gains(layers, gains)
        if params.blur_noise:
            layers = match_blur_noise(layers, instances, prepared.blur_noise, rng, params.blur_noise_params)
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
        return Composite(
            scene.scene_id,
            scene.intrinsics,
            self.blender.blend(background_rgb, layers, instances),
            instances,
            depth,
            tuple(placements),
            tuple(annotations),
            None,
        )
